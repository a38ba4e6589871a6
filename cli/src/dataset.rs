//! From a recording to the motion prior field: trials by their annotations, streamed so a
//! full session never sits in memory as frames.

use anyhow::{bail, Context};
use bus_types::{BusJson, MocapFrame, TopicType, TrialAnnotation};
use motion_field::field::{hand_in_object, trial_points, FieldSkip};
use motion_field::{FieldOptions, FieldPoint, ReachTrack, TrialData};
use std::path::Path;

/// The field of a recording and what went into it.
pub struct Dataset {
    pub points: Vec<FieldPoint>,
    /// Every trial with field points: its hand track from `TRACK_LEAD_NS` before the reach to
    /// contact, for scoring predictions along the reach as a live graph makes them.
    pub tracks: Vec<ReachTrack>,
    pub trials: usize,
    /// Mocap frames read (every frame of the recording, in a reach or not).
    pub frames: u64,
    pub skipped: Vec<FieldSkip>,
    pub hash: String,
    pub damage: Option<String>,
}

/// How long before the annotated reach start a track begins: the causal onset detector needs
/// rest before the movement.
pub const TRACK_LEAD_NS: u64 = 600_000_000;

/// A trial being read: its annotation, its reach frames and its track.
struct Pending {
    annotation: TrialAnnotation,
    frames: Vec<MocapFrame>,
    track: Vec<(u64, Option<motion_field::FieldPose>)>,
}

/// Reads `path`, segments its trials by their annotations and builds the field.
/// The field of several recordings (one per subject or day): their trials numbered on, so
/// every trial keeps its own id across files; subjects keep theirs (the same person on two
/// days is one subject).
pub fn load_fields(
    paths: &[std::path::PathBuf],
    options: &FieldOptions,
    progress: &indicatif::ProgressBar,
) -> anyhow::Result<Dataset> {
    let mut merged: Option<Dataset> = None;
    for path in paths {
        let mut next = load_field(path, options, progress)?;
        let Some(all) = merged.as_mut() else {
            merged = Some(next);
            continue;
        };
        let offset =
            all.points.iter().map(|p| p.trial + 1).chain(all.tracks.iter().map(|t| t.trial + 1)).max().unwrap_or(0);
        for p in &mut next.points {
            p.trial += offset;
        }
        for t in &mut next.tracks {
            t.trial += offset;
        }
        all.points.extend(next.points);
        all.tracks.extend(next.tracks);
        all.trials += next.trials;
        all.frames += next.frames;
        all.skipped.extend(next.skipped);
        all.hash = format!("{}+{}", all.hash, next.hash);
        all.damage = all.damage.take().or(next.damage.map(|d| format!("{}: {d}", path.display())));
    }
    merged.ok_or_else(|| anyhow::anyhow!("no recording given; name one or more with --data"))
}

/// Names of the recordings, for messages and model notes.
pub fn data_label(paths: &[std::path::PathBuf]) -> String {
    paths.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(",")
}

