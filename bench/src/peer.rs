//! The best-known Rust dataflow beside mpf: the same three-process shape (source -> middle ->
//! sink, about 1 KB a sample, paced) on dora-rs (bench/dora: Rust nodes on `dora-node-api`
//! from crates.io, run by the dora CLI from PyPI) and on mpf's bus (`mpf-bench transport`'s
//! graph), one after the other in one run, so the ratios are rewritten with every benchmark run.
//! bench/run-all.sh sets dora up; the tests and .ci/run never do.

use crate::transport::{cpu_seconds, measure, percentile, record_cpu, RateResult, TransportArgs};
use anyhow::{bail, Context};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

#[derive(Debug, clap::Args)]
pub struct PeerArgs {
    /// Sample rates to compare (Hz).
    #[arg(long, value_delimiter = ',', default_value = "240,1000")]
    rates: Vec<f64>,
    /// Seconds per rate and system.
    #[arg(long, default_value_t = 60.0)]
    seconds: f64,
    /// The dora CLI (the PyPI wheel `dora-rs-cli`, which bench/run-all.sh installs).
    #[arg(long, env = "MPF_BENCH_DORA", default_value = "dora")]
    dora: PathBuf,
    /// Where bench/dora's nodes are built (`cargo build --release` in bench/dora).
    #[arg(long, default_value = "bench/dora/target/release")]
    nodes: PathBuf,
    #[arg(long, default_value = "/tmp/mpf-bench/peer")]
    work_dir: PathBuf,
}

impl PeerArgs {
    /// The dora side alone, at one rate, for another benchmark's table.
    pub(crate) fn dora_only(dora: PathBuf, nodes: PathBuf, seconds: f64, work_dir: PathBuf) -> Self {
        Self { rates: Vec::new(), seconds, dora, nodes, work_dir }
    }
}

/// One dora run's stamps, per sample: source send, relay receive, relay send, sink receive.
pub(crate) struct DoraRun {
    pub sent: u64,
    pub stamps: Vec<[u64; 4]>,
    cpu: Vec<(String, f64)>,
}

fn dora(args: &PeerArgs, command: &[&str], dir: &Path) -> anyhow::Result<()> {
    let status =
        Command::new(&args.dora).args(command).current_dir(dir).stdout(Stdio::null()).status().with_context(|| {
            format!(
                "cannot run `{} {}`; bench/run-all.sh installs the dora CLI",
                args.dora.display(),
                command.join(" ")
            )
        })?;
    if !status.success() {
        bail!("`dora {}` failed ({status})", command.join(" "));
    }
    Ok(())
}

/// The processes of the dora side by name (its nodes, and the CLI, daemon and coordinator).
fn dora_processes() -> Vec<(String, u32)> {
    let Ok(entries) = std::fs::read_dir("/proc") else { return Vec::new() };
    entries
        .flatten()
        .filter_map(|e| {
            let pid: u32 = e.file_name().to_str()?.parse().ok()?;
            let comm = std::fs::read_to_string(e.path().join("comm")).ok()?;
            let comm = comm.trim();
            let name = match comm {
                "dora-source" | "dora-relay" | "dora-sink" => comm.to_string(),
                "dora" => "dora daemon, coordinator, CLI".to_string(),
                _ => return None,
            };
            Some((name, pid))
        })
        .collect()
}

