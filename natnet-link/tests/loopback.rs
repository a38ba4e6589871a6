//! The client against the simulated server over real UDP sockets on loopback, in-process.

use bus_types::{FixedName, MocapFrame, Pose, RigidBody, SampleFlags, TraceHeader};
use natnet::Version;
use natnet_link::bodies::{BodyMap, BodySelection, FrameConverter};
use natnet_link::client::{host_now_ns, ClientConfig, NatNetClient, Transport};
use natnet_link::server::{rigid_body_model, SimServer, SimServerConfig};
use natnet_link::{Incoming, UpAxis};
use std::net::Ipv4Addr;
use std::time::{Duration, Instant};

fn mocap(i: u64) -> MocapFrame {
    let mut frame =
        MocapFrame { trace: TraceHeader::new(i, host_now_ns()), frame_number: i, n_bodies: 2, ..Default::default() };
    let angle = i as f64 * 0.01;
    let (s, c) = (angle / 2.0).sin_cos();
    frame.bodies[0] = RigidBody {
        id: 1,
        flags: SampleFlags::VALID,
        name: FixedName::new("hand"),
        pose: Pose { translation: [0.1 + i as f64 * 1e-3, -0.2, 0.3], rotation_xyzw: [0.0, 0.0, s, c] },
        ..Default::default()
    };
    frame.bodies[1] = RigidBody {
        id: 2,
        flags: if i % 50 == 7 { SampleFlags::empty() } else { SampleFlags::VALID },
        name: FixedName::new("object"),
        pose: Pose { translation: [0.5, 0.0, 0.0], rotation_xyzw: [0.0, 0.0, 0.0, 1.0] },
        ..Default::default()
    };
    frame
}

/// Streams `n` frames through a server and client of the given transport and version; returns
/// what the client converted.
fn stream(transport: Transport, version: Version, data_port: u16, n: u64) -> (Vec<MocapFrame>, Vec<MocapFrame>) {
    let (sent, received, _) = stream_with(transport, version, data_port, n, Pacing::default());
    (sent, received)
}

#[derive(Clone, Copy)]
struct Pacing {
    period: Duration,
    client_timeout: Duration,
    keepalive_every: Duration,
}

impl Default for Pacing {
    fn default() -> Self {
        Self {
            period: Duration::from_micros(500),
            client_timeout: Duration::from_secs(5),
            keepalive_every: Duration::from_secs(1),
        }
    }
}

fn stream_with(
    transport: Transport,
    version: Version,
    data_port: u16,
    n: u64,
    pacing: Pacing,
) -> (Vec<MocapFrame>, Vec<MocapFrame>, natnet_link::server::ServerCounts) {
    let model = rigid_body_model(&[("hand".into(), 1), ("object".into(), 2)]);
    let mut server = SimServer::bind(
        SimServerConfig {
            command_port: 0,
            transport,
            version,
            data_port,
            client_timeout: pacing.client_timeout,
            ..Default::default()
        },
        &model,
    )
    .unwrap();
    let port = server.command_addr().unwrap().port();
    let handle = std::thread::spawn(move || {
        let started = Instant::now();
        while !server.has_listeners() && started.elapsed() < Duration::from_secs(10) {
            server.poll().unwrap();
            std::thread::sleep(Duration::from_millis(1));
        }
        // Let the client finish asking for the model definitions.
        for _ in 0..50 {
            server.poll().unwrap();
            std::thread::sleep(Duration::from_millis(1));
        }
        let sent: Vec<MocapFrame> = (0..n).map(mocap).collect();
        for (i, m) in sent.iter().enumerate() {
            server.poll().unwrap();
            let frame = server.frame_for(m, 1000 + i as i32, host_now_ns());
            server.send(&frame).unwrap();
            std::thread::sleep(pacing.period);
        }
        (sent, server.counts())
    });
    let config = ClientConfig {
        server: Ipv4Addr::LOCALHOST,
        command_port: port,
        local_interface: Ipv4Addr::LOCALHOST,
        transport,
        data_port: Some(data_port),
        connect_timeout: Duration::from_secs(10),
        keepalive_every: pacing.keepalive_every,
        ..Default::default()
    };
    let mut client = NatNetClient::connect(&config).unwrap();
    assert_eq!(client.server_info().protocol_version, version);
    let selection = BodySelection(vec![("hand".into(), "hand".into()), ("object".into(), "object".into())]);
    let map = BodyMap::resolve(&selection, client.model()).unwrap();
    let mut converter = FrameConverter::new(map, UpAxis::Y, client.server_info().high_res_clock_frequency);
    let mut received = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(20);
    while (received.len() as u64) < n && Instant::now() < deadline && !handle.is_finished() {
        if let Some((Incoming::Frame(frame), at)) = client.recv(Duration::from_millis(50)).unwrap() {
            received.push(converter.convert(&frame, at));
        }
    }
    // Whatever is still in flight after the server finished.
    while let Some((message, at)) = client.recv(Duration::from_millis(100)).unwrap() {
        if let Incoming::Frame(frame) = message {
            received.push(converter.convert(&frame, at));
        }
    }
    client.disconnect();
    let (sent, counts) = handle.join().unwrap();
    assert_eq!(counts.frames_sent, n);
    assert_eq!(client.counts().rejected(), 0);
    (sent, received, counts)
}

