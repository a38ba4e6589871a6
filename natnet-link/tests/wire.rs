//! Byte-exact NatNet packets built here, independently of the decoder, in the 3.1 and 4.1
//! layouts; and what happens to truncated, oversized and garbage datagrams.

use natnet::Version;
use natnet_link::wire::{layout_for, StreamDecoder, WireError, MAX_DATAGRAM};
use natnet_link::Incoming;

/// A little-endian packet writer.
#[derive(Default)]
struct Le(Vec<u8>);

impl Le {
    fn i32(&mut self, v: i32) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn u16(&mut self, v: u16) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn i16(&mut self, v: i16) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn u32(&mut self, v: u32) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn u64(&mut self, v: u64) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn f32(&mut self, v: f32) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn f64(&mut self, v: f64) -> &mut Self {
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn cstr(&mut self, s: &str) -> &mut Self {
        self.0.extend_from_slice(s.as_bytes());
        self.0.push(0);
        self
    }
    fn bytes(&mut self, b: &[u8]) -> &mut Self {
        self.0.extend_from_slice(b);
        self
    }
}

const HAND: (i32, [f32; 3], [f32; 4]) = (1, [0.25, 1.125, -0.5], [0.0, 0.6, 0.0, 0.8]);
const MUG: (i32, [f32; 3], [f32; 4]) = (2, [0.5, 0.75, 0.125], [0.0, 0.0, 0.0, 1.0]);

fn rigid_body(w: &mut Le, (id, p, q): (i32, [f32; 3], [f32; 4]), tracked: bool) {
    w.i32(id).f32(p[0]).f32(p[1]).f32(p[2]).f32(q[0]).f32(q[1]).f32(q[2]).f32(q[3]).f32(0.0004).i16(i16::from(tracked));
}

/// A section: in 4.1 the count is followed by the byte size of the entries.
fn section(w: &mut Le, sized: bool, count: i32, entries: &[u8]) {
    w.i32(count);
    if sized {
        w.i32(entries.len() as i32);
    }
    w.bytes(entries);
}

/// A frame with a marker set, one legacy marker, two rigid bodies (the mug untracked), one
/// labeled marker and the timing suffix, laid out for 3.1 (`sized = false`) or 4.1.
fn frame_packet(sized: bool) -> Vec<u8> {
    let mut p = Le::default();
    p.i32(4242);
    let mut sets = Le::default();
    sets.cstr("all").i32(2).f32(1.0).f32(2.0).f32(3.0).f32(4.0).f32(5.0).f32(6.0);
    section(&mut p, sized, 1, &sets.0);
    let mut other = Le::default();
    other.f32(7.0).f32(8.0).f32(9.0);
    section(&mut p, sized, 1, &other.0);
    let mut bodies = Le::default();
    rigid_body(&mut bodies, HAND, true);
    rigid_body(&mut bodies, MUG, false);
    section(&mut p, sized, 2, &bodies.0);
    section(&mut p, sized, 0, &[]); // skeletons
    if sized {
        section(&mut p, sized, 0, &[]); // assets (4.1+)
    }
    let mut labeled = Le::default();
    labeled.i32(65537).f32(0.1).f32(0.2).f32(0.3).f32(0.014).i16(0).f32(0.0002);
    section(&mut p, sized, 1, &labeled.0);
    section(&mut p, sized, 0, &[]); // force plates
    section(&mut p, sized, 0, &[]); // devices
    p.u32(0x0102_0304).u32(0).f64(12.5).u64(125_000_000).u64(125_020_000).u64(125_040_000);
    if sized {
        p.u32(1_700_000_000).u32(123);
    }
    p.i16(0).i32(0);
    let mut d = Le::default();
    d.u16(7).u16(p.0.len() as u16).bytes(&p.0);
    d.0
}

fn check_frame(version: Version, packet: &[u8]) {
    let mut decoder = StreamDecoder::new(version).unwrap();
    let Ok(Incoming::Frame(frame)) = decoder.decode(packet) else {
        panic!("{version}: {:?}", decoder.decode(packet));
    };
    assert_eq!(frame.frame_number, 4242);
    assert_eq!(frame.marker_sets.len(), 1);
    assert_eq!(frame.marker_sets[0].name, "all");
    assert_eq!(frame.marker_sets[0].markers, vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]);
    assert_eq!(frame.other_markers, vec![[7.0, 8.0, 9.0]]);
    assert_eq!(frame.rigid_bodies.len(), 2);
    let hand = &frame.rigid_bodies[0];
    assert_eq!((hand.id, hand.position, hand.orientation), HAND);
    assert!(hand.tracking_valid());
    assert_eq!(hand.mean_marker_error, 0.0004);
    assert!(!frame.rigid_bodies[1].tracking_valid());
    assert_eq!(frame.labeled_markers.len(), 1);
    assert_eq!(frame.labeled_markers[0].id, 65537);
    assert_eq!(frame.labeled_markers[0].residual, 0.0002);
    assert_eq!(frame.timing.timecode, 0x0102_0304);
    assert_eq!(frame.timing.timestamp, 12.5);
    assert_eq!(
        (frame.timing.camera_mid_exposure, frame.timing.camera_data_received, frame.timing.transmit),
        (125_000_000, 125_020_000, 125_040_000)
    );
    if version.at_least(4, 1) {
        assert_eq!(frame.timing.precision_timestamp_secs, 1_700_000_000);
        assert_eq!(frame.timing.precision_timestamp_fractional_secs, 123);
    }
    assert_eq!(decoder.counts().frames, 1);
}

