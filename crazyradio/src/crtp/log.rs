//! The log subsystem (port 5), enough to stream `pm.vbat`: read the table of contents (TOC),
//! create a log block, start it with a period, and decode the data it sends.
//!
//! Channel 0 (TOC, version 2 commands): `[3]` → `[3, u16 count, u32 crc, u8 max packets,
//! u8 max operations]`; `[2, u16 index]` → `[2, u16 index, u8 type, group\0, name\0]`.
//! Channel 1 (control): `[6, block, (u8 type, u16 toc id)…]` create (v2), `[3, block,
//! period/10 ms]` start, `[4, block]` stop, `[2, block]` delete, `[5]` reset; each is answered
//! `[command, block, errno]`. Channel 2 (data): `[block, u24 timestamp ms, values…]`.

use std::time::Duration;

use super::CrtpError;
use super::wire::{Reader, Writer};
use crate::packet::{CrtpPort, Packet};

pub const TOC_CHANNEL: u8 = 0;
pub const CONTROL_CHANNEL: u8 = 1;
pub const DATA_CHANNEL: u8 = 2;

pub const CMD_TOC_ITEM_V2: u8 = 2;
pub const CMD_TOC_INFO_V2: u8 = 3;

pub const CONTROL_DELETE_BLOCK: u8 = 2;
pub const CONTROL_START_BLOCK: u8 = 3;
pub const CONTROL_STOP_BLOCK: u8 = 4;
pub const CONTROL_RESET: u8 = 5;
pub const CONTROL_CREATE_BLOCK_V2: u8 = 6;

/// Variables per create-block packet: (30 − 2) / 3.
pub const MAX_VARIABLES_PER_CREATE: usize = 9;

/// The battery voltage variable's TOC group and name.
pub const VBAT: (&str, &str) = ("pm", "vbat");

/// A log variable's type, as the low nibble of the TOC and create-block type byte.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum LogType {
    U8 = 1,
    U16 = 2,
    U32 = 3,
    I8 = 4,
    I16 = 5,
    I32 = 6,
    F32 = 7,
    F16 = 8,
}

impl LogType {
    pub fn from_nibble(v: u8) -> Result<Self, CrtpError> {
        Ok(match v & 0x0F {
            1 => LogType::U8,
            2 => LogType::U16,
            3 => LogType::U32,
            4 => LogType::I8,
            5 => LogType::I16,
            6 => LogType::I32,
            7 => LogType::F32,
            8 => LogType::F16,
            _ => {
                return Err(CrtpError::BadValue {
                    field: "log variable type",
                    value: v,
                });
            }
        })
    }

    /// Bytes the value takes in a log data packet.
    pub fn size(self) -> usize {
        match self {
            LogType::U8 | LogType::I8 => 1,
            LogType::U16 | LogType::I16 | LogType::F16 => 2,
            LogType::U32 | LogType::I32 | LogType::F32 => 4,
        }
    }
}

/// One variable of a log block: its TOC id and the type to fetch it as.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct LogVariable {
    pub toc_id: u16,
    pub fetch_as: LogType,
}

/// A log request from the ground station.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LogRequest {
    TocInfo,
    TocItem {
        index: u16,
    },
    /// Create block `block_id` with 1 to 9 variables.
    CreateBlock {
        block_id: u8,
        variables: Vec<LogVariable>,
    },
    /// Start a block; the period is sent in 10 ms units, so it must be a multiple of 10 ms
    /// from 10 ms to 2550 ms.
    StartBlock {
        block_id: u8,
        period: Duration,
    },
    StopBlock {
        block_id: u8,
    },
    DeleteBlock {
        block_id: u8,
    },
    Reset,
}

impl LogRequest {
    /// The block that streams `pm.vbat` (TOC id `toc_id`) as a float.
    pub fn create_vbat_block(block_id: u8, toc_id: u16) -> Self {
        LogRequest::CreateBlock {
            block_id,
            variables: vec![LogVariable {
                toc_id,
                fetch_as: LogType::F32,
            }],
        }
    }

