//! `mpf annotate`: a recording's trials found from kinematics and labelled from its protocol.

use anyhow::{bail, Context};
use bus_types::TrialAnnotation;
use capture_protocol::{annotate, AnnotateOptions, Protocol};
use session_recording::{
    apply_fixes, check_existing, read_session_frames, write_annotated_copy, write_review, AnnotatedCopy,
};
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

/// A protocol file, with the lab catalogue it names (beside it): the text and the parsed plan.
pub(crate) fn load_protocol(path: &Path) -> anyhow::Result<(String, Protocol)> {
    Ok(Protocol::load(path)?)
}

pub fn execute(args: AnnotateArgs) -> anyhow::Result<ExitCode> {
    if args.out.canonicalize().ok().is_some() && args.out.canonicalize().ok() == args.input.canonicalize().ok() {
        bail!("--out {} is the input: annotate writes a copy and never modifies its input", args.out.display());
    }
    let (text, protocol) = load_protocol(&args.protocol)?;
    let copy = AnnotatedCopy { input: args.input.clone(), protocol: args.protocol.clone(), out: args.out.clone() };
    let loaded = read_session_frames(&args.input, &args.hand_body, &args.object_body)?;
    check_existing(&loaded, &protocol, &copy)?;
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
    let report = write_review(&copy, args.report.as_deref(), &loaded, &annotated, &protocol)?;
    let written = write_annotated_copy(&copy, loaded.views, &annotations, &text)?;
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
