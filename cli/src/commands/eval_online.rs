//! `mpf eval --online`: a whole recorded session replayed through a prediction pipeline, what
//! the graph predicted scored by its online-eval node, beside the same model scored offline on
//! the same reaches (`mpf eval --model`). The two are computed by the same scoring code
//! (`reach::score`), so a difference is the graph's: frames lost, late or transformed
//! differently, an estimator's noise.

use super::eval::EvalArgs;
use super::PipelineArgs;
use anyhow::{bail, Context};
use evaluation::dataset::{by_object, load_fields};
use evaluation::plot::{line_chart, Series};
use mpf_online_eval::OnlineScores;
use object_catalogue::Catalogue;
use reach::score::{CommitScore, MethodScore};
use std::fmt::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// The pipeline `--online` uses when none is named.
pub const DEFAULT_PIPELINE: &str = "pipelines/replay.toml";

/// How far apart (percentage points) the online and offline figures may be and still agree.
pub const AGREEMENT_POINTS: f64 = 2.0;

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

/// Every figure compared, offline and online, for one method of answering.
struct Compared<'a> {
    name: &'a str,
    offline: &'a MethodScore,
    online: &'a MethodScore,
}

/// One row of the comparison: a figure, its two values and whether it is a percentage (the
/// agreement is judged on percentages, in points).
struct Line {
    figure: String,
    offline: f64,
    online: f64,
    percent: bool,
}

fn method_lines(c: &Compared) -> Vec<Line> {
    let (off, on) = (c.offline.overall(), c.online.overall());
    let (off50, on50) = (c.offline.from_tenth(5), c.online.from_tenth(5));
    vec![
        Line {
            figure: format!("{} pre-shape % (whole reach)", c.name),
            offline: 100.0 * off.preshape_accuracy(),
            online: 100.0 * on.preshape_accuracy(),
            percent: true,
        },
        Line {
            figure: format!("{} pre-shape % from 50 %", c.name),
            offline: 100.0 * off50.preshape_accuracy(),
            online: 100.0 * on50.preshape_accuracy(),
            percent: true,
        },
        Line {
            figure: format!("{} wrist error cm", c.name),
            offline: off.error_cm(),
            online: on.error_cm(),
            percent: false,
        },
        Line {
            figure: format!("{} wrist error deg", c.name),
            offline: off.rotation_deg(),
            online: on.rotation_deg(),
            percent: false,
        },
        Line {
            figure: format!("{} samples scored", c.name),
            offline: off.samples as f64,
            online: on.samples as f64,
            percent: false,
        },
    ]
}

fn commit_lines(offline: &CommitScore, online: &CommitScore) -> Vec<Line> {
    vec![
        Line {
            figure: "reaches committed %".into(),
            offline: 100.0 * offline.committed_share(),
            online: 100.0 * online.committed_share(),
            percent: true,
        },
        Line {
            figure: "committed pre-shape right %".into(),
            offline: 100.0 * offline.committed_accuracy(),
            online: 100.0 * online.committed_accuracy(),
            percent: true,
        },
        Line {
            figure: "median first commit, % of the reach".into(),
            offline: 100.0 * offline.median_commit_at(),
            online: 100.0 * online.median_commit_at(),
            percent: true,
        },
        Line {
            figure: "flips per reach".into(),
            offline: offline.flips_per_trial(),
            online: online.flips_per_trial(),
            percent: false,
        },
        Line { figure: "reaches".into(), offline: offline.trials as f64, online: online.trials as f64, percent: false },
    ]
}

/// The largest difference in points over the percentage lines, and its figure.
fn largest_difference(lines: &[Line]) -> (f64, &str) {
    lines
        .iter()
        .filter(|l| l.percent)
        .map(|l| ((l.online - l.offline).abs(), l.figure.as_str()))
        .fold((0.0, "-"), |best, next| if next.0 > best.0 || next.0.is_nan() { next } else { best })
}

/// What the graph run gave, beside the offline score, as Markdown.
pub struct OnlineReport<'a> {
    pub command: String,
    pub session: &'a Path,
    pub session_hash: &'a str,
    pub pipeline: &'a Path,
    pub model: &'a Path,
    pub sequence_head: bool,
    pub run_id: &'a str,
    pub wall: Duration,
    pub frames: u64,
    pub online: &'a OnlineScores,
    pub offline: &'a grasp_model::ReachEvaluation,
}

