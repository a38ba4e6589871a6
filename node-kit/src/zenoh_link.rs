//! One graph across machines: iceoryx2's own link (`iceoryx2-link`) over its Zenoh carrier
//! (`iceoryx2-integrations-zenoh-link-carrier`), restricted to the topics that cross hosts.
//!
//! The link mirrors a topic's publish-subscribe and event services between the hosts' bus
//! domains: the samples cross as the bytes iceoryx2 holds (trace stamps included), keyed by a
//! fingerprint of the service's types, so a peer with other types never receives them. On top,
//! each host's link publishes a manifest of the topics it carries with their versioned type
//! names and sizes, so a mismatch is an error that names both sides instead of silence, and
//! peers find out that each other's bridges are up before the sources start.

use crate::bus_error::bus_error;
use anyhow::{anyhow, bail, Context};
use bus_types::{BusSample, TopicType, TopicTypeVisitor};
use iceoryx2::prelude::*;
use iceoryx2::service::service_hash::ServiceHash;
use iceoryx2_integrations_zenoh_link_carrier::ZenohCarrier;
use iceoryx2_link::Link;
use iceoryx2_link_tunnel::Tunnel;
use std::collections::BTreeMap;
use std::time::{Duration, Instant};
use zenoh::Wait;

use crate::domain::{service_name, BusDomain};

/// A topic this host's link carries, and which way.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct CrossingTopic {
    pub topic: String,
    /// The versioned type name (`mpf.HandInObject.v3`).
    pub ty: String,
    /// Written here and read on another host (else read here, written elsewhere).
    pub outgoing: bool,
}

/// What one host's link says about itself (`mpf/<run>/manifest/<host>`).
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Manifest {
    pub host: String,
    /// Topic -> `type name/size in bytes`.
    pub types: BTreeMap<String, String>,
    /// Whether every topic it carries is bridged (its side of the link is up).
    pub bridged: bool,
}

fn type_signature(ty: TopicType) -> String {
    format!("{}/{}", ty.type_name(), ty.size())
}

/// The first disagreement between two manifests on a topic both carry, as an error a person
/// can act on.
pub fn check_manifests(mine: &Manifest, theirs: &Manifest) -> anyhow::Result<()> {
    for (topic, signature) in &mine.types {
        if let Some(other) = theirs.types.get(topic).filter(|other| *other != signature) {
            bail!(
                "topic `{topic}` is {signature} on host `{}` but {other} on host `{}` (type/size in bytes): \
                 both hosts must run the same mpf build",
                mine.host,
                theirs.host
            );
        }
    }
    Ok(())
}

struct ServiceHashes<'a> {
    node: &'a Node<ipc::Service>,
    topic: &'a str,
}

impl TopicTypeVisitor for ServiceHashes<'_> {
    type Output = anyhow::Result<[ServiceHash; 2]>;
    fn visit<T: BusSample>(self) -> Self::Output {
        let name = service_name(self.topic)?;
        let pubsub = self
            .node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .open()
            .map_err(|e| bus_error(format_args!("cannot open topic `{}`", self.topic), e))?;
        let event = self
            .node
            .service_builder(&name)
            .event()
            .open()
            .map_err(|e| bus_error(format_args!("cannot open the event service of `{}`", self.topic), e))?;
        Ok([*pubsub.service_hash(), *event.service_hash()])
    }
}

/// Wakes the link's node when the carrier holds something for it. The carrier signals a
/// process-local event on every arrival, which only a thread can wait on; this thread forwards
/// each wake to a bus event the node's wait set watches, so a sample from another host is
/// moved on as soon as it lands instead of at the next look, and an idle link sleeps.
pub struct CarrierWake {
    listener: iceoryx2::port::listener::Listener<ipc::Service>,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
    _service: iceoryx2::service::port_factory::event::PortFactory<ipc::Service>,
}

impl crate::Waitable<ipc::Service> for CarrierWake {
    fn wait_source(&self) -> crate::ports::WaitSource<'_, ipc::Service> {
        crate::ports::WaitSource::Listener(&self.listener)
    }
}