#[test]
fn frames_of_3_1_and_4_1_decode_field_by_field() {
    check_frame(Version::new(3, 1, 0, 0), &frame_packet(false));
    check_frame(Version::new(4, 1, 0, 0), &frame_packet(true));
    // 4.2 and 4.3 frames are laid out like 4.1.
    check_frame(Version::new(4, 3, 0, 0), &frame_packet(true));
    assert_eq!(layout_for(Version::new(4, 2, 0, 0)).unwrap(), Version::new(4, 1, 0, 0));
    assert!(layout_for(Version::new(2, 9, 0, 0)).unwrap_err().to_string().contains("not supported"));
}

#[test]
fn payload_sizes_match_the_reference_formula() {
    // Only rigid bodies: 78 + 38 N bytes (3.x / 4.0), 122 + 38 N (4.1+).
    let server = natnet::SyntheticServer::new(Version::new(3, 1, 0, 0), 10_000_000);
    let body = natnet::PlannedBody::tracked(1, [0.0; 3], [0.0, 0.0, 0.0, 1.0]);
    assert_eq!(server.datagram(1, 0.0, &[body, body]).unwrap().len() - 4, 78 + 2 * 38);
    let server = natnet::SyntheticServer::new(Version::V4_1, 10_000_000);
    assert_eq!(server.datagram(1, 0.0, &[body, body, body]).unwrap().len() - 4, 122 + 3 * 38);
}

#[test]
fn the_wrong_layout_is_rejected_not_misread() {
    let mut decoder = StreamDecoder::new(Version::new(3, 1, 0, 0)).unwrap();
    assert!(decoder.decode(&frame_packet(true)).is_err());
    let mut decoder = StreamDecoder::new(Version::V4_1).unwrap();
    assert!(decoder.decode(&frame_packet(false)).is_err());
}

#[test]
fn every_truncation_is_counted_and_skipped() {
    for (version, packet) in [(Version::new(3, 1, 0, 0), frame_packet(false)), (Version::V4_1, frame_packet(true))] {
        let mut decoder = StreamDecoder::new(version).unwrap();
        for cut in 0..packet.len() {
            let result = decoder.decode(&packet[..cut]);
            assert!(
                matches!(result, Err(WireError::Truncated { .. }) | Err(WireError::Malformed { .. })),
                "{version} cut at {cut}: {result:?}"
            );
        }
        let counts = decoder.counts();
        assert_eq!(counts.rejected(), packet.len() as u64);
        assert_eq!(counts.frames, 0);
        assert!(counts.truncated > 0);
    }
}

