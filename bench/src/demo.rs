//! `mpf-bench demo`: the demo prediction graph paced at 240 Hz on the bus, the same on the
//! Unix-socket baseline, then lock-stepped as fast as it goes; latency per stage from the
//! prediction's trace headers, losses from the logger.

use crate::transport::percentile;
use anyhow::{bail, Context};
use bus_types::TopicType;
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
    /// Extra `--set KEY=VALUE` overrides for every run (e.g. `infer.realtime=false`).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
    /// Only the paced 240 Hz runs (bus default, bus real-time, sockets), for quick comparisons.
    #[arg(long)]
    pub paced_only: bool,
    /// The dora CLI: with it, the floor table also has dora-rs's source -> relay -> sink at
    /// 240 Hz in the same run (bench/run-all.sh installs it and builds bench/dora).
    #[arg(long, env = "MPF_BENCH_DORA")]
    pub dora: Option<PathBuf>,
    /// Where bench/dora's nodes are built.
    #[arg(long, default_value = "bench/dora/target/release")]
    pub dora_nodes: PathBuf,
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
    /// source -> transformer, transformer -> infer, inside infer, infer -> logger, end to end,
    /// and capture -> prediction (the source's receive stamp to infer's send).
    stages: [Vec<u64>; 6],
    /// What a Foxglove client subscribed to every channel of the live view saw.
    live: Option<crate::live::LiveClient>,
}

/// The demo without its live view (the graph the earlier measurements ran).
fn run_demo(name: &'static str, extra: &[String], args: &DemoArgs, bin_dir: &Path) -> anyhow::Result<Stages> {
    let without_view = ["--set".to_string(), "view.enabled=false".to_string()];
    run_graph(name, "pipelines/demo.toml", &[extra, &without_view[..]].concat(), args, bin_dir)
}

/// The demo with its live view and a WebSocket client subscribed to every channel.
fn run_live(extra: &[String], args: &DemoArgs, bin_dir: &Path) -> anyhow::Result<Stages> {
    let dir = args.work_dir.join("live").join("runs").join("live");
    let listen = std::time::Duration::from_secs_f64(args.seconds + 10.0);
    let client = std::thread::spawn(move || crate::live::watch(&dir, "view", listen));
    let mut run = run_graph("live", "pipelines/demo.toml", extra, args, bin_dir)?;
    run.live = Some(client.join().map_err(|_| anyhow::anyhow!("the live-view client panicked"))??);
    Ok(run)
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
        .args(args.overrides.iter().flat_map(|o| ["--set".to_string(), o.clone()]))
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
    let (predictions, gaps, stages) = prediction_stages(&output)?;
    Ok(Stages { name, predictions, gaps, wall_s, peak_rss_kb, cpu_s, stages, live: None })
}

/// From a run's recording: the predictions, the logger's `total.gaps`, and per prediction (us,
/// sorted) source -> transformer, transformer -> infer, inside infer, infer -> logger and end
/// to end (source receive -> logger receive), from its trace stamps.
/// The stage columns of a latency table row: p50 / p99 of the four hops (source->transformer,
/// transformer->infer, infer compute, infer->logger), then end to end p50 / p99 / p99.9, in us.
pub fn stage_cells(stages: &[Vec<u64>; 6]) -> String {
    let p = |i: usize, q: f64| percentile(&stages[i], q);
    let hops: Vec<String> = (0..4).map(|i| format!("{:.0} / {:.0}", p(i, 0.5), p(i, 0.99))).collect();
    format!("{} | {:.0} / {:.0} / {:.0}", hops.join(" | "), p(4, 0.5), p(4, 0.99), p(4, 0.999))
}

