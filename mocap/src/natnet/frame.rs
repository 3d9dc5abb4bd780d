//! FRAMEOFDATA: one mocap frame, decoded as borrowed views over the packet, and encoded from
//! the owned form in [`super::owned`] for any bitstream version 2.5 … 4.2.
//!
//! Section order and version gates follow the NatNet SDK's PacketClient.cpp (see
//! [`Version`]'s gate methods): marker sets, legacy markers, rigid bodies, skeletons (2.1+),
//! assets (4.1+), labeled markers (2.3+), force plates (2.9+), devices (2.11+), then the
//! suffix: latency (< 3.0), timecode, timestamp (f32 in 2.6, f64 from 2.7), camera ticks
//! (3.0+), precision timestamp (4.1+), frame params (2.6+) and the end-of-data tag. From 4.1
//! every section's count is followed by its byte size, which is checked.

use super::error::{DecodeError, EncodeError};
use super::list::{Item, List};
use super::message::{Header, MessageId};
use super::owned;
use super::version::Version;
use super::wire::{Name, Reader, Result, Writer};

const MESSAGE: &str = "FRAMEOFDATA";

/// A decoded FRAMEOFDATA borrowing from the packet. Fields a version does not carry are
/// `None` (or empty lists).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameOfData<'a> {
    /// The bitstream version the frame was decoded with.
    pub version: Version,
    pub frame_number: i32,
    pub marker_sets: List<'a, MarkerSet<'a>>,
    /// Legacy "other" (unlabeled) markers.
    pub legacy_markers: List<'a, [f32; 3]>,
    pub rigid_bodies: List<'a, RigidBody<'a>>,
    pub skeletons: List<'a, Skeleton<'a>>,
    pub assets: List<'a, Asset<'a>>,
    pub labeled_markers: List<'a, LabeledMarker>,
    pub force_plates: List<'a, Analog<'a>>,
    pub devices: List<'a, Analog<'a>>,
    /// Software latency in seconds (before 3.0 only).
    pub latency: Option<f32>,
    /// SMPTE timecode, `hh:mm:ss:ff` in the four bytes from high to low.
    pub timecode: u32,
    pub timecode_subframe: u32,
    /// Motive's frame time in seconds (f32 in 2.6, f64 from 2.7, absent in 2.5).
    pub timestamp: Option<f64>,
    /// Server clock ticks (3.0+); see [`FrameTicks`].
    pub ticks: Option<FrameTicks>,
    /// 4.1+; all zero unless Motive has a precision (PTP) clock.
    pub precision_timestamp: Option<PrecisionTimestamp>,
    /// 2.6+.
    pub params: Option<FrameParams>,
}

/// Server clock ticks of one frame (NatNet 3.0+); divide by the clock frequency from
/// SERVERINFO for seconds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FrameTicks {
    pub camera_mid_exposure: u64,
    pub camera_data_received: u64,
    pub transmit: u64,
}

impl FrameTicks {
    /// Seconds from mid-exposure to transmission (Motive's own processing latency), or
    /// `None` for a zero clock frequency or ticks running backwards.
    pub fn exposure_to_transmit(&self, clock_frequency: u64) -> Option<f64> {
        let dt = self.transmit.checked_sub(self.camera_mid_exposure)?;
        ticks_to_seconds(dt, clock_frequency)
    }
}

/// Converts server ticks to seconds; `None` for a zero clock frequency.
pub fn ticks_to_seconds(ticks: u64, clock_frequency: u64) -> Option<f64> {
    (clock_frequency != 0).then(|| ticks as f64 / clock_frequency as f64)
}

/// NatNet 4.1+ precision timestamp: whole seconds and a 2⁻³² fraction.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PrecisionTimestamp {
    pub seconds: u32,
    pub fraction: u32,
}

/// Frame-level flags (2.6+).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FrameParams(pub i16);

impl FrameParams {
    pub const RECORDING: i16 = 0x01;
    pub const MODELS_CHANGED: i16 = 0x02;

