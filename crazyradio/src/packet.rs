//! The CRTP packet: one header byte (port, link bits, channel) and up to 30 payload bytes.
//!
//! [`Packet`] sits between typed commands and the bytes the radio carries, as a frame type
//! does: typed messages encode to a `Packet`, links move `Packet`s, and decoders start from one.

use thiserror::Error;

/// The most payload a CRTP packet carries (32-byte radio payload less header, less one spare).
pub const MAX_PAYLOAD: usize = 30;

/// A CRTP port (bits 7..4 of the header).
pub type Port = u8;

/// The CRTP ports a ground station talks to, with the names Bitcraze's firmware and cflib use.
///
/// [`Packet`] keeps the raw port number (any of 0..=15 is a valid header); this enum names
/// the ones with a meaning, so that encoders and dispatch read like the firmware's `crtp.h`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum CrtpPort {
    Console = 0,
    Param = 2,
    /// The legacy roll/pitch/yaw-rate/thrust commander.
    Commander = 3,
    Mem = 4,
    Log = 5,
    Localization = 6,
    GenericSetpoint = 7,
    HighLevelCommander = 8,
    /// The supervisor (CRTP protocol version 12 and later).
    Supervisor = 9,
    Platform = 13,
    Link = 15,
}

impl CrtpPort {
    /// The port number as it appears in the header.
    pub const fn number(self) -> Port {
        self as u8
    }

    /// The named port for `port`, if it has one.
    pub const fn from_number(port: Port) -> Option<Self> {
        Some(match port {
            0 => Self::Console,
            2 => Self::Param,
            3 => Self::Commander,
            4 => Self::Mem,
            5 => Self::Log,
            6 => Self::Localization,
            7 => Self::GenericSetpoint,
            8 => Self::HighLevelCommander,
            9 => Self::Supervisor,
            13 => Self::Platform,
            15 => Self::Link,
            _ => return None,
        })
    }
}

impl From<CrtpPort> for Port {
    fn from(port: CrtpPort) -> Self {
        port.number()
    }
}

/// Why bytes are not a CRTP packet.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum PacketError {
    #[error("empty CRTP packet: no header byte")]
    Empty,
    #[error("CRTP payload of {0} bytes exceeds the {MAX_PAYLOAD}-byte limit")]
    TooLong(usize),
    #[error("CRTP port {0} out of range 0..=15")]
    BadPort(u8),
    #[error("CRTP channel {0} out of range 0..=3")]
    BadChannel(u8),
}

/// A CRTP packet. The link bits (header bits 3..2) belong to safelink and are set by the link
/// that sends the packet; a decoded packet keeps the ones it arrived with.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Packet {
    port: Port,
    channel: u8,
    link_bits: u8,
    len: u8,
    data: [u8; MAX_PAYLOAD],
}

impl Packet {
    /// A packet to `port`/`channel` with `payload`; link bits 0b11 as cflib sends them when
    /// safelink is off.
    pub fn new(port: Port, channel: u8, payload: &[u8]) -> Result<Self, PacketError> {
        if port > 15 {
            return Err(PacketError::BadPort(port));
        }
        if channel > 3 {
            return Err(PacketError::BadChannel(channel));
        }
        if payload.len() > MAX_PAYLOAD {
            return Err(PacketError::TooLong(payload.len()));
        }
        let mut data = [0; MAX_PAYLOAD];
        data[..payload.len()].copy_from_slice(payload);
        Ok(Self {
            port,
            channel,
            link_bits: 0b11,
            len: payload.len() as u8,
            data,
        })
    }

    /// The null packet `FF` a host sends to poll for downlink data.
    pub fn null() -> Self {
        Self {
            port: 15,
            channel: 3,
            link_bits: 0b11,
            len: 0,
            data: [0; MAX_PAYLOAD],
        }
    }

    pub fn port(&self) -> Port {
        self.port
    }

    /// The named port of this packet, if its port number has a name.
    pub fn crtp_port(&self) -> Option<CrtpPort> {
        CrtpPort::from_number(self.port)
    }

    pub fn channel(&self) -> u8 {
        self.channel
    }

    /// Header bits 3..2 (safelink: up << 1 | down).
    pub fn link_bits(&self) -> u8 {
        self.link_bits
    }

    pub fn set_link_bits(&mut self, bits: u8) {
        self.link_bits = bits & 0b11;
    }

    pub fn payload(&self) -> &[u8] {
        &self.data[..self.len as usize]
    }

    /// The header byte: port << 4 | link bits << 2 | channel.
    pub fn header(&self) -> u8 {
        (self.port << 4) | (self.link_bits << 2) | self.channel
    }

    /// Whether this is a null packet (header & 0xF3 == 0xF3).
    pub fn is_null(&self) -> bool {
        self.header() & 0xF3 == 0xF3
    }

    /// Header and payload, as written to the radio.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(1 + self.len as usize);
        self.write_to(&mut out);
        out
    }

    /// Appends header and payload to `out` (no allocation when `out` has room).
    pub fn write_to(&self, out: &mut Vec<u8>) {
        out.push(self.header());
        out.extend_from_slice(self.payload());
    }

    /// Parses header and payload as received (an ack payload or a sniffed uplink).
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, PacketError> {
        let (&header, payload) = bytes.split_first().ok_or(PacketError::Empty)?;
        let mut packet = Self::new(header >> 4, header & 0b11, payload)?;
        packet.link_bits = (header >> 2) & 0b11;
        Ok(packet)
    }
}
