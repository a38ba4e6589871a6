//! Real processes on a real bus: flow, loss accounting, restarts, shutdown, isolation; the
//! prediction graph's own checks are in `prediction.rs`.

mod prediction;

use mpf_integration_tests::*;
use std::time::Duration;

fn flow_pipeline(recording: &std::path::Path, output: &std::path::Path, speed: f64, extra: &str) -> String {
    format!(
        r#"
[pipeline]
name = "flow-test"

[nodes.source]
kind = "mocap-source"
[nodes.source.config]
backend = "replay"
file = "{}"
speed = {speed}

[nodes.transformer]
kind = "frame-transformer"
inputs = {{ mocap = "source.mocap" }}

[nodes.logger]
kind = "logger"
inputs = {{ all = "*" }}
[nodes.logger.config]
file = "{}"
flush_interval_ms = 200
{extra}
"#,
        recording.display(),
        output.display()
    )
}

#[test]
fn samples_flow_source_to_transformer_to_logger_without_loss() {
    let scratch = Scratch::new("flow");
    let recording = scratch.path.join("in.mcap");
    write_reach_recording(&recording, 480, 240.0);
    let output = scratch.path.join("out.mcap");
    let pipeline = write_pipeline(&scratch.path, "flow.toml", &flow_pipeline(&recording, &output, 1.0, ""));
    let run = Running::spawn({
        let mut c = mpf(&scratch.path.join("runs"));
        c.args(["run"]).arg(&pipeline).args(["--run-id", &run_id("flow")]);
        c
    });
    let out = run.wait(Duration::from_secs(60));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "mpf run failed: {stderr}\n{}", String::from_utf8_lossy(&out.stdout));

    let recording = recording_io::read_recording(&output, |_| true).unwrap();
    assert!(recording.damage.is_none(), "{:?}", recording.damage);
    let mocap = messages_on(&recording, "/source/mocap");
    let hand = messages_on(&recording, "/transformer/hand_in_object");
    assert_eq!(mocap.len(), 480, "every replayed frame recorded");
    assert_eq!(hand.len(), 480, "every frame transformed and recorded");
    let meta = &recording.metadata["mpf.logger"];
    assert_eq!(meta["source.mocap.received"], "480");
    assert_eq!(meta["transformer.hand_in_object.gaps"], "0");
    assert_eq!(meta["total.gaps"], "0");
    // Sequence numbers travel unchanged through the transformer.
    for (i, sample) in hand.iter().enumerate() {
        assert_eq!(sample["trace"]["origin_seq"], i as u64);
        assert_eq!(sample["flags"], 1, "valid hand-in-object pose");
        let stamps = sample["trace"]["stamps"].as_array().unwrap();
        assert_eq!(stamps.len(), 2);
        assert_eq!(stamps[0]["node"], "source");
        assert_eq!(stamps[1]["node"], "transformer");
    }
    // The recording says how it was made: every node's kind and config.
    let pipeline = &recording.metadata["mpf.pipeline"];
    assert!(pipeline["source"].contains("\"backend\":\"replay\""), "{pipeline:?}");
    assert!(pipeline["transformer"].contains("frame-transformer"));
    // Foxglove views are there.
    assert_eq!(count_on(&recording, "/tf"), 480);
    assert_eq!(count_on(&recording, "/transformer/hand_in_object/pose"), 480);
}

fn start_run(scratch: &Scratch, pipeline: &std::path::Path, id: &str, extra: &[&str]) -> Running {
    let mut c = mpf(&scratch.path.join("runs"));
    c.args(["run"]).arg(pipeline).args(["--run-id", id]).args(extra);
    Running::spawn(c)
}

fn wait_for_run(scratch: &Scratch, id: &str) {
    let ok = wait_until(Duration::from_secs(20), || {
        let out = mpf(&scratch.path.join("runs")).args(["ps"]).output().unwrap();
        String::from_utf8_lossy(&out.stdout).lines().any(|l| l.starts_with(id) && l.contains("running"))
    });
    assert!(ok, "run {id} did not show up in `mpf ps`");
    // The launcher writes run.json before starting nodes; wait until the logger is up too.
    let ready = scratch.path.join("runs").join(id).join("specs").join("source.ready");
    assert!(wait_until(Duration::from_secs(20), || ready.exists()), "source never became ready");
}

