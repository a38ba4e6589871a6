//! Typed ports: an [`Outbox`] stamps and publishes, an [`Inbox`] receives with a stamp.
//!
//! Every pub/sub service is paired with an event service of the same name: a send is followed
//! by a notify, and readers wait on the event's listener in a WaitSet instead of polling.

use crate::bus_error::bus_error;
use crate::clock::now_ns;
use crate::domain::service_name;
use anyhow::anyhow;
use bus_types::{BusSample, FixedName, StageStamp, TopicType, TraceHeader};
use iceoryx2::node::Node;
use iceoryx2::port::backpressure_strategy::BackpressureStrategy;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::{BackpressureAction, BackpressureInfo};
use iceoryx2::service::Service;
use std::os::unix::net::UnixDatagram;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// A sample taken from an inbox, with the time it was taken.
#[derive(Debug, Clone, Copy)]
pub struct Received<T> {
    pub sample: T,
    /// Host time at which this stage took the sample (the stage's `recv_ns` stamp).
    pub recv_ns: u64,
}

/// Where an outbox's samples go.
enum Sender<S: Service, T: BusSample> {
    /// `backpressure`: a send may wait for a full reader.
    Bus {
        publisher: Publisher<S, T, ()>,
        notifier: Notifier<S>,
        backpressure: bool,
    },
    Sockets {
        socket: UnixDatagram,
        peers: Vec<PathBuf>,
    },
}

/// The publishing side of one output.
pub struct Outbox<S: Service, T: BusSample> {
    sender: Sender<S, T>,
    stage: FixedName,
    topic: String,
    /// Samples sent (lock-step runs report it).
    sent: Arc<AtomicU64>,
}

/// SIGINT and SIGTERM held back from this thread while it lives (delivered when it drops).
struct TerminationHeld {
    previous: libc::sigset_t,
}

impl TerminationHeld {
    fn new() -> Self {
        // SAFETY: sigset_t is plain data, initialised by sigemptyset before use; pthread_sigmask
        // only changes this thread's mask and writes the previous one into `previous`.
        unsafe {
            let mut held: libc::sigset_t = std::mem::zeroed();
            let mut previous: libc::sigset_t = std::mem::zeroed();
            libc::sigemptyset(&mut held);
            libc::sigaddset(&mut held, libc::SIGINT);
            libc::sigaddset(&mut held, libc::SIGTERM);
            libc::pthread_sigmask(libc::SIG_BLOCK, &held, &mut previous);
            Self { previous }
        }
    }
}

impl Drop for TerminationHeld {
    fn drop(&mut self) {
        // SAFETY: restores the mask saved in `new`; a signal that came meanwhile is delivered now.
        unsafe {
            libc::pthread_sigmask(libc::SIG_SETMASK, &self.previous, std::ptr::null_mut());
        }
    }
}

/// How long a publisher under backpressure waits for one full reader before it drops that
/// sample for it.
pub const BACKPRESSURE_WAIT: std::time::Duration = std::time::Duration::from_secs(5);

impl<S: Service, T: BusSample> Outbox<S, T> {
    pub(crate) fn open(
        node: &Node<S>,
        topic: &str,
        stage: &str,
        sent: Arc<AtomicU64>,
        backpressure: bool,
    ) -> anyhow::Result<Self> {
        let name = service_name(topic)?;
        let pubsub = node.service_builder(&name).publish_subscribe::<T>().open().map_err(|e| {
            bus_error(format_args!("cannot open topic `{topic}` ({}) to publish (nodes must be started by `mpf run` or `mpf attach`, which create the topics)", T::TOPIC_TYPE), e)
        })?;
        let mut builder = pubsub.publisher_builder();
        if backpressure {
            // Wait for a full reader; one that has not taken a sample for BACKPRESSURE_WAIT is
            // stuck, not slow: that sample is dropped for it (its gap counter shows it) and
            // the graph goes on.
            let stuck_on = topic.to_string();
            builder = builder
                .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
                .set_backpressure_handler(move |info: &BackpressureInfo| {
                    if info.elapsed_time < BACKPRESSURE_WAIT {
                        BackpressureAction::Retry
                    } else {
                        tracing::warn!(
                            topic = %stuck_on,
                            "a reader took nothing for {BACKPRESSURE_WAIT:?}: one sample dropped for it"
                        );
                        BackpressureAction::DiscardData
                    }
                });
        }
        let publisher =
            builder.create().map_err(|e| bus_error(format_args!("cannot create a publisher on `{topic}`"), e))?;
        let event = node
            .service_builder(&name)
            .event()
            .open()
            .map_err(|e| bus_error(format_args!("cannot open the event service of `{topic}`"), e))?;
        let notifier = event
            .notifier_builder()
            .create()
            .map_err(|e| bus_error(format_args!("cannot create a notifier on `{topic}`"), e))?;
        Ok(Self {
            sender: Sender::Bus { publisher, notifier, backpressure },
            stage: FixedName::new(stage),
            topic: topic.to_string(),
            sent,
        })
    }

