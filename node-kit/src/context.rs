//! The node runner: opens ports from the spec, waits without spinning, drains on shutdown.

use crate::bus_error::bus_error;
use crate::domain::BusDomain;
use crate::lockstep::{LockstepGate, LockstepReporter, PortCounters};
use crate::ports::{socket_path, AnyInbox, Inbox, OpenAnyInbox, Outbox, WaitSource, Waitable};
use crate::spec::{NodeSpec, Transport};
use crate::IpcService;
use anyhow::{anyhow, bail, Context};
use bus_types::BusSample;
use iceoryx2::node::Node;
use iceoryx2::prelude::{CallbackProgression, SynchronousMultiplexing, WaitSetBuilder};
use iceoryx2::service::Service;
use iceoryx2::waitset::WaitSetRunResult;
use pipeline_spec::{In, OptIn, OptOut, Out};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

/// Why the node's step function is being called.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// Once, before the first wait.
    Started,
    /// An input was notified: drain the inboxes.
    Input,
    /// The requested wait elapsed.
    Timeout,
    /// SIGINT/SIGTERM: drain what is queued, flush, and return; this is the last call.
    Shutdown,
}

/// What the node wants after a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Next {
    /// Sleep until an input arrives (or a shutdown request).
    Wait,
    /// Sleep at most this long.
    WaitFor(Duration),
    /// Finish now (the shutdown step still runs).
    Stop,
}

/// Below this, a timed wait is a plain sleep: the reactor's timeout is millisecond-grained.
const PRECISE_SLEEP_BELOW: Duration = Duration::from_millis(2);
/// The longest a node with inputs sleeps without looking at them. A wake-up lost by the event
/// service (seen once in a 60 s, 240 Hz benchmark: a node slept 17 s with samples queued)
/// then costs at most this much latency instead of a stall.
pub const INPUT_WATCHDOG: Duration = Duration::from_millis(20);

/// A node's handle on its pipeline: its spec and its bus node.
pub struct NodeContext<S: Service = IpcService> {
    pub spec: NodeSpec,
    node: Node<S>,
    counters: PortCounters,
    /// Present in lock-step runs: this node's counts after every step.
    reporter: Option<std::cell::RefCell<LockstepReporter<S>>>,
}