fn stdout_of(out: &std::process::Output) -> String {
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn kill_9_of_the_transformer_restarts_it_and_the_gap_count_is_exact() {
    let scratch = Scratch::new("kill9");
    let recording = scratch.path.join("in.mcap");
    write_reach_recording(&recording, 960, 240.0); // 4 s
    let output = scratch.path.join("out.mcap");
    let pipeline = write_pipeline(&scratch.path, "flow.toml", &flow_pipeline(&recording, &output, 1.0, ""));
    let id = run_id("kill");
    let run = start_run(&scratch, &pipeline, &id, &[]);
    wait_for_run(&scratch, &id);
    std::thread::sleep(Duration::from_millis(800));
    let spec = scratch.path.join("runs").join(&id).join("specs").join("transformer.json");
    let pids = processes_with(&spec.display().to_string());
    assert_eq!(pids.len(), 1, "one transformer process");
    // SAFETY: plain syscall.
    unsafe {
        libc::kill(pids[0] as i32, libc::SIGKILL);
    }
    let out = run.wait(Duration::from_secs(60));
    let stdout = stdout_of(&out);
    // The loss is not silent: a table at exit, and the run fails with code 3 (no --allow-loss).
    assert_eq!(out.status.code(), Some(3), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("LOST: recorder `logger`") && stdout.contains("transformer.hand_in_object"), "{stdout}");
    assert!(String::from_utf8_lossy(&out.stderr).contains("--allow-loss"));
    let transformer_line = stdout.lines().find(|l| l.starts_with("transformer")).unwrap();
    assert!(transformer_line.split_whitespace().nth(1) == Some("1"), "one restart: {transformer_line}");

    let recording = recording_io::read_recording(&output, |_| true).unwrap();
    let source: Vec<u64> =
        messages_on(&recording, "/source/mocap").iter().map(|m| m["trace"]["origin_seq"].as_u64().unwrap()).collect();
    let hand: Vec<u64> = messages_on(&recording, "/transformer/hand_in_object")
        .iter()
        .map(|m| m["trace"]["origin_seq"].as_u64().unwrap())
        .collect();
    assert_eq!(source.len(), 960);
    let seen: std::collections::BTreeSet<u64> = hand.iter().copied().collect();
    let lost = source.iter().filter(|s| !seen.contains(s)).count() as u64;
    let meta = &recording.metadata["mpf.logger"];
    assert!(lost > 0, "the kill lost frames");
    assert!(seen.len() > 480, "the flow resumed after the restart ({} frames transformed)", seen.len());
    assert_eq!(
        meta["transformer.hand_in_object.gaps"].parse::<u64>().unwrap(),
        lost,
        "gap count is exactly what was lost"
    );
    assert_eq!(meta["transformer.hand_in_object.repeats"].parse::<u64>().unwrap(), (hand.len() - seen.len()) as u64);
    assert_eq!(meta["source.mocap.gaps"], "0");
    let log =
        std::fs::read_to_string(scratch.path.join("runs").join(&id).join("logs").join("transformer.log")).unwrap();
    assert_eq!(log.matches("--- mpf: start #").count(), 2, "started twice");
}

#[test]
fn kill_9_of_the_logger_keeps_what_it_wrote_and_counts_what_it_missed() {
    let scratch = Scratch::new("klog");
    let recording = scratch.path.join("in.mcap");
    write_reach_recording(&recording, 960, 240.0); // 4 s
    let output = scratch.path.join("out.mcap");
    let restart = "[nodes.logger.restart]\npolicy = \"on-failure\"\nmax_restarts = 2\nbackoff_ms = 100\n";
    let text = flow_pipeline(&recording, &output, 1.0, "")
        .replace("flush_interval_ms = 200\n", &format!("flush_interval_ms = 200\n{restart}"));
    let pipeline = write_pipeline(&scratch.path, "flow.toml", &text);
    let id = run_id("klog");
    let run = start_run(&scratch, &pipeline, &id, &["--allow-loss"]);
    wait_for_run(&scratch, &id);
    std::thread::sleep(Duration::from_millis(1500));
    let spec = scratch.path.join("runs").join(&id).join("specs").join("logger.json");
    let pids = processes_with(&spec.display().to_string());
    assert_eq!(pids.len(), 1, "one logger process");
    // SAFETY: plain syscall.
    unsafe {
        libc::kill(pids[0] as i32, libc::SIGKILL);
    }
    let out = run.wait(Duration::from_secs(60));
    assert!(out.status.success(), "{}\n{}", stdout_of(&out), String::from_utf8_lossy(&out.stderr));
    // The first segment is kept (everything to its last flush, every 200 ms), the restart wrote the next.
    let second = scratch.path.join("out-1.mcap");
    let first = recording_io::read_recording(&output, |_| true).unwrap();
    let later = recording_io::read_recording(&second, |_| true).expect("the restarted logger's segment");
    let seqs = |r: &recording_io::Recording| -> Vec<u64> {
        messages_on(r, "/source/mocap").iter().map(|m| m["trace"]["origin_seq"].as_u64().unwrap()).collect()
    };
    let (a, b) = (seqs(&first), seqs(&later));
    assert!(a.len() > 240, "the first segment holds what came before the kill: {} frames", a.len());
    assert!(!b.is_empty(), "the second segment holds what came after");
    let kept: std::collections::BTreeSet<u64> = a.iter().chain(&b).copied().collect();
    let lost = 960 - kept.len() as u64;
    let meta = &later.metadata["mpf.logger"];
    assert_eq!(later.metadata["mpf.run"]["previous_segment"], output.display().to_string());
    assert_eq!(
        meta["source.mocap.gaps"].parse::<u64>().unwrap(),
        lost,
        "the restarted logger counts exactly the frames no segment holds"
    );
    // The killed segment opens as it is (no summary: the logger never finished it), in our
    // reader and in Python's `mcap`; `mpf recover` still rewrites it with a summary.
    assert!(first.damage.is_none(), "{:?}", first.damage);
    python_check(&output, &["--no-summary", "--expect-topic", "/source/mocap", "--expect-count", &a.len().to_string()]);
    let recovered = scratch.path.join("out.recovered.mcap");
    let out = mpf(&scratch.path.join("runs")).args(["recover"]).arg(&output).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let complete = recording_io::read_recording(&recovered, |_| true).unwrap();
    assert!(complete.damage.is_none());
    assert_eq!(seqs(&complete), a, "every intact frame, in order");
    python_check(&recovered, &[]);
}

#[test]
fn a_restarted_source_resumes_after_what_it_sent() {
    let scratch = Scratch::new("ksrc");
    let recording = scratch.path.join("in.mcap");
    write_reach_recording(&recording, 960, 240.0); // 4 s
    let output = scratch.path.join("out.mcap");
    let text = flow_pipeline(&recording, &output, 1.0, "").replace(
        "speed = 1\n",
        "speed = 1\n[nodes.source.restart]\npolicy = \"on-failure\"\nmax_restarts = 2\nbackoff_ms = 100\n",
    );
    assert!(text.contains("[nodes.source.restart]"), "{text}");
    let pipeline = write_pipeline(&scratch.path, "flow.toml", &text);
    let id = run_id("ksrc");
    let run = start_run(&scratch, &pipeline, &id, &[]);
    wait_for_run(&scratch, &id);
    std::thread::sleep(Duration::from_millis(1500));
    let spec = scratch.path.join("runs").join(&id).join("specs").join("source.json");
    let pids = processes_with(&spec.display().to_string());
    assert_eq!(pids.len(), 1, "one source process");
    // SAFETY: plain syscall.
    unsafe {
        libc::kill(pids[0] as i32, libc::SIGKILL);
    }
    let out = run.wait(Duration::from_secs(60));
    assert!(out.status.success(), "{}\n{}", stdout_of(&out), String::from_utf8_lossy(&out.stderr));
    let recorded = recording_io::read_recording(&output, |_| true).unwrap();
    let seqs: Vec<u64> =
        messages_on(&recorded, "/source/mocap").iter().map(|m| m["trace"]["origin_seq"].as_u64().unwrap()).collect();
    let distinct: std::collections::BTreeSet<u64> = seqs.iter().copied().collect();
    // Every frame once (the one in flight at the kill at most twice), numbering continued.
    assert!(seqs.len() - distinct.len() <= 1, "{} duplicate frames", seqs.len() - distinct.len());
    assert_eq!(distinct.len(), 960, "the whole recording, once");
    assert_eq!(*distinct.iter().next_back().unwrap(), 959);
    let log = std::fs::read_to_string(scratch.path.join("runs").join(&id).join("logs").join("source.log")).unwrap();
    assert!(log.contains("resuming after"), "{log}");
}

#[test]
fn two_ctrl_c_a_few_ms_apart_still_leave_a_complete_recording() {
    let scratch = Scratch::new("int2");
    let recording = scratch.path.join("in.mcap");
    write_reach_recording(&recording, 2400, 240.0); // 10 s, stopped early
    let output = scratch.path.join("out.mcap");
    let pipeline = write_pipeline(&scratch.path, "flow.toml", &flow_pipeline(&recording, &output, 1.0, ""));
    let id = run_id("int2");
    let run = start_run(&scratch, &pipeline, &id, &[]);
    wait_for_run(&scratch, &id);
    std::thread::sleep(Duration::from_millis(1000));
    run.signal(libc::SIGINT);
    std::thread::sleep(Duration::from_millis(5));
    run.signal(libc::SIGINT);
    let stopping = std::time::Instant::now();
    let out = run.wait(Duration::from_secs(30));
    eprintln!("stopped in {:?}: {}", stopping.elapsed(), String::from_utf8_lossy(&out.stderr));
    assert!(stopping.elapsed() < Duration::from_secs(8), "the stop is bounded: {:?}", stopping.elapsed());
    let recorded = recording_io::read_recording(&output, |_| true).unwrap();
    assert!(recorded.damage.is_none(), "the logger closed its file: {:?}", recorded.damage);
    assert!(recorded.metadata.contains_key("mpf.logger"), "with its summary");
    assert!(!messages_on(&recorded, "/source/mocap").is_empty());
}

#[test]
fn mpf_echo_stops_with_its_run() {
    let scratch = Scratch::new("echo");
    let recording = scratch.path.join("in.mcap");
    // 4 s: on a loaded machine (the whole suite at once) echo can take a second to attach.
    write_reach_recording(&recording, 960, 240.0);
    let output = scratch.path.join("out.mcap");
    let pipeline = write_pipeline(&scratch.path, "flow.toml", &flow_pipeline(&recording, &output, 1.0, ""));
    let id = run_id("echo");
    let run = start_run(&scratch, &pipeline, &id, &[]);
    wait_for_run(&scratch, &id);
    // Its output into a file: a pipe nobody reads would block it after 64 KiB.
    let printed = scratch.path.join("echo.jsonl");
    let mut echo = mpf(&scratch.path.join("runs"))
        .args(["echo", &id, "transformer.hand_in_object"])
        .stdout(std::fs::File::create(&printed).unwrap())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let out = run.wait(Duration::from_secs(30));
    assert!(out.status.success());
    let stopped = std::time::Instant::now();
    let exited = wait_until(Duration::from_secs(10), || echo.try_wait().unwrap().is_some());
    if !exited {
        let _ = echo.kill();
    }
    let echo = echo.wait_with_output().unwrap();
    assert!(exited && stopped.elapsed() < Duration::from_secs(3), "echo outlived its run by {:?}", stopped.elapsed());
    assert!(String::from_utf8_lossy(&echo.stderr).contains("has stopped"));
    let lines = std::fs::read_to_string(&printed).unwrap().lines().count();
    assert!(lines > 100, "it printed the live samples ({lines})");
}

#[test]
fn a_finished_runs_id_is_not_reused() {
    let scratch = Scratch::new("reuse");
    let recording = scratch.path.join("in.mcap");
    write_reach_recording(&recording, 48, 240.0);
    let output = scratch.path.join("out.mcap");
    let pipeline = write_pipeline(&scratch.path, "flow.toml", &flow_pipeline(&recording, &output, 1.0, ""));
    let id = run_id("reuse");
    let out = start_run(&scratch, &pipeline, &id, &[]).wait(Duration::from_secs(60));
    assert!(out.status.success());
    let out = start_run(&scratch, &pipeline, &id, &[]).wait(Duration::from_secs(60));
    assert!(!out.status.success(), "the second run with the same id is refused");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("already exists") && stderr.contains("--run-id"), "{stderr}");
    assert!(
        scratch.path.join("runs").join(&id).join("logs").join("logger.log").exists(),
        "the first run's logs are kept"
    );
    assert!(recording_io::read_recording(&output, |_| true).unwrap().damage.is_none());
}

