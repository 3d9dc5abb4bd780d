//! MODELDEF: the data descriptions (which rigid bodies exist, their names and ids), decoded
//! as borrowed views and encoded from [`super::owned::ModelDef`].
//!
//! Marker sets, rigid bodies and skeletons are decoded. Force plates, devices and cameras are
//! parsed only to skip them before 4.1 (their layouts from PacketClient.cpp 4.0); from 4.1
//! every dataset carries its byte size, so any type, assets and unknown ones included, is
//! skipped by size.

use super::error::{DecodeError, EncodeError};
use super::list::{Item, List};
use super::message::{Header, MessageId};
use super::owned;
use super::version::Version;
use super::wire::{Name, Reader, Result, Writer};

const MESSAGE: &str = "MODELDEF";

/// Dataset type codes of MODELDEF.
pub mod kind {
    pub const MARKER_SET: i32 = 0;
    pub const RIGID_BODY: i32 = 1;
    pub const SKELETON: i32 = 2;
    pub const FORCE_PLATE: i32 = 3;
    pub const DEVICE: i32 = 4;
    pub const CAMERA: i32 = 5;
    pub const ASSET: i32 = 6;
}

/// A decoded MODELDEF borrowing from the packet.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModelDef<'a> {
    pub version: Version,
    pub datasets: List<'a, Dataset<'a>>,
}

/// One data description.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Dataset<'a> {
    MarkerSet(MarkerSetDesc<'a>),
    RigidBody(RigidBodyDesc<'a>),
    Skeleton(SkeletonDesc<'a>),
    /// A type decoded only far enough to skip it: its code and raw body.
    Other {
        kind: i32,
        body: &'a [u8],
    },
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MarkerSetDesc<'a> {
    pub name: Name<'a>,
    pub marker_names: List<'a, Name<'a>>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigidBodyDesc<'a> {
    pub name: Name<'a>,
    pub id: i32,
    /// −1 for none.
    pub parent_id: i32,
    pub offset: [f32; 3],
    /// 4.2+: quaternion (x, y, z, w).
    pub orientation_offset: Option<[f32; 4]>,
    /// 3.0+.
    pub markers: MarkerDescs<'a>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SkeletonDesc<'a> {
    pub name: Name<'a>,
    pub id: i32,
    pub rigid_bodies: List<'a, RigidBodyDesc<'a>>,
}

/// A rigid body's markers in its description: positions, then active labels, then (4.0+)
/// names, as parallel arrays.
#[derive(Clone, Copy, Default, PartialEq)]
pub struct MarkerDescs<'a> {
    positions: &'a [u8],
    labels: &'a [u8],
    names: Option<List<'a, Name<'a>>>,
}

/// One marker of a rigid-body description.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MarkerDesc<'a> {
    pub position: [f32; 3],
    pub active_label: i32,
    /// 4.0+.
    pub name: Option<Name<'a>>,
}

impl<'a> MarkerDescs<'a> {
    pub fn len(&self) -> usize {
        self.labels.len() / 4
    }
    pub fn is_empty(&self) -> bool {
        self.labels.is_empty()
    }
    pub fn iter(&self) -> impl ExactSizeIterator<Item = MarkerDesc<'a>> + 'a {
        let mut names = self.names.map(|n| n.iter());
        self.positions
            .chunks_exact(12)
            .zip(self.labels.chunks_exact(4))
            .map(move |(p, l)| MarkerDesc {
                position: super::wire::floats(p),
                active_label: i32::from_le_bytes([l[0], l[1], l[2], l[3]]),
                name: names.as_mut().and_then(Iterator::next),
            })
    }
}

impl std::fmt::Debug for MarkerDescs<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.iter()).finish()
    }
}

impl<'a> Item<'a> for Name<'a> {
    const MIN_SIZE: usize = 1;
    const WHAT: &'static str = "names";
    fn read(r: &mut Reader<'a>, _: Version) -> Result<Self> {
        r.cstr("name")
    }
}

