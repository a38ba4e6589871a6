//! `mpf annotate`: a recording's trials found from kinematics and labelled from its protocol.

use anyhow::{bail, Context};
use bus_types::{BusJson, MocapFrame, TopicType, TrialAnnotation};
use capture_protocol::{annotate, AnnotateOptions, Annotated, BodyTrack, Protocol};
use evaluation::plot::{line_chart, Series};
use recording_io::{RecordingWriter, WriterOptions};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Find and label the trials of a recording made without the capture console.
///
/// For a recording made without the console (a Motive take,
/// a logger's file, `mpf synth --no-annotations`), writes a copy with a trial annotation for
/// every labelled reach, which `mpf train` and `mpf eval` read.
///
/// Reaches are found from the hand's speed (the kinematic segmenter's rules: rest under
/// 0.03 m/s, a movement over 0.15 m/s for 0.15 s, contact at the first speed minimum under 5 %
/// of the peak, ending near the object and closer to it than it started) and labelled with the
/// protocol's trials in order. A count mismatch, a reach too short or too long, a wrist that
/// ends farther from the object than its size allows, tracking lost at contact, and a hand
/// that already moved before the reach's start (the reach missed, a later movement taken) are
/// flagged in a review report (Markdown, plus an SVG of the speed profile of each flagged
/// trial); a skipped trial or an extra reach is placed where the pauses between reaches say it
/// was, even when the counts match (labels realigned, or flagged as possibly one off).
/// `--fix` applies a person's corrections. IN is never modified.
///
/// Examples:
///   mpf synth --out raw.mcap --trials 40 --no-annotations --protocol-out raw.protocol.toml
///   mpf annotate raw.mcap --protocol raw.protocol.toml --out annotated.mcap
///   mpf annotate raw.mcap --protocol raw.protocol.toml --out annotated.mcap --fix fixes.toml
#[derive(Debug, clap::Args)]
#[command(verbatim_doc_comment)]
pub struct AnnotateArgs {
    /// The recording (mocap frames of the hand and the object).
    pub input: PathBuf,
    /// The capture protocol the session followed.
    #[arg(long)]
    pub protocol: PathBuf,
    /// The annotated copy to write.
    #[arg(long, short)]
    pub out: PathBuf,
    /// Corrections after review: `[[fix]]` tables with `trial` (the number in the report) and
    /// `drop = true`, `accept = true` (keep it despite its flags) or `label = <planned trial>`.
    #[arg(long)]
    pub fix: Option<PathBuf>,
    /// The rigid body of the hand.
    #[arg(long, default_value = "hand")]
    pub hand_body: String,
    /// The rigid body of the object.
    #[arg(long, default_value = "object")]
    pub object_body: String,
    /// The review report (default: `<out stem>.review.md` beside OUT, SVGs in `<out stem>.review/`).
    #[arg(long)]
    pub report: Option<PathBuf>,
}

/// The frames of a recording, with the poses annotations need.
struct Loaded {
    bodies: BodyTrack,
    /// Annotations the file already carries (compared with the protocol).
    existing: Vec<TrialAnnotation>,
    frames_topic: String,
    /// The input carries Foxglove views (`/tf`): the copy gets them too.
    views: bool,
}

