//! NatNet datagrams in, decoded messages out.
//!
//! Every datagram is either decoded whole or rejected with a reason and counted; a frame is never
//! passed on half-read. Frames are parsed strictly (a wrong terminator or unexplained trailing
//! bytes reject the frame); model definitions compatibly (Motive 4.2+ extends them).

use natnet::{Decoder, FrameOfData, Message, ModelDef, ParsePolicy, ServerInfo, Version};

/// The largest datagram NatNet can describe: a 4-byte header and a `u16` payload length.
pub const MAX_DATAGRAM: usize = 4 + u16::MAX as usize;

/// A decoded datagram.
#[derive(Debug, Clone, PartialEq)]
pub enum Incoming {
    ServerInfo(ServerInfo),
    ModelDef(ModelDef),
    Frame(Box<FrameOfData>),
    /// A message this client does not act on (echo replies, message strings, ...).
    Other {
        id: u16,
    },
}

/// Why a datagram was skipped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WireError {
    #[error("datagram of {len} bytes is larger than NatNet allows ({MAX_DATAGRAM})")]
    Oversized { len: usize },
    #[error("truncated message {id}: {detail}")]
    Truncated { id: u16, detail: String },
    #[error("malformed message {id}: {detail}")]
    Malformed { id: u16, detail: String },
}

/// How many datagrams of each kind a decoder saw.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WireCounts {
    pub datagrams: u64,
    pub frames: u64,
    pub model_defs: u64,
    pub server_infos: u64,
    pub other: u64,
    pub truncated: u64,
    pub oversized: u64,
    pub malformed: u64,
}

impl WireCounts {
    /// Datagrams skipped for any reason.
    pub fn rejected(&self) -> u64 {
        self.truncated + self.oversized + self.malformed
    }
}

/// A NatNet version this client cannot use, or text that is not one.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum VersionError {
    #[error(
        "NatNet bitstream {major}.{minor} is not supported (3.0 to 4.x are); set Motive's streaming \
         bitstream version, or request one with `bitstream = \"4.1\"`"
    )]
    Unsupported { major: u8, minor: u8 },
    #[error("`{0}` is not a NatNet version; write it as 4.1 or 3.1.0.0")]
    NotAVersion(String),
    #[error("the natnet crate has no decoder for this bitstream: {0}")]
    NoDecoder(String),
}

/// The bitstream layout used to read a server's version: 3.0-4.1 as they are, 4.2 and later
/// 4.x as 4.1 (the SDK reads them alike; only model definitions grew).
pub fn layout_for(reported: Version) -> Result<Version, VersionError> {
    match (reported.major, reported.minor) {
        (3, 0 | 1) | (4, 0 | 1) => Ok(reported),
        (4, _) => Ok(Version::new(4, 1, 0, 0)),
        (major, minor) => Err(VersionError::Unsupported { major, minor }),
    }
}

/// Parses `"4.1"` or `"3.1.0.0"`.
pub fn parse_version(text: &str) -> Result<Version, VersionError> {
    let parts: Vec<&str> = text.trim().split('.').collect();
    if parts.len() < 2 || parts.len() > 4 {
        return Err(VersionError::NotAVersion(text.to_string()));
    }
    let mut bytes = [0u8; 4];
    for (slot, part) in bytes.iter_mut().zip(&parts) {
        *slot = part.parse().map_err(|_| VersionError::NotAVersion(text.to_string()))?;
    }
    Ok(Version::from_bytes(bytes))
}

fn classify(id: u16, error: natnet::Error) -> WireError {
    let detail = error.to_string();
    match error {
        natnet::Error::UnexpectedEof { .. } | natnet::Error::UnterminatedString { .. } => {
            WireError::Truncated { id, detail }
        }
        _ => WireError::Malformed { id, detail },
    }
}

/// Decodes a stream whose bitstream version is known (from the server info).
#[derive(Debug, Clone)]
pub struct StreamDecoder {
    frames: Decoder,
    model_defs: Decoder,
    reported: Version,
    counts: WireCounts,
}

impl StreamDecoder {
    /// A decoder for a server reporting bitstream `reported`.
    pub fn new(reported: Version) -> Result<Self, VersionError> {
        let layout = layout_for(reported)?;
        let decoder = Decoder::new(layout).map_err(|e| VersionError::NoDecoder(e.to_string()))?;
        Ok(Self {
            frames: decoder.with_policy(ParsePolicy::Strict),
            model_defs: decoder.with_policy(ParsePolicy::Compatible),
            reported,
            counts: WireCounts::default(),
        })
    }

    /// The version the server reported.
    pub fn version(&self) -> Version {
        self.reported
    }

    pub fn counts(&self) -> WireCounts {
        self.counts
    }

    /// Decodes one datagram, counting it.
    pub fn decode(&mut self, datagram: &[u8]) -> Result<Incoming, WireError> {
        self.counts.datagrams += 1;
        let result = decode_with(datagram, &self.frames, &self.model_defs);
        match &result {
            Ok(Incoming::Frame(_)) => self.counts.frames += 1,
            Ok(Incoming::ModelDef(_)) => self.counts.model_defs += 1,
            Ok(Incoming::ServerInfo(_)) => self.counts.server_infos += 1,
            Ok(Incoming::Other { .. }) => self.counts.other += 1,
            Err(WireError::Oversized { .. }) => self.counts.oversized += 1,
            Err(WireError::Truncated { .. }) => self.counts.truncated += 1,
            Err(WireError::Malformed { .. }) => self.counts.malformed += 1,
        }
        result
    }
}

/// The message id of a datagram, if it has a header.
pub fn message_id(datagram: &[u8]) -> Option<u16> {
    datagram.get(..2).map(|b| u16::from_le_bytes([b[0], b[1]]))
}

/// Decodes a server-info reply (needs no version).
pub fn decode_server_info(datagram: &[u8]) -> Result<ServerInfo, WireError> {
    if datagram.len() > MAX_DATAGRAM {
        return Err(WireError::Oversized { len: datagram.len() });
    }
    let id = message_id(datagram).unwrap_or(u16::MAX);
    ServerInfo::parse_with_policy(datagram, ParsePolicy::Compatible).map_err(|e| classify(id, e))
}

fn decode_with(datagram: &[u8], frames: &Decoder, model_defs: &Decoder) -> Result<Incoming, WireError> {
    if datagram.len() > MAX_DATAGRAM {
        return Err(WireError::Oversized { len: datagram.len() });
    }
    let Some(id) = message_id(datagram) else {
        return Err(WireError::Truncated { id: u16::MAX, detail: format!("{} bytes, no header", datagram.len()) });
    };
    let decoder = if id == natnet::NAT_MODELDEF { model_defs } else { frames };
    let decoded = decoder.parse(datagram).map_err(|e| classify(id, e))?;
    Ok(match decoded.into_message() {
        Message::ServerInfo(info) => Incoming::ServerInfo(info),
        Message::ModelDef(model) => Incoming::ModelDef(model),
        Message::FrameOfData(frame) => Incoming::Frame(frame),
        _ => Incoming::Other { id },
    })
}
