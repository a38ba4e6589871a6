//! An isolated iceoryx2 domain per pipeline run, and the services of its topics.

use crate::bus_error::bus_error;
use anyhow::Context;
use bus_types::{BusSample, TopicType, TopicTypeVisitor};
use iceoryx2::config::Config;
use iceoryx2::node::NodeView;
use iceoryx2::node::{Node, NodeBuilder, NodeState};
use iceoryx2::prelude::{CallbackProgression, FileName, NodeName, Path as IoxPath, SemanticString, ServiceName};
use iceoryx2::service::Service;
use std::path::PathBuf;

/// A bus domain: every service of one pipeline run lives under this prefix and root path, so
/// two runs with the same topic names never see each other.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BusDomain {
    /// Prefix of every shared-memory file (`mpf_<run>_`).
    pub prefix: String,
    /// Directory of the domain's non-shm files (service configs, node dirs, event sockets).
    pub root: PathBuf,
}

/// The longest path a Unix socket can have (`sun_path` is 108 bytes with its NUL).
const UNIX_SOCKET_PATH_MAX: usize = 107;
/// iceoryx2 names an event socket `<root>/<prefix><id>.event`; the id is a u128 in decimal,
/// seen as 30 digits (a small counter times 2^97); 32 leaves room for the counter.
const EVENT_SOCKET_SUFFIX: usize = 32 + ".event".len();

impl BusDomain {
    /// The domain of run `run_id` whose directory is `run_dir`: `mpf_<run>_` files with their
    /// root in `<run_dir>/bus`. Where that would not fit a Unix socket path (a long id or a deep
    /// run directory), the prefix is a hash of the id and the root a short directory in the
    /// system temp dir; the run's record says where, so every tool finds it.
    pub fn for_run(run_id: &str, run_dir: &std::path::Path) -> Self {
        let plain = BusDomain { prefix: format!("mpf_{run_id}_"), root: run_dir.join("bus") };
        if plain.check_paths().is_ok() {
            return plain;
        }
        let hash = seeded::fnv1a(run_dir.as_os_str().as_encoded_bytes());
        let short = format!("{:012x}", hash >> 16);
        BusDomain { prefix: format!("mpf_{short}_"), root: std::env::temp_dir().join(format!("mpf-bus-{short}")) }
    }

    /// Checks that the domain's event sockets fit a Unix socket path. Past the limit iceoryx2
    /// fails later, at the first listener, with a bare `ResourceCreationFailed`.
    pub fn check_paths(&self) -> anyhow::Result<()> {
        let longest = self.root.as_os_str().len() + 1 + self.prefix.len() + EVENT_SOCKET_SUFFIX;
        if longest > UNIX_SOCKET_PATH_MAX {
            anyhow::bail!(
                "the run's bus directory {} is too long: its event sockets would need {longest} bytes, and a Unix \
                 socket path has at most {UNIX_SOCKET_PATH_MAX}; set MPF_RUN_DIR (or --run-dir) to a shorter \
                 directory, or use a shorter --run-id",
                self.root.display()
            );
        }
        Ok(())
    }

    /// The iceoryx2 config for this domain.
    pub fn config(&self) -> anyhow::Result<Config> {
        let mut config = Config::default();
        config.global.prefix = FileName::new(self.prefix.as_bytes())
            .map_err(|e| bus_error(format_args!("bus prefix `{}` is not a valid file name", self.prefix), e))?;
        let mut root = self.root.to_string_lossy().into_owned();
        if !root.ends_with('/') {
            root.push('/');
        }
        let root_path = IoxPath::new(root.as_bytes())
            .map_err(|e| bus_error(format_args!("bus root `{root}` is not a valid path"), e))?;
        config.global.set_root_path(&root_path);
        Ok(config)
    }

    /// Creates an iceoryx2 node named `name` in this domain.
    pub fn node<S: Service>(&self, name: &str) -> anyhow::Result<Node<S>> {
        std::fs::create_dir_all(&self.root)
            .with_context(|| format!("cannot create bus root {}", self.root.display()))?;
        let node_name = NodeName::new(name).map_err(|e| bus_error(format_args!("invalid node name `{name}`"), e))?;
        NodeBuilder::new()
            .name(&node_name)
            .config(&self.config()?)
            .create::<S>()
            .map_err(|e| bus_error(format_args!("cannot create bus node `{name}` in domain {}", self.prefix), e))
    }

    /// Removes the resources of nodes whose process died (kill -9, crash); returns how many
    /// dead nodes were found.
    pub fn cleanup_dead_nodes<S: Service>(&self) -> anyhow::Result<usize> {
        let config = self.config()?;
        let mut dead = Vec::new();
        Node::<S>::list(&config, |state| {
            if let NodeState::Dead(view) = state {
                dead.push(view);
            }
            CallbackProgression::Continue
        })
        .map_err(|e| bus_error(format_args!("cannot list bus nodes of domain {}", self.prefix), e))?;
        let found = dead.len();
        for view in dead {
            if let Err(e) = view.try_remove_stale_resources() {
                tracing::warn!("could not clean up a dead bus node: {e}");
            }
        }
        Ok(found)
    }

    /// How many nodes of this domain are alive (other processes included).
    pub fn alive_nodes<S: Service>(&self) -> anyhow::Result<Vec<String>> {
        let config = self.config()?;
        let mut alive = Vec::new();
        Node::<S>::list(&config, |state| {
            if let NodeState::Alive(view) = state {
                let name = view.details().as_ref().map(|d| d.name().to_string()).unwrap_or_default();
                alive.push(name);
            }
            CallbackProgression::Continue
        })
        .map_err(|e| bus_error(format_args!("cannot list bus nodes of domain {}", self.prefix), e))?;
        Ok(alive)
    }

