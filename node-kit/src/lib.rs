//! The one place for bus plumbing. Every node binary and the launcher go through this crate;
//! no other crate names iceoryx2.
//!
//! - [`NodeSpec`]: what the launcher tells a node (its id, bus domain, ports, config), as JSON.
//! - [`BusDomain`]: an isolated iceoryx2 domain (prefix + root path) per pipeline run.
//! - [`TopicQos`] and [`create_topic`]: the launcher creates every service up front.
//! - [`NodeContext`]: opens a node's ports, waits on a WaitSet (spinning first only when the
//!   node's `realtime` table says `wait = "spin"`), locks its memory if asked, stamps trace
//!   headers, and turns SIGINT/SIGTERM into one last drain before a clean exit.
//! - [`run_node`]: the whole `main` of a node binary, minus its own logic.
//!
//! The runner is generic over the iceoryx2 service variant, so tests can run nodes in-process
//! on `local::Service` without touching `/dev/shm`.

mod bus_error;
mod clock;
mod context;
mod domain;
mod histogram;
pub mod lockstep;
mod logging;
mod ports;
mod progress;
mod realtime;
mod spec;
#[cfg(feature = "zenoh-link")]
pub mod zenoh_link;

pub use clock::now_ns;
pub use context::{run_node, Next, NodeContext, Wake};
pub use domain::{create_topic, BusDomain, TopicHandles, TopicQos};
pub use histogram::LatencyHistogram;
pub use logging::{error_chain, init_tracing};
pub use ports::{
    drain_side_input, send_if_declared, socket_path, AnyInbox, AnySample, ErasedSample, Inbox, Outbox, Received,
    WaitSource, Waitable,
};
pub use progress::Progress;
pub use spec::{InputSpec, NodeFiles, NodeSpec, OutputSpec, TopicRef, Transport};

/// The environment variable in which the launcher tells a node which start of it this is (1 for
/// the first, 2 after the first restart, ...).
pub const START_ENV: &str = "MPF_NODE_START";

/// Which start of this node the process is (1 when not started by a launcher).
pub fn start_number() -> u32 {
    std::env::var(START_ENV).ok().and_then(|v| v.parse().ok()).unwrap_or(1)
}

/// The iceoryx2 service variant nodes use between processes.
pub type IpcService = iceoryx2::service::ipc::Service;
/// The in-process service variant, for tests.
pub type LocalService = iceoryx2::service::local::Service;
/// An iceoryx2 node (a process's membership in a domain), for the launcher to hold.
pub type BusNode<S = IpcService> = iceoryx2::node::Node<S>;