    pub fn is_recording(self) -> bool {
        self.0 & Self::RECORDING != 0
    }
    /// The set of tracked models changed: MODELDEF should be requested again.
    pub fn models_changed(self) -> bool {
        self.0 & Self::MODELS_CHANGED != 0
    }
}

/// Rigid-body `params` bit 0: the body was tracked in this frame.
pub const RIGID_BODY_TRACKING_VALID: i16 = 0x01;

/// A rigid body in a frame (also a skeleton bone).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigidBody<'a> {
    pub id: i32,
    /// Metres, in Motive's axes (Y up unless Motive streams Z up).
    pub position: [f32; 3],
    /// Quaternion (x, y, z, w), kept as sent (w may be negative).
    pub orientation: [f32; 4],
    /// Before 3.0 only; empty from 3.0 (markers are in MODELDEF instead).
    pub markers: RigidBodyMarkers<'a>,
    /// Mean marker error in metres.
    pub mean_error: f32,
    /// 2.6+; bit 0 = tracking valid.
    pub params: Option<i16>,
}

impl RigidBody<'_> {
    /// Whether Motive tracked the body in this frame. Before 2.6 there is no flag and
    /// every streamed body counts as tracked.
    pub fn tracking_valid(&self) -> bool {
        self.params
            .is_none_or(|p| p & RIGID_BODY_TRACKING_VALID != 0)
    }
}

impl<'a> Item<'a> for RigidBody<'a> {
    const MIN_SIZE: usize = 36;
    const WHAT: &'static str = "rigid bodies";
    fn fixed_size(v: Version) -> Option<usize> {
        (!v.has_rigid_body_markers()).then_some(32 + 4 + if v.has_params() { 2 } else { 0 })
    }
    /// The per-frame hot path: one length check, then plain loads (3.0+ layout only, the
    /// only one with a fixed size).
    fn parse_fixed(c: &'a [u8], v: Version) -> Option<Self> {
        if c.len() < 36 {
            return None;
        }
        Some(RigidBody {
            id: i32::from_le_bytes(le4(c, 0)),
            position: [f32_at(c, 4), f32_at(c, 8), f32_at(c, 12)],
            orientation: [f32_at(c, 16), f32_at(c, 20), f32_at(c, 24), f32_at(c, 28)],
            markers: RigidBodyMarkers::default(),
            mean_error: f32_at(c, 32),
            params: v.has_params().then(|| {
                let b = c.get(36..38).unwrap_or(&[0, 0]);
                i16::from_le_bytes([b[0], b[1]])
            }),
        })
    }
    fn read(r: &mut Reader<'a>, v: Version) -> Result<Self> {
        let id = r.i32("rigid body id")?;
        let position = r.vec3("rigid body position")?;
        let orientation = r.quat("rigid body orientation")?;
        let markers = if v.has_rigid_body_markers() {
            RigidBodyMarkers::read(r)?
        } else {
            RigidBodyMarkers::default()
        };
        let mean_error = r.f32("rigid body mean error")?;
        let params = if v.has_params() {
            Some(r.i16("rigid body params")?)
        } else {
            None
        };
        Ok(RigidBody {
            id,
            position,
            orientation,
            markers,
            mean_error,
            params,
        })
    }
}

/// Four bytes at `off`, zeros past the end (callers check the length first, which lets the
/// compiler drop the per-field checks).
fn le4(c: &[u8], off: usize) -> [u8; 4] {
    let mut b = [0; 4];
    if let Some(s) = c.get(off..off + 4) {
        b.copy_from_slice(s);
    }
    b
}

fn f32_at(c: &[u8], off: usize) -> f32 {
    f32::from_le_bytes(le4(c, off))
}

/// The markers a pre-3.0 rigid body carries: positions, then ids, then sizes, as three
/// parallel arrays.
#[derive(Clone, Copy, Default, PartialEq, Eq)]
pub struct RigidBodyMarkers<'a> {
    positions: &'a [u8],
    ids: &'a [u8],
    sizes: &'a [u8],
}

