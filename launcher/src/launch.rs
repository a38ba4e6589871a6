//! A whole launch: run directory, bus domain and services, node specs, supervision, cleanup.

use crate::layout::RunLayout;
use crate::outcome::outcome;
pub use crate::outcome::{NodeReport, RunOutcome, StopReason};
use crate::runs::{self, RunRecord};
use crate::signals;
pub use crate::specs::REALTIME_ENV;
use crate::specs::{topic_refs, Launch, SpecWriter};
use crate::supervisor::{
    Decision, ExitKind, ManagedNode, NodePaths, NodePolicy, NodeStatus, Supervisor, SupervisorEvent,
};
use anyhow::{bail, Context};
use node_kit::{create_topic, BusDomain, IpcService, TopicHandles, TopicQos, TopicRef};
use pipeline_spec::{NodeKindDescriptor, NodeRole, Pipeline};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// How to launch.
#[derive(Debug, Clone)]
pub struct LaunchOptions {
    /// Where run directories live (`$MPF_RUN_DIR` or `/tmp/mpf/runs`).
    pub run_root: PathBuf,
    /// Where the node binaries are (by default, beside the `mpf` executable).
    pub bin_dir: PathBuf,
    /// Stop after this long (None: until the sources finish or a signal).
    pub duration: Option<Duration>,
    /// Use this run id instead of a fresh one.
    pub run_id: Option<String>,
    /// How long a node may take to open its ports.
    pub ready_timeout: Duration,
}

/// Checks every node binary exists before anything starts; names each missing one.
pub fn check_binaries(pipeline: &Pipeline, bin_dir: &Path) -> anyhow::Result<()> {
    let missing: Vec<String> = pipeline
        .nodes
        .iter()
        .filter(|n| !bin_dir.join(&n.binary).is_file())
        .map(|n| format!("node `{}` (kind {}) needs `{}`", n.id, n.kind, n.binary))
        .collect();
    if !missing.is_empty() {
        let profile =
            if bin_dir.ends_with("debug") { "cargo build --workspace" } else { "cargo build --release --workspace" };
        bail!(
            "node binaries not found in {}:\n  {}\nbuild them with `{profile}` (or point --bin-dir at them)",
            bin_dir.display(),
            missing.join("\n  ")
        );
    }
    Ok(())
}

fn qos(pipeline: &Pipeline, subscribers: usize) -> TopicQos {
    TopicQos {
        buffer_size: pipeline.bus.buffer_size,
        history: pipeline.bus.history,
        max_subscribers: subscribers + pipeline.bus.spare_subscribers,
        // Two, so a restarted publisher can join before its dead predecessor is cleaned up; a
        // third on a graph across hosts, for the link's own publisher on the topics it mirrors.
        max_publishers: if pipeline.hosts.is_empty() { 2 } else { 3 },
        max_nodes: pipeline.nodes.len() + pipeline.bus.spare_nodes + 4,
        backpressure: pipeline.bus.backpressure.unwrap_or(false),
    }
}

struct Prepared {
    supervisor: Supervisor,
    _topics: Vec<TopicHandles>,
    _bus_node: node_kit::BusNode,
}