#[test]
fn a_long_run_id_runs_and_a_bad_one_is_refused_before_anything_is_made() {
    let scratch = Scratch::new("longid");
    let recording = scratch.path.join("in.mcap");
    write_reach_recording(&recording, 48, 240.0);
    let output = scratch.path.join("out.mcap");
    let pipeline = write_pipeline(&scratch.path, "flow.toml", &flow_pipeline(&recording, &output, 1.0, ""));
    // 60 characters: past what `<run dir>/bus` + `mpf_<id>_` leaves a Unix socket path (was 22).
    let id = format!("{}-{}", run_id("longid"), "x".repeat(60)).chars().take(60).collect::<String>();
    let out = start_run(&scratch, &pipeline, &id, &[]).wait(Duration::from_secs(60));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(recording_io::read_recording(&output, |_| true).unwrap().messages.len() > 48);
    let out = start_run(&scratch, &pipeline, "no/slashes", &[]).wait(Duration::from_secs(60));
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("is not a run id"));
    assert!(!scratch.path.join("runs").join("no").exists(), "nothing made for a refused id");
}

#[test]
fn sigint_drains_in_order_and_leaves_a_complete_mcap() {
    let scratch = Scratch::new("sigint");
    let recording = scratch.path.join("in.mcap");
    write_reach_recording(&recording, 2400, 240.0); // 10 s, stopped early
    let output = scratch.path.join("out.mcap");
    let pipeline = write_pipeline(&scratch.path, "flow.toml", &flow_pipeline(&recording, &output, 1.0, ""));
    let id = run_id("int");
    let run = start_run(&scratch, &pipeline, &id, &[]);
    wait_for_run(&scratch, &id);
    std::thread::sleep(Duration::from_millis(1000));
    run.signal(libc::SIGINT);
    let out = run.wait(Duration::from_secs(30));
    assert!(out.status.success(), "{}\n{}", stdout_of(&out), String::from_utf8_lossy(&out.stderr));
    assert!(stdout_of(&out).contains("stopped: interrupted (Ctrl-C or a signal)"), "{}", stdout_of(&out));

    let bytes = std::fs::read(&output).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a finished file has a summary");
    assert!(summary.stats.is_some());
    let recording = recording_io::read_recording(&output, |_| true).unwrap();
    assert!(recording.damage.is_none());
    let source = messages_on(&recording, "/source/mocap");
    let hand = messages_on(&recording, "/transformer/hand_in_object");
    assert!(source.len() > 100 && source.len() < 2400, "stopped mid-way: {}", source.len());
    // Drained in order: everything the source sent reached the transformer and the logger.
    assert_eq!(hand.len(), source.len(), "transformer drained every frame before exiting");
    assert_eq!(recording.metadata["mpf.logger"]["total.gaps"], "0");
    // The Python `mcap` package reads it, summary included (and the views validate).
    python_check(&output, &["--expect-topic", "/source/mocap", "--expect-count", &source.len().to_string()]);
}

