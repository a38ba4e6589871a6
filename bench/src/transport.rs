//! Latency through three processes, read from the trace headers the logger recorded: source
//! send -> transformer receive (hop 1), transformer send -> logger receive (hop 2), and source
//! receive -> logger receive (end to end); per node CPU time and peak memory. Each rate runs on
//! the iceoryx2 bus and then, right after, on the Unix-socket baseline (`[bus] transport =
//! "unix-sockets"`): the same binaries, graph and samples.

use anyhow::{bail, Context};
use bus_types::{BusJson, MocapFrame, Pose, TopicType};
use nalgebra::{Isometry3, Vector3};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

#[derive(Debug, clap::Args)]
pub struct TransportArgs {
    /// Frame rates to measure, side by side (Hz).
    #[arg(long, value_delimiter = ',', default_value = "240,1000")]
    rates: Vec<f64>,
    /// Seconds per rate.
    #[arg(long, default_value_t = 30.0)]
    seconds: f64,
    /// Scratch directory (recordings, run dirs).
    #[arg(long, default_value = "/tmp/mpf-bench")]
    work_dir: PathBuf,
    /// Transports to compare: iceoryx2, unix-sockets.
    #[arg(long, value_delimiter = ',', default_value = "iceoryx2,unix-sockets")]
    transports: Vec<String>,
}

/// Keeps the largest CPU time seen per node (a polled process's time only grows; the last
/// poll before it exits is the closest to its total).
pub(crate) fn record_cpu(cpu: &mut Vec<(String, f64)>, node: &str, seconds: f64) {
    match cpu.iter_mut().find(|(n, _)| n == node) {
        Some(entry) => entry.1 = entry.1.max(seconds),
        None => cpu.push((node.to_string(), seconds)),
    }
}

/// CPU seconds (user + system) a process has used.
pub(crate) fn cpu_seconds(pid: u32) -> Option<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let rest = stat.rsplit_once(')')?.1;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64;
    Some(ticks / hz)
}

pub(crate) fn write_recording(path: &Path, rate_hz: f64, seconds: f64) -> anyhow::Result<u64> {
    write_recording_as(path, rate_hz, seconds, recording_io::SampleEncoding::default())
}

/// [`write_recording`] with the sample channels in `encoding`.
pub(crate) fn write_recording_as(
    path: &Path,
    rate_hz: f64,
    seconds: f64,
    encoding: recording_io::SampleEncoding,
) -> anyhow::Result<u64> {
    let n = (rate_hz * seconds) as u64;
    let options = recording_io::WriterOptions { sample_encoding: encoding, ..Default::default() };
    let mut writer = recording_io::RecordingWriter::create(path, options)?;
    let period = 1e9 / rate_hz;
    let object = Pose::from_isometry(&Isometry3::new(Vector3::new(0.5, 0.3, 0.0), Vector3::new(0.0, 0.0, 0.7)));
    for i in 0..n {
        let s = (i as f64 * 0.001).sin();
        let hand = Pose::from_isometry(&Isometry3::new(
            Vector3::new(0.2 + 0.1 * s, 0.1, 0.2),
            Vector3::new(0.1 * s, 0.2, 0.3),
        ));
        let capture = 1_700_000_000_000_000_000 + (i as f64 * period) as u64;
        let bodies = [(1, "hand", hand), (2, "object", object)];
        let frame = MocapFrame { frame_number: i, ..MocapFrame::of_bodies(i, capture, &bodies) };
        writer.write_sample("rig.mocap", TopicType::MocapFrame, &frame.to_json(), capture)?;
        if i % 1000 == 999 {
            writer.flush()?;
        }
    }
    writer.finish()?;
    Ok(n)
}

/// The `p` quantile of sorted nanoseconds, in microseconds.
pub(crate) fn percentile(sorted: &[u64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let index = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[index] as f64 / 1000.0
}

/// Resident and peak-resident memory (kB) of a process.
pub(crate) fn memory_kb(pid: u32) -> Option<(u64, u64)> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let field = |name: &str| {
        status
            .lines()
            .find(|l| l.starts_with(name))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse().ok())
    };
    Some((field("VmRSS:")?, field("VmHWM:")?))
}

pub(crate) fn node_pids(run_dir: &Path) -> Vec<(String, u32)> {
    let mut found = Vec::new();
    let needle = run_dir.display().to_string();
    for entry in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<u32>() else { continue };
        let Ok(cmdline) = std::fs::read(entry.path().join("cmdline")) else { continue };
        let cmdline = String::from_utf8_lossy(&cmdline).replace('\0', " ");
        if let Some(spec) = cmdline.split_whitespace().find(|a| a.starts_with(&needle) && a.ends_with(".json")) {
            let node = Path::new(spec).file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
            found.push((node, pid));
        }
    }
    found.sort();
    found
}

