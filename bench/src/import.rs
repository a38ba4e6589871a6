//! `mpf-bench import`: `mpf import motive-csv` on a synthetic session written in Motive's CSV
//! layout (Y-up, millimetres), or `mpf import c3d` on it as a C3D marker file (four markers per
//! body): frames per second and the importer's peak memory, for a tenth of the take and all of it.

use anyhow::{bail, Context};
use std::path::PathBuf;
use std::process::Command;

#[derive(Debug, clap::Args)]
pub struct ImportArgs {
    /// Trials of the synthetic session (about 590 frames each at 240 Hz).
    #[arg(long, default_value_t = 1000)]
    pub trials: usize,
    #[arg(long, default_value = "/tmp/mpf-bench/import")]
    pub work_dir: PathBuf,
    /// The take's format: `motive-csv` or `c3d`.
    #[arg(long, default_value = "motive-csv", value_parser = ["motive-csv", "c3d"])]
    pub format: String,
}

/// Marker offsets in each body's frame (m): four markers, as a rigid-body marker cluster.
const MARKERS: [[f64; 3]; 4] = [[0.03, 0.0, 0.0], [0.0, 0.04, 0.0], [0.0, 0.0, 0.05], [-0.02, -0.02, 0.01]];

/// The take as a C3D file with its marker set beside it.
fn write_c3d_take(frames: &[bus_types::MocapFrame], path: &std::path::Path) -> anyhow::Result<PathBuf> {
    use nalgebra::{Point3, Vector3};
    let labels: Vec<String> =
        ["hand", "object"].iter().flat_map(|b| (1..=4).map(move |i| format!("{b}_{i}"))).collect();
    let mut markers = Vec::with_capacity(frames.len());
    for frame in frames {
        let mut row = Vec::with_capacity(8);
        for body in &frame.bodies()[..2] {
            let pose = body.pose.to_isometry().map_err(|e| anyhow::anyhow!("{e}"))?;
            for local in MARKERS {
                row.push(body.is_valid().then(|| (pose * Point3::from(Vector3::from(local))).coords.into()));
            }
        }
        markers.push(row);
    }
    recording_io::c3d::write_c3d(path, &labels, &markers, 240.0)?;
    let set = path.with_extension("markers.toml");
    std::fs::write(
        &set,
        "[body.hand]\nmarkers = [\"hand_1\", \"hand_2\", \"hand_3\", \"hand_4\"]\n[body.object]\nmarkers = [\"object_1\", \"object_2\", \"object_3\", \"object_4\"]\n",
    )?;
    Ok(set)
}

fn run_import(
    bin: &std::path::Path,
    take: &std::path::Path,
    markers: Option<&std::path::Path>,
    out: &std::path::Path,
) -> anyhow::Result<(f64, u64)> {
    let _ = std::fs::remove_file(out);
    let mut command = Command::new("/usr/bin/time");
    command.arg("-v").arg(bin.join("mpf")).arg("import");
    match markers {
        Some(set) => command.arg("c3d").arg("--markers").arg(set),
        None => command.arg("motive-csv"),
    };
    let output = command
        .arg("--no-views")
        .arg(take)
        .arg("--out")
        .arg(out)
        .output()
        .context("cannot run /usr/bin/time mpf import")?;
    if !output.status.success() {
        bail!("mpf import failed: {}", String::from_utf8_lossy(&output.stderr));
    }
    let stdout = String::from_utf8_lossy(&output.stdout);
    // `..., 117333 frames/s; ...` (both importers say it so).
    let rate = stdout
        .split(" frames/s")
        .next()
        .and_then(|before| before.rsplit(' ').next())
        .and_then(|v| v.parse().ok())
        .unwrap_or(f64::NAN);
    let stderr = String::from_utf8_lossy(&output.stderr);
    let rss = stderr
        .lines()
        .find_map(|l| l.trim().strip_prefix("Maximum resident set size (kbytes): "))
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    Ok((rate, rss))
}

pub fn run(args: ImportArgs) -> anyhow::Result<()> {
    let bin = crate::release_bin_dir()?;
    std::fs::create_dir_all(&args.work_dir)?;
    let catalogue = object_catalogue::Catalogue::ycb();
    let options = synthetic_rig::SessionOptions { seed: 11, max_trials: Some(args.trials), ..Default::default() };
    let session = synthetic_rig::Session::new(&catalogue, options)?;
    let frames: Vec<bus_types::MocapFrame> = session.flat_map(|t| t.frames).collect();
    let mut sizes = Vec::new();
    for (label, n) in [("a tenth", frames.len() / 10), ("the whole", frames.len())] {
        let (take, markers) = if args.format == "c3d" {
            let take = args.work_dir.join(format!("take-{n}.c3d"));
            let set = write_c3d_take(&frames[..n], &take)?;
            (take, Some(set))
        } else {
            let take = args.work_dir.join(format!("take-{n}.csv"));
            let mut file = std::io::BufWriter::new(std::fs::File::create(&take)?);
            recording_io::motive_csv::write_motive_csv(&mut file, &frames[..n], 240.0, "Millimeters")?;
            (take, None)
        };
        let (rate, rss) = run_import(&bin, &take, markers.as_deref(), &args.work_dir.join("take.mcap"))?;
        sizes.push((label, n, std::fs::metadata(&take)?.len(), rate, rss));
    }
    println!("| take ({}) | frames | file MB | import frames/s | peak RSS MiB |\n|---|---|---|---|---|", args.format);
    for (label, n, bytes, rate, rss) in sizes {
        println!("| {label} | {n} | {:.0} | {rate:.0} | {:.1} |", bytes as f64 / 1e6, rss as f64 / 1024.0);
    }
    Ok(())
}
