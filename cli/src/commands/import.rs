//! `mpf import`: takes a lab already has, as the MCAP a live capture gives.

use anyhow::{bail, Context};
use mocap_import::{BodyChoice, Import, MarkerSet, TakeFormat, UpAxis};
use recording_io::{BackgroundFrameWriter, RecordingWriter, WriterOptions};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;

/// Import a lab's take (Motive CSV, C3D, QTM TSV) as the recording a live capture gives.
///
/// Writes mocap frames on `/rig/mocap`, Foxglove views, and an `mpf.import` record saying what
/// was converted.
///
/// The format is found from the file's content (`--format` to name it):
///   motive-csv  OptiTrack Motive's CSV export (1.1x to 3.x): rigid bodies, bones and markers,
///               quaternion or XYZ Euler rotations, any length unit; Y-up becomes Z-up.
///   c3d         C3D from Vicon, Qualisys, Motive or Optotrak: markers (integer or float,
///               analog channels skipped), POINT:UNITS into metres, Z-up.
///   qtm-tsv     Qualisys QTM's TSV export: 3D markers, or 6DOF bodies; mm, Z-up.
///
/// Markers become rigid bodies through a marker set (`--markers`): `[body.<name>] markers =
/// [...]`, names or globs (`"*:RWRA"`), optionally `local_mm` positions. Each body's pose is
/// solved from its markers per frame (Kabsch), its RMS residual kept as its mean error; with
/// fewer than 3 markers seen (or a residual over `max_residual_mm`, default 5) it is untracked
/// in that frame, and the counts are printed. `mpf inspect TAKE --propose-markers set.toml`
/// writes a marker set from the markers that move rigidly together.
///
///   mpf inspect take.c3d --propose-markers markers.toml
///   mpf import take.c3d --markers markers.toml --out take.mcap
///   mpf import take.csv --out take.mcap --rate 240
///   mpf annotate take.mcap --protocol pilot.toml --out take.annotated.mcap
#[derive(Debug, clap::Args)]
#[command(verbatim_doc_comment)]
pub struct ImportArgs {
    /// The take to import.
    pub input: PathBuf,
    /// The MCAP recording to write.
    #[arg(long, short)]
    pub out: PathBuf,
    /// The take's format, when its content should not decide.
    #[arg(long, value_parser = ["motive-csv", "c3d", "qtm-tsv"])]
    pub format: Option<String>,
    /// The export's up axis (default: the format's usual one, y for Motive, z otherwise).
    #[arg(long, value_parser = ["y", "z"])]
    pub up: Option<String>,
    /// The frame rate the session should have (Hz): a take of another rate is refused.
    #[arg(long)]
    pub rate: Option<f64>,
    /// Leave out the Foxglove views.
    #[arg(long)]
    pub no_views: bool,
    /// How the sample channels are encoded: protobuf (default; Foxglove and Python's
    /// mcap-protobuf-support decode it) or json.
    #[arg(long, default_value = "protobuf", value_parser = |s: &str| s.parse::<recording_io::SampleEncoding>())]
    pub encoding: recording_io::SampleEncoding,
    /// A marker set (TOML): which markers form each rigid body.
    #[arg(long)]
    pub markers: Option<PathBuf>,
    /// Keep only the file's bodies whose names match these globs (comma-separated); `none`
    /// keeps only the marker set's bodies.
    #[arg(long, value_delimiter = ',')]
    pub bodies: Vec<String>,
}

/// Capture times from a fixed epoch: a take carries times from its own start only.
const BASE_NS: u64 = 1_700_000_000_000_000_000;

pub fn format_of(name: Option<&str>) -> Option<TakeFormat> {
    name.and_then(TakeFormat::from_name)
}

pub fn up_of(name: Option<&str>) -> Option<UpAxis> {
    match name {
        Some("y") => Some(UpAxis::Y),
        Some("z") => Some(UpAxis::Z),
        _ => None,
    }
}

fn body_choice(globs: &[String]) -> BodyChoice {
    match globs {
        [] => BodyChoice::All,
        [none] if none == "none" => BodyChoice::None,
        globs => BodyChoice::Matching(globs.to_vec()),
    }
}

