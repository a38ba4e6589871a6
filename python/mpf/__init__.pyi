from typing import Dict, Iterable, Iterator, List, Mapping, Optional, Tuple, Union
import os

import numpy as np
import numpy.typing as npt

class Model:
    """A trained model file (`mpf train` writes one): one network per object."""

    @staticmethod
    def load(path: Union[str, os.PathLike]) -> "Model":
        """Loads a model file. Raises OSError if it cannot be read, ValueError if it is not a
        usable mpf model; both name the file."""
    @property
    def preshapes(self) -> List[str]:
        """The pre-shape names, in the order pre-shape indices refer to."""
    @property
    def objects(self) -> List[Tuple[int, str]]:
        """(object_id, object_name) of every object the model has a network for."""
    @property
    def input(self) -> str:
        """The input encoding the model was trained on."""
    def predict(self, poses: npt.NDArray[np.float64], object_id: int) -> Dict[str, np.ndarray]:
        """Each row of `poses` (N x 7: x, y, z, qx, qy, qz, qw; the hand in the object frame)
        answered as the inference node answers a frame. Keys: valid (N,), preshape (N,),
        cls (N,), probability (N,), wrist (N, 7), runner_up_preshape (N, 2), runner_up_cls
        (N, 2), runner_up_probability (N, 2), runner_up_wrist (N, 2, 7). Raises ValueError
        for a wrong shape or an object the model does not know."""

class ReachPredictor:
    """The reach so far, sample by sample, with the inference node's rules."""

    def __init__(self, model: Model, reach: Optional[str] = None) -> None:
        """`reach`: the node's `[nodes.<id>.config.reach]` table as TOML text (defaults:
        the node's). Raises ValueError for an unknown field."""
    def push(
        self,
        t_ns: int,
        pose: Tuple[float, float, float, float, float, float, float],
        object_id: int,
        flags: Optional[int] = None,
        object_sigma: Optional[Tuple[float, float]] = None,
        object_in_world: Optional[Tuple[float, float, float, float, float, float, float]] = None,
    ) -> Dict[str, Union[bool, int, float, List[float], None]]:
        """One hand pose captured at `t_ns` (ns, increasing); `flags` as the frame
        transformer set them (default: VALID for a sound pose); `object_sigma` the object
        pose's uncertainty (m, rad) with an estimator on the object (default: mocap-grade,
        (0, 0)): an uncertain frame counts less, so the commit comes later; `object_in_world`
        the object's pose in the world (x, y, z, qx, qy, qz, qw; default: standing still), so a
        moving object (a hand-over) does not start a reach while the hand rests. Returns valid, in_reach,
        at_contact, committed, flipped, preshape, confidence, committed_preshape, cls, flips,
        wrist (7 values), time_to_contact_s (None when unknown), reach_start_ns,
        frame_preshape, frame_cls and frame_probability."""

class Recording(Mapping[str, np.ndarray]):
    """MCAP topic -> that channel's samples (a structured array, or a DataFrame when read
    with as_pandas=True)."""

    types: Dict[str, str]
    log_time: Dict[str, npt.NDArray[np.uint64]]
    lsl: Dict[str, dict]
    segments: List[str]
    metadata: Dict[str, str]
    other_channels: Dict[str, str]
    damage: Optional[str]
    def __getitem__(self, topic: str) -> np.ndarray: ...
    def __iter__(self) -> Iterator[str]: ...
    def __len__(self) -> int: ...

def read_recording(
    path: Union[str, os.PathLike], topics: Optional[Iterable[str]] = None, as_pandas: bool = False
) -> Recording:
    """Every mpf channel of every segment of the recording at `path`, as structured arrays
    whose fields are named as the JSON view names them. Raises OSError (unreadable),
    ValueError (not MCAP, or a message that is not its channel's sample) or KeyError (a topic
    asked for and not found)."""

def as_dataframe(array: np.ndarray) -> "pandas.DataFrame":  # type: ignore[name-defined]
    """A structured array of samples as a DataFrame, one column per leaf field."""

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
    """A synthetic session in memory, as `mpf synth` records it: `/rig/mocap` and
    `/rig/trials`; `kinematics` is "minimum-jerk", "human" or "mixture". Raises ValueError for an
    unknown object or kinematics, or a rate out of range."""

def evaluate(
    model: Model,
    data: Union[str, os.PathLike, Iterable[Union[str, os.PathLike]]],
    reach: Optional[str] = None,
    score_every: int = 1,
) -> Dict[str, object]:
    """`model` on every annotated reach of `data`, as `mpf eval --model` scores it: `trials`,
    `onset_missed`, `data_hash`, `commit` (committed, committed_right, first_commit_right,
    median_first_commit, flips_per_reach, first_commit_at) and `methods` (by tenth)."""

def annotate(
    frames: Union[Recording, np.ndarray],
    protocol: Union[str, os.PathLike],
    hand_body: str = "hand",
    object_body: str = "object",
) -> Dict[str, object]:
    """The trials of a session found from the hand's speed and labelled with the protocol, as
    `mpf annotate` does: `trials` (structured annotations), `found` (every trial, with flags),
    `flags`, `rate_hz`. Raises ValueError naming the file or the body."""
