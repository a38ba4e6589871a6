//! The connection to a Motive server: connect handshake, model definitions, then frames by
//! multicast or unicast (with keep-alives), decoded and counted.

use crate::wire::{decode_server_info, Incoming, StreamDecoder, WireCounts, WireError, MAX_DATAGRAM};
use natnet::command::{connect_request_with, request_modeldef, ConnectOptions};
use natnet::{ModelDef, ServerInfo, Version};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::io;
use std::net::{Ipv4Addr, SocketAddr, SocketAddrV4, UdpSocket};
use std::time::{Duration, Instant};

/// How frames reach the client.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Transport {
    /// Frames to a multicast group (Motive's default); many clients can listen.
    #[default]
    Multicast,
    /// Frames to the socket that connected; it must send keep-alives.
    Unicast,
}

/// Where and how to connect.
#[derive(Debug, Clone, PartialEq)]
pub struct ClientConfig {
    pub server: Ipv4Addr,
    pub command_port: u16,
    /// The local interface address facing Motive (0.0.0.0 = any; multicast joins on it).
    pub local_interface: Ipv4Addr,
    pub transport: Transport,
    /// Overrides the group / port the server advertises.
    pub multicast_group: Option<Ipv4Addr>,
    pub data_port: Option<u16>,
    /// Give up connecting after this long.
    pub connect_timeout: Duration,
    pub keepalive_every: Duration,
    /// Ask the server for this bitstream version (NatNet 3+, unicast); `None` = the server's own.
    pub bitstream: Option<Version>,
}

impl Default for ClientConfig {
    fn default() -> Self {
        Self {
            server: Ipv4Addr::LOCALHOST,
            command_port: crate::DEFAULT_COMMAND_PORT,
            local_interface: Ipv4Addr::UNSPECIFIED,
            transport: Transport::Multicast,
            multicast_group: None,
            data_port: None,
            connect_timeout: Duration::from_secs(10),
            keepalive_every: Duration::from_secs(1),
            bitstream: None,
        }
    }
}

/// Why connecting failed.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    #[error("cannot open a socket for NatNet: {0}")]
    Socket(#[from] io::Error),
    #[error(
        "no server info from Motive at {server} within {timeout:?}: is Motive running with streaming enabled, \
         is its local interface this address, and is UDP port {port} reachable?"
    )]
    NoServerInfo { server: Ipv4Addr, port: u16, timeout: Duration },
    #[error("no model definitions from Motive at {server} within {timeout:?}")]
    NoModelDef { server: Ipv4Addr, timeout: Duration },
    #[error(transparent)]
    Version(#[from] crate::wire::VersionError),
    #[error("{0}")]
    Unsupported(String),
}

/// A connected client.
#[derive(Debug)]
pub struct NatNetClient {
    command: UdpSocket,
    data: Option<UdpSocket>,
    server: SocketAddr,
    transport: Transport,
    info: ServerInfo,
    model: ModelDef,
    decoder: StreamDecoder,
    /// Frames that arrived while the model definitions were awaited, with receive times.
    pending: VecDeque<(Box<natnet::FrameOfData>, u64)>,
    keepalive_every: Duration,
    last_keepalive: Instant,
    buffer: Vec<u8>,
}

/// A receive that ended without a datagram: timeout, an ICMP refusal of an earlier send (no
/// server yet), or a signal (the node's shutdown) interrupting the wait.
pub(crate) fn nothing_arrived(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::WouldBlock
            | io::ErrorKind::TimedOut
            | io::ErrorKind::ConnectionRefused
            | io::ErrorKind::Interrupted
    )
}

/// Host time now (the realtime clock the bus stamps use).
pub fn host_now_ns() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos() as u64).unwrap_or(0)
}

fn multicast_socket(interface: Ipv4Addr, group: Ipv4Addr, port: u16) -> io::Result<UdpSocket> {
    use socket2::{Domain, Protocol, Socket, Type};
    let socket = Socket::new(Domain::IPV4, Type::DGRAM, Some(Protocol::UDP))?;
    // Several clients on one host may listen to the same stream, as with Motive's own tools.
    socket.set_reuse_address(true)?;
    socket.set_reuse_port(true)?;
    socket.set_recv_buffer_size(4 << 20)?;
    socket.bind(&SocketAddrV4::new(Ipv4Addr::UNSPECIFIED, port).into())?;
    socket.join_multicast_v4(&group, &interface)?;
    Ok(socket.into())
}

