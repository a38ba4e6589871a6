//! A recording annotated after the fact (`mpf annotate`): its frames read, a person's
//! corrections applied, and the annotated copy written beside it.

use anyhow::{bail, Context};
use bus_types::{BusJson, MocapFrame, TopicType, TrialAnnotation};
use capture_protocol::{Annotated, BodyTrack, Protocol};
use recording_io::{RecordingWriter, WriterOptions};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Which files an annotated copy is made of and into.
#[derive(Debug, Clone)]
pub struct AnnotatedCopy {
    /// The recording annotated (read, never modified).
    pub input: PathBuf,
    /// The protocol file its trials were labelled from.
    pub protocol: PathBuf,
    /// The copy written.
    pub out: PathBuf,
}

/// The frames of a recording, with the poses annotations need.
pub struct SessionFrames {
    pub bodies: BodyTrack,
    /// Annotations the file already carries (compared with the protocol).
    pub existing: Vec<TrialAnnotation>,
    pub frames_topic: String,
    /// The input carries Foxglove views (`/tf`): the copy gets them too.
    pub views: bool,
}

/// Reads the mocap frames of the recording at `path` (one frames topic: the first seen), the
/// annotations it already carries, and whether it has Foxglove views; refuses a recording whose
/// hand or object is never tracked.
pub fn read_session_frames(path: &Path, hand_body: &str, object_body: &str) -> anyhow::Result<SessionFrames> {
    let frame_schema = TopicType::MocapFrame.type_name();
    let mut loaded =
        SessionFrames { bodies: BodyTrack::default(), existing: Vec::new(), frames_topic: String::new(), views: false };
    let mut failure = None;
    let (_, damage) = recording_io::stream_session(path, |m| {
        if failure.is_some() {
            return;
        }
        loaded.views |= m.topic == "/tf";
        if let Some(annotation) = recording_io::decode_sample::<TrialAnnotation>(&m) {
            if let Ok(a) = annotation {
                loaded.existing.push(a);
            }
            return;
        }
        let is_frames = recording_io::topic_type_of(&m) == Some(TopicType::MocapFrame);
        if !is_frames || (!loaded.frames_topic.is_empty() && loaded.frames_topic != m.topic) {
            return;
        }
        loaded.frames_topic = m.topic.to_string();
        let frame = match recording_io::decode_as::<MocapFrame>(m.message_encoding, m.data).map_err(anyhow::Error::from)
        {
            Ok(f) => f,
            Err(e) => {
                failure = Some(e.context(format!("{}: a mocap frame on `{}` is not valid", path.display(), m.topic)));
                return;
            }
        };
        loaded.bodies.push(&frame, hand_body, object_body);
    })
    .with_context(|| format!("cannot read {}", path.display()))?;
    if let Some(e) = failure {
        return Err(e);
    }
    if let Some(damage) = damage {
        tracing::warn!("{damage}");
    }
    if let Err(e) = loaded.bodies.check(hand_body, object_body) {
        bail!("{}: {e} (schema {frame_schema})", path.display());
    }
    Ok(loaded)
}

/// A file that already carries annotations must agree with the protocol, label for label.
pub fn check_existing(loaded: &SessionFrames, protocol: &Protocol, copy: &AnnotatedCopy) -> anyhow::Result<()> {
    if loaded.existing.is_empty() {
        return Ok(());
    }
    let mismatch = loaded.existing.len() != protocol.trials.len()
        || loaded
            .existing
            .iter()
            .zip(&protocol.trials)
            .any(|(a, p)| (a.subject, a.object_id, a.preshape) != (p.subject, p.object_id, p.preshape));
    if mismatch {
        bail!(
            "{} already carries {} trial annotations that do not match the protocol {} ({} trials): \
             is it the protocol of this session? (annotate a recording without annotations, or use its own protocol)",
            copy.input.display(),
            loaded.existing.len(),
            copy.protocol.display(),
            protocol.trials.len()
        );
    }
    Ok(())
}

