//! One object's experiment: split by protocol, cluster, augment, train MPFNet and the kNN
//! baseline on the training part, score both on the test part. The fit and the predictions
//! are the model library's (`grasp-model`).

use grasp_model::{
    evaluate_reaches, fit_object, predict_classes, FittedObject, ReachConfig, ReachEvalSetup, ReachEvaluation,
};
use motion_field::augment::TrainingNoise;
use motion_field::eval::{split, Evaluation, Metrics, Protocol};
use motion_field::knn::{knn_classify, KnnPoint};
use motion_field::{FieldPoint, PoseMetric, ReachTrack};
use mpfnet::checkpoint::InputKind;
use mpfnet::{TrainConfig, TrainReport};
use reach::commit::CommitConfig;

/// What one experiment varies.
#[derive(Debug, Clone)]
pub struct ExperimentConfig {
    pub k: usize,
    pub input: InputKind,
    pub noise: Option<TrainingNoise>,
    pub protocol: Protocol,
    pub test_fraction: f64,
    pub train: TrainConfig,
    pub knn_neighbours: usize,
    pub metric: PoseMetric,
    pub seed: u64,
    /// Fusion, commit and onset settings of the reach evaluation.
    pub reach: ReachConfig,
    /// Hidden widths of the sequence model.
    pub sequence_hidden: Vec<usize>,
    /// Every how many frames along a reach are scored.
    pub score_every: usize,
}

/// The commit thresholds swept for the commit curve (the configured rule is scored besides).
pub fn commit_sweep() -> Vec<CommitConfig> {
    let mut sweep = Vec::new();
    for hold_s in [0.0, 0.05, 0.1, 0.2] {
        for confidence in [0.8, 0.9, 0.99] {
            sweep.push(CommitConfig { confidence, hold_s, ..CommitConfig::default() });
        }
    }
    sweep
}

/// Both methods' scores on one object.
#[derive(Debug, Clone)]
pub struct ObjectResult {
    pub object_id: u32,
    pub mpfnet: Evaluation,
    pub knn: Evaluation,
    pub classes: usize,
    pub train_points: usize,
    pub test_points: usize,
    pub report: Option<TrainReport>,
    pub train_seconds: f64,
    /// Every method along the held-out reaches (frame by frame, causally).
    pub reach: ReachEvaluation,
    /// Training time of the sequence model.
    pub sequence_seconds: f64,
}

/// Runs one object's experiment: the field-point scores, and every method along the reaches of
/// `tracks` whose trials have test points.
pub fn run_object(
    points: &[FieldPoint],
    tracks: &[&ReachTrack],
    object_id: u32,
    config: &ExperimentConfig,
) -> ObjectResult {
    let (train_idx, test_idx) = split(points, config.protocol, config.test_fraction, config.seed ^ object_id as u64);
    let train_points: Vec<&FieldPoint> = train_idx.iter().map(|&i| &points[i]).collect();
    let test_points: Vec<&FieldPoint> = test_idx.iter().map(|&i| &points[i]).collect();
    let started = std::time::Instant::now();
    let FittedObject { model, report, table, class_of_trial } = fit_object(
        &train_points,
        object_id,
        "",
        config.k,
        config.input,
        config.noise.as_ref(),
        &config.train,
        &config.metric,
        |_, _, _| {},
    );
    let train_seconds = started.elapsed().as_secs_f64();
    let labels: Vec<usize> = test_points
        .iter()
        .map(|p| {
            class_of_trial
                .get(&p.trial)
                .copied()
                .or_else(|| table.nearest_of_preshape(p.preshape, &p.grasp, &config.metric))
                .unwrap_or(0)
        })
        .collect();
    let mpfnet_predictions = predict_classes(&model, &test_points, config.input);
    let knn_train: Vec<KnnPoint> =
        train_points.iter().map(|p| KnnPoint { pose: p.pose, class: class_of_trial[&p.trial] }).collect();
    let knn_predictions = knn_classes(&knn_train, &test_points, config);
    let test_tracks = tracks_of(tracks, &test_points);
    // The sequence model on the training reaches, with the single-frame model's classes.
    let started = std::time::Instant::now();
    let sequence = fit_sequence_on(&tracks_of(tracks, &train_points), &table, &class_of_trial, config);
    let sequence_seconds = started.elapsed().as_secs_f64();
    let sweep = commit_sweep();
    let setup = ReachEvalSetup {
        model: &model,
        input: config.input,
        table: &table,
        knn_train: &knn_train,
        knn_neighbours: config.knn_neighbours,
        metric: config.metric,
        config: config.reach,
        preshapes: table.classes.iter().map(|c| c.preshape as usize + 1).max().unwrap_or(0),
        sweep: &sweep,
        score_every: config.score_every,
        sequence: sequence.as_ref().map(|(m, _)| m),
    };
    let reach = evaluate_reaches(&setup, &test_tracks);
    ObjectResult {
        object_id,
        reach,
        sequence_seconds,
        mpfnet: Evaluation::score(&table, &test_points, &labels, &mpfnet_predictions),
        knn: Evaluation::score(&table, &test_points, &labels, &knn_predictions),
        classes: table.classes.len(),
        train_points: train_points.len(),
        test_points: test_points.len(),
        report: Some(report),
        train_seconds,
    }
}