/// One rate on one transport: every hop's latency (ns, sorted), memory and CPU.
pub(crate) struct RateResult {
    rate: f64,
    transport: String,
    pub(crate) frames: u64,
    pub(crate) recorded: usize,
    gaps: String,
    pub(crate) hop1: Vec<u64>,
    pub(crate) hop2: Vec<u64>,
    end_to_end: Vec<u64>,
    /// Source send -> logger receive (what a peer measures from its source's send).
    pub(crate) from_send: Vec<u64>,
    memory: Vec<(String, u64, u64, u64)>, // node, rss early, rss late, peak
    pub(crate) cpu: Vec<(String, f64)>,   // node, CPU seconds over the run
}

impl TransportArgs {
    pub(crate) fn new(rates: Vec<f64>, seconds: f64, work_dir: PathBuf) -> Self {
        Self { rates, seconds, work_dir, transports: vec!["iceoryx2".into()] }
    }
}

/// What the nodes of a run used while it ran: CPU seconds, resident memory a fifth of the way in
/// (`early`) and at the end (`late`, with the high-water mark).
struct Watched {
    cpu: Vec<(String, f64)>,
    early: Vec<(String, u64)>,
    late: Vec<(String, u64, u64)>,
}

/// Polls the run's three nodes every 250 ms until `mpf run` exits.
fn watch(child: &mut std::process::Child, run_dir: &Path, seconds: f64) -> anyhow::Result<Watched> {
    let started = Instant::now();
    let mut watched = Watched { cpu: Vec::new(), early: Vec::new(), late: Vec::new() };
    while child.try_wait()?.is_none() {
        std::thread::sleep(Duration::from_millis(250));
        let pids = node_pids(run_dir);
        for (node, pid) in &pids {
            if let Some(seconds) = cpu_seconds(*pid) {
                record_cpu(&mut watched.cpu, node, seconds);
            }
        }
        let sample: Vec<(String, u64, u64)> =
            pids.iter().filter_map(|(n, p)| memory_kb(*p).map(|(rss, hwm)| (n.clone(), rss, hwm))).collect();
        if watched.early.is_empty()
            && started.elapsed() > Duration::from_secs_f64(seconds * 0.2 + 1.0)
            && sample.len() == 3
        {
            watched.early = sample.iter().map(|(n, rss, _)| (n.clone(), *rss)).collect();
        }
        if sample.len() == 3 {
            watched.late = sample;
        }
    }
    Ok(watched)
}

/// Each recorded hand sample's hops (source -> transformer -> logger), sorted.
fn add_hops(result: &mut RateResult, messages: &[recording_io::RecordedMessage]) -> anyhow::Result<()> {
    for message in messages {
        let json = message.json()?;
        let stamps = json["trace"]["stamps"].as_array().cloned().unwrap_or_default();
        if stamps.len() != 2 {
            continue;
        }
        let get = |i: usize, k: &str| stamps[i][k].as_u64().unwrap_or(0);
        let logger_recv = message.log_time;
        result.hop1.push(get(1, "recv_ns").saturating_sub(get(0, "send_ns")));
        result.hop2.push(logger_recv.saturating_sub(get(1, "send_ns")));
        result.end_to_end.push(logger_recv.saturating_sub(get(0, "recv_ns")));
        result.from_send.push(logger_recv.saturating_sub(get(0, "send_ns")));
    }
    for list in [&mut result.hop1, &mut result.hop2, &mut result.end_to_end, &mut result.from_send] {
        list.sort_unstable();
    }
    Ok(())
}

