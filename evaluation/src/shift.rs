//! The domain-shift protocol: a model trained on one kinematic family of reaches, scored on
//! sessions of other families it never saw, so the table says what each shift costs.
//!
//! Every session is the synthetic rig's, made in memory: the training sessions with one seed,
//! every test family with another (the same trials in each family: only the kinematics, rate,
//! noise or object pose differ). A reach is scored as the inference node answers it (the
//! sequence head fused, the commit rule), with mocap-grade object poses except in the
//! `estimator` family.

use crate::dataset::by_object;
use crate::dataset::{dataset_of_trials, Dataset};
use crate::experiment::{score_model, ScoreModelError};
use crate::training::{fit_objects, model_file, TrainSettings};
use grasp_model::ReachConfig;
use motion_field::estimator_error::EstimatorError;
use motion_field::FieldOptions;
use mpfnet::checkpoint::ModelFile;
use object_catalogue::Catalogue;
use reach::score::CommitScore;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use synthetic_rig::{KinematicFamily, Session, SessionOptions};

/// One test family: a change to the rig's session, or to the object poses the model sees.
pub struct Family {
    pub name: &'static str,
    pub what: &'static str,
    change: fn(&mut SessionOptions),
    /// Scored through the estimator's bias (its jitter averaged out, as the transformer does).
    through_estimator: bool,
}

/// The families every run scores, the reference first.
pub fn families() -> Vec<Family> {
    let family = |name, what, change, through_estimator| Family { name, what, change, through_estimator };
    vec![
        family("minimum-jerk", "the rig's original reaches", |_| {}, false),
        family("human", "asymmetric speed profiles by the grasp's precision, corrective sub-movements, hesitations", |o| o.kinematics = KinematicFamily::Human, false),
        family("fast", "every reach 30 % shorter", |o| o.duration_scale = 0.7, false),
        family("slow", "every reach 40 % longer", |o| o.duration_scale = 1.4, false),
        family("120-hz", "captured at 120 Hz", |o| o.rate_hz = 120.0, false),
        family("360-hz", "captured at 360 Hz", |o| o.rate_hz = 360.0, false),
        family("noisy-markers", "marker noise x10 (1.5 mm, 2 degrees)", |o| o.noise_scale = 10.0, false),
        family("dropouts", "a tracking dropout of 10-80 ms near the object in every trial (35 % in the rig)", |o| o.dropout_share = Some(1.0), false),
        family("estimator", "the object pose through the estimator stub's bias (1-5 cm, 1-5 degrees per trial), its jitter averaged out", |_| {}, true),
    ]
}

/// What a run covers.
#[derive(Debug, Clone)]
pub struct ShiftSettings {
    /// Families to train a model on (each its own model).
    pub train_on: Vec<KinematicFamily>,
    pub train_seed: u64,
    pub train_trials: Option<usize>,
    pub test_seed: u64,
    pub test_trials: usize,
    pub objects: Vec<String>,
    pub train: TrainSettings,
    pub reach: ReachConfig,
    pub score_every: usize,
    /// The estimator family's error model (the stub's).
    pub estimator: EstimatorError,
}

/// One model's scores on one family.
#[derive(Debug, Clone)]
pub struct Cell {
    pub commit: CommitScore,
    /// The fused pre-shape right from mid-reach on.
    pub preshape_from_half: f64,
}

/// The table: one column per model, one row per test family.
#[derive(Debug, Clone, Default)]
pub struct ShiftTable {
    pub models: Vec<String>,
    pub rows: Vec<(String, String, Vec<Cell>)>,
}

fn session(options: SessionOptions, label: &str) -> Result<Dataset, synthetic_rig::SessionError> {
    let session = Session::new(&Catalogue::ycb(), options)?;
    Ok(dataset_of_trials(session, &FieldOptions::default(), label))
}

/// The models: `given` (a trained file, labelled) and one trained per family of `train_on`.
fn models(
    settings: &ShiftSettings,
    given: Option<(String, ModelFile)>,
    progress: &mut impl FnMut(&str),
) -> Result<Vec<(String, ModelFile)>, ShiftError> {
    let mut models: Vec<(String, ModelFile)> = given.into_iter().collect();
    for family in &settings.train_on {
        progress(&format!("synthesising the {} training session", family.name()));
        let options = SessionOptions {
            seed: settings.train_seed,
            max_trials: settings.train_trials,
            objects: settings.objects.clone(),
            kinematics: *family,
            ..Default::default()
        };
        let dataset = session(options, family.name())?;
        // The session holds only the settings' objects.
        let groups =
            by_object(&dataset.points, &Catalogue::ycb(), &[]).map_err(|e| ShiftError::Empty(e.to_string()))?;
        let objects = fit_objects(&dataset, &groups, &settings.train, |_, object, _| {
            progress(&format!("training on {}: {object}", family.name()))
        });
        let notes = BTreeMap::from([("kinematics".to_string(), family.name().to_string())]);
        let file = model_file(&settings.train, objects, &dataset, notes);
        models.push((format!("trained on {}", family.name()), file));
    }
    Ok(models)
}

