//! The live NatNet path end to end, in separate processes: natnet-sim streams a recording as
//! NatNet datagrams, mocap-source (`backend = "natnet"`) receives them, the logger records them.

use mpf_integration_tests::*;
use std::time::Duration;

/// Two UDP ports nothing is bound to right now.
fn free_ports() -> (u16, u16) {
    let a = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let b = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    (a.local_addr().unwrap().port(), b.local_addr().unwrap().port())
}

fn loopback(name: &str, transport: &str, version: &str, frames: u64) {
    let scratch = Scratch::new(name);
    let recording = workspace_root().join("recordings/small.mcap");
    let output = scratch.path.join("natnet.mcap");
    let (command_port, data_port) = free_ports();
    let pipeline = write_pipeline(
        &scratch.path,
        "natnet.toml",
        &format!(
            r#"
[nodes.motive]
kind = "natnet-sim"
[nodes.motive.config]
version = "{version}"
transport = "{transport}"
interface = "127.0.0.1"
command_port = {command_port}
data_port = {data_port}
feed = {{ backend = "replay", file = "{recording}", max_frames = {frames} }}

[nodes.source]
kind = "mocap-source"
[nodes.source.config]
backend = "natnet"
server = "127.0.0.1"
command_port = {command_port}
local_interface = "127.0.0.1"
transport = "{transport}"
data_port = {data_port}
bodies = {{ hand = "hand", object = "object" }}
idle_stop_s = 1.5

[nodes.logger]
kind = "logger"
inputs = {{ all = "*" }}
[nodes.logger.config]
file = "{output}"
"#,
            recording = recording.display(),
            output = output.display()
        ),
    );
    let mut command = mpf(&scratch.path.join("runs"));
    command.arg("run").arg(&pipeline).args(["--run-id", &run_id(name)]);
    let out = Running::spawn(command).wait(Duration::from_secs(90));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");

    let original = recording_io::read_recording(&recording, |_| true).unwrap();
    let logged = recording_io::read_recording(&output, |_| true).unwrap();
    let sent = messages_on(&original, "/rig/mocap");
    let received = messages_on(&logged, "/source/mocap");
    assert_eq!(received.len() as u64, frames, "every frame of the 240 Hz stream arrived ({transport} {version})");
    assert_eq!(logged.metadata["mpf.logger"]["total.gaps"], "0");
    let mut worst: f64 = 0.0;
    for (a, b) in sent.iter().zip(&received) {
        assert_eq!(a["frame_number"], b["frame_number"]);
        let (ab, bb) = (a["bodies"].as_array().unwrap(), b["bodies"].as_array().unwrap());
        assert_eq!(ab.len(), bb.len());
        for (x, y) in ab.iter().zip(bb) {
            assert_eq!(x["name"], y["name"]);
            assert_eq!(x["flags"], y["flags"], "tracked state kept");
            if x["flags"].as_u64().unwrap() & 1 == 0 {
                continue;
            }
            let num = |v: &serde_json::Value| v.as_f64().unwrap();
            for k in 0..3 {
                let d = (num(&x["pose"]["translation"][k]) - num(&y["pose"]["translation"][k])).abs();
                worst = worst.max(d);
            }
            let dot: f64 =
                (0..4).map(|k| num(&x["pose"]["rotation_xyzw"][k]) * num(&y["pose"]["rotation_xyzw"][k])).sum();
            assert!(dot.abs() > 1.0 - 1e-9, "rotation changed: {x} vs {y}");
        }
    }
    // float32 on the wire: a metre-scale coordinate keeps about 1e-7 m.
    assert!(worst < 1e-6, "largest translation difference {worst} m");
    // The capture times come from the mid-exposure ticks: 240 Hz spacing survives.
    let captures: Vec<f64> = received.iter().map(|f| f["trace"]["capture_ns"].as_f64().unwrap()).collect();
    let spacing: Vec<f64> = captures.windows(2).map(|w| w[1] - w[0]).collect();
    let mean = spacing.iter().sum::<f64>() / spacing.len() as f64;
    assert!((mean - 1e9 / 240.0).abs() < 1e5, "mean capture spacing {mean} ns");
}

#[test]
fn natnet_sim_to_natnet_source_unicast_4_1_loses_nothing() {
    loopback("nnuni", "unicast", "4.1", 1440);
}

#[test]
fn natnet_sim_to_natnet_source_multicast_3_1_loses_nothing() {
    loopback("nnmulti", "multicast", "3.1", 720);
}
