//! The supervisor: arming, crash recovery, emergency stop and its watchdog.
//!
//! Firmware with CRTP protocol version ≥ 12 takes these on port 9 channel 1
//! (`[0x01, arm]`, `[0x02]`, `[0x03]`, `[0x04]`) and answers the arming and recovery requests
//! with `[0x80 | command, success, state]`; channel 0 `[0x0C]` asks for the state bitfield.
//! Older firmware takes arming and recovery on port 13 channel 0 and the stops on port 6
//! channel 1 (types 3 and 4): the *legacy* forms, chosen by the caller from the protocol version.

use super::CrtpError;
use super::localization;
use super::wire::{Reader, Writer};
use crate::packet::{CrtpPort, Packet};

pub const INFO_CHANNEL: u8 = 0;
pub const COMMAND_CHANNEL: u8 = 1;
/// Legacy platform commands: port 13 channel 0.
pub const LEGACY_PLATFORM_CHANNEL: u8 = 0;

pub const CMD_ARM_SYSTEM: u8 = 0x01;
pub const CMD_RECOVER_SYSTEM: u8 = 0x02;
pub const CMD_EMERGENCY_STOP: u8 = 0x03;
pub const CMD_EMERGENCY_STOP_WATCHDOG: u8 = 0x04;
pub const CMD_GET_STATE_BITFIELD: u8 = 0x0C;
/// Set in the first byte of a reply.
pub const RESPONSE: u8 = 0x80;

/// The first protocol version with the supervisor port.
pub const SUPERVISOR_PROTOCOL_VERSION: i32 = 12;

/// A supervisor command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SupervisorCommand {
    /// Arm (true) or disarm (false). The Crazyflie 2.1 Brushless and Bolt must be armed.
    Arm(bool),
    CrashRecovery,
    /// Stops the motors; latches until reboot.
    EmergencyStop,
    /// Once sent, another must follow within 1000 ms or the motors stop.
    EmergencyStopWatchdog,
    /// Asks for the state bitfield (no legacy form).
    StateRequest,
}

impl SupervisorCommand {
    pub fn encode(&self, legacy: bool) -> Result<Packet, CrtpError> {
        let mut w = Writer::new();
        if !legacy {
            let channel = match *self {
                SupervisorCommand::Arm(arm) => {
                    w.u8(CMD_ARM_SYSTEM).bool(arm);
                    COMMAND_CHANNEL
                }
                SupervisorCommand::CrashRecovery => {
                    w.u8(CMD_RECOVER_SYSTEM);
                    COMMAND_CHANNEL
                }
                SupervisorCommand::EmergencyStop => {
                    w.u8(CMD_EMERGENCY_STOP);
                    COMMAND_CHANNEL
                }
                SupervisorCommand::EmergencyStopWatchdog => {
                    w.u8(CMD_EMERGENCY_STOP_WATCHDOG);
                    COMMAND_CHANNEL
                }
                SupervisorCommand::StateRequest => {
                    w.u8(CMD_GET_STATE_BITFIELD);
                    INFO_CHANNEL
                }
            };
            return w.finish(CrtpPort::Supervisor, channel);
        }
        match *self {
            SupervisorCommand::Arm(arm) => {
                w.u8(CMD_ARM_SYSTEM).bool(arm);
                w.finish(CrtpPort::Platform, LEGACY_PLATFORM_CHANNEL)
            }
            SupervisorCommand::CrashRecovery => {
                w.u8(CMD_RECOVER_SYSTEM);
                w.finish(CrtpPort::Platform, LEGACY_PLATFORM_CHANNEL)
            }
            SupervisorCommand::EmergencyStop => {
                w.u8(localization::TYPE_EMERGENCY_STOP);
                w.finish(CrtpPort::Localization, localization::GENERIC_CHANNEL)
            }
            SupervisorCommand::EmergencyStopWatchdog => {
                w.u8(localization::TYPE_EMERGENCY_STOP_WATCHDOG);
                w.finish(CrtpPort::Localization, localization::GENERIC_CHANNEL)
            }
            SupervisorCommand::StateRequest => Err(CrtpError::NoLegacyForm("supervisor state")),
        }
    }

    /// Decodes port 9 (either channel).
    pub fn decode(channel: u8, payload: &[u8]) -> Result<Self, CrtpError> {
        let unknown = |command| CrtpError::UnknownCommand {
            port: CrtpPort::Supervisor.number(),
            channel,
            command,
        };
        let (&command, data) = payload.split_first().ok_or(CrtpError::Length {
            what: "supervisor command",
            expected: 1,
            got: 0,
        })?;
        match (channel, command) {
            (COMMAND_CHANNEL, CMD_ARM_SYSTEM) => decode_arm(data),
            (COMMAND_CHANNEL, CMD_RECOVER_SYSTEM) => no_data(
                "crash-recovery command",
                data,
                SupervisorCommand::CrashRecovery,
            ),
            (COMMAND_CHANNEL, CMD_EMERGENCY_STOP) => no_data(
                "emergency-stop command",
                data,
                SupervisorCommand::EmergencyStop,
            ),
            (COMMAND_CHANNEL, CMD_EMERGENCY_STOP_WATCHDOG) => no_data(
                "emergency-stop watchdog",
                data,
                SupervisorCommand::EmergencyStopWatchdog,
            ),
            (INFO_CHANNEL, CMD_GET_STATE_BITFIELD) => {
                no_data("state request", data, SupervisorCommand::StateRequest)
            }
            (INFO_CHANNEL | COMMAND_CHANNEL, other) => Err(unknown(other)),
            _ => Err(CrtpError::UnknownChannel {
                port: CrtpPort::Supervisor.number(),
                channel,
            }),
        }
    }

