//! The JSON view of every sample type: what MCAP channels, `mpf echo` and Python tools see.
//!
//! Hand-written rather than derived so the view stays readable (names as strings, only the
//! filled entries of fixed arrays) and so reading a foreign file reports the exact field path.

use crate::{
    ControllerCommand, FixedName, GraspCandidate, GraspPrediction, HandInObject, MocapFrame, ObjectPoseEstimate, Pose,
    ReachState, RigidBody, StageStamp, TraceHeader, TrialAnnotation, MAX_RIGID_BODIES, MAX_RUNNER_UPS, MAX_STAGES,
};
use serde_json::{json, Map, Value};

/// A JSON document that does not match a sample type: names the field path.
#[derive(Clone, Debug, PartialEq)]
pub struct JsonError {
    /// Dotted path to the offending field (`bodies[2].pose.translation`).
    pub path: String,
    pub message: String,
}

impl core::fmt::Display for JsonError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        if self.path.is_empty() {
            write!(f, "{}", self.message)
        } else {
            write!(f, "field `{}`: {}", self.path, self.message)
        }
    }
}

impl std::error::Error for JsonError {}

/// The JSON view of a sample type.
pub trait BusJson: Sized {
    fn to_json(&self) -> Value;
    fn from_json(value: &Value) -> Result<Self, JsonError>;
    /// A JSON schema (draft 2020-12) that every `to_json` output validates against.
    fn json_schema() -> Value;
    /// Appends the bytes of `serde_json::to_vec(&self.to_json())`. Types recorded at high rates
    /// write them straight from the sample, without the `Value` tree.
    fn write_json(&self, out: &mut Vec<u8>) {
        serde_json::to_writer(out, &self.to_json()).expect("a JSON value always serialises");
    }
    /// The sample of a message's JSON bytes: `from_json` of the parsed document, with the same
    /// errors. Types read at high rates parse the bytes straight into the sample, without the
    /// `Value` tree, and take the `Value` path only to name what is wrong.
    fn from_json_bytes(bytes: &[u8]) -> Result<Self, JsonError> {
        let value: Value = serde_json::from_slice(bytes).map_err(|e| err("", format!("not JSON: {e}")))?;
        Self::from_json(&value)
    }
}

fn err(path: &str, message: impl Into<String>) -> JsonError {
    JsonError { path: path.to_string(), message: message.into() }
}

fn field<'a>(obj: &'a Value, path: &str, key: &str) -> Result<&'a Value, JsonError> {
    let full = if path.is_empty() { key.to_string() } else { format!("{path}.{key}") };
    obj.as_object().ok_or_else(|| err(path, "expected an object"))?.get(key).ok_or_else(|| err(&full, "missing"))
}

fn sub(path: &str, key: &str) -> String {
    if path.is_empty() {
        key.to_string()
    } else {
        format!("{path}.{key}")
    }
}

fn get_u64(obj: &Value, path: &str, key: &str) -> Result<u64, JsonError> {
    field(obj, path, key)?.as_u64().ok_or_else(|| err(&sub(path, key), "expected an unsigned integer"))
}

fn get_u32(obj: &Value, path: &str, key: &str) -> Result<u32, JsonError> {
    let v = get_u64(obj, path, key)?;
    u32::try_from(v).map_err(|_| err(&sub(path, key), format!("{v} does not fit in u32")))
}

fn get_f64(obj: &Value, path: &str, key: &str) -> Result<f64, JsonError> {
    // NaN and infinities are written as null by serde_json; they read back as NaN so that
    // validation downstream rejects them instead of the reader inventing a value.
    match field(obj, path, key)? {
        Value::Null => Ok(f64::NAN),
        v => v.as_f64().ok_or_else(|| err(&sub(path, key), "expected a number")),
    }
}

fn get_array<'a>(obj: &'a Value, path: &str, key: &str) -> Result<&'a Vec<Value>, JsonError> {
    field(obj, path, key)?.as_array().ok_or_else(|| err(&sub(path, key), "expected an array"))
}

