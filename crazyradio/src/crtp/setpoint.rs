//! Generic setpoints (port 7, channel 0: `[type, data…]`) and the meta command
//! notify-setpoint-stop (port 7, channel 1), as `crtp_commander_generic.c` decodes them.
//!
//! The typed API is SI (m, m/s, m/s², rad, rad/s); degrees, millimetres and milliradians
//! exist only inside [`Setpoint::encode`] / [`Setpoint::decode`].

use super::CrtpError;
use super::quat::{self, Quaternion};
use super::wire::{self, Reader, Writer};
use crate::packet::{CrtpPort, Packet};

pub const SETPOINT_CHANNEL: u8 = 0;
pub const META_CHANNEL: u8 = 1;

pub const TYPE_STOP: u8 = 0;
pub const TYPE_VELOCITY_WORLD_LEGACY: u8 = 1;
pub const TYPE_HOVER_LEGACY: u8 = 5;
pub const TYPE_FULL_STATE: u8 = 6;
pub const TYPE_POSITION: u8 = 7;
pub const TYPE_VELOCITY_WORLD: u8 = 8;
pub const TYPE_HOVER: u8 = 10;

pub const META_NOTIFY_SETPOINT_STOP: u8 = 0;

/// A full-state setpoint: what a trajectory follower streams (type 6, 29 bytes with the type).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FullState {
    /// m, world frame; ±32.767 m on the wire (mm in an i16).
    pub position: [f64; 3],
    /// m/s; ±32.767 m/s on the wire.
    pub velocity: [f64; 3],
    /// m/s²; ±32.767 m/s² on the wire.
    pub acceleration: [f64; 3],
    /// Sent compressed to 32 bits ("smallest three"; worst-case rotation error under 5 mrad).
    pub orientation: Quaternion,
    /// Roll, pitch, yaw rates in rad/s; milliradians/s in an i16 on the wire (±32.767 rad/s),
    /// as the firmware reads them (cflib 0.1.34 sends deg/s × 1000 here instead).
    pub body_rates: [f64; 3],
}

/// A streaming setpoint on the generic commander.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Setpoint {
    /// Type 0: stop the motors.
    Stop,
    /// Type 7: absolute position (m) and yaw (rad; degrees on the wire, as f32).
    Position { position: [f64; 3], yaw: f64 },
    /// Type 6.
    FullState(FullState),
    /// Type 8, or legacy type 1 for firmware with protocol version ≤ 8: world-frame velocity
    /// (m/s) and yaw rate (rad/s; deg/s on the wire). The legacy firmware negates the yaw
    /// rate it receives, so the legacy encoding sends it negated: `yaw_rate` means the same
    /// either way.
    VelocityWorld {
        velocity: [f64; 3],
        yaw_rate: f64,
        legacy: bool,
    },
    /// Type 10, or legacy type 5: body-frame vx, vy (m/s), yaw rate (rad/s; deg/s on the
    /// wire, negated for legacy as above) and absolute height z (m).
    Hover {
        vx: f64,
        vy: f64,
        yaw_rate: f64,
        z: f64,
        legacy: bool,
    },
}

const POS: [&str; 3] = ["position.x", "position.y", "position.z"];
const VEL: [&str; 3] = ["velocity.x", "velocity.y", "velocity.z"];
const ACC: [&str; 3] = ["acceleration.x", "acceleration.y", "acceleration.z"];
const RATES: [&str; 3] = ["roll rate", "pitch rate", "yaw rate"];

