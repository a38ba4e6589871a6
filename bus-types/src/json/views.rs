//! Every sample type's JSON view, as the list of its fields. Reserved fields and the counts of
//! filled arrays have no key: the arrays' lengths carry the counts.

use super::list::{FieldList, JsonRecord};
use crate::{
    ControllerCommand, GraspCandidate, GraspPrediction, HandInObject, MocapFrame, ObjectPoseEstimate, Pose, ReachState,
    RigidBody, StageStamp, TraceHeader, TrialAnnotation,
};
use serde_json::{json, Value};

impl JsonRecord for Pose {
    fn fields<L: FieldList<Self>>(list: &mut L) {
        list.field_as("translation", |p| &mut p.translation, || number_array(3, "metres"));
        list.field_as("rotation_xyzw", |p| &mut p.rotation_xyzw, || number_array(4, "unit quaternion x, y, z, w"));
    }
}

/// A pose's arrays say that null (a NaN) may stand in for a number.
fn number_array(length: usize, description: &str) -> Value {
    json!({"type": "array", "items": {"type": ["number", "null"]}, "minItems": length, "maxItems": length,
           "description": description})
}

impl JsonRecord for StageStamp {
    fn fields<L: FieldList<Self>>(list: &mut L) {
        list.field("node", |s| &mut s.node);
        list.field_as("recv_ns", |s| &mut s.recv_ns, integer);
        list.field_as("send_ns", |s| &mut s.send_ns, integer);
    }
}

fn integer() -> Value {
    json!({"type": "integer"})
}

impl JsonRecord for TraceHeader {
    fn fields<L: FieldList<Self>>(list: &mut L) {
        list.field("origin_seq", |t| &mut t.origin_seq);
        list.field("capture_ns", |t| &mut t.capture_ns);
        list.filled("stamps", "stamps", |t| (&mut t.stamps, &mut t.n_stamps));
    }
}

impl JsonRecord for RigidBody {
    fn fields<L: FieldList<Self>>(list: &mut L) {
        list.field("id", |b| &mut b.id);
        list.field("name", |b| &mut b.name);
        list.derived("valid", RigidBody::is_valid);
        list.field("flags", |b| &mut b.flags);
        list.field("mean_error_m", |b| &mut b.mean_error_m);
        list.field("pose", |b| &mut b.pose);
    }
}

impl JsonRecord for MocapFrame {
    fn fields<L: FieldList<Self>>(list: &mut L) {
        list.field("trace", |f| &mut f.trace);
        list.field("frame_number", |f| &mut f.frame_number);
        list.filled("bodies", "bodies", |f| (&mut f.bodies, &mut f.n_bodies));
    }
}

impl JsonRecord for ObjectPoseEstimate {
    fn fields<L: FieldList<Self>>(list: &mut L) {
        list.field("trace", |e| &mut e.trace);
        list.field("object_id", |e| &mut e.object_id);
        list.field("flags", |e| &mut e.flags);
        list.field("available_ns", |e| &mut e.available_ns);
        list.field("pose", |e| &mut e.pose);
        list.field("translation_sigma_m", |e| &mut e.translation_sigma_m);
        list.field("rotation_sigma_rad", |e| &mut e.rotation_sigma_rad);
    }
}

impl JsonRecord for HandInObject {
    fn fields<L: FieldList<Self>>(list: &mut L) {
        list.field("trace", |h| &mut h.trace);
        list.field("object_id", |h| &mut h.object_id);
        list.field("flags", |h| &mut h.flags);
        list.field("object_pose_age_ns", |h| &mut h.object_pose_age_ns);
        list.field("pose", |h| &mut h.pose);
        list.field("object_translation_sigma_m", |h| &mut h.object_translation_sigma_m);
        list.field("object_rotation_sigma_rad", |h| &mut h.object_rotation_sigma_rad);
        list.field("object_in_world", |h| &mut h.object_in_world);
    }
}

impl JsonRecord for GraspCandidate {
    fn fields<L: FieldList<Self>>(list: &mut L) {
        list.field("preshape", |c| &mut c.preshape);
        list.field("cluster", |c| &mut c.cluster);
        list.field("probability", |c| &mut c.probability);
        list.field("wrist_pose", |c| &mut c.wrist_pose);
    }
}

impl JsonRecord for ReachState {
    fn fields<L: FieldList<Self>>(list: &mut L) {
        list.field("flags", |r| &mut r.flags);
        list.field("preshape", |r| &mut r.preshape);
        list.field("preshape_confidence", |r| &mut r.preshape_confidence);
        list.field("committed_preshape", |r| &mut r.committed_preshape);
        list.field("cluster", |r| &mut r.cluster);
        list.field("cluster_probability", |r| &mut r.cluster_probability);
        list.field("flips", |r| &mut r.flips);
        // Absent in recordings made before the estimate existed.
        list.optional("time_to_contact_s", |r| &mut r.time_to_contact_s, || json!({"type": "number", "minimum": 0}));
        list.field("reach_start_ns", |r| &mut r.reach_start_ns);
        list.field("wrist_pose", |r| &mut r.wrist_pose);
    }
}

impl JsonRecord for GraspPrediction {
    fn fields<L: FieldList<Self>>(list: &mut L) {
        list.field("trace", |p| &mut p.trace);
        list.field("object_id", |p| &mut p.object_id);
        list.field("flags", |p| &mut p.flags);
        list.field("best", |p| &mut p.best);
        list.field("runner_ups", |p| &mut p.runner_ups);
        list.field("reach", |p| &mut p.reach);
    }
}

impl JsonRecord for ControllerCommand {
    fn fields<L: FieldList<Self>>(list: &mut L) {
        list.field("trace", |c| &mut c.trace);
        list.field("object_id", |c| &mut c.object_id);
        list.field("preshape", |c| &mut c.preshape);
        list.field("flags", |c| &mut c.flags);
        list.field("pronation_rad", |c| &mut c.pronation_rad);
        list.field("flexion_rad", |c| &mut c.flexion_rad);
        list.field("wrist_target", |c| &mut c.wrist_target);
    }
}

impl JsonRecord for TrialAnnotation {
    fn fields<L: FieldList<Self>>(list: &mut L) {
        list.field("trace", |a| &mut a.trace);
        list.field("trial", |a| &mut a.trial);
        list.field("subject", |a| &mut a.subject);
        list.field("object_id", |a| &mut a.object_id);
        list.field("preshape", |a| &mut a.preshape);
        list.field("grasp_id", |a| &mut a.grasp_id);
        list.field("placement", |a| &mut a.placement);
        list.field("rest_start_ns", |a| &mut a.rest_start_ns);
        list.field("reach_start_ns", |a| &mut a.reach_start_ns);
        list.field("contact_ns", |a| &mut a.contact_ns);
        list.field("end_ns", |a| &mut a.end_ns);
        list.field("object_yaw_rad", |a| &mut a.object_yaw_rad);
        list.field("grasp_in_object", |a| &mut a.grasp_in_object);
        list.field("object_in_world", |a| &mut a.object_in_world);
    }
}
