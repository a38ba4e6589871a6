//! `mpf eval`'s protocols: the folds of each protocol, and one configuration (protocol, input,
//! K, noise) trained and scored on every object of every fold: one row of the results.

use crate::dataset::Dataset;
use crate::experiment::{combine, run_object, ExperimentConfig};
use motion_field::augment::TrainingNoise;
use motion_field::eval::{Evaluation, Protocol};
use motion_field::FieldPoint;
use mpfnet::checkpoint::InputKind;
use std::collections::BTreeMap;

/// How the held-out part is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProtocolKind {
    /// Random field points (the paper's; flattering).
    Point,
    /// Whole trials held out.
    Trial,
    /// Leave one subject out, every subject in turn.
    Subject,
}

/// One row of the results: a configuration's scores over all its folds and objects.
pub struct ConfigurationRow {
    pub protocol: String,
    pub input: InputKind,
    pub k: usize,
    pub noise: String,
    pub mpfnet: Evaluation,
    pub knn: Evaluation,
    pub reach: grasp_model::ReachEvaluation,
    pub train_seconds: f64,
    pub sequence_seconds: f64,
}

/// The folds of each protocol asked for: one for `point` and `trial`, one per subject (left
/// out in turn) for `subject`.
pub fn protocol_folds(kinds: &[ProtocolKind], dataset: &Dataset) -> Vec<Vec<Protocol>> {
    let subjects: std::collections::BTreeSet<u32> = dataset.points.iter().map(|p| p.subject).collect();
    kinds
        .iter()
        .map(|p| match p {
            ProtocolKind::Point => vec![Protocol::Point],
            ProtocolKind::Trial => vec![Protocol::Trial],
            ProtocolKind::Subject => subjects.iter().map(|s| Protocol::Subject(*s)).collect(),
        })
        .collect()
}

/// One row of the table: a protocol's folds, an input encoding, a K and a noise.
pub struct Configuration<'a> {
    pub folds: &'a [Protocol],
    pub input: InputKind,
    pub k: usize,
    pub noise: Option<TrainingNoise>,
    pub noise_name: &'a str,
}

/// Trains and scores every object of every fold of one configuration: its row. `template`
/// holds the settings every configuration shares (its k, input, noise and protocol are
/// replaced by the configuration's).
pub fn run_configuration(
    template: &ExperimentConfig,
    dataset: &Dataset,
    groups: &BTreeMap<u32, Vec<&FieldPoint>>,
    configuration: &Configuration,
    progress: &indicatif::ProgressBar,
) -> ConfigurationRow {
    let Configuration { folds, input, k, noise, noise_name } = *configuration;
    let (mut mpfnet, mut knn, mut seconds, mut sequence_seconds) = (Vec::new(), Vec::new(), 0.0, 0.0);
    let mut reach = grasp_model::ReachEvaluation::default();
    for &protocol in folds {
        let config = ExperimentConfig { k, input, noise, protocol, ..template.clone() };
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
    ConfigurationRow {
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
