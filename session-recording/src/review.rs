//! The review report of an annotation: the summary, every flagged trial, and an SVG of each
//! one's hand speed, for a person to correct with `--fix`.

use crate::annotated::{AnnotatedCopy, SessionFrames};
use anyhow::Context;
use capture_protocol::{AnnotateOptions, Annotated, Protocol};
use evaluation::plot::{line_chart, Series};
use std::path::{Path, PathBuf};

/// The review report: the summary, every flagged trial, an SVG of each one's speed profile.
/// Written to `report`, or beside the copy as `<out stem>.review.md`; returns its path.
pub fn write_review(
    copy: &AnnotatedCopy,
    report: Option<&Path>,
    loaded: &SessionFrames,
    annotated: &Annotated,
    protocol: &Protocol,
) -> anyhow::Result<PathBuf> {
    let stem = copy.out.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let report = report.map(Path::to_path_buf).unwrap_or_else(|| copy.out.with_file_name(format!("{stem}.review.md")));
    let svg_dir = report.with_extension("");
    let labelled = annotated.labelled().count();
    let mut md = format!(
        "# Review of {} (protocol {})\n\n{} reaches labelled of {} planned trials; {} trials flagged.\n",
        copy.input.display(),
        copy.protocol.display(),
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
