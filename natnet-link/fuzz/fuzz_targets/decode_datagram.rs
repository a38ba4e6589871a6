//! Any datagram, decoded as every supported bitstream version and, when it decodes as a frame,
//! converted into a mocap frame: never a panic, and nothing invalid marked VALID.
#![no_main]

use libfuzzer_sys::fuzz_target;
use natnet_link::bodies::{BodyMap, BodySelection, FrameConverter};
use natnet_link::natnet::Version;
use natnet_link::server::rigid_body_model;
use natnet_link::{Incoming, StreamDecoder, UpAxis};

fuzz_target!(|data: &[u8]| {
    let _ = natnet_link::wire::decode_server_info(data);
    let model = rigid_body_model(&[("hand".into(), 1), ("object".into(), 2)]);
    let selection = BodySelection(vec![("hand".into(), "hand".into()), ("object".into(), "object".into())]);
    let map = BodyMap::resolve(&selection, &model).expect("the selection matches the model");
    for version in [(3, 0), (3, 1), (4, 0), (4, 1), (4, 2)] {
        let mut decoder = StreamDecoder::new(Version::new(version.0, version.1, 0, 0)).expect("supported");
        match decoder.decode(data) {
            Ok(Incoming::Frame(frame)) => {
                let mut converter = FrameConverter::new(map.clone(), UpAxis::Y, 10_000_000);
                let mocap = converter.convert(&frame, 1_000_000_000);
                for body in mocap.bodies() {
                    if body.is_valid() {
                        body.pose.validate().expect("a VALID body has a finite unit pose");
                    }
                }
            }
            Ok(Incoming::ModelDef(model)) => {
                let _ = BodyMap::resolve(&selection, &model);
            }
            Ok(_) => {}
            Err(_) => assert!(decoder.counts().rejected() == 1),
        }
    }
});
