use super::*;
use crate::{
    BusSample, FixedName, Pose, RigidBody, SampleFlags, StageStamp, TopicType, TopicTypeVisitor, TraceHeader,
    MAX_RIGID_BODIES,
};

fn sample_frame() -> MocapFrame {
    let mut frame = MocapFrame { trace: TraceHeader::new(42, 1_000), frame_number: 9, ..Default::default() };
    frame.trace.push_stamp(StageStamp { node: FixedName::new("source"), recv_ns: 1_000, send_ns: 1_500 });
    frame.bodies[0] = RigidBody {
        id: 1,
        flags: SampleFlags::VALID,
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
        .map_err(|e| JsonError { path: String::new(), message: format!("not JSON: {e}") })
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

/// A sample of any type with every byte drawn at random (names that are not UTF-8, NaNs,
/// counts past the arrays): what a foreign or corrupt writer could hand over. Every third
/// sample draws small bytes, so counts fall inside the arrays and filled prefixes are exercised.
fn random_sample<T: BusSample>(rng: &mut seeded::Rng, index: usize) -> T {
    let mut sample = T::default();
    for byte in bytemuck::bytes_of_mut(&mut sample) {
        let drawn = rng.next_u64() as u8;
        *byte = if index.is_multiple_of(3) || drawn >= 200 { drawn } else { drawn % 4 };
    }
    sample
}

fn edited_documents(value: &Value) -> Vec<String> {
    fn leaves(value: &Value, at: String, out: &mut Vec<String>) {
        if !at.is_empty() {
            out.push(at.clone());
        }
        match value {
            Value::Object(map) => map.iter().for_each(|(k, v)| leaves(v, format!("{at}/{k}"), out)),
            Value::Array(items) => items.iter().enumerate().for_each(|(i, v)| leaves(v, format!("{at}/{i}"), out)),
            _ => {}
        }
    }
    let mut pointers = Vec::new();
    leaves(value, String::new(), &mut pointers);
    let bad = [json!("x"), json!(-1), json!(1.5), Value::Null, json!(1u64 << 40), json!([]), json!({})];
    let mut documents = Vec::new();
    for pointer in pointers {
        for replacement in &bad {
            let mut doc = value.clone();
            *doc.pointer_mut(&pointer).unwrap() = replacement.clone();
            documents.push(doc.to_string());
        }
        let (parent, key) = pointer.rsplit_once('/').unwrap();
        let mut doc = value.clone();
        if let Some(Value::Object(map)) = doc.pointer_mut(parent) {
            map.remove(key);
            documents.push(doc.to_string());
        }
    }
    documents
}

struct ViewsAgree;
impl TopicTypeVisitor for ViewsAgree {
    type Output = ();
    fn visit<T: BusSample>(self) {
        let mut rng = seeded::Rng::derive(16, T::TOPIC_TYPE.name(), 0);
        for index in 0..200 {
            let sample: T = random_sample(&mut rng, index);
            let tree = sample.to_json();
            let mut direct = Vec::new();
            sample.write_json(&mut direct);
            assert_eq!(direct, serde_json::to_vec(&tree).unwrap(), "{}", T::TOPIC_TYPE);
            let mut documents = vec![String::from_utf8(direct).unwrap()];
            if index < 2 {
                documents.extend(edited_documents(&tree));
            }
            for text in documents {
                let by_value = serde_json::from_str::<Value>(&text)
                    .map_err(|e| JsonError { path: String::new(), message: format!("not JSON: {e}") })
                    .and_then(|v| T::from_json(&v));
                let by_bytes = T::from_json_bytes(text.as_bytes());
                match (by_value, by_bytes) {
                    // Compared as bytes: NaN is not equal to itself.
                    (Ok(a), Ok(b)) => assert_eq!(bytemuck::bytes_of(&a), bytemuck::bytes_of(&b), "{text}"),
                    (Err(a), Err(b)) => assert_eq!(a, b, "{text}"),
                    (a, b) => panic!("{text}: by value {a:?}, by bytes {b:?}"),
                }
            }
        }
    }
}

/// Every type's three ways agree on random and on broken documents: the bytes written straight
/// from a sample are the value tree's, and the bytes read straight into a sample give what
/// reading the parsed document gives, sample or error.
#[test]
fn the_direct_paths_agree_with_the_value_tree() {
    for t in TopicType::ALL {
        t.visit(ViewsAgree);
    }
}

struct PinnedView;
impl TopicTypeVisitor for PinnedView {
    type Output = String;
    fn visit<T: BusSample>(self) -> String {
        let mut text = serde_json::to_string(&T::json_schema()).unwrap();
        let mut rng = seeded::Rng::derive(16, T::TOPIC_TYPE.name(), 1);
        for index in 0..3 {
            let mut line = Vec::new();
            random_sample::<T>(&mut rng, index).write_json(&mut line);
            text.push('\n');
            text.push_str(&String::from_utf8(line).unwrap());
        }
        text + "\n"
    }
}

/// The schemas and the JSON of recorded samples are a file format (MCAP channels hold both):
/// pinned byte for byte in `bus-types/tests/views/`. After a deliberate change, rerun with
/// `MPF_BLESS=1` and bump the type's version.
#[test]
fn schemas_and_sample_json_are_pinned() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/views");
    for t in TopicType::ALL {
        let path = dir.join(format!("{}.json", t.type_name()));
        let now = t.visit(PinnedView);
        if std::env::var_os("MPF_BLESS").is_some() {
            std::fs::create_dir_all(&dir).unwrap();
            std::fs::write(&path, &now).unwrap();
        }
        let pinned = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert!(pinned == now, "{t}'s JSON view changed from {}", path.display());
    }
}

/// The protobuf view is pinned beside it: `<type>.pb.hex` holds the schema (a
/// `FileDescriptorSet`) and the same three samples, each line hex. `tests/python/check_proto.py`
/// decodes them with Google's protobuf and compares them with the JSON view's lines.
#[test]
fn protobuf_schemas_and_samples_are_pinned() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/views");
    for t in TopicType::ALL {
        let path = dir.join(format!("{}.pb.hex", t.type_name()));
        let now = t.visit(PinnedProto);
        if std::env::var_os("MPF_BLESS").is_some() {
            std::fs::write(&path, &now).unwrap();
        }
        let pinned = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert!(pinned == now, "{t}'s protobuf view changed from {}", path.display());
    }
}