/// The client's command socket, on the configured interface with a large receive buffer.
fn command_socket(config: &ClientConfig) -> Result<UdpSocket, ClientError> {
    use socket2::{Domain, Protocol, Socket, Type};
    let socket = Socket::new(Domain::IPV4, Type::DGRAM, Some(Protocol::UDP))?;
    socket.set_recv_buffer_size(4 << 20)?;
    socket.bind(&SocketAddrV4::new(config.local_interface, 0).into())?;
    Ok(UdpSocket::from(socket))
}

/// Sends the connect request until the server's info answers it, or the timeout passes.
fn await_server_info(
    command: &UdpSocket,
    server: SocketAddr,
    options: ConnectOptions,
    config: &ClientConfig,
    buffer: &mut [u8],
) -> Result<ServerInfo, ClientError> {
    let connect = connect_request_with(options).map_err(|e| ClientError::Unsupported(e.to_string()))?;
    let started = Instant::now();
    loop {
        if started.elapsed() >= config.connect_timeout {
            return Err(ClientError::NoServerInfo {
                server: config.server,
                port: config.command_port,
                timeout: config.connect_timeout,
            });
        }
        // A refused send (nothing listening yet) is retried like a lost reply.
        let _ = command.send_to(connect.as_bytes(), server);
        command.set_read_timeout(Some(Duration::from_millis(250)))?;
        match command.recv_from(buffer) {
            Ok((n, from))
                if from == server && crate::wire::message_id(&buffer[..n]) == Some(natnet::NAT_SERVERINFO) =>
            {
                match decode_server_info(&buffer[..n]) {
                    Ok(info) => return Ok(info),
                    Err(e) => tracing::warn!("unreadable server info from {from}: {e}"),
                }
            }
            Ok(_) => {}
            Err(e) if nothing_arrived(&e) => {}
            Err(e) => return Err(e.into()),
        }
    }
}

/// The multicast data socket: the configured group and port, or the server's.
fn data_socket(config: &ClientConfig, info: &ServerInfo) -> Result<UdpSocket, ClientError> {
    let group = config.multicast_group.unwrap_or(Ipv4Addr::from(info.connection.multicast_group));
    let group = if group.is_multicast() { group } else { crate::DEFAULT_MULTICAST_GROUP };
    let port = config.data_port.unwrap_or(match info.connection.data_port {
        0 => crate::DEFAULT_DATA_PORT,
        p => p,
    });
    Ok(multicast_socket(config.local_interface, group, port)?)
}

/// The wait for the model definitions, asked for every 500 ms until the timeout.
struct ModelWait<'a> {
    command: &'a UdpSocket,
    data: Option<&'a UdpSocket>,
    server: SocketAddr,
    config: &'a ClientConfig,
}

impl ModelWait<'_> {
    /// The model definitions; frames that arrive meanwhile (on either socket) go to `pending`.
    fn model(
        &self,
        decoder: &mut StreamDecoder,
        buffer: &mut [u8],
        pending: &mut VecDeque<(Box<natnet::FrameOfData>, u64)>,
    ) -> Result<ModelDef, ClientError> {
        let request = request_modeldef().map_err(|e| ClientError::Unsupported(e.to_string()))?;
        let started = Instant::now();
        let mut last_request: Option<Instant> = None;
        let model = loop {
            if started.elapsed() >= self.config.connect_timeout {
                return Err(ClientError::NoModelDef {
                    server: self.config.server,
                    timeout: self.config.connect_timeout,
                });
            }
            if last_request.is_none_or(|t| t.elapsed() > Duration::from_millis(500)) {
                let _ = self.command.send_to(request.as_bytes(), self.server);
                last_request = Some(Instant::now());
            }
            self.keep_multicast_frames(decoder, buffer, pending)?;
            self.command.set_read_timeout(Some(Duration::from_millis(20)))?;
            let n = match self.command.recv_from(buffer) {
                Ok((n, _)) => n,
                Err(e) if nothing_arrived(&e) => continue,
                Err(e) => return Err(e.into()),
            };
            let received = host_now_ns();
            match decoder.decode(&buffer[..n]) {
                Ok(Incoming::ModelDef(model)) => break model,
                Ok(Incoming::Frame(f)) => pending.push_back((f, received)),
                Ok(_) => {}
                Err(e) => tracing::debug!("skipped a datagram while connecting: {e}"),
            }
        };
        if let Some(d) = self.data {
            d.set_nonblocking(false)?;
        }
        Ok(model)
    }

    /// Multicast frames queue on the data socket during the wait: kept for after it.
    fn keep_multicast_frames(
        &self,
        decoder: &mut StreamDecoder,
        buffer: &mut [u8],
        pending: &mut VecDeque<(Box<natnet::FrameOfData>, u64)>,
    ) -> Result<(), ClientError> {
        let Some(d) = self.data else { return Ok(()) };
        d.set_nonblocking(true)?;
        while let Ok((n, _)) = d.recv_from(buffer) {
            if let Ok(Incoming::Frame(f)) = decoder.decode(&buffer[..n]) {
                pending.push_back((f, host_now_ns()));
            }
        }
        Ok(())
    }
}

