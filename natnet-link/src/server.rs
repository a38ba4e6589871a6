//! A simulated Motive server: answers connect and model-definition requests on its command port,
//! tracks unicast clients by their keep-alives, and streams frames multicast or unicast.

use crate::axes::UpAxis;
use crate::client::nothing_arrived;
use crate::client::Transport;
use crate::wire::{message_id, MAX_DATAGRAM};
use bus_types::MocapFrame;
use natnet::command::ConnectOptions;
use natnet::{
    ConnectionInfo, DataSet, FrameOfData, FrameTiming, ModelDef, RawSection, RigidBodyDef, ServerInfo, Version,
};
use std::io;
use std::net::{Ipv4Addr, SocketAddr, SocketAddrV4, UdpSocket};
use std::time::{Duration, Instant};

/// After a multicast client connects without asking for model definitions, how long the
/// server waits before streaming (time for the client to join the group).
const JOIN_GRACE: Duration = Duration::from_millis(250);

/// How the simulated server presents itself.
#[derive(Debug, Clone, PartialEq)]
pub struct SimServerConfig {
    pub version: Version,
    /// Address the command socket binds (Motive's local interface) and its port (0 = any).
    pub interface: Ipv4Addr,
    pub command_port: u16,
    pub transport: Transport,
    pub multicast_group: Ipv4Addr,
    pub data_port: u16,
    pub up_axis: UpAxis,
    /// Camera clock ticks per second.
    pub ticks_per_s: u64,
    /// A unicast client silent for this long is dropped (as Motive does).
    pub client_timeout: Duration,
}

impl Default for SimServerConfig {
    fn default() -> Self {
        Self {
            version: Version::V4_1,
            interface: Ipv4Addr::LOCALHOST,
            command_port: crate::DEFAULT_COMMAND_PORT,
            transport: Transport::Multicast,
            multicast_group: crate::DEFAULT_MULTICAST_GROUP,
            data_port: crate::DEFAULT_DATA_PORT,
            up_axis: UpAxis::Y,
            ticks_per_s: 10_000_000,
            client_timeout: Duration::from_secs(5),
        }
    }
}

/// Model definitions for rigid bodies `(name, streaming id)` with no marker descriptions.
pub fn rigid_body_model(bodies: &[(String, i32)]) -> ModelDef {
    ModelDef {
        datasets: bodies
            .iter()
            .map(|(name, id)| {
                DataSet::RigidBody(RigidBodyDef {
                    name: name.clone(),
                    id: *id,
                    parent_id: -1,
                    offset: [0.0; 3],
                    // Marker count 0: the tail every bitstream version accepts.
                    tail: 0i32.to_le_bytes().to_vec(),
                })
            })
            .collect(),
    }
}

/// What the server did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ServerCounts {
    pub connects: u64,
    pub model_requests: u64,
    pub keepalives: u64,
    pub frames_sent: u64,
    pub datagrams_sent: u64,
    pub clients_dropped: u64,
}

#[derive(Debug)]
struct Client {
    addr: SocketAddr,
    last_seen: Instant,
}

/// The simulated server.
#[derive(Debug)]
pub struct SimServer {
    config: SimServerConfig,
    command: UdpSocket,
    data: UdpSocket,
    info: Vec<u8>,
    model: Vec<u8>,
    /// Kept to re-encode the model for another bitstream a client asks for.
    model_def: ModelDef,
    clients: Vec<Client>,
    ever_connected: bool,
    /// When a client first connected (multicast: streaming starts a moment later even if it
    /// never asks for the model definitions).
    first_connect: Option<Instant>,
    counts: ServerCounts,
    buffer: Vec<u8>,
}

/// The server-info and model-definition replies for the configured bitstream.
fn encode_replies(config: &SimServerConfig, model: &ModelDef) -> io::Result<(Vec<u8>, Vec<u8>)> {
    let info = ServerInfo {
        application_name: "mpf natnet-sim".into(),
        server_version: Version::new(3, 1, 0, 0),
        protocol_version: config.version,
        high_res_clock_frequency: config.ticks_per_s,
        connection: ConnectionInfo {
            data_port: config.data_port,
            multicast: config.transport == Transport::Multicast,
            multicast_group: config.multicast_group.octets(),
        },
    }
    .to_datagram()
    .map_err(encode_error)?;
    Ok((info, model.to_datagram(config.version).map_err(encode_error)?))
}