    /// An outbox sending to the readers' Unix datagram sockets (the socket baseline).
    pub(crate) fn open_sockets(
        topic: &str,
        stage: &str,
        peers: Vec<PathBuf>,
        sent: Arc<AtomicU64>,
    ) -> anyhow::Result<Self> {
        let socket = UnixDatagram::unbound().map_err(|e| anyhow!("cannot open a socket for `{topic}`: {e}"))?;
        Ok(Self {
            sender: Sender::Sockets { socket, peers },
            stage: FixedName::new(stage),
            topic: topic.to_string(),
            sent,
        })
    }

    /// Stamps `sample` with this stage (`recv_ns` as given, `send_ns` now), publishes it and
    /// wakes the readers. Returns how many subscribers received it.
    pub fn send(&self, mut sample: T, recv_ns: u64) -> anyhow::Result<usize> {
        let delivered = match &self.sender {
            Sender::Bus { publisher, notifier, backpressure } => {
                let sample_slot = publisher
                    .loan_uninit()
                    .map_err(|e| bus_error(format_args!("cannot loan a sample on `{}`", self.topic), e))?;
                sample.trace_mut().push_stamp(StageStamp { node: self.stage, recv_ns, send_ns: now_ns() });
                // A send waiting for a full reader sleeps in iceoryx2's adaptive wait, which fails
                // the send when a signal interrupts the sleep: the launcher's SIGTERM, sent while
                // the node drains, lost the sample in flight (and the rest of the queue with the
                // node). The signal waits until the sample is delivered, then stops the node.
                let _held = backpressure.then(TerminationHeld::new);
                let delivered = sample_slot
                    .write_payload(sample)
                    .send()
                    .map_err(|e| bus_error(format_args!("cannot send on `{}`", self.topic), e))?;
                notifier
                    .notify()
                    .map_err(|e| bus_error(format_args!("cannot notify readers of `{}`", self.topic), e))?;
                delivered
            }
            Sender::Sockets { socket, peers } => {
                sample.trace_mut().push_stamp(StageStamp { node: self.stage, recv_ns, send_ns: now_ns() });
                let bytes = bytemuck::bytes_of(&sample);
                let mut delivered = 0;
                for peer in peers {
                    match socket.send_to(bytes, peer) {
                        Ok(_) => delivered += 1,
                        // A reader that is gone (or not there yet) misses the sample, as on the bus.
                        Err(e)
                            if matches!(
                                e.kind(),
                                std::io::ErrorKind::NotFound | std::io::ErrorKind::ConnectionRefused
                            ) => {}
                        Err(e) => return Err(anyhow!("cannot send on `{}` to {}: {e}", self.topic, peer.display())),
                    }
                }
                delivered
            }
        };
        self.sent.fetch_add(1, Ordering::Relaxed);
        Ok(delivered)
    }

    /// Connects late subscribers (delivering history) without sending.
    pub fn update_connections(&self) {
        use iceoryx2::port::update_connections::UpdateConnections;
        if let Sender::Bus { publisher, .. } = &self.sender {
            let _ = publisher.update_connections();
        }
    }

    /// The topic this outbox publishes.
    pub fn topic(&self) -> &str {
        &self.topic
    }
}

/// Where an inbox's samples come from.
enum Receiver<S: Service, T: BusSample> {
    Bus { subscriber: Subscriber<S, T, ()>, listener: Listener<S> },
    Socket { socket: UnixDatagram, path: PathBuf },
}

/// The receiving side of one topic.
pub struct Inbox<S: Service, T: BusSample> {
    receiver: Receiver<S, T>,
    topic: String,
    /// Samples taken (lock-step runs report it).
    taken: Arc<AtomicU64>,
}

/// Takes every sample waiting on an optional side input (trial annotations) and hands each to
/// `on_sample`. Call it after receiving each sample of the main input, before using that
/// sample: whatever the publisher sent on the side input before the main sample is visible
/// then, so a frame is never handled with the previous trial's annotation. (Draining the side
/// input only once per wake-up fails under backpressure: the main queue never empties, and a
/// whole reach was labelled with the previous trial's object.)
pub fn drain_side_input<S: Service, T: BusSample>(
    side: Option<&Inbox<S, T>>,
    mut on_sample: impl FnMut(&T),
) -> anyhow::Result<()> {
    if let Some(inbox) = side {
        while let Some(received) = inbox.receive()? {
            on_sample(&received.sample);
        }
    }
    Ok(())
}

