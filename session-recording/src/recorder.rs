//! The session's recording: every frame, each accepted trial's annotation just before its
//! frames, every decision, and the protocol. Flushed after each decision, so a crash keeps
//! every decided trial; a resumed session writes the next segment of the same recording.

use anyhow::{bail, Context};
use bus_types::{BusJson, MocapFrame, Pose, TopicType};
use capture_protocol::trial_annotation;
use capture_protocol::{Decision, DecisionRecord, PlannedTrial, Protocol, ResumePoint, Tally};
use recording_io::{RecordingWriter, WriterOptions};
use serde_json::json;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The channel of the operator's decisions.
pub const DECISIONS_TOPIC: &str = "/session/decisions";
pub const DECISION_SCHEMA: &str = "mpf.SessionDecision.v1";
/// Raw frames are flushed at least this often (decisions always are).
const FLUSH_EVERY: Duration = Duration::from_secs(1);

pub struct SessionRecorder {
    writer: Option<RecordingWriter>,
    frames_topic: String,
    hand_body: String,
    object_body: String,
    last_flush: Instant,
    pub frames_written: u64,
    pub annotations_written: u32,
    /// The segments before this one (a resumed session).
    pub earlier_segments: Vec<PathBuf>,
}

/// The JSON of a decision record (the `mpf.SessionDecision.v1` channel).
pub fn decision_json(record: &DecisionRecord, protocol: &Protocol) -> serde_json::Value {
    let planned = record.planned.map(|p| {
        json!({
            "index": p.index, "subject": p.subject, "object_id": p.object_id,
            "object": protocol.catalogue.objects.get(p.object_id as usize).map(|o| o.name.as_str()),
            "preshape": p.preshape, "preshape_name": protocol.catalogue.preshape_name(p.preshape),
        })
    });
    json!({
        "number": record.number,
        "decision": record.decision.code(),
        "planned": planned,
        "reach_ns": record.reach_ns,
        "flags": record.flags.iter().map(|f| json!({ "code": f.code(), "text": f.to_string() })).collect::<Vec<_>>(),
        "next_planned": record.next_planned,
        "capture_ns": record.capture_ns,
    })
}

fn decision_schema() -> Vec<u8> {
    serde_json::to_vec(&json!({
        "title": DECISION_SCHEMA,
        "type": "object",
        "properties": {
            "number": { "type": "integer" },
            "decision": { "type": "string", "enum": Decision::ALL.map(|d| d.code()) },
            "planned": { "type": ["object", "null"] },
            "reach_ns": { "type": ["array", "null"], "items": { "type": "integer" } },
            "flags": { "type": "array" },
            "next_planned": { "type": "integer" },
            "capture_ns": { "type": "integer" },
        },
    }))
    .expect("a schema serialises")
}

/// What an earlier capture into the same file left: where to resume, and the run id its
/// segments share.
struct Earlier {
    resume: ResumePoint,
    run_id: String,
}

/// Reads the decisions of every segment of `first`, checking it was captured with `protocol_text`.
fn read_earlier(first: &Path, protocol_text: &str) -> anyhow::Result<Earlier> {
    let recording = recording_io::read_session(first, |topic| topic == DECISIONS_TOPIC)
        .with_context(|| format!("cannot read the earlier capture {} to resume it", first.display()))?;
    if let Some(damage) = &recording.damage {
        tracing::warn!(
            "resuming after a capture that broke off ({damage}); every trial decided before its last flush is kept"
        );
    }
    match recording.attachments.get("protocol.toml") {
        Some((_, text)) if text.as_slice() == protocol_text.as_bytes() => {}
        Some(_) => bail!(
            "{} was captured with another protocol: resume it with the protocol it started with, or capture into a new --out",
            first.display()
        ),
        None => bail!(
            "{} is not a capture of `mpf session` (it carries no protocol): capture into a new --out",
            first.display()
        ),
    }
    let mut resume = ResumePoint::default();
    let mut tally = Tally::default();
    for message in &recording.messages {
        let json = message.json().with_context(|| format!("{}: a decision is not JSON", first.display()))?;
        let decision = json["decision"]
            .as_str()
            .and_then(Decision::from_code)
            .with_context(|| format!("{}: decision {} names no known decision", first.display(), json["number"]))?;
        tally.count(decision);
        resume.decisions = json["number"].as_u64().unwrap_or(0) as u32;
        resume.next_planned = json["next_planned"].as_u64().unwrap_or(0) as u32;
    }
    resume.tally = tally;
    let run_id = recording.metadata.get("mpf.run").and_then(|m| m.get("run_id")).cloned().unwrap_or_default();
    Ok(Earlier { resume, run_id })
}