fn assert_same(sent: &[MocapFrame], received: &[MocapFrame]) {
    assert_eq!(received.len(), sent.len(), "frames lost");
    for (s, r) in sent.iter().zip(received) {
        for (a, b) in s.bodies().iter().zip(r.bodies()) {
            assert_eq!(a.is_valid(), b.is_valid());
            if a.is_valid() {
                for k in 0..3 {
                    assert!((a.pose.translation[k] - b.pose.translation[k]).abs() < 1e-6);
                }
                let dot: f64 = (0..4).map(|k| a.pose.rotation_xyzw[k] * b.pose.rotation_xyzw[k]).sum();
                assert!(dot.abs() > 1.0 - 1e-6, "{:?} vs {:?}", a.pose, b.pose);
            }
        }
        // Capture time: the same host clock on both ends, so within the loopback delay.
        let skew = r.trace.capture_ns as i64 - s.trace.capture_ns as i64;
        assert!(skew.abs() < 5_000_000, "capture time off by {skew} ns");
    }
}

#[test]
fn unicast_4_1_streams_every_frame() {
    let (sent, received) = stream(Transport::Unicast, Version::V4_1, 0, 400);
    assert_same(&sent, &received);
}

#[test]
fn unicast_clients_stay_by_keepalives_and_are_dropped_without() {
    let pacing = Pacing {
        period: Duration::from_millis(4),
        client_timeout: Duration::from_millis(300),
        keepalive_every: Duration::from_millis(100),
    };
    let (sent, received, counts) = stream_with(Transport::Unicast, Version::V4_1, 0, 300, pacing);
    assert_same(&sent, &received);
    assert_eq!(counts.clients_dropped, 0);
    assert!(counts.keepalives >= 5, "{counts:?}");
    let silent = Pacing { keepalive_every: Duration::from_secs(60), ..pacing };
    let (sent, received, counts) = stream_with(Transport::Unicast, Version::V4_1, 0, 300, silent);
    assert_eq!(counts.clients_dropped, 1, "{counts:?}");
    assert!(
        received.len() < sent.len() / 2,
        "{} of {} frames after the client went silent",
        received.len(),
        sent.len()
    );
}

#[test]
fn unicast_3_1_streams_every_frame() {
    let (sent, received) = stream(Transport::Unicast, Version::new(3, 1, 0, 0), 0, 200);
    assert_same(&sent, &received);
}

#[test]
fn multicast_on_loopback_streams_every_frame() {
    let (sent, received) = stream(Transport::Multicast, Version::V4_1, 41511, 200);
    assert_same(&sent, &received);
}

#[test]
fn connecting_to_nothing_says_what_to_check() {
    let config = ClientConfig {
        command_port: 9, // discard: nothing answers
        local_interface: Ipv4Addr::LOCALHOST,
        connect_timeout: Duration::from_millis(600),
        ..Default::default()
    };
    let err = NatNetClient::connect(&config).unwrap_err().to_string();
    assert!(err.contains("no server info") && err.contains("streaming enabled"), "{err}");
}
