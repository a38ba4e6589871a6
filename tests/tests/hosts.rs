//! One graph on two hosts: two network namespaces joined by a veth pair, made by the test.
//! Network namespaces share /dev/shm, so each host's part gets a bus domain of its own
//! (`<run-id>-<host>`) and nothing crosses but Zenoh.

use mpf_integration_tests::*;
use std::process::Command;
use std::time::Duration;

/// Two network namespaces with a veth pair between them, removed on drop.
struct TwoHosts {
    names: [String; 2],
    addresses: [String; 2],
}

fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip").args(args).output().map_err(|e| format!("ip {}: {e}", args.join(" ")))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!("ip {}: {}", args.join(" "), String::from_utf8_lossy(&out.stderr).trim()))
    }
}

impl TwoHosts {
    fn make() -> Result<Self, String> {
        let tag = std::process::id() % 100_000;
        let subnet = 10 + std::process::id() % 200;
        let names = [format!("mpfa{tag}"), format!("mpfb{tag}")];
        let addresses = [format!("10.213.{subnet}.1"), format!("10.213.{subnet}.2")];
        let hosts = TwoHosts { names: names.clone(), addresses: addresses.clone() };
        let (veth_a, veth_b) = (format!("va{tag}"), format!("vb{tag}"));
        ip(&["netns", "add", &names[0]])?;
        ip(&["netns", "add", &names[1]])?;
        ip(&["link", "add", &veth_a, "type", "veth", "peer", "name", &veth_b])?;
        for (ns, veth, address) in [(&names[0], &veth_a, &addresses[0]), (&names[1], &veth_b, &addresses[1])] {
            ip(&["link", "set", veth, "netns", ns])?;
            ip(&["-n", ns, "addr", "add", &format!("{address}/24"), "dev", veth])?;
            ip(&["-n", ns, "link", "set", veth, "up"])?;
            ip(&["-n", ns, "link", "set", "lo", "up"])?;
        }
        Ok(hosts)
    }

    /// `mpf` run inside host `i`'s namespace.
    fn mpf(&self, i: usize, run_root: &std::path::Path) -> Command {
        let plain = mpf(run_root);
        let mut command = Command::new("ip");
        command.args(["netns", "exec", &self.names[i]]).arg(plain.get_program()).args(plain.get_args());
        for (key, value) in plain.get_envs() {
            match value {
                Some(value) => command.env(key, value),
                None => command.env_remove(key),
            };
        }
        command.current_dir(workspace_root());
        command
    }
}

impl Drop for TwoHosts {
    fn drop(&mut self) {
        for name in &self.names {
            let _ = ip(&["netns", "del", name]);
        }
    }
}