impl<S: Service + 'static> NodeContext<S>
where
    iceoryx2::port::listener::Listener<S>: SynchronousMultiplexing,
{
    /// Joins the spec's bus domain, first cleaning up after dead nodes (a crashed predecessor).
    pub fn new(spec: NodeSpec) -> anyhow::Result<Self> {
        let domain = BusDomain { prefix: spec.bus_prefix.clone(), root: PathBuf::from(&spec.bus_root) };
        let dead = domain.cleanup_dead_nodes::<S>()?;
        if dead > 0 {
            tracing::info!(dead, "cleaned up dead bus nodes before start");
        }
        let node = domain.node::<S>(&spec.node_id)?;
        // Installs iceoryx2's SIGINT/SIGTERM handler now rather than at the first wait, so a
        // signal during start-up is seen as a request to stop, not a kill.
        let _ = node.wait(Duration::ZERO);
        let reporter = match &spec.lockstep {
            Some(_) => Some(std::cell::RefCell::new(LockstepReporter::open(&node, &spec.node_id)?)),
            None => None,
        };
        Ok(Self { spec, node, counters: PortCounters::default(), reporter })
    }

    /// In a lock-stepped run, what a source waits on before releasing its next item: the
    /// graph's idle test over every node's counts (`None` in a free-running run).
    pub fn lockstep_gate(&self) -> anyhow::Result<Option<LockstepGate<S>>> {
        match &self.spec.lockstep {
            Some(spec) => Ok(Some(LockstepGate::open(&self.node, spec, self.counters.clone(), &self.spec.node_id)?)),
            None => Ok(None),
        }
    }

    fn report_lockstep(&self) -> anyhow::Result<()> {
        match &self.reporter {
            Some(reporter) => reporter.borrow_mut().report(&self.counters),
            None => Ok(()),
        }
    }

    /// The node's config as its own type.
    pub fn config<T: serde::de::DeserializeOwned>(&self) -> anyhow::Result<T> {
        self.spec.config()
    }

    /// Where a node leaves a summary for `mpf run` to print at exit, when started by the
    /// launcher.
    pub fn summary_dir(&self) -> Option<PathBuf> {
        self.spec.files.as_ref().map(|files| PathBuf::from(&files.summaries_dir))
    }

    /// Where a recorder reports what it lost, when started by the launcher.
    pub fn losses_dir(&self) -> Option<PathBuf> {
        self.spec.files.as_ref().map(|files| PathBuf::from(&files.losses_dir))
    }

    /// Where a node leaves figures for a program to read after the run (read by
    /// `mpf eval --online`), when started by the launcher.
    pub fn scores_dir(&self) -> Option<PathBuf> {
        self.spec.files.as_ref().map(|files| PathBuf::from(&files.scores_dir))
    }

    /// Tells the person running the graph something once it is up (a URL to open): the
    /// launcher prints it after every node is ready. Outside a launcher it is logged.
    pub fn announce(&self, text: &str) -> anyhow::Result<()> {
        tracing::info!("{text}");
        let Some(files) = &self.spec.files else { return Ok(()) };
        let dir = PathBuf::from(&files.announcements_dir);
        std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let file = dir.join(format!("{}.txt", self.spec.node_id));
        std::fs::write(&file, text).with_context(|| format!("cannot write {}", file.display()))
    }

    /// Tells the person running the graph, while it runs, that something needs them (a peer
    /// host gone silent): logged, and appended to `<run dir>/alerts`, which the launcher
    /// forwards to its console as it goes.
    pub fn alert(&self, text: &str) {
        tracing::warn!("{text}");
        let Some(files) = &self.spec.files else { return };
        let line = format!("{}: {}\n", self.spec.node_id, text.replace('\n', " "));
        let appended = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&files.alerts)
            .and_then(|mut f| std::io::Write::write_all(&mut f, line.as_bytes()));
        if let Err(e) = appended {
            tracing::warn!("cannot append to the run's alerts: {e}");
        }
    }

    /// The bus domain this node runs in.
    pub fn domain(&self) -> crate::BusDomain {
        crate::BusDomain { prefix: self.spec.bus_prefix.clone(), root: PathBuf::from(&self.spec.bus_root) }
    }

    /// This node's progress counter and what an earlier start
    /// of it recorded (0 on a first start), when started by the launcher.
    pub fn progress(&self) -> anyhow::Result<Option<(crate::Progress, u64)>> {
        let Some(files) = &self.spec.files else { return Ok(None) };
        crate::Progress::open(std::path::Path::new(&files.progress), crate::start_number() <= 1).map(Some)
    }

    /// Whether SIGINT or SIGTERM reached this process: once a bus node exists, iceoryx2's
    /// handler owns them, so a process with its own loop (the capture console) asks here.
    pub fn termination_requested(&self) -> bool {
        self.node.wait(std::time::Duration::ZERO).is_err()
    }

    /// Opens a required input, declared by its node kind as a typed constant.
    pub fn input<T: BusSample>(&self, port: &In<T>) -> anyhow::Result<Inbox<S, T>> {
        self.subscribe(port.name())
    }

    /// Opens an optional input if the pipeline wires it.
    pub fn optional_input<T: BusSample>(&self, port: &OptIn<T>) -> anyhow::Result<Option<Inbox<S, T>>> {
        self.subscribe_optional(port.name())
    }

    /// Opens an output the node always writes.
    pub fn output<T: BusSample>(&self, port: &Out<T>) -> anyhow::Result<Outbox<S, T>> {
        self.publish(port.name())
    }

    /// Opens an optional output if the pipeline declares it.
    pub fn optional_output<T: BusSample>(&self, port: &OptOut<T>) -> anyhow::Result<Option<Outbox<S, T>>> {
        self.publish_optional(port.name())
    }

    /// Opens the single-topic input `name` with its declared type `T`.
    fn subscribe<T: BusSample>(&self, name: &str) -> anyhow::Result<Inbox<S, T>> {
        let input = self.spec.input(name)?;
        let [topic] = input.topics.as_slice() else {
            bail!(
                "input `{name}` of node `{}` reads {} topics; a typed input reads exactly one",
                self.spec.node_id,
                input.topics.len()
            );
        };
        let ty = topic.ty;
        if ty != T::TOPIC_TYPE {
            bail!(
                "input `{name}` of node `{}` is wired to `{}` ({ty}), but the node reads {}",
                self.spec.node_id,
                topic.name,
                T::TOPIC_TYPE
            );
        }
        let taken = self.counters.register(&topic.name, crate::lockstep::Direction::Taken);
        match self.spec.transport {
            Transport::Iceoryx2 => Inbox::open(&self.node, &topic.name, input.buffer_size, taken),
            Transport::UnixSockets => Inbox::open_socket(&topic.name, self.reader_socket(&topic.name), taken),
        }
    }

    fn reader_socket(&self, topic: &str) -> PathBuf {
        socket_path(std::path::Path::new(&self.spec.bus_root), topic, &self.spec.node_id)
    }

    /// Opens input `name` if it is wired (optional inputs).
    fn subscribe_optional<T: BusSample>(&self, name: &str) -> anyhow::Result<Option<Inbox<S, T>>> {
        if self.spec.inputs.iter().any(|i| i.name == name) {
            self.subscribe(name).map(Some)
        } else {
            Ok(None)
        }
    }

    /// Opens every topic of every input, whatever its type (loggers).
    pub fn subscribe_all(&self) -> anyhow::Result<Vec<Box<dyn AnyInbox<S>>>> {
        let mut inboxes = Vec::new();
        for input in &self.spec.inputs {
            for topic in &input.topics {
                let ty = topic.ty;
                inboxes.push(ty.visit(OpenAnyInbox {
                    node: &self.node,
                    topic: &topic.name,
                    buffer_size: input.buffer_size,
                    taken: self.counters.register(&topic.name, crate::lockstep::Direction::Taken),
                    socket: (self.spec.transport == Transport::UnixSockets).then(|| self.reader_socket(&topic.name)),
                })?);
            }
        }
        Ok(inboxes)
    }

    /// Opens output `name` if the pipeline declares it (optional outputs: trials a source may
    /// forward).
    fn publish_optional<T: BusSample>(&self, name: &str) -> anyhow::Result<Option<Outbox<S, T>>> {
        if self.spec.outputs.iter().any(|o| o.name == name) {
            self.publish(name).map(Some)
        } else {
            Ok(None)
        }
    }

    /// Opens output `name`, checking it carries `T`.
    fn publish<T: BusSample>(&self, name: &str) -> anyhow::Result<Outbox<S, T>> {
        let output = self.spec.output(name)?;
        let ty = output.topic.ty;
        if ty != T::TOPIC_TYPE {
            bail!(
                "output `{name}` of node `{}` is declared as {ty}, but the node writes {}",
                self.spec.node_id,
                T::TOPIC_TYPE
            );
        }
        let sent = self.counters.register(&output.topic.name, crate::lockstep::Direction::Sent);
        match self.spec.transport {
            Transport::Iceoryx2 => {
                Outbox::open(&self.node, &output.topic.name, &self.spec.node_id, sent, self.spec.backpressure)
            }
            Transport::UnixSockets => {
                let peers = self.spec.socket_peers.get(&output.topic.name).cloned().unwrap_or_default();
                Outbox::open_sockets(
                    &output.topic.name,
                    &self.spec.node_id,
                    peers.into_iter().map(PathBuf::from).collect(),
                    sent,
                )
            }
        }
    }

    /// Runs the node: calls `step` once at start, then after every wake-up, and a last time
    /// with [`Wake::Shutdown`] on SIGINT/SIGTERM or after it returned [`Next::Stop`].
    pub fn run(
        &self,
        inputs: &[&dyn Waitable<S>],
        mut step: impl FnMut(Wake) -> anyhow::Result<Next>,
    ) -> anyhow::Result<()> {
        crate::realtime::apply_in_node(&self.spec.realtime);
        if let Some(ready) = self.spec.files.as_ref().map(|files| &files.ready) {
            std::fs::write(ready, std::process::id().to_string())
                .with_context(|| format!("cannot write ready file {ready}"))?;
        }
        let mut next = step(Wake::Started)?;
        self.report_lockstep()?;
        if inputs.is_empty() {
            self.run_without_inputs(&mut next, &mut step)?;
        } else {
            self.run_with_inputs(inputs, &mut next, &mut step)?;
        }
        tracing::debug!("draining before exit");
        step(Wake::Shutdown)?;
        self.report_lockstep()?;
        Ok(())
    }

    fn run_without_inputs(
        &self,
        next: &mut Next,
        step: &mut impl FnMut(Wake) -> anyhow::Result<Next>,
    ) -> anyhow::Result<()> {
        loop {
            let wait = match *next {
                Next::Stop => return Ok(()),
                Next::Wait => Duration::from_millis(100),
                Next::WaitFor(d) => d,
            };
            if wait < PRECISE_SLEEP_BELOW {
                std::thread::sleep(wait);
                if self.node.wait(Duration::ZERO).is_err() {
                    return Ok(());
                }
            } else if self.node.wait(wait).is_err() {
                return Ok(());
            }
            *next = if *next == Next::Wait { Next::Wait } else { step(Wake::Timeout)? };
            self.report_lockstep()?;
        }
    }

    fn run_with_inputs(
        &self,
        inputs: &[&dyn Waitable<S>],
        next: &mut Next,
        step: &mut impl FnMut(Wake) -> anyhow::Result<Next>,
    ) -> anyhow::Result<()> {
        let mut listeners = Vec::new();
        let mut fds = Vec::new();
        for input in inputs {
            match input.wait_source() {
                WaitSource::Listener(l) => listeners.push(l),
                WaitSource::Fd(fd) => fds.push(fd),
            }
        }
        if !fds.is_empty() {
            // The socket baseline polls its sockets; a lock-step gate (a bus listener) is not
            // supported there.
            if !listeners.is_empty() {
                bail!("a node cannot wait on sockets and bus listeners at once");
            }
            return self.run_with_sockets(&fds, next, step);
        }
        let waitset =
            WaitSetBuilder::new().create::<S>().map_err(|e| bus_error(format_args!("cannot create a wait set"), e))?;
        let mut guards = Vec::with_capacity(inputs.len());
        for listener in &listeners {
            guards.push(
                waitset
                    .attach_notification(*listener)
                    .map_err(|e| bus_error(format_args!("cannot attach an input to the wait set"), e))?,
            );
        }
        // Samples may already be queued (history, or sent before we attached).
        *next = match *next {
            Next::Stop => return Ok(()),
            _ => step(Wake::Input)?,
        };
        self.report_lockstep()?;
        loop {
            let timeout = match *next {
                Next::Stop => return Ok(()),
                Next::Wait => INPUT_WATCHDOG,
                Next::WaitFor(d) => d.min(INPUT_WATCHDOG),
            };
            // A wait under the wait set's millisecond grain (a link polling its carrier) is
            // slept in slices watching the inputs, not rounded up to a millisecond.
            if matches!(*next, Next::WaitFor(d) if d < PRECISE_SLEEP_BELOW) {
                let Some(wake) = self.sleep_watching(&listeners, timeout) else { return Ok(()) };
                *next = step(wake)?;
                self.report_lockstep()?;
                continue;
            }
            // `wait = "spin"`: poll the inputs for a while first; a sample seen here costs no
            // wake-up (the scheduler's latency is most of a hop's).
            let Some(timeout) = self.spin_first(&listeners, timeout) else {
                *next = step(Wake::Input)?;
                self.report_lockstep()?;
                continue;
            };
            let mut notified = false;
            let result = waitset
                .wait_and_process_once_with_timeout(
                    |_| {
                        notified = true;
                        CallbackProgression::Continue
                    },
                    timeout,
                )
                .map_err(|e| bus_error(format_args!("waiting for input failed"), e))?;
            if matches!(result, WaitSetRunResult::TerminationRequest | WaitSetRunResult::Interrupt) {
                return Ok(());
            }
            // Notifications coalesce: consume them all, then drain every inbox in the step.
            for listener in &listeners {
                let _ = listener.try_wait(|_| {});
            }
            *next = step(if notified { Wake::Input } else { Wake::Timeout })?;
            self.report_lockstep()?;
        }
    }
}

