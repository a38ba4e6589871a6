//! One object's experiment: split by protocol, cluster, augment, train MPFNet and the kNN
//! baseline on the training part, score both on the test part. Also the fit behind
//! `mpf train` (all points, no test split).

use motion_field::augment::{augment, NoiseOptions};
use motion_field::eval::{split, ClassTable, Evaluation, Metrics, Protocol};
use motion_field::knn::{knn_classify, KnnPoint};
use motion_field::{FieldPoint, PoseMetric};
use mpfnet::checkpoint::{InputKind, ObjectModel};
use mpfnet::{train, TrainConfig, TrainReport};

/// What one experiment varies.
#[derive(Debug, Clone)]
pub struct ExperimentConfig {
    pub k: usize,
    pub input: InputKind,
    pub noise: Option<NoiseOptions>,
    pub protocol: Protocol,
    pub test_fraction: f64,
    pub train: TrainConfig,
    pub knn_neighbours: usize,
    pub metric: PoseMetric,
    pub seed: u64,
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
}

fn features(points: &[&FieldPoint], input: InputKind) -> Vec<Vec<f32>> {
    points.iter().map(|p| p.pose.features(input == InputKind::SevenD)).collect()
}

fn normalisation(features: &[Vec<f32>]) -> (Vec<f32>, Vec<f32>) {
    let dims = features.first().map(Vec::len).unwrap_or(0);
    let n = features.len().max(1) as f64;
    let mean: Vec<f64> = (0..dims).map(|d| features.iter().map(|f| f[d] as f64).sum::<f64>() / n).collect();
    let std: Vec<f64> = (0..dims)
        .map(|d| (features.iter().map(|f| (f[d] as f64 - mean[d]).powi(2)).sum::<f64>() / n).sqrt().max(1e-6))
        .collect();
    (mean.iter().map(|v| *v as f32).collect(), std.iter().map(|v| *v as f32).collect())
}

/// Trains an object's model on `points` (all of them) with `k` clusters per pre-shape.
pub fn fit_object(
    points: &[&FieldPoint],
    object_id: u32,
    object_name: &str,
    k: usize,
    input: InputKind,
    noise: Option<&NoiseOptions>,
    config: &TrainConfig,
    metric: &PoseMetric,
    progress: impl FnMut(usize, f32, f32),
) -> (ObjectModel, TrainReport, ClassTable, std::collections::BTreeMap<u32, usize>) {
    let (table, class_of_trial) = ClassTable::from_training(points, k, metric, config.seed);
    let owned: Vec<FieldPoint> = points.iter().map(|p| (*p).clone()).collect();
    let training = match noise {
        Some(n) => augment(&owned, n),
        None => owned,
    };
    let refs: Vec<&FieldPoint> = training.iter().collect();
    let raw = features(&refs, input);
    let (mean, std) = normalisation(&raw);
    let normalised: Vec<Vec<f32>> =
        raw.iter().map(|f| f.iter().zip(&mean).zip(&std).map(|((x, m), s)| (x - m) / s).collect()).collect();
    let labels: Vec<usize> = training.iter().map(|p| class_of_trial[&p.trial]).collect();
    let (network, report) = train(&normalised, &labels, table.classes.len(), config, progress);
    let model = ObjectModel {
        object_id,
        object_name: object_name.to_string(),
        network,
        input_mean: mean,
        input_std: std,
        class_preshape: table.classes.iter().map(|c| c.preshape).collect(),
        class_cluster: table.classes.iter().map(|c| c.cluster as u32).collect(),
        class_translation: table.classes.iter().map(|c| c.pose.translation.map(|v| v as f32)).collect(),
        class_rotation: table.classes.iter().map(|c| c.pose.rotation_xyzw.map(|v| v as f32)).collect(),
    };
    (model, report, table, class_of_trial)
}

/// The class the model predicts for each point.
pub fn predict(model: &ObjectModel, points: &[&FieldPoint], input: InputKind) -> Vec<usize> {
    let mut scratch = (Vec::new(), Vec::new());
    points
        .iter()
        .map(|p| {
            let x = model.normalise(&p.pose.features(input == InputKind::SevenD));
            let logits = model.network.forward_one(&x, &mut scratch);
            logits.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).map(|(i, _)| i).unwrap_or(0)
        })
        .collect()
}

/// Runs one object's experiment.
pub fn run_object(points: &[FieldPoint], object_id: u32, config: &ExperimentConfig) -> ObjectResult {
    let (train_idx, test_idx) = split(points, config.protocol, config.test_fraction, config.seed ^ object_id as u64);
    let train_points: Vec<&FieldPoint> = train_idx.iter().map(|&i| &points[i]).collect();
    let test_points: Vec<&FieldPoint> = test_idx.iter().map(|&i| &points[i]).collect();
    let started = std::time::Instant::now();
    let (model, report, table, class_of_trial) = fit_object(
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
    let mpfnet_predictions = predict(&model, &test_points, config.input);
    let knn_train: Vec<KnnPoint> =
        train_points.iter().map(|p| KnnPoint { pose: p.pose, class: class_of_trial[&p.trial] }).collect();
    let knn_predictions: Vec<usize> = test_points
        .iter()
        .map(|p| {
            knn_classify(&knn_train, &p.pose, config.knn_neighbours, config.input == InputKind::SevenD, &config.metric)
                .unwrap_or(0)
        })
        .collect();
    ObjectResult {
        object_id,
        mpfnet: Evaluation::score(&table, &test_points, &labels, &mpfnet_predictions),
        knn: Evaluation::score(&table, &test_points, &labels, &knn_predictions),
        classes: table.classes.len(),
        train_points: train_points.len(),
        test_points: test_points.len(),
        report: Some(report),
        train_seconds,
    }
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