impl Setpoint {
    pub fn encode(&self) -> Result<Packet, CrtpError> {
        let mut w = Writer::new();
        match *self {
            Setpoint::Stop => {
                w.u8(TYPE_STOP);
            }
            Setpoint::Position { position, yaw } => {
                let p = wire::to_f32_3(POS, position)?;
                let yaw = wire::to_f32("yaw", yaw.to_degrees())?;
                w.u8(TYPE_POSITION).f32(p[0]).f32(p[1]).f32(p[2]).f32(yaw);
            }
            Setpoint::FullState(ref s) => {
                let p = wire::to_milli_i16_3(POS, s.position)?;
                let v = wire::to_milli_i16_3(VEL, s.velocity)?;
                let a = wire::to_milli_i16_3(ACC, s.acceleration)?;
                let q = quat::compress(s.orientation)?;
                let r = wire::to_milli_i16_3(RATES, s.body_rates)?;
                w.u8(TYPE_FULL_STATE);
                for x in p.into_iter().chain(v).chain(a) {
                    w.i16(x);
                }
                w.u32(q);
                for x in r {
                    w.i16(x);
                }
            }
            Setpoint::VelocityWorld {
                velocity,
                yaw_rate,
                legacy,
            } => {
                let v = wire::to_f32_3(VEL, velocity)?;
                let (kind, sign) = if legacy {
                    (TYPE_VELOCITY_WORLD_LEGACY, -1.0)
                } else {
                    (TYPE_VELOCITY_WORLD, 1.0)
                };
                let rate = wire::to_f32("yaw rate", sign * yaw_rate.to_degrees())?;
                w.u8(kind).f32(v[0]).f32(v[1]).f32(v[2]).f32(rate);
            }
            Setpoint::Hover {
                vx,
                vy,
                yaw_rate,
                z,
                legacy,
            } => {
                let (kind, sign) = if legacy {
                    (TYPE_HOVER_LEGACY, -1.0)
                } else {
                    (TYPE_HOVER, 1.0)
                };
                w.u8(kind)
                    .f32(wire::to_f32("vx", vx)?)
                    .f32(wire::to_f32("vy", vy)?)
                    .f32(wire::to_f32("yaw rate", sign * yaw_rate.to_degrees())?)
                    .f32(wire::to_f32("z", z)?);
            }
        }
        w.finish(CrtpPort::GenericSetpoint, SETPOINT_CHANNEL)
    }

    /// Decodes a port 7 channel 0 payload. Lengths must be exact, as the firmware asserts.
    pub fn decode(payload: &[u8]) -> Result<Self, CrtpError> {
        let (&kind, data) = payload.split_first().ok_or(CrtpError::Length {
            what: "generic setpoint",
            expected: 1,
            got: 0,
        })?;
        match kind {
            TYPE_STOP => {
                Reader::exact("stop setpoint", data, 0)?;
                Ok(Setpoint::Stop)
            }
            TYPE_POSITION => {
                let mut r = Reader::exact("position setpoint", data, 16)?;
                let position = r.finite3(POS)?;
                let yaw = r.finite("yaw")?.to_radians();
                Ok(Setpoint::Position { position, yaw })
            }
            TYPE_FULL_STATE => {
                let mut r = Reader::exact("full-state setpoint", data, 28)?;
                let mut v = [0.0; 9];
                for x in &mut v {
                    *x = wire::from_milli_i16(r.i16()?);
                }
                let orientation = quat::decompress(r.u32()?)?;
                let body_rates = [
                    wire::from_milli_i16(r.i16()?),
                    wire::from_milli_i16(r.i16()?),
                    wire::from_milli_i16(r.i16()?),
                ];
                Ok(Setpoint::FullState(FullState {
                    position: [v[0], v[1], v[2]],
                    velocity: [v[3], v[4], v[5]],
                    acceleration: [v[6], v[7], v[8]],
                    orientation,
                    body_rates,
                }))
            }
            TYPE_VELOCITY_WORLD | TYPE_VELOCITY_WORLD_LEGACY => {
                let legacy = kind == TYPE_VELOCITY_WORLD_LEGACY;
                let mut r = Reader::exact("velocity-world setpoint", data, 16)?;
                let velocity = r.finite3(VEL)?;
                let rate = r.finite("yaw rate")?.to_radians();
                Ok(Setpoint::VelocityWorld {
                    velocity,
                    yaw_rate: if legacy { -rate } else { rate },
                    legacy,
                })
            }
            TYPE_HOVER | TYPE_HOVER_LEGACY => {
                let legacy = kind == TYPE_HOVER_LEGACY;
                let mut r = Reader::exact("hover setpoint", data, 16)?;
                let vx = r.finite("vx")?;
                let vy = r.finite("vy")?;
                let rate = r.finite("yaw rate")?.to_radians();
                let z = r.finite("z")?;
                Ok(Setpoint::Hover {
                    vx,
                    vy,
                    yaw_rate: if legacy { -rate } else { rate },
                    z,
                    legacy,
                })
            }
            other => Err(CrtpError::UnknownCommand {
                port: CrtpPort::GenericSetpoint.number(),
                channel: SETPOINT_CHANNEL,
                command: other,
            }),
        }
    }
}
