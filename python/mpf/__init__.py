"""mpf: predict, while a hand is still reaching, how it will grasp an object.

The inference node's own code, in Python: `Model.predict` answers each hand pose as the
`mpfnet-infer` node does, and `ReachPredictor` follows a reach sample by sample (onset, fused
pre-shape, commit, wrist pose, time to contact) with the node's rules. `read_recording` gives
every mpf channel of a recording as NumPy structured arrays (or pandas DataFrames).

Example::

    import numpy as np
    import mpf

    model = mpf.Model.load("models/mpfnet-7d-k100.safetensors")
    object_id, name = model.objects[0]
    poses = np.array([[0.3, 0.0, 0.1, 0.0, 0.0, 0.0, 1.0]])   # x y z qx qy qz qw, object frame
    out = model.predict(poses, object_id)
    print(model.preshapes[out["preshape"][0]], out["probability"][0])
"""

from ._mpf import Model, ReachPredictor
from ._mpf import evaluate as _evaluate
from .recording import Recording, annotate, as_dataframe, read_recording, synth

__all__ = ["Model", "ReachPredictor", "Recording", "annotate", "as_dataframe", "evaluate", "read_recording", "synth"]


def evaluate(model, data, reach=None, score_every=1):
    """`model` (a `Model`) on every annotated reach of the recordings `data` (a path, or a list
    of paths: one field), scored as `mpf eval --model` scores it. Returns a dict: `trials`,
    `onset_missed`, `data_hash`, `commit` (`committed`, `committed_right`, `first_commit_right`,
    `median_first_commit` as a share of the reach, `flips_per_reach`, `first_commit_at` per
    trial) and `methods` (per method: `samples`, `preshape_accuracy` and `error_cm` by tenth of
    the reach, `from_half_accuracy`). `reach`: the node's reach table as TOML text.

    Example::

        model = mpf.Model.load("models/mpfnet-7d-k100.safetensors")
        scores = mpf.evaluate(model, "recordings/small.mcap")
        print(scores["commit"]["committed_right"], scores["commit"]["median_first_commit"])

    Raises ValueError naming the file when a recording cannot be read or holds an object the
    model has no network for.
    """
    import os

    paths = [os.fspath(data)] if isinstance(data, (str, os.PathLike)) else [os.fspath(p) for p in data]
    return _evaluate(model, paths, reach, score_every)