impl OnlineReport<'_> {
    /// The Markdown and whether every percentage agrees within [`AGREEMENT_POINTS`].
    pub fn markdown(&self) -> (String, bool) {
        let (fused_index, fused_name) = if self.sequence_head { (7, "sequence-fused") } else { (1, "mpfnet-fused") };
        let offline_commit = if self.sequence_head { &self.offline.commit_sequence } else { &self.offline.commit };
        let mut lines = method_lines(&Compared {
            name: "mpfnet-frame",
            offline: &self.offline.methods[0],
            online: &self.online.frame,
        });
        lines.extend(method_lines(&Compared {
            name: fused_name,
            offline: &self.offline.methods[fused_index],
            online: &self.online.fused,
        }));
        lines.extend(commit_lines(offline_commit, &self.online.commit));
        let (worst, worst_figure) = largest_difference(&lines);
        let agree = worst <= AGREEMENT_POINTS;

        let mut md = String::from("# mpf eval --online\n\n");
        let _ = writeln!(md, "Command: `mpf {}`\n", self.command);
        let _ = writeln!(
            md,
            "Session `{}` ({}) replayed through `{}` as fast as the graph goes (speed 0, backpressured: no sample overwritten), model `{}`{}. \
             Offline: the same model on the same reaches (`mpf eval --model`, every frame scored), by the same scoring code.\n",
            self.session.display(),
            self.session_hash,
            self.pipeline.display(),
            self.model.display(),
            if self.sequence_head { " (with a sequence head: the reach answer is `sequence-fused`)" } else { "" }
        );
        md.push_str(&self.graph_paragraph());
        let _ = writeln!(md, "| figure | offline | online (graph) | online - offline |");
        let _ = writeln!(md, "|---|---|---|---|");
        for l in &lines {
            let (digits, unit) = if l.percent { (1, " points") } else { (2, "") };
            let _ = writeln!(
                md,
                "| {} | {:.digits$} | {:.digits$} | {:+.digits$}{unit} |",
                l.figure,
                l.offline,
                l.online,
                l.online - l.offline
            );
        }
        let _ = writeln!(
            md,
            "\n{}: the largest difference is {:.1} points ({worst_figure}); agreement means every percentage within {AGREEMENT_POINTS} points.\n",
            if agree { "Online and offline agree" } else { "**Online and offline disagree**" },
            worst
        );
        md.push_str(&self.tenths_table(fused_index, fused_name));
        let _ = writeln!(md, "\n![pre-shape accuracy along the reach, online and offline]({PLOT_FILE})\n");
        let _ = writeln!(md, "Every offline method along the same reaches: [reach.md](reach.md)");
        (md, agree)
    }

    /// What the graph run did: frames, predictions, trials, latency, a restart.
    fn graph_paragraph(&self) -> String {
        let seconds = self.wall.as_secs_f64();
        let o = self.online;
        format!(
            "Graph run `{}`: {} frames replayed in {:.1} s ({:.0} frames/s); {} predictions received, {} frames without one; {} trials announced; {} predictions during reaches, {} outside them, {} not valid; end to end p50 {:.0} us, p99 {:.0} us{}.\n\n",
            self.run_id,
            self.frames,
            seconds,
            self.frames as f64 / seconds.max(1e-9),
            o.predictions,
            self.frames.saturating_sub(o.predictions),
            o.trials,
            o.scored,
            o.outside_reach,
            o.invalid,
            o.latency_p50_us,
            o.latency_p99_us,
            if o.start > 1 { format!("; **the evaluation node restarted** (start {}): it missed what came before", o.start) } else { String::new() }
        )
    }

    /// Pre-shape accuracy by tenth of the reach, offline and online, per method.
    fn tenths_table(&self, fused_index: usize, fused_name: &str) -> String {
        let mut md = String::new();
        let _ = writeln!(
            md,
            "| pre-shape % by tenth of the reach | {} |",
            (0..10).map(|t| format!("{}-{} %", t * 10, t * 10 + 10)).collect::<Vec<_>>().join(" | ")
        );
        let _ = writeln!(md, "|---|{}", "---|".repeat(10));
        let rows = [
            ("mpfnet-frame offline", &self.offline.methods[0]),
            ("mpfnet-frame online", &self.online.frame),
            (&format!("{fused_name} offline") as &str, &self.offline.methods[fused_index]),
            (&format!("{fused_name} online"), &self.online.fused),
        ];
        for (label, m) in rows {
            let cells: Vec<String> =
                m.by_tenth.iter().map(|t| format!("{:.1}", 100.0 * t.preshape_accuracy())).collect();
            let _ = writeln!(md, "| {label} | {} |", cells.join(" | "));
        }
        md
    }

    /// Pre-shape accuracy by tenth of the reach, online beside offline, as an SVG.
    pub fn plot(&self) -> String {
        let (fused_index, fused_name) = if self.sequence_head { (7, "sequence-fused") } else { (1, "mpfnet-fused") };
        let curve = |label: String, m: &MethodScore| Series {
            label,
            points: m
                .by_tenth
                .iter()
                .enumerate()
                .map(|(t, x)| (t as f64 * 10.0 + 5.0, x.preshape_accuracy()))
                .collect(),
        };
        let series = [
            curve("mpfnet-frame offline".into(), &self.offline.methods[0]),
            curve("mpfnet-frame online".into(), &self.online.frame),
            curve(format!("{fused_name} offline"), &self.offline.methods[fused_index]),
            curve(format!("{fused_name} online"), &self.online.fused),
        ];
        line_chart(
            "Pre-shape accuracy along the reach: the graph (online) and offline",
            "progress through the reach (%)",
            "pre-shape accuracy",
            &series,
            (0.0, 1.0),
            false,
        )
    }
}