fn load(path: &Path, hand_body: &str, object_body: &str) -> anyhow::Result<Loaded> {
    let frame_schema = TopicType::MocapFrame.type_name();
    let mut loaded =
        Loaded { bodies: BodyTrack::default(), existing: Vec::new(), frames_topic: String::new(), views: false };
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

fn apply_fixes(annotated: &mut Annotated, protocol: &Protocol, path: &Path) -> anyhow::Result<usize> {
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

/// A protocol file, with the lab catalogue it names (beside it): the text and the parsed plan.
pub(crate) fn load_protocol(path: &Path) -> anyhow::Result<(String, Protocol)> {
    Ok(Protocol::load(path)?)
}

/// The annotated copy: every mpf-schema message of IN, with each annotation just before the
/// first frame of its trial (readers take frames for the trials announced before them).
fn write_copy(
    args: &AnnotateArgs,
    views: bool,
    annotations: &[TrialAnnotation],
    protocol_text: &str,
) -> anyhow::Result<u64> {
    let options = WriterOptions { foxglove_views: views, ..Default::default() };
    let partial = args.out.with_extension("mcap.partial");
    let mut writer = RecordingWriter::create(&partial, options)?;
    let mut next = 0;
    let mut written = 0u64;
    let mut failure = None;
    recording_io::stream_session(&args.input, |m| {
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
            ("input".to_string(), args.input.display().to_string()),
            ("protocol".to_string(), args.protocol.display().to_string()),
            ("annotations".to_string(), annotations.len().to_string()),
            ("generator".to_string(), concat!("mpf annotate ", env!("CARGO_PKG_VERSION")).to_string()),
        ]),
    )?;
    writer.finish()?;
    // Complete, then in place: an interrupted run leaves no half-written OUT.
    std::fs::rename(&partial, &args.out).with_context(|| format!("cannot write {}", args.out.display()))?;
    Ok(written)
}

/// The review report: the summary, every flagged trial, an SVG of each one's speed profile.
fn write_report(
    args: &AnnotateArgs,
    loaded: &Loaded,
    annotated: &Annotated,
    protocol: &Protocol,
) -> anyhow::Result<PathBuf> {
    let stem = args.out.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let report = args.report.clone().unwrap_or_else(|| args.out.with_file_name(format!("{stem}.review.md")));
    let svg_dir = report.with_extension("");
    let labelled = annotated.labelled().count();
    let mut md = format!(
        "# Review of {} (protocol {})\n\n{} reaches labelled of {} planned trials; {} trials flagged.\n",
        args.input.display(),
        args.protocol.display(),
        labelled,
        protocol.trials.len(),
        annotated.flagged()
    );
    for flag in &annotated.flags {
        md.push_str(&format!("\n**Session:** {flag}.\n"));
    }
    if annotated.flagged() > 0 {
        md.push_str("\nCorrect with `--fix FILE`: `[[fix]]` tables with `trial = <number below>` and `drop = true`, `accept = true` or `label = <planned trial>`.\n\n| trial | planned | subject | object | pre-shape | reach start s | contact s | flags | plot |\n|---|---|---|---|---|---|---|---|---|\n");
        std::fs::create_dir_all(&svg_dir).with_context(|| format!("cannot create {}", svg_dir.display()))?;
    }
    let t0 = loaded.bodies.track.capture_ns[0];
    let seconds = |frame: usize| (loaded.bodies.track.capture_ns[frame] - t0) as f64 / 1e9;
    let speeds = motion_field::segment::speeds(
        &motion_field::segment::bridge_dropouts(&loaded.bodies.track.hand, &loaded.bodies.track.hand_valid),
        annotated.rate_hz.max(1.0),
        AnnotateOptions::default().segmenter.smoothing_s,
    );
    for (number, trial) in annotated.trials.iter().enumerate().filter(|(_, t)| !t.flags.is_empty()) {
        let label = trial.planned.map(|p| {
            (
                p.index.to_string(),
                p.subject.to_string(),
                protocol.catalogue.objects[p.object_id as usize].name.clone(),
                protocol.catalogue.preshape_name(p.preshape).to_string(),
            )
        });
        let (planned, subject, object, preshape) =
            label.unwrap_or_else(|| ("-".into(), "-".into(), "-".into(), "-".into()));
        let flags: Vec<String> = trial.flags.iter().map(|f| f.to_string()).collect();
        let (start, contact, plot) = match trial.frames {
            Some(f) => {
                let svg = svg_dir.join(format!("trial-{number}.svg"));
                let title = format!("trial {number}: {}", flags.join("; "));
                let chart = speed_chart(&title, &f, &speeds, annotated.rate_hz, &seconds);
                std::fs::write(&svg, chart).with_context(|| format!("cannot write {}", svg.display()))?;
                let link =
                    format!("[svg]({}/trial-{number}.svg)", svg_dir.file_name().unwrap_or_default().to_string_lossy());
                (format!("{:.2}", seconds(f.reach_start)), format!("{:.2}", seconds(f.contact)), link)
            }
            None => ("-".into(), "-".into(), "-".into()),
        };
        md.push_str(&format!(
            "| {number} | {planned} | {subject} | {object} | {preshape} | {start} | {contact} | {} | {plot} |\n",
            flags.join("; ")
        ));
    }
    std::fs::write(&report, md).with_context(|| format!("cannot write {}", report.display()))?;
    Ok(report)
}

/// A trial's hand speed from half a second before its rest to half a second after its end,
/// with its reach start and contact marked.
fn speed_chart(
    title: &str,
    f: &capture_protocol::Frames,
    speeds: &[f64],
    rate_hz: f64,
    seconds: &dyn Fn(usize) -> f64,
) -> String {
    let lo = f.rest_start.saturating_sub((rate_hz * 0.5) as usize);
    let hi = (f.end + (rate_hz * 0.5) as usize).min(speeds.len() - 1);
    let peak = speeds[lo..=hi].iter().cloned().fold(0.1, f64::max);
    let marker = |label: &str, frame: usize| Series {
        label: format!("{label} ({:.2} s)", seconds(frame)),
        points: vec![(seconds(frame), 0.0), (seconds(frame), peak)],
    };
    let series = [
        Series { label: "hand speed".into(), points: (lo..=hi).map(|k| (seconds(k), speeds[k])).collect() },
        marker("reach start", f.reach_start),
        marker("contact", f.contact),
    ];
    line_chart(title, "session time (s)", "hand speed (m/s)", &series, (0.0, peak * 1.05), false)
}

/// A file that already carries annotations must agree with the protocol, label for label.
fn check_existing(loaded: &Loaded, protocol: &Protocol, args: &AnnotateArgs) -> anyhow::Result<()> {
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
            args.input.display(),
            loaded.existing.len(),
            args.protocol.display(),
            protocol.trials.len()
        );
    }
    Ok(())
}