/// One marker of a pre-3.0 rigid body.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RigidBodyMarker {
    pub position: [f32; 3],
    pub id: i32,
    pub size: f32,
}

impl<'a> RigidBodyMarkers<'a> {
    fn read(r: &mut Reader<'a>) -> Result<Self> {
        let n = r.count("rigid body marker count", 20)?;
        Ok(RigidBodyMarkers {
            positions: r.bytes(n * 12, "rigid body marker positions")?,
            ids: r.bytes(n * 4, "rigid body marker ids")?,
            sizes: r.bytes(n * 4, "rigid body marker sizes")?,
        })
    }

    pub fn len(&self) -> usize {
        self.ids.len() / 4
    }
    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }

    pub fn iter(&self) -> impl ExactSizeIterator<Item = RigidBodyMarker> + 'a {
        let (positions, ids, sizes) = (self.positions, self.ids, self.sizes);
        positions
            .chunks_exact(12)
            .zip(ids.chunks_exact(4))
            .zip(sizes.chunks_exact(4))
            .map(|((p, i), s)| RigidBodyMarker {
                position: super::wire::floats(p),
                id: i32::from_le_bytes([i[0], i[1], i[2], i[3]]),
                size: f32::from_le_bytes([s[0], s[1], s[2], s[3]]),
            })
    }
}

impl std::fmt::Debug for RigidBodyMarkers<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.iter()).finish()
    }
}

/// A named marker set and its marker positions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MarkerSet<'a> {
    pub name: Name<'a>,
    pub markers: List<'a, [f32; 3]>,
}

impl<'a> Item<'a> for MarkerSet<'a> {
    const MIN_SIZE: usize = 5;
    const WHAT: &'static str = "marker sets";
    fn read(r: &mut Reader<'a>, v: Version) -> Result<Self> {
        let name = r.cstr("marker set name")?;
        let markers = List::read_counted(r, v, "marker set marker count")?;
        Ok(MarkerSet { name, markers })
    }
}

/// A skeleton: its id and bones (rigid bodies, same layout as the frame's rigid bodies).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Skeleton<'a> {
    pub id: i32,
    pub rigid_bodies: List<'a, RigidBody<'a>>,
}

impl<'a> Item<'a> for Skeleton<'a> {
    const MIN_SIZE: usize = 8;
    const WHAT: &'static str = "skeletons";
    fn read(r: &mut Reader<'a>, v: Version) -> Result<Self> {
        let id = r.i32("skeleton id")?;
        let rigid_bodies = List::read_counted(r, v, "skeleton rigid body count")?;
        Ok(Skeleton { id, rigid_bodies })
    }
}

/// A 4.1+ asset (e.g. a trained markerset): its rigid bodies and markers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Asset<'a> {
    pub id: i32,
    pub rigid_bodies: List<'a, AssetRigidBody>,
    pub markers: List<'a, AssetMarker>,
}

impl<'a> Item<'a> for Asset<'a> {
    const MIN_SIZE: usize = 12;
    const WHAT: &'static str = "assets";
    fn read(r: &mut Reader<'a>, v: Version) -> Result<Self> {
        let id = r.i32("asset id")?;
        let rigid_bodies = List::read_counted(r, v, "asset rigid body count")?;
        let markers = List::read_counted(r, v, "asset marker count")?;
        Ok(Asset {
            id,
            rigid_bodies,
            markers,
        })
    }
}

/// A rigid body inside an asset (fixed layout, 4.1+).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AssetRigidBody {
    pub id: i32,
    pub position: [f32; 3],
    pub orientation: [f32; 4],
    pub mean_error: f32,
    pub params: i16,
}

impl<'a> Item<'a> for AssetRigidBody {
    const MIN_SIZE: usize = 38;
    const WHAT: &'static str = "asset rigid bodies";
    fn fixed_size(_: Version) -> Option<usize> {
        Some(38)
    }
    fn read(r: &mut Reader<'a>, _: Version) -> Result<Self> {
        Ok(AssetRigidBody {
            id: r.i32("asset rigid body id")?,
            position: r.vec3("asset rigid body position")?,
            orientation: r.quat("asset rigid body orientation")?,
            mean_error: r.f32("asset rigid body mean error")?,
            params: r.i16("asset rigid body params")?,
        })
    }
}

