//! `mpf train`: one MPFNet per object, all in one model file.

use evaluation::dataset::{by_object, data_label, load_fields};
use motion_field::augment::{NoiseOptions, TrainingNoise};
use motion_field::estimator_error::EstimatorError;
use motion_field::FieldOptions;
use mpfnet::checkpoint::InputKind;
use mpfnet::TrainConfig;
use object_catalogue::Catalogue;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;

/// Train MPFNet on a recording and save the model file.
///
/// Trains on the recording's motion prior field: one network per object, saved with its
/// classes, normalisation and training config in one safetensors file.
///
/// Example (the default model):
///   mpf synth --out recordings/full.mcap --no-views
///   mpf train --data recordings/full.mcap --out models/mpfnet-7d-k100.safetensors --hidden 128,128,128,128 --epochs 30 --sequence
#[derive(Debug, clap::Args)]
#[command(verbatim_doc_comment)]
pub struct TrainArgs {
    /// Recordings with mocap frames and trial annotations (`mpf synth` or `mpf annotate`
    /// writes them); several at once (one per subject or day): `--data a.mcap,b.mcap`.
    #[arg(long, required = true, num_args = 1.., value_delimiter = ',')]
    pub data: Vec<PathBuf>,
    /// The model file to write.
    #[arg(long, short)]
    pub out: PathBuf,
    /// Network input: 7d (quaternion + translation) or 3d (translation).
    #[arg(long, value_enum, default_value = "7d")]
    pub input: InputChoice,
    /// Cluster manifolds per pre-shape (100 = one class per grasp).
    #[arg(long, default_value_t = 100)]
    pub k: usize,
    /// Training noise: `none`; `default`, the paper's (2 cm, 5 degrees on each point, two noisy
    /// copies per point); or `estimator`, for a model fed by an object-pose estimator: two copies
    /// of every trial, each seen through one constant estimator bias and a jitter per camera
    /// frame, with the error model of the object-pose-stub (1-5 cm, 1-5 degrees, 3 mm and 0.5
    /// degrees at 30 Hz). The sequence head trains on the same copies.
    #[arg(long, value_enum, default_value = "none")]
    pub noise: NoiseChoice,
    #[command(flatten)]
    pub model: ModelArgs,
    /// Only these objects (names or short names); default all in the recording.
    #[arg(long, value_delimiter = ',')]
    pub objects: Vec<String>,
    /// Also train each object's sequence head (a window of the reach so far: classes and a
    /// regressed final wrist pose), which mpfnet-infer then uses for the fused answer.
    #[arg(long)]
    pub sequence: bool,
    /// Hidden widths of the sequence head.
    #[arg(long, value_delimiter = ',', default_value = "64,64,64,64")]
    pub sequence_hidden: Vec<usize>,
}

/// The network and its training; shared by `mpf train` and `mpf eval`.
#[derive(Debug, Clone, clap::Args)]
pub struct ModelArgs {
    /// Hidden layer widths.
    #[arg(long, value_delimiter = ',', default_value = "256,256,256,256")]
    pub hidden: Vec<usize>,
    /// Maximum epochs (early stopping on a 10 % validation split ends most runs sooner).
    #[arg(long, default_value_t = 40)]
    pub epochs: usize,
    #[arg(long, default_value_t = 256)]
    pub batch_size: usize,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// The network's input, as the command line names it (`--input`, `mpf eval --inputs`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum InputChoice {
    /// Quaternion + translation.
    #[value(name = "7d", alias = "7")]
    SevenD,
    /// Translation only.
    #[value(name = "3d", alias = "3")]
    ThreeD,
}

impl InputChoice {
    pub fn kind(self) -> InputKind {
        match self {
            InputChoice::SevenD => InputKind::SevenD,
            InputChoice::ThreeD => InputKind::ThreeD,
        }
    }
}

/// Training noise, as the command line names it (`--noise`, `mpf eval --noises`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum NoiseChoice {
    /// No noise.
    None,
    /// 2 cm, 5 degrees, two noisy copies per point.
    Default,
    /// The object-pose estimator's error: a rigid bias per trial, jitter per camera frame.
    Estimator,
}