/// A person's corrections.
#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Fixes {
    fix: Vec<Fix>,
}

#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Fix {
    trial: usize,
    #[serde(default)]
    drop: bool,
    #[serde(default)]
    accept: bool,
    label: Option<usize>,
}

/// Applies a person's corrections (`[[fix]]` tables of `trial` and `drop`, `accept` or `label`)
/// from the file at `path`; returns how many there were.
pub fn apply_fixes(annotated: &mut Annotated, protocol: &Protocol, path: &Path) -> anyhow::Result<usize> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let fixes: Fixes = toml::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    for fix in &fixes.fix {
        let Some(trial) = annotated.trials.get_mut(fix.trial) else {
            bail!(
                "{}: trial {} is not in the report (it lists 0 to {})",
                path.display(),
                fix.trial,
                annotated.trials.len() - 1
            );
        };
        if fix.drop {
            trial.planned = None;
            trial.frames = None;
        }
        if let Some(label) = fix.label {
            let planned = protocol.trials.get(label).with_context(|| {
                format!("{}: trial {}: the protocol has no trial {label}", path.display(), fix.trial)
            })?;
            trial.planned = Some(*planned);
        }
        if fix.accept || fix.drop || fix.label.is_some() {
            trial.flags.clear();
        }
    }
    Ok(fixes.fix.len())
}

/// The annotated copy: every mpf-schema message of IN, with each annotation just before the
/// first frame of its trial (readers take frames for the trials announced before them).
///
/// `input` is never modified: the copy is written beside `out` and renamed into place when
/// complete. Returns the messages written.
pub fn write_annotated_copy(
    copy: &AnnotatedCopy,
    views: bool,
    annotations: &[TrialAnnotation],
    protocol_text: &str,
) -> anyhow::Result<u64> {
    let options = WriterOptions { foxglove_views: views, ..Default::default() };
    let partial = copy.out.with_extension("mcap.partial");
    let mut writer = RecordingWriter::create(&partial, options)?;
    let mut next = 0;
    let mut written = 0u64;
    let mut failure = None;
    recording_io::stream_session(&copy.input, |m| {
        if failure.is_some() {
            return;
        }
        let Some(ty) = recording_io::topic_type_of(&m) else { return };
        if ty == TopicType::TrialAnnotation {
            return; // replaced by ours
        }
        let Ok(json) = recording_io::decode_json_view(ty, m.message_encoding, m.data) else { return };
        if ty == TopicType::MocapFrame {
            let capture = json["trace"]["capture_ns"].as_u64().unwrap_or(0);
            while next < annotations.len() && annotations[next].rest_start_ns <= capture {
                let a = &annotations[next];
                if let Err(e) =
                    writer.write_sample("annotate.trials", TopicType::TrialAnnotation, &a.to_json(), a.rest_start_ns)
                {
                    failure = Some(e);
                }
                next += 1;
            }
        }
        let topic = m.topic.trim_start_matches('/').replace('/', ".");
        match writer.write_sample_at(&topic, ty, &json, m.log_time, m.publish_time) {
            Ok(()) => written += 1,
            Err(e) => failure = Some(e),
        }
    })?;
    if let Some(e) = failure {
        return Err(e.into());
    }
    writer.attach("protocol.toml", "application/toml", protocol_text.as_bytes(), 0)?;
    writer.write_metadata(
        "mpf.annotate",
        BTreeMap::from([
            ("input".to_string(), copy.input.display().to_string()),
            ("protocol".to_string(), copy.protocol.display().to_string()),
            ("annotations".to_string(), annotations.len().to_string()),
            ("generator".to_string(), concat!("mpf annotate ", env!("CARGO_PKG_VERSION")).to_string()),
        ]),
    )?;
    writer.finish()?;
    // Complete, then in place: an interrupted run leaves no half-written OUT.
    std::fs::rename(&partial, &copy.out).with_context(|| format!("cannot write {}", copy.out.display()))?;
    Ok(written)
}
