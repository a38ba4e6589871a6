//! `mpf-bench recording`: how fast the logger writes samples into MCAP with nothing lost, and how
//! fast a recording is read back for replay.

use anyhow::{bail, Context};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

#[derive(Debug, clap::Args)]
pub struct RecordingArgs {
    /// Also time a replay read of this (large) recording, views skipped (e.g. a session of
    /// `mpf-bench session`).
    #[arg(long)]
    pub session: Option<PathBuf>,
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
    decode_rates(&input)?;
    if let Some(session) = &args.session {
        let bytes = std::fs::metadata(session)?.len();
        let started = Instant::now();
        let loaded = mpf_mocap_source::load_recording(session, None, 0.0)?;
        let s = started.elapsed().as_secs_f64();
        println!(
            "Replay read of {} (views skipped): {} frames, {:.0} MB in {s:.2} s = {:.0} frames/s, {:.0} MB/s.",
            session.display(),
            loaded.frames,
            bytes as f64 / 1e6,
            loaded.frames as f64 / s,
            bytes as f64 / 1e6 / s
        );
    }
    Ok(())
}

/// Decoding alone: a frame's JSON bytes into a `MocapFrame`, typed (`from_json_bytes`) beside
/// the `Value` tree (`from_json` of the parsed document), over the recording's frames.
fn decode_rates(input: &std::path::Path) -> anyhow::Result<()> {
    use bus_types::{BusJson, MocapFrame};
    let mut payloads: Vec<Vec<u8>> = Vec::new();
    recording_io::stream_messages(input, |m| {
        if m.schema_name == bus_types::TopicType::MocapFrame.type_name() {
            payloads.push(m.data.to_vec());
        }
    })?;
    let rounds = (1_000_000 / payloads.len().max(1)).max(1);
    let started = Instant::now();
    let mut checksum = 0u64;
    for _ in 0..rounds {
        for p in &payloads {
            checksum = checksum.wrapping_add(MocapFrame::from_json_bytes(p)?.frame_number);
        }
    }
    let typed = (rounds * payloads.len()) as f64 / started.elapsed().as_secs_f64();
    let started = Instant::now();
    for p in &payloads {
        let value: serde_json::Value = serde_json::from_slice(p)?;
        checksum = checksum.wrapping_add(MocapFrame::from_json(&value)?.frame_number);
    }
    let by_value = payloads.len() as f64 / started.elapsed().as_secs_f64();
    println!(
        "Decoding a frame's JSON ({} bytes): typed {typed:.0} frames/s ({:.2} us), through the Value tree {by_value:.0} frames/s ({:.2} us): {:.2}x (checksum {checksum}).",
        payloads.first().map(Vec::len).unwrap_or(0),
        1e6 / typed,
        1e6 / by_value,
        typed / by_value
    );
    encode_rates(&payloads)
}

/// Encoding alone: a `MocapFrame` into its JSON bytes, straight from the sample
/// (`write_json`, what the logger does) beside `serde_json::to_vec` of its `Value` tree.
fn encode_rates(payloads: &[Vec<u8>]) -> anyhow::Result<()> {
    use bus_types::{BusJson, MocapFrame};
    let frames = payloads.iter().map(|p| MocapFrame::from_json_bytes(p)).collect::<Result<Vec<_>, _>>()?;
    let rounds = (1_000_000 / frames.len().max(1)).max(1);
    let mut out = Vec::with_capacity(1024);
    let mut bytes = 0usize;
    let started = Instant::now();
    for _ in 0..rounds {
        for frame in &frames {
            out.clear();
            frame.write_json(&mut out);
            bytes += out.len();
        }
    }
    let direct = (rounds * frames.len()) as f64 / started.elapsed().as_secs_f64();
    let started = Instant::now();
    for frame in &frames {
        bytes += serde_json::to_vec(&frame.to_json())?.len();
    }
    let by_value = frames.len() as f64 / started.elapsed().as_secs_f64();
    println!(
        "Encoding a frame's JSON: straight from the sample {direct:.0} frames/s ({:.2} us), through the Value tree {by_value:.0} frames/s ({:.2} us): {:.2}x (bytes {bytes}).",
        1e6 / direct,
        1e6 / by_value,
        direct / by_value
    );
    Ok(())
}
