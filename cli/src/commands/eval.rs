//! `mpf eval`: MPFNet beside kNN under the point, trial and subject protocols.

use super::train::{stub_error_model, InputChoice, ModelArgs, NoiseChoice};
use anyhow::Context;
use evaluation::dataset::{by_object, data_label, load_fields};
use evaluation::experiment::ExperimentConfig;
use evaluation::protocols::{protocol_folds, run_configuration, Configuration, ProtocolKind};
use evaluation::results::{write_report, ReportHeader};
use evaluation::shift::ShiftSettings;
use evaluation::training::TrainSettings;
use motion_field::eval::Protocol;
use motion_field::{FieldOptions, PoseMetric};
use mpfnet::checkpoint::InputKind;
use object_catalogue::Catalogue;
use std::path::PathBuf;
use std::process::ExitCode;
use synthetic_rig::KinematicFamily;

/// Score MPFNet and its baselines on a recording (protocols, a trained model, or online).
///
/// Evaluates MPFNet and the kNN baseline on a recording: for every combination of protocol,
/// input, K and noise, train on the protocol's training part and score the held-out part.
/// Writes `results.md`, `results.csv` and SVG plots into --out-dir.
///
/// Protocols: `point` (random points; the paper's, flattering), `trial` (whole trials held
/// out), `subject` (leave one subject out, every subject in turn).
///
/// Examples:
///   mpf eval --data recordings/full.mcap --protocol point,trial --inputs 7d,3d --out-dir results/main
///   mpf eval --data recordings/full.mcap --ks 1,5,10,20,50,100 --inputs 3d,7d --noises none,default \
///            --protocol point,trial --out-dir results/paper-table
///   mpf eval --data day1.annotated.mcap,day2.annotated.mcap --protocol trial,subject --out-dir results/lab
///   mpf eval --data my-session.mcap --model models/mpfnet-7d-k100.safetensors --out-dir results/mine
///   (a trained model on every reach of a recording; no training, no protocol)
///   mpf eval --online my-session.mcap --pipeline pipelines/replay.toml --out-dir results/online
///   (the whole session replayed through the prediction graph, scored beside the same model
///   offline; --set stub.config.mode=passthrough for mocap-grade object poses)
#[derive(Debug, clap::Args)]
#[command(verbatim_doc_comment)]
pub struct EvalArgs {
    /// Recordings with mocap frames and trial annotations; several at once (one per subject or
    /// day): `--data a.mcap,b.mcap`.
    #[arg(long, num_args = 1.., value_delimiter = ',')]
    pub data: Vec<PathBuf>,
    /// Replay this whole annotated session through a prediction pipeline (--pipeline), as fast
    /// as the graph goes without losing a sample, score what the graph predicted and write it
    /// beside the same model scored offline (online.md, reach.md). The pipeline's model, or
    /// --model; its loggers and live views are switched off.
    #[arg(long, value_name = "SESSION.mcap", conflicts_with = "data")]
    pub online: Option<PathBuf>,
    /// The prediction pipeline of --online [default: pipelines/replay.toml].
    #[arg(long, value_name = "P.toml", requires = "online")]
    pub pipeline: Option<PathBuf>,
    /// --online: override a pipeline field, as `mpf run --set` does; repeatable.
    #[arg(long = "set", value_name = "NODE.KEY=VALUE", requires = "online")]
    pub overrides: Vec<String>,
    /// --online: directory of the node binaries (default: beside this `mpf`).
    #[arg(long, env = "MPF_BIN_DIR")]
    pub bin_dir: Option<PathBuf>,
    /// Score this trained model file on every reach of --data, as the inference node would
    /// answer them (no training: the protocols, K and noise do not apply; kNN is not scored).
    #[arg(long = "model")]
    pub model_file: Option<PathBuf>,
    /// Score every N-th frame along the reaches (1: every frame, as the online evaluation does).
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub score_every: u32,
    /// Protocols to run.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "point,trial")]
    pub protocol: Vec<ProtocolChoice>,
    /// --protocol shift: the kinematic families to train a model on, one model each
    /// (minimum-jerk, human, mixture; `none` to score --model alone); with --model that file is
    /// scored too.
    #[arg(long, value_delimiter = ',', default_value = "minimum-jerk,mixture", value_parser = ["minimum-jerk", "human", "mixture", "none"])]
    pub train_on: Vec<String>,
    /// --protocol shift: trials of each training session (default: every grasp once, 4200).
    #[arg(long)]
    pub train_trials: Option<usize>,
    /// --protocol shift: trials of each test family's session, and its seed (unseen by training).
    #[arg(long, default_value_t = 600)]
    pub test_trials: usize,
    #[arg(long, default_value_t = 21)]
    pub test_seed: u64,
    /// Inputs to compare.
    #[arg(long = "inputs", value_enum, value_delimiter = ',', default_value = "7d")]
    pub inputs: Vec<InputChoice>,
    /// K values to compare.
    #[arg(long = "ks", value_delimiter = ',', default_value = "100")]
    pub ks: Vec<usize>,
    /// Noise settings to compare.
    #[arg(long = "noises", value_enum, value_delimiter = ',', default_value = "none")]
    pub noises: Vec<NoiseChoice>,
    /// Share held out by the point and trial protocols.
    #[arg(long, default_value_t = 0.2)]
    pub test_fraction: f64,
    /// Neighbours of the kNN baseline.
    #[arg(long, default_value_t = 5)]
    pub knn: usize,
    /// Only these objects.
    #[arg(long, value_delimiter = ',')]
    pub objects: Vec<String>,
    /// Where to write the results.
    #[arg(long, default_value = "results/latest")]
    pub out_dir: PathBuf,
    #[command(flatten)]
    pub model: ModelArgs,
    #[command(flatten)]
    pub reach: ReachArgs,
    /// Hidden widths of the sequence model (the default is `mpf train --sequence`'s).
    #[arg(long, value_delimiter = ',', default_value = "64,64,64,64")]
    pub sequence_hidden: Vec<usize>,
}