impl CarrierWake {
    /// Takes the wakes that arrived (the link's next turn serves them all).
    pub fn drain(&self) {
        let _ = self.listener.try_wait(|_| {});
    }
}

impl Drop for CarrierWake {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// The bus event service a link's carrier wake goes through (each thread opens its own).
fn wake_service(
    node: &Node<ipc::Service>,
    name: &ServiceName,
) -> anyhow::Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>> {
    node.service_builder(name)
        .event()
        .open_or_create()
        .map_err(|e| bus_error(format_args!("cannot make the link's wake service"), e))
}

/// How often a link looks for new services while a bridge is missing, and once all are up.
const DISCOVERY: Duration = Duration::from_millis(100);
const SETTLED_DISCOVERY: Duration = Duration::from_secs(2);

/// Where a link's turns go (ns): a crossing sample waits behind whichever runs.
#[derive(Debug, Clone, Default)]
pub struct LinkTimings {
    /// Looking for new services (every 100 ms).
    pub discovery: crate::LatencyHistogram,
    /// Moving what is pending across, every turn.
    pub propagation: crate::LatencyHistogram,
}

/// The link of one host.
pub struct ZenohLink {
    link: Link<ipc::Service, Tunnel<ZenohCarrier>>,
    session: zenoh::Session,
    manifest_key: String,
    peers_key: String,
    mine: Manifest,
    hashes: Vec<[ServiceHash; 2]>,
    peers: BTreeMap<String, (Manifest, Instant)>,
    last_manifest: Option<Instant>,
    last_discovery: Option<Instant>,
    peer_manifests: zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    timings: LinkTimings,
}

impl ZenohLink {
    /// Opens this host's side: a zenoh session listening on `listen` and connecting to
    /// `connect` (no multicast scouting: peers are the hosts the pipeline names), the link
    /// over it for `topics` only, and the manifest exchange under `mpf/<run>`.
    pub fn open(
        domain: &BusDomain,
        run: &str,
        host: &str,
        listen: &[String],
        connect: &[String],
        topics: &[(String, TopicType, bool)],
    ) -> anyhow::Result<Self> {
        let mut config = zenoh::Config::default();
        let set = |config: &mut zenoh::Config, key: &str, value: String| {
            config.insert_json5(key, &value).map_err(|e| anyhow!("zenoh config `{key}` = {value}: {e}"))
        };
        set(&mut config, "mode", "\"peer\"".into())?;
        set(&mut config, "scouting/multicast/enabled", "false".into())?;
        set(&mut config, "listen/endpoints", serde_json::to_string(listen)?)?;
        set(&mut config, "connect/endpoints", serde_json::to_string(connect)?)?;
        // Peers come and go (a host started later, restarted): keep trying to reach them.
        set(&mut config, "connect/timeout_ms", "-1".into())?;
        set(&mut config, "connect/exit_on_failure", "false".into())?;
        set(&mut config, "listen/exit_on_failure", "true".into())?;
        // Samples wait for room on the wire instead of being dropped (zenoh's default for
        // data is to drop after 1 ms of congestion), and go out at once instead of batched.
        let samples = r#"[{ key_exprs: ["iox2/v1/channel/**"], config: { congestion_control: "block", priority: "data_high", express: true } }]"#;
        set(&mut config, "qos/publication", samples.into())?;
        let session = zenoh::open(config)
            .wait()
            .map_err(|e| anyhow!("cannot open the zenoh session (listen {listen:?}, connect {connect:?}): {e}"))?;
        let carrier =
            ZenohCarrier::open(session.clone()).map_err(|e| anyhow!("cannot start the zenoh carrier: {e}"))?;
        let node = domain.node::<ipc::Service>(&format!("link-{host}"))?;
        let iox_config = domain.config()?;
        let names: Vec<String> =
            topics.iter().map(|(t, _, _)| service_name(t).map(|n| n.as_str().to_string())).collect::<Result<_, _>>()?;
        let hashes = topics
            .iter()
            .map(|(topic, ty, _)| ty.visit(ServiceHashes { node: &node, topic }))
            .collect::<anyhow::Result<Vec<_>>>()?;
        let link = Link::new(node, Tunnel::new(carrier, &iox_config))
            .with_filter(move |name: &ServiceName| names.iter().any(|n| n == name.as_str()));
        let base = format!("mpf/{run}");
        let peers_key = format!("{base}/manifest/*");
        let subscriber = session
            .declare_subscriber(&peers_key)
            .wait()
            .map_err(|e| anyhow!("cannot subscribe to the peers' manifests: {e}"))?;
        let mine = Manifest {
            host: host.to_string(),
            types: topics.iter().map(|(t, ty, _)| (t.clone(), type_signature(*ty))).collect(),
            bridged: false,
        };
        Ok(Self {
            link,
            session,
            manifest_key: format!("{base}/manifest/{host}"),
            peers_key,
            mine,
            hashes,
            peers: BTreeMap::new(),
            last_manifest: None,
            last_discovery: None,
            peer_manifests: subscriber,
            timings: LinkTimings::default(),
        })
    }

