//! `mpf-bench`: benchmarks that run the real binaries. Build everything first:
//! `cargo build --release --workspace`, then `target/release/mpf-bench transport`.

mod demo;
mod transport;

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
}

fn main() -> anyhow::Result<()> {
    match Cli::parse().command {
        Command::Transport(args) => transport::run(args),
        Command::Demo(args) => demo::run(args),
    }
}