impl SessionRecorder {
    /// Opens the capture at `out`: a new recording, or, when `out` exists, the next segment of
    /// it (resumed where its decisions stopped).
    pub fn open(
        out: &Path,
        protocol_text: &str,
        planned: usize,
        frames_topic: &str,
        bodies: (&str, &str),
    ) -> anyhow::Result<(Self, ResumePoint)> {
        if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        }
        let (path, existing) = recording_io::next_segment(out);
        let (resume, run_id, previous) = if existing.is_empty() {
            (ResumePoint::default(), format!("session-{}", unix_ms()), None)
        } else {
            let earlier = read_earlier(out, protocol_text)?;
            if earlier.resume.next_planned as usize >= planned {
                bail!(
                    "{}: every one of the {planned} planned trials is already decided; nothing to resume (capture into a new --out)",
                    out.display()
                );
            }
            (earlier.resume, earlier.run_id, existing.last().cloned())
        };
        let mut writer = RecordingWriter::create(&path, WriterOptions::default())?;
        let mut run = BTreeMap::from([("run_id".to_string(), run_id)]);
        if let Some(previous) = &previous {
            run.insert("previous_segment".into(), previous.display().to_string());
        }
        writer.write_metadata("mpf.run", run)?;
        writer.attach("protocol.toml", "application/toml", protocol_text.as_bytes(), 0)?;
        writer.flush()?;
        let recorder = Self {
            writer: Some(writer),
            frames_topic: frames_topic.to_string(),
            hand_body: bodies.0.to_string(),
            object_body: bodies.1.to_string(),
            last_flush: Instant::now(),
            frames_written: 0,
            annotations_written: 0,
            earlier_segments: existing,
        };
        Ok((recorder, resume))
    }

    pub fn path(&self) -> Option<&Path> {
        self.writer.as_ref().map(|w| w.path())
    }

    fn writer(&mut self) -> &mut RecordingWriter {
        self.writer.as_mut().expect("the recorder is open until finish")
    }

    /// Frames as they are (no trial of theirs accepted).
    pub fn frames(&mut self, frames: &[MocapFrame]) -> anyhow::Result<()> {
        for frame in frames {
            let topic = self.frames_topic.clone();
            self.writer().write_frame(&topic, frame, frame.trace.capture_ns)?;
            self.frames_written += 1;
        }
        if !frames.is_empty() && self.last_flush.elapsed() >= FLUSH_EVERY {
            self.writer().flush()?;
            self.last_flush = Instant::now();
        }
        Ok(())
    }

    /// A decision: the accepted trial's annotation (from its frames), its frames, the record;
    /// then a flush, so the trial survives a crash from here on.
    pub fn decided(
        &mut self,
        decided: &capture_protocol::Decided<MocapFrame>,
        protocol: &Protocol,
    ) -> anyhow::Result<()> {
        if let Some((planned, f)) = decided.accepted {
            let annotation = self.annotation(&planned, &decided.frames, f);
            self.writer().write_sample(
                "session.trials",
                TopicType::TrialAnnotation,
                &annotation.to_json(),
                annotation.rest_start_ns,
            )?;
            self.annotations_written += 1;
        }
        self.frames(&decided.frames)?;
        let record = decision_json(&decided.record, protocol);
        let schema = decision_schema();
        let number = u64::from(decided.record.number);
        let at = decided.record.capture_ns;
        self.writer().write_json(DECISIONS_TOPIC, DECISION_SCHEMA, &schema, &record, number, at, at)?;
        self.writer().flush()?;
        self.last_flush = Instant::now();
        Ok(())
    }

    fn annotation(
        &self,
        planned: &PlannedTrial,
        frames: &[MocapFrame],
        f: capture_protocol::Frames,
    ) -> bus_types::TrialAnnotation {
        let pose = |frame: &MocapFrame, name: &str| {
            frame.bodies().iter().find(|b| b.name.as_string() == name).map(|b| b.pose).unwrap_or(Pose::IDENTITY)
        };
        let at = |i: usize| frames[i].trace.capture_ns;
        let contact = &frames[f.contact];
        trial_annotation(
            planned,
            [at(f.rest_start), at(f.reach_start), at(f.contact), at(f.end)],
            pose(contact, &self.hand_body),
            pose(contact, &self.object_body),
        )
    }

    /// Closes the segment with the session's counts.
    pub fn finish(&mut self, tally: Tally, planned: usize, next_planned: usize) -> anyhow::Result<PathBuf> {
        let mut writer = self.writer.take().context("the session recording is already closed")?;
        writer.write_metadata(
            "mpf.session",
            BTreeMap::from([
                ("accepted".to_string(), tally.accepted.to_string()),
                ("flagged".to_string(), tally.flagged.to_string()),
                ("redone".to_string(), tally.redone.to_string()),
                ("skipped".to_string(), tally.skipped.to_string()),
                ("planned".to_string(), planned.to_string()),
                ("next_planned".to_string(), next_planned.to_string()),
                ("generator".to_string(), concat!("mpf session ", env!("CARGO_PKG_VERSION")).to_string()),
            ]),
        )?;
        let path = writer.path().to_path_buf();
        writer.finish()?;
        Ok(path)
    }
}

/// Milliseconds since the Unix epoch: a fresh session's run id.
fn unix_ms() -> u128 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_millis()).unwrap_or(0)
}
