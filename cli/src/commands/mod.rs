//! Subcommands.

mod annotate;
mod attach;
mod check;
mod doctor;
mod echo;
mod eval;
mod graph;
mod import;
mod inspect;
mod kinds;
mod kinematics;
mod ps;
mod recover;
mod run;
mod session;
mod synth;
mod train;

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

/// Predict, while a hand is still reaching, how it will grasp an object.
///
/// Pipelines (pipelines/*.toml) wire node processes that exchange pose samples over
/// iceoryx2 shared memory. Logs: set RUST_LOG (e.g. RUST_LOG=debug).
#[derive(Debug, Parser)]
#[command(name = "mpf", version, propagate_version = true)]
pub struct Cli {
    /// Where run directories (logs, specs, bus files) live.
    #[arg(long, global = true, env = "MPF_RUN_DIR", default_value = "/tmp/mpf/runs")]
    pub run_dir: PathBuf,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    Run(run::RunArgs),
    Check(check::CheckArgs),
    Graph(graph::GraphArgs),
    Ps(ps::PsArgs),
    Attach(attach::AttachArgs),
    Echo(echo::EchoArgs),
    Doctor(doctor::DoctorArgs),
    Kinds(kinds::KindsArgs),
    Synth(synth::SynthArgs),
    Train(train::TrainArgs),
    Eval(Box<eval::EvalArgs>),
    Recover(recover::RecoverArgs),
    Annotate(annotate::AnnotateArgs),
    Import(import::ImportArgs),
    Inspect(inspect::InspectArgs),
    Kinematics(kinematics::KinematicsArgs),
    Session(session::SessionArgs),
}

/// Runs a parsed command line; the exit code says whether a required node failed.
pub fn execute(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Run(args) => run::execute(args, &cli.run_dir),
        Command::Check(args) => check::execute(args),
        Command::Graph(args) => graph::execute(args),
        Command::Ps(args) => ps::execute(args, &cli.run_dir),
        Command::Attach(args) => attach::execute(args, &cli.run_dir),
        Command::Echo(args) => echo::execute(args, &cli.run_dir),
        Command::Doctor(args) => doctor::execute(args, &cli.run_dir),
        Command::Kinds(args) => kinds::execute(args),
        Command::Synth(args) => synth::execute(args),
        Command::Train(args) => train::execute(args),
        Command::Eval(args) => eval::execute(*args, &cli.run_dir),
        Command::Recover(args) => recover::execute(args),
        Command::Annotate(args) => annotate::execute(args),
        Command::Import(args) => import::execute(args),
        Command::Inspect(args) => inspect::execute(args),
        Command::Kinematics(args) => kinematics::execute(args),
        Command::Session(args) => session::execute(args, &cli.run_dir),
    }
}

/// Arguments shared by every command that reads a pipeline file.
#[derive(Debug, clap::Args)]
pub struct PipelineArgs {
    /// The pipeline file (pipelines/*.toml).
    pub file: PathBuf,
    /// Override a field: NODE.KEY=VALUE (e.g. source.config.speed=2.0); repeatable.
    #[arg(long = "set", value_name = "NODE.KEY=VALUE")]
    pub overrides: Vec<String>,
}

impl PipelineArgs {
    /// Loads and validates the pipeline, then readies it for a run on this machine
    /// ([`graph_run::load_for_run`]): what `mpf run` and `mpf check` start with.
    pub fn load_for_run(&self) -> anyhow::Result<pipeline_spec::Pipeline> {
        graph_run::load_for_run(&self.file, &self.overrides, &crate::node_kinds(), &crate::file_writers())
    }

    /// Loads and validates the pipeline, printing every problem found.
    pub fn load(&self) -> anyhow::Result<pipeline_spec::Pipeline> {
        self.load_with(Vec::new())
    }

    /// As [`Self::load`], with topics a running graph already has (an attached fragment).
    pub fn load_with(
        &self,
        external_topics: Vec<(String, bus_types::TopicType)>,
    ) -> anyhow::Result<pipeline_spec::Pipeline> {
        graph_run::load(&self.file, &self.overrides, &crate::node_kinds(), external_topics)
    }
}

/// Parses `10s`, `500ms`, `2m`, `1h` or a plain number of seconds.
pub fn parse_duration(text: &str) -> Result<std::time::Duration, String> {
    let text = text.trim();
    let (number, unit) = match text.find(|c: char| c.is_ascii_alphabetic()) {
        Some(i) => text.split_at(i),
        None => (text, "s"),
    };
    let value: f64 =
        number.trim().parse().map_err(|_| format!("`{text}` is not a duration; write e.g. 10s, 500ms, 2m"))?;
    let seconds = match unit {
        "ms" => value / 1000.0,
        "s" => value,
        "m" | "min" => value * 60.0,
        "h" => value * 3600.0,
        other => return Err(format!("unknown unit `{other}` in `{text}`; use ms, s, m or h")),
    };
    if !(seconds.is_finite() && seconds >= 0.0) {
        return Err(format!("`{text}` is not a duration"));
    }
    Ok(std::time::Duration::from_secs_f64(seconds))
}

/// The spec of a reader attached to a running pipeline (`mpf echo`, the capture console):
/// one input `input` reading `topic`, no outputs, in the run's bus domain.
pub fn attached_reader_spec(
    run: &launcher::RunRecord,
    node_id: String,
    kind: &str,
    input: &str,
    topic: node_kit::TopicRef,
) -> node_kit::NodeSpec {
    node_kit::NodeSpec {
        run_id: run.run_id.clone(),
        node_id,
        kind: kind.into(),
        bus_prefix: run.bus_prefix.clone(),
        bus_root: run.bus_root.clone(),
        inputs: vec![node_kit::InputSpec { name: input.into(), topics: vec![topic], buffer_size: run.buffer_size }],
        outputs: Vec::new(),
        config: serde_json::Value::Null,
        files: None,
        pipeline: serde_json::Value::Null,
        lockstep: None,
        attached: true,
        transport: Default::default(),
        socket_peers: Default::default(),
        realtime: Default::default(),
        backpressure: false, // a reader publishes nothing
    }
}

/// The directory holding the node binaries: beside the running `mpf`.
pub fn default_bin_dir() -> PathBuf {
    std::env::current_exe().ok().and_then(|p| p.parent().map(PathBuf::from)).unwrap_or_else(|| PathBuf::from("."))
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn cli_is_well_formed() {
        Cli::command().debug_assert();
    }

    #[test]
    fn durations() {
        assert_eq!(parse_duration("10s").unwrap().as_secs(), 10);
        assert_eq!(parse_duration("250ms").unwrap().as_millis(), 250);
        assert_eq!(parse_duration("2m").unwrap().as_secs(), 120);
        assert_eq!(parse_duration("3").unwrap().as_secs(), 3);
        assert!(parse_duration("ten").is_err());
        assert!(parse_duration("5 parsecs").is_err());
    }
}