/// A marker inside an asset (fixed layout, 4.1+).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AssetMarker {
    pub id: i32,
    pub position: [f32; 3],
    pub size: f32,
    pub params: i16,
    pub residual: f32,
}

impl<'a> Item<'a> for AssetMarker {
    const MIN_SIZE: usize = 26;
    const WHAT: &'static str = "asset markers";
    fn fixed_size(_: Version) -> Option<usize> {
        Some(26)
    }
    fn read(r: &mut Reader<'a>, _: Version) -> Result<Self> {
        Ok(AssetMarker {
            id: r.i32("asset marker id")?,
            position: r.vec3("asset marker position")?,
            size: r.f32("asset marker size")?,
            params: r.i16("asset marker params")?,
            residual: r.f32("asset marker residual")?,
        })
    }
}

/// A labeled marker (2.3+).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LabeledMarker {
    /// `model id << 16 | marker id` for markers of a model; a point-cloud or active id else.
    pub id: i32,
    pub position: [f32; 3],
    pub size: f32,
    /// 2.6+: 0x01 occluded, 0x02 point-cloud solved, 0x04 model solved, (3.0+) 0x08 has
    /// model, 0x10 unlabeled, 0x20 active marker.
    pub params: Option<i16>,
    /// 3.0+: marker residual in metres.
    pub residual: Option<f32>,
}

impl LabeledMarker {
    /// The model (asset) id in the high half of `id`.
    pub fn model_id(&self) -> i32 {
        self.id >> 16
    }
    /// The marker's index within its model, in the low half of `id`.
    pub fn marker_id(&self) -> i32 {
        self.id & 0xffff
    }
    pub fn occluded(&self) -> bool {
        self.params.is_some_and(|p| p & 0x01 != 0)
    }
}

impl<'a> Item<'a> for LabeledMarker {
    const MIN_SIZE: usize = 20;
    const WHAT: &'static str = "labeled markers";
    fn fixed_size(v: Version) -> Option<usize> {
        Some(20 + if v.has_params() { 2 } else { 0 } + if v.has_marker_residual() { 4 } else { 0 })
    }
    fn read(r: &mut Reader<'a>, v: Version) -> Result<Self> {
        Ok(LabeledMarker {
            id: r.i32("labeled marker id")?,
            position: r.vec3("labeled marker position")?,
            size: r.f32("labeled marker size")?,
            params: if v.has_params() {
                Some(r.i16("labeled marker params")?)
            } else {
                None
            },
            residual: if v.has_marker_residual() {
                Some(r.f32("labeled marker residual")?)
            } else {
                None
            },
        })
    }
}

/// A force plate or analog device: per channel, the samples of this mocap frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Analog<'a> {
    pub id: i32,
    pub channels: List<'a, AnalogChannel<'a>>,
}

impl<'a> Item<'a> for Analog<'a> {
    const MIN_SIZE: usize = 8;
    const WHAT: &'static str = "analog devices";
    fn read(r: &mut Reader<'a>, v: Version) -> Result<Self> {
        let id = r.i32("analog device id")?;
        let channels = List::read_counted(r, v, "analog channel count")?;
        Ok(Analog { id, channels })
    }
}

/// One analog channel's samples.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AnalogChannel<'a> {
    pub samples: List<'a, f32>,
}

impl<'a> Item<'a> for AnalogChannel<'a> {
    const MIN_SIZE: usize = 4;
    const WHAT: &'static str = "analog channels";
    fn read(r: &mut Reader<'a>, v: Version) -> Result<Self> {
        Ok(AnalogChannel {
            samples: List::read_counted(r, v, "analog sample count")?,
        })
    }
}