    /// The shared-memory files of this domain in `/dev/shm`.
    pub fn shm_files(&self) -> Vec<PathBuf> {
        shm_files_with_prefix(&self.prefix)
    }

    /// Deletes every file of the domain: its shm files and its root directory. Call only when
    /// no process of the run is alive.
    pub fn remove_files(&self) {
        for file in self.shm_files() {
            let _ = std::fs::remove_file(file);
        }
        let _ = std::fs::remove_dir_all(&self.root);
    }
}

/// Shared-memory files whose name starts with `prefix`.
pub fn shm_files_with_prefix(prefix: &str) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir("/dev/shm") else { return Vec::new() };
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with(prefix))
        .map(|e| e.path())
        .collect();
    files.sort();
    files
}

/// How a topic's services are sized; derived from the pipeline by the launcher.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TopicQos {
    /// The largest subscriber buffer any subscriber may ask for.
    pub buffer_size: usize,
    /// Past samples delivered to a late subscriber.
    pub history: usize,
    /// Subscriber slots, spares for attached nodes included.
    pub max_subscribers: usize,
    /// Publisher slots (two, so a restarted publisher can join before its dead predecessor is
    /// cleaned up).
    pub max_publishers: usize,
    /// Node slots on the service.
    pub max_nodes: usize,
    /// Publishers wait for a full reader instead of overwriting (`[bus] backpressure`).
    pub backpressure: bool,
}

/// Keeps a topic's pub/sub and event services alive while it is held.
pub struct TopicHandles {
    pub(crate) _keep_alive: Box<dyn std::any::Any>,
}

struct CreateTopic<'a, S: Service> {
    node: &'a Node<S>,
    topic: &'a str,
    qos: TopicQos,
}

impl<S: Service + 'static> TopicTypeVisitor for CreateTopic<'_, S> {
    type Output = anyhow::Result<TopicHandles>;
    fn visit<T: BusSample>(self) -> anyhow::Result<TopicHandles> {
        let name = service_name(self.topic)?;
        let pubsub = self
            .node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .max_publishers(self.qos.max_publishers)
            .max_subscribers(self.qos.max_subscribers)
            .subscriber_max_buffer_size(self.qos.buffer_size)
            .history_size(self.qos.history)
            .subscriber_max_borrowed_samples(2)
            // Overwrite the oldest sample of a full reader, unless publishers wait for it.
            .enable_safe_overflow(!self.qos.backpressure)
            .max_nodes(self.qos.max_nodes)
            .create()
            .map_err(|e| bus_error(format_args!("cannot create topic `{}` ({})", self.topic, T::TOPIC_TYPE), e))?;
        let event = self
            .node
            .service_builder(&name)
            .event()
            .max_notifiers(self.qos.max_publishers)
            .max_listeners(self.qos.max_subscribers)
            .max_nodes(self.qos.max_nodes)
            .create()
            .map_err(|e| bus_error(format_args!("cannot create the event service of topic `{}`", self.topic), e))?;
        Ok(TopicHandles { _keep_alive: Box::new((pubsub, event)) })
    }
}

/// Creates the pub/sub service of `topic` (type `ty`) and its paired event service.
pub fn create_topic<S: Service + 'static>(
    node: &Node<S>,
    topic: &str,
    ty: TopicType,
    qos: TopicQos,
) -> anyhow::Result<TopicHandles> {
    ty.visit(CreateTopic { node, topic, qos })
}

/// The iceoryx2 service name of a topic.
pub(crate) fn service_name(topic: &str) -> anyhow::Result<ServiceName> {
    let name = format!("mpf/{topic}");
    ServiceName::new(&name).map_err(|e| bus_error(format_args!("invalid topic name `{topic}`"), e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bus_directory_too_long_for_unix_sockets_is_refused_with_the_way_out() {
        let short = BusDomain { prefix: "mpf_run1_".into(), root: PathBuf::from("/tmp/mpf/runs/run1/bus") };
        assert!(short.check_paths().is_ok());
        let long = BusDomain {
            prefix: "mpf_bench1000ice_".into(),
            root: PathBuf::from("/tmp/mpf-bench/rate-1000-iceoryx2/runs/bench1000ice/bus"),
        };
        let err = long.check_paths().unwrap_err().to_string();
        assert!(err.contains("too long") && err.contains("MPF_RUN_DIR"), "{err}");
    }

    #[test]
    fn a_long_run_id_gets_a_short_domain_of_its_own() {
        let dir = PathBuf::from("/tmp/mpf/runs/run1");
        assert_eq!(BusDomain::for_run("run1", &dir).prefix, "mpf_run1_", "short ids keep a readable prefix");
        let id = "a-run-id-of-sixty-characters-for-a-whole-afternoon-session-01";
        let deep = PathBuf::from("/work/some/lab/deep/directory/of/runs").join(id);
        let domain = BusDomain::for_run(id, &deep);
        assert!(domain.check_paths().is_ok(), "{domain:?}");
        let other =
            BusDomain::for_run(id, &deep.with_file_name("another-run-id-of-sixty-characters-for-a-whole-afternoon-0"));
        assert_ne!(domain.prefix, other.prefix, "two runs, two domains");
    }
}