    /// Whether every topic this host carries is bridged on its side.
    pub fn bridged(&self) -> bool {
        let bridges = self.link.bridges();
        self.hashes.iter().all(|[pubsub, event]| bridges.contains(pubsub) && bridges.contains(event))
    }

    /// One turn: discovers services (every 100 ms, every 2 s once all is bridged), moves what is
    /// pending across, publishes the manifest (every 250 ms) and reads the peers'. An error on a
    /// manifest that disagrees.
    pub fn step(&mut self) -> anyhow::Result<()> {
        let now = Instant::now();
        // A discovery takes 4-5 ms here (70 ms at worst), and a sample arriving meanwhile waits
        // for it: every 100 ms that was the hop's p99. So it runs that often only while a
        // bridge is missing on either side, then every 2 s (new services are rare once a graph
        // runs; a peer that restarts reports itself unbridged and brings the fast pace back).
        let settled = self.mine.bridged && !self.peers.is_empty() && self.peers.values().all(|(m, _)| m.bridged);
        let interval = if settled { SETTLED_DISCOVERY } else { DISCOVERY };
        if self.last_discovery.is_none_or(|t| now - t >= interval) {
            if let Err(e) = self.link.discover() {
                tracing::warn!("link discovery: {e}");
            }
            self.last_discovery = Some(now);
            self.timings.discovery.record(now.elapsed().as_nanos() as u64);
        }
        let propagating = Instant::now();
        if let Err(e) = self.link.propagate() {
            tracing::warn!("link propagation: {e}");
        }
        self.timings.propagation.record(propagating.elapsed().as_nanos() as u64);
        if self.last_manifest.is_none_or(|t| now - t >= Duration::from_millis(250)) {
            self.mine.bridged = self.bridged();
            let bytes = serde_json::to_vec(&self.mine)?;
            self.session
                .put(&self.manifest_key, bytes)
                .wait()
                .map_err(|e| anyhow!("cannot publish the manifest on {}: {e}", self.manifest_key))?;
            self.last_manifest = Some(now);
        }
        while let Ok(Some(sample)) = self.peer_manifests.try_recv() {
            let bytes = sample.payload().to_bytes();
            let Ok(theirs) = serde_json::from_slice::<Manifest>(&bytes) else {
                tracing::warn!(key = %sample.key_expr(), "a manifest that does not parse, ignored");
                continue;
            };
            if theirs.host == self.mine.host {
                continue;
            }
            check_manifests(&self.mine, &theirs)
                .with_context(|| format!("the link to host `{}` ({})", theirs.host, self.peers_key))?;
            if !self.peers.contains_key(&theirs.host) {
                tracing::info!(peer = %theirs.host, "peer host's link is up");
            }
            self.peers.insert(theirs.host.clone(), (theirs, now));
        }
        Ok(())
    }