fn get_f64_array<const N: usize>(obj: &Value, path: &str, key: &str) -> Result<[f64; N], JsonError> {
    let items = get_array(obj, path, key)?;
    let here = sub(path, key);
    if items.len() != N {
        return Err(err(&here, format!("expected {N} numbers, found {}", items.len())));
    }
    let mut out = [0.0; N];
    for (i, item) in items.iter().enumerate() {
        out[i] = match item {
            Value::Null => f64::NAN,
            v => v.as_f64().ok_or_else(|| err(&format!("{here}[{i}]"), "expected a number"))?,
        };
    }
    Ok(out)
}

fn get_name(obj: &Value, path: &str, key: &str) -> Result<FixedName, JsonError> {
    let s = field(obj, path, key)?.as_str().ok_or_else(|| err(&sub(path, key), "expected a string"))?;
    Ok(FixedName::new(s))
}

fn pose_to_json(pose: &Pose) -> Value {
    json!({ "translation": pose.translation, "rotation_xyzw": pose.rotation_xyzw })
}

fn pose_from_json(obj: &Value, path: &str, key: &str) -> Result<Pose, JsonError> {
    let here = sub(path, key);
    let value = field(obj, path, key)?;
    Ok(Pose {
        translation: get_f64_array::<3>(value, &here, "translation")?,
        rotation_xyzw: get_f64_array::<4>(value, &here, "rotation_xyzw")?,
    })
}

fn pose_schema() -> Value {
    json!({
        "type": "object",
        "required": ["translation", "rotation_xyzw"],
        "properties": {
            "translation": {"type": "array", "items": {"type": ["number", "null"]}, "minItems": 3, "maxItems": 3,
                            "description": "metres"},
            "rotation_xyzw": {"type": "array", "items": {"type": ["number", "null"]}, "minItems": 4, "maxItems": 4,
                              "description": "unit quaternion x, y, z, w"}
        }
    })
}

fn trace_to_json(trace: &TraceHeader) -> Value {
    let stamps: Vec<Value> = trace
        .stamps()
        .iter()
        .map(|s| json!({ "node": s.node.as_string(), "recv_ns": s.recv_ns, "send_ns": s.send_ns }))
        .collect();
    json!({ "origin_seq": trace.origin_seq, "capture_ns": trace.capture_ns, "stamps": stamps })
}

fn trace_from_json(obj: &Value) -> Result<TraceHeader, JsonError> {
    let path = "trace";
    let value = field(obj, "", path)?;
    let mut trace = TraceHeader::new(get_u64(value, path, "origin_seq")?, get_u64(value, path, "capture_ns")?);
    let stamps = get_array(value, path, "stamps")?;
    if stamps.len() > MAX_STAGES {
        return Err(err("trace.stamps", format!("at most {MAX_STAGES} stamps, found {}", stamps.len())));
    }
    for (i, stamp) in stamps.iter().enumerate() {
        let here = format!("trace.stamps[{i}]");
        trace.push_stamp(StageStamp {
            node: get_name(stamp, &here, "node")?,
            recv_ns: get_u64(stamp, &here, "recv_ns")?,
            send_ns: get_u64(stamp, &here, "send_ns")?,
        });
    }
    Ok(trace)
}

fn trace_schema() -> Value {
    json!({
        "type": "object",
        "required": ["origin_seq", "capture_ns", "stamps"],
        "properties": {
            "origin_seq": {"type": "integer", "minimum": 0},
            "capture_ns": {"type": "integer", "minimum": 0},
            "stamps": {"type": "array", "maxItems": MAX_STAGES, "items": {
                "type": "object", "required": ["node", "recv_ns", "send_ns"],
                "properties": {"node": {"type": "string"}, "recv_ns": {"type": "integer"}, "send_ns": {"type": "integer"}}
            }}
        }
    })
}

fn object_schema(title: &str, properties: Value) -> Value {
    let mut props: Map<String, Value> = properties.as_object().cloned().unwrap_or_default();
    props.insert("trace".into(), trace_schema());
    let required: Vec<Value> = props.keys().cloned().map(Value::String).collect();
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "type": "object",
        "required": required,
        "properties": props
    })
}

const U32: fn() -> Value = || json!({"type": "integer", "minimum": 0, "maximum": u32::MAX});