pub fn prediction_stages(output: &Path) -> anyhow::Result<(usize, String, [Vec<u64>; 6])> {
    // Every segment (a whole session rolls the logger over), streamed: the predictions of a
    // long run do not fit in memory as messages.
    let segments = recording_io::segment_chain(output);
    let last = segments.last().cloned().unwrap_or_else(|| output.to_path_buf());
    let metadata = recording_io::read_recording(&last, |_| false)?.metadata;
    let logger = metadata.get("mpf.logger");
    // A lock-stepped recording logs on the capture clock and keeps the receive time in
    // `publish_time`.
    let on_capture_clock = logger.and_then(|m| m.get("log_time")).is_some_and(|c| c == "capture");
    let mut stages: [Vec<u64>; 6] = Default::default();
    let (mut predictions, mut failure) = (0usize, None);
    recording_io::stream_session(output, |message| {
        if message.topic != "/infer/prediction" || failure.is_some() {
            return;
        }
        predictions += 1;
        let logger_recv = if on_capture_clock { message.publish_time } else { message.log_time };
        let json =
            match recording_io::decode_json_view(TopicType::GraspPrediction, message.message_encoding, message.data) {
                Ok(json) => json,
                Err(e) => {
                    failure = Some(e);
                    return;
                }
            };
        let Some(stamps) = json["trace"]["stamps"].as_array().filter(|s| s.len() == 3) else { return };
        let get = |i: usize, k: &str| stamps[i][k].as_u64().unwrap_or(0);
        stages[0].push(get(1, "recv_ns").saturating_sub(get(0, "send_ns")));
        stages[1].push(get(2, "recv_ns").saturating_sub(get(1, "send_ns")));
        stages[2].push(get(2, "send_ns").saturating_sub(get(2, "recv_ns")));
        stages[3].push(logger_recv.saturating_sub(get(2, "send_ns")));
        stages[4].push(logger_recv.saturating_sub(get(0, "recv_ns")));
        stages[5].push(get(2, "send_ns").saturating_sub(get(0, "recv_ns")));
    })?;
    if let Some(e) = failure {
        anyhow::bail!("{}: a prediction is not JSON: {e}", output.display());
    }
    for s in &mut stages {
        s.sort_unstable();
    }
    let gaps = logger.and_then(|m| m.get("total.gaps").cloned()).unwrap_or("?".into());
    Ok((predictions, gaps, stages))
}

/// The nodes the shipped pipelines give real-time treatment (`realtime = { .. }`).
const CRITICAL_PATH: [&str; 4] = ["source", "stub", "transformer", "infer"];

/// `--set` overrides that switch the critical path's real-time tables off.
fn realtime_off() -> Vec<String> {
    CRITICAL_PATH.iter().flat_map(|n| ["--set".to_string(), format!("{n}.realtime=false")]).collect()
}

pub fn run(args: DemoArgs) -> anyhow::Result<()> {
    let bin_dir = crate::release_bin_dir()?;
    let duration = ["--duration".to_string(), format!("{}s", args.seconds)];
    eprintln!("demo paced at 240 Hz for {} s, default scheduling ...", args.seconds);
    let paced = run_demo("paced", &[&duration[..], &realtime_off()].concat(), &args, &bin_dir)?;
    eprintln!("demo paced at 240 Hz for {} s, the pipeline's real-time settings ...", args.seconds);
    let realtime = run_demo("realtime", &duration, &args, &bin_dir)?;
    eprintln!("demo paced at 240 Hz for {} s on the Unix-socket baseline ...", args.seconds);
    let sockets = run_demo(
        "sockets",
        &[&duration[..], &["--set".into(), "bus.transport=unix-sockets".into()], &realtime_off()].concat(),
        &args,
        &bin_dir,
    )?;
    eprintln!(
        "demo paced at 240 Hz for {} s with the live view and a Foxglove client on every channel ...",
        args.seconds
    );
    let live = run_live(&duration, &args, &bin_dir)?;
    let mut runs = vec![paced, realtime, sockets, live];
    if !args.paced_only {
        // The rig streams at most 360 Hz; 1 kHz goes through the same graph from a recording
        // (replay.toml: the graph of demo.toml with a replay source).
        eprintln!("the same graph fed by a 1 kHz recording for {} s ...", args.seconds);
        let khz_file = args.work_dir.join("khz.mcap");
        std::fs::create_dir_all(&args.work_dir)?;
        crate::transport::write_recording(&khz_file, 1000.0, args.seconds)?;
        runs.push(run_graph(
            "khz",
            "pipelines/replay.toml",
            &["--set".into(), format!("source.config.file={}", khz_file.display())],
            &args,
            &bin_dir,
        )?);
        eprintln!("demo lock-stepped, {} trials ...", args.lockstep_trials);
        runs.push(run_demo(
            "lockstep",
            &[
                "--set".into(),
                "bus.lockstep=true".into(),
                "--set".into(),
                format!("source.config.trials={}", args.lockstep_trials),
            ],
            &args,
            &bin_dir,
        )?);
    }
    print_tables(&runs, args.seconds);
    eprintln!("the same computation in one process, no IPC, for {} s (the floor) ...", args.seconds);
    let floor = crate::floor::capture_to_prediction(args.seconds, Path::new("models/mpfnet-7d-k100.safetensors"))?;
    let dora = match &args.dora {
        Some(cli) => {
            eprintln!("dora-rs: source -> relay -> sink at 240 Hz for {} s ...", args.seconds);
            let peer = crate::peer::PeerArgs::dora_only(
                cli.clone(),
                args.dora_nodes.clone(),
                args.seconds,
                args.work_dir.join("dora"),
            );
            let run = crate::peer::run_dora(240.0, &peer)?;
            let mut e2e: Vec<u64> = run.stamps.iter().map(|s| s[3].saturating_sub(s[0])).collect();
            e2e.sort_unstable();
            Some((run.sent, e2e))
        }
        None => None,
    };
    print_floor(&floor, &runs, dora.as_ref());
    if let Some(live) = runs.iter().find(|r| r.name == "live") {
        print_live(live, &runs[1], args.seconds);
    }
    if let Some(lockstep) = runs.iter().find(|r| r.name == "lockstep") {
        println!(
            "\nlock-step end-to-end p50 vs paced: {:.2}x; lock-step wall time {:.1} s (start-up and drain included)",
            percentile(&lockstep.stages[4], 0.5) / percentile(&runs[0].stages[4], 0.5),
            lockstep.wall_s
        );
    }
    Ok(())
}

