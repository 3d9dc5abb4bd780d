//! Owned forms of FRAMEOFDATA and MODELDEF: what a server builds and encodes, and what
//! `to_owned_*` returns from a decoded view. Plain data; the encoders live beside the
//! decoders (`frame.rs`, `modeldef.rs`) so both sides share one set of version gates.

pub use super::frame::{
    AssetMarker, AssetRigidBody, FrameParams, FrameTicks, LabeledMarker, PrecisionTimestamp,
    RigidBodyMarker,
};

/// An owned mocap frame. `Default` is an empty frame with every optional field `None`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FrameOfData {
    pub frame_number: i32,
    pub marker_sets: Vec<MarkerSet>,
    pub legacy_markers: Vec<[f32; 3]>,
    pub rigid_bodies: Vec<RigidBody>,
    pub skeletons: Vec<Skeleton>,
    pub assets: Vec<Asset>,
    pub labeled_markers: Vec<LabeledMarker>,
    pub force_plates: Vec<Analog>,
    pub devices: Vec<Analog>,
    pub latency: Option<f32>,
    pub timecode: u32,
    pub timecode_subframe: u32,
    pub timestamp: Option<f64>,
    pub ticks: Option<FrameTicks>,
    pub precision_timestamp: Option<PrecisionTimestamp>,
    pub params: Option<FrameParams>,
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct MarkerSet {
    pub name: String,
    pub markers: Vec<[f32; 3]>,
}

/// A rigid body of a frame; see [`super::RigidBody`] for the meaning of each field.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RigidBody {
    pub id: i32,
    pub position: [f32; 3],
    /// (x, y, z, w).
    pub orientation: [f32; 4],
    /// Only encoded before 3.0.
    pub markers: Vec<RigidBodyMarker>,
    pub mean_error: f32,
    /// Encoded from 2.6; `None` is sent as "tracking valid".
    pub params: Option<i16>,
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct Skeleton {
    pub id: i32,
    pub rigid_bodies: Vec<RigidBody>,
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct Asset {
    pub id: i32,
    pub rigid_bodies: Vec<AssetRigidBody>,
    pub markers: Vec<AssetMarker>,
}

/// A force plate or device: per channel, its samples in this frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Analog {
    pub id: i32,
    pub channels: Vec<Vec<f32>>,
}

/// Owned MODELDEF: the data descriptions, in order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ModelDef {
    pub datasets: Vec<Dataset>,
}

#[derive(Clone, Debug, PartialEq)]
pub enum Dataset {
    MarkerSet(MarkerSetDesc),
    RigidBody(RigidBodyDesc),
    Skeleton(SkeletonDesc),
    /// Any other dataset type (force plate 3, device 4, camera 5, asset 6, or newer), kept as
    /// its raw body. Before 4.1 the body must be a valid description of `kind`, since a
    /// reader can only skip it by parsing it.
    Other {
        kind: i32,
        body: Vec<u8>,
    },
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct MarkerSetDesc {
    pub name: String,
    pub marker_names: Vec<String>,
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct RigidBodyDesc {
    pub name: String,
    pub id: i32,
    /// −1 for none.
    pub parent_id: i32,
    pub offset: [f32; 3],
    /// 4.2+: (x, y, z, w); written as identity when `None`.
    pub orientation_offset: Option<[f32; 4]>,
    /// 3.0+.
    pub markers: Vec<MarkerDesc>,
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct MarkerDesc {
    /// Position in the rigid body's frame, metres.
    pub position: [f32; 3],
    /// Required active-marker label (0 for passive markers).
    pub active_label: i32,
    /// 4.0+; written as "" when `None`.
    pub name: Option<String>,
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct SkeletonDesc {
    pub name: String,
    pub id: i32,
    pub rigid_bodies: Vec<RigidBodyDesc>,
}

impl ModelDef {
    /// The top-level rigid-body descriptions.
    pub fn rigid_bodies(&self) -> impl Iterator<Item = &RigidBodyDesc> {
        self.datasets.iter().filter_map(|d| match d {
            Dataset::RigidBody(b) => Some(b),
            _ => None,
        })
    }
}
