//! The log subsystem (port 5) of the simulated Crazyflie: a small table of contents, log
//! blocks created and started by the ground station, and the data packets they send every
//! period, as crazyflie-firmware's `log.c` answers them (TOC v2 commands, create-block v2).
//!
//! The TOC holds what a ground station of this project reads: `pm.vbat`, `pm.state`, the
//! position estimate, its variances and the supervisor's bitfield. Errors are the firmware's
//! errnos in the control reply: ENOENT (unknown block or variable), EEXIST (block exists),
//! ENOMEM (too many blocks), E2BIG (values do not fit one packet).

use std::collections::BTreeMap;
use std::time::Duration;

use crazyradio::crtp::log::{
    CONTROL_CREATE_BLOCK_V2, CONTROL_DELETE_BLOCK, CONTROL_RESET, CONTROL_START_BLOCK,
    CONTROL_STOP_BLOCK,
};
use crazyradio::crtp::{LogData, LogReply, LogRequest, LogType, LogVariable};

const ENOENT: u8 = 2;
const E2BIG: u8 = 7;
const ENOMEM: u8 = 12;
const EEXIST: u8 = 17;

/// `LOG_MAX_BLOCKS` and `LOG_MAX_OPS` of the firmware.
const MAX_BLOCKS: usize = 16;
const MAX_OPERATIONS: u8 = 128;
/// Log data payload: 30 bytes less the block id and the 3-byte timestamp.
const MAX_VALUE_BYTES: usize = 26;

/// The table of contents: group, name, stored type.
pub const TOC: [(&str, &str, LogType); 9] = [
    ("pm", "vbat", LogType::F32),
    ("pm", "state", LogType::I8),
    ("stateEstimate", "x", LogType::F32),
    ("stateEstimate", "y", LogType::F32),
    ("stateEstimate", "z", LogType::F32),
    ("kalman", "varPX", LogType::F32),
    ("kalman", "varPY", LogType::F32),
    ("kalman", "varPZ", LogType::F32),
    ("supervisor", "info", LogType::U16),
];

/// The current value of every TOC variable, in TOC order.
pub type Values = [f64; TOC.len()];

#[derive(Debug, Clone)]
struct Block {
    variables: Vec<LogVariable>,
    period_ms: Option<u64>,
    next_due_ms: u64,
}

#[derive(Debug, Clone, Default)]
pub struct LogService {
    blocks: BTreeMap<u8, Block>,
}

impl LogService {
    /// Answers one request at `now_ms`.
    pub fn handle(&mut self, request: &LogRequest, now_ms: u64) -> Option<LogReply> {
        let control = |command, block_id, status| {
            Some(LogReply::Control {
                command,
                block_id,
                status,
            })
        };
        match request {
            LogRequest::TocInfo => Some(LogReply::TocInfo {
                count: TOC.len() as u16,
                crc: toc_crc(),
                max_packets: MAX_BLOCKS as u8,
                max_operations: MAX_OPERATIONS,
            }),
            LogRequest::TocItem { index } => {
                // The firmware does not answer an index past the end either.
                let &(group, name, kind) = TOC.get(usize::from(*index))?;
                Some(LogReply::TocItem {
                    index: *index,
                    kind,
                    flags: 0,
                    group: group.to_owned(),
                    name: name.to_owned(),
                })
            }
            LogRequest::CreateBlock {
                block_id,
                variables,
            } => {
                let status = if self.blocks.contains_key(block_id) {
                    EEXIST
                } else if self.blocks.len() >= MAX_BLOCKS {
                    ENOMEM
                } else if variables.iter().any(|v| usize::from(v.toc_id) >= TOC.len()) {
                    ENOENT
                } else if variables.iter().map(|v| v.fetch_as.size()).sum::<usize>()
                    > MAX_VALUE_BYTES
                {
                    E2BIG
                } else {
                    self.blocks.insert(
                        *block_id,
                        Block {
                            variables: variables.clone(),
                            period_ms: None,
                            next_due_ms: 0,
                        },
                    );
                    0
                };
                control(CONTROL_CREATE_BLOCK_V2, *block_id, status)
            }
            LogRequest::StartBlock { block_id, period } => {
                let status = match self.blocks.get_mut(block_id) {
                    Some(block) => {
                        let ms = period_ms(*period);
                        block.period_ms = Some(ms);
                        block.next_due_ms = now_ms + ms;
                        0
                    }
                    None => ENOENT,
                };
                control(CONTROL_START_BLOCK, *block_id, status)
            }
            LogRequest::StopBlock { block_id } => {
                let status = match self.blocks.get_mut(block_id) {
                    Some(block) => {
                        block.period_ms = None;
                        0
                    }
                    None => ENOENT,
                };
                control(CONTROL_STOP_BLOCK, *block_id, status)
            }
            LogRequest::DeleteBlock { block_id } => {
                let status = if self.blocks.remove(block_id).is_some() {
                    0
                } else {
                    ENOENT
                };
                control(CONTROL_DELETE_BLOCK, *block_id, status)
            }
            LogRequest::Reset => {
                self.blocks.clear();
                control(CONTROL_RESET, 0, 0)
            }
        }
    }

    /// Whether any started block is due at `now_ms` (so the caller gathers values only then).
    pub fn any_due(&self, now_ms: u64) -> bool {
        self.blocks
            .values()
            .any(|b| b.period_ms.is_some() && b.next_due_ms <= now_ms)
    }

