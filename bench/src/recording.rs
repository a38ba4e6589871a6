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
    encoding: String,
    samples: u64,
    gaps: String,
    seconds: f64,
    bytes: u64,
}

/// Replays `input` through source -> logger and returns the logged samples per second of
/// logging (first to last MCAP log time of the source's frames).
#[allow(clippy::too_many_arguments)]
fn log_run(
    name: &'static str,
    short: &str,
    input: &Path,
    bus: &str,
    views: bool,
    encoding: &str,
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
             [nodes.logger]\nkind = \"logger\"\ninputs = {{ all = \"*\" }}\nconfig = {{ file = \"{}\", foxglove_views = {views}, encoding = \"{encoding}\" }}\n",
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
    let bytes = std::fs::metadata(&output)?.len();
    Ok(Row { name, encoding: encoding.to_string(), samples: times.len() as u64, gaps, seconds, bytes })
}

pub fn run(args: RecordingArgs) -> anyhow::Result<()> {
    let bin = crate::release_bin_dir()?;
    std::fs::create_dir_all(&args.work_dir)?;
    let mut rows = Vec::new();
    let mut reads = Vec::new();
    let mut frames = 0;
    // Protobuf (the default) and JSON side by side, in the same run: the same frames, the same
    // graph, the logger's `encoding` the only difference.
    for encoding in [recording_io::SampleEncoding::Protobuf, recording_io::SampleEncoding::Json] {
        let name = encoding.message_encoding();
        let input = args.work_dir.join(format!("in-{name}.mcap"));
        frames = crate::transport::write_recording_as(&input, 240.0, args.seconds, encoding)?;
        let bytes = std::fs::metadata(&input)?.len();
        let started = Instant::now();
        let loaded = mpf_mocap_source::load_recording(&input, None, 0.0)?;
        reads.push((name, loaded.frames, bytes, started.elapsed().as_secs_f64()));
        let short = &name[..1];
        rows.push(log_run("lock-step", &format!("l{short}"), &input, "lockstep = true", false, name, &args, &bin)?);
        rows.push(log_run(
            "lock-step, Foxglove views",
            &format!("v{short}"),
            &input,
            "lockstep = true",
            true,
            name,
            &args,
            &bin,
        )?);
        rows.push(log_run("free-running (speed 0)", &format!("f{short}"), &input, "", false, name, &args, &bin)?);
        decode_rates(&input, encoding)?;
    }
    println!("\nA recording of {frames} mocap frames (two bodies) replayed as fast as possible through mocap-source -> logger.\n");
    println!("| run | encoding | frames logged | gaps | logging time (s) | samples/s into MCAP | file MB |");
    println!("|---|---|---|---|---|---|---|");
    for r in &rows {
        println!(
            "| {} | {} | {} | {} | {:.2} | {:.0} | {:.2} |",
            r.name,
            r.encoding,
            r.samples,
            r.gaps,
            r.seconds,
            r.samples as f64 / r.seconds.max(1e-9),
            r.bytes as f64 / 1e6
        );
    }
    println!("\n| replay read (`load_recording`, streamed, every frame decoded) | frames | MB | s | frames/s |");
    println!("|---|---|---|---|---|");
    for (name, n, bytes, s) in &reads {
        println!("| {name} | {n} | {:.2} | {s:.3} | {:.0} |", *bytes as f64 / 1e6, *n as f64 / s);
    }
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

/// Decoding alone: a frame's payload into a `MocapFrame` (`decode_as`, what every reader does),
/// and for JSON also through the `Value` tree; then encoding.
fn decode_rates(input: &std::path::Path, encoding: recording_io::SampleEncoding) -> anyhow::Result<()> {
    use bus_types::{BusJson, MocapFrame};
    let mut payloads: Vec<Vec<u8>> = Vec::new();
    recording_io::stream_messages(input, |m| {
        if recording_io::topic_type_of(&m) == Some(bus_types::TopicType::MocapFrame) {
            payloads.push(m.data.to_vec());
        }
    })?;
    let name = encoding.message_encoding();
    let rounds = (1_000_000 / payloads.len().max(1)).max(1);
    let started = Instant::now();
    let mut checksum = 0u64;
    for _ in 0..rounds {
        for p in &payloads {
            checksum = checksum.wrapping_add(recording_io::decode_as::<MocapFrame>(name, p)?.frame_number);
        }
    }
    let typed = (rounds * payloads.len()) as f64 / started.elapsed().as_secs_f64();
    let mut line = format!(
        "Decoding a frame's {name} ({} bytes): {typed:.0} frames/s ({:.3} us)",
        payloads.first().map(Vec::len).unwrap_or(0),
        1e6 / typed
    );
    if encoding == recording_io::SampleEncoding::Json {
        let started = Instant::now();
        for p in &payloads {
            let value: serde_json::Value = serde_json::from_slice(p)?;
            checksum = checksum.wrapping_add(MocapFrame::from_json(&value)?.frame_number);
        }
        let by_value = payloads.len() as f64 / started.elapsed().as_secs_f64();
        line += &format!("; through the Value tree {by_value:.0} frames/s ({:.2} us)", 1e6 / by_value);
    }
    println!("{line} (checksum {checksum}).");
    let frames =
        payloads.iter().map(|p| recording_io::decode_as::<MocapFrame>(name, p)).collect::<Result<Vec<_>, _>>()?;
    let mut out = Vec::with_capacity(1024);
    let mut bytes = 0usize;
    let started = Instant::now();
    for _ in 0..rounds {
        for frame in &frames {
            out.clear();
            encoding.encode(frame, &mut out);
            bytes += out.len();
        }
    }
    let direct = (rounds * frames.len()) as f64 / started.elapsed().as_secs_f64();
    println!(
        "Encoding a frame's {name} straight from the sample: {direct:.0} frames/s ({:.3} us; bytes {bytes}).",
        1e6 / direct
    );
    Ok(())
}
