//! `mpf import`: takes a lab already has, as the MCAP a live capture gives.

use anyhow::{bail, Context};
use recording_io::motive_csv::{MotiveCsv, UpAxis};
use recording_io::{RecordingWriter, WriterOptions};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;

/// Import a take into the MCAP a live capture gives: mocap frames on `/rig/mocap`, Foxglove
/// views, and an `mpf.import` record saying what was converted.
///
/// `motive-csv`: OptiTrack Motive's CSV export of rigid bodies (header on, Rotation Type =
/// Quaternion), every body named as in Motive. Lengths become metres; Motive's Y-up world
/// becomes mpf's Z-up one, (x, y, z) -> (x, -z, y), each body keeping its own axes.
///
/// `c3d`: a C3D marker file and a marker set (`--markers`: `[body.<name>] markers = [...]`,
/// optionally `local_mm` positions) saying which markers form each body; each body's pose is
/// solved from its markers per frame (Kabsch), its RMS residual kept as its mean error; a body
/// with fewer than 3 markers seen (or a residual over `max_residual_mm`, default 5) is
/// untracked in that frame, and the counts are printed. Z-up, POINT:UNITS into metres.
///
///   mpf import motive-csv take.csv --out take.mcap
///   mpf import c3d take.c3d --markers markers.toml --out take.mcap
///   mpf annotate take.mcap --protocol pilot.toml --out take.annotated.mcap
#[derive(Debug, clap::Args)]
#[command(verbatim_doc_comment)]
pub struct ImportArgs {
    /// The format: `motive-csv` or `c3d`.
    #[arg(value_parser = ["motive-csv", "c3d"])]
    pub format: String,
    /// The take to import.
    pub input: PathBuf,
    /// The MCAP recording to write.
    #[arg(long, short)]
    pub out: PathBuf,
    /// The export's up axis (Motive's default is y; z for a Z-up export).
    #[arg(long, default_value = "y", value_parser = ["y", "z"])]
    pub up: String,
    /// The frame rate the session should have (Hz): a take of another rate is refused.
    #[arg(long)]
    pub rate: Option<f64>,
    /// Leave out the Foxglove views.
    #[arg(long)]
    pub no_views: bool,
    /// The marker set of a C3D take (TOML): which markers form each rigid body.
    #[arg(long)]
    pub markers: Option<PathBuf>,
}

/// Capture times from a fixed epoch: a take carries times from its own start only.
const BASE_NS: u64 = 1_700_000_000_000_000_000;

fn import_c3d(args: &ImportArgs) -> anyhow::Result<ExitCode> {
    let Some(markers) = &args.markers else {
        bail!("a C3D take needs --markers FILE: which markers form each rigid body (`[body.hand] markers = [...]`)");
    };
    let text = std::fs::read_to_string(markers).with_context(|| format!("cannot read {}", markers.display()))?;
    let set: recording_io::c3d::MarkerSet =
        toml::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {e}", markers.display()))?;
    let started = std::time::Instant::now();
    // Frames are solved and written one at a time: memory holds the file's markers, not its poses.
    let mut take = recording_io::c3d::C3dTake::open(&args.input, &set, BASE_NS)?;
    let rate_hz = take.report.rate_hz;
    if let Some(rate) = args.rate {
        if (rate_hz - rate).abs() > 1e-3 * rate {
            bail!("{}: recorded at {rate_hz} Hz, but the session should be {rate} Hz", args.input.display());
        }
    }
    let partial = args.out.with_extension("mcap.partial");
    let mut writer =
        RecordingWriter::create(&partial, WriterOptions { foxglove_views: !args.no_views, ..Default::default() })?;
    let mut frames = 0usize;
    while let Some(frame) = take.next_frame() {
        writer.write_frame("rig.mocap", &frame, frame.trace.capture_ns)?;
        frames += 1;
    }
    let report = take.report;
    let untracked: Vec<String> = report.untracked.iter().map(|(b, n)| format!("{b}: {n}")).collect();
    writer.write_metadata(
        "mpf.import",
        BTreeMap::from([
            ("source".to_string(), args.input.display().to_string()),
            ("format".to_string(), "c3d".to_string()),
            ("marker_set".to_string(), markers.display().to_string()),
            ("units".to_string(), format!("{} -> metres", report.units)),
            ("axes".to_string(), "Z-up, unchanged".to_string()),
            ("rate_hz".to_string(), report.rate_hz.to_string()),
            ("untracked_frames".to_string(), untracked.join(", ")),
        ]),
    )?;
    writer.finish()?;
    std::fs::rename(&partial, &args.out).with_context(|| format!("cannot write {}", args.out.display()))?;
    let residuals: Vec<String> =
        report.worst_residual_m.iter().map(|(b, r)| format!("{b} {:.2} mm", r * 1000.0)).collect();
    println!(
        "{}: {} frames at {} Hz from {}, {:.0} frames/s; worst residual: {}; untracked frames (too few markers or too large a residual): {}",
        args.out.display(),
        frames,
        report.rate_hz,
        args.input.display(),
        frames as f64 / started.elapsed().as_secs_f64().max(1e-9),
        residuals.join(", "),
        if untracked.is_empty() { "none".to_string() } else { untracked.join(", ") }
    );
    Ok(ExitCode::SUCCESS)
}