/// The latency table of every run, and the CPU and memory of each node in the paced runs
/// (`runs` starts with the paced, real-time and socket runs).
fn print_tables(runs: &[Stages], seconds: f64) {
    let [paced, realtime, sockets] = [&runs[0], &runs[1], &runs[2]];
    println!("| run | predictions | gaps | rate | source->transformer p50/p99 | transformer->infer p50/p99 | infer compute p50/p99 | infer->logger p50/p99 | end-to-end p50 / p99 / p99.9 (us) | e2e p50 vs paced |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for r in runs {
        let rate = match r.name {
            "lockstep" => format!("{:.0} frames/s", r.predictions as f64 / r.wall_s),
            "khz" => "1000 Hz".to_string(),
            _ => "240 Hz".to_string(),
        };
        println!(
            "| {} | {} | {} | {rate} | {} | {:.2}x |",
            r.name,
            r.predictions,
            r.gaps,
            stage_cells(&r.stages),
            percentile(&r.stages[4], 0.5) / percentile(&paced.stages[4], 0.5),
        );
    }
    println!("\n| node (paced 240 Hz runs) | CPU % of one core, bus | CPU % of one core, bus real-time | CPU % of one core, sockets | peak RSS (MiB), bus | peak RSS (MiB), sockets |\n|---|---|---|---|---|---|");
    for (node, kb) in &paced.peak_rss_kb {
        let cpu =
            |r: &Stages| r.cpu_s.iter().find(|(n, _)| n == node).map(|(_, s)| 100.0 * s / seconds).unwrap_or(f64::NAN);
        let sock_kb =
            sockets.peak_rss_kb.iter().find(|(n, _)| n == node).map(|(_, k)| *k as f64 / 1024.0).unwrap_or(f64::NAN);
        println!(
            "| {node} | {:.1} | {:.1} | {:.1} | {:.1} | {sock_kb:.1} |",
            cpu(paced),
            cpu(realtime),
            cpu(sockets),
            *kb as f64 / 1024.0
        );
    }
}

/// Capture to prediction: the graph's runs beside the same computation in one thread, and
/// (given) dora-rs's two hops with no computation: (samples sent, sorted latencies).
fn print_floor(floor: &[u64], runs: &[Stages], dora: Option<&(u64, Vec<u64>)>) {
    let cells =
        |v: &[u64]| format!("{:.0} / {:.0} / {:.0}", percentile(v, 0.5), percentile(v, 0.99), percentile(v, 0.999));
    println!("\n| capture -> prediction (us) | samples | p50 / p99 / p99.9 | p50 over the floor |\n|---|---|---|---|");
    println!("| one process, one thread, no IPC (floor) | {} | {} | 1.00x |", floor.len(), cells(floor));
    for r in runs.iter().filter(|r| r.name != "lockstep") {
        let ratio = percentile(&r.stages[5], 0.5) / percentile(floor, 0.5);
        println!("| graph: {} | {} | {} | {ratio:.2}x |", r.name, r.stages[5].len(), cells(&r.stages[5]));
    }
    if let Some((sent, e2e)) = dora {
        // No network and no transform: what dora adds is its transport alone, to set beside
        // what the graph adds over the floor.
        println!(
            "| dora-rs 1.1.0: source -> relay -> sink, 1 KB, no computation ({} of {sent} received) | {} | {} | - |",
            e2e.len(),
            e2e.len(),
            cells(e2e)
        );
    }
}

