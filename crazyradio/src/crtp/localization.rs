//! Localization (port 6): external position and pose for one Crazyflie, and the packed
//! broadcasts that carry several drones' mocap poses in one packet, addressed by drone id
//! (the last byte of each drone's radio address), as `crtp_localization_service.c` reads them.
//!
//! Channel 0: external position `f32 x, y, z`. Channel 1 is typed by its first byte:
//! 8 external pose `f32 x, y, z, qx, qy, qz, qw`; 9 packed poses, up to 2 ×
//! `[u8 id, i16 x, y, z mm, u32 compressed quaternion]`. Channel 2: packed positions, up to
//! 4 × `[u8 id, i16 x, y, z mm]`. (Channel 1 types 3 and 4 are the legacy emergency stops,
//! decoded as supervisor commands.)

use super::CrtpError;
use super::quat::{self, Quaternion};
use super::wire::{self, Reader, Writer};
use crate::packet::{CrtpPort, Packet};

pub const POSITION_CHANNEL: u8 = 0;
pub const GENERIC_CHANNEL: u8 = 1;
pub const POSITION_PACKED_CHANNEL: u8 = 2;

pub const TYPE_EMERGENCY_STOP: u8 = 3;
pub const TYPE_EMERGENCY_STOP_WATCHDOG: u8 = 4;
pub const TYPE_EXT_POSE: u8 = 8;
pub const TYPE_EXT_POSE_PACKED: u8 = 9;

/// Poses per packed-pose packet (1 type byte + 2 × 11 bytes).
pub const POSES_PER_PACKET: usize = 2;
/// Positions per packed-position packet (4 × 7 bytes).
pub const POSITIONS_PER_PACKET: usize = 4;

const POSE_ITEM_LEN: usize = 11;
const POSITION_ITEM_LEN: usize = 7;
const POS: [&str; 3] = ["position.x", "position.y", "position.z"];

/// One drone's entry in a packed-position broadcast.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PackedPosition {
    /// The drone's id: the last byte of its radio address.
    pub id: u8,
    /// m; mm in an i16 on the wire.
    pub position: [f64; 3],
}

/// One drone's entry in a packed-pose broadcast.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PackedPose {
    pub id: u8,
    /// m; mm in an i16 on the wire.
    pub position: [f64; 3],
    pub orientation: Quaternion,
}

/// Up to `N` items for one packet, held inline so a 100 Hz broadcast allocates nothing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Packed<T: Copy, const N: usize> {
    items: [Option<T>; N],
}

impl<T: Copy, const N: usize> Packed<T, N> {
    /// At least one and at most `N` items.
    pub fn new(items: &[T]) -> Result<Self, CrtpError> {
        if items.is_empty() || items.len() > N {
            return Err(CrtpError::ItemCount {
                what: "packed broadcast",
                max: N,
                got: items.len(),
            });
        }
        let mut slots = [None; N];
        for (slot, item) in slots.iter_mut().zip(items) {
            *slot = Some(*item);
        }
        Ok(Self { items: slots })
    }

    pub fn items(&self) -> impl Iterator<Item = &T> {
        self.items.iter().flatten()
    }

    pub fn len(&self) -> usize {
        self.items().count()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

pub type PackedPoses = Packed<PackedPose, POSES_PER_PACKET>;
pub type PackedPositions = Packed<PackedPosition, POSITIONS_PER_PACKET>;

/// A localization message from the ground station.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Localization {
    /// Channel 0: position in m (f32 on the wire) for the Crazyflie the packet goes to.
    ExternalPosition { position: [f64; 3] },
    /// Channel 1 type 8: position (m) and orientation, all f32 on the wire.
    ExternalPose {
        position: [f64; 3],
        orientation: Quaternion,
    },
    /// Channel 1 type 9: a broadcast of up to 2 poses.
    PackedPoses(PackedPoses),
    /// Channel 2: a broadcast of up to 4 positions.
    PackedPositions(PackedPositions),
}

impl Localization {
    pub fn encode(&self) -> Result<Packet, CrtpError> {
        let mut w = Writer::new();
        let channel = match self {
            Localization::ExternalPosition { position } => {
                for v in wire::to_f32_3(POS, *position)? {
                    w.f32(v);
                }
                POSITION_CHANNEL
            }
            Localization::ExternalPose {
                position,
                orientation,
            } => {
                w.u8(TYPE_EXT_POSE);
                for v in wire::to_f32_3(POS, *position)? {
                    w.f32(v);
                }
                let q = orientation.to_array();
                for (field, v) in ["qx", "qy", "qz", "qw"].into_iter().zip(q) {
                    w.f32(wire::to_f32(field, v)?);
                }
                GENERIC_CHANNEL
            }
            Localization::PackedPoses(poses) => {
                w.u8(TYPE_EXT_POSE_PACKED);
                for pose in poses.items() {
                    w.u8(pose.id);
                    for v in wire::to_milli_i16_3(POS, pose.position)? {
                        w.i16(v);
                    }
                    w.u32(quat::compress(pose.orientation)?);
                }
                GENERIC_CHANNEL
            }
            Localization::PackedPositions(positions) => {
                for item in positions.items() {
                    w.u8(item.id);
                    for v in wire::to_milli_i16_3(POS, item.position)? {
                        w.i16(v);
                    }
                }
                POSITION_PACKED_CHANNEL
            }
        };
        w.finish(CrtpPort::Localization, channel)
    }

