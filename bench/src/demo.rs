//! `mpf-bench demo`: the demo prediction graph paced at 240 Hz on the bus, the same on the
//! Unix-socket baseline, then lock-stepped as fast as it goes; latency per stage from the
//! prediction's trace headers, losses from the logger.

use crate::transport::percentile;
use anyhow::{bail, Context};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

#[derive(Debug, clap::Args)]
pub struct DemoArgs {
    /// Seconds of the paced (240 Hz) run.
    #[arg(long, default_value_t = 30.0)]
    pub seconds: f64,
    /// Trials of the lock-stepped run.
    #[arg(long, default_value_t = 20)]
    pub lockstep_trials: usize,
    #[arg(long, default_value = "/tmp/mpf-bench/demo")]
    pub work_dir: PathBuf,
}

struct Stages {
    name: &'static str,
    predictions: usize,
    gaps: String,
    wall_s: f64,
    /// Peak resident memory per node (KiB), from /proc while the run went.
    peak_rss_kb: Vec<(String, u64)>,
    /// CPU seconds per node over the run (the last reading before it exited).
    cpu_s: Vec<(String, f64)>,
    /// source -> transformer, transformer -> infer, inside infer, infer -> logger, end to end.
    stages: [Vec<u64>; 5],
}

fn run_demo(name: &'static str, extra: &[String], args: &DemoArgs, bin_dir: &Path) -> anyhow::Result<Stages> {
    run_graph(name, "pipelines/demo.toml", extra, args, bin_dir)
}

fn run_graph(
    name: &'static str,
    pipeline: &str,
    extra: &[String],
    args: &DemoArgs,
    bin_dir: &Path,
) -> anyhow::Result<Stages> {
    let dir = args.work_dir.join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir)?;
    let output = dir.join("out.mcap");
    let started = Instant::now();
    let mut child = Command::new(bin_dir.join("mpf"))
        .env("MPF_RUN_DIR", dir.join("runs"))
        .args(["run", pipeline, "--allow-loss", "--run-id", name, "--set"])
        .arg(format!("logger.config.file={}", output.display()))
        .args(["--set", "logger.config.foxglove_views=false"])
        .args(extra)
        .stdout(std::process::Stdio::null())
        .spawn()
        .context("cannot start mpf")?;
    let mut peak_rss_kb: Vec<(String, u64)> = Vec::new();
    let mut cpu_s: Vec<(String, f64)> = Vec::new();
    let status = loop {
        if let Some(status) = child.try_wait()? {
            break status;
        }
        for (node, pid) in crate::transport::node_pids(&dir.join("runs").join(name)) {
            if let Some(seconds) = crate::transport::cpu_seconds(pid) {
                match cpu_s.iter_mut().find(|(n, _)| *n == node) {
                    Some(entry) => entry.1 = entry.1.max(seconds),
                    None => cpu_s.push((node.clone(), seconds)),
                }
            }
            if let Some((_, hwm)) = crate::transport::memory_kb(pid) {
                match peak_rss_kb.iter_mut().find(|(n, _)| *n == node) {
                    Some(entry) => entry.1 = entry.1.max(hwm),
                    None => peak_rss_kb.push((node, hwm)),
                }
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(200));
    };
    let wall_s = started.elapsed().as_secs_f64();
    if !status.success() {
        bail!("the {name} run failed; see {}", dir.join("runs").display());
    }
    let recording = recording_io::read_recording(&output, |t| t == "/infer/prediction")?;
    let mut stages: [Vec<u64>; 5] = Default::default();
    let on_capture_clock =
        recording.metadata.get("mpf.logger").and_then(|m| m.get("log_time")).is_some_and(|c| c == "capture");
    for message in &recording.messages {
        // A lock-stepped recording logs on the capture clock and keeps the receive time here.
        let logger_recv = if on_capture_clock { message.publish_time } else { message.log_time };
        let json = message.json()?;
        let stamps = json["trace"]["stamps"].as_array().cloned().unwrap_or_default();
        if stamps.len() != 3 {
            continue;
        }
        let get = |i: usize, k: &str| stamps[i][k].as_u64().unwrap_or(0);
        stages[0].push(get(1, "recv_ns").saturating_sub(get(0, "send_ns")));
        stages[1].push(get(2, "recv_ns").saturating_sub(get(1, "send_ns")));
        stages[2].push(get(2, "send_ns").saturating_sub(get(2, "recv_ns")));
        stages[3].push(logger_recv.saturating_sub(get(2, "send_ns")));
        stages[4].push(logger_recv.saturating_sub(get(0, "recv_ns")));
    }
    for s in &mut stages {
        s.sort_unstable();
    }
    let gaps = recording.metadata.get("mpf.logger").and_then(|m| m.get("total.gaps").cloned()).unwrap_or("?".into());
    Ok(Stages { name, predictions: recording.messages.len(), gaps, wall_s, peak_rss_kb, cpu_s, stages })
}

