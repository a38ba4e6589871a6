//! OptiTrack NatNet for mpf.
//!
//! - [`wire`]: datagrams in, decoded messages out; malformed input is counted and skipped,
//!   never half-read. The byte layouts are the `natnet` crate's (3.0-4.1); 4.2+ frames use the
//!   4.1 layout, as the SDK's own client does.
//! - [`axes`]: Motive's Y-up world to mpf's Z-up world.
//! - [`clock`]: host capture time from the camera mid-exposure ticks.
//! - [`bodies`]: rigid bodies chosen by name through the model definitions, turned into
//!   [`bus_types::MocapFrame`]s.
//! - [`client`]: the connection to a Motive server (handshake, model definitions, unicast with
//!   keep-alives or multicast).
//! - [`server`]: a simulated Motive server streaming frames the same way, for tests and demos.

/// The wire-format crate, for callers that build frames or model definitions.
pub use natnet;

pub mod axes;
pub mod bodies;
pub mod client;
pub mod clock;
pub mod server;
pub mod wire;

pub use axes::UpAxis;
pub use bodies::{BodyMap, BodyMapError, BodySelection, FrameConverter};
pub use client::{ClientConfig, NatNetClient, Transport};
pub use clock::CaptureClock;
pub use server::{SimServer, SimServerConfig};
pub use wire::{Incoming, StreamDecoder, WireCounts};

/// Motive's command port.
pub const DEFAULT_COMMAND_PORT: u16 = 1510;
/// Motive's data port.
pub const DEFAULT_DATA_PORT: u16 = 1511;
/// Motive's default multicast group.
pub const DEFAULT_MULTICAST_GROUP: std::net::Ipv4Addr = std::net::Ipv4Addr::new(239, 255, 42, 99);