/// Reads one frame section: count, (4.1+) byte size, items. The byte size must match.
fn section<'a, T: Item<'a>>(
    r: &mut Reader<'a>,
    v: Version,
    count_field: &'static str,
    size_field: &'static str,
) -> Result<List<'a, T>> {
    let count = r.count(count_field, T::MIN_SIZE)?;
    if !v.has_section_sizes() {
        return List::read_items(r, count, v);
    }
    let size_at = r.offset();
    let size = r.size(size_field)?;
    let mut sub = r.sub(size, size_field)?;
    let list = List::read_items(&mut sub, count, v)?;
    if !sub.is_empty() {
        return Err(DecodeError::SizeMismatch {
            message: sub.message(),
            field: size_field,
            offset: size_at,
            declared: size as i64,
            actual: size - sub.remaining(),
        });
    }
    Ok(list)
}

impl<'a> FrameOfData<'a> {
    /// Decodes a whole FRAMEOFDATA packet (header included).
    pub fn decode(packet: &'a [u8], version: Version) -> std::result::Result<Self, DecodeError> {
        let payload = Header::payload_of(packet, MessageId::FrameOfData, MESSAGE)?;
        Self::read(Reader::new(payload, Header::LEN, MESSAGE), version)
    }

    /// Decodes the payload in `r`, which must be consumed exactly.
    pub(crate) fn read(mut r: Reader<'a>, v: Version) -> Result<Self> {
        if !v.is_supported() {
            return Err(DecodeError::UnsupportedVersion { version: v });
        }
        let declared = r.remaining();
        let r = &mut r;
        let frame_number = r.i32("frame number")?;
        let marker_sets = section(r, v, "marker set count", "marker set bytes")?;
        let legacy_markers = section(r, v, "legacy marker count", "legacy marker bytes")?;
        let rigid_bodies = section(r, v, "rigid body count", "rigid body bytes")?;
        let skeletons = if v.has_skeletons() {
            section(r, v, "skeleton count", "skeleton bytes")?
        } else {
            List::default()
        };
        let assets = if v.has_assets() {
            section(r, v, "asset count", "asset bytes")?
        } else {
            List::default()
        };
        let labeled_markers = if v.has_labeled_markers() {
            section(r, v, "labeled marker count", "labeled marker bytes")?
        } else {
            List::default()
        };
        let force_plates = if v.has_force_plates() {
            section(r, v, "force plate count", "force plate bytes")?
        } else {
            List::default()
        };
        let devices = if v.has_devices() {
            section(r, v, "device count", "device bytes")?
        } else {
            List::default()
        };
        let latency = if v.has_latency() {
            Some(r.f32("latency")?)
        } else {
            None
        };
        let timecode = r.u32("timecode")?;
        let timecode_subframe = r.u32("timecode subframe")?;
        let timestamp = if v.has_f64_timestamp() {
            Some(r.f64("timestamp")?)
        } else if v.has_params() {
            Some(f64::from(r.f32("timestamp")?))
        } else {
            None
        };
        let ticks = if v.has_ticks() {
            Some(FrameTicks {
                camera_mid_exposure: r.u64("camera mid-exposure ticks")?,
                camera_data_received: r.u64("camera data received ticks")?,
                transmit: r.u64("transmit ticks")?,
            })
        } else {
            None
        };
        let precision_timestamp = if v.has_precision_timestamp() {
            Some(PrecisionTimestamp {
                seconds: r.u32("precision timestamp seconds")?,
                fraction: r.u32("precision timestamp fraction")?,
            })
        } else {
            None
        };
        let params = if v.has_params() {
            Some(FrameParams(r.i16("frame params")?))
        } else {
            None
        };
        let eod_at = r.offset();
        let eod = r.i32("end-of-data tag")?;
        if eod != 0 {
            return Err(DecodeError::EndOfData {
                message: MESSAGE,
                offset: eod_at,
                value: eod,
            });
        }
        r.finish(declared)?;
        Ok(FrameOfData {
            version: v,
            frame_number,
            marker_sets,
            legacy_markers,
            rigid_bodies,
            skeletons,
            assets,
            labeled_markers,
            force_plates,
            devices,
            latency,
            timecode,
            timecode_subframe,
            timestamp,
            ticks,
            precision_timestamp,
            params,
        })
    }