/// Creates the topics of `pipeline` in `domain`, writes the node specs and builds the
/// supervisor (nothing started yet).
fn prepare(
    pipeline: &Pipeline,
    kinds: &[NodeKindDescriptor],
    options: &LaunchOptions,
    run_id: &str,
    domain: &BusDomain,
    layout: &RunLayout,
    launch: Launch<'_>,
) -> anyhow::Result<Prepared> {
    for dir in [layout.specs_dir(), layout.logs_dir()] {
        std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let dead = domain.cleanup_dead_nodes::<IpcService>()?;
    if dead > 0 {
        tracing::info!(dead, "cleaned up dead bus nodes before start");
    }
    let bus_node = domain.node::<IpcService>(&format!("launcher-{}", std::process::id()))?;
    let mut handles = create_topics(&bus_node, pipeline)?;
    // A lock-stepped run (never an attach: attached nodes are not waited for) has a status topic
    // every node reports its counts on.
    let lockstep =
        (pipeline.bus.lockstep && matches!(launch, Launch::Fresh)).then(|| node_kit::lockstep::LockstepSpec {
            reporting_nodes: pipeline.nodes.iter().filter(|n| !n.inputs.is_empty()).map(|n| n.id.clone()).collect(),
        });
    if lockstep.is_some() {
        handles.push(node_kit::lockstep::create_lockstep_service(&bus_node, pipeline.nodes.len())?);
    }
    let specs = SpecWriter {
        pipeline,
        run_id,
        domain,
        layout,
        launch,
        refs: topic_refs(pipeline, launch.known_topics()),
        summary: pipeline
            .nodes
            .iter()
            .map(|n| (n.id.clone(), serde_json::json!({ "kind": n.kind, "config": n.config })))
            .collect(),
        lockstep: lockstep.clone(),
    };
    let mut managed = Vec::new();
    for node in &pipeline.nodes {
        let spec = specs.spec(node);
        let spec_path = layout.spec_file(&node.id);
        std::fs::write(&spec_path, serde_json::to_vec_pretty(&spec)?)
            .with_context(|| format!("cannot write {}", spec_path.display()))?;
        let descriptor = kinds.iter().find(|k| k.kind == node.kind);
        managed.push(ManagedNode::new(
            node.id.clone(),
            options.bin_dir.join(&node.binary),
            NodePaths { spec: spec_path, log: layout.log_file(&node.id), ready: layout.ready_file(&node.id) },
            NodePolicy {
                restart: node.restart,
                required: node.required,
                is_source: descriptor.is_some_and(|k| k.role == NodeRole::Source),
                is_recorder: descriptor.is_some_and(|k| k.accepts_any_input),
                realtime: spec.realtime,
                grace: Duration::from_millis(node.shutdown_grace_ms),
            },
        ));
    }
    Ok(Prepared {
        supervisor: Supervisor { nodes: managed, lockstep: lockstep.is_some() },
        _topics: handles,
        _bus_node: bus_node,
    })
}

/// Every topic the pipeline's nodes write, sized for its readers.
fn create_topics(bus_node: &node_kit::BusNode, pipeline: &Pipeline) -> anyhow::Result<Vec<TopicHandles>> {
    let mut handles = Vec::new();
    for topic in &pipeline.topics {
        handles.push(create_topic(bus_node, &topic.name, topic.ty, qos(pipeline, topic.subscribers.len()))?);
        tracing::debug!(topic = %topic.name, ty = %topic.ty, "topic created");
    }
    Ok(handles)
}

fn report_event(event: &SupervisorEvent) {
    match event {
        SupervisorEvent::Exited { node, exit, decision, log_tail } => {
            let tail = if log_tail.is_empty() {
                String::new()
            } else {
                format!("\n  last lines:\n    {}", log_tail.join("\n    "))
            };
            match decision {
                Decision::Restart { after } => tracing::warn!("node `{node}` {exit}; restarting in {after:?}{tail}"),
                Decision::Finished => tracing::info!("node `{node}` finished"),
                Decision::Failed => tracing::error!("node `{node}` {exit} and will not be restarted{tail}"),
            }
        }
        SupervisorEvent::Restarted { node, pid, restarts } => {
            tracing::info!("node `{node}` restarted (pid {pid}, restart {restarts})")
        }
    }
}

/// Why start-up stopped: a Ctrl-C is an interruption, not a failed node; otherwise the node
/// that exited or never became ready is named.
fn startup_failed(supervisor: &mut Supervisor, error: &anyhow::Error) -> StopReason {
    let interrupted = signals::stop_requests() > 0;
    if interrupted {
        tracing::info!("interrupted during start-up");
    } else {
        tracing::error!("{}", node_kit::error_chain(error));
    }
    let failed = supervisor.nodes.iter().find(|n| n.status == NodeStatus::Failed).map(|n| n.id.clone());
    supervisor.shutdown();
    match (interrupted, failed) {
        (true, _) => StopReason::Signal,
        (false, Some(node)) => StopReason::StartupFailed(node),
        (false, None) => StopReason::StartupFailed(String::from("?")),
    }
}

/// Supervises until a stop condition, then shuts down in order.
/// Forwards what nodes append to `<run dir>/alerts` to the console, line by line.
struct AlertFeed {
    path: PathBuf,
    offset: u64,
    checked: Instant,
}

impl AlertFeed {
    fn new(layout: &RunLayout) -> Self {
        Self { path: layout.alerts_file(), offset: 0, checked: Instant::now() }
    }

    fn forward(&mut self) {
        if self.checked.elapsed() < Duration::from_millis(100) {
            return;
        }
        self.checked = Instant::now();
        let Ok(bytes) = std::fs::read(&self.path) else { return };
        let Some(new) = bytes.get(self.offset as usize..) else { return };
        // Only whole lines: a node may be half-way through appending one.
        let Some(end) = new.iter().rposition(|b| *b == b'\n') else { return };
        for line in String::from_utf8_lossy(&new[..end]).lines() {
            tracing::warn!("{line}");
        }
        self.offset += end as u64 + 1;
    }
}

fn supervise(
    supervisor: &mut Supervisor,
    options: &LaunchOptions,
    target: Option<&RunRecord>,
    alerts: &mut AlertFeed,
) -> StopReason {
    let started = Instant::now();
    let mut last_target_check = Instant::now();
    let has_sources = supervisor.nodes.iter().any(|n| n.policy.is_source);
    let reason = loop {
        if signals::stop_requests() > 0 {
            break StopReason::Signal;
        }
        if options.duration.is_some_and(|d| started.elapsed() >= d) {
            break StopReason::DurationElapsed;
        }
        let mut lockstep_broken = None;
        for event in supervisor.poll() {
            report_event(&event);
            if let SupervisorEvent::Exited { node, exit, decision, .. } = &event {
                if supervisor.lockstep && (*exit != ExitKind::Success || *decision != Decision::Finished) {
                    lockstep_broken =
                        Some(StopReason::LockstepNodeExited { node: node.clone(), exit: exit.to_string() });
                }
            }
        }
        if let Some(reason) = lockstep_broken {
            tracing::error!("{reason}");
            break reason;
        }
        if let Some(failed) = supervisor.nodes.iter().find(|n| n.policy.required && n.status == NodeStatus::Failed) {
            break StopReason::RequiredNodeFailed(failed.id.clone());
        }
        let done = |n: &ManagedNode| matches!(n.status, NodeStatus::Finished | NodeStatus::Failed);
        if has_sources && supervisor.nodes.iter().filter(|n| n.policy.is_source).all(done) {
            break StopReason::SourcesFinished;
        }
        if supervisor.nodes.iter().all(done) {
            break StopReason::AllNodesFinished;
        }
        if let Some(target) = target {
            if last_target_check.elapsed() > Duration::from_millis(200) {
                last_target_check = Instant::now();
                if !target.is_alive() {
                    break StopReason::TargetRunEnded;
                }
            }
        }
        alerts.forward();
        std::thread::sleep(Duration::from_millis(5));
    };
    tracing::info!(?reason, "stopping: sources first, the rest after they drain");
    supervisor.shutdown();
    reason
}

/// Runs a pipeline to its end: fresh domain, services up front, nodes supervised, ordered
/// drain, bus files removed.
pub fn run_pipeline(
    pipeline: &Pipeline,
    kinds: &[NodeKindDescriptor],
    options: &LaunchOptions,
) -> anyhow::Result<RunOutcome> {
    check_binaries(pipeline, &options.bin_dir)?;
    signals::install();
    if std::env::var(REALTIME_ENV).is_ok_and(|v| v == "off") && pipeline.nodes.iter().any(|n| !n.realtime.is_default())
    {
        tracing::info!("the pipeline's realtime settings are ignored ({REALTIME_ENV}=off)");
    }
    let run_id = options.run_id.clone().unwrap_or_else(runs::new_run_id);
    let run_dir = runs::run_dir(&options.run_root, &run_id);
    if run_dir.join("run.json").exists() {
        if let Ok(existing) =
            std::fs::read_to_string(run_dir.join("run.json")).map(|t| serde_json::from_str::<RunRecord>(&t))
        {
            if existing.as_ref().is_ok_and(|r| r.is_alive()) {
                bail!("run `{run_id}` is already running under {}", run_dir.display());
            }
        }
        // A finished run's logs, specs and summaries are never deleted by a new run.
        bail!(
            "run `{run_id}` already exists under {} (a finished run: its logs, specs and summaries); \
             choose another --run-id, or delete that directory to reuse the id",
            run_dir.display()
        );
    }
    // Checked before anything is created: a refused run leaves no directory behind.
    let domain = BusDomain::for_run(&run_id, &run_dir);
    domain.check_paths()?;
    std::fs::create_dir_all(&run_dir).with_context(|| format!("cannot create run directory {}", run_dir.display()))?;

    let layout = RunLayout::new(&run_dir);
    let mut prepared = prepare(pipeline, kinds, options, &run_id, &domain, &layout, Launch::Fresh)?;
    let record = RunRecord {
        run_id: run_id.clone(),
        pipeline: pipeline.name.clone(),
        pipeline_file: pipeline.files.first().map(|p| p.display().to_string()).unwrap_or_default(),
        launcher_pid: std::process::id(),
        started_unix_ms: node_kit::now_ns() / 1_000_000,
        bus_prefix: domain.prefix.clone(),
        bus_root: domain.root.to_string_lossy().into_owned(),
        buffer_size: pipeline.bus.buffer_size,
        topics: pipeline.topics.iter().map(|t| TopicRef { name: t.name.clone(), ty: t.ty }).collect(),
        nodes: pipeline.nodes.iter().map(|n| n.id.clone()).collect(),
    };
    runs::write_record(&run_dir, &record)?;
    tracing::info!(run = %run_id, pipeline = %pipeline.name, dir = %run_dir.display(), "run started");

    let reason = match prepared.supervisor.start_all(options.ready_timeout) {
        Ok(()) => {
            print_announcements(&layout);
            supervise(&mut prepared.supervisor, options, None, &mut AlertFeed::new(&layout))
        }
        Err(e) => startup_failed(&mut prepared.supervisor, &e),
    };
    let result = outcome(&run_id, &run_dir, reason, &prepared.supervisor);
    drop(prepared);
    cleanup_domain(&domain);
    Ok(result)
}

/// What the nodes asked to tell the user once the graph is up (a live view's URL).
fn print_announcements(layout: &RunLayout) {
    let dir = layout.announcements_dir();
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir).into_iter().flatten().flatten().map(|e| e.path()).collect();
    files.sort();
    for file in files {
        if let Ok(text) = std::fs::read_to_string(&file) {
            tracing::info!("{}", text.trim());
        }
    }
}