impl BusJson for MocapFrame {
    fn to_json(&self) -> Value {
        let bodies: Vec<Value> = self
            .bodies()
            .iter()
            .map(|b| {
                json!({
                    "id": b.id, "name": b.name.as_string(), "valid": b.is_valid(), "flags": b.flags,
                    "mean_error_m": b.mean_error_m, "pose": pose_to_json(&b.pose)
                })
            })
            .collect();
        json!({ "trace": trace_to_json(&self.trace), "frame_number": self.frame_number, "bodies": bodies })
    }

    fn from_json(value: &Value) -> Result<Self, JsonError> {
        let mut frame = MocapFrame {
            trace: trace_from_json(value)?,
            frame_number: get_u64(value, "", "frame_number")?,
            ..Default::default()
        };
        let bodies = get_array(value, "", "bodies")?;
        if bodies.len() > MAX_RIGID_BODIES {
            return Err(err("bodies", format!("at most {MAX_RIGID_BODIES} bodies, found {}", bodies.len())));
        }
        for (i, body) in bodies.iter().enumerate() {
            let here = format!("bodies[{i}]");
            frame.bodies[i] = RigidBody {
                id: get_u32(body, &here, "id")?,
                flags: get_u32(body, &here, "flags")?,
                mean_error_m: get_f64(body, &here, "mean_error_m")? as f32,
                reserved: 0,
                name: get_name(body, &here, "name")?,
                pose: pose_from_json(body, &here, "pose")?,
            };
        }
        frame.n_bodies = bodies.len() as u32;
        Ok(frame)
    }

    fn json_schema() -> Value {
        object_schema(
            "mpf.MocapFrame.v1",
            json!({
                "frame_number": {"type": "integer", "minimum": 0},
                "bodies": {"type": "array", "maxItems": MAX_RIGID_BODIES, "items": {
                    "type": "object",
                    "required": ["id", "name", "valid", "flags", "mean_error_m", "pose"],
                    "properties": {
                        "id": U32(), "name": {"type": "string"}, "valid": {"type": "boolean"},
                        "flags": U32(), "mean_error_m": {"type": "number"}, "pose": pose_schema()
                    }
                }}
            }),
        )
    }
    fn write_json(&self, out: &mut Vec<u8>) {
        mocap_frame_json_bytes(self, out);
    }
    fn from_json_bytes(bytes: &[u8]) -> Result<Self, JsonError> {
        match typed::mocap_frame(bytes) {
            Some(frame) => Ok(frame),
            // Not the shape the fast path knows: the `Value` path says which field is wrong.
            None => {
                let value: Value = serde_json::from_slice(bytes).map_err(|e| err("", format!("not JSON: {e}")))?;
                Self::from_json(&value)
            }
        }
    }
}

/// Mocap frames parsed straight from their bytes (a replay reads millions). Accepts exactly
/// what `MocapFrame::from_json` accepts and gives the same frame (a test checks both on every
/// frame of a recording); anything else returns `None` for the `Value` path to report.
mod typed {
    use crate::{FixedName, MocapFrame, Pose, RigidBody, StageStamp, TraceHeader, MAX_RIGID_BODIES, MAX_STAGES};
    use serde::Deserialize;
    use std::borrow::Cow;

    /// A number or null (NaN and infinities are written as null; they read back as NaN).
    #[derive(Deserialize)]
    struct Number(Option<f64>);

    impl Number {
        fn value(&self) -> f64 {
            self.0.unwrap_or(f64::NAN)
        }
    }

    #[derive(Deserialize)]
    struct PoseJson {
        translation: [Number; 3],
        rotation_xyzw: [Number; 4],
    }