    pub fn encode(&self) -> Result<Packet, CrtpError> {
        let mut w = Writer::new();
        let channel = match self {
            LogRequest::TocInfo => {
                w.u8(CMD_TOC_INFO_V2);
                TOC_CHANNEL
            }
            LogRequest::TocItem { index } => {
                w.u8(CMD_TOC_ITEM_V2).u16(*index);
                TOC_CHANNEL
            }
            LogRequest::CreateBlock {
                block_id,
                variables,
            } => {
                if variables.is_empty() || variables.len() > MAX_VARIABLES_PER_CREATE {
                    return Err(CrtpError::ItemCount {
                        what: "log block variables",
                        max: MAX_VARIABLES_PER_CREATE,
                        got: variables.len(),
                    });
                }
                w.u8(CONTROL_CREATE_BLOCK_V2).u8(*block_id);
                for v in variables {
                    // cflib sends "stored as" equal to "fetch as" for TOC variables.
                    let t = v.fetch_as as u8;
                    w.u8(t | t << 4).u16(v.toc_id);
                }
                CONTROL_CHANNEL
            }
            LogRequest::StartBlock { block_id, period } => {
                let ms = period.as_millis();
                if !ms.is_multiple_of(10)
                    || !period.subsec_nanos().is_multiple_of(1_000_000)
                    || !(10..=2550).contains(&ms)
                {
                    return Err(CrtpError::OutOfRange {
                        field: "log period (a multiple of 10 ms)",
                        value: period.as_secs_f64(),
                        min: 0.010,
                        max: 2.550,
                    });
                }
                w.u8(CONTROL_START_BLOCK).u8(*block_id).u8((ms / 10) as u8);
                CONTROL_CHANNEL
            }
            LogRequest::StopBlock { block_id } => {
                w.u8(CONTROL_STOP_BLOCK).u8(*block_id);
                CONTROL_CHANNEL
            }
            LogRequest::DeleteBlock { block_id } => {
                w.u8(CONTROL_DELETE_BLOCK).u8(*block_id);
                CONTROL_CHANNEL
            }
            LogRequest::Reset => {
                w.u8(CONTROL_RESET);
                CONTROL_CHANNEL
            }
        };
        w.finish(CrtpPort::Log, channel)
    }

    pub fn decode(channel: u8, payload: &[u8]) -> Result<Self, CrtpError> {
        let (&command, data) = payload.split_first().ok_or(CrtpError::Length {
            what: "log request",
            expected: 1,
            got: 0,
        })?;
        match (channel, command) {
            (TOC_CHANNEL, CMD_TOC_INFO_V2) => {
                Reader::exact("log TOC info request", data, 0)?;
                Ok(LogRequest::TocInfo)
            }
            (TOC_CHANNEL, CMD_TOC_ITEM_V2) => {
                let mut r = Reader::exact("log TOC item request", data, 2)?;
                Ok(LogRequest::TocItem { index: r.u16()? })
            }
            (CONTROL_CHANNEL, CONTROL_CREATE_BLOCK_V2) => {
                let (&block_id, items) = data.split_first().ok_or(CrtpError::Length {
                    what: "log create-block request",
                    expected: 2,
                    got: payload.len(),
                })?;
                if items.is_empty() || !items.len().is_multiple_of(3) {
                    return Err(CrtpError::Length {
                        what: "log create-block request",
                        expected: 2 + 3 * (items.len() / 3).max(1),
                        got: payload.len(),
                    });
                }
                let variables = items
                    .chunks_exact(3)
                    .map(|item| {
                        Ok(LogVariable {
                            fetch_as: LogType::from_nibble(item[0])?,
                            toc_id: u16::from_le_bytes([item[1], item[2]]),
                        })
                    })
                    .collect::<Result<Vec<_>, CrtpError>>()?;
                Ok(LogRequest::CreateBlock {
                    block_id,
                    variables,
                })
            }
            (CONTROL_CHANNEL, CONTROL_START_BLOCK) => {
                let mut r = Reader::exact("log start-block request", data, 2)?;
                let block_id = r.u8()?;
                let units = r.u8()?;
                Ok(LogRequest::StartBlock {
                    block_id,
                    period: Duration::from_millis(u64::from(units) * 10),
                })
            }
            (CONTROL_CHANNEL, CONTROL_STOP_BLOCK | CONTROL_DELETE_BLOCK) => {
                let mut r = Reader::exact("log block request", data, 1)?;
                let block_id = r.u8()?;
                Ok(if command == CONTROL_STOP_BLOCK {
                    LogRequest::StopBlock { block_id }
                } else {
                    LogRequest::DeleteBlock { block_id }
                })
            }
            (CONTROL_CHANNEL, CONTROL_RESET) => {
                Reader::exact("log reset request", data, 0)?;
                Ok(LogRequest::Reset)
            }
            (TOC_CHANNEL | CONTROL_CHANNEL, other) => Err(CrtpError::UnknownCommand {
                port: CrtpPort::Log.number(),
                channel,
                command: other,
            }),
            _ => Err(CrtpError::UnknownChannel {
                port: CrtpPort::Log.number(),
                channel,
            }),
        }
    }
}

/// A log data packet: one block's values at one firmware timestamp.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogData {
    pub block_id: u8,
    /// Milliseconds since the Crazyflie booted, 24 bits (wraps after about 4.7 hours).
    pub timestamp_ms: u32,
    /// The values, packed in the block's variable order.
    pub values: Vec<u8>,
}

impl LogData {
    /// The f32 at byte `offset` of the values (`pm.vbat` in a vbat-only block is at 0).
    pub fn f32_at(&self, offset: usize) -> Result<f32, CrtpError> {
        let bytes = self
            .values
            .get(offset..offset + 4)
            .ok_or(CrtpError::Length {
                what: "log data value",
                expected: offset + 4,
                got: self.values.len(),
            })?;
        Ok(f32::from_le_bytes([bytes[0], bytes[1], bytes[2], bytes[3]]))
    }
}