impl<S: Service + 'static> NodeContext<S>
where
    iceoryx2::port::listener::Listener<S>: SynchronousMultiplexing,
{
    /// With `wait = "spin"`, polls the inputs for up to the spin time: None when one arrived,
    /// else what is left of `timeout` to wait.
    fn spin_first(&self, listeners: &[&iceoryx2::port::listener::Listener<S>], timeout: Duration) -> Option<Duration> {
        let pipeline_spec::WaitStrategy::Spin { spin_us } = self.spec.realtime.wait else { return Some(timeout) };
        let spin = Duration::from_micros(spin_us).min(timeout);
        if spin_for_input(listeners, spin) {
            return None;
        }
        Some(timeout - spin)
    }

    /// Sleeps `wait` in slices of at most 50 us, looking at `listeners` between them: the wake
    /// (an input as soon as one is notified, its notifications consumed as `spin_for_input`
    /// does), or None on a termination request.
    fn sleep_watching(&self, listeners: &[&iceoryx2::port::listener::Listener<S>], wait: Duration) -> Option<Wake> {
        const SLICE: Duration = Duration::from_micros(50);
        let deadline = std::time::Instant::now() + wait;
        loop {
            let mut notified = false;
            for listener in listeners {
                notified |= listener.try_wait(|_| {}).is_ok_and(|n| n > 0);
            }
            if self.node.wait(Duration::ZERO).is_err() {
                return None;
            }
            let now = std::time::Instant::now();
            if notified || now >= deadline {
                return Some(if notified { Wake::Input } else { Wake::Timeout });
            }
            std::thread::sleep(SLICE.min(deadline - now));
        }
    }
}