    #[derive(Deserialize)]
    struct StampJson<'a> {
        #[serde(borrow)]
        node: Cow<'a, str>,
        recv_ns: u64,
        send_ns: u64,
    }

    #[derive(Deserialize)]
    struct TraceJson<'a> {
        origin_seq: u64,
        capture_ns: u64,
        #[serde(borrow)]
        stamps: Vec<StampJson<'a>>,
    }

    #[derive(Deserialize)]
    struct BodyJson<'a> {
        id: u32,
        #[serde(borrow)]
        name: Cow<'a, str>,
        flags: u32,
        mean_error_m: Number,
        pose: PoseJson,
    }

    #[derive(Deserialize)]
    struct FrameJson<'a> {
        #[serde(borrow)]
        trace: TraceJson<'a>,
        frame_number: u64,
        #[serde(borrow)]
        bodies: Vec<BodyJson<'a>>,
    }

    fn pose(p: &PoseJson) -> Pose {
        Pose {
            translation: [p.translation[0].value(), p.translation[1].value(), p.translation[2].value()],
            rotation_xyzw: [
                p.rotation_xyzw[0].value(),
                p.rotation_xyzw[1].value(),
                p.rotation_xyzw[2].value(),
                p.rotation_xyzw[3].value(),
            ],
        }
    }

    pub(super) fn mocap_frame(bytes: &[u8]) -> Option<MocapFrame> {
        let parsed: FrameJson = serde_json::from_slice(bytes).ok()?;
        if parsed.bodies.len() > MAX_RIGID_BODIES || parsed.trace.stamps.len() > MAX_STAGES {
            return None;
        }
        let mut trace = TraceHeader::new(parsed.trace.origin_seq, parsed.trace.capture_ns);
        for stamp in &parsed.trace.stamps {
            trace.push_stamp(StageStamp {
                node: FixedName::new(&stamp.node),
                recv_ns: stamp.recv_ns,
                send_ns: stamp.send_ns,
            });
        }
        let mut frame = MocapFrame { trace, frame_number: parsed.frame_number, ..Default::default() };
        for (slot, body) in frame.bodies.iter_mut().zip(&parsed.bodies) {
            *slot = RigidBody {
                id: body.id,
                flags: body.flags,
                mean_error_m: body.mean_error_m.value() as f32,
                reserved: 0,
                name: FixedName::new(&body.name),
                pose: pose(&body.pose),
            };
        }
        frame.n_bodies = parsed.bodies.len() as u32;
        Some(frame)
    }
}

impl BusJson for ObjectPoseEstimate {
    fn to_json(&self) -> Value {
        json!({ "trace": trace_to_json(&self.trace), "object_id": self.object_id, "flags": self.flags,
                "available_ns": self.available_ns, "pose": pose_to_json(&self.pose) })
    }
    fn from_json(value: &Value) -> Result<Self, JsonError> {
        Ok(ObjectPoseEstimate {
            trace: trace_from_json(value)?,
            object_id: get_u32(value, "", "object_id")?,
            flags: get_u32(value, "", "flags")?,
            available_ns: get_u64(value, "", "available_ns")?,
            pose: pose_from_json(value, "", "pose")?,
        })
    }
    fn json_schema() -> Value {
        object_schema(
            "mpf.ObjectPoseEstimate.v2",
            json!({ "object_id": U32(), "flags": U32(), "available_ns": {"type": "integer", "minimum": 0}, "pose": pose_schema() }),
        )
    }
}

impl BusJson for HandInObject {
    fn to_json(&self) -> Value {
        json!({ "trace": trace_to_json(&self.trace), "object_id": self.object_id, "flags": self.flags,
                "object_pose_age_ns": self.object_pose_age_ns, "pose": pose_to_json(&self.pose) })
    }
    fn from_json(value: &Value) -> Result<Self, JsonError> {
        Ok(HandInObject {
            trace: trace_from_json(value)?,
            object_id: get_u32(value, "", "object_id")?,
            flags: get_u32(value, "", "flags")?,
            object_pose_age_ns: get_u64(value, "", "object_pose_age_ns")?,
            pose: pose_from_json(value, "", "pose")?,
        })
    }
    fn json_schema() -> Value {
        object_schema(
            "mpf.HandInObject.v1",
            json!({
                "object_id": U32(), "flags": U32(), "object_pose_age_ns": {"type": "integer", "minimum": 0},
                "pose": pose_schema()
            }),
        )
    }
}

fn candidate_to_json(c: &GraspCandidate) -> Value {
    json!({ "preshape": c.preshape, "cluster": c.cluster, "probability": c.probability,
            "wrist_pose": pose_to_json(&c.wrist_pose) })
}

fn candidate_from_json(obj: &Value, path: &str) -> Result<GraspCandidate, JsonError> {
    Ok(GraspCandidate {
        preshape: get_u32(obj, path, "preshape")?,
        cluster: get_u32(obj, path, "cluster")?,
        probability: get_f64(obj, path, "probability")? as f32,
        reserved: 0,
        wrist_pose: pose_from_json(obj, path, "wrist_pose")?,
    })
}