/// The live-view run beside the same graph without it (`realtime`, both with the shipped
/// real-time settings): what a connected Foxglove client costs and sees.
fn print_live(live: &Stages, without: &Stages, seconds: f64) {
    let Some(client) = &live.live else { return };
    let e2e = |r: &Stages, q| percentile(&r.stages[4], q);
    let view_cpu = live.cpu_s.iter().find(|(n, _)| n == "view").map(|(_, s)| 100.0 * s / seconds).unwrap_or(f64::NAN);
    let to_client = |q| percentile(&client.prediction_latency_ns, q);
    println!("\n| live view (a WebSocket client on every channel) | value |\n|---|---|");
    println!("| gaps in the graph (logger) | {} |", live.gaps);
    println!(
        "| source receive -> client receive, predictions p50 / p99 / p99.9 (us) | {:.0} / {:.0} / {:.0} ({} predictions) |",
        to_client(0.5),
        to_client(0.99),
        to_client(0.999),
        client.prediction_latency_ns.len()
    );
    println!(
        "| end-to-end to the logger p50 / p99 (us), with the view / without | {:.0} / {:.0} / {:.0} / {:.0} |",
        e2e(live, 0.5),
        e2e(live, 0.99),
        e2e(without, 0.5),
        e2e(without, 0.99)
    );
    println!("| view node CPU, % of one core | {view_cpu:.1} |");
    let total: u64 = client.per_topic.values().sum();
    println!("| messages the client received | {total} on {} channels |", client.per_topic.len());
}

#[derive(Debug, clap::Args)]
pub struct SessionArgs {
    /// Trials of the synthetic session (made once with `mpf synth`, then reused).
    #[arg(long, default_value_t = 400)]
    pub trials: usize,
    /// Seed of the session (6: one the shipped model never saw; it was trained on seed 1).
    #[arg(long, default_value_t = 6)]
    pub seed: u64,
    #[arg(long, default_value = "/tmp/mpf-bench/session")]
    pub work_dir: PathBuf,
    /// The session file's and the logger's sample encoding (`protobuf`, the default, or
    /// `json`: the previous default, to run side by side).
    #[arg(long, default_value = "protobuf")]
    pub encoding: String,
}

/// `mpf-bench session`: a whole synthetic session replayed at `speed = 0` through the
/// prediction graph (`replay.toml`, backpressure on): frames/s, samples lost, every node's
/// peak memory, predictions.
pub fn run_session(args: SessionArgs) -> anyhow::Result<()> {
    let bin_dir = crate::release_bin_dir()?;
    std::fs::create_dir_all(&args.work_dir)?;
    let session = args.work_dir.join(format!("session-{}-seed{}-{}.mcap", args.trials, args.seed, args.encoding));
    if !session.exists() {
        eprintln!("synthesising a {}-trial session (seed {}) ...", args.trials, args.seed);
        let status = Command::new(bin_dir.join("mpf"))
            .args(["synth", "--trials", &args.trials.to_string(), "--seed", &args.seed.to_string()])
            .args(["--encoding", &args.encoding, "--out"])
            .arg(&session)
            .status()
            .context("cannot run mpf synth")?;
        if !status.success() {
            bail!("mpf synth failed");
        }
    }
    let frames = {
        let mut n = 0usize;
        recording_io::stream_messages(&session, |m| n += usize::from(m.topic == "/rig/mocap"))?;
        n
    };
    let file_mb = std::fs::metadata(&session)?.len() as f64 / 1e6;
    eprintln!("replaying {frames} frames ({file_mb:.0} MB) at speed 0 through the prediction graph ...");
    let demo_args = DemoArgs {
        seconds: 0.0,
        lockstep_trials: 0,
        work_dir: args.work_dir.clone(),
        overrides: vec![],
        paced_only: true,
        dora: None,
        dora_nodes: PathBuf::new(),
    };
    let run = run_graph(
        "session",
        "pipelines/replay.toml",
        &[
            "--set".into(),
            format!("source.config.file={}", session.display()),
            "--set".into(),
            "source.config.speed=0".into(),
            "--set".into(),
            format!("logger.config.encoding={}", args.encoding),
        ],
        &demo_args,
        &bin_dir,
    )?;
    println!("| session | encoding | frames | file MB | predictions | gaps | wall s (start-up included) | frames/s |");
    println!("|---|---|---|---|---|---|---|---|");
    println!(
        "| {} trials | {} | {frames} | {file_mb:.0} | {} | {} | {:.1} | {:.0} |",
        args.trials,
        args.encoding,
        run.predictions,
        run.gaps,
        run.wall_s,
        frames as f64 / run.wall_s
    );
    let logged: u64 = recording_io::segment_chain(&args.work_dir.join("session").join("out.mcap"))
        .iter()
        .filter_map(|p| std::fs::metadata(p).ok())
        .map(|m| m.len())
        .sum();
    println!("\nThe logger's recording of the run (every topic, no views): {:.0} MB.", logged as f64 / 1e6);
    println!("\n| node | peak RSS (MiB) | CPU s |\n|---|---|---|");
    for (node, kb) in &run.peak_rss_kb {
        let cpu = run.cpu_s.iter().find(|(n, _)| n == node).map(|(_, s)| *s).unwrap_or(f64::NAN);
        println!("| {node} | {:.1} | {cpu:.1} |", *kb as f64 / 1024.0);
    }
    Ok(())
}