impl NoiseChoice {
    /// The name written in reports and model notes (`none`, `default`).
    pub fn name(self) -> &'static str {
        match self {
            NoiseChoice::None => "none",
            NoiseChoice::Default => "default",
            NoiseChoice::Estimator => "estimator",
        }
    }

    /// The noise options, seeded with the training seed.
    pub fn options(self, seed: u64) -> Option<TrainingNoise> {
        match self {
            NoiseChoice::None => None,
            NoiseChoice::Default => Some(TrainingNoise::Gaussian(NoiseOptions { seed, ..Default::default() })),
            NoiseChoice::Estimator => Some(TrainingNoise::Estimator(stub_error_model(seed))),
        }
    }
}

/// The error model the object-pose-stub node draws from: its config's defaults are the one
/// owner of the numbers.
pub fn stub_error_model(seed: u64) -> EstimatorError {
    let stub = mpf_object_pose_stub::Config::default();
    EstimatorError {
        bias_translation_m: stub.bias_translation_m,
        bias_rotation_rad: stub.bias_rotation_deg.map(f64::to_radians),
        jitter_translation_m: stub.jitter_translation_m,
        jitter_rotation_rad: stub.jitter_rotation_deg.to_radians(),
        camera_rate_hz: stub.rate_hz,
        copies: 2,
        seed,
    }
}

impl ModelArgs {
    pub fn train_config(&self) -> TrainConfig {
        TrainConfig {
            hidden: self.hidden.clone(),
            max_epochs: self.epochs,
            batch_size: self.batch_size,
            seed: self.seed,
            ..Default::default()
        }
    }
}

/// The settings every object is trained with.
fn train_settings(
    args: &TrainArgs,
    noise: Option<TrainingNoise>,
    config: &TrainConfig,
) -> evaluation::training::TrainSettings {
    evaluation::training::TrainSettings {
        k: args.k,
        input: args.input.kind(),
        noise,
        config: config.clone(),
        sequence_hidden: args.sequence.then(|| args.sequence_hidden.clone()),
    }
}

pub fn execute(args: TrainArgs) -> anyhow::Result<ExitCode> {
    let catalogue = Catalogue::ycb();
    let bar = indicatif::ProgressBar::new_spinner().with_message(format!("reading {}", data_label(&args.data)));
    let dataset = load_fields(&args.data, &FieldOptions::default(), &bar)?;
    bar.finish_and_clear();
    if let Some(damage) = &dataset.damage {
        tracing::warn!("{damage}");
    }
    tracing::info!(
        trials = dataset.trials,
        points = dataset.points.len(),
        skipped = dataset.skipped.len(),
        "field built"
    );
    let noise = args.noise.options(args.model.seed);
    let config = args.model.train_config();
    let groups = by_object(&dataset.points, &catalogue, &args.objects)?;
    let progress = indicatif::ProgressBar::new(groups.len() as u64).with_style(
        indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} objects {elapsed} {msg}")
            .expect("valid template"),
    );
    let settings = train_settings(&args, noise, &config);
    let objects = evaluation::training::fit_objects(&dataset, &groups, &settings, |index, name, step| {
        progress.set_position(index as u64);
        progress.set_message(match step {
            Some((epoch, train, val)) => format!("{name}: epoch {epoch} loss {train:.3} / val {val:.3}"),
            None => format!("{name}: sequence head"),
        })
    });
    progress.finish_and_clear();
    let notes = BTreeMap::from([
        ("noise".to_string(), args.noise.name().to_string()),
        ("data".to_string(), data_label(&args.data)),
    ]);
    let file = evaluation::training::model_file(&settings, objects, &dataset, notes);
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)?;
    }
    file.save(&args.out)?;
    let size = std::fs::metadata(&args.out).map(|m| m.len()).unwrap_or(0);
    println!(
        "{}: {} objects, {:.1} MB, trained on {} ({} trials, {} points)",
        args.out.display(),
        file.objects.len(),
        size as f64 / 1e6,
        dataset.hash,
        dataset.trials,
        dataset.points.len()
    );
    if let Some(damage) = &dataset.damage {
        println!("warning: trained on the intact part of a damaged recording: {damage} (noted in the model file as `data_damaged`; `mpf recover` rewrites the intact part as a complete file)");
    }
    Ok(ExitCode::SUCCESS)
}