/// The version a `Bitstream,M.m` command asks for (the NatNet SDK's `SetNatNetVersion`).
fn bitstream_request(payload: &[u8]) -> Option<Result<Version, String>> {
    let text = std::str::from_utf8(payload).ok()?.trim_end_matches('\0').trim();
    let asked = text.strip_prefix("Bitstream,")?;
    let mut parts = asked.split('.').map(|p| p.trim().parse::<u8>());
    let version = match (parts.next(), parts.next()) {
        (Some(Ok(major)), Some(Ok(minor))) => Version::new(major, minor, 0, 0),
        _ => return Some(Err(format!("`{text}` is not a bitstream version (Bitstream,M.m)"))),
    };
    Some(version.validate().map(|_| version).map_err(|_| {
        format!("bitstream {}.{} is not supported; supported: 3.0, 3.1, 4.0, 4.1", version.major, version.minor)
    }))
}

/// A NAT_RESPONSE datagram: message id, payload length, payload.
fn response(payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(4 + payload.len());
    out.extend_from_slice(&natnet::NAT_RESPONSE.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u16).to_le_bytes());
    out.extend_from_slice(payload);
    out
}

fn encode_error(e: natnet::Error) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidData, e.to_string())
}

impl SimServer {
    /// Binds the command port and prepares the replies for `model`.
    pub fn bind(config: SimServerConfig, model: &ModelDef) -> io::Result<Self> {
        let command = UdpSocket::bind(SocketAddrV4::new(config.interface, config.command_port))?;
        command.set_nonblocking(true)?;
        let data = {
            use socket2::{Domain, Protocol, Socket, Type};
            let socket = Socket::new(Domain::IPV4, Type::DGRAM, Some(Protocol::UDP))?;
            socket.set_send_buffer_size(4 << 20)?;
            socket.bind(&SocketAddrV4::new(config.interface, 0).into())?;
            if config.transport == Transport::Multicast {
                socket.set_multicast_if_v4(&config.interface)?;
                socket.set_multicast_loop_v4(true)?;
                socket.set_multicast_ttl_v4(1)?;
            }
            UdpSocket::from(socket)
        };
        let (info, model_bytes) = encode_replies(&config, model)?;
        Ok(Self {
            config,
            command,
            data,
            info,
            model: model_bytes,
            model_def: model.clone(),
            clients: Vec::new(),
            ever_connected: false,
            first_connect: None,
            counts: ServerCounts::default(),
            buffer: vec![0u8; MAX_DATAGRAM + 1],
        })
    }

    /// The bound command address (useful with port 0).
    pub fn command_addr(&self) -> io::Result<SocketAddr> {
        self.command.local_addr()
    }

    pub fn counts(&self) -> ServerCounts {
        self.counts
    }

    /// Whether anyone is listening: a live unicast client, or (multicast) a client that has
    /// connected or asked for the model definitions.
    pub fn has_listeners(&self) -> bool {
        match self.config.transport {
            Transport::Unicast => !self.clients.is_empty(),
            Transport::Multicast => {
                self.ever_connected || self.first_connect.is_some_and(|t| t.elapsed() >= JOIN_GRACE)
            }
        }
    }

