//! `mpf-bench recording`: how fast the logger writes samples into MCAP with nothing lost, and how
//! fast a recording is read back for replay.

use anyhow::{bail, Context};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

#[derive(Debug, clap::Args)]
pub struct RecordingArgs {
    /// Seconds of 240 Hz frames in the generated recording.
    #[arg(long, default_value_t = 20.0)]
    pub seconds: f64,
    #[arg(long, default_value = "/tmp/mpf-bench/rec")]
    pub work_dir: PathBuf,
}

struct Row {
    name: &'static str,
    samples: u64,
    gaps: String,
    seconds: f64,
}

/// Replays `input` through source -> logger and returns the logged samples per second of
/// logging (first to last MCAP log time of the source's frames).
fn log_run(
    name: &'static str,
    short: &str,
    input: &Path,
    bus: &str,
    views: bool,
    args: &RecordingArgs,
    bin: &Path,
) -> anyhow::Result<Row> {
    // Short: iceoryx2 event sockets live under the run directory (Unix socket paths <= 107 bytes).
    let dir = args.work_dir.join(short);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir)?;
    let output = dir.join("out.mcap");
    let pipeline = dir.join("p.toml");
    std::fs::write(
        &pipeline,
        format!(
            "[bus]\nbuffer_size = 4096\n{bus}\n[nodes.source]\nkind = \"mocap-source\"\nconfig = {{ backend = \"replay\", file = \"{}\", speed = 0.0 }}\n\
             [nodes.logger]\nkind = \"logger\"\ninputs = {{ all = \"*\" }}\nconfig = {{ file = \"{}\", foxglove_views = {views} }}\n",
            input.display(),
            output.display()
        ),
    )?;
    let status = Command::new(bin.join("mpf"))
        .env("MPF_RUN_DIR", dir.join("runs"))
        .args(["run", "--allow-loss"])
        .arg(&pipeline)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .context("cannot start mpf")?;
    if !status.success() {
        bail!("the {name} run failed; see {}", dir.display());
    }
    let recording = recording_io::read_recording(&output, |t| t == "/source/mocap")?;
    // A lock-stepped recording logs on the capture clock and keeps the receive time as publish time.
    let on_capture_clock =
        recording.metadata.get("mpf.logger").and_then(|m| m.get("log_time")).is_some_and(|c| c == "capture");
    let times: Vec<u64> =
        recording.messages.iter().map(|m| if on_capture_clock { m.publish_time } else { m.log_time }).collect();
    let seconds = (times.iter().max().unwrap_or(&0) - times.iter().min().unwrap_or(&0)) as f64 * 1e-9;
    let gaps = recording.metadata.get("mpf.logger").and_then(|m| m.get("total.gaps").cloned()).unwrap_or("?".into());
    Ok(Row { name, samples: times.len() as u64, gaps, seconds })
}

pub fn run(args: RecordingArgs) -> anyhow::Result<()> {
    let bin = crate::release_bin_dir()?;
    std::fs::create_dir_all(&args.work_dir)?;
    let input = args.work_dir.join("in.mcap");
    let frames = crate::transport::write_recording(&input, 240.0, args.seconds)?;
    let bytes = std::fs::metadata(&input)?.len();
    let started = Instant::now();
    let loaded = mpf_mocap_source::load_recording(&input, None, 0.0)?;
    let load_s = started.elapsed().as_secs_f64();
    let rows = [
        log_run("lock-step", "ls", &input, "lockstep = true", false, &args, &bin)?,
        log_run("lock-step, Foxglove views", "lv", &input, "lockstep = true", true, &args, &bin)?,
        log_run("free-running (speed 0)", "fr", &input, "", false, &args, &bin)?,
    ];
    println!("A recording of {frames} mocap frames (two bodies) replayed as fast as possible through mocap-source -> logger.\n");
    println!("| run | frames logged | gaps | logging time (s) | samples/s into MCAP |");
    println!("|---|---|---|---|---|");
    for r in &rows {
        println!(
            "| {} | {} | {} | {:.2} | {:.0} |",
            r.name,
            r.samples,
            r.gaps,
            r.seconds,
            r.samples as f64 / r.seconds.max(1e-9)
        );
    }
    println!(
        "\nReplay read (`load_recording`, streamed, decode every frame): {} frames, {:.1} MB in {load_s:.2} s = {:.0} frames/s, {:.0} MB/s.",
        loaded.frames,
        bytes as f64 / 1e6,
        loaded.frames as f64 / load_s,
        bytes as f64 / 1e6 / load_s
    );
    // The logger's recording with views: the replay skips every view channel undecoded.
    let with_views = args.work_dir.join("lv").join("out.mcap");
    let view_bytes = std::fs::metadata(&with_views)?.len();
    let started = Instant::now();
    let replayed = mpf_mocap_source::load_recording(&with_views, None, 0.0)?;
    let views_s = started.elapsed().as_secs_f64();
    println!(
        "Replay read of the logger's recording with Foxglove views (views skipped): {} frames, {:.1} MB in {views_s:.2} s = {:.0} frames/s.",
        replayed.frames,
        view_bytes as f64 / 1e6,
        replayed.frames as f64 / views_s,
    );
    Ok(())
}
