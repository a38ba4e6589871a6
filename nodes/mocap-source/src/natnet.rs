//! `backend = "natnet"`: live frames from OptiTrack Motive (or `natnet-sim`) over NatNet.
//!
//! The connection is made inside the node's loop, retried until `connect_timeout_s`, so the
//! node is ready (and a simulated server started after it) before Motive answers.

use bus_types::MocapFrame;
use natnet_link::bodies::{BodyMap, BodySelection, FrameConverter};
use natnet_link::client::{ClientConfig, ClientError, NatNetClient, Transport};
use natnet_link::{Incoming, UpAxis};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::net::Ipv4Addr;
use std::time::{Duration, Instant};

/// `backend = "natnet"`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NatNetConfig {
    /// Motive's address (its "Local Interface" in the streaming pane).
    #[serde(default = "localhost")]
    pub server: Ipv4Addr,
    /// Motive's command port.
    #[serde(default = "command_port")]
    pub command_port: u16,
    /// This machine's address on Motive's network (0.0.0.0 = any); multicast is joined on it.
    #[serde(default = "any")]
    pub local_interface: Ipv4Addr,
    /// `multicast` (Motive's default) or `unicast` (keep-alives are sent).
    #[serde(default)]
    pub transport: Transport,
    /// Multicast group and data port; default: what Motive's server info advertises.
    #[serde(default)]
    pub multicast_group: Option<Ipv4Addr>,
    #[serde(default)]
    pub data_port: Option<u16>,
    /// Motive's streaming up-axis (`y` by default in Motive, `z` when set so).
    #[serde(default)]
    pub up_axis: UpAxis,
    /// Published body name -> Motive rigid body name: `{ hand = "RightHand", object = "Mug" }`.
    pub bodies: BTreeMap<String, String>,
    /// Ask for this bitstream version (`"4.1"`, unicast, Motive 3+); default: Motive's own.
    #[serde(default)]
    pub bitstream: Option<String>,
    /// Give up when Motive has not answered for this long.
    #[serde(default = "connect_timeout")]
    pub connect_timeout_s: f64,
    /// Stop when no frame arrived for this long (for recorded or simulated streams that end);
    /// default: wait for frames forever.
    #[serde(default)]
    pub idle_stop_s: Option<f64>,
    /// Stop after this many frames.
    #[serde(default)]
    pub max_frames: Option<u64>,
}

fn localhost() -> Ipv4Addr {
    Ipv4Addr::LOCALHOST
}
fn any() -> Ipv4Addr {
    Ipv4Addr::UNSPECIFIED
}
fn command_port() -> u16 {
    natnet_link::DEFAULT_COMMAND_PORT
}
fn connect_timeout() -> f64 {
    30.0
}

/// A NatNet source setting that cannot work, whatever Motive streams.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NatNetConfigError {
    #[error("`bodies` names no rigid body; write e.g. bodies = {{ hand = \"RightHand\", object = \"Mug\" }}")]
    NoBodies,
    #[error("`bodies` names {0} rigid bodies; at most {max}", max = bus_types::MAX_RIGID_BODIES)]
    TooManyBodies(usize),
    #[error(transparent)]
    Bitstream(#[from] natnet_link::wire::VersionError),
    #[error("`connect_timeout_s` must be a positive number of seconds")]
    ConnectTimeout,
}

impl NatNetConfig {
    /// Checks what can be checked without Motive.
    pub fn check(&self) -> Result<(), NatNetConfigError> {
        if self.bodies.is_empty() {
            return Err(NatNetConfigError::NoBodies);
        }
        if self.bodies.len() > bus_types::MAX_RIGID_BODIES {
            return Err(NatNetConfigError::TooManyBodies(self.bodies.len()));
        }
        if let Some(v) = &self.bitstream {
            natnet_link::wire::parse_version(v).and_then(natnet_link::wire::layout_for)?;
        }
        if !(self.connect_timeout_s.is_finite() && self.connect_timeout_s > 0.0) {
            return Err(NatNetConfigError::ConnectTimeout);
        }
        Ok(())
    }

    fn client_config(&self, attempt_timeout: Duration) -> ClientConfig {
        ClientConfig {
            server: self.server,
            command_port: self.command_port,
            local_interface: self.local_interface,
            transport: self.transport,
            multicast_group: self.multicast_group,
            data_port: self.data_port,
            connect_timeout: attempt_timeout,
            keepalive_every: Duration::from_secs(1),
            bitstream: self.bitstream.as_deref().and_then(|v| natnet_link::wire::parse_version(v).ok()),
        }
    }
}