pub fn run(args: DemoArgs) -> anyhow::Result<()> {
    let bin_dir = crate::release_bin_dir()?;
    eprintln!("demo paced at 240 Hz for {} s ...", args.seconds);
    let paced = run_demo("paced", &["--duration".into(), format!("{}s", args.seconds)], &args, &bin_dir)?;
    eprintln!("demo paced at 240 Hz for {} s on the Unix-socket baseline ...", args.seconds);
    let sockets = run_demo(
        "sockets",
        &["--duration".into(), format!("{}s", args.seconds), "--set".into(), "bus.transport=unix-sockets".into()],
        &args,
        &bin_dir,
    )?;
    // The rig streams at most 360 Hz; 1 kHz goes through the same graph from a recording
    // (replay.toml: the graph of demo.toml with a replay source).
    eprintln!("the same graph fed by a 1 kHz recording for {} s ...", args.seconds);
    let khz_file = args.work_dir.join("khz.mcap");
    std::fs::create_dir_all(&args.work_dir)?;
    crate::transport::write_recording(&khz_file, 1000.0, args.seconds)?;
    let khz = run_graph(
        "khz",
        "pipelines/replay.toml",
        &["--set".into(), format!("source.config.file={}", khz_file.display())],
        &args,
        &bin_dir,
    )?;
    eprintln!("demo lock-stepped, {} trials ...", args.lockstep_trials);
    let lockstep = run_demo(
        "lockstep",
        &[
            "--set".into(),
            "bus.lockstep=true".into(),
            "--set".into(),
            format!("source.config.trials={}", args.lockstep_trials),
        ],
        &args,
        &bin_dir,
    )?;
    println!("| run | predictions | gaps | rate | source->transformer p50/p99 | transformer->infer p50/p99 | infer compute p50/p99 | infer->logger p50/p99 | end-to-end p50 / p99 / p99.9 (us) | e2e p50 vs paced |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for r in [&paced, &sockets, &khz, &lockstep] {
        let rate = match r.name {
            "lockstep" => format!("{:.0} frames/s", r.predictions as f64 / r.wall_s),
            "khz" => "1000 Hz".to_string(),
            _ => "240 Hz".to_string(),
        };
        let s = &r.stages;
        println!(
            "| {} | {} | {} | {rate} | {:.0} / {:.0} | {:.0} / {:.0} | {:.0} / {:.0} | {:.0} / {:.0} | {:.0} / {:.0} / {:.0} | {:.2}x |",
            r.name,
            r.predictions,
            r.gaps,
            percentile(&s[0], 0.5),
            percentile(&s[0], 0.99),
            percentile(&s[1], 0.5),
            percentile(&s[1], 0.99),
            percentile(&s[2], 0.5),
            percentile(&s[2], 0.99),
            percentile(&s[3], 0.5),
            percentile(&s[3], 0.99),
            percentile(&s[4], 0.5),
            percentile(&s[4], 0.99),
            percentile(&s[4], 0.999),
            percentile(&s[4], 0.5) / percentile(&paced.stages[4], 0.5),
        );
    }
    println!("\n| node (paced 240 Hz runs) | CPU % of one core, bus | CPU % of one core, sockets | peak RSS (MiB), bus | peak RSS (MiB), sockets |\n|---|---|---|---|---|");
    for (node, kb) in &paced.peak_rss_kb {
        let cpu = |r: &Stages| {
            r.cpu_s.iter().find(|(n, _)| n == node).map(|(_, s)| 100.0 * s / args.seconds).unwrap_or(f64::NAN)
        };
        let sock_kb =
            sockets.peak_rss_kb.iter().find(|(n, _)| n == node).map(|(_, k)| *k as f64 / 1024.0).unwrap_or(f64::NAN);
        println!("| {node} | {:.1} | {:.1} | {:.1} | {sock_kb:.1} |", cpu(&paced), cpu(&sockets), *kb as f64 / 1024.0);
    }
    println!(
        "\nlock-step end-to-end p50 vs paced: {:.2}x; lock-step wall time {:.1} s (start-up and drain included)",
        percentile(&lockstep.stages[4], 0.5) / percentile(&paced.stages[4], 0.5),
        lockstep.wall_s
    );
    Ok(())
}