    /// Whether Motive's set of tracked models changed (request MODELDEF again).
    pub fn models_changed(&self) -> bool {
        self.params.is_some_and(FrameParams::models_changed)
    }

    /// The rigid body with this id, if the frame has it.
    pub fn rigid_body(&self, id: i32) -> Option<RigidBody<'a>> {
        self.rigid_bodies.iter().find(|b| b.id == id)
    }

    /// An owned copy (allocates; for recording, tests and the server's replay).
    pub fn to_owned_frame(&self) -> owned::FrameOfData {
        owned::FrameOfData {
            frame_number: self.frame_number,
            marker_sets: self
                .marker_sets
                .iter()
                .map(|m| owned::MarkerSet {
                    name: m.name.to_string_lossy().into_owned(),
                    markers: m.markers.iter().collect(),
                })
                .collect(),
            legacy_markers: self.legacy_markers.iter().collect(),
            rigid_bodies: self.rigid_bodies.iter().map(owned_body).collect(),
            skeletons: self
                .skeletons
                .iter()
                .map(|s| owned::Skeleton {
                    id: s.id,
                    rigid_bodies: s.rigid_bodies.iter().map(owned_body).collect(),
                })
                .collect(),
            assets: self
                .assets
                .iter()
                .map(|a| owned::Asset {
                    id: a.id,
                    rigid_bodies: a.rigid_bodies.iter().collect(),
                    markers: a.markers.iter().collect(),
                })
                .collect(),
            labeled_markers: self.labeled_markers.iter().collect(),
            force_plates: self.force_plates.iter().map(owned_analog).collect(),
            devices: self.devices.iter().map(owned_analog).collect(),
            latency: self.latency,
            timecode: self.timecode,
            timecode_subframe: self.timecode_subframe,
            timestamp: self.timestamp,
            ticks: self.ticks,
            precision_timestamp: self.precision_timestamp,
            params: self.params,
        }
    }
}

fn owned_body(b: RigidBody<'_>) -> owned::RigidBody {
    owned::RigidBody {
        id: b.id,
        position: b.position,
        orientation: b.orientation,
        markers: b.markers.iter().collect(),
        mean_error: b.mean_error,
        params: b.params,
    }
}

fn owned_analog(a: Analog<'_>) -> owned::Analog {
    owned::Analog {
        id: a.id,
        channels: a
            .channels
            .iter()
            .map(|c| c.samples.iter().collect())
            .collect(),
    }
}

// ---------------------------------------------------------------------------------------
// Encoding

