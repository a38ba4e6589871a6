//! `mpf eval`: MPFNet beside kNN under the point, trial and subject protocols.

use super::train::{InputChoice, ModelArgs, NoiseChoice};
use anyhow::Context;
use evaluation::dataset::{by_object, data_label, load_fields};
use evaluation::experiment::{combine, run_object, ExperimentConfig};
use evaluation::plot::{line_chart, Series};
use motion_field::eval::{Evaluation, Protocol};
use motion_field::{FieldOptions, PoseMetric};
use mpfnet::checkpoint::InputKind;
use object_catalogue::Catalogue;
use std::fmt::Write;
use std::path::PathBuf;
use std::process::ExitCode;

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
    #[arg(long, required_unless_present = "online", num_args = 1.., value_delimiter = ',')]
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

struct Row {
    protocol: String,
    input: InputKind,
    k: usize,
    noise: String,
    mpfnet: Evaluation,
    knn: Evaluation,
    reach: grasp_model::ReachEvaluation,
    train_seconds: f64,
    sequence_seconds: f64,
}

fn pct(v: f64) -> String {
    format!("{:.1}", 100.0 * v)
}

pub fn execute(args: EvalArgs, run_root: &std::path::Path) -> anyhow::Result<ExitCode> {
    if let Some(session) = &args.online {
        return super::eval_online::execute(&args, session, run_root);
    }
    let catalogue = Catalogue::ycb();
    let bar = indicatif::ProgressBar::new_spinner().with_message(format!("reading {}", data_label(&args.data)));
    let dataset = load_fields(&args.data, &FieldOptions::default(), &bar)?;
    bar.finish_and_clear();
    let groups = by_object(&dataset.points, &catalogue, &args.objects)?;
    if let Some(model_file) = &args.model_file {
        return score_model_file(&args, &dataset, &groups, model_file);
    }
    let protocols = protocol_folds(&args.protocol, &dataset);
    let inputs: Vec<InputKind> = args.inputs.iter().map(|i| i.kind()).collect();
    let header = ReportHeader::new(&args, &dataset, groups.len());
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
                    let configuration = Configuration { folds, input, k, noise };
                    rows.push(run_configuration(&args, &dataset, &groups, &configuration, &progress));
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

/// The folds of each protocol asked for: one for `point` and `trial`, one per subject (left
/// out in turn) for `subject`.
fn protocol_folds(choices: &[ProtocolChoice], dataset: &evaluation::dataset::Dataset) -> Vec<Vec<Protocol>> {
    let subjects: std::collections::BTreeSet<u32> = dataset.points.iter().map(|p| p.subject).collect();
    choices
        .iter()
        .map(|p| match p {
            ProtocolChoice::Point => vec![Protocol::Point],
            ProtocolChoice::Trial => vec![Protocol::Trial],
            ProtocolChoice::Subject => subjects.iter().map(|s| Protocol::Subject(*s)).collect(),
        })
        .collect()
}

/// One row of the table: a protocol's folds, an input encoding, a K and a noise.
struct Configuration<'a> {
    folds: &'a [Protocol],
    input: InputKind,
    k: usize,
    noise: NoiseChoice,
}

