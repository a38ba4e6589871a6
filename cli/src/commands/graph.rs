//! `mpf graph`: a picture of a pipeline.

use super::PipelineArgs;
use std::process::ExitCode;

/// Print a pipeline as a Mermaid flowchart (default) or Graphviz DOT.
///
/// Example: mpf graph pipelines/demo.toml --format dot | dot -Tpng > demo.png
#[derive(Debug, clap::Args)]
#[command(verbatim_doc_comment)]
pub struct GraphArgs {
    #[command(flatten)]
    pub pipeline: PipelineArgs,
    /// Output format.
    #[arg(long, value_enum, default_value_t = Format::Mermaid)]
    pub format: Format,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum Format {
    Mermaid,
    Dot,
}

pub fn execute(args: GraphArgs) -> anyhow::Result<ExitCode> {
    let pipeline = args.pipeline.load()?;
    let text = match args.format {
        Format::Mermaid => pipeline_spec::graph::mermaid(&pipeline),
        Format::Dot => pipeline_spec::graph::dot(&pipeline),
    };
    print!("{text}");
    Ok(ExitCode::SUCCESS)
}
