//! Training a model file's objects: MPFNet on each object's field points and, when asked, its
//! sequence head on the object's reach tracks, with the same noise. `mpf train` and the shift
//! protocol train through here.

use crate::dataset::Dataset;
use grasp_model::{fit_object, FittedObject};
use motion_field::augment::TrainingNoise;
use motion_field::{FieldPoint, PoseMetric, ReachTrack};
use mpfnet::checkpoint::{InputKind, ModelFile, ObjectModel};
use mpfnet::TrainConfig;
use std::collections::BTreeMap;

/// What every object is trained with.
#[derive(Debug, Clone)]
pub struct TrainSettings {
    pub k: usize,
    pub input: InputKind,
    pub noise: Option<TrainingNoise>,
    pub config: TrainConfig,
    /// Hidden widths of the sequence head; None trains none.
    pub sequence_hidden: Option<Vec<usize>>,
}

/// One object's model, fitted on `points` (and the dataset's tracks of that object).
/// `progress` hears (epoch, training loss, validation loss) of MPFNet, then `None` while the
/// sequence head trains.
pub fn fit_object_model(
    dataset: &Dataset,
    (object_id, name): (u32, &str),
    points: &[&FieldPoint],
    settings: &TrainSettings,
    mut progress: impl FnMut(Option<(usize, f32, f32)>),
) -> ObjectModel {
    let FittedObject { mut model, report, table, class_of_trial } = fit_object(
        points,
        object_id,
        name,
        settings.k,
        settings.input,
        settings.noise.as_ref(),
        &settings.config,
        &PoseMetric::default(),
        |epoch, train, val| progress(Some((epoch, train, val))),
    );
    tracing::info!(object = %name, classes = model.classes(), epochs = report.epochs_run, val_loss = report.best_validation_loss, "trained");
    let Some(hidden) = &settings.sequence_hidden else { return model };
    progress(None);
    let tracks: Vec<&ReachTrack> = dataset.tracks.iter().filter(|t| t.object_id == object_id).collect();
    let augmented = settings.noise.map(|n| n.augment_tracks(&tracks));
    let tracks: Vec<&ReachTrack> = match &augmented {
        Some(augmented) => augmented.iter().collect(),
        None => tracks,
    };
    let sequence_config = grasp_model::sequence::training_config(&settings.config, hidden);
    match grasp_model::sequence::fit_sequence(&tracks, &table, &class_of_trial, &sequence_config, 4) {
        Some((head, report)) => {
            tracing::info!(object = %name, epochs = report.epochs_run, val_loss = report.best_validation_loss, "sequence head trained");
            model.sequence = Some(head);
        }
        None => tracing::warn!(object = %name, "no reach tracks: no sequence head"),
    }
    model
}

/// Every object of `groups` (object id -> its points, as `dataset::by_object` gives them), in
/// order. `progress` hears the object's index and name with each step of `fit_object_model`.
pub fn fit_objects(
    dataset: &Dataset,
    groups: &BTreeMap<u32, Vec<&FieldPoint>>,
    settings: &TrainSettings,
    mut progress: impl FnMut(usize, &str, Option<(usize, f32, f32)>),
) -> Vec<ObjectModel> {
    let catalogue = object_catalogue::Catalogue::ycb();
    groups
        .iter()
        .enumerate()
        .map(|(index, (object_id, points))| {
            let name = catalogue.objects.get(*object_id as usize).map(|o| o.name.clone()).unwrap_or_default();
            fit_object_model(dataset, (*object_id, &name), points, settings, |step| progress(index, &name, step))
        })
        .collect()
}

/// The model file of objects trained on `dataset` with `settings`; `notes` say what it was
/// trained on, and a damaged recording's damage is noted beside them.
pub fn model_file(
    settings: &TrainSettings,
    objects: Vec<ObjectModel>,
    dataset: &Dataset,
    mut notes: BTreeMap<String, String>,
) -> ModelFile {
    if let Some(damage) = &dataset.damage {
        // The model says it was trained on part of a file.
        notes.insert("data_damaged".to_string(), damage.to_string());
    }
    ModelFile {
        input: settings.input,
        k: settings.k,
        preshapes: object_catalogue::Catalogue::ycb().preshapes,
        objects,
        train_config: settings.config.clone(),
        dataset_hash: dataset.hash.clone(),
        notes,
    }
}