/// Sends `sample` on an optional output if the pipeline declared it; without the output the
/// sample is dropped (a source forwards trial annotations only where something reads them).
pub fn send_if_declared<S: Service, T: BusSample>(
    out: Option<&Outbox<S, T>>,
    sample: T,
    recv_ns: u64,
) -> anyhow::Result<()> {
    match out {
        Some(outbox) => outbox.send(sample, recv_ns).map(|_| ()),
        None => Ok(()),
    }
}

impl<S: Service, T: BusSample> Inbox<S, T> {
    pub(crate) fn open(node: &Node<S>, topic: &str, buffer_size: usize, taken: Arc<AtomicU64>) -> anyhow::Result<Self> {
        let name = service_name(topic)?;
        let pubsub = node.service_builder(&name).publish_subscribe::<T>().open().map_err(|e| {
            bus_error(format_args!("cannot open topic `{topic}` ({}) to subscribe (nodes must be started by `mpf run` or `mpf attach`, which create the topics)", T::TOPIC_TYPE), e)
        })?;
        let subscriber =
            pubsub.subscriber_builder().buffer_size(buffer_size).create().map_err(|e| {
                bus_error(format_args!("cannot subscribe to `{topic}` with a buffer of {buffer_size}"), e)
            })?;
        let event = node
            .service_builder(&name)
            .event()
            .open()
            .map_err(|e| bus_error(format_args!("cannot open the event service of `{topic}`"), e))?;
        let listener =
            event.listener_builder().create().map_err(|e| bus_error(format_args!("cannot listen on `{topic}`"), e))?;
        Ok(Self { receiver: Receiver::Bus { subscriber, listener }, topic: topic.to_string(), taken })
    }

    /// An inbox bound to its own Unix datagram socket at `path` (the socket baseline).
    pub(crate) fn open_socket(topic: &str, path: PathBuf, taken: Arc<AtomicU64>) -> anyhow::Result<Self> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| anyhow!("cannot create {}: {e}", dir.display()))?;
        }
        let _ = std::fs::remove_file(&path);
        let socket =
            UnixDatagram::bind(&path).map_err(|e| anyhow!("cannot bind {} for `{topic}`: {e}", path.display()))?;
        socket.set_nonblocking(true)?;
        Ok(Self { receiver: Receiver::Socket { socket, path }, topic: topic.to_string(), taken })
    }

    /// Takes the next queued sample, if any.
    pub fn receive(&self) -> anyhow::Result<Option<Received<T>>> {
        let sample = match &self.receiver {
            Receiver::Bus { subscriber, .. } => match subscriber.receive() {
                Ok(Some(sample)) => *sample.payload(),
                Ok(None) => return Ok(None),
                Err(e) => return Err(bus_error(format_args!("cannot receive from `{}`", self.topic), e)),
            },
            Receiver::Socket { socket, .. } => {
                let mut sample = T::default();
                // The datagram was written from a `T` of this build; its length is checked below.
                let buffer = bytemuck::bytes_of_mut(&mut sample);
                match socket.recv(buffer) {
                    Ok(n) if n == std::mem::size_of::<T>() => sample,
                    Ok(n) => return Err(anyhow!("a {n}-byte datagram on `{}` is not a {}", self.topic, T::TOPIC_TYPE)),
                    Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => return Ok(None),
                    Err(e) => return Err(anyhow!("cannot receive from `{}`: {e}", self.topic)),
                }
            }
        };
        self.taken.fetch_add(1, Ordering::Relaxed);
        Ok(Some(Received { sample, recv_ns: now_ns() }))
    }

    /// The topic this inbox reads.
    pub fn topic(&self) -> &str {
        &self.topic
    }
}

/// A sample of a type known only at run time, as the logger, the live view and `mpf echo` see
/// it: the typed sample itself, so each reader builds only the view it needs (the recorder
/// writes JSON bytes straight from a frame; building a `serde_json::Value` for every sample
/// was most of a recording's cost).
pub struct AnySample {
    pub topic: String,
    pub ty: TopicType,
    pub trace: TraceHeader,
    pub sample: Box<dyn ErasedSample>,
    pub recv_ns: u64,
}

impl AnySample {
    /// `sample`, received on `topic` at `recv_ns`.
    pub fn new<T: BusSample>(topic: impl Into<String>, sample: T, recv_ns: u64) -> Self {
        Self { topic: topic.into(), ty: T::TOPIC_TYPE, trace: *sample.trace(), sample: Box::new(sample), recv_ns }
    }

    /// The sample's JSON view.
    pub fn json(&self) -> serde_json::Value {
        self.sample.to_json()
    }

    /// Appends the bytes of the sample's JSON view (the same bytes as `json()` serialised).
    pub fn write_json(&self, out: &mut Vec<u8>) {
        self.sample.write_json(out);
    }