/// The kNN baseline's class for every test point.
fn knn_classes(knn_train: &[KnnPoint], test_points: &[&FieldPoint], config: &ExperimentConfig) -> Vec<usize> {
    let seven_d = config.input == InputKind::SevenD;
    test_points
        .iter()
        .map(|p| knn_classify(knn_train, &p.pose, config.knn_neighbours, seven_d, &config.metric).unwrap_or(0))
        .collect()
}

/// The reaches of the trials the points come from.
/// The sequence head on the training reaches, with the same noise as the single-frame model's
/// (the paper's leaves the tracks clean).
fn fit_sequence_on(
    train_tracks: &[&ReachTrack],
    table: &motion_field::eval::ClassTable,
    class_of_trial: &std::collections::BTreeMap<u32, usize>,
    config: &ExperimentConfig,
) -> Option<(mpfnet::SequenceHead, TrainReport)> {
    let augmented: Vec<ReachTrack> = match &config.noise {
        Some(noise) => noise.augment_tracks(train_tracks),
        None => train_tracks.iter().map(|t| (*t).clone()).collect(),
    };
    let train_tracks: Vec<&ReachTrack> = augmented.iter().collect();
    let sequence_config = grasp_model::sequence::training_config(&config.train, &config.sequence_hidden);
    grasp_model::sequence::fit_sequence(&train_tracks, table, class_of_trial, &sequence_config, 4)
}

fn tracks_of<'a>(tracks: &[&'a ReachTrack], points: &[&FieldPoint]) -> Vec<&'a ReachTrack> {
    let trials: std::collections::BTreeSet<u32> = points.iter().map(|p| p.trial).collect();
    tracks.iter().copied().filter(|t| trials.contains(&t.trial)).collect()
}

/// Why a model file cannot be scored on a recording.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ScoreModelError {
    #[error("the model has no network for object {0}; train it on a recording with that object")]
    NoNetwork(u32),
    #[error(transparent)]
    Unusable(#[from] grasp_model::sequence::UnusableModel),
}

/// A trained model file's answers along every reach of `tracks` of the objects `objects`, as
/// the inference node gives them (kNN, which needs training points, is not scored). Objects the
/// model has no network for are an error that names them.
pub fn score_model(
    file: &mpfnet::checkpoint::ModelFile,
    objects: impl IntoIterator<Item = u32>,
    tracks: &[ReachTrack],
    reach: &ReachConfig,
    score_every: usize,
) -> Result<ReachEvaluation, ScoreModelError> {
    let sweep = commit_sweep();
    let mut total = ReachEvaluation::default();
    for object_id in objects {
        let model = file.object(object_id).ok_or(ScoreModelError::NoNetwork(object_id))?;
        grasp_model::sequence::check_object(model)?;
        let table = motion_field::eval::ClassTable {
            classes: (0..model.classes())
                .map(|c| motion_field::eval::GraspClass {
                    preshape: model.class_preshape[c],
                    cluster: model.class_cluster[c] as usize,
                    pose: grasp_model::end_pose::centroid(model, c),
                })
                .collect(),
        };
        let setup = ReachEvalSetup {
            model,
            input: file.input,
            table: &table,
            knn_train: &[],
            knn_neighbours: 1,
            metric: PoseMetric::default(),
            config: *reach,
            preshapes: file.preshapes.len(),
            sweep: &sweep,
            score_every,
            sequence: model.sequence.as_ref(),
        };
        let object_tracks: Vec<&ReachTrack> = tracks.iter().filter(|t| t.object_id == object_id).collect();
        total.merge(&evaluate_reaches(&setup, &object_tracks));
    }
    Ok(total)
}

/// Sums evaluations (per object) into one.
pub fn combine<'a>(evaluations: impl IntoIterator<Item = &'a Evaluation>) -> Evaluation {
    let mut total = Evaluation::default();
    let add = |a: &mut Metrics, b: &Metrics| {
        a.points += b.points;
        a.correct += b.correct;
        a.preshape_correct += b.preshape_correct;
        a.error_m_sum += b.error_m_sum;
        a.rotation_rad_sum += b.rotation_rad_sum;
    };
    for e in evaluations {
        add(&mut total.overall, &e.overall);
        for t in 0..10 {
            add(&mut total.by_tenth[t], &e.by_tenth[t]);
        }
        total.stays_right_from.extend(e.stays_right_from.iter().copied());
    }
    total
}
