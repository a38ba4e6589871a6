//! Fitting an object's model on field points, and its class answers.

use crate::encoding::encode_field;
use crate::frame::FramePredictor;
use motion_field::augment::TrainingNoise;
use motion_field::eval::ClassTable;
use motion_field::{FieldPoint, PoseMetric};
use mpfnet::checkpoint::{InputKind, ObjectModel};
use mpfnet::{train, TrainConfig, TrainReport};
use std::collections::BTreeMap;

/// Per-dimension mean and standard deviation (floored at 1e-6) of network inputs.
pub fn fit_normalisation(features: &[Vec<f32>]) -> (Vec<f32>, Vec<f32>) {
    let dims = features.first().map(Vec::len).unwrap_or(0);
    let n = features.len().max(1) as f64;
    let mean: Vec<f64> = (0..dims).map(|d| features.iter().map(|f| f[d] as f64).sum::<f64>() / n).collect();
    let std: Vec<f64> = (0..dims)
        .map(|d| (features.iter().map(|f| (f[d] as f64 - mean[d]).powi(2)).sum::<f64>() / n).sqrt().max(1e-6))
        .collect();
    (mean.iter().map(|v| *v as f32).collect(), std.iter().map(|v| *v as f32).collect())
}

/// An object's fitted model and what came with it.
pub struct FittedObject {
    pub model: ObjectModel,
    pub report: TrainReport,
    /// The classes (clusters of the training grasps per pre-shape).
    pub table: ClassTable,
    /// Each training trial's class.
    pub class_of_trial: BTreeMap<u32, usize>,
}

/// Trains an object's model on `points` (all of them) with `k` clusters per pre-shape.
#[allow(clippy::too_many_arguments)]
pub fn fit_object(
    points: &[&FieldPoint],
    object_id: u32,
    object_name: &str,
    k: usize,
    input: InputKind,
    noise: Option<&TrainingNoise>,
    config: &TrainConfig,
    metric: &PoseMetric,
    progress: impl FnMut(usize, f32, f32),
) -> FittedObject {
    let (table, class_of_trial) = ClassTable::from_training(points, k, metric, config.seed);
    let owned: Vec<FieldPoint> = points.iter().map(|p| (*p).clone()).collect();
    let training = match noise {
        Some(n) => n.augment_points(&owned),
        None => owned,
    };
    let raw: Vec<Vec<f32>> = training.iter().map(|p| encode_field(&p.pose, input)).collect();
    let (mean, std) = fit_normalisation(&raw);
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
        sequence: None,
    };
    FittedObject { model, report, table, class_of_trial }
}

/// The class the model predicts for each point (the most probable; the last on ties, as before).
pub fn predict_classes(model: &ObjectModel, points: &[&FieldPoint], input: InputKind) -> Vec<usize> {
    let mut predictor = FramePredictor::default();
    points.iter().map(|p| predictor.best_class(model, &encode_field(&p.pose, input))).collect()
}