    /// Answers every queued command; drops unicast clients that went silent.
    pub fn poll(&mut self) -> io::Result<()> {
        loop {
            let (n, from) = match self.command.recv_from(&mut self.buffer) {
                Ok(r) => r,
                Err(e) if nothing_arrived(&e) => break,
                Err(e) => return Err(e),
            };
            let Some(id) = message_id(&self.buffer[..n]) else { continue };
            match id {
                natnet::NAT_CONNECT => {
                    self.counts.connects += 1;
                    let requested = ConnectOptions::parse(&self.buffer[4..n]).and_then(|o| o.bitstream_version);
                    if requested.is_some_and(|v| v != self.config.version) {
                        tracing::warn!(?requested, serving = %self.config.version, "client asked for another bitstream; serving ours");
                    }
                    self.touch(from);
                    // Motive streams to the group whoever asked what: a connect is enough, after
                    // the moment a client needs to join the group (it asks for the model
                    // definitions once joined, which starts the stream at once).
                    self.first_connect.get_or_insert_with(Instant::now);
                    let _ = self.command.send_to(&self.info, from);
                    tracing::info!(%from, "NatNet client connected");
                }
                natnet::NAT_REQUEST => match bitstream_request(&self.buffer[4..n]) {
                    Some(Ok(version)) => {
                        // The SDK's client switches its decoder when it sends this: the server
                        // encodes everything in that version from now on (one bitstream for
                        // all clients, as Motive's).
                        let mut config = self.config.clone();
                        config.version = version;
                        match encode_replies(&config, &self.model_def) {
                            Ok((info, model)) => {
                                tracing::info!(%from, from_version = %self.config.version, to = %version, "bitstream switched");
                                (self.config, self.info, self.model) = (config, info, model);
                                let _ = self.command.send_to(&response(&0i32.to_le_bytes()), from);
                            }
                            Err(e) => {
                                let _ = self.command.send_to(&response(format!("{e}\0").as_bytes()), from);
                            }
                        }
                    }
                    Some(Err(reason)) => {
                        tracing::warn!(%from, %reason, "bitstream request refused");
                        let _ = self.command.send_to(&response(format!("{reason}\0").as_bytes()), from);
                    }
                    None => {
                        let _ = self.command.send_to(&[natnet::NAT_UNRECOGNIZED_REQUEST as u8, 0, 0, 0], from);
                    }
                },
                natnet::NAT_REQUEST_MODELDEF => {
                    self.counts.model_requests += 1;
                    // A client asks for the model after joining the multicast group: from now on
                    // nothing sent is lost to it.
                    self.ever_connected = true;
                    let _ = self.command.send_to(&self.model, from);
                }
                natnet::NAT_KEEPALIVE => {
                    self.counts.keepalives += 1;
                    self.touch(from);
                }
                natnet::NAT_DISCONNECT => {
                    self.clients.retain(|c| c.addr != from);
                    tracing::info!(%from, "NatNet client disconnected");
                }
                _ => {
                    let _ = self.command.send_to(&[natnet::NAT_UNRECOGNIZED_REQUEST as u8, 0, 0, 0], from);
                }
            }
        }
        if self.config.transport == Transport::Multicast {
            // Multicast needs no keep-alives: the group is served whoever listens.
            return Ok(());
        }
        let timeout = self.config.client_timeout;
        let before = self.clients.len();
        self.clients.retain(|c| c.last_seen.elapsed() < timeout);
        self.counts.clients_dropped += (before - self.clients.len()) as u64;
        Ok(())
    }

    fn touch(&mut self, addr: SocketAddr) {
        match self.clients.iter_mut().find(|c| c.addr == addr) {
            Some(c) => c.last_seen = Instant::now(),
            None => self.clients.push(Client { addr, last_seen: Instant::now() }),
        }
    }

    /// The NatNet frame for a mocap frame: bodies by id in the server's up-axis, camera ticks from
    /// the capture time, transmit ticks from `transmit_ns` (both host realtime ns).
    pub fn frame_for(&self, mocap: &MocapFrame, frame_number: i32, transmit_ns: u64) -> FrameOfData {
        let ticks = |ns: u64| (ns as u128 * self.config.ticks_per_s as u128 / 1_000_000_000) as u64;
        let rigid_bodies = mocap
            .bodies()
            .iter()
            .map(|b| {
                let (p, q) = self.config.up_axis.from_z_up(b.pose.translation, b.pose.rotation_xyzw);
                natnet::RigidBody {
                    id: b.id as i32,
                    position: p.map(|v| v as f32),
                    orientation: q.map(|v| v as f32),
                    mean_marker_error: b.mean_error_m,
                    params: u16::from(b.is_valid()),
                }
            })
            .collect();
        let empty = || RawSection { count: 0, payload: Vec::new() };
        let capture = mocap.trace.capture_ns.min(transmit_ns);
        FrameOfData {
            frame_number,
            marker_sets: Vec::new(),
            other_markers: Vec::new(),
            rigid_bodies,
            skeletons: empty(),
            assets: empty(),
            labeled_markers: Vec::new(),
            force_plates: empty(),
            devices: empty(),
            timing: FrameTiming {
                timecode: 0,
                timecode_subframe: 0,
                timestamp: capture as f64 * 1e-9,
                camera_mid_exposure: ticks(capture),
                camera_data_received: ticks(capture),
                transmit: ticks(transmit_ns),
                precision_timestamp_secs: 0,
                precision_timestamp_fractional_secs: 0,
            },
            params: 0,
        }
    }