pub fn execute(args: ImportArgs) -> anyhow::Result<ExitCode> {
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    if args.format == "c3d" {
        return import_c3d(&args);
    }
    let name = args.input.display().to_string();
    let file = std::fs::File::open(&args.input).with_context(|| format!("cannot read {name}"))?;
    let up = if args.up == "z" { UpAxis::Z } else { UpAxis::Y };
    let mut csv = MotiveCsv::new(&name, std::io::BufReader::with_capacity(1 << 20, file), up, BASE_NS)?;
    if let Some(rate) = args.rate {
        if (csv.header.export_rate_hz - rate).abs() > 1e-6 * rate {
            bail!(
                "{name}: exported at {} Hz, but the session should be {rate} Hz; export the take at {rate} Hz (Export Frame Rate)",
                csv.header.export_rate_hz
            );
        }
    }
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let partial = args.out.with_extension("mcap.partial");
    let mut writer =
        RecordingWriter::create(&partial, WriterOptions { foxglove_views: !args.no_views, ..Default::default() })?;
    writer.write_metadata(
        "mpf.import",
        BTreeMap::from([
            ("source".to_string(), name.clone()),
            ("format".to_string(), "motive-csv".to_string()),
            ("units".to_string(), format!("{} -> metres", csv.header.units)),
            (
                "axes".to_string(),
                if up == UpAxis::Y {
                    "Y-up -> Z-up: (x, y, z) -> (x, -z, y), orientations r q"
                } else {
                    "Z-up, unchanged"
                }
                .to_string(),
            ),
            ("rate_hz".to_string(), csv.header.export_rate_hz.to_string()),
            ("bodies".to_string(), csv.header.bodies.join(",")),
        ]),
    )?;
    let progress = indicatif::ProgressBar::new_spinner().with_message(format!("importing {name}"));
    let started = std::time::Instant::now();
    let mut frames = 0u64;
    let result = (|| -> anyhow::Result<()> {
        while let Some(frame) = csv.next_frame()? {
            writer.write_frame("rig.mocap", &frame, frame.trace.capture_ns)?;
            frames += 1;
            if frames.is_multiple_of(10_000) {
                progress.set_message(format!("importing {name}: {frames} frames"));
                progress.tick();
            }
        }
        Ok(())
    })();
    progress.finish_and_clear();
    if let Err(e) = result {
        drop(writer);
        let _ = std::fs::remove_file(&partial);
        return Err(e);
    }
    writer.finish()?;
    std::fs::rename(&partial, &args.out).with_context(|| format!("cannot write {}", args.out.display()))?;
    let seconds = started.elapsed().as_secs_f64();
    println!(
        "{}: {frames} frames of {} ({}) at {} Hz from {name}, {:.0} frames/s",
        args.out.display(),
        csv.header.bodies.join(", "),
        csv.header.units,
        csv.header.export_rate_hz,
        frames as f64 / seconds.max(1e-9)
    );
    Ok(ExitCode::SUCCESS)
}