/// The plot `online.md` shows.
const PLOT_FILE: &str = "online_vs_offline.svg";

pub fn execute(args: &EvalArgs, session: &Path, run_root: &Path) -> anyhow::Result<ExitCode> {
    let file = args.pipeline.clone().unwrap_or_else(|| PathBuf::from(DEFAULT_PIPELINE));
    let probe = PipelineArgs { file: file.clone(), overrides: args.overrides.clone() }.load()?;
    let roles = roles(&probe, &file)?;
    if !session.is_file() {
        bail!("--online {}: no such recording; record one with `mpf session` or `mpf synth`", session.display());
    }
    let pipeline = replay_pipeline(args, session, &file, &roles)?;
    let infer = pipeline.nodes.iter().find(|n| n.id == roles.infer).context("the inference node")?;
    let infer_config: mpf_mpfnet_infer::Config = serde_json::from_value(infer.config.clone())
        .with_context(|| format!("{}: node `{}`'s config", file.display(), roles.infer))?;

    // Offline first: it reads the session (its frame count, its hash) and fails early on a
    // recording without annotations, before a graph is started.
    let offline = score_offline(args, session, &infer_config)?;
    let frames = offline.dataset.frames;
    eprintln!("replaying {} ({frames} frames) through {} ...", session.display(), file.display());
    let (outcome, wall, online) = run_graph(args, &pipeline, &roles, run_root)?;

    std::fs::create_dir_all(&args.out_dir)?;
    let report = OnlineReport {
        command: std::env::args().skip(1).collect::<Vec<_>>().join(" "),
        session,
        session_hash: &offline.dataset.hash,
        pipeline: &file,
        model: &infer_config.model,
        sequence_head: offline.sequence_head,
        run_id: &outcome.run_id,
        wall,
        frames,
        online: &online,
        offline: &offline.scores,
    };
    let (md, agree) = report.markdown();
    let row = evaluation::reach_report::ReachRow {
        label: format!("model {} on {}, offline", infer_config.model.display(), session.display()),
        stem: "reach_offline".into(),
        eval: &offline.scores,
        sequence_seconds: 0.0,
    };
    evaluation::reach_report::write(&args.out_dir, &[row], 1)?;
    std::fs::write(args.out_dir.join("online.md"), &md)?;
    std::fs::write(args.out_dir.join(PLOT_FILE), report.plot())?;
    std::fs::write(args.out_dir.join("online.json"), serde_json::to_vec_pretty(&online)?)?;
    print!("{md}");
    println!("written to {}", args.out_dir.display());
    if !agree {
        eprintln!(
            "warning: the graph's figures differ from the offline ones by more than {AGREEMENT_POINTS} points (table above)"
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// The pipeline set to replay `session` as fast as the graph goes, recorders off, with the
/// model asked for; the user's `--set`s come after ours, so they can undo any of them.
fn replay_pipeline(
    args: &EvalArgs,
    session: &Path,
    file: &Path,
    roles: &Roles,
) -> anyhow::Result<pipeline_spec::Pipeline> {
    let mut overrides = vec![
        format!("{}.config.file={}", roles.source, toml_string(session)),
        format!("{}.config.speed=0", roles.source),
    ];
    overrides.extend(roles.recorders.iter().map(|id| format!("{id}.enabled=false")));
    if let Some(model) = &args.model_file {
        overrides.push(format!("{}.config.model={}", roles.infer, toml_string(model)));
    }
    overrides.extend(args.overrides.iter().cloned());
    PipelineArgs { file: file.to_path_buf(), overrides }.load_for_run()
}

/// The session's reaches scored offline by the model the graph runs.
struct Offline {
    dataset: evaluation::dataset::Dataset,
    sequence_head: bool,
    scores: grasp_model::ReachEvaluation,
}

fn score_offline(args: &EvalArgs, session: &Path, infer_config: &mpf_mpfnet_infer::Config) -> anyhow::Result<Offline> {
    let bar = indicatif::ProgressBar::new_spinner().with_message(format!("reading {}", session.display()));
    let dataset = load_fields(&[session.to_path_buf()], &motion_field::FieldOptions::default(), &bar)?;
    bar.finish_and_clear();
    let groups = by_object(&dataset.points, &Catalogue::ycb(), &args.objects)?;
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
    args: &EvalArgs,
    pipeline: &pipeline_spec::Pipeline,
    roles: &Roles,
    run_root: &Path,
) -> anyhow::Result<(launcher::RunOutcome, Duration, OnlineScores)> {
    let options = launcher::LaunchOptions {
        run_root: run_root.to_path_buf(),
        bin_dir: args.bin_dir.clone().unwrap_or_else(super::default_bin_dir),
        duration: None,
        run_id: None,
        ready_timeout: Duration::from_secs(10),
    };
    let started = Instant::now();
    let outcome = launcher::run_pipeline(pipeline, &crate::node_kinds(), &options)?;
    let wall = started.elapsed();
    if !outcome.success() {
        super::run::print_outcome(&outcome);
        bail!("the graph run failed ({}); its logs: {}", outcome.reason, outcome.layout().logs_dir().display());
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