/// Polls `listeners` for up to `spin`; true as soon as one was notified (its notifications are
/// consumed: the step drains every inbox anyway).
fn spin_for_input<S: Service>(listeners: &[&iceoryx2::port::listener::Listener<S>], spin: Duration) -> bool {
    let deadline = std::time::Instant::now() + spin;
    loop {
        let mut notified = false;
        for listener in listeners {
            notified |= listener.try_wait(|_| {}).is_ok_and(|n| n > 0);
        }
        if notified {
            return true;
        }
        if std::time::Instant::now() >= deadline {
            return false;
        }
        std::hint::spin_loop();
    }
}

impl<S: Service + 'static> NodeContext<S>
where
    iceoryx2::port::listener::Listener<S>: SynchronousMultiplexing,
{
    /// The socket baseline's wait: poll(2) on the input sockets, the same watchdog and steps.
    fn run_with_sockets(
        &self,
        fds: &[std::os::fd::RawFd],
        next: &mut Next,
        step: &mut impl FnMut(Wake) -> anyhow::Result<Next>,
    ) -> anyhow::Result<()> {
        *next = match *next {
            Next::Stop => return Ok(()),
            _ => step(Wake::Input)?,
        };
        self.report_lockstep()?;
        let mut polled: Vec<libc::pollfd> =
            fds.iter().map(|&fd| libc::pollfd { fd, events: libc::POLLIN, revents: 0 }).collect();
        loop {
            let timeout = match *next {
                Next::Stop => return Ok(()),
                Next::Wait => INPUT_WATCHDOG,
                Next::WaitFor(d) => d.min(INPUT_WATCHDOG),
            };
            // SAFETY: `polled` is a valid array of pollfd for the duration of the call.
            let ready =
                unsafe { libc::poll(polled.as_mut_ptr(), polled.len() as libc::nfds_t, timeout.as_millis() as i32) };
            // A signal interrupts poll; iceoryx2's handler has recorded it.
            if self.node.wait(Duration::ZERO).is_err() {
                return Ok(());
            }
            *next = step(if ready > 0 { Wake::Input } else { Wake::Timeout })?;
            self.report_lockstep()?;
        }
    }
}

