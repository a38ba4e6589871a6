//! Lock-step runs: a replay source releases its next item only when the whole graph is idle,
//! so a recording gives the same outputs run after run, as fast as the graph goes.
//!
//! Idle is decided by counting (termination detection): every node publishes, after each step,
//! how many samples it has taken from each input topic and sent on each output topic. The graph
//! is idle when every node has reported and, on every topic, each reader has taken exactly what
//! the writers sent. Nodes send only in response to input, and report after their sends, so a
//! sample in flight always shows as a reader behind its writer.

use crate::bus_error::bus_error;
use crate::domain::service_name;
use crate::ports::Waitable;
use iceoryx2::node::Node;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::ZeroCopySend;
use iceoryx2::service::Service;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

/// The run's internal status topic (not a pipeline topic; loggers do not see it).
pub const LOCKSTEP_TOPIC: &str = "_lockstep";
/// Ports one status can describe.
pub const MAX_LOCKSTEP_PORTS: usize = 16;

/// `NodeSpec::lockstep`: present when the run is lock-stepped.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct LockstepSpec {
    /// Nodes that must report before the graph counts as idle (those with inputs).
    pub reporting_nodes: Vec<String>,
}

/// A stable 64-bit name hash (FNV-1a) for node ids and topic names.
pub fn name_hash(name: &str) -> u64 {
    seeded::fnv1a(name.as_bytes())
}

/// Which way a port's samples go.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direction {
    /// Samples an input took.
    Taken,
    /// Samples an output sent.
    Sent,
}

impl Direction {
    /// Its code in a [`PortCount`], which crosses processes as plain data.
    pub const fn code(self) -> u32 {
        match self {
            Direction::Taken => 0,
            Direction::Sent => 1,
        }
    }
}

/// Taken or sent samples on one topic.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ZeroCopySend)]
#[repr(C)]
pub struct PortCount {
    pub topic: u64,
    pub count: u64,
    /// [`Direction::code`].
    pub direction: u32,
    pub reserved: u32,
}

impl PortCount {
    /// The port's direction; `None` for a code no build writes (a foreign process).
    pub fn direction(&self) -> Option<Direction> {
        [Direction::Taken, Direction::Sent].into_iter().find(|d| d.code() == self.direction)
    }
}

/// One node's counts after a step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ZeroCopySend)]
#[type_name("mpf.internal.LockstepStatus.v1")]
#[repr(C)]
pub struct LockstepStatus {
    pub node: u64,
    pub n_ports: u32,
    pub reserved: u32,
    pub ports: [PortCount; MAX_LOCKSTEP_PORTS],
}

impl LockstepStatus {
    pub fn ports(&self) -> &[PortCount] {
        &self.ports[..(self.n_ports as usize).min(MAX_LOCKSTEP_PORTS)]
    }
}

/// The counters of a node's ports, shared with its inboxes and outboxes.
/// One port's count: (topic hash, direction, samples).
type PortCount3 = (u64, Direction, Arc<AtomicU64>);

#[derive(Debug, Default, Clone)]
pub struct PortCounters {
    ports: Arc<Mutex<Vec<PortCount3>>>,
}

impl PortCounters {
    /// A counter for `topic` in `direction`.
    pub(crate) fn register(&self, topic: &str, direction: Direction) -> Arc<AtomicU64> {
        let counter = Arc::new(AtomicU64::new(0));
        if let Ok(mut ports) = self.ports.lock() {
            ports.push((name_hash(topic), direction, counter.clone()));
        }
        counter
    }