/// A log reply from the Crazyflie.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LogReply {
    TocInfo {
        count: u16,
        crc: u32,
        max_packets: u8,
        max_operations: u8,
    },
    TocItem {
        index: u16,
        kind: LogType,
        /// The type byte's high nibble (access flags), kept as sent.
        flags: u8,
        group: String,
        name: String,
    },
    /// The answer to a control request: `status` is 0 or an errno (e.g. 17 EEXIST,
    /// 12 ENOMEM, 2 ENOENT, 7 E2BIG).
    Control {
        command: u8,
        block_id: u8,
        status: u8,
    },
    Data(LogData),
}

impl LogReply {
    pub fn encode(&self) -> Result<Packet, CrtpError> {
        let mut w = Writer::new();
        let channel = match self {
            LogReply::TocInfo {
                count,
                crc,
                max_packets,
                max_operations,
            } => {
                w.u8(CMD_TOC_INFO_V2)
                    .u16(*count)
                    .u32(*crc)
                    .u8(*max_packets)
                    .u8(*max_operations);
                TOC_CHANNEL
            }
            LogReply::TocItem {
                index,
                kind,
                flags,
                group,
                name,
            } => {
                for text in [group, name] {
                    if text.as_bytes().contains(&0) {
                        return Err(CrtpError::BadText("log TOC name"));
                    }
                }
                w.u8(CMD_TOC_ITEM_V2)
                    .u16(*index)
                    .u8((flags & 0xF0) | *kind as u8)
                    .bytes(group.as_bytes())
                    .u8(0)
                    .bytes(name.as_bytes())
                    .u8(0);
                TOC_CHANNEL
            }
            LogReply::Control {
                command,
                block_id,
                status,
            } => {
                w.u8(*command).u8(*block_id).u8(*status);
                CONTROL_CHANNEL
            }
            LogReply::Data(data) => {
                if data.timestamp_ms >= 1 << 24 {
                    return Err(CrtpError::OutOfRange {
                        field: "log timestamp (24-bit ms)",
                        value: f64::from(data.timestamp_ms),
                        min: 0.0,
                        max: f64::from((1u32 << 24) - 1),
                    });
                }
                let ts = data.timestamp_ms.to_le_bytes();
                w.u8(data.block_id).bytes(&ts[..3]).bytes(&data.values);
                DATA_CHANNEL
            }
        };
        w.finish(CrtpPort::Log, channel)
    }

    pub fn decode(channel: u8, payload: &[u8]) -> Result<Self, CrtpError> {
        match channel {
            TOC_CHANNEL => match payload.split_first() {
                Some((&CMD_TOC_INFO_V2, data)) => {
                    let mut r = Reader::exact("log TOC info", data, 8)?;
                    Ok(LogReply::TocInfo {
                        count: r.u16()?,
                        crc: r.u32()?,
                        max_packets: r.u8()?,
                        max_operations: r.u8()?,
                    })
                }
                Some((&CMD_TOC_ITEM_V2, data)) => {
                    let mut r = Reader::new("log TOC item", data);
                    let index = r.u16()?;
                    let type_byte = r.u8()?;
                    let kind = LogType::from_nibble(type_byte)?;
                    let mut texts = r.rest().split(|&b| b == 0);
                    let mut text = || -> Result<String, CrtpError> {
                        let bytes = texts.next().ok_or(CrtpError::BadText("log TOC name"))?;
                        String::from_utf8(bytes.to_vec())
                            .map_err(|_| CrtpError::BadText("log TOC name"))
                    };
                    let group = text()?;
                    let name = text()?;
                    // Exactly two NUL-terminated names: the split leaves one empty tail.
                    if texts.next() != Some(&[][..]) || texts.next().is_some() {
                        return Err(CrtpError::BadText("log TOC name"));
                    }
                    Ok(LogReply::TocItem {
                        index,
                        kind,
                        flags: type_byte & 0xF0,
                        group,
                        name,
                    })
                }
                Some((&other, _)) => Err(CrtpError::UnknownCommand {
                    port: CrtpPort::Log.number(),
                    channel,
                    command: other,
                }),
                None => Err(CrtpError::Length {
                    what: "log TOC reply",
                    expected: 1,
                    got: 0,
                }),
            },
            CONTROL_CHANNEL => {
                let mut r = Reader::exact("log control reply", payload, 3)?;
                Ok(LogReply::Control {
                    command: r.u8()?,
                    block_id: r.u8()?,
                    status: r.u8()?,
                })
            }
            DATA_CHANNEL => {
                let mut r = Reader::new("log data", payload);
                let block_id = r.u8()?;
                let ts = r.take(3)?;
                let timestamp_ms = u32::from_le_bytes([ts[0], ts[1], ts[2], 0]);
                Ok(LogReply::Data(LogData {
                    block_id,
                    timestamp_ms,
                    values: r.rest().to_vec(),
                }))
            }
            _ => Err(CrtpError::UnknownChannel {
                port: CrtpPort::Log.number(),
                channel,
            }),
        }
    }
}