    /// Sends one frame to the multicast group or to every unicast client.
    pub fn send(&mut self, frame: &FrameOfData) -> io::Result<()> {
        let datagram = frame.to_datagram(self.config.version).map_err(encode_error)?;
        match self.config.transport {
            Transport::Multicast => {
                self.data.send_to(&datagram, SocketAddrV4::new(self.config.multicast_group, self.config.data_port))?;
                self.counts.datagrams_sent += 1;
            }
            Transport::Unicast => {
                for client in &self.clients {
                    self.data.send_to(&datagram, client.addr)?;
                    self.counts.datagrams_sent += 1;
                }
            }
        }
        self.counts.frames_sent += 1;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn request(server: &mut SimServer, client: &UdpSocket, id: u16, payload: &[u8]) -> Vec<u8> {
        let mut datagram = id.to_le_bytes().to_vec();
        datagram.extend_from_slice(&(payload.len() as u16).to_le_bytes());
        datagram.extend_from_slice(payload);
        client.send_to(&datagram, server.command_addr().unwrap()).unwrap();
        let mut reply = vec![0u8; MAX_DATAGRAM];
        for _ in 0..200 {
            server.poll().unwrap();
            if let Ok(n) = client.recv(&mut reply) {
                reply.truncate(n);
                return reply;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        panic!("no reply to message {id}");
    }

    #[test]
    fn a_connect_starts_the_stream_and_a_bitstream_request_switches_the_encoding() {
        let config = SimServerConfig { command_port: 0, data_port: 0, ..SimServerConfig::default() };
        let model = rigid_body_model(&[("hand".into(), 1), ("object".into(), 2)]);
        let mut server = SimServer::bind(config, &model).unwrap();
        let client = UdpSocket::bind("127.0.0.1:0").unwrap();
        client.set_nonblocking(true).unwrap();
        assert!(!server.has_listeners());
        // Multicast: a connect alone makes a listener, a moment later (the SDK asks for models
        // only when told to; our client asks once it has joined, which starts the stream then).
        let info = request(&mut server, &client, natnet::NAT_CONNECT, &[]);
        assert_eq!(message_id(&info), Some(natnet::NAT_SERVERINFO));
        std::thread::sleep(JOIN_GRACE);
        assert!(server.has_listeners());
        // `Bitstream,3.1`: answered 0, and the model definitions now come in 3.1.
        let ok = request(&mut server, &client, natnet::NAT_REQUEST, b"Bitstream,3.1\0");
        assert_eq!(ok, response(&0i32.to_le_bytes()));
        let defs = request(&mut server, &client, natnet::NAT_REQUEST_MODELDEF, &[]);
        assert_eq!(defs, model.to_datagram(Version::new(3, 1, 0, 0)).unwrap());
        // A version the encoder has not: refused with the list, the encoding unchanged.
        let refused = request(&mut server, &client, natnet::NAT_REQUEST, b"Bitstream,9.9\0");
        assert_eq!(message_id(&refused), Some(natnet::NAT_RESPONSE));
        assert!(String::from_utf8_lossy(&refused).contains("supported: 3.0, 3.1, 4.0, 4.1"));
        assert_eq!(server.config.version, Version::new(3, 1, 0, 0));
        // Any other command is unrecognised, as before.
        let other = request(&mut server, &client, natnet::NAT_REQUEST, b"TimelinePlay\0");
        assert_eq!(other, [natnet::NAT_UNRECOGNIZED_REQUEST as u8, 0, 0, 0]);
    }
}