    /// How many ports are counted.
    pub fn len(&self) -> usize {
        self.ports.lock().map(|p| p.len()).unwrap_or(0)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The node's status now.
    pub fn status(&self, node: u64) -> LockstepStatus {
        let mut status = LockstepStatus { node, ..Default::default() };
        if let Ok(ports) = self.ports.lock() {
            for (topic, direction, counter) in ports.iter().take(MAX_LOCKSTEP_PORTS) {
                status.ports[status.n_ports as usize] = PortCount {
                    topic: *topic,
                    count: counter.load(Ordering::Relaxed),
                    direction: direction.code(),
                    reserved: 0,
                };
                status.n_ports += 1;
            }
        }
        status
    }
}

/// Creates the status topic of a lock-stepped run (the launcher does, before any node starts).
pub fn create_lockstep_service<S: Service + 'static>(
    node: &Node<S>,
    nodes: usize,
) -> anyhow::Result<crate::TopicHandles> {
    let name = service_name(LOCKSTEP_TOPIC)?;
    let pubsub = node
        .service_builder(&name)
        .publish_subscribe::<LockstepStatus>()
        .max_publishers(2 * nodes + 2)
        .max_subscribers(4)
        .subscriber_max_buffer_size(4096)
        // Each node's latest status reaches a gate that subscribes after it (the source starts
        // last), delivered at the node's next step (`update_connections`).
        .history_size(1)
        .enable_safe_overflow(true)
        .max_nodes(2 * nodes + 4)
        .create()
        .map_err(|e| bus_error(format_args!("cannot create the lock-step status topic"), e))?;
    let event = node
        .service_builder(&name)
        .event()
        .max_notifiers(2 * nodes + 2)
        .max_listeners(4)
        .max_nodes(2 * nodes + 4)
        .create()
        .map_err(|e| bus_error(format_args!("cannot create the lock-step event service"), e))?;
    Ok(crate::TopicHandles { _keep_alive: Box::new((pubsub, event)) })
}

/// Publishes a node's status after its steps.
pub(crate) struct LockstepReporter<S: Service> {
    publisher: Publisher<S, LockstepStatus, ()>,
    notifier: Notifier<S>,
    node: u64,
    last: Option<LockstepStatus>,
}

/// The run's lock-step status topic, as a node opens it: its samples and its events.
struct StatusServices<S: Service> {
    samples: iceoryx2::service::port_factory::publish_subscribe::PortFactory<S, LockstepStatus, ()>,
    events: iceoryx2::service::port_factory::event::PortFactory<S>,
}

impl<S: Service> StatusServices<S> {
    fn open(node: &Node<S>) -> anyhow::Result<Self> {
        let name = service_name(LOCKSTEP_TOPIC)?;
        let samples = node
            .service_builder(&name)
            .publish_subscribe::<LockstepStatus>()
            .open()
            .map_err(|e| bus_error(format_args!("cannot open the lock-step status topic"), e))?;
        let events =
            node.service_builder(&name).event().open().map_err(|e| bus_error(format_args!("lock-step events"), e))?;
        Ok(Self { samples, events })
    }
}

impl<S: Service> LockstepReporter<S> {
    pub(crate) fn open(node: &Node<S>, node_id: &str) -> anyhow::Result<Self> {
        let status = StatusServices::open(node)?;
        let publisher = status
            .samples
            .publisher_builder()
            .create()
            .map_err(|e| bus_error(format_args!("cannot publish lock-step status"), e))?;
        let notifier =
            status.events.notifier_builder().create().map_err(|e| bus_error(format_args!("lock-step notifier"), e))?;
        Ok(Self { publisher, notifier, node: name_hash(node_id), last: None })
    }

    /// Publishes the counts if they changed since the last report.
    pub(crate) fn report(&mut self, counters: &PortCounters) -> anyhow::Result<()> {
        check_port_count(counters.len())?;
        let status = counters.status(self.node);
        if self.last == Some(status) {
            use iceoryx2::port::update_connections::UpdateConnections;
            let _ = self.publisher.update_connections();
            return Ok(());
        }
        let slot =
            self.publisher.loan_uninit().map_err(|e| bus_error(format_args!("cannot loan a lock-step status"), e))?;
        slot.write_payload(status).send().map_err(|e| bus_error(format_args!("cannot send a lock-step status"), e))?;
        self.notifier.notify().map_err(|e| bus_error(format_args!("cannot notify lock-step status"), e))?;
        self.last = Some(status);
        Ok(())
    }
}

/// Every port of a lock-stepped node must fit its status sample: a port left out would be one the
/// gate never waits for, so the source could release the next item while that port is behind.
pub(crate) fn check_port_count(ports: usize) -> anyhow::Result<()> {
    if ports > MAX_LOCKSTEP_PORTS {
        anyhow::bail!(
            "this node has {ports} ports, and a lock-stepped run counts at most {MAX_LOCKSTEP_PORTS} per node: split its inputs over two nodes, or run without `bus.lockstep`"
        );
    }
    Ok(())
}

