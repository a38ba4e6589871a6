//! `mpf check`: validate a pipeline file without running it.

use super::PipelineArgs;
use std::process::ExitCode;

/// Validate a pipeline file without running it.
///
/// Finds unknown fields and kinds, dangling, duplicate or mistyped inputs, and
/// each node's config, every problem with file:line:column and the node id.
///
/// Example: mpf check pipelines/demo.toml --set source.config.speed=2
#[derive(Debug, clap::Args)]
#[command(verbatim_doc_comment)]
pub struct CheckArgs {
    #[command(flatten)]
    pub pipeline: PipelineArgs,
}

pub fn execute(args: CheckArgs) -> anyhow::Result<ExitCode> {
    let pipeline = args.pipeline.load_for_run()?;
    println!("{}: ok ({} nodes, {} topics)", args.pipeline.file.display(), pipeline.nodes.len(), pipeline.topics.len());
    for node in &pipeline.nodes {
        let inputs: Vec<String> =
            node.inputs.iter().map(|i| format!("{} <- {}", i.name, i.topics.join(", "))).collect();
        println!("  {:<18} {:<18} {}", node.id, node.kind, inputs.join("; "));
    }
    Ok(ExitCode::SUCCESS)
}
