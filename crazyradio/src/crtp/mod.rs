//! Typed CRTP messages: what a ground station sends to a Crazyflie ([`Uplink`]) and what it
//! hears back ([`Downlink`]), each encoding to and decoding from a [`Packet`].
//!
//! The typed side is SI (m, m/s, m/s², rad, rad/s, s); the firmware's wire units (mm, degrees,
//! milliradians, 10 ms ticks) exist only inside the encoders and decoders. A value the wire
//! cannot carry is an error naming the field, not a wrapped number; bytes that are not a
//! message we know are a [`CrtpError`], never a panic.
//!
//! ```
//! use crazyradio::crtp::{Setpoint, Uplink};
//!
//! let hover = Uplink::Setpoint(Setpoint::Position { position: [1.0, 0.0, 0.5], yaw: 0.0 });
//! let packet = hover.encode()?; // port 7 channel 0: [7, f32 x, y, z, f32 yaw in degrees]
//! assert_eq!(packet.header(), 0x7C);
//! assert_eq!(Uplink::decode(&packet)?, hover);
//! # Ok::<(), crazyradio::crtp::CrtpError>(())
//! ```
//!
//! Layout:
//! - [`setpoint`]: generic setpoints (stop, position, full state, velocity world, hover) and
//!   notify-setpoint-stop, port 7.
//! - [`localization`]: external position and pose, packed position and pose broadcasts, port 6.
//! - [`high_level`]: high-level commander takeoff / land / go-to / stop / group mask, port 8.
//! - [`supervisor`]: arm, crash recovery, emergency stop and its watchdog (port 9, and the
//!   legacy forms on ports 13 and 6), and the supervisor's replies.
//! - [`log`]: log TOC, block creation and start, log data (for `pm.vbat`), port 5.
//! - [`quat`]: the firmware's 32-bit quaternion compression.
//! - this module: link echo (port 15 channel 0), platform protocol version (port 13
//!   channel 1), and the two enums that dispatch on port and channel.

pub mod high_level;
pub mod localization;
pub mod log;
pub mod quat;
pub mod setpoint;
pub mod supervisor;
mod wire;

use std::time::Duration;

use thiserror::Error;

use crate::packet::{CrtpPort, Packet, PacketError};
pub use high_level::HighLevel;
pub use localization::{Localization, PackedPose, PackedPoses, PackedPosition, PackedPositions};
pub use log::{LogData, LogReply, LogRequest, LogType, LogVariable};
pub use quat::Quaternion;
pub use setpoint::{FullState, Setpoint};
pub use supervisor::{SupervisorCommand, SupervisorReply, SupervisorState};
use wire::{Reader, Writer};

/// Link port channel 0: the Crazyflie echoes the payload back.
pub const ECHO_CHANNEL: u8 = 0;
/// Platform port channel 1: version requests.
pub const VERSION_CHANNEL: u8 = 1;
pub const VERSION_GET_PROTOCOL: u8 = 0;

