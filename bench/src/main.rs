//! `mpf-bench`: benchmarks that run the real binaries. Build everything first:
//! `cargo build --release --workspace`, then `target/release/mpf-bench transport`.

mod demo;
mod floor;
mod hosts;
mod import;
mod inference;
mod live;
mod peer;
mod recording;
mod soak;
mod training;
mod transport;
mod zenoh_floor;

use clap::{Parser, Subcommand};

/// mpf benchmarks (results as Markdown on stdout, to paste into BENCHMARKS.md).
#[derive(Debug, Parser)]
#[command(name = "mpf-bench")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Per-hop and end-to-end latency through source -> transformer -> logger, with each
    /// process's resident memory over the run.
    Transport(transport::TransportArgs),
    /// The demo prediction graph (synthetic rig -> stub -> transformer -> mpfnet-infer ->
    /// online-eval, logger): per-stage latency paced at 240 Hz and lock-stepped at full speed.
    Demo(demo::DemoArgs),
    /// MPFNet single-sample latency and batch throughput beside PyTorch (CPU) on the same
    /// weights and inputs, outputs compared.
    Inference(inference::InferenceArgs),
    /// Training MPFNet, mpf beside PyTorch (CPU, one thread each) on the same data, initial
    /// weights, architecture, batch size and epochs: time and held-out accuracy.
    Training(training::TrainingArgs),
    /// Logger throughput into MCAP (lock-stepped: nothing lost; free-running: what it keeps up
    /// with) and replay read throughput.
    Recording(recording::RecordingArgs),
    /// `mpf import` on a synthetic session written in every lab format (Motive CSV with bodies or
    /// markers only, C3D float or integer, QTM TSV of markers or bodies): frames/s, memory.
    Import(import::ImportArgs),
    /// A whole synthetic session replayed as fast as possible (speed 0, backpressure) through
    /// the prediction graph: frames/s, loss, every node's peak memory.
    Session(demo::SessionArgs),
    /// The prediction graph split over two hosts (network namespaces, needs root) over Zenoh,
    /// beside the same graph on one host: loss, per-stage and cross-host latency.
    Hosts(hosts::HostsArgs),
    /// The demo graph for a long run (30 min): each node's memory over time, growth per hour.
    Soak(soak::SoakArgs),
    /// dora-rs beside mpf: the same three-process shape, 1 KB samples, paced; latency, loss,
    /// CPU (set up by bench/run-all.sh: the dora CLI from PyPI, bench/dora's nodes).
    Peer(peer::PeerArgs),
    /// Raw Zenoh, one side of it (the floor `hosts` runs in each namespace): a publisher or a
    /// subscriber with the link's session settings and sample size.
    #[command(hide = true)]
    ZenohProbe(zenoh_floor::ProbeArgs),
}

/// Where the release binaries are: beside `mpf-bench`, with `mpf` among them.
pub(crate) fn release_bin_dir() -> anyhow::Result<std::path::PathBuf> {
    let dir = std::env::current_exe()?.parent().map(std::path::Path::to_path_buf).unwrap_or_default();
    if !dir.join("mpf").is_file() {
        anyhow::bail!(
            "`mpf` not found beside mpf-bench in {}; run `cargo build --release --workspace` first",
            dir.display()
        );
    }
    Ok(dir)
}

/// A file of the workspace (benchmarks run from anywhere).
pub(crate) fn workspace_file(relative: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(relative)
}

fn main() -> anyhow::Result<()> {
    match Cli::parse().command {
        Command::Transport(args) => transport::run(args),
        Command::Demo(args) => demo::run(args),
        Command::Session(args) => demo::run_session(args),
        Command::Hosts(args) => hosts::run(args),
        Command::Inference(args) => inference::run(args),
        Command::Training(args) => training::run(args),
        Command::Recording(args) => recording::run(args),
        Command::Soak(args) => soak::run(args),
        Command::Peer(args) => peer::run(args),
        Command::Import(args) => import::run(args),
        Command::ZenohProbe(args) => zenoh_floor::run(args),
    }
}