#[test]
fn two_pipelines_with_the_same_topics_do_not_see_each_other() {
    let scratch = Scratch::new("two");
    let (rec_a, rec_b) = (scratch.path.join("a.mcap"), scratch.path.join("b.mcap"));
    write_reach_recording(&rec_a, 300, 240.0);
    write_reach_recording(&rec_b, 500, 240.0);
    let (out_a, out_b) = (scratch.path.join("out-a.mcap"), scratch.path.join("out-b.mcap"));
    let pipe_a = write_pipeline(&scratch.path, "a.toml", &flow_pipeline(&rec_a, &out_a, 1.0, ""));
    let pipe_b = write_pipeline(&scratch.path, "b.toml", &flow_pipeline(&rec_b, &out_b, 1.0, ""));
    let run_a = start_run(&scratch, &pipe_a, &run_id("a"), &[]);
    let run_b = start_run(&scratch, &pipe_b, &run_id("b"), &[]);
    let (oa, ob) = (run_a.wait(Duration::from_secs(60)), run_b.wait(Duration::from_secs(60)));
    assert!(
        oa.status.success() && ob.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&oa.stderr),
        String::from_utf8_lossy(&ob.stderr)
    );
    for (file, n) in [(&out_a, 300usize), (&out_b, 500usize)] {
        let recording = recording_io::read_recording(file, |_| true).unwrap();
        assert_eq!(messages_on(&recording, "/source/mocap").len(), n);
        assert_eq!(messages_on(&recording, "/transformer/hand_in_object").len(), n);
        assert_eq!(recording.metadata["mpf.logger"]["total.repeats"], "0");
    }
}

