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
from .recording import Recording, as_dataframe, read_recording, synth

__all__ = ["Model", "ReachPredictor", "Recording", "as_dataframe", "read_recording", "synth"]