pub fn execute(args: AnnotateArgs) -> anyhow::Result<ExitCode> {
    if args.out.canonicalize().ok().is_some() && args.out.canonicalize().ok() == args.input.canonicalize().ok() {
        bail!("--out {} is the input: annotate writes a copy and never modifies its input", args.out.display());
    }
    let (text, protocol) = load_protocol(&args.protocol)?;
    let loaded = load(&args.input, &args.hand_body, &args.object_body)?;
    check_existing(&loaded, &protocol, &args)?;
    let mut annotated = annotate(&loaded.bodies.track, &protocol, &AnnotateOptions::default());
    if let Some(fix) = &args.fix {
        let n = apply_fixes(&mut annotated, &protocol, fix)?;
        println!("{}: {n} corrections applied", fix.display());
    }
    let annotations: Vec<TrialAnnotation> =
        annotated.labelled().map(|(planned, frames, _)| loaded.bodies.annotation(planned, frames)).collect();
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let report = write_report(&args, &loaded, &annotated, &protocol)?;
    let written = write_copy(&args, loaded.views, &annotations, &text)?;
    println!(
        "{}: {} of {} planned trials annotated ({} frames at {:.0} Hz, {written} messages); {} flagged{}; review: {}",
        args.out.display(),
        annotations.len(),
        protocol.trials.len(),
        loaded.bodies.track.capture_ns.len(),
        annotated.rate_hz,
        annotated.flagged(),
        annotated.flags.iter().map(|f| format!(", {f}")).collect::<String>(),
        report.display()
    );
    Ok(ExitCode::SUCCESS)
}
