//! `mpf-bench hosts`: the prediction graph split over two hosts (two network namespaces joined
//! by a veth pair, made here; needs root) beside the same graph on one host, and raw Zenoh
//! between the same namespaces as the crossing hop's floor.

use crate::demo::{prediction_stages, stage_cells};
use crate::transport::percentile;
use anyhow::{bail, Context};
use std::path::{Path, PathBuf};
use std::process::{Child, Command};

#[derive(Debug, clap::Args)]
pub struct HostsArgs {
    /// Seconds the capture host streams at 240 Hz.
    #[arg(long, default_value_t = 60.0)]
    pub seconds: f64,
    #[arg(long, default_value = "/tmp/mpf-bench/hosts")]
    pub work_dir: PathBuf,
}

const NAMESPACES: [&str; 2] = ["mpfbench-a", "mpfbench-b"];
const ADDRESSES: [&str; 2] = ["10.214.0.1", "10.214.0.2"];

fn ip(args: &[&str]) -> anyhow::Result<()> {
    let out = Command::new("ip").args(args).output().with_context(|| format!("ip {}", args.join(" ")))?;
    if !out.status.success() {
        bail!(
            "ip {}: {} (this benchmark needs root and iproute2)",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    Ok(())
}

/// The two namespaces, removed on drop.
struct Namespaces;

impl Namespaces {
    fn make() -> anyhow::Result<Self> {
        for ns in NAMESPACES {
            let _ = ip(&["netns", "del", ns]);
        }
        ip(&["netns", "add", NAMESPACES[0]])?;
        let made = Namespaces;
        ip(&["netns", "add", NAMESPACES[1]])?;
        ip(&["link", "add", "mpfbva", "type", "veth", "peer", "name", "mpfbvb"])?;
        for (ns, veth, address) in [(NAMESPACES[0], "mpfbva", ADDRESSES[0]), (NAMESPACES[1], "mpfbvb", ADDRESSES[1])] {
            ip(&["link", "set", veth, "netns", ns])?;
            ip(&["-n", ns, "addr", "add", &format!("{address}/24"), "dev", veth])?;
            ip(&["-n", ns, "link", "set", veth, "up"])?;
            ip(&["-n", ns, "link", "set", "lo", "up"])?;
        }
        Ok(made)
    }
}

impl Drop for Namespaces {
    fn drop(&mut self) {
        for ns in NAMESPACES {
            let _ = ip(&["netns", "del", ns]);
        }
    }
}

const ON_INFERENCE: [&str; 3] = ["infer.host=inference", "online-eval.host=inference", "logger.host=inference"];

fn part(
    bin_dir: &Path,
    work: &Path,
    pipeline: &Path,
    host: usize,
    seconds: f64,
    output: &Path,
) -> anyhow::Result<Child> {
    let name = ["capture", "inference"][host];
    let mut command = Command::new("ip");
    command
        .args(["netns", "exec", NAMESPACES[host]])
        .arg(bin_dir.join("mpf"))
        .env("MPF_RUN_DIR", work.join(format!("runs-{name}")))
        .arg("run")
        .arg(pipeline)
        .args(["--host", name, "--run-id", "bench", "--allow-loss", "--duration", &format!("{seconds}s")])
        .args(["--set", &format!("logger.config.file={}", output.display())])
        .args(["--set", "logger.config.foxglove_views=false"])
        .stdout(std::process::Stdio::null());
    for set in ON_INFERENCE {
        command.args(["--set", set]);
    }
    command.spawn().with_context(|| format!("cannot start the {name} part"))
}

pub fn run(args: HostsArgs) -> anyhow::Result<()> {
    let bin_dir = crate::release_bin_dir()?;
    let _ = std::fs::remove_dir_all(&args.work_dir);
    std::fs::create_dir_all(&args.work_dir)?;
    let root = std::env::current_dir()?;
    let pipeline = args.work_dir.join("split.toml");
    std::fs::write(
        &pipeline,
        format!(
            "include = [\"{}\"]\n[pipeline]\nname = \"bench-split\"\n[hosts]\ncapture = {{ zenoh = \"tcp/{}:7447\" }}\n\
             inference = {{ zenoh = \"tcp/{}:7447\" }}\n[nodes.source]\nkind = \"mocap-source\"\n\
             [nodes.source.config]\nbackend = \"synthetic\"\nseed = 7\nrate_hz = 240.0\n",
            root.join("pipelines/common/prediction-graph.toml").display(),
            ADDRESSES[0],
            ADDRESSES[1]
        ),
    )?;
    let split_out = args.work_dir.join("split.mcap");
    {
        let _namespaces = Namespaces::make()?;
        eprintln!(
            "two hosts: capture (source, stub, transformer) -> inference (infer, online-eval, logger), {} s ...",
            args.seconds
        );
        let mut inference = part(&bin_dir, &args.work_dir, &pipeline, 1, args.seconds + 12.0, &split_out)?;
        std::thread::sleep(std::time::Duration::from_millis(500));
        let capture = part(&bin_dir, &args.work_dir, &pipeline, 0, args.seconds, &split_out)?.wait()?;
        let inference = inference.wait()?;
        if !capture.success() || !inference.success() {
            bail!(
                "a host's part failed (capture {capture}, inference {inference}); logs under {}",
                args.work_dir.display()
            );
        }
        eprintln!("raw Zenoh between the same namespaces (the hop's floor), {} s ...", args.seconds);
        raw_zenoh(&bin_dir, &args.work_dir, args.seconds)?;
    }
    eprintln!("one host: the same graph, {} s ...", args.seconds);
    let single_out = args.work_dir.join("single.mcap");
    let status = Command::new(bin_dir.join("mpf"))
        .env("MPF_RUN_DIR", args.work_dir.join("runs-single"))
        .args(["run", "pipelines/demo.toml", "--run-id", "single", "--allow-loss", "--duration"])
        .arg(format!("{}s", args.seconds))
        .args(["--set", "view.enabled=false", "--set", "logger.config.foxglove_views=false", "--set"])
        .arg(format!("logger.config.file={}", single_out.display()))
        .stdout(std::process::Stdio::null())
        .status()?;
    if !status.success() {
        bail!("the one-host run failed");
    }
    let mut floor: Vec<u64> = std::fs::read_to_string(args.work_dir.join("zenoh-floor.txt"))?
        .lines()
        .filter_map(|l| l.parse().ok())
        .collect();
    floor.sort_unstable();
    let one = prediction_stages(&single_out)?;
    let two = prediction_stages(&split_out)?;
    println!("| run | predictions | gaps | source->transformer p50/p99 (us) | transformer->infer p50/p99 | infer compute p50/p99 | infer->logger p50/p99 | end-to-end p50 / p99 / p99.9 (us) | e2e p50 / p99 vs one host |");
    println!("|---|---|---|---|---|---|---|---|---|");
    for (name, (predictions, gaps, s)) in [("one host", &one), ("two hosts (transformer->infer crosses)", &two)] {
        println!(
            "| {name} | {predictions} | {gaps} | {} | {:.2}x / {:.2}x |",
            stage_cells(s),
            percentile(&s[4], 0.5) / percentile(&one.2[4], 0.5),
            percentile(&s[4], 0.99) / percentile(&one.2[4], 0.99),
        );
    }
    print_crossing(&floor, &two.2[1]);
    Ok(())
}

/// The crossing hop beside raw Zenoh between the same namespaces (both sorted, ns).
fn print_crossing(floor: &[u64], cross: &[u64]) {
    println!("\n| the crossing hop (us) | samples | p50 / p99 / p99.9 | p50 / p99 over raw Zenoh |");
    println!("|---|---|---|---|");
    for (name, hop) in
        [("raw Zenoh, publisher -> subscriber (the floor)", floor), ("the graph: transformer -> infer", cross)]
    {
        println!(
            "| {name} | {} | {:.0} / {:.0} / {:.0} | {:.2}x / {:.2}x |",
            hop.len(),
            percentile(hop, 0.5),
            percentile(hop, 0.99),
            percentile(hop, 0.999),
            percentile(hop, 0.5) / percentile(floor, 0.5),
            percentile(hop, 0.99) / percentile(floor, 0.99),
        );
    }
}

/// Raw Zenoh from the capture namespace to the inference one, at the graph's rate and sample
/// size, with the link's session settings: the latencies go to `zenoh-floor.txt`.
fn raw_zenoh(bin_dir: &Path, work: &Path, seconds: f64) -> anyhow::Result<()> {
    let endpoint = |host: usize| format!("tcp/{}:7448", ADDRESSES[host]);
    let probe = |host: usize, role: &str| {
        let mut command = Command::new("ip");
        command
            .args(["netns", "exec", NAMESPACES[host]])
            .arg(bin_dir.join("mpf-bench"))
            .args(["zenoh-probe", "--role", role, "--listen", &endpoint(host), "--connect", &endpoint(1 - host)])
            .args(["--samples", &format!("{}", (seconds * 240.0) as usize)]);
        command
    };
    let mut subscriber = probe(1, "subscriber")
        .arg("--out")
        .arg(work.join("zenoh-floor.txt"))
        .spawn()
        .context("cannot start the Zenoh subscriber")?;
    let publisher = probe(0, "publisher").status().context("cannot start the Zenoh publisher")?;
    let subscriber = subscriber.wait()?;
    if !publisher.success() || !subscriber.success() {
        bail!("raw Zenoh failed (publisher {publisher}, subscriber {subscriber})");
    }
    Ok(())
}