impl owned::FrameOfData {
    /// Appends this frame as a FRAMEOFDATA packet of bitstream `version` to `out`.
    ///
    /// Content the version cannot carry is left out (assets before 4.1, devices before 2.11,
    /// rigid-body markers from 3.0, …); fields it requires but that are `None` are written as
    /// zero, except rigid-body params, which default to "tracking valid".
    pub fn encode(
        &self,
        version: Version,
        out: &mut Vec<u8>,
    ) -> std::result::Result<(), EncodeError> {
        let v = version;
        if !v.is_supported() {
            return Err(EncodeError::UnsupportedVersion { version: v });
        }
        let mut w = Writer::begin(out, MessageId::FrameOfData as u16, MESSAGE);
        if let Err(e) = self.write_payload(&mut w, v) {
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
        let sized = v.has_section_sizes();
        w.i32(self.frame_number);

        w.count(self.marker_sets.len());
        let at = w.begin_size(sized);
        for m in &self.marker_sets {
            w.cstr(m.name.as_bytes(), "marker set name")?;
            w.count(m.markers.len());
            for p in &m.markers {
                w.floats(p);
            }
        }
        w.end_size(at);

        w.count(self.legacy_markers.len());
        let at = w.begin_size(sized);
        for p in &self.legacy_markers {
            w.floats(p);
        }
        w.end_size(at);

        w.count(self.rigid_bodies.len());
        let at = w.begin_size(sized);
        for b in &self.rigid_bodies {
            write_body(w, b, v);
        }
        w.end_size(at);

        if v.has_skeletons() {
            w.count(self.skeletons.len());
            let at = w.begin_size(sized);
            for s in &self.skeletons {
                w.i32(s.id);
                w.count(s.rigid_bodies.len());
                for b in &s.rigid_bodies {
                    write_body(w, b, v);
                }
            }
            w.end_size(at);
        }

        if v.has_assets() {
            w.count(self.assets.len());
            let at = w.begin_size(sized);
            for a in &self.assets {
                w.i32(a.id);
                w.count(a.rigid_bodies.len());
                for b in &a.rigid_bodies {
                    w.i32(b.id);
                    w.floats(&b.position);
                    w.floats(&b.orientation);
                    w.f32(b.mean_error);
                    w.i16(b.params);
                }
                w.count(a.markers.len());
                for m in &a.markers {
                    w.i32(m.id);
                    w.floats(&m.position);
                    w.f32(m.size);
                    w.i16(m.params);
                    w.f32(m.residual);
                }
            }
            w.end_size(at);
        }

        if v.has_labeled_markers() {
            w.count(self.labeled_markers.len());
            let at = w.begin_size(sized);
            for m in &self.labeled_markers {
                w.i32(m.id);
                w.floats(&m.position);
                w.f32(m.size);
                if v.has_params() {
                    w.i16(m.params.unwrap_or(0));
                }
                if v.has_marker_residual() {
                    w.f32(m.residual.unwrap_or(0.0));
                }
            }
            w.end_size(at);
        }

        if v.has_force_plates() {
            write_analogs(w, &self.force_plates, sized);
        }
        if v.has_devices() {
            write_analogs(w, &self.devices, sized);
        }

        if v.has_latency() {
            w.f32(self.latency.unwrap_or(0.0));
        }
        w.u32(self.timecode);
        w.u32(self.timecode_subframe);
        if v.has_f64_timestamp() {
            w.f64(self.timestamp.unwrap_or(0.0));
        } else if v.has_params() {
            // 2.6 sends the timestamp as f32; precision beyond that is lost on this wire.
            w.f32(self.timestamp.unwrap_or(0.0) as f32);
        }
        if v.has_ticks() {
            let t = self.ticks.unwrap_or_default();
            w.u64(t.camera_mid_exposure);
            w.u64(t.camera_data_received);
            w.u64(t.transmit);
        }
        if v.has_precision_timestamp() {
            let p = self.precision_timestamp.unwrap_or_default();
            w.u32(p.seconds);
            w.u32(p.fraction);
        }
        if v.has_params() {
            w.i16(self.params.unwrap_or_default().0);
        }
        w.i32(0); // end-of-data tag
        Ok(())
    }
}

fn write_body(w: &mut Writer<'_>, b: &owned::RigidBody, v: Version) {
    w.i32(b.id);
    w.floats(&b.position);
    w.floats(&b.orientation);
    if v.has_rigid_body_markers() {
        w.count(b.markers.len());
        for m in &b.markers {
            w.floats(&m.position);
        }
        for m in &b.markers {
            w.i32(m.id);
        }
        for m in &b.markers {
            w.f32(m.size);
        }
    }
    w.f32(b.mean_error);
    if v.has_params() {
        w.i16(b.params.unwrap_or(RIGID_BODY_TRACKING_VALID));
    }
}

fn write_analogs(w: &mut Writer<'_>, analogs: &[owned::Analog], sized: bool) {
    w.count(analogs.len());
    let at = w.begin_size(sized);
    for a in analogs {
        w.i32(a.id);
        w.count(a.channels.len());
        for c in &a.channels {
            w.count(c.len());
            w.floats(c);
        }
    }
    w.end_size(at);
}
