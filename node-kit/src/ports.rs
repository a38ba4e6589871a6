//! Typed ports: an [`Outbox`] stamps and publishes, an [`Inbox`] receives with a stamp.
//!
//! Every pub/sub service is paired with an event service of the same name: a send is followed
//! by a notify, and readers wait on the event's listener in a WaitSet instead of polling.

use crate::clock::now_ns;
use crate::domain::service_name;
use anyhow::anyhow;
use bus_types::{BusSample, FixedName, StageStamp, TopicType, TraceHeader};
use iceoryx2::node::Node;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::service::Service;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// A sample taken from an inbox, with the time it was taken.
#[derive(Debug, Clone, Copy)]
pub struct Received<T> {
    pub sample: T,
    /// Host time at which this stage took the sample (the stage's `recv_ns` stamp).
    pub recv_ns: u64,
}

/// The publishing side of one output.
pub struct Outbox<S: Service, T: BusSample> {
    publisher: Publisher<S, T, ()>,
    notifier: Notifier<S>,
    stage: FixedName,
    topic: String,
    /// Samples sent (lock-step runs report it).
    sent: Arc<AtomicU64>,
}

impl<S: Service, T: BusSample> Outbox<S, T> {
    pub(crate) fn open(node: &Node<S>, topic: &str, stage: &str, sent: Arc<AtomicU64>) -> anyhow::Result<Self> {
        let name = service_name(topic)?;
        let pubsub = node.service_builder(&name).publish_subscribe::<T>().open().map_err(|e| {
            anyhow!("cannot open topic `{topic}` ({}) to publish: {e:?}; nodes must be started by `mpf run` or `mpf attach`, which create the topics", T::TOPIC_TYPE)
        })?;
        let publisher = pubsub
            .publisher_builder()
            .create()
            .map_err(|e| anyhow!("cannot create a publisher on `{topic}`: {e:?}"))?;
        let event = node
            .service_builder(&name)
            .event()
            .open()
            .map_err(|e| anyhow!("cannot open the event service of `{topic}`: {e:?}"))?;
        let notifier =
            event.notifier_builder().create().map_err(|e| anyhow!("cannot create a notifier on `{topic}`: {e:?}"))?;
        Ok(Self { publisher, notifier, stage: FixedName::new(stage), topic: topic.to_string(), sent })
    }

    /// Stamps `sample` with this stage (`recv_ns` as given, `send_ns` now), publishes it and
    /// wakes the readers. Returns how many subscribers received it.
    pub fn send(&self, mut sample: T, recv_ns: u64) -> anyhow::Result<usize> {
        let sample_slot =
            self.publisher.loan_uninit().map_err(|e| anyhow!("cannot loan a sample on `{}`: {e:?}", self.topic))?;
        sample.trace_mut().push_stamp(StageStamp { node: self.stage, recv_ns, send_ns: now_ns() });
        let delivered =
            sample_slot.write_payload(sample).send().map_err(|e| anyhow!("cannot send on `{}`: {e:?}", self.topic))?;
        self.sent.fetch_add(1, Ordering::Relaxed);
        self.notifier.notify().map_err(|e| anyhow!("cannot notify readers of `{}`: {e:?}", self.topic))?;
        Ok(delivered)
    }

    /// Connects late subscribers (delivering history) without sending.
    pub fn update_connections(&self) {
        use iceoryx2::port::update_connections::UpdateConnections;
        let _ = self.publisher.update_connections();
    }

    /// The topic this outbox publishes.
    pub fn topic(&self) -> &str {
        &self.topic
    }
}

/// The receiving side of one topic.
pub struct Inbox<S: Service, T: BusSample> {
    subscriber: Subscriber<S, T, ()>,
    listener: Listener<S>,
    topic: String,
    /// Samples taken (lock-step runs report it).
    taken: Arc<AtomicU64>,
}

impl<S: Service, T: BusSample> Inbox<S, T> {
    pub(crate) fn open(node: &Node<S>, topic: &str, buffer_size: usize, taken: Arc<AtomicU64>) -> anyhow::Result<Self> {
        let name = service_name(topic)?;
        let pubsub = node.service_builder(&name).publish_subscribe::<T>().open().map_err(|e| {
            anyhow!("cannot open topic `{topic}` ({}) to subscribe: {e:?}; nodes must be started by `mpf run` or `mpf attach`, which create the topics", T::TOPIC_TYPE)
        })?;
        let subscriber = pubsub
            .subscriber_builder()
            .buffer_size(buffer_size)
            .create()
            .map_err(|e| anyhow!("cannot subscribe to `{topic}` with a buffer of {buffer_size}: {e:?}"))?;
        let event = node
            .service_builder(&name)
            .event()
            .open()
            .map_err(|e| anyhow!("cannot open the event service of `{topic}`: {e:?}"))?;
        let listener = event.listener_builder().create().map_err(|e| anyhow!("cannot listen on `{topic}`: {e:?}"))?;
        Ok(Self { subscriber, listener, topic: topic.to_string(), taken })
    }

    /// Takes the next queued sample, if any.
    pub fn receive(&self) -> anyhow::Result<Option<Received<T>>> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => {
                self.taken.fetch_add(1, Ordering::Relaxed);
                Ok(Some(Received { sample: *sample.payload(), recv_ns: now_ns() }))
            }
            Ok(None) => Ok(None),
            Err(e) => Err(anyhow!("cannot receive from `{}`: {e:?}", self.topic)),
        }
    }

    /// The topic this inbox reads.
    pub fn topic(&self) -> &str {
        &self.topic
    }
}

/// A sample of a type known only at run time, as the logger and `mpf echo` see it.
#[derive(Debug, Clone)]
pub struct AnySample {
    pub topic: String,
    pub ty: TopicType,
    pub trace: TraceHeader,
    pub json: serde_json::Value,
    pub recv_ns: u64,
}

/// Anything the runner can wait on: it exposes the listener of its topic's event service.
pub trait Waitable<S: Service> {
    fn listener(&self) -> &Listener<S>;
}

impl<S: Service, T: BusSample> Waitable<S> for Inbox<S, T> {
    fn listener(&self) -> &Listener<S> {
        &self.listener
    }
}

/// An inbox whose type is chosen at run time.
pub trait AnyInbox<S: Service>: Waitable<S> {
    fn receive_any(&self) -> anyhow::Result<Option<AnySample>>;
    fn topic(&self) -> &str;
    fn topic_type(&self) -> TopicType;
}

impl<S: Service, T: BusSample> AnyInbox<S> for Inbox<S, T> {
    fn receive_any(&self) -> anyhow::Result<Option<AnySample>> {
        Ok(self.receive()?.map(|r| AnySample {
            topic: self.topic.clone(),
            ty: T::TOPIC_TYPE,
            trace: *r.sample.trace(),
            json: bus_types::BusJson::to_json(&r.sample),
            recv_ns: r.recv_ns,
        }))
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
}

impl<S: Service + 'static> bus_types::TopicTypeVisitor for OpenAnyInbox<'_, S> {
    type Output = anyhow::Result<Box<dyn AnyInbox<S>>>;
    fn visit<T: BusSample>(self) -> Self::Output {
        Ok(Box::new(Inbox::<S, T>::open(self.node, self.topic, self.buffer_size, self.taken)?))
    }
}