#[test]
fn killing_the_launcher_leaves_no_node_running() {
    let scratch = Scratch::new("orphan");
    let recording = scratch.path.join("in.mcap");
    write_reach_recording(&recording, 480, 240.0);
    let output = scratch.path.join("out.mcap");
    let text = flow_pipeline(&recording, &output, 1.0, "").replace("speed = 1", "speed = 1\nloop = true");
    let pipeline = write_pipeline(&scratch.path, "flow.toml", &text);
    let id = run_id("orph");
    let run = start_run(&scratch, &pipeline, &id, &[]);
    wait_for_run(&scratch, &id);
    let run_dir = scratch.path.join("runs").join(&id).display().to_string();
    assert_eq!(processes_with(&run_dir).len(), 3, "three nodes running");
    run.signal(libc::SIGKILL);
    let _ = run.wait(Duration::from_secs(5));
    assert!(
        wait_until(Duration::from_secs(10), || processes_with(&run_dir).is_empty()),
        "orphans: {:?}",
        processes_with(&run_dir)
    );
    // The nodes were told to stop, not killed: the logger closed its file properly.
    let recording = recording_io::read_recording(&output, |_| true).unwrap();
    assert!(recording.damage.is_none(), "{:?}", recording.damage);
    // The dead launcher's run shows as ended, and the doctor finds its bus files.
    let ps = mpf(&scratch.path.join("runs")).args(["ps", "--all"]).output().unwrap();
    assert!(stdout_of(&ps).lines().any(|l| l.starts_with(&id) && l.contains("ended")), "{}", stdout_of(&ps));
    let doctor = mpf(&scratch.path.join("runs")).args(["doctor", "--fix"]).output().unwrap();
    assert!(stdout_of(&doctor).contains("removed"), "{}", stdout_of(&doctor));
    let prefix = format!("mpf_{id}_");
    let leftover: Vec<_> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
        .collect();
    assert!(leftover.is_empty(), "doctor removed the shm files");
}