/// Whether the graph is idle, and if not, what it waits for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Quiescence {
    Idle,
    Busy(String),
}

/// A lock-stepped graph that stays busy this long has lost a sample or a node (the source's
/// [`StallWatch`] limit: a full replay step takes milliseconds).
pub const STALL_LIMIT: std::time::Duration = std::time::Duration::from_secs(10);

/// A lock-stepped source's watch on the item it released last: the graph may take its time,
/// but a graph still busy with one item after `limit` has lost a node (a restart cannot rejoin
/// a lock-stepped run), and waiting on would hang the run.
#[derive(Debug, Clone)]
pub struct StallWatch {
    limit: std::time::Duration,
    released_at: Option<std::time::Instant>,
}

impl StallWatch {
    pub fn new(limit: std::time::Duration) -> Self {
        Self { limit, released_at: None }
    }

    /// An item was released at `now`.
    pub fn released(&mut self, now: std::time::Instant) {
        self.released_at = Some(now);
    }

    /// Whether the graph is still busy with the last item released (`quiescence` is the
    /// gate's answer at `now`); an error naming what it waits for once past the limit.
    pub fn still_busy(&self, quiescence: Quiescence, now: std::time::Instant) -> anyhow::Result<bool> {
        let (Some(since), Quiescence::Busy(what)) = (self.released_at, quiescence) else { return Ok(false) };
        let waited = now.saturating_duration_since(since);
        if waited > self.limit {
            anyhow::bail!("lock-step stalled for {waited:?}: {what} (did a node restart?)");
        }
        Ok(true)
    }
}

/// The idle test over the latest status of every node (pure: no bus).
#[derive(Debug, Default, Clone)]
pub struct LockstepLedger {
    expected: Vec<(u64, String)>,
    latest: BTreeMap<u64, LockstepStatus>,
}

impl LockstepLedger {
    pub fn new(reporting_nodes: &[String]) -> Self {
        Self { expected: reporting_nodes.iter().map(|n| (name_hash(n), n.clone())).collect(), latest: BTreeMap::new() }
    }

    pub fn update(&mut self, status: LockstepStatus) {
        self.latest.insert(status.node, status);
    }

    /// Idle when every expected node reported and every reader has taken what was sent.
    pub fn quiescence(&self) -> Quiescence {
        if let Some((_, missing)) = self.expected.iter().find(|(h, _)| !self.latest.contains_key(h)) {
            return Quiescence::Busy(format!("node `{missing}` has not reported yet"));
        }
        let mut sent: BTreeMap<u64, u64> = BTreeMap::new();
        for status in self.latest.values() {
            for p in status.ports().iter().filter(|p| p.direction() == Some(Direction::Sent)) {
                *sent.entry(p.topic).or_default() += p.count;
            }
        }
        for status in self.latest.values() {
            for p in status.ports().iter().filter(|p| p.direction() == Some(Direction::Taken)) {
                let written = sent.get(&p.topic).copied().unwrap_or(0);
                if p.count != written {
                    let node =
                        self.expected.iter().find(|(h, _)| *h == status.node).map(|(_, n)| n.as_str()).unwrap_or("?");
                    return Quiescence::Busy(format!(
                        "node `{node}` has taken {} of {written} samples on a topic",
                        p.count
                    ));
                }
            }
        }
        Quiescence::Idle
    }
}

/// What a lock-stepped source waits on: every node's status.
pub struct LockstepGate<S: Service> {
    subscriber: Subscriber<S, LockstepStatus, ()>,
    listener: Listener<S>,
    ledger: std::cell::RefCell<LockstepLedger>,
    own: PortCounters,
    own_node: u64,
}

impl<S: Service> LockstepGate<S> {
    pub(crate) fn open(node: &Node<S>, spec: &LockstepSpec, own: PortCounters, own_id: &str) -> anyhow::Result<Self> {
        let status = StatusServices::open(node)?;
        let subscriber = status
            .samples
            .subscriber_builder()
            .buffer_size(4096)
            .create()
            .map_err(|e| bus_error(format_args!("cannot read lock-step status"), e))?;
        let listener =
            status.events.listener_builder().create().map_err(|e| bus_error(format_args!("lock-step listener"), e))?;
        Ok(Self {
            subscriber,
            listener,
            ledger: std::cell::RefCell::new(LockstepLedger::new(&spec.reporting_nodes)),
            own,
            own_node: name_hash(own_id),
        })
    }

