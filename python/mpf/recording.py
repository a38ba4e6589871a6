"""Reading mpf recordings into NumPy: every mpf channel of every segment as a structured array.

The arrays are the samples' own bytes (the bus's `#[repr(C)]` layout), viewed through a dtype
built from the layout the Rust reader reports, so a field has the name its JSON view gives it
(``trace.capture_ns``, ``pose.translation``, ``reach.committed_preshape``) and no per-field
decoding happens in Python.
"""

from collections.abc import Mapping
import os
from typing import Dict, Iterable, Iterator, List, Optional, Union

import numpy as np

from . import _mpf


def _dtype(kind) -> np.dtype:
    """The NumPy dtype of one layout entry (see `_mpf.read_sample_tables`)."""
    if isinstance(kind, str):
        return np.dtype(kind)
    if kind[0] == "array":
        _, of, length = kind
        return np.dtype((_dtype(of), (length,)))
    _, size, fields = kind
    return np.dtype(
        {
            "names": [name for name, _, _ in fields],
            "formats": [_dtype(k) for _, _, k in fields],
            "offsets": [offset for _, offset, _ in fields],
            "itemsize": size,
        }
    )


def _mcap_topic(topic: str) -> str:
    """`infer.prediction` (a bus topic) or `/infer/prediction` (an MCAP topic) as the MCAP topic."""
    return topic if topic.startswith("/") else "/" + topic.replace(".", "/")


def _columns(array: np.ndarray, prefix: str = "") -> Iterator:
    """(name, 1-D column) of every leaf of a structured array: nested fields joined by `.`,
    array entries as `[i]`."""
    if array.ndim > 1:
        for i in range(array.shape[1]):
            yield from _columns(array[:, i], f"{prefix}[{i}]")
    elif array.dtype.names is not None:
        for name in array.dtype.names:
            yield from _columns(array[name], f"{prefix}.{name}" if prefix else name)
    else:
        yield prefix, array


def as_dataframe(array: np.ndarray):
    """A structured array of samples as a pandas DataFrame, one column per leaf field
    (`trace.capture_ns`, `pose.translation[0]`, ...). Needs pandas."""
    try:
        import pandas as pd
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError("as_pandas=True needs pandas: pip install pandas") from e
    return pd.DataFrame(dict(_columns(array)))


class Recording(Mapping):
    """What `read_recording` read: a mapping from MCAP topic (`/infer/prediction`) to that
    channel's samples, a NumPy structured array (or a DataFrame with `as_pandas=True`).

    Attributes: `types` (topic -> sample type, `mpf.GraspPrediction.v1`), `log_time`
    (topic -> when each sample was recorded, ns), `lsl` (the Lab Streaming Layer streams an
    lsl-inlet recorded, topic -> dict of `lsl_time` (s, time-corrected), `remote_time` (the
    outlet's stamp), `time_ns` (mpf's clock) and `values` ((N, channels) floats, or lists of
    strings for a marker stream)), `segments` (the files read, in order),
    `metadata` (the run's `mpf.run` metadata), `other_channels` (topics that are not mpf samples,
    such as the Foxglove views, -> schema name), and `damage` (None, or what broke off a
    segment; the samples before the break are kept).
    """

    def __init__(self, raw: dict, as_pandas: bool):
        self._tables: Dict[str, object] = {}
        self.types: Dict[str, str] = {}
        self.log_time: Dict[str, np.ndarray] = {}
        for topic, (type_name, data, log_time, layout) in raw["tables"].items():
            samples = data.view(_dtype(layout))
            self._tables[topic] = as_dataframe(samples) if as_pandas else samples
            self.types[topic] = type_name
            self.log_time[topic] = log_time
        self.lsl: Dict[str, dict] = raw["lsl"]
        self.segments: List[str] = raw["segments"]
        self.metadata: Dict[str, str] = raw["metadata"]
        self.other_channels: Dict[str, str] = raw["other_channels"]
        self.damage: Optional[str] = raw["damage"]

    def __getitem__(self, topic: str):
        key = _mcap_topic(topic)
        if key not in self._tables:
            source = self.segments[0] if self.segments else "this session"
            raise KeyError(f"no mpf channel {topic!r} in {source}; it has {sorted(self._tables)}")
        return self._tables[key]

    def __iter__(self):
        return iter(self._tables)

    def __len__(self) -> int:
        return len(self._tables)

    def __repr__(self) -> str:
        rows = ", ".join(f"{t}: {len(self.log_time[t])}" for t in self._tables)
        source = repr(self.segments[0]) if self.segments else "in memory"
        return f"Recording({source}, {len(self.segments)} segment(s); {rows})"