fn candidate_schema() -> Value {
    json!({ "type": "object", "required": ["preshape", "cluster", "probability", "wrist_pose"],
            "properties": { "preshape": U32(), "cluster": U32(), "probability": {"type": "number"},
                            "wrist_pose": pose_schema() } })
}

fn reach_to_json(r: &ReachState) -> Value {
    json!({ "flags": r.flags, "preshape": r.preshape, "preshape_confidence": r.preshape_confidence,
            "committed_preshape": r.committed_preshape, "cluster": r.cluster,
            "cluster_probability": r.cluster_probability, "flips": r.flips,
            "time_to_contact_s": r.time_to_contact_s, "reach_start_ns": r.reach_start_ns, "wrist_pose": pose_to_json(&r.wrist_pose) })
}

fn reach_from_json(value: &Value, path: &str) -> Result<ReachState, JsonError> {
    let f32_at = |key: &str| -> Result<f32, JsonError> {
        field(value, path, key)?.as_f64().map(|v| v as f32).ok_or_else(|| err(&sub(path, key), "expected a number"))
    };
    Ok(ReachState {
        flags: get_u32(value, path, "flags")?,
        preshape: get_u32(value, path, "preshape")?,
        preshape_confidence: f32_at("preshape_confidence")?,
        committed_preshape: get_u32(value, path, "committed_preshape")?,
        cluster: get_u32(value, path, "cluster")?,
        cluster_probability: f32_at("cluster_probability")?,
        flips: get_u32(value, path, "flips")?,
        // Absent in recordings made before the estimate existed.
        time_to_contact_s: match value.get("time_to_contact_s") {
            None => 0.0,
            Some(_) => f32_at("time_to_contact_s")?,
        },
        reach_start_ns: get_u64(value, path, "reach_start_ns")?,
        wrist_pose: pose_from_json(value, path, "wrist_pose")?,
    })
}

fn reach_schema() -> Value {
    json!({"type": "object",
    "required": ["flags", "preshape", "preshape_confidence", "committed_preshape", "cluster",
                 "cluster_probability", "flips", "reach_start_ns", "wrist_pose"],
    "properties": {
        "flags": U32(), "preshape": U32(), "preshape_confidence": {"type": "number"},
        "committed_preshape": U32(), "cluster": U32(), "cluster_probability": {"type": "number"},
        "flips": U32(), "time_to_contact_s": {"type": "number", "minimum": 0},
        "reach_start_ns": {"type": "integer", "minimum": 0}, "wrist_pose": pose_schema()
    }})
}

impl BusJson for GraspPrediction {
    fn to_json(&self) -> Value {
        let runner_ups: Vec<Value> = self.runner_ups.iter().map(candidate_to_json).collect();
        json!({ "trace": trace_to_json(&self.trace), "object_id": self.object_id, "flags": self.flags,
                "best": candidate_to_json(&self.best), "runner_ups": runner_ups,
                "reach": reach_to_json(&self.reach) })
    }
    fn from_json(value: &Value) -> Result<Self, JsonError> {
        let runner_ups_json = get_array(value, "", "runner_ups")?;
        if runner_ups_json.len() != MAX_RUNNER_UPS {
            return Err(err(
                "runner_ups",
                format!("expected {MAX_RUNNER_UPS} entries, found {}", runner_ups_json.len()),
            ));
        }
        let mut runner_ups = [GraspCandidate::default(); MAX_RUNNER_UPS];
        for (i, c) in runner_ups_json.iter().enumerate() {
            runner_ups[i] = candidate_from_json(c, &format!("runner_ups[{i}]"))?;
        }
        Ok(GraspPrediction {
            trace: trace_from_json(value)?,
            object_id: get_u32(value, "", "object_id")?,
            flags: get_u32(value, "", "flags")?,
            best: candidate_from_json(field(value, "", "best")?, "best")?,
            runner_ups,
            reach: reach_from_json(field(value, "", "reach")?, "reach")?,
        })
    }
    fn json_schema() -> Value {
        object_schema(
            "mpf.GraspPrediction.v2",
            json!({
                "object_id": U32(), "flags": U32(), "best": candidate_schema(),
                "runner_ups": {"type": "array", "items": candidate_schema(), "minItems": MAX_RUNNER_UPS, "maxItems": MAX_RUNNER_UPS},
                "reach": reach_schema()
            }),
        )
    }
}