    /// Decodes channel 0, channel 2, and channel 1 types 8 and 9.
    pub fn decode(channel: u8, payload: &[u8]) -> Result<Self, CrtpError> {
        match channel {
            POSITION_CHANNEL => {
                let mut r = Reader::exact("external position", payload, 12)?;
                Ok(Localization::ExternalPosition {
                    position: r.finite3(POS)?,
                })
            }
            GENERIC_CHANNEL => match payload.split_first() {
                Some((&TYPE_EXT_POSE, data)) => {
                    let mut r = Reader::exact("external pose", data, 28)?;
                    let position = r.finite3(POS)?;
                    let orientation = Quaternion::new(
                        r.finite("qx")?,
                        r.finite("qy")?,
                        r.finite("qz")?,
                        r.finite("qw")?,
                    );
                    Ok(Localization::ExternalPose {
                        position,
                        orientation,
                    })
                }
                Some((&TYPE_EXT_POSE_PACKED, data)) => {
                    let items = items(data, POSE_ITEM_LEN, POSES_PER_PACKET, "packed poses")?;
                    let mut poses = [None; POSES_PER_PACKET];
                    for (slot, item) in poses.iter_mut().zip(items) {
                        let mut r = Reader::new("packed pose", item);
                        let id = r.u8()?;
                        let position = read_mm3(&mut r)?;
                        let orientation = quat::decompress(r.u32()?)?;
                        *slot = Some(PackedPose {
                            id,
                            position,
                            orientation,
                        });
                    }
                    Ok(Localization::PackedPoses(Packed { items: poses }))
                }
                Some((&other, _)) => Err(CrtpError::UnknownCommand {
                    port: CrtpPort::Localization.number(),
                    channel,
                    command: other,
                }),
                None => Err(CrtpError::Length {
                    what: "localization message",
                    expected: 1,
                    got: 0,
                }),
            },
            POSITION_PACKED_CHANNEL => {
                let items = items(
                    payload,
                    POSITION_ITEM_LEN,
                    POSITIONS_PER_PACKET,
                    "packed positions",
                )?;
                let mut positions = [None; POSITIONS_PER_PACKET];
                for (slot, item) in positions.iter_mut().zip(items) {
                    let mut r = Reader::new("packed position", item);
                    let id = r.u8()?;
                    *slot = Some(PackedPosition {
                        id,
                        position: read_mm3(&mut r)?,
                    });
                }
                Ok(Localization::PackedPositions(Packed { items: positions }))
            }
            _ => Err(CrtpError::UnknownChannel {
                port: CrtpPort::Localization.number(),
                channel,
            }),
        }
    }
}

/// Splits a packed payload into whole items. The firmware ignores a ragged tail; we refuse
/// it, since our encoder never sends one and a ragged packet means a bug somewhere.
fn items<'a>(
    data: &'a [u8],
    item_len: usize,
    max: usize,
    what: &'static str,
) -> Result<std::slice::ChunksExact<'a, u8>, CrtpError> {
    let count = data.len() / item_len;
    if !data.len().is_multiple_of(item_len) || count == 0 {
        return Err(CrtpError::Length {
            what,
            expected: item_len * count.clamp(1, max),
            got: data.len(),
        });
    }
    if count > max {
        return Err(CrtpError::ItemCount {
            what,
            max,
            got: count,
        });
    }
    Ok(data.chunks_exact(item_len))
}

fn read_mm3(r: &mut Reader<'_>) -> Result<[f64; 3], CrtpError> {
    Ok([
        wire::from_milli_i16(r.i16()?),
        wire::from_milli_i16(r.i16()?),
        wire::from_milli_i16(r.i16()?),
    ])
}

/// Packs `poses` into as few broadcast packets as possible, 2 per packet, in order.
pub fn pack_poses(poses: &[PackedPose]) -> impl Iterator<Item = Result<Packet, CrtpError>> + '_ {
    poses
        .chunks(POSES_PER_PACKET)
        .map(|chunk| Localization::PackedPoses(PackedPoses::new(chunk)?).encode())
}

/// Packs `positions` into broadcast packets, 4 per packet, in order.
pub fn pack_positions(
    positions: &[PackedPosition],
) -> impl Iterator<Item = Result<Packet, CrtpError>> + '_ {
    positions
        .chunks(POSITIONS_PER_PACKET)
        .map(|chunk| Localization::PackedPositions(PackedPositions::new(chunk)?).encode())
}
