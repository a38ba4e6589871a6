//! The online evaluation (`mpf eval --online`): a whole recorded session replayed through a
//! prediction pipeline, what the graph predicted scored by its online-eval node, beside the same
//! model scored offline on the same reaches (`mpf eval --model`). The two are computed by the same scoring code
//! (`reach::score`), so a difference is the graph's: frames lost, late or transformed
//! differently, an estimator's noise.

use crate::report::{OnlineReport, PLOT_FILE};
use anyhow::{bail, Context};
use evaluation::dataset::{by_object, load_fields};
use mpf_online_eval::OnlineScores;
use object_catalogue::Catalogue;
use pipeline_spec::NodeKindDescriptor;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The pipeline `--online` uses when none is named.
pub const DEFAULT_PIPELINE: &str = "pipelines/replay.toml";

/// The nodes of a prediction pipeline that `--online` needs to know by id.
struct Roles {
    source: String,
    infer: String,
    online_eval: String,
    /// Loggers and live views: switched off (an evaluation records only its tables).
    recorders: Vec<String>,
}

fn roles(pipeline: &pipeline_spec::Pipeline, file: &Path) -> anyhow::Result<Roles> {
    let first = |kind: &str, what: &str| {
        pipeline.nodes.iter().find(|n| n.kind == kind).map(|n| n.id.clone()).ok_or_else(|| {
            anyhow::anyhow!(
                "{} has no `{kind}` node ({what}); --online needs a prediction pipeline such as {DEFAULT_PIPELINE}",
                file.display()
            )
        })
    };
    let source = pipeline
        .nodes
        .iter()
        .find(|n| n.kind == "mocap-source" && n.config["backend"] == "replay")
        .map(|n| n.id.clone())
        .ok_or_else(|| {
            anyhow::anyhow!(
                "{} has no replay source (a `mocap-source` with backend = \"replay\"); --online replays the session through it: use {DEFAULT_PIPELINE}",
                file.display()
            )
        })?;
    Ok(Roles {
        source,
        infer: first("mpfnet-infer", "the network")?,
        online_eval: first("online-eval", "the scorer")?,
        recorders: pipeline
            .nodes
            .iter()
            .filter(|n| n.kind == "logger" || n.kind == "foxglove-view")
            .map(|n| n.id.clone())
            .collect(),
    })
}

/// A path as a TOML string for `--set` (the override parser reads TOML values).
fn toml_string(path: &Path) -> String {
    serde_json::to_string(&path.display().to_string()).expect("a string serialises")
}

/// What to evaluate online, and where.
#[derive(Debug, Clone)]
pub struct OnlineRequest {
    /// The annotated session replayed.
    pub session: PathBuf,
    /// The prediction pipeline ([`DEFAULT_PIPELINE`] in the CLI).
    pub pipeline: PathBuf,
    /// `NODE.KEY=VALUE` overrides, applied after the evaluation's own (so they can undo any).
    pub overrides: Vec<String>,
    /// The model the inference node runs, in place of the pipeline's.
    pub model: Option<PathBuf>,
    /// Only these objects (catalogue names); empty: every object of the session.
    pub objects: Vec<String>,
    /// The node binaries.
    pub bin_dir: PathBuf,
    /// Where run directories are made.
    pub run_root: PathBuf,
    /// Where `online.md`, its plot, `online.json` and `reach.md` are written.
    pub out_dir: PathBuf,
    /// The command line shown in the report.
    pub command: String,
}

/// What an online evaluation found, as written to its `out_dir`.
#[derive(Debug)]
pub struct OnlineEvaluation {
    /// `online.md`.
    pub markdown: String,
    /// Whether every percentage agrees within [`AGREEMENT_POINTS`].
    pub agree: bool,
    /// The graph's scores (`online.json`).
    pub online: OnlineScores,
    /// The run the graph had.
    pub run_id: String,
}