    /// Takes the statuses that arrived and tells whether the graph is idle (this node's own
    /// counts included as they are now).
    pub fn quiescence(&self) -> anyhow::Result<Quiescence> {
        let mut ledger = self.ledger.borrow_mut();
        while let Some(sample) =
            self.subscriber.receive().map_err(|e| bus_error(format_args!("lock-step status"), e))?
        {
            ledger.update(*sample.payload());
        }
        ledger.update(self.own.status(self.own_node));
        Ok(ledger.quiescence())
    }
}

impl<S: Service> Waitable<S> for LockstepGate<S> {
    fn wait_source(&self) -> crate::ports::WaitSource<'_, S> {
        crate::ports::WaitSource::Listener(&self.listener)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use Direction::{Sent, Taken};

    #[test]
    fn a_graph_busy_past_the_limit_is_a_stall_naming_what_it_waits_for() {
        use std::time::{Duration, Instant};
        let t0 = Instant::now();
        let mut watch = StallWatch::new(Duration::from_secs(10));
        // Nothing released yet: nothing to wait for.
        assert!(!watch.still_busy(Quiescence::Busy("x".into()), t0).unwrap());
        watch.released(t0);
        assert!(!watch.still_busy(Quiescence::Idle, t0 + Duration::from_secs(30)).unwrap());
        assert!(watch.still_busy(Quiescence::Busy("infer behind".into()), t0 + Duration::from_secs(9)).unwrap());
        let stall = watch.still_busy(Quiescence::Busy("infer behind".into()), t0 + Duration::from_secs(11));
        assert!(stall.unwrap_err().to_string().contains("infer behind"));
    }

    fn status(node: &str, ports: &[(&str, u64, Direction)]) -> LockstepStatus {
        let mut s = LockstepStatus { node: name_hash(node), n_ports: ports.len() as u32, ..Default::default() };
        for (i, (topic, count, direction)) in ports.iter().enumerate() {
            s.ports[i] = PortCount { topic: name_hash(topic), count: *count, direction: direction.code(), reserved: 0 };
        }
        s
    }

    #[test]
    fn more_ports_than_a_status_holds_is_an_error_not_a_silent_cut() {
        assert!(check_port_count(MAX_LOCKSTEP_PORTS).is_ok());
        let e = check_port_count(MAX_LOCKSTEP_PORTS + 1).unwrap_err().to_string();
        assert!(e.contains("17 ports") && e.contains("at most 16"), "{e}");
        let counters = PortCounters::default();
        for i in 0..3 {
            counters.register(&format!("t{i}"), Direction::Taken);
        }
        assert_eq!(counters.len(), 3);
    }

    #[test]
    fn idle_only_when_everyone_reported_and_every_reader_caught_up() {
        let mut ledger = LockstepLedger::new(&["transformer".into(), "logger".into()]);
        ledger.update(status("source", &[("source.mocap", 3, Sent)]));
        assert!(matches!(ledger.quiescence(), Quiescence::Busy(m) if m.contains("`transformer`")));
        ledger.update(status("transformer", &[("source.mocap", 3, Taken), ("transformer.hand", 2, Sent)]));
        ledger.update(status("logger", &[("source.mocap", 3, Taken), ("transformer.hand", 2, Taken)]));
        assert_eq!(ledger.quiescence(), Quiescence::Idle);
        // The source sends one more: the transformer is behind until it reports again.
        ledger.update(status("source", &[("source.mocap", 4, Sent)]));
        assert!(matches!(ledger.quiescence(), Quiescence::Busy(m) if m.contains("3 of 4")));
        ledger.update(status("transformer", &[("source.mocap", 4, Taken), ("transformer.hand", 3, Sent)]));
        ledger.update(status("logger", &[("source.mocap", 4, Taken), ("transformer.hand", 2, Taken)]));
        assert!(matches!(ledger.quiescence(), Quiescence::Busy(m) if m.contains("`logger`") && m.contains("2 of 3")));
        ledger.update(status("logger", &[("source.mocap", 4, Taken), ("transformer.hand", 3, Taken)]));
        assert_eq!(ledger.quiescence(), Quiescence::Idle);
    }
}