def read_recording(
    path: Union[str, os.PathLike],
    topics: Optional[Iterable[str]] = None,
    as_pandas: bool = False,
) -> Recording:
    """Every mpf channel of the recording at `path`, all its segments (a logger's rolled-over
    `-001.mcap`, `-002.mcap` ... are read after it).

    `topics`: the channels to read, as MCAP topics (`/infer/prediction`) or bus topics
    (`infer.prediction`); all when None. A topic asked for and not found raises KeyError.

    Example::

        rec = mpf.read_recording("recordings/runs/demo.mcap", topics=["/infer/prediction"])
        pred = rec["/infer/prediction"]
        committed = pred["reach"]["flags"] & 4 != 0
        print(pred["trace"]["capture_ns"][committed][:5])

    Raises OSError when the file cannot be read, ValueError when it is not an MCAP file or
    a message is not the sample its channel says (the file, the message and the field named).
    """
    wanted = None if topics is None else [_mcap_topic(t) for t in topics]
    recording = Recording(_mpf.read_sample_tables(os.fspath(path), wanted), as_pandas)
    for topic in wanted or []:
        if topic not in recording:
            raise KeyError(f"no mpf channel {topic!r} in {os.fspath(path)}")
    return recording


def synth(
    seed: int = 1,
    trials: Optional[int] = None,
    objects: Optional[Iterable[str]] = None,
    subjects: int = 8,
    rate_hz: float = 240.0,
    grasps_per_pair: int = 100,
    as_pandas: bool = False,
    kinematics: str = "minimum-jerk",
) -> Recording:
    """A synthetic capture session, in memory: the trials `mpf synth` would record with the
    same options (the same seed gives the same frames), as a `Recording` with `/rig/mocap`
    (mocap frames, the hand and the object as rigid bodies) and `/rig/trials` (one annotation
    per trial: subject, object, pre-shape, grasp, reach start and contact times).

    Example::

        session = mpf.synth(seed=3, trials=12, objects=["mug", "banana"])
        trials = session["/rig/trials"]
        print(trials["preshape"], (trials["contact_ns"] - trials["reach_start_ns"]) / 1e9)

    `kinematics` times the reaches: "minimum-jerk" (the rig's original), "human" (asymmetric
    speed profiles by the grasp's precision, corrective sub-movements, hesitations) or
    "mixture".

    Raises ValueError for an unknown object or kinematics, or a rate outside 30-2000 Hz.
    """
    raw = _mpf.synth_session(
        seed=seed,
        trials=trials,
        objects=None if objects is None else list(objects),
        subjects=subjects,
        rate_hz=rate_hz,
        grasps_per_pair=grasps_per_pair,
        kinematics=kinematics,
    )
    return Recording(raw, as_pandas)


def annotate(frames, protocol, hand_body: str = "hand", object_body: str = "object") -> dict:
    """The trials of a session recorded without the capture console, found from the hand's
    speed and labelled with the capture protocol's trials in order, as `mpf annotate` does.

    `frames`: a `Recording` (its `/rig/mocap`, or its one mocap channel) or a structured array
    of mocap frames; `protocol`: the protocol file (TOML) the session followed.

    Returns a dict: `trials` (the labelled reaches' annotations, a structured array like
    `/rig/trials`), `found` (every trial in session order: `planned` index or None,
    `reach_start_ns`, `contact_ns`, `flags` codes and `why` in words), `flags` (the session's)
    and `rate_hz`. A flagged trial wants a person's look before training on it.

    Example::

        session = mpf.read_recording("raw.mcap")              # no /rig/trials yet
        labels = mpf.annotate(session, "raw.protocol.toml")
        print(len(labels["trials"]), [t for t in labels["found"] if t["flags"]])
    """
    if isinstance(frames, Recording):
        mocap = [t for t, ty in frames.types.items() if ty.startswith("mpf.MocapFrame.")]
        if not mocap:
            raise ValueError("the recording has no mocap frames")
        frames = frames["/rig/mocap"] if "/rig/mocap" in mocap else frames[mocap[0]]
    raw_frames = np.ascontiguousarray(frames).view(np.uint8).ravel()
    out = _mpf.annotate_frames(raw_frames, os.fspath(protocol), hand_body, object_body)
    type_name, data, log_time, layout = out["trials"]
    out["trials"] = data.view(_dtype(layout))
    return out
