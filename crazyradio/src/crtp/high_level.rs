//! The high-level commander (port 8, channel 0): trajectories the Crazyflie plans on board.
//! Every command is `[command, group mask, …]` except set-group-mask, which sets the mask the
//! drone belongs to. A group mask of 0 addresses every group.

use super::CrtpError;
use super::wire::{self, Reader, Writer};
use crate::packet::{CrtpPort, Packet};

pub const CHANNEL: u8 = 0;

pub const COMMAND_SET_GROUP_MASK: u8 = 0;
pub const COMMAND_STOP: u8 = 3;
pub const COMMAND_TAKEOFF_2: u8 = 7;
pub const COMMAND_LAND_2: u8 = 8;
pub const COMMAND_GO_TO_2: u8 = 12;

/// Address every group.
pub const ALL_GROUPS: u8 = 0;

/// A high-level commander command. Heights and positions in m, yaw in rad, durations in s
/// (f32 on the wire).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HighLevel {
    /// Command 0: the groups this Crazyflie belongs to.
    SetGroupMask { group_mask: u8 },
    /// Command 7: climb vertically to the absolute `height` over `duration`; `yaw: None`
    /// keeps the current yaw.
    Takeoff {
        group_mask: u8,
        height: f64,
        yaw: Option<f64>,
        duration: f64,
    },
    /// Command 8: descend vertically to the absolute `height` over `duration`.
    Land {
        group_mask: u8,
        height: f64,
        yaw: Option<f64>,
        duration: f64,
    },
    /// Command 3: stop the trajectory and the motors.
    Stop { group_mask: u8 },
    /// Command 12: go to `position` (relative to the current one when `relative`) with
    /// `yaw`, over `duration`; `linear` interpolates instead of the smooth polynomial.
    GoTo {
        group_mask: u8,
        relative: bool,
        linear: bool,
        position: [f64; 3],
        yaw: f64,
        duration: f64,
    },
}

fn duration(v: f64) -> Result<f32, CrtpError> {
    if v.is_finite() && v < 0.0 {
        return Err(CrtpError::OutOfRange {
            field: "duration",
            value: v,
            min: 0.0,
            max: f64::from(f32::MAX),
        });
    }
    wire::to_f32("duration", v)
}

impl HighLevel {
    pub fn encode(&self) -> Result<Packet, CrtpError> {
        let mut w = Writer::new();
        match *self {
            HighLevel::SetGroupMask { group_mask } => {
                w.u8(COMMAND_SET_GROUP_MASK).u8(group_mask);
            }
            HighLevel::Stop { group_mask } => {
                w.u8(COMMAND_STOP).u8(group_mask);
            }
            HighLevel::Takeoff {
                group_mask,
                height,
                yaw,
                duration: d,
            }
            | HighLevel::Land {
                group_mask,
                height,
                yaw,
                duration: d,
            } => {
                let command = if matches!(self, HighLevel::Takeoff { .. }) {
                    COMMAND_TAKEOFF_2
                } else {
                    COMMAND_LAND_2
                };
                // cflib sends yaw 0 with the use-current-yaw flag when no yaw is given.
                w.u8(command)
                    .u8(group_mask)
                    .f32(wire::to_f32("height", height)?)
                    .f32(wire::to_f32("yaw", yaw.unwrap_or(0.0))?)
                    .bool(yaw.is_none())
                    .f32(duration(d)?);
            }
            HighLevel::GoTo {
                group_mask,
                relative,
                linear,
                position,
                yaw,
                duration: d,
            } => {
                let p = wire::to_f32_3(["x", "y", "z"], position)?;
                w.u8(COMMAND_GO_TO_2)
                    .u8(group_mask)
                    .bool(relative)
                    .bool(linear)
                    .f32(p[0])
                    .f32(p[1])
                    .f32(p[2])
                    .f32(wire::to_f32("yaw", yaw)?)
                    .f32(duration(d)?);
            }
        }
        w.finish(CrtpPort::HighLevelCommander, CHANNEL)
    }

    pub fn decode(payload: &[u8]) -> Result<Self, CrtpError> {
        let (&command, data) = payload.split_first().ok_or(CrtpError::Length {
            what: "high-level command",
            expected: 1,
            got: 0,
        })?;
        match command {
            COMMAND_SET_GROUP_MASK => {
                let mut r = Reader::exact("set-group-mask command", data, 1)?;
                Ok(HighLevel::SetGroupMask {
                    group_mask: r.u8()?,
                })
            }
            COMMAND_STOP => {
                let mut r = Reader::exact("high-level stop command", data, 1)?;
                Ok(HighLevel::Stop {
                    group_mask: r.u8()?,
                })
            }
            COMMAND_TAKEOFF_2 | COMMAND_LAND_2 => {
                let what = if command == COMMAND_TAKEOFF_2 {
                    "takeoff command"
                } else {
                    "land command"
                };
                let mut r = Reader::exact(what, data, 14)?;
                let group_mask = r.u8()?;
                let height = r.finite("height")?;
                let yaw = r.finite("yaw")?;
                let use_current_yaw = r.u8()? != 0;
                let duration = r.finite("duration")?;
                let yaw = (!use_current_yaw).then_some(yaw);
                Ok(if command == COMMAND_TAKEOFF_2 {
                    HighLevel::Takeoff {
                        group_mask,
                        height,
                        yaw,
                        duration,
                    }
                } else {
                    HighLevel::Land {
                        group_mask,
                        height,
                        yaw,
                        duration,
                    }
                })
            }
            COMMAND_GO_TO_2 => {
                let mut r = Reader::exact("go-to command", data, 23)?;
                let group_mask = r.u8()?;
                let relative = r.u8()? != 0;
                let linear = r.u8()? != 0;
                let position = r.finite3(["x", "y", "z"])?;
                let yaw = r.finite("yaw")?;
                let duration = r.finite("duration")?;
                Ok(HighLevel::GoTo {
                    group_mask,
                    relative,
                    linear,
                    position,
                    yaw,
                    duration,
                })
            }
            other => Err(CrtpError::UnknownCommand {
                port: CrtpPort::HighLevelCommander.number(),
                channel: CHANNEL,
                command: other,
            }),
        }
    }
}