pub fn load_field(path: &Path, options: &FieldOptions, progress: &indicatif::ProgressBar) -> anyhow::Result<Dataset> {
    let frame_schema = TopicType::MocapFrame.type_name();
    let trial_schema = TopicType::TrialAnnotation.type_name();
    let mut pending: Vec<Pending> = Vec::new();
    let mut points = Vec::new();
    let mut tracks = Vec::new();
    let mut skipped = Vec::new();
    let mut trials = 0usize;
    let mut frames = 0u64;
    let mut failure: Option<anyhow::Error> = None;
    let finish =
        |trial: Pending, points: &mut Vec<FieldPoint>, tracks: &mut Vec<ReachTrack>, skipped: &mut Vec<FieldSkip>| {
            let annotation = trial.annotation;
            let data = TrialData {
                trial: annotation.trial,
                subject: annotation.subject,
                object_id: annotation.object_id,
                preshape: annotation.preshape,
                frames: trial.frames,
            };
            match trial_points(&data, options) {
                Ok(p) => {
                    tracks.push(ReachTrack {
                        trial: annotation.trial,
                        subject: annotation.subject,
                        object_id: annotation.object_id,
                        preshape: annotation.preshape,
                        reach_start_ns: annotation.reach_start_ns,
                        contact_ns: annotation.contact_ns,
                        grasp: p[0].grasp,
                        samples: trial.track,
                    });
                    points.extend(p);
                }
                Err(skip) => skipped.push(skip),
            }
        };
    // Every segment of the recording, when a logger rolled over or restarted while recording it.
    let (segments, hashes, damage) = recording_io::stream_session_hashed(path, |message| {
        let (schema, payload) = (message.schema_name, message.data);
        if failure.is_some() {
            return;
        }
        if schema == trial_schema {
            match TrialAnnotation::from_json_bytes(payload) {
                Ok(a) => {
                    pending.push(Pending { annotation: a, frames: Vec::new(), track: Vec::new() });
                    trials += 1;
                    progress.inc(1);
                }
                Err(e) => {
                    failure = Some(
                        anyhow::Error::from(e).context(format!("{}: a trial annotation is not valid", path.display())),
                    )
                }
            }
        } else if schema == frame_schema {
            let frame = match MocapFrame::from_json_bytes(payload) {
                Ok(f) => {
                    frames += 1;
                    f
                }
                Err(e) => {
                    failure =
                        Some(anyhow::Error::from(e).context(format!("{}: a mocap frame is not valid", path.display())));
                    return;
                }
            };
            let t = frame.trace.capture_ns;
            let mut i = 0;
            while i < pending.len() {
                let trial = &mut pending[i];
                let annotation = &trial.annotation;
                if t >= annotation.reach_start_ns && t <= annotation.contact_ns {
                    trial.frames.push(frame);
                }
                if t + TRACK_LEAD_NS >= annotation.reach_start_ns
                    && t >= annotation.rest_start_ns
                    && t <= annotation.contact_ns
                {
                    trial.track.push((t, hand_in_object(&frame, options)));
                }
                if t > annotation.contact_ns {
                    let trial = pending.remove(i);
                    finish(trial, &mut points, &mut tracks, &mut skipped);
                } else {
                    i += 1;
                }
            }
        }
    })
    .with_context(|| format!("cannot read {}", path.display()))?;
    if let Some(e) = failure {
        return Err(e);
    }
    for trial in pending.drain(..) {
        finish(trial, &mut points, &mut tracks, &mut skipped);
    }
    if trials == 0 {
        bail!("{} has no trial annotations (schema {trial_schema}); the field needs to know which grasp each reach ended in — record with `mpf synth`, or annotate the trials of a real session", path.display());
    }
    // The dataset is every segment: a model names all of them (hashed in the reading pass).
    let hash = hashes.join("+");
    if segments.len() > 1 {
        tracing::info!(segments = segments.len(), first = %path.display(), "read a recording in segments");
    }
    Ok(Dataset { points, tracks, trials, frames, skipped, hash, damage: damage.map(|d| d.to_string()) })
}

/// Points grouped by object, restricted to `wanted` (names) if any.
pub fn by_object<'a>(
    points: &'a [FieldPoint],
    catalogue: &object_catalogue::Catalogue,
    wanted: &[String],
) -> anyhow::Result<std::collections::BTreeMap<u32, Vec<&'a FieldPoint>>> {
    let mut ids = Vec::new();
    for name in wanted {
        ids.push(catalogue.object(name).with_context(|| format!("unknown object `{name}`"))?.id);
    }
    let mut groups: std::collections::BTreeMap<u32, Vec<&FieldPoint>> = std::collections::BTreeMap::new();
    for p in points {
        if ids.is_empty() || ids.contains(&p.object_id) {
            groups.entry(p.object_id).or_default().push(p);
        }
    }
    if groups.is_empty() {
        bail!("no field points for the requested objects");
    }
    Ok(groups)
}