    /// Appends the sample's protobuf message (`bus_types::BusProto`).
    pub fn write_proto(&self, out: &mut Vec<u8>) {
        self.sample.write_proto(out);
    }
}

impl std::fmt::Debug for AnySample {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("AnySample")
            .field("topic", &self.topic)
            .field("ty", &self.ty)
            .field("trace", &self.trace)
            .field("recv_ns", &self.recv_ns)
            .finish_non_exhaustive()
    }
}

/// A bus sample behind a pointer, with its JSON views (any [`BusSample`] is one).
pub trait ErasedSample: Send {
    /// The sample's own bytes (its `#[repr(C)]` layout).
    fn bytes(&self) -> &[u8];
    fn to_json(&self) -> serde_json::Value;
    fn write_json(&self, out: &mut Vec<u8>);
    fn write_proto(&self, out: &mut Vec<u8>);
}

impl<T: BusSample> ErasedSample for T {
    fn bytes(&self) -> &[u8] {
        bytemuck::bytes_of(self)
    }
    fn to_json(&self) -> serde_json::Value {
        bus_types::BusJson::to_json(self)
    }
    fn write_json(&self, out: &mut Vec<u8>) {
        bus_types::BusJson::write_json(self, out);
    }
    fn write_proto(&self, out: &mut Vec<u8>) {
        bus_types::BusProto::write_proto(self, out);
    }
}

/// What the runner waits on for an input.
pub enum WaitSource<'a, S: Service> {
    /// The listener of the topic's event service (the bus).
    Listener(&'a Listener<S>),
    /// A socket's descriptor (the socket baseline).
    Fd(std::os::fd::RawFd),
}

/// Anything the runner can wait on.
pub trait Waitable<S: Service> {
    fn wait_source(&self) -> WaitSource<'_, S>;
}

impl<S: Service, T: BusSample> Waitable<S> for Inbox<S, T> {
    fn wait_source(&self) -> WaitSource<'_, S> {
        use std::os::fd::AsRawFd;
        match &self.receiver {
            Receiver::Bus { listener, .. } => WaitSource::Listener(listener),
            Receiver::Socket { socket, .. } => WaitSource::Fd(socket.as_raw_fd()),
        }
    }
}

impl<S: Service, T: BusSample> Drop for Inbox<S, T> {
    fn drop(&mut self) {
        if let Receiver::Socket { path, .. } = &self.receiver {
            let _ = std::fs::remove_file(path);
        }
    }
}

/// The socket a reader binds for `topic` in the socket baseline (short, hashed: socket paths
/// are limited to 108 bytes).
pub fn socket_path(bus_root: &std::path::Path, topic: &str, reader: &str) -> PathBuf {
    bus_root.join("sockets").join(format!("{:016x}.sock", seeded::fnv1a(format!("{topic}|{reader}").as_bytes())))
}

/// An inbox whose type is chosen at run time.
pub trait AnyInbox<S: Service>: Waitable<S> {
    fn receive_any(&self) -> anyhow::Result<Option<AnySample>>;
    /// The next sample's trace header only (no JSON view built): for nodes that only need to
    /// know that, and when, something arrived.
    fn receive_trace(&self) -> anyhow::Result<Option<TraceHeader>>;
    fn topic(&self) -> &str;
    fn topic_type(&self) -> TopicType;
}

impl<S: Service, T: BusSample> AnyInbox<S> for Inbox<S, T> {
    fn receive_any(&self) -> anyhow::Result<Option<AnySample>> {
        Ok(self.receive()?.map(|r| AnySample::new(self.topic.clone(), r.sample, r.recv_ns)))
    }
    fn receive_trace(&self) -> anyhow::Result<Option<TraceHeader>> {
        Ok(self.receive()?.map(|r| *r.sample.trace()))
    }
    fn topic(&self) -> &str {
        &self.topic
    }
    fn topic_type(&self) -> TopicType {
        T::TOPIC_TYPE
    }
}

pub(crate) struct OpenAnyInbox<'a, S: Service> {
    pub node: &'a Node<S>,
    pub topic: &'a str,
    pub buffer_size: usize,
    pub taken: Arc<AtomicU64>,
    /// Set for the socket baseline: the socket to bind.
    pub socket: Option<PathBuf>,
}

impl<S: Service + 'static> bus_types::TopicTypeVisitor for OpenAnyInbox<'_, S> {
    type Output = anyhow::Result<Box<dyn AnyInbox<S>>>;
    fn visit<T: BusSample>(self) -> Self::Output {
        Ok(Box::new(match self.socket {
            Some(path) => Inbox::<S, T>::open_socket(self.topic, path, self.taken)?,
            None => Inbox::<S, T>::open(self.node, self.topic, self.buffer_size, self.taken)?,
        }))
    }
}
