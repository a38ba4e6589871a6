//! From a recording to the motion prior field: trials by their annotations, streamed so a
//! full session never sits in memory as frames.

use anyhow::{bail, Context};
use bus_types::{MocapFrame, TopicType, TrialAnnotation};
use motion_field::field::{hand_in_object, positions_in_world, trial_points, FieldSkip, WorldPositions};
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
    in_world: Vec<Option<WorldPositions>>,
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

/// A synthetic session's trials as a dataset, in memory (what `mpf synth` then `load_fields`
/// gives, without the file): the shift protocol's sessions.
pub fn dataset_of_trials(
    trials: impl IntoIterator<Item = synthetic_rig::TrialRecording>,
    options: &FieldOptions,
    label: &str,
) -> Dataset {
    let mut field = FieldBuilder::new(options);
    for trial in trials {
        field.on_annotation(trial.annotation);
        for frame in &trial.frames {
            field.on_frame(frame);
        }
    }
    field.into_dataset(label.to_string(), None)
}

/// Names of the recordings, for messages and model notes.
pub fn data_label(paths: &[std::path::PathBuf]) -> String {
    paths.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(",")
}

pub fn load_field(path: &Path, options: &FieldOptions, progress: &indicatif::ProgressBar) -> anyhow::Result<Dataset> {
    let trial_schema = TopicType::TrialAnnotation.type_name();
    let mut field = FieldBuilder::new(options);
    let mut failure: Option<anyhow::Error> = None;
    // Every segment of the recording, when a logger rolled over or restarted while recording it.
    let (segments, hashes, damage) = recording_io::stream_session_hashed(path, |message| {
        if failure.is_some() {
            return;
        }
        let ty = recording_io::topic_type_of(&message);
        let taken = if ty == Some(TopicType::TrialAnnotation) {
            recording_io::decode_as::<TrialAnnotation>(message.message_encoding, message.data)
                .map(|a| {
                    field.on_annotation(a);
                    progress.inc(1);
                })
                .map_err(|e| {
                    anyhow::Error::from(e).context(format!("{}: a trial annotation is not valid", path.display()))
                })
        } else if ty == Some(TopicType::MocapFrame) {
            recording_io::decode_as::<MocapFrame>(message.message_encoding, message.data)
                .map(|frame| field.on_frame(&frame))
                .map_err(|e| anyhow::Error::from(e).context(format!("{}: a mocap frame is not valid", path.display())))
        } else {
            Ok(())
        };
        failure = taken.err();
    })
    .with_context(|| format!("cannot read {}", path.display()))?;
    if let Some(e) = failure {
        return Err(e);
    }
    if field.trials == 0 {
        bail!("{} has no trial annotations (schema {trial_schema}); the field needs to know which grasp each reach ended in — record with `mpf synth`, or annotate the trials of a real session", path.display());
    }
    if segments.len() > 1 {
        tracing::info!(segments = segments.len(), first = %path.display(), "read a recording in segments");
    }
    // The dataset is every segment: a model names all of them (hashed in the reading pass).
    Ok(field.into_dataset(hashes.join("+"), damage.map(|d| d.to_string())))
}

/// The field as a recording streams past: trials announced and not yet past contact collect
/// their frames; a trial past contact becomes field points and a reach track.
struct FieldBuilder<'o> {
    options: &'o FieldOptions,
    pending: Vec<Pending>,
    points: Vec<FieldPoint>,
    tracks: Vec<ReachTrack>,
    skipped: Vec<FieldSkip>,
    trials: usize,
    frames: u64,
}

impl<'o> FieldBuilder<'o> {
    fn new(options: &'o FieldOptions) -> Self {
        Self {
            options,
            pending: Vec::new(),
            points: Vec::new(),
            tracks: Vec::new(),
            skipped: Vec::new(),
            trials: 0,
            frames: 0,
        }
    }

    fn on_annotation(&mut self, annotation: TrialAnnotation) {
        self.pending.push(Pending { annotation, frames: Vec::new(), track: Vec::new(), in_world: Vec::new() });
        self.trials += 1;
    }

    /// A frame goes to every pending trial whose reach (or track lead-in) it falls in; a trial
    /// it is past the contact of is finished.
    fn on_frame(&mut self, frame: &MocapFrame) {
        self.frames += 1;
        let t = frame.trace.capture_ns;
        let mut i = 0;
        while i < self.pending.len() {
            let trial = &mut self.pending[i];
            let annotation = &trial.annotation;
            if t >= annotation.reach_start_ns && t <= annotation.contact_ns {
                trial.frames.push(*frame);
            }
            if t + TRACK_LEAD_NS >= annotation.reach_start_ns
                && t >= annotation.rest_start_ns
                && t <= annotation.contact_ns
            {
                trial.track.push((t, hand_in_object(frame, self.options)));
                trial.in_world.push(positions_in_world(frame, self.options));
            }
            if t > annotation.contact_ns {
                let trial = self.pending.remove(i);
                self.finish(trial);
            } else {
                i += 1;
            }
        }
    }

    /// A trial's frames as field points and its reach track, or the reason it was skipped.
    fn finish(&mut self, trial: Pending) {
        let annotation = trial.annotation;
        let data = TrialData {
            trial: annotation.trial,
            subject: annotation.subject,
            object_id: annotation.object_id,
            preshape: annotation.preshape,
            frames: trial.frames,
        };
        match trial_points(&data, self.options) {
            Ok(p) => {
                self.tracks.push(ReachTrack {
                    trial: annotation.trial,
                    subject: annotation.subject,
                    object_id: annotation.object_id,
                    preshape: annotation.preshape,
                    reach_start_ns: annotation.reach_start_ns,
                    contact_ns: annotation.contact_ns,
                    grasp: p[0].grasp,
                    samples: trial.track,
                    in_world: trial.in_world,
                });
                self.points.extend(p);
            }
            Err(skip) => self.skipped.push(skip),
        }
    }

    /// Every trial finished (those still pending at the end of the recording too).
    fn into_dataset(mut self, hash: String, damage: Option<String>) -> Dataset {
        for trial in std::mem::take(&mut self.pending) {
            self.finish(trial);
        }
        let Self { points, tracks, trials, frames, skipped, .. } = self;
        Dataset { points, tracks, trials, frames, skipped, hash, damage }
    }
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