#[test]
fn a_truncated_recording_is_reported_and_its_intact_part_replayed() {
    let scratch = Scratch::new("trunc");
    let recording = scratch.path.join("in.mcap");
    write_reach_recording(&recording, 960, 240.0);
    let bytes = std::fs::read(&recording).unwrap();
    std::fs::write(&recording, &bytes[..bytes.len() / 2]).unwrap();
    let output = scratch.path.join("out.mcap");
    let pipeline = write_pipeline(&scratch.path, "flow.toml", &flow_pipeline(&recording, &output, 4.0, ""));
    let id = run_id("tr");
    let out = start_run(&scratch, &pipeline, &id, &[]).wait(Duration::from_secs(60));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let log = std::fs::read_to_string(scratch.path.join("runs").join(&id).join("logs").join("source.log")).unwrap();
    assert!(log.contains("is damaged or truncated after") && log.contains("replayed its"), "{log}");
    // ...and said at exit, in the run's summaries, not only in the node log.
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("**Damaged recording**") && stdout.contains("intact mocap frames"), "{stdout}");
    let replayed = messages_on(&recording_io::read_recording(&output, |_| true).unwrap(), "/source/mocap").len();
    assert!(replayed > 200 && replayed < 960, "replayed the intact part: {replayed}");
}

