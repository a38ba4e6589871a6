//! `mpf inspect`: what a take or a recording holds, before anything is imported or trained.

use anyhow::Context;
use bus_types::{MocapFrame, TopicType};
use evaluation::plot::{line_chart, Series};
use mocap_import::{BodySample, InspectOptions, Inspector, RawFrame, TakeFormat, TakeHeader, TakeReport, UpAxis};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Look at a take or a recording before it is imported or trained on.
///
/// A take (Motive CSV, C3D, QTM TSV) or an mpf recording (MCAP): bodies and markers with their tracked share and gaps, the rate and its
/// jitter, the duration, the units, the extent and the up axis as the data suggest it, the
/// groups of markers that move rigidly together, each body's speed over time as an SVG, and
/// the `mpf import` / `mpf annotate` commands to run next.
///
///   mpf inspect take.c3d
///   mpf inspect take.c3d --propose-markers take.markers.toml
///   mpf inspect session.mcap --svg session.speed.svg
#[derive(Debug, clap::Args)]
#[command(verbatim_doc_comment)]
pub struct InspectArgs {
    /// The take or recording.
    pub input: PathBuf,
    /// The take's format, when its content should not decide.
    #[arg(long, value_parser = ["motive-csv", "c3d", "qtm-tsv"])]
    pub format: Option<String>,
    /// The export's up axis (default: the format's usual one).
    #[arg(long, value_parser = ["y", "z"])]
    pub up: Option<String>,
    /// Write a marker set (TOML) with one body per group of markers that move rigidly together.
    #[arg(long)]
    pub propose_markers: Option<PathBuf>,
    /// Where to write the speed chart (default: `<take>.speed.svg` in the current directory).
    #[arg(long)]
    pub svg: Option<PathBuf>,
    /// Two markers are rigid together when their distance varies by less than this (mm, std).
    #[arg(long, default_value_t = 2.0)]
    pub rigid_tolerance_mm: f64,
}

const MCAP_MAGIC: &[u8] = b"\x89MCAP0\r\n";

fn is_recording(path: &Path) -> anyhow::Result<bool> {
    use std::io::Read;
    let mut head = [0u8; 8];
    let n = std::fs::File::open(path)
        .and_then(|mut f| f.read(&mut head))
        .with_context(|| format!("cannot read {}", path.display()))?;
    Ok(n == 8 && head == MCAP_MAGIC)
}

pub fn execute(args: InspectArgs) -> anyhow::Result<ExitCode> {
    let options = InspectOptions { rigid_tolerance_m: args.rigid_tolerance_mm * 1e-3, ..Default::default() };
    let recording = is_recording(&args.input)?;
    let report = if recording {
        inspect_recording(&args.input, &options)?
    } else {
        let format = super::import::format_of(args.format.as_deref());
        let mut take = mocap_import::open_take(&args.input, format, super::import::up_of(args.up.as_deref()))?;
        let progress = indicatif::ProgressBar::new_spinner().with_message(format!("reading {}", args.input.display()));
        progress.enable_steady_tick(std::time::Duration::from_millis(200));
        let report = mocap_import::inspect(take.as_mut(), &options);
        progress.finish_and_clear();
        report?
    };
    print!("{}", describe(&args.input, &report, recording));
    let stem = args.input.file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| "take".into());
    let svg = args.svg.clone().unwrap_or_else(|| PathBuf::from(format!("{stem}.speed.svg")));
    std::fs::write(&svg, speed_chart(&args.input, &report))
        .with_context(|| format!("cannot write {}", svg.display()))?;
    println!("speed over time: {}", svg.display());
    if let Some(out) = &args.propose_markers {
        let set = report.proposed_marker_set();
        if set.body.is_empty() {
            println!("no group of 3 or more markers moves rigidly together: no marker set proposed");
        } else {
            std::fs::write(out, set.to_toml()).with_context(|| format!("cannot write {}", out.display()))?;
            println!("marker set ({} bodies) written to {}", set.body.len(), out.display());
        }
    }
    println!("{}", next_commands(&args, &report, recording, &stem));
    Ok(ExitCode::SUCCESS)
}

