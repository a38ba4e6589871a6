//! `mpf-bench import`: `mpf import` on a synthetic session written as each lab format would
//! export it (Motive CSV with bodies or markers only, C3D float or integer, QTM TSV of markers
//! or 6DOF bodies): frames per second and the importer's peak memory, for a tenth of the take and
//! all of it.

use anyhow::{bail, Context};
use mocap_import::export::{marker_set, write_session, Export};
use std::path::PathBuf;
use std::process::Command;

#[derive(Debug, clap::Args)]
pub struct ImportArgs {
    /// Trials of the synthetic session (about 590 frames each at 240 Hz).
    #[arg(long, default_value_t = 1000)]
    pub trials: usize,
    #[arg(long, default_value = "/tmp/mpf-bench/import")]
    pub work_dir: PathBuf,
    /// The exports to time (comma-separated; all by default).
    #[arg(long, value_delimiter = ',', value_parser = ["motive-bodies", "motive-markers", "c3d-float", "c3d-integer", "qtm-markers", "qtm-bodies"])]
    pub formats: Vec<String>,
    /// Another `mpf` binary (a build of the previous commit) to time side by side on the same
    /// takes: both import each take in turn, `--repeats` times, and the table gives medians and
    /// the ratio.
    #[arg(long)]
    pub baseline: Option<PathBuf>,
    /// Imports of each take per binary; the table gives the median.
    #[arg(long, default_value_t = 1)]
    pub repeats: usize,
}

fn export_of(name: &str) -> Export {
    match name {
        "motive-bodies" => Export::MotiveBodies,
        "motive-markers" => Export::MotiveMarkers,
        "c3d-float" => Export::C3dFloat,
        "c3d-integer" => Export::C3dInteger,
        "qtm-markers" => Export::QtmMarkers,
        _ => Export::QtmBodies,
    }
}

fn name_of(export: Export) -> &'static str {
    match export {
        Export::MotiveBodies => "motive-bodies",
        Export::MotiveMarkers => "motive-markers",
        Export::C3dFloat => "c3d-float",
        Export::C3dInteger => "c3d-integer",
        Export::QtmMarkers => "qtm-markers",
        Export::QtmBodies => "qtm-bodies",
    }
}

fn run_import(
    mpf: &std::path::Path,
    take: &std::path::Path,
    markers: Option<&std::path::Path>,
    out: &std::path::Path,
) -> anyhow::Result<(f64, u64, f64)> {
    let _ = std::fs::remove_file(out);
    let mut command = Command::new("/usr/bin/time");
    command.arg("-v").arg(mpf).arg("import");
    if let Some(set) = markers {
        command.arg("--markers").arg(set);
    }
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
    let recording_mb = std::fs::metadata(out)?.len() as f64 / 1e6;
    Ok((rate, rss, recording_mb))
}

pub fn run(args: ImportArgs) -> anyhow::Result<()> {
    let bin = crate::release_bin_dir()?;
    std::fs::create_dir_all(&args.work_dir)?;
    let catalogue = object_catalogue::Catalogue::ycb();
    let options = synthetic_rig::SessionOptions { seed: 11, max_trials: Some(args.trials), ..Default::default() };
    let session = synthetic_rig::Session::new(&catalogue, options)?;
    let frames: Vec<bus_types::MocapFrame> = session.flat_map(|t| t.frames).collect();
    let exports: Vec<Export> = if args.formats.is_empty() {
        Export::ALL.to_vec()
    } else {
        args.formats.iter().map(|f| export_of(f)).collect()
    };
    let set = args.work_dir.join("take.markers.toml");
    std::fs::write(&set, marker_set(&mocap_import::export::body_names(&frames)).to_toml())?;
    let mpf = bin.join("mpf");
    match &args.baseline {
        None => println!("| take | frames | file MB | import frames/s | peak RSS MiB |\n|---|---|---|---|---|"),
        Some(_) => println!(
            "| take | frames | file MB | baseline frames/s | import frames/s | ratio | baseline RSS MiB | peak RSS MiB | baseline recording MB | recording MB |\n|---|---|---|---|---|---|---|---|---|---|"
        ),
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    for export in exports {
        for (label, n) in [("a tenth", frames.len() / 10), ("whole", frames.len())] {
            let take = args.work_dir.join(format!("take-{n}.{}", export.extension()));
            write_session(&take, &frames[..n], 240.0, export)
                .with_context(|| format!("cannot write {}", take.display()))?;
            let markers = export.has_markers().then_some(set.as_path());
            let out = args.work_dir.join("take.mcap");
            let (mut rates, mut rss, mut base_rates, mut base_rss) = (vec![], 0, vec![], 0);
            let (mut recording_mb, mut base_recording_mb) = (0.0, 0.0);
            for _ in 0..args.repeats.max(1) {
                if let Some(baseline) = &args.baseline {
                    let (rate, kb, mb) = run_import(baseline, &take, markers, &out)?;
                    base_recording_mb = mb;
                    base_rates.push(rate);
                    base_rss = base_rss.max(kb);
                }
                let (rate, kb, mb) = run_import(&mpf, &take, markers, &out)?;
                recording_mb = mb;
                rates.push(rate);
                rss = rss.max(kb);
            }
            let mb = std::fs::metadata(&take)?.len() as f64 / 1e6;
            let (rate, mib) = (median(rates), rss as f64 / 1024.0);
            if args.baseline.is_some() {
                let base = median(base_rates);
                println!(
                    "| {} ({label}) | {n} | {mb:.0} | {base:.0} | {rate:.0} | {:.2}x | {:.1} | {mib:.1} | {base_recording_mb:.1} | {recording_mb:.1} |",
                    name_of(export),
                    rate / base,
                    base_rss as f64 / 1024.0
                );
            } else {
                println!("| {} ({label}) | {n} | {mb:.0} | {rate:.0} | {mib:.1} |", name_of(export));
            }
            let _ = std::fs::remove_file(&take);
        }
    }
    Ok(())
}