/// Removes a domain's bus files once none of its nodes is alive.
fn cleanup_domain(domain: &BusDomain) {
    let _ = domain.cleanup_dead_nodes::<IpcService>();
    match domain.alive_nodes::<IpcService>() {
        Ok(alive) if alive.is_empty() => domain.remove_files(),
        Ok(alive) => tracing::warn!(?alive, "bus nodes still alive in the domain; leaving its files"),
        Err(e) => tracing::warn!("cannot list the domain's nodes: {}", node_kit::error_chain(&e)),
    }
}

/// Starts extra nodes inside a running pipeline's domain, supervises them until a signal or
/// until that pipeline stops.
pub fn attach_to_run(
    target: &RunRecord,
    fragment: &Pipeline,
    kinds: &[NodeKindDescriptor],
    options: &LaunchOptions,
) -> anyhow::Result<RunOutcome> {
    check_binaries(fragment, &options.bin_dir)?;
    signals::install();
    for node in &fragment.nodes {
        if target.nodes.contains(&node.id) {
            bail!(
                "node id `{}` is already used by run `{}`; give the attached node another id",
                node.id,
                target.run_id
            );
        }
    }
    let attach_id = format!("attach-{}", runs::new_run_id());
    let target_dir = runs::run_dir(&options.run_root, &target.run_id);
    let launch_dir = target_dir.join(&attach_id);
    let domain = target.domain();
    let layout = RunLayout::new(&launch_dir);
    let launch = Launch::Attach { target_topics: &target.topics };
    let mut prepared = prepare(fragment, kinds, options, &target.run_id, &domain, &layout, launch)?;
    tracing::info!(run = %target.run_id, nodes = ?fragment.nodes.iter().map(|n| &n.id).collect::<Vec<_>>(), "attaching");
    let reason = match prepared.supervisor.start_all(options.ready_timeout) {
        Ok(()) => {
            print_announcements(&layout);
            supervise(&mut prepared.supervisor, options, Some(target), &mut AlertFeed::new(&layout))
        }
        Err(e) => startup_failed(&mut prepared.supervisor, &e),
    };
    Ok(outcome(&attach_id, &launch_dir, reason, &prepared.supervisor))
}