#[test]
fn oversized_trailing_and_garbage_datagrams_are_skipped() {
    let mut decoder = StreamDecoder::new(Version::V4_1).unwrap();
    assert!(matches!(decoder.decode(&vec![7u8; MAX_DATAGRAM + 1]), Err(WireError::Oversized { .. })));
    let mut trailing = frame_packet(true);
    trailing.extend_from_slice(&[0xAB; 9]);
    assert!(matches!(decoder.decode(&trailing), Err(WireError::Malformed { .. })));
    let mut bad_end = frame_packet(true);
    let n = bad_end.len();
    bad_end[n - 4..].copy_from_slice(&1i32.to_le_bytes());
    assert!(decoder.decode(&bad_end).is_err());
    // A huge rigid-body count is refused before anything is allocated.
    let mut huge = Le::default();
    huge.u16(7).u16(0).i32(1).i32(0).i32(0).i32(0).i32(0).i32(i32::MAX).i32(38);
    assert!(decoder.decode(&huge.0).is_err());
    // Pseudo-random garbage, with valid and invalid message ids: never a panic, never a frame.
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let (mut garbage_rejected, mut forced_frames) = (0u64, 0u64);
    for len in 0..2000usize {
        let mut bytes = Vec::with_capacity(len);
        for _ in 0..len {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            bytes.push(state as u8);
        }
        let forced = len >= 2 && len % 2 == 0;
        if forced {
            bytes[0] = [1, 5, 7][(len / 2) % 3];
            bytes[1] = 0;
        }
        match decoder.decode(&bytes) {
            Ok(Incoming::Frame(_)) => panic!("garbage of {len} bytes decoded as a frame"),
            Ok(Incoming::ModelDef(_)) if len > 8 => panic!("garbage of {len} bytes decoded as model definitions"),
            Err(_) => garbage_rejected += 1,
            Ok(_) => {}
        }
        forced_frames += u64::from(forced && bytes[0] == 7);
    }
    assert!(garbage_rejected >= forced_frames, "{garbage_rejected} rejected, {forced_frames} forced frame ids");
}

#[test]
fn model_definitions_and_server_info_round_trip() {
    let model = natnet_link::server::rigid_body_model(&[("hand".into(), 1), ("object".into(), 2)]);
    for version in [Version::new(3, 1, 0, 0), Version::new(4, 0, 0, 0), Version::V4_1] {
        let mut decoder = StreamDecoder::new(version).unwrap();
        let Ok(Incoming::ModelDef(decoded)) = decoder.decode(&model.to_datagram(version).unwrap()) else {
            panic!("{version}");
        };
        assert_eq!(decoded.rigid_bodies().collect::<Vec<_>>(), vec![("hand", 1), ("object", 2)]);
    }
    // Server info: 279 bytes of payload, by hand.
    let mut p = Le::default();
    let mut name = [0u8; 256];
    name[..6].copy_from_slice(b"Motive");
    p.bytes(&name)
        .bytes(&[3, 1, 2, 1])
        .bytes(&[4, 1, 0, 0])
        .u64(10_000_000)
        .u16(1511)
        .bytes(&[1])
        .bytes(&[239, 255, 42, 99]);
    assert_eq!(p.0.len(), 279);
    let mut d = Le::default();
    d.u16(1).u16(279).bytes(&p.0);
    let info = natnet_link::wire::decode_server_info(&d.0).unwrap();
    assert_eq!(info.application_name, "Motive");
    assert_eq!(info.protocol_version, Version::V4_1);
    assert_eq!(info.high_res_clock_frequency, 10_000_000);
    assert_eq!((info.connection.data_port, info.connection.multicast), (1511, true));
    assert_eq!(info.connection.multicast_group, [239, 255, 42, 99]);
    assert!(natnet_link::wire::decode_server_info(&d.0[..100]).is_err());
}

/// With `MPF_WRITE_FUZZ_SEEDS=1`, writes the packets above as the fuzzer's seed corpus
/// (`natnet-link/fuzz/seeds/`, committed).
#[test]
fn write_fuzz_seeds() {
    if std::env::var_os("MPF_WRITE_FUZZ_SEEDS").is_none() {
        return;
    }
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/seeds");
    std::fs::create_dir_all(&dir).unwrap();
    let model = natnet_link::server::rigid_body_model(&[("hand".into(), 1), ("object".into(), 2)]);
    let seeds = [
        ("frame-3.1", frame_packet(false)),
        ("frame-4.1", frame_packet(true)),
        ("modeldef-3.1", model.to_datagram(Version::new(3, 1, 0, 0)).unwrap()),
        ("modeldef-4.1", model.to_datagram(Version::V4_1).unwrap()),
    ];
    for (name, bytes) in seeds {
        std::fs::write(dir.join(name), bytes).unwrap();
    }
}
