//! `mpf attach`: extra nodes inside a running pipeline.

use super::{default_bin_dir, parse_duration, PipelineArgs};
use std::path::Path;
use std::process::ExitCode;
use std::time::Duration;

/// Start extra nodes (a logger, a controller) inside a running pipeline.
///
/// The nodes join the running pipeline's bus domain,
/// without restarting it. FILE's inputs may read any topic of the run (`node.output`, or `*`).
/// They get the latest sample at once (topic history) and run until Ctrl-C or the run ends.
///
/// Example: mpf attach 1a2b3c4d pipelines/attach-logger.toml
#[derive(Debug, clap::Args)]
#[command(verbatim_doc_comment)]
pub struct AttachArgs {
    /// The run: its id, a unique id prefix, or its pipeline name (see `mpf ps`).
    pub run: String,
    #[command(flatten)]
    pub pipeline: PipelineArgs,
    /// Stop the attached nodes after this long.
    #[arg(long, value_parser = parse_duration)]
    pub duration: Option<Duration>,
    /// Directory of the node binaries (default: beside this `mpf`).
    #[arg(long, env = "MPF_BIN_DIR")]
    pub bin_dir: Option<std::path::PathBuf>,
}

pub fn execute(args: AttachArgs, run_root: &Path) -> anyhow::Result<ExitCode> {
    let target = launcher::find_run(run_root, &args.run)?;
    let mut external = Vec::new();
    for topic in &target.topics {
        external.push((topic.name.clone(), topic.ty));
    }
    let fragment = args.pipeline.load_with(external)?;
    let options = launcher::LaunchOptions {
        run_root: run_root.to_path_buf(),
        bin_dir: args.bin_dir.unwrap_or_else(default_bin_dir),
        duration: args.duration,
        run_id: None,
        ready_timeout: Duration::from_secs(10),
    };
    let outcome = launcher::attach_to_run(&target, &fragment, &crate::node_kinds(), &options)?;
    super::run::print_outcome(&outcome);
    Ok(if outcome.success() { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}