impl BusJson for ControllerCommand {
    fn to_json(&self) -> Value {
        json!({ "trace": trace_to_json(&self.trace), "object_id": self.object_id, "preshape": self.preshape,
                "flags": self.flags, "pronation_rad": self.pronation_rad, "flexion_rad": self.flexion_rad,
                "wrist_target": pose_to_json(&self.wrist_target) })
    }
    fn from_json(value: &Value) -> Result<Self, JsonError> {
        Ok(ControllerCommand {
            trace: trace_from_json(value)?,
            object_id: get_u32(value, "", "object_id")?,
            preshape: get_u32(value, "", "preshape")?,
            flags: get_u32(value, "", "flags")?,
            reserved: 0,
            pronation_rad: get_f64(value, "", "pronation_rad")?,
            flexion_rad: get_f64(value, "", "flexion_rad")?,
            wrist_target: pose_from_json(value, "", "wrist_target")?,
        })
    }
    fn json_schema() -> Value {
        object_schema(
            "mpf.ControllerCommand.v1",
            json!({
                "object_id": U32(), "preshape": U32(), "flags": U32(),
                "pronation_rad": {"type": "number"}, "flexion_rad": {"type": "number"},
                "wrist_target": pose_schema()
            }),
        )
    }
}

impl BusJson for TrialAnnotation {
    fn to_json(&self) -> Value {
        json!({ "trace": trace_to_json(&self.trace), "trial": self.trial, "subject": self.subject,
                "object_id": self.object_id, "preshape": self.preshape, "grasp_id": self.grasp_id,
                "placement": self.placement, "rest_start_ns": self.rest_start_ns,
                "reach_start_ns": self.reach_start_ns, "contact_ns": self.contact_ns, "end_ns": self.end_ns,
                "object_yaw_rad": self.object_yaw_rad, "grasp_in_object": pose_to_json(&self.grasp_in_object),
                "object_in_world": pose_to_json(&self.object_in_world) })
    }
    fn from_json(value: &Value) -> Result<Self, JsonError> {
        Ok(TrialAnnotation {
            trace: trace_from_json(value)?,
            trial: get_u32(value, "", "trial")?,
            subject: get_u32(value, "", "subject")?,
            object_id: get_u32(value, "", "object_id")?,
            preshape: get_u32(value, "", "preshape")?,
            grasp_id: get_u32(value, "", "grasp_id")?,
            placement: get_u32(value, "", "placement")?,
            rest_start_ns: get_u64(value, "", "rest_start_ns")?,
            reach_start_ns: get_u64(value, "", "reach_start_ns")?,
            contact_ns: get_u64(value, "", "contact_ns")?,
            end_ns: get_u64(value, "", "end_ns")?,
            object_yaw_rad: get_f64(value, "", "object_yaw_rad")?,
            grasp_in_object: pose_from_json(value, "", "grasp_in_object")?,
            object_in_world: pose_from_json(value, "", "object_in_world")?,
        })
    }
    fn json_schema() -> Value {
        let ns = json!({"type": "integer", "minimum": 0});
        object_schema(
            "mpf.TrialAnnotation.v1",
            json!({
                "trial": U32(), "subject": U32(), "object_id": U32(), "preshape": U32(), "grasp_id": U32(),
                "placement": U32(), "rest_start_ns": ns, "reach_start_ns": ns, "contact_ns": ns, "end_ns": ns,
                "object_yaw_rad": {"type": "number"}, "grasp_in_object": pose_schema(), "object_in_world": pose_schema()
            }),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{flags, BusSample, TopicType, TopicTypeVisitor};

    fn sample_frame() -> MocapFrame {
        let mut frame = MocapFrame { trace: TraceHeader::new(42, 1_000), frame_number: 9, ..Default::default() };
        frame.trace.push_stamp(StageStamp { node: FixedName::new("source"), recv_ns: 1_000, send_ns: 1_500 });
        frame.bodies[0] = RigidBody {
            id: 1,
            flags: flags::VALID,
            mean_error_m: 0.0002,
            reserved: 0,
            name: FixedName::new("hand"),
            pose: Pose { translation: [0.1, 0.2, 0.3], rotation_xyzw: [0.0, 0.0, 0.0, 1.0] },
        };
        frame.n_bodies = 1;
        frame
    }

    #[test]
    fn mocap_frame_round_trips() {
        let frame = sample_frame();
        let back = MocapFrame::from_json(&frame.to_json()).unwrap();
        assert_eq!(back, frame);
    }

    struct RoundTripDefault;
    impl TopicTypeVisitor for RoundTripDefault {
        type Output = ();
        fn visit<T: BusSample>(self) {
            let value = T::default().to_json();
            let back = T::from_json(&value).unwrap();
            assert_eq!(back.to_json(), value);
            assert_eq!(T::json_schema()["title"], T::TOPIC_TYPE.type_name());
        }
    }

    #[test]
    fn every_type_round_trips_and_names_its_schema() {
        for t in TopicType::ALL {
            t.visit(RoundTripDefault);
        }
    }

    /// `from_json_bytes` against `from_json` of the parsed document: the same frame (compared
    /// by their JSON, as NaN is not equal to itself) or the same error.
    fn same_as_the_value_path(text: &str) {
        let by_value = serde_json::from_str::<Value>(text)
            .map_err(|e| err("", format!("not JSON: {e}")))
            .and_then(|v| MocapFrame::from_json(&v));
        let by_bytes = MocapFrame::from_json_bytes(text.as_bytes());
        match (by_value, by_bytes) {
            (Ok(a), Ok(b)) => {
                let (mut ja, mut jb) = (Vec::new(), Vec::new());
                a.write_json(&mut ja);
                b.write_json(&mut jb);
                assert_eq!(String::from_utf8(ja).unwrap(), String::from_utf8(jb).unwrap(), "{text}");
            }
            (Err(a), Err(b)) => assert_eq!(a, b, "{text}"),
            (a, b) => panic!("{text}: by value {a:?}, by bytes {b:?}"),
        }
    }

    #[test]
    fn frames_read_from_bytes_as_from_the_parsed_document() {
        let mut frame = sample_frame();
        frame.bodies[1] = RigidBody { id: 7, name: FixedName::new("obj\"quoted\""), ..frame.bodies[0] };
        frame.bodies[1].pose.translation[1] = f64::NAN;
        frame.bodies[1].mean_error_m = f32::NAN;
        frame.n_bodies = 2;
        let good = serde_json::to_string(&frame.to_json()).unwrap();
        same_as_the_value_path(&good);
        assert_eq!(MocapFrame::from_json_bytes(good.as_bytes()).unwrap().bodies[1].name, frame.bodies[1].name);
        let edits: [(&str, Value); 8] = [
            ("/bodies/0/id", json!(1u64 << 40)),
            ("/bodies/0/pose/translation", json!([1.0, 2.0])),
            ("/bodies/0/flags", json!(-1)),
            ("/frame_number", json!(1.5)),
            ("/trace/stamps", json!([{"node": "a", "recv_ns": 1}])),
            ("/bodies/0/name", json!(12)),
            ("/bodies/0/mean_error_m", json!(3)),
            ("/trace/origin_seq", json!("42")),
        ];
        for (pointer, value) in edits {
            let mut doc = frame.to_json();
            *doc.pointer_mut(pointer).unwrap() = value;
            same_as_the_value_path(&doc.to_string());
        }
        let mut doc = frame.to_json();
        doc["bodies"] = Value::Array(vec![doc["bodies"][0].clone(); MAX_RIGID_BODIES + 1]);
        same_as_the_value_path(&doc.to_string());
        let mut doc = frame.to_json();
        doc.as_object_mut().unwrap().insert("extra".into(), json!({"ignored": true}));
        same_as_the_value_path(&doc.to_string());
        doc.as_object_mut().unwrap().remove("bodies");
        same_as_the_value_path(&doc.to_string());
        for text in ["", "{", "[1, 2]", "null", "{\"trace\": 5}"] {
            same_as_the_value_path(text);
        }
    }

    #[test]
    fn errors_name_the_field_path() {
        let mut value = sample_frame().to_json();
        value["bodies"][0]["pose"]["translation"] = json!([1.0, 2.0]);
        let e = MocapFrame::from_json(&value).unwrap_err();
        assert_eq!(e.path, "bodies[0].pose.translation");
        let mut value = sample_frame().to_json();
        value.as_object_mut().unwrap().remove("frame_number");
        assert_eq!(MocapFrame::from_json(&value).unwrap_err().path, "frame_number");
    }

    #[test]
    fn nan_reads_back_as_nan_not_zero() {
        let mut frame = sample_frame();
        frame.bodies[0].pose.translation[0] = f64::NAN;
        let back = MocapFrame::from_json(&frame.to_json()).unwrap();
        assert!(back.bodies[0].pose.translation[0].is_nan());
        assert!(back.bodies[0].pose.validate().is_err());
    }
}

/// The bytes of a frame's JSON view written straight from the frame: the same bytes as
/// `serde_json::to_vec(&frame.to_json())` (keys in the same sorted order, `mean_error_m` widened
/// to f64 as the view does, NaN as null), without building the `Value` tree, which is most of
/// the cost of recording a frame (an import, a capture session).
pub fn mocap_frame_json_bytes(frame: &MocapFrame, out: &mut Vec<u8>) {
    #[derive(serde::Serialize)]
    struct PoseOut<'a> {
        rotation_xyzw: &'a [f64; 4],
        translation: &'a [f64; 3],
    }
    #[derive(serde::Serialize)]
    struct BodyOut<'a> {
        flags: u32,
        id: u32,
        mean_error_m: f64,
        name: String,
        pose: PoseOut<'a>,
        valid: bool,
    }
    #[derive(serde::Serialize)]
    struct StampOut {
        node: String,
        recv_ns: u64,
        send_ns: u64,
    }
    #[derive(serde::Serialize)]
    struct TraceOut {
        capture_ns: u64,
        origin_seq: u64,
        stamps: Vec<StampOut>,
    }
    #[derive(serde::Serialize)]
    struct FrameOut<'a> {
        bodies: Vec<BodyOut<'a>>,
        frame_number: u64,
        trace: TraceOut,
    }
    let view = FrameOut {
        bodies: frame
            .bodies()
            .iter()
            .map(|b| BodyOut {
                flags: b.flags,
                id: b.id,
                mean_error_m: f64::from(b.mean_error_m),
                name: b.name.as_string(),
                pose: PoseOut { rotation_xyzw: &b.pose.rotation_xyzw, translation: &b.pose.translation },
                valid: b.is_valid(),
            })
            .collect(),
        frame_number: frame.frame_number,
        trace: TraceOut {
            capture_ns: frame.trace.capture_ns,
            origin_seq: frame.trace.origin_seq,
            stamps: frame
                .trace
                .stamps()
                .iter()
                .map(|s| StampOut { node: s.node.as_string(), recv_ns: s.recv_ns, send_ns: s.send_ns })
                .collect(),
        },
    };
    serde_json::to_writer(out, &view).expect("a frame's view always serialises");
}