/// Trains and scores every object of every fold of one configuration: its row.
fn run_configuration(
    args: &EvalArgs,
    dataset: &evaluation::dataset::Dataset,
    groups: &std::collections::BTreeMap<u32, Vec<&motion_field::FieldPoint>>,
    configuration: &Configuration,
    progress: &indicatif::ProgressBar,
) -> Row {
    let Configuration { folds, input, k, noise: noise_choice } = *configuration;
    let noise = noise_choice.options(args.model.seed);
    let noise_name = noise_choice.name();
    let (mut mpfnet, mut knn, mut seconds, mut sequence_seconds) = (Vec::new(), Vec::new(), 0.0, 0.0);
    let mut reach = grasp_model::ReachEvaluation::default();
    for &protocol in folds {
        let config = ExperimentConfig {
            k,
            input,
            noise,
            protocol,
            test_fraction: args.test_fraction,
            train: args.model.train_config(),
            knn_neighbours: args.knn,
            metric: PoseMetric::default(),
            seed: args.model.seed,
            reach: args.reach.config(),
            sequence_hidden: args.sequence_hidden.clone(),
            score_every: args.score_every as usize,
        };
        for (object_id, points) in groups {
            progress.set_message(format!(
                "{} {} K={k} noise={noise_name} object {object_id}",
                protocol.name(),
                input.name()
            ));
            let owned: Vec<_> = points.iter().map(|p| (*p).clone()).collect();
            let tracks: Vec<&motion_field::ReachTrack> =
                dataset.tracks.iter().filter(|t| t.object_id == *object_id).collect();
            let result = run_object(&owned, &tracks, *object_id, &config);
            seconds += result.train_seconds;
            sequence_seconds += result.sequence_seconds;
            reach.merge(&result.reach);
            mpfnet.push(result.mpfnet);
            knn.push(result.knn);
            progress.inc(1);
        }
    }
    let protocol = match folds[0] {
        Protocol::Subject(_) => "subject".to_string(),
        p => p.name(),
    };
    Row {
        protocol,
        input,
        k,
        noise: noise_name.to_string(),
        mpfnet: combine(&mpfnet),
        knn: combine(&knn),
        reach,
        train_seconds: seconds,
        sequence_seconds,
    }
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
struct ReportHeader {
    out_dir: PathBuf,
    intro: String,
    command: String,
    /// Whether K is compared (the plots against K are drawn).
    several_ks: bool,
    score_every: usize,
}

impl ReportHeader {
    fn new(args: &EvalArgs, dataset: &evaluation::dataset::Dataset, objects: usize) -> Self {
        Self {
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
}

/// Writes results.md, results.csv, the plots and reach.md for the rows finished so far;
/// returns the Markdown.
fn write_report(header: &ReportHeader, rows: &[Row], partial: bool) -> anyhow::Result<String> {
    std::fs::create_dir_all(&header.out_dir)?;
    let md = results_markdown(header, rows, partial);
    write_plots(&header.out_dir, rows, header.several_ks)?;
    let reach_rows: Vec<evaluation::reach_report::ReachRow> = rows
        .iter()
        .map(|r| evaluation::reach_report::ReachRow {
            label: format!("{} {} K={} noise {}", r.protocol, r.input.name(), r.k, r.noise),
            stem: format!("reach_{}_{}_k{}_{}", r.protocol, r.input.name(), r.k, r.noise),
            sequence_seconds: r.sequence_seconds,
            eval: &r.reach,
        })
        .collect();
    evaluation::reach_report::write(&header.out_dir, &reach_rows, header.score_every)?;
    std::fs::write(header.out_dir.join("results.md"), &md)?;
    std::fs::write(header.out_dir.join("results.csv"), results_csv(rows))?;
    Ok(md)
}

/// results.md: the table of every configuration and method, the training times, accuracy by
/// tenth of the approach, and the plots' links.
fn results_markdown(header: &ReportHeader, rows: &[Row], partial: bool) -> String {
    let mut md = String::new();
    if partial {
        let _ = writeln!(
            md,
            "> **Partial**: the run is still going (or was interrupted); {} configurations finished.\n",
            rows.len()
        );
    }
    let _ = writeln!(md, "# mpf eval\n\n{}\n", header.intro);
    let _ = writeln!(md, "Command: `mpf {}`\n", header.command);
    let _ = writeln!(md, "| protocol | input | K | noise | method | accuracy % | pre-shape % | error cm | rotation deg | stays right from (median) | test points |");
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|---|");
    for row in rows {
        for (method, e) in [("MPFNet", &row.mpfnet), ("kNN", &row.knn)] {
            let stays = e.median_stays_right_from().map(|v| format!("{:.0} %", 100.0 * v)).unwrap_or("-".into());
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {method} | {} | {} | {:.2} | {:.1} | {stays} | {} |",
                row.protocol,
                row.input.name(),
                row.k,
                row.noise,
                pct(e.overall.accuracy()),
                pct(e.overall.preshape_accuracy()),
                e.overall.error_cm(),
                e.overall.rotation_deg(),
                e.overall.points
            );
        }
    }
    let _ = writeln!(
        md,
        "\nMPFNet training time, all objects: {}\n",
        rows.iter()
            .map(|r| format!("{} {} K={} {}: {:.0} s", r.protocol, r.input.name(), r.k, r.noise, r.train_seconds))
            .collect::<Vec<_>>()
            .join("; ")
    );
    let _ = writeln!(md, "## Accuracy by tenth of the retained approach window (MPFNet)\n");
    let _ = writeln!(
        md,
        "| protocol | input | K | noise | {} |",
        (0..10).map(|t| format!("{}-{} %", t * 10, t * 10 + 10)).collect::<Vec<_>>().join(" | ")
    );
    let _ = writeln!(md, "|---|---|---|---|{}", "---|".repeat(10));
    for row in rows {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} |",
            row.protocol,
            row.input.name(),
            row.k,
            row.noise,
            row.mpfnet.by_tenth.iter().map(|m| pct(m.accuracy())).collect::<Vec<_>>().join(" | ")
        );
    }
    let _ = writeln!(md, "\n![accuracy vs progress](accuracy_vs_progress.svg)\n");
    if header.several_ks {
        let _ = writeln!(md, "![accuracy vs K](accuracy_vs_k.svg) ![error vs K](error_vs_k.svg)\n");
    }
    let _ = writeln!(md, "Along the reach, every method frame by frame (fused MPFNet, the commit rule, baselines): [reach.md](reach.md)\n");
    md
}

