//! `mpf ps`: the running pipelines.

use std::path::Path;
use std::process::ExitCode;

/// List running pipelines with their run id and bus domain (--all: finished ones too).
#[derive(Debug, clap::Args)]
pub struct PsArgs {
    /// Include runs whose launcher is no longer alive.
    #[arg(long)]
    pub all: bool,
}

pub fn execute(args: PsArgs, run_root: &Path) -> anyhow::Result<ExitCode> {
    let runs = launcher::list_runs(run_root);
    let now_ms = node_kit::now_ns() / 1_000_000;
    println!(
        "{:<12} {:<16} {:>8} {:>9}  {:<7} {:<20} topics",
        "run", "pipeline", "pid", "uptime", "state", "bus prefix"
    );
    for (run, alive) in runs.iter().filter(|(_, alive)| args.all || *alive) {
        let uptime = format!("{}s", now_ms.saturating_sub(run.started_unix_ms) / 1000);
        println!(
            "{:<12} {:<16} {:>8} {:>9}  {:<7} {:<20} {}",
            run.run_id,
            run.pipeline,
            run.launcher_pid,
            if *alive { uptime } else { "-".into() },
            if *alive { "running" } else { "ended" },
            run.bus_prefix,
            run.topics.len()
        );
    }
    Ok(ExitCode::SUCCESS)
}
