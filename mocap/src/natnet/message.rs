//! The NatNet packet: header, message ids, the [`Message`] enum a decoded packet becomes, and
//! the small command-channel messages (CONNECT, SERVERINFO, ECHO, strings, empty requests).
//!
//! FRAMEOFDATA and MODELDEF live in their own modules; this one dispatches to them.

use std::net::Ipv4Addr;

use super::error::{DecodeError, EncodeError};
use super::frame::FrameOfData;
use super::modeldef::ModelDef;
use super::version::Version;
use super::wire::{Name, Reader, Writer};

/// Width of the name fields in CONNECT and SERVERINFO (`char szName[256]`).
pub const MAX_NAME_LEN: usize = 256;

/// NatNet message ids (the first u16 of every packet).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u16)]
pub enum MessageId {
    Connect = 0,
    ServerInfo = 1,
    Request = 2,
    Response = 3,
    RequestModelDef = 4,
    ModelDef = 5,
    RequestFrameOfData = 6,
    FrameOfData = 7,
    MessageString = 8,
    Disconnect = 9,
    KeepAlive = 10,
    DisconnectByTimeout = 11,
    EchoRequest = 12,
    EchoResponse = 13,
    Discovery = 14,
    UnrecognizedRequest = 100,
}

impl MessageId {
    pub const fn from_u16(id: u16) -> Option<Self> {
        use MessageId::*;
        Some(match id {
            0 => Connect,
            1 => ServerInfo,
            2 => Request,
            3 => Response,
            4 => RequestModelDef,
            5 => ModelDef,
            6 => RequestFrameOfData,
            7 => FrameOfData,
            8 => MessageString,
            9 => Disconnect,
            10 => KeepAlive,
            11 => DisconnectByTimeout,
            12 => EchoRequest,
            13 => EchoResponse,
            14 => Discovery,
            100 => UnrecognizedRequest,
            _ => return None,
        })
    }

    /// The SDK's name for the message (`NAT_…` without the prefix), used in errors.
    pub const fn name(self) -> &'static str {
        use MessageId::*;
        match self {
            Connect => "CONNECT",
            ServerInfo => "SERVERINFO",
            Request => "REQUEST",
            Response => "RESPONSE",
            RequestModelDef => "REQUEST_MODELDEF",
            ModelDef => "MODELDEF",
            RequestFrameOfData => "REQUEST_FRAMEOFDATA",
            FrameOfData => "FRAMEOFDATA",
            MessageString => "MESSAGESTRING",
            Disconnect => "DISCONNECT",
            KeepAlive => "KEEPALIVE",
            DisconnectByTimeout => "DISCONNECTBYTIMEOUT",
            EchoRequest => "ECHOREQUEST",
            EchoResponse => "ECHORESPONSE",
            Discovery => "DISCOVERY",
            UnrecognizedRequest => "UNRECOGNIZED_REQUEST",
        }
    }
}

fn id_name(id: u16) -> &'static str {
    MessageId::from_u16(id).map_or("unknown message", MessageId::name)
}

/// The 4-byte packet header.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Header {
    /// Raw message id (see [`MessageId::from_u16`]).
    pub id: u16,
    /// Payload length in bytes, not counting the header.
    pub payload_len: u16,
}

impl Header {
    pub const LEN: usize = 4;

    /// Reads the header and checks that the packet carries exactly the declared payload.
    /// Returns the header and the payload.
    pub fn split(packet: &[u8]) -> Result<(Header, &[u8]), DecodeError> {
        let (head, payload) = match packet.split_first_chunk::<4>() {
            Some(split) => split,
            None => return Err(DecodeError::ShortHeader { len: packet.len() }),
        };
        let header = Header {
            id: u16::from_le_bytes([head[0], head[1]]),
            payload_len: u16::from_le_bytes([head[2], head[3]]),
        };
        if payload.len() != usize::from(header.payload_len) {
            return Err(DecodeError::PayloadLength {
                message: id_name(header.id),
                declared: usize::from(header.payload_len),
                actual: payload.len(),
            });
        }
        Ok((header, payload))
    }

    /// [`Header::split`] for a packet that must be message `id` (named `name` in errors):
    /// returns its payload.
    pub fn payload_of<'p>(
        packet: &'p [u8],
        id: MessageId,
        name: &'static str,
    ) -> Result<&'p [u8], DecodeError> {
        let (header, payload) = Self::split(packet)?;
        if header.id != id as u16 {
            return Err(DecodeError::WrongMessage {
                expected: name,
                expected_id: id as u16,
                found: header.id,
            });
        }
        Ok(payload)
    }
}