/// Why a typed message cannot be encoded, or a packet is not a message we know.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum CrtpError {
    #[error(transparent)]
    Packet(#[from] PacketError),
    #[error("{field} = {value} is outside what the wire carries ({min} to {max})")]
    OutOfRange {
        field: &'static str,
        value: f64,
        min: f64,
        max: f64,
    },
    #[error("{field} is not a finite number")]
    NotFinite { field: &'static str },
    #[error("cannot compress a zero-length quaternion")]
    ZeroQuaternion,
    #[error("compressed quaternion {0:#010x} is not a unit quaternion")]
    BadCompressedQuaternion(u32),
    #[error("{what}: expected {expected} payload bytes, got {got}")]
    Length {
        what: &'static str,
        expected: usize,
        got: usize,
    },
    #[error("{what}: {got} items, at most {max} fit one packet (and at least 1)")]
    ItemCount {
        what: &'static str,
        max: usize,
        got: usize,
    },
    #[error("message would need {0} payload bytes, more than CRTP's 30")]
    PayloadTooLong(usize),
    #[error("no message known on CRTP port {port} channel {channel}")]
    UnknownChannel { port: u8, channel: u8 },
    #[error("unknown command/type {command:#04x} on CRTP port {port} channel {channel}")]
    UnknownCommand { port: u8, channel: u8, command: u8 },
    #[error("{field}: invalid value {value:#04x}")]
    BadValue { field: &'static str, value: u8 },
    #[error("{0}: not two NUL-terminated UTF-8 names")]
    BadText(&'static str),
    #[error("{0} has no legacy (protocol < 12) form")]
    NoLegacyForm(&'static str),
}

/// A message from the ground station to a Crazyflie (or, for packed broadcasts, to all).
#[derive(Debug, Clone, PartialEq)]
pub enum Uplink {
    /// Port 7 channel 0.
    Setpoint(Setpoint),
    /// Port 7 channel 1 `[0, u32 ms]`: streaming setpoints stop; the high-level commander
    /// takes over after `remain_valid` (sent in whole milliseconds).
    NotifySetpointStop { remain_valid: Duration },
    /// Port 6.
    Localization(Localization),
    /// Port 8.
    HighLevel(HighLevel),
    /// Port 9, or with `legacy` the pre-protocol-12 forms on ports 13 and 6.
    Supervisor {
        command: SupervisorCommand,
        legacy: bool,
    },
    /// Port 5.
    Log(LogRequest),
    /// Port 13 channel 1 `[0]`.
    ProtocolVersionRequest,
    /// Port 15 channel 0: up to 30 bytes the Crazyflie sends back.
    Echo(Vec<u8>),
}

impl Uplink {
    /// Whether this message is meant for every Crazyflie on the channel at once (the packed
    /// pose and position broadcasts, which each drone filters by its id): send it to the
    /// broadcast address, unacknowledged.
    pub fn is_broadcast(&self) -> bool {
        matches!(
            self,
            Uplink::Localization(Localization::PackedPoses(_) | Localization::PackedPositions(_))
        )
    }

    pub fn encode(&self) -> Result<Packet, CrtpError> {
        match self {
            Uplink::Setpoint(s) => s.encode(),
            Uplink::NotifySetpointStop { remain_valid } => {
                let ms = remain_valid.as_millis();
                let ms = u32::try_from(ms).map_err(|_| CrtpError::OutOfRange {
                    field: "notify-setpoint-stop remain-valid time",
                    value: remain_valid.as_secs_f64(),
                    min: 0.0,
                    max: f64::from(u32::MAX) / 1000.0,
                })?;
                Writer::new()
                    .u8(setpoint::META_NOTIFY_SETPOINT_STOP)
                    .u32(ms)
                    .finish(CrtpPort::GenericSetpoint, setpoint::META_CHANNEL)
            }
            Uplink::Localization(l) => l.encode(),
            Uplink::HighLevel(h) => h.encode(),
            Uplink::Supervisor { command, legacy } => command.encode(*legacy),
            Uplink::Log(l) => l.encode(),
            Uplink::ProtocolVersionRequest => Writer::new()
                .u8(VERSION_GET_PROTOCOL)
                .finish(CrtpPort::Platform, VERSION_CHANNEL),
            Uplink::Echo(data) => Writer::new()
                .bytes(data)
                .finish(CrtpPort::Link, ECHO_CHANNEL),
        }
    }

    /// What a Crazyflie would make of `packet`: the simulated Crazyflie's entry point.
    pub fn decode(packet: &Packet) -> Result<Self, CrtpError> {
        let (port, channel, payload) = (packet.port(), packet.channel(), packet.payload());
        let unknown_channel = || CrtpError::UnknownChannel { port, channel };
        match (packet.crtp_port(), channel) {
            (Some(CrtpPort::GenericSetpoint), setpoint::SETPOINT_CHANNEL) => {
                Setpoint::decode(payload).map(Uplink::Setpoint)
            }
            (Some(CrtpPort::GenericSetpoint), setpoint::META_CHANNEL) => {
                match payload.split_first() {
                    Some((&setpoint::META_NOTIFY_SETPOINT_STOP, data)) => {
                        let mut r = Reader::exact("notify-setpoint-stop", data, 4)?;
                        Ok(Uplink::NotifySetpointStop {
                            remain_valid: Duration::from_millis(u64::from(r.u32()?)),
                        })
                    }
                    Some((&other, _)) => Err(CrtpError::UnknownCommand {
                        port,
                        channel,
                        command: other,
                    }),
                    None => Err(CrtpError::Length {
                        what: "setpoint meta command",
                        expected: 1,
                        got: 0,
                    }),
                }
            }
            (Some(CrtpPort::Localization), localization::GENERIC_CHANNEL)
                if matches!(
                    payload.first(),
                    Some(
                        &(localization::TYPE_EMERGENCY_STOP
                            | localization::TYPE_EMERGENCY_STOP_WATCHDOG)
                    )
                ) =>
            {
                let command = if payload[0] == localization::TYPE_EMERGENCY_STOP {
                    SupervisorCommand::EmergencyStop
                } else {
                    SupervisorCommand::EmergencyStopWatchdog
                };
                supervisor::no_data("legacy emergency stop", &payload[1..], command)?;
                Ok(Uplink::Supervisor {
                    command,
                    legacy: true,
                })
            }
            (Some(CrtpPort::Localization), _) => {
                Localization::decode(channel, payload).map(Uplink::Localization)
            }
            (Some(CrtpPort::HighLevelCommander), high_level::CHANNEL) => {
                HighLevel::decode(payload).map(Uplink::HighLevel)
            }
            (Some(CrtpPort::Supervisor), _) => {
                SupervisorCommand::decode(channel, payload).map(|command| Uplink::Supervisor {
                    command,
                    legacy: false,
                })
            }
            (Some(CrtpPort::Platform), supervisor::LEGACY_PLATFORM_CHANNEL) => {
                SupervisorCommand::decode_legacy_platform(payload).map(|command| {
                    Uplink::Supervisor {
                        command,
                        legacy: true,
                    }
                })
            }
            (Some(CrtpPort::Platform), VERSION_CHANNEL) => match payload {
                [VERSION_GET_PROTOCOL] => Ok(Uplink::ProtocolVersionRequest),
                [other, ..] => Err(CrtpError::UnknownCommand {
                    port,
                    channel,
                    command: *other,
                }),
                [] => Err(CrtpError::Length {
                    what: "version request",
                    expected: 1,
                    got: 0,
                }),
            },
            (Some(CrtpPort::Log), _) => LogRequest::decode(channel, payload).map(Uplink::Log),
            (Some(CrtpPort::Link), ECHO_CHANNEL) => Ok(Uplink::Echo(payload.to_vec())),
            _ => Err(unknown_channel()),
        }
    }
}

/// A message from a Crazyflie to the ground station (an ack payload).
#[derive(Debug, Clone, PartialEq)]
pub enum Downlink {
    /// Port 9.
    Supervisor(SupervisorReply),
    /// Port 13 channel 1 `[0, i32 version]`.
    ProtocolVersion(i32),
    /// Port 5.
    Log(LogReply),
    /// Port 15 channel 0.
    Echo(Vec<u8>),
}

impl Downlink {
    /// Encodes as the firmware would send it: what the simulated Crazyflie answers.
    pub fn encode(&self) -> Result<Packet, CrtpError> {
        match self {
            Downlink::Supervisor(r) => r.encode(),
            Downlink::ProtocolVersion(v) => Writer::new()
                .u8(VERSION_GET_PROTOCOL)
                .i32(*v)
                .finish(CrtpPort::Platform, VERSION_CHANNEL),
            Downlink::Log(l) => l.encode(),
            Downlink::Echo(data) => Writer::new()
                .bytes(data)
                .finish(CrtpPort::Link, ECHO_CHANNEL),
        }
    }

    pub fn decode(packet: &Packet) -> Result<Self, CrtpError> {
        let (port, channel, payload) = (packet.port(), packet.channel(), packet.payload());
        match (packet.crtp_port(), channel) {
            (Some(CrtpPort::Supervisor), _) => {
                SupervisorReply::decode(channel, payload).map(Downlink::Supervisor)
            }
            (Some(CrtpPort::Platform), VERSION_CHANNEL) => match payload.split_first() {
                Some((&VERSION_GET_PROTOCOL, data)) => {
                    let mut r = Reader::exact("protocol version reply", data, 4)?;
                    Ok(Downlink::ProtocolVersion(r.i32()?))
                }
                Some((&other, _)) => Err(CrtpError::UnknownCommand {
                    port,
                    channel,
                    command: other,
                }),
                None => Err(CrtpError::Length {
                    what: "version reply",
                    expected: 1,
                    got: 0,
                }),
            },
            (Some(CrtpPort::Log), _) => LogReply::decode(channel, payload).map(Downlink::Log),
            (Some(CrtpPort::Link), ECHO_CHANNEL) => Ok(Downlink::Echo(payload.to_vec())),
            _ => Err(CrtpError::UnknownChannel { port, channel }),
        }
    }
}

impl From<Setpoint> for Uplink {
    fn from(s: Setpoint) -> Self {
        Uplink::Setpoint(s)
    }
}

impl From<Localization> for Uplink {
    fn from(l: Localization) -> Self {
        Uplink::Localization(l)
    }
}

impl From<HighLevel> for Uplink {
    fn from(h: HighLevel) -> Self {
        Uplink::HighLevel(h)
    }
}

impl From<LogRequest> for Uplink {
    fn from(l: LogRequest) -> Self {
        Uplink::Log(l)
    }
}