/// results.csv: every configuration and method, overall and by tenth of the approach.
fn results_csv(rows: &[Row]) -> String {
    let mut csv =
        String::from("protocol,input,k,noise,method,tenth,points,accuracy,preshape_accuracy,error_cm,rotation_deg\n");
    for row in rows {
        for (method, e) in [("MPFNet", &row.mpfnet), ("kNN", &row.knn)] {
            let tenths = e.by_tenth.iter().enumerate().map(|(t, m)| (t.to_string(), m));
            for (tenth, m) in std::iter::once(("all".to_string(), &e.overall)).chain(tenths) {
                let _ = writeln!(
                    csv,
                    "{},{},{},{},{method},{tenth},{},{:.4},{:.4},{:.3},{:.2}",
                    row.protocol,
                    row.input.name(),
                    row.k,
                    row.noise,
                    m.points,
                    m.accuracy(),
                    m.preshape_accuracy(),
                    m.error_cm(),
                    m.rotation_deg()
                );
            }
        }
    }
    csv
}

/// accuracy_vs_progress.svg, and with several K accuracy_vs_k.svg and error_vs_k.svg.
fn write_plots(out_dir: &std::path::Path, rows: &[Row], several_ks: bool) -> anyhow::Result<()> {
    let series: Vec<Series> = rows
        .iter()
        .map(|r| Series {
            label: format!("{} {} K={} {}", r.protocol, r.input.name(), r.k, r.noise),
            points: r.mpfnet.by_tenth.iter().enumerate().map(|(t, m)| (t as f64 * 10.0 + 5.0, m.accuracy())).collect(),
        })
        .collect();
    std::fs::write(
        out_dir.join("accuracy_vs_progress.svg"),
        line_chart(
            "MPFNet accuracy along the approach",
            "progress through the retained window (%)",
            "accuracy",
            &series,
            (0.0, 1.0),
            false,
        ),
    )?;
    if !several_ks {
        return Ok(());
    }
    // Per configuration: (k, accuracy) and (k, error) of MPFNet.
    type Curves = (Vec<(f64, f64)>, Vec<(f64, f64)>);
    let mut by_config: std::collections::BTreeMap<String, Curves> = Default::default();
    for r in rows {
        let entry = by_config.entry(format!("{} {} {}", r.protocol, r.input.name(), r.noise)).or_default();
        entry.0.push((r.k as f64, r.mpfnet.overall.accuracy()));
        entry.1.push((r.k as f64, r.mpfnet.overall.error_cm()));
    }
    let acc: Vec<Series> = by_config.iter().map(|(l, v)| Series { label: l.clone(), points: v.0.clone() }).collect();
    let err: Vec<Series> = by_config.iter().map(|(l, v)| Series { label: l.clone(), points: v.1.clone() }).collect();
    let max_err = err.iter().flat_map(|s| s.points.iter().map(|p| p.1)).fold(1.0, f64::max);
    std::fs::write(
        out_dir.join("accuracy_vs_k.svg"),
        line_chart("MPFNet accuracy vs K", "K (clusters per pre-shape)", "accuracy", &acc, (0.0, 1.0), true),
    )?;
    std::fs::write(
        out_dir.join("error_vs_k.svg"),
        line_chart(
            "MPFNet error distance vs K",
            "K (clusters per pre-shape)",
            "error (cm)",
            &err,
            (0.0, max_err * 1.1),
            true,
        ),
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(several_ks: bool) -> ReportHeader {
        ReportHeader {
            out_dir: PathBuf::from("unused"),
            intro: "Data: `d.mcap`.".into(),
            command: "eval --data d.mcap".into(),
            several_ks,
            score_every: 4,
        }
    }

    fn row(k: usize) -> Row {
        let mut mpfnet = Evaluation::default();
        mpfnet.overall.points = 10;
        mpfnet.overall.correct = 7;
        mpfnet.overall.preshape_correct = 9;
        mpfnet.by_tenth[0].points = 2;
        mpfnet.by_tenth[0].correct = 1;
        Row {
            protocol: "trial".into(),
            input: InputKind::SevenD,
            k,
            noise: "none".into(),
            mpfnet,
            knn: Evaluation::default(),
            reach: Default::default(),
            train_seconds: 12.4,
            sequence_seconds: 0.0,
        }
    }

    #[test]
    fn the_results_table_reads_one_line_per_configuration_and_method() {
        let md = results_markdown(&header(false), &[row(100)], true);
        let lines: Vec<&str> = md.lines().collect();
        assert_eq!(lines[0], "> **Partial**: the run is still going (or was interrupted); 1 configurations finished.");
        assert_eq!(&lines[2..7], ["# mpf eval", "", "Data: `d.mcap`.", "", "Command: `mpf eval --data d.mcap`"]);
        assert!(md.contains("| trial | 7d | 100 | none | MPFNet | 70.0 | 90.0 | 0.00 | 0.0 | - | 10 |\n"), "{md}");
        assert!(md.contains("| trial | 7d | 100 | none | kNN | 0.0 | 0.0 | 0.00 | 0.0 | - | 0 |\n"), "{md}");
        assert!(md.contains("MPFNet training time, all objects: trial 7d K=100 none: 12 s\n"), "{md}");
        assert!(md.contains("| trial | 7d | 100 | none | 50.0 | 0.0 |"), "{md}");
        assert!(!md.contains("accuracy_vs_k.svg"), "one K: no plots against K");
        assert!(
            results_markdown(&header(true), &[row(1), row(5)], false).contains("![accuracy vs K](accuracy_vs_k.svg)")
        );
    }

    #[test]
    fn the_csv_has_the_overall_line_then_ten_tenths_per_method() {
        let csv = results_csv(&[row(100)]);
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines.len(), 1 + 2 * 11);
        assert_eq!(lines[1], "trial,7d,100,none,MPFNet,all,10,0.7000,0.9000,0.000,0.00");
        assert_eq!(lines[2], "trial,7d,100,none,MPFNet,0,2,0.5000,0.0000,0.000,0.00");
        assert!(lines[12].starts_with("trial,7d,100,none,kNN,all,0,"));
    }
}