impl<'a> Item<'a> for RigidBodyDesc<'a> {
    const MIN_SIZE: usize = 21;
    const WHAT: &'static str = "rigid body descriptions";
    fn read(r: &mut Reader<'a>, v: Version) -> Result<Self> {
        let name = r.cstr("rigid body name")?;
        let id = r.i32("rigid body id")?;
        let parent_id = r.i32("rigid body parent id")?;
        let offset = r.vec3("rigid body offset")?;
        let orientation_offset = if v.has_orientation_offset() {
            Some(r.quat("rigid body orientation offset")?)
        } else {
            None
        };
        let markers = if v.has_description_markers() {
            let n = r.count("rigid body marker count", 16)?;
            let positions = r.bytes(n * 12, "rigid body marker positions")?;
            let labels = r.bytes(n * 4, "rigid body marker active labels")?;
            let names = if v.has_description_marker_names() {
                Some(List::read_items(r, n, v)?)
            } else {
                None
            };
            MarkerDescs {
                positions,
                labels,
                names,
            }
        } else {
            MarkerDescs::default()
        };
        Ok(RigidBodyDesc {
            name,
            id,
            parent_id,
            offset,
            orientation_offset,
            markers,
        })
    }
}

impl<'a> Item<'a> for MarkerSetDesc<'a> {
    const MIN_SIZE: usize = 5;
    const WHAT: &'static str = "marker set descriptions";
    fn read(r: &mut Reader<'a>, v: Version) -> Result<Self> {
        let name = r.cstr("marker set name")?;
        let marker_names = List::read_counted(r, v, "marker set marker count")?;
        Ok(MarkerSetDesc { name, marker_names })
    }
}

impl<'a> Item<'a> for SkeletonDesc<'a> {
    const MIN_SIZE: usize = 9;
    const WHAT: &'static str = "skeleton descriptions";
    fn read(r: &mut Reader<'a>, v: Version) -> Result<Self> {
        let name = r.cstr("skeleton name")?;
        let id = r.i32("skeleton id")?;
        let rigid_bodies = List::read_counted(r, v, "skeleton rigid body count")?;
        Ok(SkeletonDesc {
            name,
            id,
            rigid_bodies,
        })
    }
}

/// Walks a pre-4.1 force plate, device or camera description to find where it ends.
fn skip_description(r: &mut Reader<'_>, kind_code: i32) -> Result<()> {
    match kind_code {
        kind::FORCE_PLATE => {
            r.i32("force plate id")?;
            r.cstr("force plate serial number")?;
            // width, length, origin xyz, 12×12 calibration matrix, 4 corners xyz
            r.skip(4 * (2 + 3 + 144 + 12), "force plate geometry")?;
            r.i32("force plate type")?;
            r.i32("force plate channel data type")?;
            let n = r.count("force plate channel count", 1)?;
            for _ in 0..n {
                r.cstr("force plate channel name")?;
            }
        }
        kind::DEVICE => {
            r.i32("device id")?;
            r.cstr("device name")?;
            r.cstr("device serial number")?;
            r.i32("device type")?;
            r.i32("device channel data type")?;
            let n = r.count("device channel count", 1)?;
            for _ in 0..n {
                r.cstr("device channel name")?;
            }
        }
        _ => {
            r.cstr("camera name")?;
            r.skip(4 * (3 + 4), "camera pose")?;
        }
    }
    Ok(())
}