/// Runs the online evaluation of `request` with these node kinds (the kinds' registry and the
/// kinds whose `file` is written, as [`crate::load_for_run`] takes them) and writes its files.
pub fn evaluate_online(
    request: &OnlineRequest,
    kinds: &[NodeKindDescriptor],
    file_writers: &[&str],
) -> anyhow::Result<OnlineEvaluation> {
    let file = &request.pipeline;
    let probe = crate::load(file, &request.overrides, kinds, Vec::new())?;
    let roles = roles(&probe, file)?;
    let session = request.session.as_path();
    if !session.is_file() {
        bail!("--online {}: no such recording; record one with `mpf session` or `mpf synth`", session.display());
    }
    let pipeline = replay_pipeline(request, &roles, kinds, file_writers)?;
    let infer = pipeline.nodes.iter().find(|n| n.id == roles.infer).context("the inference node")?;
    let infer_config: mpf_mpfnet_infer::Config = serde_json::from_value(infer.config.clone())
        .with_context(|| format!("{}: node `{}`'s config", file.display(), roles.infer))?;

    // Offline first: it reads the session (its frame count, its hash) and fails early on a
    // recording without annotations, before a graph is started.
    let offline = score_offline(request, &infer_config)?;
    let frames = offline.dataset.frames;
    eprintln!("replaying {} ({frames} frames) through {} ...", session.display(), file.display());
    let (outcome, wall, online) = run_graph(request, &pipeline, &roles, kinds)?;

    let out_dir = &request.out_dir;
    std::fs::create_dir_all(out_dir)?;
    let report = OnlineReport {
        command: request.command.clone(),
        session,
        session_hash: &offline.dataset.hash,
        pipeline: file,
        model: &infer_config.model,
        sequence_head: offline.sequence_head,
        run_id: &outcome.run_id,
        wall,
        frames,
        online: &online,
        offline: &offline.scores,
    };
    let (markdown, agree) = report.markdown();
    let row = evaluation::reach_report::ReachRow {
        label: format!("model {} on {}, offline", infer_config.model.display(), session.display()),
        stem: "reach_offline".into(),
        eval: &offline.scores,
        sequence_seconds: 0.0,
    };
    evaluation::reach_report::write(out_dir, &[row], 1)?;
    std::fs::write(out_dir.join("online.md"), &markdown)?;
    std::fs::write(out_dir.join(PLOT_FILE), report.plot())?;
    std::fs::write(out_dir.join("online.json"), serde_json::to_vec_pretty(&online)?)?;
    Ok(OnlineEvaluation { markdown, agree, online, run_id: outcome.run_id })
}

/// The pipeline set to replay `session` as fast as the graph goes, recorders off, with the
/// model asked for; the user's `--set`s come after ours, so they can undo any of them.
fn replay_pipeline(
    request: &OnlineRequest,
    roles: &Roles,
    kinds: &[NodeKindDescriptor],
    file_writers: &[&str],
) -> anyhow::Result<pipeline_spec::Pipeline> {
    let mut overrides = vec![
        format!("{}.config.file={}", roles.source, toml_string(&request.session)),
        format!("{}.config.speed=0", roles.source),
    ];
    overrides.extend(roles.recorders.iter().map(|id| format!("{id}.enabled=false")));
    if let Some(model) = &request.model {
        overrides.push(format!("{}.config.model={}", roles.infer, toml_string(model)));
    }
    overrides.extend(request.overrides.iter().cloned());
    crate::load_for_run(&request.pipeline, &overrides, kinds, file_writers)
}

/// The session's reaches scored offline by the model the graph runs.
struct Offline {
    dataset: evaluation::dataset::Dataset,
    sequence_head: bool,
    scores: grasp_model::ReachEvaluation,
}

fn score_offline(request: &OnlineRequest, infer_config: &mpf_mpfnet_infer::Config) -> anyhow::Result<Offline> {
    let session = &request.session;
    let bar = indicatif::ProgressBar::new_spinner().with_message(format!("reading {}", session.display()));
    let dataset = load_fields(&[session.to_path_buf()], &motion_field::FieldOptions::default(), &bar)?;
    bar.finish_and_clear();
    let groups = by_object(&dataset.points, &Catalogue::ycb(), &request.objects)?;
    let model = mpfnet::checkpoint::ModelFile::load(&infer_config.model).with_context(|| {
        format!("mpf eval --online cannot use {}; train one with `mpf train`", infer_config.model.display())
    })?;
    let sequence_head = groups.keys().any(|&id| model.object(id).is_some_and(|o| o.sequence.is_some()));
    let bar =
        indicatif::ProgressBar::new_spinner().with_message("scoring the model offline, every frame of every reach");
    bar.enable_steady_tick(Duration::from_millis(200));
    let scores =
        evaluation::experiment::score_model(&model, groups.keys().copied(), &dataset.tracks, &infer_config.reach, 1)
            .map_err(|e| anyhow::anyhow!("{}: {e}", infer_config.model.display()))?;
    bar.finish_and_clear();
    Ok(Offline { dataset, sequence_head, scores })
}

/// Runs the graph to its end and reads the online evaluation node's scores.
fn run_graph(
    request: &OnlineRequest,
    pipeline: &pipeline_spec::Pipeline,
    roles: &Roles,
    kinds: &[NodeKindDescriptor],
) -> anyhow::Result<(launcher::RunOutcome, Duration, OnlineScores)> {
    let options = launcher::LaunchOptions {
        run_root: request.run_root.clone(),
        bin_dir: request.bin_dir.clone(),
        duration: None,
        run_id: None,
        ready_timeout: Duration::from_secs(10),
    };
    let started = Instant::now();
    let outcome = launcher::run_pipeline(pipeline, kinds, &options)?;
    let wall = started.elapsed();
    if !outcome.success() {
        bail!("the graph run failed ({}):\n{outcome}", outcome.reason);
    }
    let scores_file = outcome.layout().scores_dir().join(format!("{}.json", roles.online_eval));
    let text = std::fs::read(&scores_file).with_context(|| {
        format!(
            "node `{}` left no scores ({}); its log is in {}",
            roles.online_eval,
            scores_file.display(),
            outcome.layout().logs_dir().display()
        )
    })?;
    let online: OnlineScores = serde_json::from_slice(&text)
        .with_context(|| format!("{}: not an online evaluation's scores", scores_file.display()))?;
    Ok((outcome, wall, online))
}