#[test]
fn the_prediction_graph_split_over_two_hosts_loses_nothing_and_reports_a_peer_that_leaves() {
    let hosts = match TwoHosts::make() {
        Ok(hosts) => hosts,
        Err(e) => {
            eprintln!("SKIPPED: cannot make two network namespaces here ({e}); this test needs root and iproute2");
            return;
        }
    };
    let scratch = Scratch::new("hosts");
    // 120 Hz: this is the debug build, and iceoryx2's Zenoh carrier drops what does not fit its
    // 64-sample inbox; on a loaded 2-core machine the unoptimised link fell that far behind at
    // 240 Hz. `mpf-bench hosts` measures 240 Hz for 60 s on the release build (BENCHMARKS.md).
    let pipeline = write_pipeline(
        &scratch.path,
        "split.toml",
        &format!(
            r#"include = ["{graph}"]
[pipeline]
name = "split-{tag}"

[hosts]
capture = {{ zenoh = "tcp/{a}:7447" }}
inference = {{ zenoh = "tcp/{b}:7447", serve = ["infer.prediction"] }}

[nodes.source]
kind = "mocap-source"
[nodes.source.config]
backend = "synthetic"
seed = 7
rate_hz = 120.0
"#,
            graph = workspace_root().join("pipelines/common/prediction-graph.toml").display(),
            tag = std::process::id(),
            a = hosts.addresses[0],
            b = hosts.addresses[1],
        ),
    );
    let recording = scratch.path.join("inference.mcap");
    let on_inference = ["infer.host=inference", "online-eval.host=inference", "logger.host=inference"];
    let sets = |command: &mut Command| {
        for set in on_inference {
            command.args(["--set", set]);
        }
    };
    let id = run_id("split");
    let mut inference = hosts.mpf(1, &scratch.path.join("runs-b"));
    inference.arg("run").arg(&pipeline).args(["--host", "inference", "--run-id", &id, "--duration", "16s"]);
    inference.args(["--set", &format!("logger.config.file={}", recording.display())]);
    sets(&mut inference);
    let inference = Running::spawn(inference);
    std::thread::sleep(Duration::from_millis(500));
    let mut capture = hosts.mpf(0, &scratch.path.join("runs-a"));
    capture.arg("run").arg(&pipeline).args(["--host", "capture", "--run-id", &id, "--duration", "8s"]);
    sets(&mut capture);
    let capture = Running::spawn(capture);
    // A Python subscriber on another machine (the capture namespace) reads the predictions the
    // inference host serves, over Zenoh alone.
    let python = Command::new("ip")
        .args(["netns", "exec", &hosts.names[0], "python3"])
        .arg(workspace_root().join("tests/python/zenoh_subscribe_predictions.py"))
        .arg(format!("tcp/{}:7447", hosts.addresses[1]))
        .args(["infer.prediction", "50", "20"])
        .output()
        .expect("python3 runs");
    let capture = capture.wait(Duration::from_secs(60));
    let capture_log =
        format!("{}\n{}", String::from_utf8_lossy(&capture.stdout), String::from_utf8_lossy(&capture.stderr));
    assert!(capture.status.success(), "the capture host's part failed:\n{capture_log}");
    // The capture host is gone; the inference host runs on to its end, and says so.
    let inference = inference.wait(Duration::from_secs(60));
    let inference_log =
        format!("{}\n{}", String::from_utf8_lossy(&inference.stdout), String::from_utf8_lossy(&inference.stderr));
    assert!(
        inference.status.success(),
        "the inference host's part failed:\n{inference_log}\n\ncapture:\n{capture_log}"
    );
    assert!(
        inference_log.contains("no samples on transformer.hand_in_object for 1 s"),
        "the peer that left was not reported:\n{inference_log}"
    );

    let python_out = String::from_utf8_lossy(&python.stdout);
    assert!(
        python.status.success(),
        "the Python Zenoh subscriber failed (install its packages with `python3 -m pip install -r tests/python/requirements.txt`):\n{python_out}\n{}",
        String::from_utf8_lossy(&python.stderr)
    );
    let first: serde_json::Value = serde_json::from_str(python_out.lines().next().unwrap()).unwrap();
    assert_eq!(first["stamps"], 3, "a prediction crosses with its trace stamps: {first}");
    assert_eq!(python_out.lines().count(), 50);

    let recording = recording_io::read_recording(&recording, |_| true).unwrap();
    let meta = &recording.metadata["mpf.logger"];
    let predictions = messages_on(&recording, "/infer/prediction");
    let frames: u64 = meta["source.mocap.received"].parse().unwrap();
    assert!(frames > 120 * 3, "only {frames} mocap frames crossed:\n{inference_log}\n\ncapture:\n{capture_log}");
    assert_eq!(meta["total.gaps"], "0", "samples lost crossing hosts: {meta:?}");
    assert_eq!(meta["transformer.hand_in_object.received"].parse::<u64>().unwrap(), predictions.len() as u64);
    // Cross-host latency from the trace stamps (both namespaces share the machine's clock):
    // source receive (capture) -> logger receive (inference).
    let mut e2e: Vec<u64> = recording
        .messages
        .iter()
        .filter(|m| m.topic == "/infer/prediction")
        .filter_map(|m| {
            let json = m.json().ok()?;
            Some(m.log_time.saturating_sub(json["trace"]["stamps"][0]["recv_ns"].as_u64()?) / 1000)
        })
        .collect();
    e2e.sort_unstable();
    eprintln!(
        "two hosts: {} predictions, source -> logger p50 {} us, p99 {} us",
        e2e.len(),
        e2e[e2e.len() / 2],
        e2e[e2e.len() * 99 / 100]
    );
}

#[test]
fn a_pipeline_on_hosts_needs_a_host_to_run_and_refuses_lock_step() {
    let scratch = Scratch::new("hostchk");
    let pipeline = write_pipeline(
        &scratch.path,
        "split.toml",
        &format!(
            "include = [\"{}\"]\n[hosts]\na = {{ zenoh = \"tcp/127.0.0.1:7447\" }}\nb = {{ zenoh = \"tcp/127.0.0.1:7448\" }}\n\
             [nodes.source]\nkind = \"mocap-source\"\nhost = \"c\"\n[nodes.source.config]\nbackend = \"synthetic\"\n",
            workspace_root().join("pipelines/common/prediction-graph.toml").display()
        ),
    );
    let out = mpf(&scratch.path.join("runs")).args(["check"]).arg(&pipeline).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && stderr.contains("unknown host `c`"), "{stderr}");
    assert!(stderr.contains("split.toml:"), "the error names the file and line: {stderr}");

    let out = mpf(&scratch.path.join("runs"))
        .args(["run"])
        .arg(&pipeline)
        .args(["--set", "source.host=a", "--duration", "1s"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && stderr.contains("--host NAME"), "{stderr}");

    let out = mpf(&scratch.path.join("runs"))
        .args(["check"])
        .arg(&pipeline)
        .args(["--set", "source.host=a", "--set", "bus.lockstep=true"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && stderr.contains("lock-step cannot cross hosts"), "{stderr}");
}