pub(crate) fn run_dora(rate: f64, args: &PeerArgs) -> anyhow::Result<DoraRun> {
    let dir = args.work_dir.join(format!("dora-{rate}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir)?;
    let nodes = std::fs::canonicalize(&args.nodes)
        .with_context(|| format!("{}: build bench/dora first (`cargo build --release` there)", args.nodes.display()))?;
    let samples = (rate * args.seconds) as u64;
    let out = dir.join("latency.txt");
    let node = |name: &str| nodes.join(name).display().to_string();
    std::fs::write(
        dir.join("dataflow.yml"),
        format!(
            "nodes:\n  - id: source\n    path: {}\n    outputs: [out]\n    env:\n      RATE_HZ: \"{rate}\"\n      SAMPLES: \"{samples}\"\n\
             \n  - id: relay\n    path: {}\n    inputs:\n      in: source/out\n    outputs: [out]\n\
             \n  - id: sink\n    path: {}\n    inputs:\n      in: relay/out\n    env:\n      OUT_FILE: \"{}\"\n",
            node("dora-source"),
            node("dora-relay"),
            node("dora-sink"),
            out.display()
        ),
    )?;
    dora(args, &["up"], &dir)?;
    let mut run = Command::new(&args.dora)
        .args(["start", "dataflow.yml", "--attach"])
        .current_dir(&dir)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .context("cannot start the dora dataflow")?;
    let mut cpu: Vec<(String, f64)> = Vec::new();
    while run.try_wait()?.is_none() {
        std::thread::sleep(Duration::from_millis(250));
        let mut now: Vec<(String, f64)> = Vec::new();
        for (name, pid) in dora_processes() {
            let seconds = cpu_seconds(pid).unwrap_or(0.0);
            match now.iter_mut().find(|(n, _)| *n == name) {
                Some(entry) => entry.1 += seconds,
                None => now.push((name, seconds)),
            }
        }
        for (name, seconds) in now {
            record_cpu(&mut cpu, &name, seconds);
        }
    }
    let _ = dora(args, &["destroy"], &dir);
    let text = std::fs::read_to_string(&out).with_context(|| format!("the dora sink wrote no {}", out.display()))?;
    let stamps = text
        .lines()
        .skip(1)
        .filter_map(|line| {
            let v: Vec<u64> = line.split_whitespace().filter_map(|w| w.parse().ok()).collect();
            (v.len() == 5).then(|| [v[1], v[2], v[3], v[4]])
        })
        .collect();
    Ok(DoraRun { sent: samples, stamps, cpu })
}

pub fn run(args: PeerArgs) -> anyhow::Result<()> {
    let bin_dir = crate::release_bin_dir()?;
    let mut rows = Vec::new();
    for &rate in &args.rates {
        eprintln!("measuring mpf at {rate} Hz for {} s ...", args.seconds);
        let transport = TransportArgs::new(vec![rate], args.seconds, args.work_dir.clone());
        let mpf: RateResult = measure(rate, "iceoryx2", &transport, &bin_dir)?;
        eprintln!("measuring dora-rs at {rate} Hz for {} s ...", args.seconds);
        let dora = run_dora(rate, &args)?;
        rows.push((rate, mpf, dora));
    }
    println!("| rate | system | sent | received | lost | hop 1 p50 / p99 (us) | hop 2 p50 / p99 (us) | source send -> sink p50 / p99 / p99.9 (us) | p50 vs mpf | p99 vs mpf | CPU s (nodes) |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for (rate, mpf, dora) in &rows {
        let us = |v: &[u64], q: f64| percentile(v, q);
        let node_cpu: f64 = mpf.cpu.iter().map(|(_, s)| s).sum();
        println!(
            "| {rate} Hz | mpf (iceoryx2) | {} | {} | {} | {:.1} / {:.1} | {:.1} / {:.1} | {:.1} / {:.1} / {:.1} | 1.00x | 1.00x | {node_cpu:.1} |",
            mpf.frames,
            mpf.recorded,
            mpf.frames.saturating_sub(mpf.recorded as u64),
            us(&mpf.hop1, 0.5),
            us(&mpf.hop1, 0.99),
            us(&mpf.hop2, 0.5),
            us(&mpf.hop2, 0.99),
            us(&mpf.from_send, 0.5),
            us(&mpf.from_send, 0.99),
            us(&mpf.from_send, 0.999),
        );
        let sorted = |f: &dyn Fn(&[u64; 4]) -> u64| {
            let mut v: Vec<u64> = dora.stamps.iter().map(f).collect();
            v.sort_unstable();
            v
        };
        let hop1 = sorted(&|s| s[1].saturating_sub(s[0]));
        let hop2 = sorted(&|s| s[3].saturating_sub(s[2]));
        let e2e = sorted(&|s| s[3].saturating_sub(s[0]));
        let nodes_cpu: f64 = dora.cpu.iter().filter(|(n, _)| n.starts_with("dora-")).map(|(_, s)| s).sum();
        let runtime_cpu: f64 = dora.cpu.iter().filter(|(n, _)| !n.starts_with("dora-")).map(|(_, s)| s).sum();
        println!(
            "| {rate} Hz | dora-rs 1.1.0 | {} | {} | {} | {:.1} / {:.1} | {:.1} / {:.1} | {:.1} / {:.1} / {:.1} | {:.2}x | {:.2}x | {nodes_cpu:.1} (+ {runtime_cpu:.1} daemon, coordinator, CLI) |",
            dora.sent,
            dora.stamps.len(),
            dora.sent.saturating_sub(dora.stamps.len() as u64),
            us(&hop1, 0.5),
            us(&hop1, 0.99),
            us(&hop2, 0.5),
            us(&hop2, 0.99),
            us(&e2e, 0.5),
            us(&e2e, 0.99),
            us(&e2e, 0.999),
            us(&e2e, 0.5) / us(&mpf.from_send, 0.5),
            us(&e2e, 0.99) / us(&mpf.from_send, 0.99),
        );
    }
    Ok(())
}