/// One decoded NatNet packet, borrowing from the packet buffer.
// FRAMEOFDATA makes this enum a few hundred bytes; boxing it would allocate for every frame,
// which is what the borrowed design avoids. A `Message` lives on the stack for one packet.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq)]
pub enum Message<'a> {
    Connect(Connect<'a>),
    ServerInfo(ServerInfo<'a>),
    /// A command string for the server (e.g. `"Bitstream,3.1"`, `"TimelinePlay"`).
    Request(Name<'a>),
    /// A command's answer: a 4-byte result code or a string, depending on the command.
    Response(&'a [u8]),
    RequestModelDef,
    ModelDef(ModelDef<'a>),
    RequestFrameOfData,
    FrameOfData(FrameOfData<'a>),
    MessageString(Name<'a>),
    Disconnect,
    KeepAlive,
    DisconnectByTimeout,
    EchoRequest(EchoRequest),
    EchoResponse(EchoResponse),
    /// A client's broadcast looking for servers; same payload as CONNECT.
    Discovery(Connect<'a>),
    UnrecognizedRequest,
    /// A message id this codec does not know; passed through, not an error.
    Unknown {
        id: u16,
        payload: &'a [u8],
    },
}

/// Decodes one UDP datagram. `version` is the bitstream version in force (from SERVERINFO
/// or negotiation); it matters for MODELDEF and FRAMEOFDATA only.
pub fn decode(packet: &[u8], version: Version) -> Result<Message<'_>, DecodeError> {
    let (header, payload) = Header::split(packet)?;
    let Some(id) = MessageId::from_u16(header.id) else {
        return Ok(Message::Unknown {
            id: header.id,
            payload,
        });
    };
    let mut r = Reader::new(payload, Header::LEN, id.name());
    Ok(match id {
        MessageId::Connect => Message::Connect(Connect::read(&mut r)?),
        MessageId::Discovery => Message::Discovery(Connect::read(&mut r)?),
        MessageId::ServerInfo => Message::ServerInfo(ServerInfo::read(&mut r)?),
        MessageId::Request => Message::Request(read_string(&mut r)?),
        MessageId::MessageString => Message::MessageString(read_string(&mut r)?),
        MessageId::Response => Message::Response(payload),
        MessageId::ModelDef => Message::ModelDef(ModelDef::read(r, version)?),
        MessageId::FrameOfData => Message::FrameOfData(FrameOfData::read(r, version)?),
        MessageId::EchoRequest => Message::EchoRequest(EchoRequest::read(&mut r)?),
        MessageId::EchoResponse => Message::EchoResponse(EchoResponse::read(&mut r)?),
        // Requests without arguments: whatever a client puts in the payload is ignored, as
        // Motive does, so odd clients still get an answer.
        MessageId::RequestModelDef => Message::RequestModelDef,
        MessageId::RequestFrameOfData => Message::RequestFrameOfData,
        MessageId::Disconnect => Message::Disconnect,
        MessageId::KeepAlive => Message::KeepAlive,
        MessageId::DisconnectByTimeout => Message::DisconnectByTimeout,
        MessageId::UnrecognizedRequest => Message::UnrecognizedRequest,
    })
}

/// Reads a NUL-terminated string payload, which must end at its NUL.
fn read_string<'a>(r: &mut Reader<'a>) -> Result<Name<'a>, DecodeError> {
    let declared = r.remaining();
    let s = r.cstr("string")?;
    r.finish(declared)?;
    Ok(s)
}

/// Writes a packet without payload (KEEPALIVE, REQUEST_MODELDEF, DISCONNECT, …).
pub fn encode_empty(id: MessageId, out: &mut Vec<u8>) {
    out.extend_from_slice(&(id as u16).to_le_bytes());
    out.extend_from_slice(&[0, 0]);
}

/// Writes a NUL-terminated string message (REQUEST, MESSAGESTRING, or a string RESPONSE).
pub fn encode_string(id: MessageId, text: &str, out: &mut Vec<u8>) -> Result<(), EncodeError> {
    let mut w = Writer::begin(out, id as u16, id.name());
    if let Err(e) = w.cstr(text.as_bytes(), "string") {
        w.abandon();
        return Err(e);
    }
    w.finish()
}

/// CONNECT (and DISCOVERY): the client introduces itself.
///
/// NatNetLib 3.x sends `name[256]` + app version + NatNet version (264 bytes); 4.x appends
/// connection options (subscribed-data-only flag, requested bitstream version, 4 spare bytes);
/// the 2.x PacketClient sent nothing at all. All of these decode.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Connect<'a> {
    pub name: Name<'a>,
    pub app_version: Option<Version>,
    pub natnet_version: Option<Version>,
    pub subscribed_data_only: bool,
    /// Bitstream version the client asks for (4.x clients, unicast only); `None` if absent
    /// or all zero.
    pub bitstream: Option<Version>,
}

impl<'a> Connect<'a> {
    fn read(r: &mut Reader<'a>) -> Result<Self, DecodeError> {
        let mut c = Connect::default();
        if r.is_empty() {
            return Ok(c);
        }
        c.name = if r.remaining() >= MAX_NAME_LEN {
            r.fixed_cstr(MAX_NAME_LEN, "client name")?
        } else {
            r.cstr("client name")?
        };
        if r.remaining() >= 8 {
            c.app_version = Some(Version::from_bytes(r.array("app version")?));
            c.natnet_version = Some(Version::from_bytes(r.array("NatNet version")?));
        }
        if r.remaining() >= 5 {
            c.subscribed_data_only = r.u8("subscribed-data-only flag")? != 0;
            let v = Version::from_bytes(r.array("bitstream version")?);
            c.bitstream = (v != Version::default()).then_some(v);
        }
        // The 4 spare bytes of 4.x clients, and anything newer, carry nothing we use.
        Ok(c)
    }

    /// Writes CONNECT (or, with `MessageId::Discovery`, DISCOVERY).
    pub fn encode(&self, id: MessageId, out: &mut Vec<u8>) -> Result<(), EncodeError> {
        let mut w = Writer::begin(out, id as u16, id.name());
        if let Err(e) = w.fixed_cstr(self.name.as_bytes(), MAX_NAME_LEN, "client name") {
            w.abandon();
            return Err(e);
        }
        w.bytes(&self.app_version.unwrap_or_default().to_bytes());
        w.bytes(&self.natnet_version.unwrap_or_default().to_bytes());
        if self.subscribed_data_only || self.bitstream.is_some() {
            w.u8(u8::from(self.subscribed_data_only));
            w.bytes(&self.bitstream.unwrap_or_default().to_bytes());
            w.bytes(&[0; 4]);
        }
        w.finish()
    }
}

/// SERVERINFO: the server's answer to CONNECT.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ServerInfo<'a> {
    /// Application name, e.g. "Motive".
    pub name: Name<'a>,
    pub app_version: Version,
    /// The NatNet version frames will use (unless a bitstream is negotiated).
    pub natnet_version: Version,
    /// Present from NatNet 3.0.
    pub details: Option<ServerDetails>,
}

/// The NatNet 3.0+ part of SERVERINFO.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ServerDetails {
    /// Ticks per second of the server clock that frame and echo ticks count in.
    pub clock_frequency: u64,
    pub data_port: u16,
    pub multicast: bool,
    pub multicast_group: Ipv4Addr,
}

impl<'a> ServerInfo<'a> {
    fn read(r: &mut Reader<'a>) -> Result<Self, DecodeError> {
        let name = r.fixed_cstr(MAX_NAME_LEN, "server name")?;
        let app_version = Version::from_bytes(r.array("app version")?);
        let natnet_version = Version::from_bytes(r.array("NatNet version")?);
        let details = if natnet_version.has_server_details() {
            Some(ServerDetails {
                clock_frequency: r.u64("clock frequency")?,
                data_port: r.u16("data port")?,
                multicast: r.u8("multicast flag")? != 0,
                multicast_group: Ipv4Addr::from(r.array::<4>("multicast group")?),
            })
        } else {
            None
        };
        // Bytes after the known fields are ignored so a newer Motive still connects.
        Ok(ServerInfo {
            name,
            app_version,
            natnet_version,
            details,
        })
    }

    /// Writes SERVERINFO; `details` is written (and required) when `natnet_version` ≥ 3.0.
    pub fn encode(&self, out: &mut Vec<u8>) -> Result<(), EncodeError> {
        let id = MessageId::ServerInfo;
        let mut w = Writer::begin(out, id as u16, id.name());
        if let Err(e) = w.fixed_cstr(self.name.as_bytes(), MAX_NAME_LEN, "server name") {
            w.abandon();
            return Err(e);
        }
        w.bytes(&self.app_version.to_bytes());
        w.bytes(&self.natnet_version.to_bytes());
        if self.natnet_version.has_server_details() {
            let Some(d) = self.details else {
                w.abandon();
                return Err(EncodeError::Missing {
                    message: id.name(),
                    field: "server details (clock frequency, data port, multicast)",
                    version: self.natnet_version,
                });
            };
            w.u64(d.clock_frequency);
            w.u16(d.data_port);
            w.u8(u8::from(d.multicast));
            w.bytes(&d.multicast_group.octets());
        }
        w.finish()
    }
}

/// ECHOREQUEST: 8 bytes the server sends back, conventionally the client's send time.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EchoRequest {
    pub client_time: u64,
}