/// How the held-out part is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ProtocolChoice {
    /// Random field points (the paper's; flattering: a test point's neighbours on its own
    /// reach are in training).
    Point,
    /// Whole trials held out.
    Trial,
    /// Leave one subject out, every subject in turn.
    Subject,
    /// Domain shift: train on one kinematic family of the synthetic rig, score on sessions of
    /// others (speed-profile shape, speed, frame rate, marker noise, estimator error); no --data.
    Shift,
}

impl ProtocolChoice {
    pub fn kind(self) -> ProtocolKind {
        match self {
            ProtocolChoice::Point => ProtocolKind::Point,
            ProtocolChoice::Trial => ProtocolKind::Trial,
            ProtocolChoice::Subject => ProtocolKind::Subject,
            ProtocolChoice::Shift => unreachable!("the shift protocol is run on its own (shift::execute)"),
        }
    }
}

/// Settings of the reach so far (fusion, commit rule), for scoring along held-out reaches. The
/// defaults are the inference node's (`[nodes.infer.config.reach]`).
#[derive(Debug, Clone, clap::Args)]
pub struct ReachArgs {
    /// Fusion: mean time (s) between class switches of the sticky transition.
    #[arg(long, default_value_t = grasp_model::ReachConfig::default().fusion.switch_s)]
    pub switch_s: f64,
    /// Fusion: time (s) over which frames count as one independent observation.
    #[arg(long, default_value_t = grasp_model::ReachConfig::default().fusion.evidence_s)]
    pub evidence_s: f64,
    /// Commit once the fused pre-shape confidence reaches this...
    #[arg(long, default_value_t = grasp_model::ReachConfig::default().commit.confidence)]
    pub commit_confidence: f64,
    /// ...and leads the runner-up by this much.
    #[arg(long, default_value_t = grasp_model::ReachConfig::default().commit.margin)]
    pub commit_margin: f64,
    /// ...for this long (s) without a change of pre-shape.
    #[arg(long, default_value_t = grasp_model::ReachConfig::default().commit.hold_s)]
    pub commit_hold_s: f64,
    /// After a commit, flip only when another pre-shape reaches this confidence...
    #[arg(long, default_value_t = grasp_model::ReachConfig::default().commit.flip_confidence)]
    pub flip_confidence: f64,
    /// ...and keeps it this long (s).
    #[arg(long, default_value_t = grasp_model::ReachConfig::default().commit.flip_hold_s)]
    pub flip_hold_s: f64,
}

impl ReachArgs {
    pub fn config(&self) -> grasp_model::ReachConfig {
        let mut config = grasp_model::ReachConfig::default();
        config.fusion.switch_s = self.switch_s;
        config.fusion.evidence_s = self.evidence_s;
        config.commit.confidence = self.commit_confidence;
        config.commit.margin = self.commit_margin;
        config.commit.hold_s = self.commit_hold_s;
        config.commit.flip_confidence = self.flip_confidence;
        config.commit.flip_hold_s = self.flip_hold_s;
        config
    }
}