    /// The data packets of every block due at `now_ms`.
    pub fn due(&mut self, now_ms: u64, values: &Values) -> Vec<LogReply> {
        let mut out = Vec::new();
        for (&block_id, block) in &mut self.blocks {
            let Some(period) = block.period_ms else {
                continue;
            };
            if block.next_due_ms > now_ms {
                continue;
            }
            // One packet per due period; a late caller does not get a burst of stale copies.
            while block.next_due_ms <= now_ms {
                block.next_due_ms += period;
            }
            let mut bytes = Vec::with_capacity(MAX_VALUE_BYTES);
            for v in &block.variables {
                write_value(&mut bytes, v.fetch_as, values[usize::from(v.toc_id)]);
            }
            out.push(LogReply::Data(LogData {
                block_id,
                timestamp_ms: (now_ms & 0xFF_FFFF) as u32,
                values: bytes,
            }));
        }
        out
    }
}

/// The period the firmware runs a block at: 10 ms units, at least one.
fn period_ms(period: Duration) -> u64 {
    (period.as_millis() as u64).max(10)
}

/// `value` as `kind`, little-endian; integers saturate rather than wrap.
fn write_value(out: &mut Vec<u8>, kind: LogType, value: f64) {
    match kind {
        LogType::U8 => out.push(value.round().clamp(0.0, 255.0) as u8),
        LogType::I8 => out.extend((value.round().clamp(-128.0, 127.0) as i8).to_le_bytes()),
        LogType::U16 => out.extend((value.round().clamp(0.0, 65535.0) as u16).to_le_bytes()),
        LogType::I16 => out.extend((value.round() as i16).to_le_bytes()),
        LogType::U32 => out.extend((value.round().max(0.0) as u32).to_le_bytes()),
        LogType::I32 => out.extend((value.round() as i32).to_le_bytes()),
        LogType::F32 => out.extend((value as f32).to_le_bytes()),
        LogType::F16 => out.extend(f16_bits(value as f32).to_le_bytes()),
    }
}

/// IEEE half precision, truncating the mantissa (as the firmware's `single2half`).
fn f16_bits(v: f32) -> u16 {
    let bits = v.to_bits();
    let sign = ((bits >> 16) & 0x8000) as u16;
    let exp = ((bits >> 23) & 0xFF) as i32 - 127 + 15;
    let mantissa = bits & 0x7F_FFFF;
    if v.is_nan() {
        sign | 0x7E00
    } else if exp >= 0x1F {
        sign | 0x7C00
    } else if exp <= 0 {
        sign
    } else {
        sign | ((exp as u16) << 10) | (mantissa >> 13) as u16
    }
}

/// CRC-32 (IEEE) over the TOC's names and types: what a ground station caches the TOC by.
fn toc_crc() -> u32 {
    let mut crc = 0xFFFF_FFFFu32;
    for (group, name, kind) in TOC {
        for &byte in group
            .as_bytes()
            .iter()
            .chain(name.as_bytes())
            .chain(&[kind as u8])
        {
            crc ^= u32::from(byte);
            for _ in 0..8 {
                crc = if crc & 1 == 1 {
                    (crc >> 1) ^ 0xEDB8_8320
                } else {
                    crc >> 1
                };
            }
        }
    }
    !crc
}

/// The TOC index of `group.name`.
pub fn toc_index(group: &str, name: &str) -> Option<u16> {
    TOC.iter()
        .position(|(g, n, _)| *g == group && *n == name)
        .map(|i| i as u16)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn half_precision_of_common_values() {
        assert_eq!(f16_bits(1.0), 0x3C00);
        assert_eq!(f16_bits(-2.0), 0xC000);
        assert_eq!(f16_bits(0.0), 0);
        assert_eq!(f16_bits(1e6), 0x7C00);
    }

    #[test]
    fn blocks_are_checked_as_the_firmware_does() {
        let mut log = LogService::default();
        let vbat = LogVariable {
            toc_id: 0,
            fetch_as: LogType::F32,
        };
        let create = |vars: Vec<LogVariable>| LogRequest::CreateBlock {
            block_id: 1,
            variables: vars,
        };
        let status = |r: Option<LogReply>| match r {
            Some(LogReply::Control { status, .. }) => status,
            other => panic!("{other:?}"),
        };
        let bad = LogVariable {
            toc_id: 99,
            fetch_as: LogType::F32,
        };
        assert_eq!(status(log.handle(&create(vec![bad]), 0)), ENOENT);
        assert_eq!(status(log.handle(&create(vec![vbat; 7]), 0)), E2BIG);
        assert_eq!(status(log.handle(&create(vec![vbat]), 0)), 0);
        assert_eq!(status(log.handle(&create(vec![vbat]), 0)), EEXIST);
        let start = LogRequest::StartBlock {
            block_id: 1,
            period: Duration::from_millis(100),
        };
        assert_eq!(status(log.handle(&start, 0)), 0);
        let values = [3.9, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        assert!(log.due(99, &values).is_empty());
        let data = log.due(100, &values);
        assert_eq!(data.len(), 1);
        match &data[0] {
            LogReply::Data(d) => assert_eq!(d.f32_at(0).unwrap(), 3.9f32),
            other => panic!("{other:?}"),
        }
    }
}
