//! `mpf-bench soak`: the demo graph for a long run (30 min by default), each node's resident
//! memory sampled every `--every-s` seconds. Memory that grows with the run's length (a queue,
//! a history, a leak) shows as a slope; the table gives each node's RSS after warm-up, at the
//! end, and the least-squares growth per hour over the samples after warm-up.

use anyhow::{bail, Context};
use std::path::PathBuf;
use std::process::Command;
use std::time::{Duration, Instant};

#[derive(Debug, clap::Args)]
pub struct SoakArgs {
    /// Minutes of the demo at 240 Hz.
    #[arg(long, default_value_t = 30.0)]
    pub minutes: f64,
    /// Seconds between memory samples.
    #[arg(long, default_value_t = 10.0)]
    pub every_s: f64,
    /// Minutes of warm-up left out of the growth fit (model load, first trials, allocator).
    #[arg(long, default_value_t = 2.0)]
    pub warmup_minutes: f64,
    #[arg(long, default_value = "/tmp/mpf-bench/soak")]
    pub work_dir: PathBuf,
}

/// Least-squares slope of `y` over `x`.
fn slope(points: &[(f64, f64)]) -> f64 {
    let n = points.len() as f64;
    if points.len() < 2 {
        return 0.0;
    }
    let (mx, my) = points.iter().fold((0.0, 0.0), |(a, b), (x, y)| (a + x / n, b + y / n));
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for (x, y) in points {
        sxy += (x - mx) * (y - my);
        sxx += (x - mx) * (x - mx);
    }
    if sxx == 0.0 {
        0.0
    } else {
        sxy / sxx
    }
}

pub fn run(args: SoakArgs) -> anyhow::Result<()> {
    let bin_dir = crate::release_bin_dir()?;
    let _ = std::fs::remove_dir_all(&args.work_dir);
    std::fs::create_dir_all(&args.work_dir)?;
    let output = args.work_dir.join("soak.mcap");
    let run_dir = args.work_dir.join("runs").join("soak");
    eprintln!("demo at 240 Hz for {} min, memory every {} s ...", args.minutes, args.every_s);
    let mut child = Command::new(bin_dir.join("mpf"))
        .current_dir(crate::workspace_file(""))
        .env("MPF_RUN_DIR", args.work_dir.join("runs"))
        .args(["run", "pipelines/demo.toml", "--run-id", "soak", "--allow-loss", "--duration"])
        .arg(format!("{}s", args.minutes * 60.0))
        .arg("--set")
        .arg(format!("logger.config.file={}", output.display()))
        .stdout(std::process::Stdio::null())
        .spawn()
        .context("cannot start mpf")?;
    let started = Instant::now();
    // node -> (minutes since start, RSS MiB)
    let mut samples: std::collections::BTreeMap<String, Vec<(f64, f64)>> = Default::default();
    let status = loop {
        if let Some(status) = child.try_wait()? {
            break status;
        }
        let minutes = started.elapsed().as_secs_f64() / 60.0;
        for (node, pid) in crate::transport::node_pids(&run_dir) {
            if let Some((rss, _)) = crate::transport::memory_kb(pid) {
                samples.entry(node).or_default().push((minutes, rss as f64 / 1024.0));
            }
        }
        std::thread::sleep(Duration::from_secs_f64(args.every_s));
    };
    if !status.success() {
        bail!("the soak run failed; see {}", run_dir.display());
    }
    let meta = recording_io::read_session(&output, |_| false)?.metadata;
    let logger = meta.get("mpf.logger");
    let get = |k: &str| logger.and_then(|m| m.get(k)).cloned().unwrap_or_else(|| "?".into());
    println!(
        "{} min of the demo at 240 Hz: {} samples recorded, {} gaps\n",
        args.minutes,
        get("total.received"),
        get("total.gaps")
    );
    println!(
        "| node | RSS after {} min warm-up (MiB) | RSS at the end (MiB) | growth after warm-up (MiB/h) |",
        args.warmup_minutes
    );
    println!("|---|---|---|---|");
    for (node, points) in &samples {
        let after: Vec<(f64, f64)> = points.iter().copied().filter(|(m, _)| *m >= args.warmup_minutes).collect();
        let (Some(first), Some(last)) = (after.first(), after.last()) else { continue };
        println!("| {node} | {:.1} | {:.1} | {:+.2} |", first.1, last.1, slope(&after) * 60.0);
    }
    let csv = args.work_dir.join("rss.csv");
    let mut text = String::from("node,minutes,rss_mib\n");
    for (node, points) in &samples {
        for (m, r) in points {
            text.push_str(&format!("{node},{m:.3},{r:.2}\n"));
        }
    }
    std::fs::write(&csv, text)?;
    eprintln!("every sample: {}", csv.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn slope_of_a_line() {
        let points: Vec<(f64, f64)> = (0..10).map(|i| (i as f64, 3.0 + 0.5 * i as f64)).collect();
        assert!((super::slope(&points) - 0.5).abs() < 1e-12);
        assert_eq!(super::slope(&[(1.0, 2.0)]), 0.0);
    }
}