/// The live connection and its conversion into mocap frames.
pub struct NatNetSource {
    config: NatNetConfig,
    connection: Option<(NatNetClient, FrameConverter)>,
    started: Instant,
    last_frame: Instant,
    frames: u64,
    finished: bool,
}

impl NatNetSource {
    pub fn new(config: NatNetConfig) -> anyhow::Result<Self> {
        config.check()?;
        Ok(Self {
            config,
            connection: None,
            started: Instant::now(),
            last_frame: Instant::now(),
            frames: 0,
            finished: false,
        })
    }

    pub fn finished(&self) -> bool {
        self.finished
    }

    fn connect(&mut self) -> anyhow::Result<()> {
        let deadline = Duration::from_secs_f64(self.config.connect_timeout_s);
        let remaining = deadline.saturating_sub(self.started.elapsed());
        let attempt = remaining.min(Duration::from_secs(1)).max(Duration::from_millis(100));
        match NatNetClient::connect(&self.config.client_config(attempt)) {
            Ok(client) => {
                let selection = BodySelection::from_map(&self.config.bodies);
                let map = BodyMap::resolve(&selection, client.model())?;
                let converter =
                    FrameConverter::new(map, self.config.up_axis, client.server_info().high_res_clock_frequency);
                self.connection = Some((client, converter));
                self.last_frame = Instant::now();
                Ok(())
            }
            Err(ClientError::NoServerInfo { .. }) if self.started.elapsed() < deadline => {
                tracing::debug!("no answer from Motive at {}:{} yet", self.config.server, self.config.command_port);
                Ok(())
            }
            Err(ClientError::NoServerInfo { server, port, .. }) => {
                Err(ClientError::NoServerInfo { server, port, timeout: deadline }.into())
            }
            Err(e) => Err(e.into()),
        }
    }

    /// Frames that arrived since the last call (waits a few milliseconds for the first).
    pub fn poll(&mut self) -> anyhow::Result<Vec<MocapFrame>> {
        let mut out = Vec::new();
        if self.connection.is_none() {
            self.connect()?;
            return Ok(out);
        }
        let Some((client, converter)) = &mut self.connection else { return Ok(out) };
        let mut wait = Duration::from_millis(5);
        while out.len() < 64 {
            let Some((message, received)) = client.recv(wait)? else { break };
            wait = Duration::ZERO;
            match message {
                Incoming::Frame(frame) => {
                    // Bit 1 of the frame parameters: Motive's model list changed.
                    if frame.params & 0x02 != 0 {
                        client.request_model()?;
                    }
                    out.push(converter.convert(&frame, received));
                    self.frames += 1;
                    self.last_frame = Instant::now();
                    if self.config.max_frames.is_some_and(|m| self.frames >= m) {
                        self.finished = true;
                        break;
                    }
                }
                Incoming::ModelDef(model) => {
                    match BodyMap::resolve(&BodySelection::from_map(&self.config.bodies), &model) {
                        Ok(map) => {
                            *converter = FrameConverter::new(
                                map,
                                self.config.up_axis,
                                client.server_info().high_res_clock_frequency,
                            )
                        }
                        Err(e) => tracing::warn!("new model definitions: {e}; keeping the previous body map"),
                    }
                }
                _ => {}
            }
        }
        if self.config.idle_stop_s.is_some_and(|s| self.last_frame.elapsed().as_secs_f64() > s) {
            tracing::info!(idle_s = self.config.idle_stop_s, "no NatNet frame for a while; stopping");
            self.finished = true;
        }
        Ok(out)
    }

    /// Logs what the connection saw.
    pub fn report(&self) {
        if let Some((client, converter)) = &self.connection {
            client.disconnect();
            let wire = client.counts();
            let conv = converter.counts();
            tracing::info!(
                frames = conv.frames,
                datagrams = wire.datagrams,
                rejected = wire.rejected(),
                truncated = wire.truncated,
                malformed = wire.malformed,
                missed_frames = conv.missed_frames,
                untracked = conv.untracked,
                rejected_poses = conv.rejected_poses,
                restarts = conv.restarts,
                "NatNet source finished"
            );
        }
    }
}
