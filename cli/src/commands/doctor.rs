//! `mpf doctor`: stale shared-memory files and dead bus nodes.

use std::path::Path;
use std::process::ExitCode;

/// Find what dead runs left behind (shared memory, bus directories); --fix cleans it.
///
/// Lists shared-memory files and bus directories left by runs whose launcher died (kill -9,
/// power loss), and cleans dead nodes in live runs. --fix removes the stale files; files of
/// running pipelines are never touched.
#[derive(Debug, clap::Args)]
pub struct DoctorArgs {
    /// Remove what was found.
    #[arg(long)]
    pub fix: bool,
}

pub fn execute(args: DoctorArgs, run_root: &Path) -> anyhow::Result<ExitCode> {
    let findings = launcher::doctor::examine(run_root, args.fix);
    let verb = if args.fix { "removed" } else { "stale" };
    for file in &findings.stale_shm {
        println!("{verb} shm file    {}", file.display());
    }
    for root in &findings.stale_roots {
        println!("{verb} bus root    {}", root.display());
    }
    if findings.dead_nodes_cleaned > 0 {
        println!("cleaned {} dead bus nodes in running pipelines", findings.dead_nodes_cleaned);
    }
    let n = findings.stale_shm.len() + findings.stale_roots.len();
    if n == 0 {
        println!("no stale bus files");
    } else if !args.fix {
        println!("{n} stale items; run `mpf doctor --fix` to remove them");
    }
    Ok(ExitCode::SUCCESS)
}
