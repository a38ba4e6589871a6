//! The live view: serves a running graph to the Foxglove app over the Foxglove WebSocket
//! protocol, with the official Foxglove SDK's server.
//!
//! Every input topic is served as the logger records it (our JSON with its JSON schema, on the
//! same `/node/port` topic), and so are the same Foxglove views the logger writes (`/tf`, poses,
//! the predicted grasp as a labelled marker; `recording_io::views_of`), so a 3D panel shows the
//! reach and the prediction while they happen, and a recording opened later shows the same.
//! Messages carry the capture time as their log time, the clock the 3D panel plays on.
//!
//! The view never slows the graph: the SDK queues messages per client and drops a slow client's
//! backlog; with no client connected nothing is encoded.

//!
//! Without the `server` feature (default on) the crate is [`kind`] alone, what `mpf`'s
//! registry of node kinds needs.

pub mod kind;
#[cfg(feature = "server")]
mod server;

pub use kind::{Config, DESCRIPTOR, PORT_SEARCH};
#[cfg(feature = "server")]
pub use server::{serve, LiveView};