impl<'a> Dataset<'a> {
    fn read_indexed(r: &mut Reader<'a>, v: Version, index: usize) -> Result<Self> {
        let type_at = r.offset();
        let kind_code = r.i32("dataset type")?;
        if v.has_dataset_sizes() {
            let size_at = r.offset();
            let size = r.size("dataset size")?;
            let mut sub = r.sub(size, "dataset body")?;
            let dataset = match kind_code {
                kind::MARKER_SET => Dataset::MarkerSet(MarkerSetDesc::read(&mut sub, v)?),
                kind::RIGID_BODY => Dataset::RigidBody(RigidBodyDesc::read(&mut sub, v)?),
                kind::SKELETON => Dataset::Skeleton(SkeletonDesc::read(&mut sub, v)?),
                // Known-but-unused and unknown types alike: the size is all we need.
                _ => Dataset::Other {
                    kind: kind_code,
                    body: sub.bytes(size, "dataset body")?,
                },
            };
            if !sub.is_empty() {
                return Err(DecodeError::SizeMismatch {
                    message: MESSAGE,
                    field: "dataset size",
                    offset: size_at,
                    declared: size as i64,
                    actual: size - sub.remaining(),
                });
            }
            return Ok(dataset);
        }
        Ok(match kind_code {
            kind::MARKER_SET => Dataset::MarkerSet(MarkerSetDesc::read(r, v)?),
            kind::RIGID_BODY => Dataset::RigidBody(RigidBodyDesc::read(r, v)?),
            kind::SKELETON => Dataset::Skeleton(SkeletonDesc::read(r, v)?),
            kind::FORCE_PLATE | kind::DEVICE | kind::CAMERA
                if kind_code == kind::CAMERA || v.at_least(3, 0) =>
            {
                let start = r.mark();
                skip_description(r, kind_code)?;
                Dataset::Other {
                    kind: kind_code,
                    body: r.since(start),
                }
            }
            _ => {
                return Err(DecodeError::UnknownDataset {
                    message: MESSAGE,
                    index,
                    offset: type_at,
                    kind: kind_code,
                    version: v,
                });
            }
        })
    }
}

impl<'a> Item<'a> for Dataset<'a> {
    const MIN_SIZE: usize = 5;
    const WHAT: &'static str = "datasets";
    fn read(r: &mut Reader<'a>, v: Version) -> Result<Self> {
        Dataset::read_indexed(r, v, 0)
    }
}

impl<'a> ModelDef<'a> {
    /// Decodes a whole MODELDEF packet (header included).
    pub fn decode(packet: &'a [u8], version: Version) -> std::result::Result<Self, DecodeError> {
        let payload = Header::payload_of(packet, MessageId::ModelDef, MESSAGE)?;
        Self::read(Reader::new(payload, Header::LEN, MESSAGE), version)
    }

    pub(crate) fn read(mut r: Reader<'a>, v: Version) -> Result<Self> {
        if !v.is_supported() {
            return Err(DecodeError::UnsupportedVersion { version: v });
        }
        let declared = r.remaining();
        let count = r.count("dataset count", Dataset::MIN_SIZE)?;
        // Validate with indices for the error message; the list re-reads lazily.
        let start = r.mark();
        for index in 0..count {
            Dataset::read_indexed(&mut r, v, index)?;
        }
        let bytes = r.since(start);
        r.finish(declared)?;
        Ok(ModelDef {
            version: v,
            datasets: List::from_validated(bytes, count, v),
        })
    }

    /// The top-level rigid-body descriptions (not skeleton bones).
    pub fn rigid_bodies(&self) -> impl Iterator<Item = RigidBodyDesc<'a>> + 'a {
        self.datasets.iter().filter_map(|d| match d {
            Dataset::RigidBody(b) => Some(b),
            _ => None,
        })
    }

    /// An owned copy.
    pub fn to_owned_modeldef(&self) -> owned::ModelDef {
        owned::ModelDef {
            datasets: self
                .datasets
                .iter()
                .map(|d| match d {
                    Dataset::MarkerSet(m) => owned::Dataset::MarkerSet(owned::MarkerSetDesc {
                        name: m.name.to_string_lossy().into_owned(),
                        marker_names: m
                            .marker_names
                            .iter()
                            .map(|n| n.to_string_lossy().into_owned())
                            .collect(),
                    }),
                    Dataset::RigidBody(b) => owned::Dataset::RigidBody(owned_rb_desc(&b)),
                    Dataset::Skeleton(s) => owned::Dataset::Skeleton(owned::SkeletonDesc {
                        name: s.name.to_string_lossy().into_owned(),
                        id: s.id,
                        rigid_bodies: s.rigid_bodies.iter().map(|b| owned_rb_desc(&b)).collect(),
                    }),
                    Dataset::Other { kind, body } => owned::Dataset::Other {
                        kind,
                        body: body.to_vec(),
                    },
                })
                .collect(),
        }
    }
}

