//! A pipeline file read for a run on this machine: validated with its `--set` overrides, the
//! settings a fast replay needs turned on, and what it needs from the machine checked.

use crate::preflight;
use pipeline_spec::{NodeDecl, NodeKindDescriptor, Pipeline};
use std::path::Path;

/// Loads and validates `file` with `overrides` (`NODE.KEY=VALUE`) against `kinds`, and
/// `external_topics` that a running graph already has (an attached fragment reads them).
pub fn load(
    file: &Path,
    overrides: &[String],
    kinds: &[NodeKindDescriptor],
    external_topics: Vec<(String, bus_types::TopicType)>,
) -> anyhow::Result<Pipeline> {
    let overrides = overrides
        .iter()
        .map(|o| pipeline_spec::parse_override(o))
        .collect::<Result<Vec<_>, _>>()
        .map_err(anyhow::Error::msg)?;
    let options = pipeline_spec::LoadOptions { overrides, external_topics };
    pipeline_spec::load_pipeline(file, kinds, &options).map_err(|diagnostics| {
        let n = diagnostics.0.len();
        anyhow::anyhow!("{diagnostics}\n{} invalid: {n} problem{}", file.display(), if n == 1 { "" } else { "s" })
    })
}

/// Loads and validates the pipeline, then readies it for a run here: what `mpf run` and
/// `mpf check` start with. A replay at speed 0 gets backpressure and the transformer's wait
/// for estimates; the files its nodes read and shared memory are checked (every problem named);
/// settings this machine cannot honour are warned of on stderr, and still run.
///
/// `file_writers` are the kinds whose config `file` is what they write, not a file they read
/// (loggers, the LSL recorder): the preflight does not ask for it to exist.
pub fn load_for_run(
    file: &Path,
    overrides: &[String],
    kinds: &[NodeKindDescriptor],
    file_writers: &[&str],
) -> anyhow::Result<Pipeline> {
    let mut pipeline = load(file, overrides, kinds, Vec::new())?;
    // A replay as fast as possible is lossless: publishers wait for full readers (unless the
    // file says `[bus] backpressure = false`, or lock-step already paces the source).
    if pipeline.bus.backpressure.is_none() && !pipeline.bus.lockstep {
        if let Some(node) = pipeline.nodes.iter().find(|n| is_fast_replay(n)) {
            tracing::info!(
                "`{}` replays at speed = 0: backpressure on, publishers wait for full readers (`--set bus.backpressure=false` to overwrite instead)",
                node.id
            );
            pipeline.bus.backpressure = Some(true);
        }
    }
    // Faster than real time the estimator's hop falls behind the frames' direct path: the
    // transformer holds each frame until the estimator has released past it, so it joins the
    // estimate a paced run joins (lock-step already lets one frame through at a time).
    if !pipeline.bus.lockstep && pipeline.nodes.iter().any(is_fast_replay) {
        for node in pipeline.nodes.iter_mut().filter(|n| n.kind == "frame-transformer") {
            if node.inputs.iter().any(|i| i.name == "object") {
                tracing::info!("`{}` holds each frame until the estimator has released past it (speed = 0)", node.id);
                node.config["wait_for_estimates"] = serde_json::Value::Bool(true);
            }
        }
    }
    let problems = preflight::problems(&pipeline, file_writers);
    if !problems.is_empty() {
        anyhow::bail!(
            "{}\n{}: cannot run here: {} problem{}",
            problems.join("\n"),
            file.display(),
            problems.len(),
            if problems.len() == 1 { "" } else { "s" }
        );
    }
    let realtime: Vec<(&str, &pipeline_spec::Realtime)> =
        pipeline.nodes.iter().map(|n| (n.id.as_str(), &n.realtime)).collect();
    for warning in pipeline_spec::machine_warnings(&realtime, pipeline_spec::cpus_online()) {
        eprintln!("{}: warning: {warning}", file.display());
    }
    Ok(pipeline)
}

/// A replay source as fast as possible (`speed = 0`).
fn is_fast_replay(node: &NodeDecl) -> bool {
    use mpf_mocap_source::Pacing;
    let pacing = node.config["speed"].as_f64().map(Pacing::from_speed);
    node.kind == "mocap-source" && node.config["backend"] == "replay" && pacing == Some(Pacing::AsFastAsPossible)
}