struct PinnedProto;
impl TopicTypeVisitor for PinnedProto {
    type Output = String;
    fn visit<T: BusSample>(self) -> String {
        let hex = |bytes: &[u8]| bytes.iter().map(|b| format!("{b:02x}")).collect::<String>();
        let mut text = hex(&T::proto_schema());
        let mut rng = seeded::Rng::derive(16, T::TOPIC_TYPE.name(), 1);
        for index in 0..3 {
            let mut message = Vec::new();
            crate::BusProto::write_proto(&random_sample::<T>(&mut rng, index), &mut message);
            text.push('\n');
            text.push_str(&hex(&message));
        }
        text + "\n"
    }
}

#[test]
fn a_null_reach_confidence_reads_as_nan_as_every_other_number_does() {
    let mut value = GraspPrediction::default().to_json();
    value["reach"]["preshape_confidence"] = Value::Null;
    assert!(GraspPrediction::from_json(&value).unwrap().reach.preshape_confidence.is_nan());
    value["reach"].as_object_mut().unwrap().remove("time_to_contact_s");
    assert_eq!(GraspPrediction::from_json(&value).unwrap().reach.time_to_contact_s, 0.0);
}

#[test]
fn every_number_reads_back_as_the_exact_value_it_was_written_from() {
    // serde_json's default parser reads 0.10260604299770061 one ulp off (it came from a
    // recorded take); a replay must give the bits the logger saw.
    let mut frame = sample_frame();
    frame.bodies[0].pose.translation = [0.2819077862357725, 0.10260604299770061, -8.958638773e-5];
    let mut bytes = Vec::new();
    frame.write_json(&mut bytes);
    let back = MocapFrame::from_json_bytes(&bytes).unwrap();
    let bits = |p: &Pose| p.translation.map(f64::to_bits);
    assert_eq!(bits(&back.bodies[0].pose), bits(&frame.bodies[0].pose));
    let via_value = MocapFrame::from_json(&serde_json::from_slice(&bytes).unwrap()).unwrap();
    assert_eq!(bits(&via_value.bodies[0].pose), bits(&frame.bodies[0].pose));
}

mod protobuf {
    use super::*;
    use crate::{BusProto, ProtoError};

