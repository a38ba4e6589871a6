//! `mpf echo`: live samples of a topic, one JSON line each.

use super::parse_duration;
use node_kit::{IpcService, Next, NodeContext, Waitable};
use std::io::Write;
use std::path::Path;
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// Print the samples of a running pipeline's topic as JSON lines (the latest one at once).
///
/// Example: mpf echo 1a2b3c4d transformer.hand_in_object --count 5
#[derive(Debug, clap::Args)]
#[command(verbatim_doc_comment)]
pub struct EchoArgs {
    /// The run: its id, a unique id prefix, or its pipeline name (see `mpf ps`).
    pub run: String,
    /// The topic, `node.output` (as `mpf check` lists them).
    pub topic: String,
    /// Stop after this many samples.
    #[arg(long)]
    pub count: Option<u64>,
    /// Stop after this long.
    #[arg(long, value_parser = parse_duration)]
    pub duration: Option<Duration>,
}

pub fn execute(args: EchoArgs, run_root: &Path) -> anyhow::Result<ExitCode> {
    let run = launcher::find_run(run_root, &args.run)?;
    let wanted = args.topic.trim_start_matches('/').replace('/', ".");
    let topic = run.topics.iter().find(|t| t.name == wanted).cloned().ok_or_else(|| {
        anyhow::anyhow!(
            "run {} has no topic `{wanted}`; it has: {}",
            run.run_id,
            run.topics.iter().map(|t| t.name.as_str()).collect::<Vec<_>>().join(", ")
        )
    })?;
    let spec = super::attached_reader_spec(&run, format!("echo-{}", std::process::id()), "echo", "echo", topic);
    let context = NodeContext::<IpcService>::new(spec)?;
    let inboxes = context.subscribe_all()?;
    let waitables: Vec<&dyn Waitable<IpcService>> =
        inboxes.iter().map(|i| i.as_ref() as &dyn Waitable<IpcService>).collect();
    let started = Instant::now();
    let mut printed = 0u64;
    let mut run_stopped = false;
    let stdout = std::io::stdout();
    let mut line = Vec::new();
    context.run(&waitables, |_| {
        let mut out = stdout.lock();
        // The runner calls once more after a stop (to drain): never print past --count.
        if args.count.is_some_and(|c| printed >= c) {
            return Ok(Next::Stop);
        }
        for inbox in &inboxes {
            while let Some(sample) = inbox.receive_any()? {
                line.clear();
                sample.write_json(&mut line);
                line.push(b'\n');
                out.write_all(&line)?;
                printed += 1;
                if args.count.is_some_and(|c| printed >= c) {
                    out.flush()?;
                    return Ok(Next::Stop);
                }
            }
        }
        out.flush()?;
        // Never outlive the run (its bus files go with it).
        if !run.is_alive() {
            eprintln!("run {} has stopped", run.run_id);
            run_stopped = true;
            return Ok(Next::Stop);
        }
        Ok(match args.duration {
            Some(d) if started.elapsed() >= d => Next::Stop,
            Some(d) => Next::WaitFor(d - started.elapsed()),
            None => Next::WaitFor(Duration::from_millis(500)),
        })
    })?;
    drop(inboxes);
    drop(context);
    if run_stopped {
        // The run's launcher removed its bus files while we were attached; what is left under
        // its prefix is ours (this process's node), and nobody else's any more.
        for file in run.domain().shm_files() {
            let _ = std::fs::remove_file(file);
        }
    }
    Ok(ExitCode::SUCCESS)
}