/// The whole `main` of a node binary: reads `--spec FILE` (or `MPF_NODE_SPEC`), sets up
/// tracing, joins the bus and calls `body`; errors are logged with their chain and give exit
/// code 1.
///
/// A node that turns each mocap frame into a hand sample (its ports declared once, as its
/// descriptor lists them):
///
/// ```no_run
/// use bus_types::{HandInObject, MocapFrame};
/// use node_kit::Next;
/// use pipeline_spec::{In, Out};
///
/// const FRAMES: In<MocapFrame> = In::new("mocap");
/// const HANDS: Out<HandInObject> = Out::new("hand");
///
/// fn main() -> std::process::ExitCode {
///     node_kit::run_node("my-kind", |ctx| {
///         let frames = ctx.input(&FRAMES)?;
///         let hands = ctx.output(&HANDS)?;
///         ctx.run(&[&frames], |_wake| {
///             while let Some(frame) = frames.receive()? {
///                 let hand = HandInObject { trace: frame.sample.trace, ..Default::default() };
///                 hands.send(hand, frame.recv_ns)?;
///             }
///             Ok(Next::Wait)
///         })
///     })
/// }
/// ```
pub fn run_node(kind: &str, body: impl FnOnce(NodeContext<IpcService>) -> anyhow::Result<()>) -> ExitCode {
    crate::logging::init_tracing();
    let result = (|| {
        let spec_path = spec_path_from_args(kind)?;
        let spec = NodeSpec::read(&spec_path)?;
        if spec.kind != kind {
            bail!("spec {} is for a `{}` node, but this binary runs `{kind}` nodes", spec_path.display(), spec.kind);
        }
        let node_id = spec.node_id.clone();
        let context =
            NodeContext::<IpcService>::new(spec).with_context(|| format!("node `{node_id}` cannot join the bus"))?;
        tracing::info!(node = %node_id, kind, pid = std::process::id(), "started");
        body(context).with_context(|| format!("node `{node_id}` ({kind}) failed"))?;
        tracing::info!(node = %node_id, "stopped cleanly");
        Ok(())
    })();
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("{}", crate::error_chain(&e));
            ExitCode::FAILURE
        }
    }
}

fn spec_path_from_args(kind: &str) -> anyhow::Result<PathBuf> {
    let mut args = std::env::args().skip(1);
    // Only the first argument is looked at: every branch returns or exits.
    if let Some(arg) = args.next() {
        match arg.as_str() {
            "--spec" => return args.next().map(PathBuf::from).ok_or_else(|| anyhow!("--spec needs a file")),
            "-h" | "--help" => {
                println!(
                    "mpf node `{kind}`\n\nStarted by the launcher (`mpf run PIPELINE`, `mpf attach RUN FILE`), which\n\
                     writes the node's spec (bus domain, ports, config) and passes it here.\n\n\
                     Usage: --spec FILE   (or the MPF_NODE_SPEC environment variable)\n\
                     Logs: RUST_LOG=debug for more detail."
                );
                std::process::exit(0);
            }
            other => bail!("unexpected argument `{other}`; node binaries take only --spec FILE"),
        }
    }
    std::env::var_os("MPF_NODE_SPEC")
        .map(PathBuf::from)
        .ok_or_else(|| anyhow!("no node spec given: node binaries are started by `mpf run`, which passes --spec FILE"))
}