    /// The wake of this link's carrier (see [`CarrierWake`]), for the node's wait set; made once.
    pub fn carrier_wake(&mut self, domain: &BusDomain, host: &str) -> anyhow::Result<CarrierWake> {
        let arrivals = self.link.listener().map_err(|e| anyhow!("cannot listen to the zenoh carrier: {e}"))?;
        let node = domain.node::<ipc::Service>(&format!("link-wake-{host}"))?;
        let name = ServiceName::new(&format!("mpf/link-wake/{host}"))
            .map_err(|e| bus_error(format_args!("the link's wake service name"), e))?;
        let service = wake_service(&node, &name)?;
        let listener = service
            .listener_builder()
            .create()
            .map_err(|e| bus_error(format_args!("cannot listen to the link's wake service"), e))?;
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let (thread_domain, thread_stop) = (domain.clone(), stop.clone());
        let thread = std::thread::Builder::new()
            .name("carrier-wake".into())
            .spawn(move || {
                // Bus ports stay on the thread that made them: this thread has its own node.
                let notifier = thread_domain.node::<ipc::Service>("link-wake-thread").and_then(|node| {
                    let service = wake_service(&node, &name)?;
                    let notifier = service
                        .notifier_builder()
                        .create()
                        .map_err(|e| bus_error(format_args!("the link's wake notifier"), e))?;
                    Ok((node, service, notifier))
                });
                let (_node, _service, notifier) = match notifier {
                    Ok(made) => made,
                    Err(e) => return tracing::error!("the carrier's wake cannot reach the link: {e:#}"),
                };
                while !thread_stop.load(std::sync::atomic::Ordering::Relaxed) {
                    match arrivals.timed_wait(|_| {}, Duration::from_millis(100)) {
                        Ok(0) => {}
                        Ok(_) => {
                            let _ = notifier.notify();
                        }
                        Err(e) => return tracing::error!("waiting on the zenoh carrier: {e:?}"),
                    }
                }
            })
            .context("cannot start the carrier's wake thread")?;
        Ok(CarrierWake { listener, stop, thread: Some(thread), _service: service })
    }

    /// How long the link's discovery and propagation took, per turn.
    pub fn timings(&self) -> &LinkTimings {
        &self.timings
    }

    /// Closes the link's bridges, then the zenoh session (its peers see this host leave).
    pub fn close(self) {
        let ZenohLink { link, session, peer_manifests, .. } = self;
        drop(link);
        drop(peer_manifests);
        if let Err(e) = session.close().wait() {
            tracing::warn!("closing the zenoh session: {e}");
        }
    }

    /// Peer hosts heard from, with how long ago, and whether their side is bridged.
    pub fn peers(&self) -> impl Iterator<Item = (&str, Duration, bool)> {
        self.peers.iter().map(|(host, (manifest, at))| (host.as_str(), at.elapsed(), manifest.bridged))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn manifest(host: &str, types: &[(&str, TopicType)]) -> Manifest {
        Manifest {
            host: host.into(),
            types: types.iter().map(|(t, ty)| (t.to_string(), type_signature(*ty))).collect(),
            bridged: true,
        }
    }

    #[test]
    fn hosts_that_disagree_on_a_topics_type_are_an_error_naming_both() {
        let mine = manifest("capture", &[("transformer.hand_in_object", TopicType::HandInObject)]);
        let same = manifest("inference", &[("transformer.hand_in_object", TopicType::HandInObject)]);
        assert!(check_manifests(&mine, &same).is_ok());
        let other = manifest("inference", &[("transformer.hand_in_object", TopicType::GraspPrediction)]);
        let e = check_manifests(&mine, &other).unwrap_err().to_string();
        assert!(e.contains("transformer.hand_in_object") && e.contains("capture") && e.contains("inference"), "{e}");
        assert!(e.contains("mpf.HandInObject") && e.contains("mpf.GraspPrediction"), "{e}");
        // Topics only one side carries are not compared.
        let unrelated = manifest("inference", &[("infer.prediction", TopicType::GraspPrediction)]);
        assert!(check_manifests(&mine, &unrelated).is_ok());
    }
}