    /// A sample of every type with every field set, NaN and -0.0 among them.
    struct RoundTrip;
    impl TopicTypeVisitor for RoundTrip {
        type Output = ();
        fn visit<T: BusSample>(self) {
            // The JSON view of counting bytes, made valid, as the layout test builds it.
            let mut bytes = vec![0u8; core::mem::size_of::<T>()];
            for (i, b) in bytes.iter_mut().enumerate() {
                *b = (i % 251) as u8 + 1;
            }
            let raw: T = *bytemuck::from_bytes(&bytes);
            let mut json = raw.to_json();
            tidy(&mut json);
            let sample = T::from_json(&json).unwrap_or_else(|e| panic!("{}: {e}", T::TOPIC_TYPE));
            let mut encoded = Vec::new();
            sample.write_proto(&mut encoded);
            let back = T::from_proto(&encoded).unwrap_or_else(|e| panic!("{}: {e}", T::TOPIC_TYPE));
            assert_eq!(bytemuck::bytes_of(&back), bytemuck::bytes_of(&sample), "{}: bit for bit", T::TOPIC_TYPE);
            // Smaller than its JSON view.
            let mut text = Vec::new();
            sample.write_json(&mut text);
            assert!(
                encoded.len() < text.len(),
                "{}: {} bytes against JSON's {}",
                T::TOPIC_TYPE,
                encoded.len(),
                text.len()
            );
            // A default sample is an empty message.
            let mut empty = Vec::new();
            T::default().write_proto(&mut empty);
            assert_eq!(bytemuck::bytes_of(&T::from_proto(&empty).unwrap()), bytemuck::bytes_of(&T::default()));
            // Cut anywhere inside, it is an error, never a panic.
            for cut in 1..encoded.len() {
                let _ = T::from_proto(&encoded[..cut]);
            }
        }
    }

    fn tidy(value: &mut serde_json::Value) {
        match value {
            serde_json::Value::Object(map) => {
                for key in ["name", "node"] {
                    if let Some(serde_json::Value::String(s)) = map.get_mut(key) {
                        *s = "hand".into();
                    }
                }
                for key in ["bodies", "stamps"] {
                    if let Some(serde_json::Value::Array(items)) = map.get_mut(key) {
                        items.truncate(3);
                    }
                }
                map.values_mut().for_each(tidy);
            }
            serde_json::Value::Array(items) => items.iter_mut().for_each(tidy),
            _ => {}
        }
    }

    #[test]
    fn every_type_round_trips_bit_for_bit() {
        for ty in TopicType::ALL {
            ty.visit(RoundTrip);
        }
    }

    #[test]
    fn nan_and_negative_zero_keep_their_bits() {
        let mut frame = sample_frame();
        frame.bodies[0].pose.translation = [f64::NAN, -0.0, 0.0];
        let mut encoded = Vec::new();
        frame.write_proto(&mut encoded);
        let back = MocapFrame::from_proto(&encoded).unwrap();
        let bits = back.bodies[0].pose.translation.map(f64::to_bits);
        assert_eq!(bits, frame.bodies[0].pose.translation.map(f64::to_bits));
    }

    #[test]
    fn a_wrong_message_names_the_field_and_unknown_fields_are_skipped() {
        // Field 3 (bodies) carries a body whose field 1 (id) has the wrong wire type.
        let bad = [0x1a, 0x02, 0x0d, 0x00];
        let e: ProtoError = MocapFrame::from_proto(&bad).unwrap_err();
        assert!(e.path == "bodies.id" && e.to_string().contains("wire type"), "{e}");
        // Nine bodies where a frame holds eight.
        let mut nine = Vec::new();
        for _ in 0..9 {
            nine.extend_from_slice(&[0x1a, 0x02, 0x08, 0x01]);
        }
        let e = MocapFrame::from_proto(&nine).unwrap_err();
        assert!(e.to_string().contains("more than 8 bodies"), "{e}");
        // A field a newer writer added (number 15, a varint) is skipped.
        let mut newer = Vec::new();
        sample_frame().write_proto(&mut newer);
        newer.extend_from_slice(&[0x78, 0x05]);
        assert_eq!(MocapFrame::from_proto(&newer).unwrap(), sample_frame());
    }

    #[test]
    fn the_schema_is_a_descriptor_set_naming_every_field() {
        use prost::Message;
        for ty in TopicType::ALL {
            let set = prost_types::FileDescriptorSet::decode(ty.proto_schema().as_slice()).unwrap();
            let file = &set.file[0];
            let (package, message) =
                ty.proto_name().rsplit_once('.').map(|(p, m)| (p.to_string(), m.to_string())).unwrap();
            assert_eq!(file.package.as_deref(), Some(package.as_str()));
            let top = file.message_type.iter().find(|m| m.name.as_deref() == Some(message.as_str())).unwrap();
            let schema = ty.json_schema();
            for key in schema["properties"].as_object().unwrap().keys() {
                assert!(
                    top.field.iter().any(|f| f.name.as_deref() == Some(key.as_str())),
                    "{ty}: `{key}` in the schema"
                );
            }
            // Every message a field names is in the file.
            for m in &file.message_type {
                for f in &m.field {
                    if let Some(name) = &f.type_name {
                        let short = name.rsplit('.').next().unwrap();
                        assert!(file.message_type.iter().any(|m| m.name.as_deref() == Some(short)), "{name}");
                    }
                }
            }
            assert_eq!(TopicType::from_name(&ty.proto_name()), Some(ty));
        }
    }
}
