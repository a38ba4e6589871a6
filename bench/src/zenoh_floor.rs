//! `mpf-bench zenoh-probe`: raw Zenoh, no iceoryx2 and no link: a publisher and a subscriber
//! with the link's session settings (peer mode, no scouting, TCP, the link's QoS: blocking,
//! express, high priority) and its samples' size. `mpf-bench hosts` runs one in each network
//! namespace, after the graph, as the floor of the crossing hop.

use anyhow::{anyhow, Context};
use std::io::Write;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use zenoh::Wait;

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Role {
    Publisher,
    Subscriber,
}

#[derive(Debug, clap::Args)]
pub struct ProbeArgs {
    #[arg(long, value_enum)]
    pub role: Role,
    /// Endpoints this side listens on (`tcp/10.214.0.1:7447`).
    #[arg(long)]
    pub listen: Vec<String>,
    /// Endpoints this side connects to.
    #[arg(long)]
    pub connect: Vec<String>,
    /// Samples the publisher sends (and the subscriber waits for).
    #[arg(long, default_value_t = 7200)]
    pub samples: usize,
    #[arg(long, default_value_t = 240.0)]
    pub rate_hz: f64,
    /// Payload bytes (the graph's crossing sample, a HandInObject, by default).
    #[arg(long, default_value_t = std::mem::size_of::<bus_types::HandInObject>())]
    pub bytes: usize,
    /// The subscriber writes one latency (ns) per line here.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Under the link's QoS rule (`iox2/v1/channel/**`).
const KEY: &str = "iox2/v1/channel/mpf-bench-zenoh-floor";

fn session(args: &ProbeArgs) -> anyhow::Result<zenoh::Session> {
    let mut config = zenoh::Config::default();
    let mut set = |key: &str, value: String| {
        config.insert_json5(key, &value).map_err(|e| anyhow!("zenoh config `{key}` = {value}: {e}"))
    };
    set("mode", "\"peer\"".into())?;
    set("scouting/multicast/enabled", "false".into())?;
    set("listen/endpoints", serde_json::to_string(&args.listen)?)?;
    set("connect/endpoints", serde_json::to_string(&args.connect)?)?;
    set("connect/timeout_ms", "-1".into())?;
    set("connect/exit_on_failure", "false".into())?;
    let samples = r#"[{ key_exprs: ["iox2/v1/channel/**"], config: { congestion_control: "block", priority: "data_high", express: true } }]"#;
    set("qos/publication", samples.into())?;
    zenoh::open(config).wait().map_err(|e| anyhow!("cannot open the zenoh session: {e}"))
}

pub fn run(args: ProbeArgs) -> anyhow::Result<()> {
    let session = session(&args)?;
    match args.role {
        Role::Publisher => publish(&session, &args),
        Role::Subscriber => subscribe(&session, &args),
    }
}

fn publish(session: &zenoh::Session, args: &ProbeArgs) -> anyhow::Result<()> {
    let publisher = session.declare_publisher(KEY).wait().map_err(|e| anyhow!("publisher: {e}"))?;
    // Wait for the subscriber (up to 20 s), then a moment for the route to settle.
    let deadline = Instant::now() + Duration::from_secs(20);
    while !publisher.matching_status().wait().map_err(|e| anyhow!("{e}"))?.matching() {
        anyhow::ensure!(Instant::now() < deadline, "no subscriber on {KEY} after 20 s");
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(500));
    let period = Duration::from_secs_f64(1.0 / args.rate_hz);
    let start = Instant::now();
    let mut payload = vec![0u8; args.bytes.max(16)];
    for seq in 0..args.samples {
        let due = start + period * seq as u32;
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        payload[..8].copy_from_slice(&node_kit::now_ns().to_le_bytes());
        payload[8..16].copy_from_slice(&(seq as u64).to_le_bytes());
        publisher.put(payload.clone()).wait().map_err(|e| anyhow!("put: {e}"))?;
    }
    // Let the last samples land before the session closes.
    std::thread::sleep(Duration::from_millis(500));
    Ok(())
}

fn subscribe(session: &zenoh::Session, args: &ProbeArgs) -> anyhow::Result<()> {
    let latencies = Arc::new(Mutex::new(Vec::with_capacity(args.samples)));
    let into = latencies.clone();
    let _subscriber = session
        .declare_subscriber(KEY)
        .callback(move |sample| {
            let now = node_kit::now_ns();
            let bytes = sample.payload().to_bytes();
            if let Some(stamp) = bytes.get(..8).and_then(|b| b.try_into().ok()).map(u64::from_le_bytes) {
                into.lock().expect("latencies").push(now.saturating_sub(stamp));
            }
        })
        .wait()
        .map_err(|e| anyhow!("subscriber: {e}"))?;
    // The publisher's run, with room for it to start late.
    let deadline = Instant::now() + Duration::from_secs_f64(args.samples as f64 / args.rate_hz + 30.0);
    while latencies.lock().expect("latencies").len() < args.samples && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(50));
    }
    let latencies = latencies.lock().expect("latencies").clone();
    if let Some(out) = &args.out {
        let mut file = std::io::BufWriter::new(
            std::fs::File::create(out).with_context(|| format!("cannot write {}", out.display()))?,
        );
        for l in &latencies {
            writeln!(file, "{l}")?;
        }
    }
    eprintln!("zenoh-probe: {} of {} samples received", latencies.len(), args.samples);
    Ok(())
}