/// ECHORESPONSE: the request's 8 bytes plus the server clock in ticks when it answered.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EchoResponse {
    pub client_time: u64,
    /// Server clock ticks; divide by [`ServerDetails::clock_frequency`] for seconds.
    pub server_ticks: u64,
}

impl EchoRequest {
    fn read(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        let declared = r.remaining();
        let client_time = r.u64("echoed bytes")?;
        r.finish(declared)?;
        Ok(EchoRequest { client_time })
    }

    pub fn encode(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&(MessageId::EchoRequest as u16).to_le_bytes());
        out.extend_from_slice(&8u16.to_le_bytes());
        out.extend_from_slice(&self.client_time.to_le_bytes());
    }
}

impl EchoResponse {
    fn read(r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        let declared = r.remaining();
        let client_time = r.u64("echoed bytes")?;
        let server_ticks = r.u64("server ticks")?;
        r.finish(declared)?;
        Ok(EchoResponse {
            client_time,
            server_ticks,
        })
    }

    pub fn encode(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&(MessageId::EchoResponse as u16).to_le_bytes());
        out.extend_from_slice(&16u16.to_le_bytes());
        out.extend_from_slice(&self.client_time.to_le_bytes());
        out.extend_from_slice(&self.server_ticks.to_le_bytes());
    }
}
