//! A node's `realtime` table applied to the real process: the CPU set, nice value and
//! scheduling policy read back from /proc while the graph runs, and a refused SCHED_FIFO
//! (no CAP_SYS_NICE) reported in one line while the node runs on.

use mpf_integration_tests::*;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

fn pipeline(recording: &Path, source_rt: &str, transformer_rt: &str) -> String {
    format!(
        r#"
[nodes.source]
kind = "mocap-source"
realtime = {source_rt}
[nodes.source.config]
backend = "replay"
file = "{}"
loop = true

[nodes.transformer]
kind = "frame-transformer"
inputs = {{ mocap = "source.mocap" }}
realtime = {transformer_rt}
"#,
        recording.display()
    )
}

/// A node process as /proc shows it: pid, (nice, policy, rt_priority), Cpus_allowed_list.
type Seen = (u32, (i64, u32, u32), String);

/// Fields of /proc/PID/stat after the command name: (nice, policy, rt_priority).
fn scheduling_of(pid: u32) -> (i64, u32, u32) {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
    let fields: Vec<&str> = stat.rsplit_once(')').unwrap().1.split_whitespace().collect();
    // Field 3 (state) is fields[0]; nice is field 19, rt_priority 40, policy 41.
    (fields[16].parse().unwrap(), fields[38].parse().unwrap(), fields[37].parse().unwrap())
}

fn cpus_allowed(pid: u32) -> String {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    status.lines().find_map(|l| l.strip_prefix("Cpus_allowed_list:")).unwrap().trim().to_string()
}

fn node_pid(runs: &Path, id: &str, node: &str) -> u32 {
    let spec = runs.join(id).join("specs").join(format!("{node}.json"));
    let mut pids = Vec::new();
    assert!(
        wait_until(Duration::from_secs(30), || {
            pids = processes_with(&spec.display().to_string());
            pids.len() == 1 && runs.join(id).join("specs").join(format!("{node}.ready")).exists()
        }),
        "node `{node}` never came up"
    );
    pids[0]
}

/// Starts the run (under `wrap` if given), reads each node's scheduling from /proc, stops it
/// and returns what was read with the launcher's stderr.
fn run_and_inspect(wrap: &[&str], source_rt: &str, transformer_rt: &str) -> (Vec<Seen>, String) {
    let scratch = Scratch::new("rt");
    let recording = scratch.path.join("in.mcap");
    write_reach_recording(&recording, 240, 240.0);
    let file = write_pipeline(&scratch.path, "rt.toml", &pipeline(&recording, source_rt, transformer_rt));
    let runs = scratch.path.join("runs");
    let id = run_id("rt");
    let mut inner = mpf(&runs);
    inner.env_remove("MPF_REALTIME");
    let mut command = if wrap.is_empty() {
        inner
    } else {
        let mut c = Command::new(wrap[0]);
        c.args(&wrap[1..]).arg(inner.get_program());
        c.current_dir(workspace_root()).env("MPF_RUN_DIR", &runs).env_remove("RUST_LOG").env_remove("MPF_REALTIME");
        c
    };
    command.args(["run"]).arg(&file).args(["--run-id", &id, "--duration", "30s"]);
    let run = Running::spawn(command);
    let mut seen = Vec::new();
    for node in ["source", "transformer"] {
        let pid = node_pid(&runs, &id, node);
        seen.push((pid, scheduling_of(pid), cpus_allowed(pid)));
    }
    run.signal(libc::SIGINT);
    let out = run.wait(Duration::from_secs(30));
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "the run failed:\n{stderr}");
    (seen, stderr)
}

fn two_cpus() -> bool {
    let n = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    if n < 2 {
        eprintln!("skipped: this machine has {n} CPU; the test pins nodes to CPUs 0 and 1");
    }
    n >= 2
}

#[test]
fn cpu_sets_nice_and_fifo_are_applied_to_the_node_processes() {
    if !two_cpus() {
        return;
    }
    let (seen, stderr) = run_and_inspect(
        &[],
        r#"{ cpus = [1], policy = "fifo", priority = 10 }"#,
        r#"{ cpus = [0], nice = 5, wait = "spin", spin_us = 50, lock_memory = true }"#,
    );
    let (source, transformer) = (&seen[0], &seen[1]);
    assert_eq!(source.2, "1", "source pinned to CPU 1");
    assert_eq!(transformer.2, "0", "transformer pinned to CPU 0");
    assert_eq!(transformer.1 .0, 5, "transformer at nice 5");
    let privileged = stderr.contains("SCHED_FIFO priority 10 applied");
    if privileged {
        assert_eq!((source.1 .1, source.1 .2), (libc::SCHED_FIFO as u32, 10), "source runs SCHED_FIFO 10");
    } else {
        assert!(stderr.contains("SCHED_FIFO priority 10 refused"), "{stderr}");
        assert_eq!(source.1 .1, libc::SCHED_OTHER as u32);
    }
    assert!(stderr.contains("realtime: cpus [1] applied"), "{stderr}");
    assert!(stderr.contains("realtime: nice 5 applied"), "{stderr}");
}

#[test]
fn a_refused_fifo_is_reported_in_one_line_and_the_node_runs_on() {
    if !two_cpus() {
        return;
    }
    let setpriv = ["/usr/bin/setpriv", "/bin/setpriv"].into_iter().find(|p| Path::new(p).exists());
    let Some(setpriv) = setpriv else {
        eprintln!("skipped: no setpriv(1) (util-linux) to run the launcher without CAP_SYS_NICE");
        return;
    };
    // Without CAP_SYS_NICE (and no rtprio limit) the kernel refuses SCHED_FIFO and a negative nice.
    let (seen, stderr) = run_and_inspect(
        &[setpriv, "--bounding-set", "-sys_nice", "--inh-caps", "-sys_nice"],
        r#"{ cpus = [1], policy = "fifo", priority = 10 }"#,
        r#"{ nice = -5 }"#,
    );
    let refusals: Vec<&str> = stderr.lines().filter(|l| l.contains("refused")).collect();
    assert!(
        refusals.iter().any(|l| l.contains("SCHED_FIFO priority 10 refused") && l.contains("runs SCHED_OTHER")),
        "{stderr}"
    );
    assert!(refusals.iter().any(|l| l.contains("nice -5 refused") && l.contains("transformer")), "{stderr}");
    assert_eq!(seen[0].1 .1, libc::SCHED_OTHER as u32, "the source runs on, SCHED_OTHER");
    assert_eq!(seen[0].2, "1", "what could be applied was: the CPU set");
    assert!(stderr.contains("cpus [1] applied"), "{stderr}");
}