/// `--online`: the session replayed through the graph ([`graph_run::evaluate_online`]).
fn execute_online(args: &EvalArgs, session: &std::path::Path, run_root: &std::path::Path) -> anyhow::Result<ExitCode> {
    let request = graph_run::OnlineRequest {
        session: session.to_path_buf(),
        pipeline: args.pipeline.clone().unwrap_or_else(|| PathBuf::from(graph_run::DEFAULT_PIPELINE)),
        overrides: args.overrides.clone(),
        model: args.model_file.clone(),
        objects: args.objects.clone(),
        bin_dir: args.bin_dir.clone().unwrap_or_else(super::default_bin_dir),
        run_root: run_root.to_path_buf(),
        out_dir: args.out_dir.clone(),
        command: std::env::args().skip(1).collect::<Vec<_>>().join(" "),
    };
    let evaluation = graph_run::evaluate_online(&request, &crate::node_kinds(), &crate::file_writers())?;
    print!("{}", evaluation.markdown);
    println!("written to {}", args.out_dir.display());
    if !evaluation.agree {
        eprintln!(
            "warning: the graph's figures differ from the offline ones by more than {} points (table above)",
            graph_run::AGREEMENT_POINTS
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// `--protocol shift`: what each shift of the reaches costs a model.
fn execute_shift(args: &EvalArgs) -> anyhow::Result<ExitCode> {
    let noise = args.noises.first().copied().unwrap_or(NoiseChoice::None);
    let input = args.inputs.first().copied().unwrap_or(InputChoice::SevenD);
    let settings = ShiftSettings {
        train_on: args.train_on.iter().filter_map(|n| KinematicFamily::from_name(n)).collect(),
        train_seed: args.model.seed,
        train_trials: args.train_trials,
        test_seed: args.test_seed,
        test_trials: args.test_trials,
        objects: args.objects.clone(),
        train: TrainSettings {
            k: args.ks.first().copied().unwrap_or(100),
            input: input.kind(),
            noise: noise.options(args.model.seed),
            config: args.model.train_config(),
            sequence_hidden: Some(args.sequence_hidden.clone()),
        },
        reach: args.reach.config(),
        score_every: args.score_every as usize,
        estimator: stub_error_model(args.model.seed),
    };
    anyhow::ensure!(
        settings.test_seed != settings.train_seed,
        "--test-seed must differ from the training seed (--seed {}): the test sessions must be unseen",
        settings.train_seed
    );
    let given = match &args.model_file {
        Some(path) => {
            let file = mpfnet::checkpoint::ModelFile::load(path).map_err(|e| {
                anyhow::anyhow!("mpf eval cannot use {}: {e}; train one with `mpf train`", path.display())
            })?;
            Some((format!("`{}`", path.display()), file))
        }
        None => None,
    };
    anyhow::ensure!(given.is_some() || !settings.train_on.is_empty(), "nothing to score: give --train-on or --model");
    let bar = indicatif::ProgressBar::new_spinner()
        .with_style(indicatif::ProgressStyle::with_template("{spinner} {elapsed} {msg}").expect("valid template"));
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    let table = evaluation::shift::run(&settings, given, |step| bar.set_message(step.to_string()))?;
    bar.finish_and_clear();
    let mut md = format!(
        "# mpf eval --protocol shift\n\nCommand: `mpf {}`\n\nEach model trained on a synthetic session of one kinematic family (seed {}, {} trials), scored on a session of every family it did not see (seed {}, {} trials each: the same trials, only the family differs). A reach is scored as the inference node answers it (the sequence head fused, the commit rule; a reach never committed counts as wrong). Object poses are mocap-grade except in the `estimator` family. In brackets: the cost against the model's own score on the reference family (minimum-jerk).\n\n",
        std::env::args().skip(1).collect::<Vec<_>>().join(" "),
        settings.train_seed,
        settings.train_trials.map(|n| n.to_string()).unwrap_or_else(|| "4200".into()),
        settings.test_seed,
        settings.test_trials
    );
    md.push_str(&evaluation::shift::markdown(&table));
    std::fs::create_dir_all(&args.out_dir)?;
    std::fs::write(args.out_dir.join("shift.md"), &md)?;
    print!("{md}");
    println!("written to {}", args.out_dir.display());
    Ok(ExitCode::SUCCESS)
}

pub fn execute(args: EvalArgs, run_root: &std::path::Path) -> anyhow::Result<ExitCode> {
    if let Some(session) = &args.online {
        return execute_online(&args, session, run_root);
    }
    if args.protocol.contains(&ProtocolChoice::Shift) {
        anyhow::ensure!(args.protocol.len() == 1, "--protocol shift runs on its own: give it alone");
        return execute_shift(&args);
    }
    anyhow::ensure!(
        !args.data.is_empty(),
        "name the recordings to evaluate with --data a.mcap[,b.mcap] (or --online, or --protocol shift)"
    );
    let catalogue = Catalogue::ycb();
    let bar = indicatif::ProgressBar::new_spinner().with_message(format!("reading {}", data_label(&args.data)));
    let dataset = load_fields(&args.data, &FieldOptions::default(), &bar)?;
    bar.finish_and_clear();
    let groups = by_object(&dataset.points, &catalogue, &args.objects)?;
    if let Some(model_file) = &args.model_file {
        return score_model_file(&args, &dataset, &groups, model_file);
    }
    let kinds: Vec<ProtocolKind> = args.protocol.iter().map(|p| p.kind()).collect();
    let protocols = protocol_folds(&kinds, &dataset);
    let inputs: Vec<InputKind> = args.inputs.iter().map(|i| i.kind()).collect();
    let header = report_header(&args, &dataset, groups.len());
    // What every configuration shares; each replaces k, input, noise and protocol.
    let template = ExperimentConfig {
        k: 0,
        input: InputKind::SevenD,
        noise: None,
        protocol: Protocol::Trial,
        test_fraction: args.test_fraction,
        train: args.model.train_config(),
        knn_neighbours: args.knn,
        metric: PoseMetric::default(),
        seed: args.model.seed,
        reach: args.reach.config(),
        sequence_hidden: args.sequence_hidden.clone(),
        score_every: args.score_every as usize,
    };
    let runs: usize =
        protocols.iter().map(Vec::len).sum::<usize>() * inputs.len() * args.ks.len() * args.noises.len() * groups.len();
    let progress = indicatif::ProgressBar::new(runs as u64).with_style(
        indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} object runs {elapsed} (eta {eta}) {msg}")
            .expect("valid template"),
    );
    let mut rows = Vec::new();
    for folds in &protocols {
        for &input in &inputs {
            for &k in &args.ks {
                for &noise in &args.noises {
                    let configuration = Configuration {
                        folds,
                        input,
                        k,
                        noise: noise.options(args.model.seed),
                        noise_name: noise.name(),
                    };
                    rows.push(run_configuration(&template, &dataset, &groups, &configuration, &progress));
                    // A long table is written after every configuration, so an interrupted run keeps
                    // what it finished.
                    write_report(&header, &rows, progress.position() < progress.length().unwrap_or(0))?;
                }
            }
        }
    }
    progress.finish_and_clear();
    let md = write_report(&header, &rows, false)?;
    print!("{md}");
    println!("written to {}", args.out_dir.display());
    Ok(ExitCode::SUCCESS)
}

/// `mpf eval --model`: the model file's answers along every reach of the recording.
fn score_model_file(
    args: &EvalArgs,
    dataset: &evaluation::dataset::Dataset,
    groups: &std::collections::BTreeMap<u32, Vec<&motion_field::FieldPoint>>,
    model_file: &std::path::Path,
) -> anyhow::Result<ExitCode> {
    let model = mpfnet::checkpoint::ModelFile::load(model_file)
        .with_context(|| format!("mpf eval cannot use {}; train one with `mpf train`", model_file.display()))?;
    let reach = evaluation::experiment::score_model(
        &model,
        groups.keys().copied(),
        &dataset.tracks,
        &args.reach.config(),
        args.score_every as usize,
    )
    .map_err(|e| anyhow::anyhow!("{}: {e}", model_file.display()))?;
    std::fs::create_dir_all(&args.out_dir)?;
    let row = evaluation::reach_report::ReachRow {
        label: format!("model {} on {}", model_file.display(), data_label(&args.data)),
        stem: "reach_model".into(),
        eval: &reach,
        sequence_seconds: 0.0,
    };
    let mut md = format!(
        "# mpf eval --model\n\nCommand: `mpf {}`\n\nData: `{}` ({}; {} trials). Every reach of the recording, scored every {} frame(s); the model was not trained here (its training data may include these reaches).\n\n",
        std::env::args().skip(1).collect::<Vec<_>>().join(" "),
        data_label(&args.data),
        dataset.hash,
        dataset.trials,
        args.score_every
    );
    md.push_str(&evaluation::reach_report::write(&args.out_dir, &[row], args.score_every as usize)?);
    std::fs::write(args.out_dir.join("reach.md"), &md)?;
    print!("{md}");
    println!("written to {}", args.out_dir.display());
    Ok(ExitCode::SUCCESS)
}

/// What the report says of the whole run, fixed before the first configuration (the command
/// line is read here, at the edge, not by the writers).
fn report_header(args: &EvalArgs, dataset: &evaluation::dataset::Dataset, objects: usize) -> ReportHeader {
    ReportHeader {
        out_dir: args.out_dir.clone(),
        intro: format!(
            "Data: `{}` ({}; {} trials, {} field points). Objects: {}. Hidden widths {:?}, up to {} epochs, seed {}.",
            data_label(&args.data),
            dataset.hash,
            dataset.trials,
            dataset.points.len(),
            objects,
            args.model.hidden,
            args.model.epochs,
            args.model.seed
        ),
        command: std::env::args().skip(1).collect::<Vec<_>>().join(" "),
        several_ks: args.ks.len() > 1,
        score_every: args.score_every as usize,
    }
}