/// Why a run stopped.
#[derive(Debug, thiserror::Error)]
pub enum ShiftError {
    #[error(transparent)]
    Session(#[from] synthetic_rig::SessionError),
    #[error("the training session has no usable reach: {0}")]
    Empty(String),
    #[error("{model}: {error}")]
    Model { model: String, error: ScoreModelError },
}

/// Trains the models, scores each on every family.
pub fn run(
    settings: &ShiftSettings,
    given: Option<(String, ModelFile)>,
    mut progress: impl FnMut(&str),
) -> Result<ShiftTable, ShiftError> {
    let models = models(settings, given, &mut progress)?;
    let mut table = ShiftTable { models: models.iter().map(|(l, _)| l.clone()).collect(), rows: Vec::new() };
    for family in families() {
        progress(&format!("scoring on {}", family.name));
        let mut options = SessionOptions {
            seed: settings.test_seed,
            max_trials: Some(settings.test_trials),
            objects: settings.objects.clone(),
            ..Default::default()
        };
        (family.change)(&mut options);
        let mut dataset = session(options, family.name)?;
        if family.through_estimator {
            let error =
                EstimatorError { copies: 1, jitter_translation_m: 0.0, jitter_rotation_rad: 0.0, ..settings.estimator };
            let clean: Vec<&motion_field::ReachTrack> = dataset.tracks.iter().collect();
            // The copy (every second track), not the clean original.
            dataset.tracks = error.augment_tracks(&clean).into_iter().skip(1).step_by(2).collect();
        }
        let objects: std::collections::BTreeSet<u32> = dataset.tracks.iter().map(|t| t.object_id).collect();
        let mut cells = Vec::new();
        for (label, model) in &models {
            let scored =
                score_model(model, objects.iter().copied(), &dataset.tracks, &settings.reach, settings.score_every)
                    .map_err(|error| ShiftError::Model { model: label.clone(), error })?;
            let fused = &scored.methods[grasp_model::METHODS.iter().position(|m| *m == "sequence-fused").unwrap_or(1)];
            let (right, samples) =
                fused.by_tenth[5..].iter().fold((0, 0), |(r, n), t| (r + t.preshape_right, n + t.samples));
            let commit =
                if scored.commit_sequence.trials > 0 { scored.commit_sequence.clone() } else { scored.commit.clone() };
            cells.push(Cell { commit, preshape_from_half: right as f64 / samples.max(1) as f64 });
        }
        table.rows.push((family.name.to_string(), family.what.to_string(), cells));
    }
    Ok(table)
}

/// The table as markdown: per family and model the committed pre-shape right, the median first
/// commit, flips, and the fused pre-shape from mid-reach, with the cost against the model's own
/// score on the reference family (the first row).
pub fn markdown(table: &ShiftTable) -> String {
    let mut md = String::from("| test family | what changes |");
    for model in &table.models {
        let _ = write!(
            md,
            " {model}: committed right (vs reference) | median first commit | flips | pre-shape from 50 % |"
        );
    }
    md.push_str("\n|---|---|");
    md.push_str(&"---|---|---|---|".repeat(table.models.len()));
    md.push('\n');
    let reference: Vec<f64> =
        table.rows.first().map(|(_, _, cells)| cells.iter().map(right).collect()).unwrap_or_default();
    for (name, what, cells) in &table.rows {
        let _ = write!(md, "| {name} | {what} |");
        for (m, cell) in cells.iter().enumerate() {
            let cost = right(cell) - reference.get(m).copied().unwrap_or(f64::NAN);
            let c = &cell.commit;
            let _ = write!(
                md,
                " {:.1} % ({cost:+.1}) | {:.0} % | {:.2} | {:.1} % |",
                right(cell),
                c.median_commit_at() * 100.0,
                c.flips as f64 / c.trials.max(1) as f64,
                cell.preshape_from_half * 100.0
            );
        }
        md.push('\n');
    }
    md
}

fn right(cell: &Cell) -> f64 {
    cell.commit.final_right as f64 / cell.commit.trials.max(1) as f64 * 100.0
}