pub(crate) fn measure(rate: f64, transport: &str, args: &TransportArgs, bin_dir: &Path) -> anyhow::Result<RateResult> {
    // Short: iceoryx2 event sockets live under the run directory (Unix socket paths <= 107 bytes).
    let dir = args.work_dir.join(format!("r{rate}{}", &transport[..3]));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir)?;
    let recording = dir.join("in.mcap");
    let frames = write_recording(&recording, rate, args.seconds)?;
    let output = dir.join("out.mcap");
    let pipeline = dir.join("bench.toml");
    std::fs::write(&pipeline, format!(
        "[bus]\nbuffer_size = 4096\ntransport = \"{transport}\"\n[nodes.source]\nkind = \"mocap-source\"\nconfig = {{ backend = \"replay\", file = \"{}\" }}\n\
         [nodes.transformer]\nkind = \"frame-transformer\"\ninputs = {{ mocap = \"source.mocap\" }}\n\
         [nodes.logger]\nkind = \"logger\"\ninputs = {{ all = \"*\" }}\nconfig = {{ file = \"{}\", foxglove_views = false }}\n",
        recording.display(), output.display()))?;
    let run_root = dir.join("runs");
    let run_id = format!("b{}{}", rate as u64, &transport[..3]);
    let mut child = Command::new(bin_dir.join("mpf"))
        .env("MPF_RUN_DIR", &run_root)
        .args(["run", "--allow-loss"])
        .arg(&pipeline)
        .args(["--run-id", &run_id])
        .stdout(std::process::Stdio::null())
        .spawn()
        .context("cannot start mpf")?;
    let run_dir = run_root.join(&run_id);
    let Watched { cpu, early, late } = watch(&mut child, &run_dir, args.seconds)?;
    let recording = recording_io::read_recording(&output, |t| t == "/transformer/hand_in_object")?;
    let meta = recording_io::read_recording(&output, |_| false)?.metadata;
    let mut result = RateResult {
        rate,
        transport: transport.to_string(),
        cpu,
        frames,
        recorded: recording.messages.len(),
        gaps: meta.get("mpf.logger").and_then(|m| m.get("total.gaps").cloned()).unwrap_or_else(|| "?".into()),
        hop1: Vec::new(),
        hop2: Vec::new(),
        end_to_end: Vec::new(),
        from_send: Vec::new(),
        memory: Vec::new(),
    };
    add_hops(&mut result, &recording.messages)?;
    for (node, rss_late, hwm) in late {
        let rss_early = early.iter().find(|(n, _)| *n == node).map(|(_, r)| *r).unwrap_or(0);
        result.memory.push((node, rss_early, rss_late, hwm));
    }
    if result.recorded == 0 {
        bail!("no samples recorded at {rate} Hz; see {}", run_dir.join("logs").display());
    }
    Ok(result)
}

pub fn run(args: TransportArgs) -> anyhow::Result<()> {
    let bin_dir = crate::release_bin_dir()?;
    let mut results = Vec::new();
    for rate in &args.rates {
        for transport in &args.transports {
            eprintln!("measuring {rate} Hz on {transport} for {} s ...", args.seconds);
            results.push(measure(*rate, transport, &args, &bin_dir)?);
        }
    }
    println!("| rate | transport | frames | recorded | gaps | hop 1 p50 / p99 (us) | hop 2 p50 / p99 (us) | end-to-end p50 / p99 / p99.9 (us) | e2e p50 vs iceoryx2 | e2e p99 vs iceoryx2 |");
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for r in &results {
        let base = results.iter().find(|b| b.rate == r.rate).expect("the rate's first run");
        println!(
            "| {} Hz | {} | {} | {} | {} | {:.1} / {:.1} | {:.1} / {:.1} | {:.1} / {:.1} / {:.1} | {:.2}x | {:.2}x |",
            r.rate,
            r.transport,
            r.frames,
            r.recorded,
            r.gaps,
            percentile(&r.hop1, 0.5),
            percentile(&r.hop1, 0.99),
            percentile(&r.hop2, 0.5),
            percentile(&r.hop2, 0.99),
            percentile(&r.end_to_end, 0.5),
            percentile(&r.end_to_end, 0.99),
            percentile(&r.end_to_end, 0.999),
            percentile(&r.end_to_end, 0.5) / percentile(&base.end_to_end, 0.5),
            percentile(&r.end_to_end, 0.99) / percentile(&base.end_to_end, 0.99),
        );
    }
    println!();
    println!("| rate | transport | node | CPU time (s) | CPU % of one core | RSS at 20 % (MiB) | RSS at end (MiB) | peak RSS (MiB) |");
    println!("|---|---|---|---|---|---|---|---|");
    for r in &results {
        for (node, early, late, peak) in &r.memory {
            let cpu = r.cpu.iter().find(|(n, _)| n == node).map(|(_, s)| *s).unwrap_or(f64::NAN);
            println!(
                "| {} Hz | {} | {node} | {cpu:.2} | {:.1} | {:.1} | {:.1} | {:.1} |",
                r.rate,
                r.transport,
                100.0 * cpu / args.seconds,
                *early as f64 / 1024.0,
                *late as f64 / 1024.0,
                *peak as f64 / 1024.0
            );
        }
    }
    Ok(())
}