impl NatNetClient {
    /// Connects: server info, then model definitions (frames arriving meanwhile are kept).
    pub fn connect(config: &ClientConfig) -> Result<Self, ClientError> {
        let command = command_socket(config)?;
        let server = SocketAddr::V4(SocketAddrV4::new(config.server, config.command_port));
        let options = ConnectOptions { subscribed_data_only: false, bitstream_version: config.bitstream };
        let mut buffer = vec![0u8; MAX_DATAGRAM + 1];
        let info = await_server_info(&command, server, options, config, &mut buffer)?;
        let version = options.stream_version(&info);
        let mut decoder = StreamDecoder::new(version)?;
        tracing::info!(
            app = %info.application_name,
            app_version = %info.server_version,
            bitstream = %version,
            clock_hz = info.high_res_clock_frequency,
            multicast = info.connection.multicast,
            "connected to NatNet server"
        );
        let data = match config.transport {
            Transport::Multicast => Some(data_socket(config, &info)?),
            Transport::Unicast => None,
        };
        let mut pending = VecDeque::new();
        let wait = ModelWait { command: &command, data: data.as_ref(), server, config };
        let model = wait.model(&mut decoder, &mut buffer, &mut pending)?;
        tracing::info!(
            rigid_bodies = ?model.rigid_bodies().map(|(n, id)| format!("{n}#{id}")).collect::<Vec<_>>(),
            "model definitions received"
        );
        Ok(Self {
            command,
            data,
            server,
            transport: config.transport,
            info,
            model,
            decoder,
            pending,
            keepalive_every: config.keepalive_every,
            last_keepalive: Instant::now(),
            buffer,
        })
    }

    pub fn server_info(&self) -> &ServerInfo {
        &self.info
    }

    pub fn model(&self) -> &ModelDef {
        &self.model
    }

    pub fn counts(&self) -> WireCounts {
        self.decoder.counts()
    }

    /// Asks for the model definitions again (after Motive changed its assets); the reply comes
    /// through [`Self::recv`].
    pub fn request_model(&self) -> io::Result<()> {
        let request = request_modeldef().map_err(|e| io::Error::other(e.to_string()))?;
        self.command.send_to(request.as_bytes(), self.server).map(|_| ())
    }

    /// The next decoded message with its host receive time, waiting at most `timeout`.
    /// Malformed datagrams are counted and skipped, never returned.
    pub fn recv(&mut self, timeout: Duration) -> io::Result<Option<(Incoming, u64)>> {
        if let Some((frame, received)) = self.pending.pop_front() {
            return Ok(Some((Incoming::Frame(frame), received)));
        }
        if self.transport == Transport::Unicast && self.last_keepalive.elapsed() >= self.keepalive_every {
            let _ = self.command.send_to(&[natnet::NAT_KEEPALIVE as u8, 0, 0, 0], self.server);
            self.last_keepalive = Instant::now();
        }
        let socket = self.data.as_ref().unwrap_or(&self.command);
        socket.set_read_timeout(Some(timeout.max(Duration::from_micros(100))))?;
        let n = match socket.recv_from(&mut self.buffer) {
            Ok((n, _)) => n,
            Err(e) if nothing_arrived(&e) => return Ok(None),
            Err(e) => return Err(e),
        };
        let received = host_now_ns();
        match self.decoder.decode(&self.buffer[..n]) {
            Ok(Incoming::ModelDef(model)) => {
                self.model = model.clone();
                Ok(Some((Incoming::ModelDef(model), received)))
            }
            Ok(message) => Ok(Some((message, received))),
            Err(e) => {
                log_rejected(&e, self.decoder.counts());
                Ok(None)
            }
        }
    }

    /// Tells the server this client is leaving (unicast servers stop sending at once).
    pub fn disconnect(&self) {
        let _ = self.command.send_to(&[natnet::NAT_DISCONNECT as u8, 0, 0, 0], self.server);
    }
}

/// The first rejected datagrams are worth a warning; after that, every thousandth.
fn log_rejected(error: &WireError, counts: WireCounts) {
    let rejected = counts.rejected();
    if rejected <= 5 || rejected.is_multiple_of(1000) {
        tracing::warn!(rejected, "skipped a NatNet datagram: {error}");
    }
}