fn owned_rb_desc(b: &RigidBodyDesc<'_>) -> owned::RigidBodyDesc {
    owned::RigidBodyDesc {
        name: b.name.to_string_lossy().into_owned(),
        id: b.id,
        parent_id: b.parent_id,
        offset: b.offset,
        orientation_offset: b.orientation_offset,
        markers: b
            .markers
            .iter()
            .map(|m| owned::MarkerDesc {
                position: m.position,
                active_label: m.active_label,
                name: m.name.map(|n| n.to_string_lossy().into_owned()),
            })
            .collect(),
    }
}

// ---------------------------------------------------------------------------------------
// Encoding

impl owned::ModelDef {
    /// Appends this MODELDEF as a packet of bitstream `version` to `out`. Fields the version
    /// does not carry are left out (markers before 3.0, marker names before 4.0, orientation
    /// offsets before 4.2).
    pub fn encode(
        &self,
        version: Version,
        out: &mut Vec<u8>,
    ) -> std::result::Result<(), EncodeError> {
        if !version.is_supported() {
            return Err(EncodeError::UnsupportedVersion { version });
        }
        let mut w = Writer::begin(out, MessageId::ModelDef as u16, MESSAGE);
        if let Err(e) = self.write_payload(&mut w, version) {
            w.abandon();
            return Err(e);
        }
        w.finish()
    }

    fn write_payload(
        &self,
        w: &mut Writer<'_>,
        v: Version,
    ) -> std::result::Result<(), EncodeError> {
        w.count(self.datasets.len());
        for d in &self.datasets {
            let code = match d {
                owned::Dataset::MarkerSet(_) => kind::MARKER_SET,
                owned::Dataset::RigidBody(_) => kind::RIGID_BODY,
                owned::Dataset::Skeleton(_) => kind::SKELETON,
                owned::Dataset::Other { kind, .. } => *kind,
            };
            w.i32(code);
            let at = w.begin_size(v.has_dataset_sizes());
            match d {
                owned::Dataset::MarkerSet(m) => {
                    w.cstr(m.name.as_bytes(), "marker set name")?;
                    w.count(m.marker_names.len());
                    for n in &m.marker_names {
                        w.cstr(n.as_bytes(), "marker name")?;
                    }
                }
                owned::Dataset::RigidBody(b) => write_rb_desc(w, b, v)?,
                owned::Dataset::Skeleton(s) => {
                    w.cstr(s.name.as_bytes(), "skeleton name")?;
                    w.i32(s.id);
                    w.count(s.rigid_bodies.len());
                    for b in &s.rigid_bodies {
                        write_rb_desc(w, b, v)?;
                    }
                }
                owned::Dataset::Other { body, .. } => w.bytes(body),
            }
            w.end_size(at);
        }
        Ok(())
    }
}

fn write_rb_desc(
    w: &mut Writer<'_>,
    b: &owned::RigidBodyDesc,
    v: Version,
) -> std::result::Result<(), EncodeError> {
    w.cstr(b.name.as_bytes(), "rigid body name")?;
    w.i32(b.id);
    w.i32(b.parent_id);
    w.floats(&b.offset);
    if v.has_orientation_offset() {
        w.floats(&b.orientation_offset.unwrap_or([0.0, 0.0, 0.0, 1.0]));
    }
    if v.has_description_markers() {
        w.count(b.markers.len());
        for m in &b.markers {
            w.floats(&m.position);
        }
        for m in &b.markers {
            w.i32(m.active_label);
        }
        if v.has_description_marker_names() {
            for m in &b.markers {
                w.cstr(m.name.as_deref().unwrap_or("").as_bytes(), "marker name")?;
            }
        }
    }
    Ok(())
}