pub fn execute(args: ImportArgs) -> anyhow::Result<ExitCode> {
    let name = args.input.display().to_string();
    let set = args.markers.as_deref().map(MarkerSet::load).transpose()?;
    let mut take = Import::open(
        &args.input,
        format_of(args.format.as_deref()),
        up_of(args.up.as_deref()),
        set.as_ref(),
        &body_choice(&args.bodies),
        BASE_NS,
    )?;
    let header = take.header().clone();
    if let Some(rate) = args.rate.filter(|rate| (header.rate_hz - rate).abs() > 1e-6 * rate) {
        bail!(
            "{name}: exported at {} Hz, but the session should be {rate} Hz; export the take at {rate} Hz",
            header.rate_hz
        );
    }
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let partial = args.out.with_extension("mcap.partial");
    let writer = RecordingWriter::create(
        &partial,
        WriterOptions {
            foxglove_views: !args.no_views,
            compression_level: 1,
            sample_encoding: args.encoding,
            ..Default::default()
        },
    )?;
    let progress =
        indicatif::ProgressBar::new(header.claimed_frames.unwrap_or(0)).with_message(format!("importing {name}"));
    let started = std::time::Instant::now();
    // The take is parsed here while the recording is encoded and compressed on the other core.
    let mut background = BackgroundFrameWriter::spawn(writer, "rig.mocap");
    let written = (|| -> anyhow::Result<()> {
        while let Some(frame) = take.next_frame()? {
            let frame_number = frame.frame_number;
            background.write(frame)?;
            if frame_number.is_multiple_of(10_000) {
                progress.set_position(take.summary().frames);
            }
        }
        Ok(())
    })();
    progress.finish_and_clear();
    let finished = written.and_then(|()| Ok(background.finish()?));
    let mut writer = match finished {
        Ok(writer) => writer,
        Err(e) => {
            // Nothing partial is presented as complete: the half-written file goes.
            let _ = std::fs::remove_file(&partial);
            return Err(e);
        }
    };
    let summary = take.summary();
    let untracked: Vec<String> = summary.untracked.iter().map(|(b, n)| format!("{b}: {n}")).collect();
    let mut record = BTreeMap::from([
        ("source".to_string(), name.clone()),
        ("format".to_string(), header.format.name().to_string()),
        ("units".to_string(), format!("{} -> metres", header.units)),
        ("axes".to_string(), header.up.describe().to_string()),
        ("rate_hz".to_string(), header.rate_hz.to_string()),
        ("bodies".to_string(), take.body_names().join(",")),
        ("frames".to_string(), summary.frames.to_string()),
        ("untracked_frames".to_string(), untracked.join(", ")),
        ("notes".to_string(), summary.notes.join("; ")),
    ]);
    if let Some(markers) = &args.markers {
        record.insert("marker_set".to_string(), markers.display().to_string());
    }
    writer.write_metadata("mpf.import", record)?;
    writer.finish()?;
    std::fs::rename(&partial, &args.out).with_context(|| format!("cannot write {}", args.out.display()))?;
    print_summary(&args, &header, &summary, take.body_names(), started.elapsed().as_secs_f64());
    Ok(ExitCode::SUCCESS)
}

fn print_summary(
    args: &ImportArgs,
    header: &mocap_import::TakeHeader,
    summary: &mocap_import::ImportSummary,
    bodies: &[String],
    seconds: f64,
) {
    println!(
        "{}: {} frames of {} ({}) at {} Hz from {} ({}), {:.0} frames/s",
        args.out.display(),
        summary.frames,
        bodies.join(", "),
        header.units,
        header.rate_hz,
        args.input.display(),
        header.format.name(),
        summary.frames as f64 / seconds.max(1e-9)
    );
    if let Some(solved) = &summary.solved {
        let residuals: Vec<String> =
            solved.worst_residual_m.iter().map(|(b, r)| format!("{b} {:.2} mm", r * 1000.0)).collect();
        println!(
            "worst residual: {}",
            if residuals.is_empty() { "none tracked".to_string() } else { residuals.join(", ") }
        );
    }
    let untracked: Vec<String> = summary.untracked.iter().map(|(b, n)| format!("{b}: {n}")).collect();
    println!("untracked frames: {}", if untracked.is_empty() { "none".to_string() } else { untracked.join(", ") });
    for note in &summary.notes {
        println!("note: {note}");
    }
}