/// A recording's mocap frames (the first topic that carries them) through the inspector.
fn inspect_recording(path: &Path, options: &InspectOptions) -> anyhow::Result<TakeReport> {
    let header = TakeHeader {
        format: TakeFormat::MotiveCsv,
        rate_hz: 0.0,
        units: "m".into(),
        bodies: vec![],
        body_ids: vec![],
        markers: vec![],
        claimed_frames: None,
        up: UpAxis::Z,
    };
    let mut inspector = Inspector::new(header, options);
    let schema = TopicType::MocapFrame.type_name();
    let mut topic: Option<String> = None;
    let mut slots: BTreeMap<String, usize> = BTreeMap::new();
    let mut failure = None;
    let mut raw = RawFrame::default();
    let mut first_ns = None;
    let damage = recording_io::stream_session(path, |message| {
        let is_frames = recording_io::topic_type_of(&message) == Some(TopicType::MocapFrame);
        if failure.is_some() || !is_frames || topic.as_deref().is_some_and(|t| t != message.topic) {
            return;
        }
        topic.get_or_insert_with(|| message.topic.to_string());
        let frame = match recording_io::decode_as::<MocapFrame>(message.message_encoding, message.data) {
            Ok(frame) => frame,
            Err(e) => {
                failure =
                    Some(anyhow::anyhow!("{}: a mocap frame on {} is not valid: {e}", path.display(), message.topic));
                return;
            }
        };
        let t0 = *first_ns.get_or_insert(frame.trace.capture_ns);
        raw.time_s = frame.trace.capture_ns.saturating_sub(t0) as f64 * 1e-9;
        raw.frame_number = frame.frame_number;
        for body in frame.bodies() {
            let name = body.name.as_string();
            if !slots.contains_key(&name) {
                slots.insert(name.clone(), inspector.add_body(&name));
            }
        }
        raw.bodies = vec![None; slots.len()];
        for body in frame.bodies() {
            if body.is_valid() {
                raw.bodies[slots[&body.name.as_string()]] =
                    Some(BodySample { pose: body.pose, mean_error_m: body.mean_error_m });
            }
        }
        inspector.see(&raw);
    })
    .with_context(|| format!("cannot read {}", path.display()))?;
    if let Some(e) = failure {
        return Err(e);
    }
    let mut notes = Vec::new();
    match &topic {
        Some(t) => notes.push(format!("mocap frames from {t}")),
        None => anyhow::bail!("{} holds no mocap frames (schema {schema})", path.display()),
    }
    if let (_, Some(damage)) = damage {
        notes.push(format!("the recording is damaged: {damage}; `mpf recover` rewrites it"));
    }
    Ok(inspector.finish(notes))
}

fn describe(path: &Path, report: &TakeReport, recording: bool) -> String {
    let h = &report.header;
    let mut out = String::new();
    let kind = if recording { "mpf recording".to_string() } else { h.format.name().to_string() };
    let times = if recording || h.format != TakeFormat::C3d { "" } else { "; times from the header's rate" };
    out.push_str(&format!(
        "{}: {kind}, {} frames over {:.2} s at {:.3} Hz (median interval {:.3} ms, jitter {:.3} ms, {} irregular intervals{times})\n",
        path.display(),
        report.frames,
        report.duration_s,
        h.rate_hz,
        report.median_interval_s * 1e3,
        report.jitter_s * 1e3,
        report.irregular_intervals
    ));
    if let Some(claimed) = h.claimed_frames {
        out.push_str(&format!("the header claims {claimed} frames\n"));
    }
    out.push_str(&format!("units: {} (read into metres); axes: {}\n", h.units, h.up.describe()));
    let axis = ["x", "y", "z"];
    let extent: Vec<String> = (0..3)
        .filter(|&a| report.extent[a].0.is_finite())
        .map(|a| format!("{} {:.3}..{:.3}", axis[a], report.extent[a].0, report.extent[a].1))
        .collect();
    out.push_str(&format!("extent (m, as imported): {}\n", extent.join(", ")));
    out.push_str(&match report.suggested_up {
        Some(2) => "up: the data look Z-up as imported (every position above the floor, least spread in z)\n".to_string(),
        Some(a) => format!(
            "up: the data suggest {} (always above 0, least spread), not z as imported: if the lab's world is so, import with --up {}\n",
            axis[a],
            if h.up == UpAxis::Y { "z" } else { "y" }
        ),
        None => "up: the data do not say (no axis stays above a floor)\n".to_string(),
    });
    out.push_str(&tracks_table("bodies", &report.bodies, report));
    out.push_str(&tracks_table("markers", &report.markers, report));
    if !report.markers.is_empty() {
        out.push_str(&format!("rigid groups of markers ({}):\n", report.rigid_groups.len()));
        for (k, group) in report.rigid_groups.iter().enumerate() {
            let names: Vec<&str> = group.iter().map(|&i| h.markers[i].as_str()).collect();
            out.push_str(&format!("  {}: {}\n", k + 1, names.join(", ")));
        }
    }
    for note in &report.notes {
        out.push_str(&format!("note: {note}\n"));
    }
    out
}