    /// Decodes the legacy platform command on port 13 channel 0.
    pub fn decode_legacy_platform(payload: &[u8]) -> Result<Self, CrtpError> {
        match payload.split_first() {
            Some((&CMD_ARM_SYSTEM, data)) => decode_arm(data),
            Some((&CMD_RECOVER_SYSTEM, data)) => no_data(
                "crash-recovery command",
                data,
                SupervisorCommand::CrashRecovery,
            ),
            Some((&other, _)) => Err(CrtpError::UnknownCommand {
                port: CrtpPort::Platform.number(),
                channel: LEGACY_PLATFORM_CHANNEL,
                command: other,
            }),
            None => Err(CrtpError::Length {
                what: "platform command",
                expected: 1,
                got: 0,
            }),
        }
    }
}

fn decode_arm(data: &[u8]) -> Result<SupervisorCommand, CrtpError> {
    let mut r = Reader::exact("arm command", data, 1)?;
    Ok(SupervisorCommand::Arm(r.u8()? != 0))
}

pub(crate) fn no_data(
    what: &'static str,
    data: &[u8],
    command: SupervisorCommand,
) -> Result<SupervisorCommand, CrtpError> {
    Reader::exact(what, data, 0)?;
    Ok(command)
}

/// The supervisor's state bitfield (bit numbers as in cflib's `supervisor.py`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct SupervisorState(pub u16);

impl SupervisorState {
    fn bit(self, n: u8) -> bool {
        self.0 >> n & 1 == 1
    }
    pub fn can_be_armed(self) -> bool {
        self.bit(0)
    }
    pub fn is_armed(self) -> bool {
        self.bit(1)
    }
    pub fn is_auto_armed(self) -> bool {
        self.bit(2)
    }
    pub fn can_fly(self) -> bool {
        self.bit(3)
    }
    pub fn is_flying(self) -> bool {
        self.bit(4)
    }
    pub fn is_tumbled(self) -> bool {
        self.bit(5)
    }
    pub fn is_locked(self) -> bool {
        self.bit(6)
    }
    pub fn is_crashed(self) -> bool {
        self.bit(7)
    }
    pub fn high_level_active(self) -> bool {
        self.bit(8)
    }
    pub fn high_level_trajectory_finished(self) -> bool {
        self.bit(9)
    }
    pub fn high_level_disabled(self) -> bool {
        self.bit(10)
    }
}

/// A supervisor reply from the Crazyflie.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SupervisorReply {
    /// `[0x81, success, armed]` on channel 1.
    Arm { success: bool, armed: bool },
    /// `[0x82, success, recovered]` on channel 1.
    CrashRecovery { success: bool, recovered: bool },
    /// `[0x8C, u16 bitfield]` on channel 0.
    State(SupervisorState),
}

impl SupervisorReply {
    pub fn encode(&self) -> Result<Packet, CrtpError> {
        let mut w = Writer::new();
        let channel = match *self {
            SupervisorReply::Arm { success, armed } => {
                w.u8(RESPONSE | CMD_ARM_SYSTEM).bool(success).bool(armed);
                COMMAND_CHANNEL
            }
            SupervisorReply::CrashRecovery { success, recovered } => {
                w.u8(RESPONSE | CMD_RECOVER_SYSTEM)
                    .bool(success)
                    .bool(recovered);
                COMMAND_CHANNEL
            }
            SupervisorReply::State(state) => {
                w.u8(RESPONSE | CMD_GET_STATE_BITFIELD).u16(state.0);
                INFO_CHANNEL
            }
        };
        w.finish(CrtpPort::Supervisor, channel)
    }

    pub fn decode(channel: u8, payload: &[u8]) -> Result<Self, CrtpError> {
        let (&command, data) = payload.split_first().ok_or(CrtpError::Length {
            what: "supervisor reply",
            expected: 1,
            got: 0,
        })?;
        const ARM: u8 = RESPONSE | CMD_ARM_SYSTEM;
        const RECOVER: u8 = RESPONSE | CMD_RECOVER_SYSTEM;
        const STATE: u8 = RESPONSE | CMD_GET_STATE_BITFIELD;
        match (channel, command) {
            (COMMAND_CHANNEL, ARM) => {
                let mut r = Reader::exact("arm reply", data, 2)?;
                Ok(SupervisorReply::Arm {
                    success: r.u8()? != 0,
                    armed: r.u8()? != 0,
                })
            }
            (COMMAND_CHANNEL, RECOVER) => {
                let mut r = Reader::exact("crash-recovery reply", data, 2)?;
                Ok(SupervisorReply::CrashRecovery {
                    success: r.u8()? != 0,
                    recovered: r.u8()? != 0,
                })
            }
            (INFO_CHANNEL, STATE) => {
                let mut r = Reader::exact("supervisor state reply", data, 2)?;
                Ok(SupervisorReply::State(SupervisorState(r.u16()?)))
            }
            (INFO_CHANNEL | COMMAND_CHANNEL, other) => Err(CrtpError::UnknownCommand {
                port: CrtpPort::Supervisor.number(),
                channel,
                command: other,
            }),
            _ => Err(CrtpError::UnknownChannel {
                port: CrtpPort::Supervisor.number(),
                channel,
            }),
        }
    }
}
