//! `mpf-bench import`: `mpf import motive-csv` on a synthetic session written in Motive's CSV
//! layout (Y-up, millimetres): frames per second and the importer's peak memory, which must not
//! grow with the take.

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
}

fn run_import(bin: &std::path::Path, csv: &std::path::Path, out: &std::path::Path) -> anyhow::Result<(f64, u64)> {
    let _ = std::fs::remove_file(out);
    let output = Command::new("/usr/bin/time")
        .arg("-v")
        .arg(bin.join("mpf"))
        .args(["import", "motive-csv", "--no-views"])
        .arg(csv)
        .arg("--out")
        .arg(out)
        .output()
        .context("cannot run /usr/bin/time mpf import")?;
    if !output.status.success() {
        bail!("mpf import failed: {}", String::from_utf8_lossy(&output.stderr));
    }
    let stdout = String::from_utf8_lossy(&output.stdout);
    let rate = stdout.split_whitespace().rev().nth(1).and_then(|v| v.parse().ok()).unwrap_or(f64::NAN);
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
    let session = synthetic_rig::Session::new(&catalogue, options).map_err(anyhow::Error::msg)?;
    let frames: Vec<bus_types::MocapFrame> = session.flat_map(|t| t.frames).collect();
    let mut sizes = Vec::new();
    for (label, n) in [("a tenth", frames.len() / 10), ("the whole", frames.len())] {
        let csv = args.work_dir.join(format!("take-{n}.csv"));
        let mut file = std::io::BufWriter::new(std::fs::File::create(&csv)?);
        recording_io::motive_csv::write_motive_csv(&mut file, &frames[..n], 240.0, "Millimeters")?;
        drop(file);
        let (rate, rss) = run_import(&bin, &csv, &args.work_dir.join("take.mcap"))?;
        sizes.push((label, n, std::fs::metadata(&csv)?.len(), rate, rss));
    }
    println!("| take | frames | CSV MB | import frames/s | peak RSS MiB |\n|---|---|---|---|---|");
    for (label, n, bytes, rate, rss) in sizes {
        println!("| {label} | {n} | {:.0} | {rate:.0} | {:.1} |", bytes as f64 / 1e6, rss as f64 / 1024.0);
    }
    Ok(())
}
