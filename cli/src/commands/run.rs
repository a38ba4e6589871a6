//! `mpf run`: launch a pipeline and supervise it to the end.

use super::{default_bin_dir, parse_duration, PipelineArgs};
use std::path::Path;
use std::process::ExitCode;
use std::time::Duration;

/// Run a pipeline: every node its own process on a fresh shared-memory bus domain.
///
/// Stops when the sources finish (a replay's end), after --duration, or on Ctrl-C; then
/// stops nodes in graph order so every queued sample is drained and the logger closes its
/// file last. Exit status 1 if a required node failed.
///
/// Examples:
///   mpf run pipelines/replay.toml
///   mpf run pipelines/replay.toml --duration 10s --set source.config.speed=2.0
#[derive(Debug, clap::Args)]
#[command(verbatim_doc_comment)]
pub struct RunArgs {
    #[command(flatten)]
    pub pipeline: PipelineArgs,
    /// Stop after this long (e.g. 30s, 2m); default: until the sources finish or Ctrl-C.
    #[arg(long, value_parser = parse_duration)]
    pub duration: Option<Duration>,
    /// Name the run instead of a generated id (used by `mpf ps/attach/echo`): letters, digits,
    /// `-` and `_`, at most 64 characters.
    #[arg(long, value_parser = parse_run_id)]
    pub run_id: Option<String>,
    /// Directory of the node binaries (default: beside this `mpf`).
    #[arg(long, env = "MPF_BIN_DIR")]
    pub bin_dir: Option<std::path::PathBuf>,
    /// How long each node may take to open its ports at start-up.
    #[arg(long, value_parser = parse_duration, default_value = "10s")]
    pub ready_timeout: Duration,
    /// Exit 0 even when a recorder lost samples (deliberate overload or fault runs); the loss
    /// table is printed either way.
    #[arg(long)]
    pub allow_loss: bool,
    /// For a pipeline placed on several machines (`[hosts]`): run the part on this host, with
    /// the link (Zenoh) that carries the topics crossing to the others. Start each host's part
    /// with the same pipeline file; the run id gets the host appended (`<run-id>-<host>`).
    #[arg(long, value_name = "NAME")]
    pub host: Option<String>,
}

/// A run id names a directory and the bus's shared-memory files: a plain name.
fn parse_run_id(text: &str) -> Result<String, String> {
    let plain = text.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
    if text.is_empty() || text.len() > 64 || !plain {
        return Err(format!("`{text}` is not a run id: use 1 to 64 letters, digits, `-` or `_`"));
    }
    Ok(text.to_string())
}

/// Exit code of a run whose recorders lost samples (without `--allow-loss`).
pub const EXIT_LOST: u8 = 3;

pub fn execute(args: RunArgs, run_root: &Path) -> anyhow::Result<ExitCode> {
    let mut pipeline = args.pipeline.load_for_run()?;
    let mut run_id = args.run_id;
    match (&args.host, pipeline.hosts.is_empty()) {
        (None, false) => {
            let names: Vec<&str> = pipeline.hosts.iter().map(|h| h.name.as_str()).collect();
            anyhow::bail!(
                "{} places its nodes on hosts {}: start each host's part with `mpf run {} --host NAME`",
                pipeline.name,
                names.join(", "),
                pipeline.files.first().map(|f| f.display().to_string()).unwrap_or_default()
            );
        }
        (Some(host), _) => {
            pipeline = pipeline_spec::hosts::local_part(&pipeline, host)?;
            // Hosts may share a machine's shared memory (network namespaces): one domain each.
            run_id = run_id.map(|id| format!("{id}-{host}"));
            let ids: Vec<&str> = pipeline.nodes.iter().map(|n| n.id.as_str()).collect();
            tracing::info!(host = %host, nodes = ?ids, "running this host's part");
        }
        (None, true) => {}
    }
    let options = launcher::LaunchOptions {
        run_root: run_root.to_path_buf(),
        bin_dir: args.bin_dir.unwrap_or_else(default_bin_dir),
        duration: args.duration,
        run_id,
        ready_timeout: args.ready_timeout,
    };
    let outcome = launcher::run_pipeline(&pipeline, &crate::node_kinds(), &options)?;
    print_outcome(&outcome);
    let lost = print_losses(&outcome.run_dir);
    Ok(if !outcome.success() {
        ExitCode::FAILURE
    } else if lost > 0 && !args.allow_loss {
        eprintln!("error: recorders lost {lost} samples (table above); rerun with --allow-loss if that was deliberate");
        ExitCode::from(EXIT_LOST)
    } else {
        ExitCode::SUCCESS
    })
}

/// The loss table the recorders left (`<run dir>/losses/<node>.json`); returns the total lost.
fn print_losses(run_dir: &Path) -> u64 {
    let Ok(entries) = std::fs::read_dir(launcher::RunLayout::new(run_dir).losses_dir()) else { return 0 };
    let mut files: Vec<_> = entries.flatten().map(|e| e.path()).collect();
    files.sort();
    let mut total = 0;
    for file in files {
        let Some(report) =
            std::fs::read_to_string(&file).ok().and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        else {
            continue;
        };
        let gaps = report["gaps"].as_u64().unwrap_or(0);
        if gaps == 0 {
            continue;
        }
        total += gaps;
        let node = file.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        println!("\nLOST: recorder `{node}` ({}) is missing {gaps} samples:", report["file"].as_str().unwrap_or("?"));
        if let Some(topics) = report["by_topic"].as_object() {
            for (topic, n) in topics {
                println!("  {topic:<40} {n}");
            }
        }
    }
    total
}

/// The end-of-run table: each node, its restarts and how it ended.
pub fn print_outcome(outcome: &launcher::RunOutcome) {
    println!("{outcome}");
    // Summaries nodes left for the user (the online evaluation).
    if let Ok(entries) = std::fs::read_dir(outcome.layout().summaries_dir()) {
        let mut files: Vec<_> = entries.flatten().map(|e| e.path()).collect();
        files.sort();
        for file in files {
            if let Ok(text) = std::fs::read_to_string(&file) {
                println!("\n{text}");
            }
        }
    }
}