/// Tracked share and gaps per track; a long list shows its least tracked 15.
fn tracks_table(what: &str, tracks: &[mocap_import::inspect::Track], report: &TakeReport) -> String {
    if tracks.is_empty() {
        return format!("{what}: none\n");
    }
    let mut out = format!(
        "{what} ({}):\n  {:<28} {:>8} {:>6} {:>14}\n",
        tracks.len(),
        "name",
        "tracked",
        "gaps",
        "longest gap s"
    );
    let mut order: Vec<&mocap_import::inspect::Track> = tracks.iter().collect();
    let shown = if tracks.len() > 30 {
        order.sort_by_key(|t| t.tracked);
        15
    } else {
        tracks.len()
    };
    for t in &order[..shown] {
        out.push_str(&format!(
            "  {:<28} {:>7.1}% {:>6} {:>14.3}\n",
            t.name,
            100.0 * t.share(report.frames),
            t.gaps,
            t.longest_gap_frames as f64 / report.header.rate_hz.max(1e-9)
        ));
    }
    if shown < tracks.len() {
        let least = order[shown].share(report.frames);
        out.push_str(&format!(
            "  ... {} more, each tracked in at least {:.1}% of frames\n",
            tracks.len() - shown,
            100.0 * least
        ));
    }
    out
}

/// Each body's speed (and each rigid group's first marker's) over the take.
fn speed_chart(path: &Path, report: &TakeReport) -> String {
    let mut series: Vec<Series> =
        report.speeds.iter().map(|s| Series { label: s.name.clone(), points: s.points.clone() }).collect();
    for (k, group) in report.rigid_groups.iter().enumerate() {
        let s = &report.marker_speeds[group[0]];
        series.push(Series { label: format!("group {} ({})", k + 1, s.name), points: s.points.clone() });
    }
    series.truncate(8);
    let peak = series.iter().flat_map(|s| s.points.iter().map(|p| p.1)).fold(0.1, f64::max);
    let title = format!("speed over time: {}", path.file_name().unwrap_or_default().to_string_lossy());
    line_chart(&title, "time from the first frame (s)", "speed (m/s)", &series, (0.0, peak * 1.05), false)
}

fn next_commands(args: &InspectArgs, report: &TakeReport, recording: bool, stem: &str) -> String {
    let input = args.input.display();
    let mut bodies: Vec<String> = report.header.bodies.clone();
    if bodies.is_empty() {
        bodies = report.proposed_marker_set().body.into_keys().collect();
    }
    let mut out = String::from("next:\n");
    let format = args.format.as_ref().map(|f| format!(" --format {f}")).unwrap_or_default();
    let markers = args.propose_markers.clone().unwrap_or_else(|| PathBuf::from(format!("{stem}.markers.toml")));
    let mcap = format!("{stem}.mcap");
    let (hand, object) = match bodies.as_slice() {
        [a, b, ..] => (a.clone(), b.clone()),
        _ => ("HAND".to_string(), "OBJECT".to_string()),
    };
    if !recording {
        if report.header.bodies.is_empty() {
            if args.propose_markers.is_none() {
                out.push_str(&format!("  mpf inspect {input}{format} --propose-markers {}\n", markers.display()));
            }
            out.push_str(&format!("  mpf import {input}{format} --markers {} --out {mcap}\n", markers.display()));
        } else {
            out.push_str(&format!("  mpf import {input}{format} --out {mcap}\n"));
        }
    }
    let recording_name = if recording { input.to_string() } else { mcap };
    out.push_str(&format!(
        "  mpf annotate {recording_name} --protocol PROTOCOL.toml --out {stem}.annotated.mcap --hand-body {hand} --object-body {object}"
    ));
    out
}