#[test]
fn an_attached_subscriber_gets_history_at_once_then_live_samples() {
    let scratch = Scratch::new("attach");
    let recording = scratch.path.join("in.mcap");
    write_reach_recording(&recording, 20, 2.0); // a frame every 0.5 s
    let output = scratch.path.join("out.mcap");
    let pipeline = write_pipeline(&scratch.path, "flow.toml", &flow_pipeline(&recording, &output, 1.0, ""));
    let id = run_id("att");
    let run = start_run(&scratch, &pipeline, &id, &[]);
    wait_for_run(&scratch, &id);
    std::thread::sleep(Duration::from_millis(1200));

    // History: the latest pose arrives at once, long before the next frame is due.
    let started = std::time::Instant::now();
    let echo = mpf(&scratch.path.join("runs"))
        .args(["echo", &id, "transformer.hand_in_object", "--count", "1"])
        .output()
        .unwrap();
    assert!(echo.status.success(), "{}", String::from_utf8_lossy(&echo.stderr));
    assert!(
        started.elapsed() < Duration::from_millis(450) + Duration::from_millis(400),
        "history sample took {:?}",
        started.elapsed()
    );
    let first: serde_json::Value = serde_json::from_str(stdout_of(&echo).lines().next().unwrap()).unwrap();
    assert!(first["trace"]["origin_seq"].as_u64().unwrap() >= 1);
    assert_eq!(stdout_of(&echo).lines().count(), 1, "--count 1 prints one sample");

    // An attached logger records history plus live samples without restarting the run.
    let attached_out = scratch.path.join("attached.mcap");
    let fragment = write_pipeline(&scratch.path, "attach.toml", &format!(
        "[nodes.late-logger]\nkind = \"logger\"\ninputs = {{ hand = \"transformer.hand_in_object\" }}\n[nodes.late-logger.config]\nfile = \"{}\"\n",
        attached_out.display()));
    let attach = mpf(&scratch.path.join("runs"))
        .args(["attach", &id])
        .arg(&fragment)
        .args(["--duration", "2s"])
        .output()
        .unwrap();
    assert!(attach.status.success(), "{}\n{}", stdout_of(&attach), String::from_utf8_lossy(&attach.stderr));
    let late = recording_io::read_recording(&attached_out, |_| true).unwrap();
    let seqs: Vec<u64> = messages_on(&late, "/transformer/hand_in_object")
        .iter()
        .map(|m| m["trace"]["origin_seq"].as_u64().unwrap())
        .collect();
    assert!(seqs.len() >= 4, "history + live samples: {seqs:?}");
    assert!(seqs.windows(2).all(|w| w[1] == w[0] + 1), "contiguous: {seqs:?}");
    assert!(seqs[0] >= first["trace"]["origin_seq"].as_u64().unwrap(), "{seqs:?}");
    let out = run.wait(Duration::from_secs(30));
    assert!(out.status.success());
    // The main run's logger saw every frame: attaching did not disturb it.
    let main = recording_io::read_recording(&output, |_| true).unwrap();
    assert_eq!(messages_on(&main, "/transformer/hand_in_object").len(), 20);
}

#[test]
fn ctrl_c_during_start_up_is_an_interruption_not_a_failed_node() {
    use std::io::BufRead;
    let scratch = Scratch::new("startint");
    let id = run_id("startint");
    let output = scratch.path.join("out.mcap");
    let mut command = mpf(&scratch.path.join("runs"));
    command.args(["run", "pipelines/demo.toml", "--run-id", &id, "--duration", "20s", "--set"]);
    command.arg(format!("logger.config.file={}", output.display()));
    command.env("RUST_LOG", "info").stdout(std::process::Stdio::piped()).stderr(std::process::Stdio::piped());
    let mut child = command.spawn().unwrap();
    // Read the launcher's log as it comes (and to its end, so it never writes to a closed pipe).
    let stderr = std::io::BufReader::new(child.stderr.take().unwrap());
    let (lines, received) = std::sync::mpsc::channel();
    let reader = std::thread::spawn(move || {
        for line in stderr.lines().map_while(Result::ok) {
            let _ = lines.send(line);
        }
    });
    let mut log = Vec::new();
    while let Ok(line) = received.recv_timeout(Duration::from_secs(30)) {
        // Nodes start sinks first: the logger is up, the source is not yet.
        let first_started = line.contains("node started");
        log.push(line);
        if first_started {
            // SAFETY: plain syscall on our own child.
            unsafe {
                libc::kill(child.id() as i32, libc::SIGINT);
            }
            break;
        }
    }
    let out = child.wait_with_output().unwrap();
    reader.join().unwrap();
    log.extend(received.try_iter());
    let stdout = String::from_utf8_lossy(&out.stdout);
    let started_source = log.iter().any(|l| l.contains("node started") && l.contains("node=source"));
    assert!(!started_source, "interrupted before the source started: {log:?}");
    assert!(out.status.success(), "an interruption is not a failure: {stdout}");
    assert!(stdout.contains("stopped: interrupted (Ctrl-C or a signal)"), "{stdout}");
    assert!(!stdout.contains("RequiredNodeFailed") && !stdout.contains("FAILED"), "{stdout}");
}
