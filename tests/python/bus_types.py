"""ctypes mirror of the mpf bus sample types (bus-types/src/samples.rs), for Python subscribers.

The layouts must match the Rust `#[repr(C)]` structs exactly; `python3 bus_types.py` prints
every type's size and field offsets as JSON, and a Rust test compares them with the real
layouts. `type_name()` returns the versioned iceoryx2 type name each Rust type declares.
"""

import ctypes
import json
import sys

MAX_STAGES = 8
MAX_RIGID_BODIES = 8
MAX_RUNNER_UPS = 2


class FixedName(ctypes.Structure):
    _fields_ = [("bytes", ctypes.c_uint8 * 16)]

    def text(self) -> str:
        raw = bytes(self.bytes)
        return raw.split(b"\0", 1)[0].decode("utf-8", "replace")


class StageStamp(ctypes.Structure):
    _fields_ = [("node", FixedName), ("recv_ns", ctypes.c_uint64), ("send_ns", ctypes.c_uint64)]


class TraceHeader(ctypes.Structure):
    _fields_ = [
        ("origin_seq", ctypes.c_uint64),
        ("capture_ns", ctypes.c_uint64),
        ("n_stamps", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
        ("stamps", StageStamp * MAX_STAGES),
    ]


class Pose(ctypes.Structure):
    _fields_ = [("translation", ctypes.c_double * 3), ("rotation_xyzw", ctypes.c_double * 4)]


class RigidBody(ctypes.Structure):
    _fields_ = [
        ("id", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
        ("mean_error_m", ctypes.c_float),
        ("reserved", ctypes.c_uint32),
        ("name", FixedName),
        ("pose", Pose),
    ]


class MocapFrame(ctypes.Structure):
    _fields_ = [
        ("trace", TraceHeader),
        ("frame_number", ctypes.c_uint64),
        ("n_bodies", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
        ("bodies", RigidBody * MAX_RIGID_BODIES),
    ]

    @staticmethod
    def type_name() -> str:
        return "mpf.MocapFrame.v1"


class ObjectPoseEstimate(ctypes.Structure):
    _fields_ = [
        ("trace", TraceHeader),
        ("object_id", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
        ("available_ns", ctypes.c_uint64),
        ("pose", Pose),
        ("translation_sigma_m", ctypes.c_float),
        ("rotation_sigma_rad", ctypes.c_float),
    ]

    @staticmethod
    def type_name() -> str:
        return "mpf.ObjectPoseEstimate.v3"


class HandInObject(ctypes.Structure):
    _fields_ = [
        ("trace", TraceHeader),
        ("object_id", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
        ("object_pose_age_ns", ctypes.c_uint64),
        ("pose", Pose),
        ("object_translation_sigma_m", ctypes.c_float),
        ("object_rotation_sigma_rad", ctypes.c_float),
        ("object_in_world", Pose),
    ]

    @staticmethod
    def type_name() -> str:
        return "mpf.HandInObject.v3"


class GraspCandidate(ctypes.Structure):
    _fields_ = [
        ("preshape", ctypes.c_uint32),
        ("cluster", ctypes.c_uint32),
        ("probability", ctypes.c_float),
        ("reserved", ctypes.c_uint32),
        ("wrist_pose", Pose),
    ]


class ReachState(ctypes.Structure):
    _fields_ = [
        ("flags", ctypes.c_uint32),
        ("preshape", ctypes.c_uint32),
        ("preshape_confidence", ctypes.c_float),
        ("committed_preshape", ctypes.c_uint32),
        ("cluster", ctypes.c_uint32),
        ("cluster_probability", ctypes.c_float),
        ("flips", ctypes.c_uint32),
        ("time_to_contact_s", ctypes.c_float),
        ("reach_start_ns", ctypes.c_uint64),
        ("wrist_pose", Pose),
    ]


class GraspPrediction(ctypes.Structure):
    _fields_ = [
        ("trace", TraceHeader),
        ("object_id", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
        ("best", GraspCandidate),
        ("runner_ups", GraspCandidate * MAX_RUNNER_UPS),
        ("reach", ReachState),
    ]

    @staticmethod
    def type_name() -> str:
        return "mpf.GraspPrediction.v2"


def prediction_summary(p: GraspPrediction) -> dict:
    """What the example subscribers print of a prediction, one JSON line each."""
    return {"origin_seq": p.trace.origin_seq, "object_id": p.object_id, "preshape": p.best.preshape,
            "probability": round(p.best.probability, 4), "flags": p.flags, "stamps": p.trace.n_stamps}


class ControllerCommand(ctypes.Structure):
    _fields_ = [
        ("trace", TraceHeader),
        ("object_id", ctypes.c_uint32),
        ("preshape", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
        ("pronation_rad", ctypes.c_double),
        ("flexion_rad", ctypes.c_double),
        ("wrist_target", Pose),
    ]

    @staticmethod
    def type_name() -> str:
        return "mpf.ControllerCommand.v1"


class TrialAnnotation(ctypes.Structure):
    _fields_ = [
        ("trace", TraceHeader),
        ("trial", ctypes.c_uint32),
        ("subject", ctypes.c_uint32),
        ("object_id", ctypes.c_uint32),
        ("preshape", ctypes.c_uint32),
        ("grasp_id", ctypes.c_uint32),
        ("placement", ctypes.c_uint32),
        ("rest_start_ns", ctypes.c_uint64),
        ("reach_start_ns", ctypes.c_uint64),
        ("contact_ns", ctypes.c_uint64),
        ("end_ns", ctypes.c_uint64),
        ("object_yaw_rad", ctypes.c_double),
        ("grasp_in_object", Pose),
        ("object_in_world", Pose),
    ]

    @staticmethod
    def type_name() -> str:
        return "mpf.TrialAnnotation.v1"


SAMPLE_TYPES = [MocapFrame, ObjectPoseEstimate, HandInObject, GraspPrediction, ControllerCommand, TrialAnnotation]


def layouts() -> dict:
    out = {}
    for t in SAMPLE_TYPES:
        out[t.type_name()] = {
            "size": ctypes.sizeof(t),
            "align": ctypes.alignment(t),
            "offsets": {name: getattr(t, name).offset for name, _ in t._fields_},
        }
    return out


if __name__ == "__main__":
    json.dump(layouts(), sys.stdout, indent=1, sort_keys=True)
    print()