#[cfg(test)]
mod direct_bytes_tests {
    use super::*;
    use crate::{FixedName, RigidBody, StageStamp};

    #[test]
    fn a_frame_written_directly_is_byte_for_byte_its_json_view() {
        let mut frame = MocapFrame { frame_number: 77, n_bodies: 2, ..Default::default() };
        frame.trace = TraceHeader::new(5, 1_767_225_600_123_456_789);
        frame.trace.push_stamp(StageStamp { node: FixedName::new("source"), recv_ns: 3, send_ns: 4 });
        frame.bodies[0] = RigidBody {
            id: 1,
            flags: crate::flags::VALID,
            mean_error_m: 0.000_37,
            reserved: 0,
            name: FixedName::new("hand"),
            pose: Pose { translation: [0.1, -2.0, 1e-9], rotation_xyzw: [0.0, 0.0, 0.6, 0.8] },
        };
        frame.bodies[1] = RigidBody {
            id: 2,
            flags: 0,
            mean_error_m: f32::NAN,
            reserved: 0,
            name: FixedName::new("object"),
            pose: Pose { translation: [f64::NAN, 1.0, 3.25], rotation_xyzw: [0.0, 0.0, 0.0, 1.0] },
        };
        let mut direct = Vec::new();
        mocap_frame_json_bytes(&frame, &mut direct);
        assert_eq!(String::from_utf8(direct).unwrap(), serde_json::to_string(&frame.to_json()).unwrap());
    }
}
