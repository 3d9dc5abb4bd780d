//! The mocap recording format (MCAP): defined here, written by `mocap listen --record` and by
//! the flight recorder, read back by [`crate::replay`].
//!
//! Two kinds of channel, both JSON:
//! - [`FRAMES_TOPIC`] (`/mocap/frames`), schema [`FRAME_SCHEMA_NAME`]: one message per mocap
//!   frame as received, every rigid body in it, invalid ones included, with Motive's frame
//!   number (gaps are lost frames) and timestamp. This is the replayable truth.
//! - `/mocap/<rigid body name>` (or `/mocap/id_<id>` while the name is unknown), schema
//!   `foxglove.PoseInFrame`, frame id `world`: the valid poses only, so the file opens in
//!   Foxglove as moving bodies. Derived; replay never reads it.
//!
//! Log and publish time of every message is the frame's reception time (Unix ns). Poses are
//! world frame, SI, Z up: the up-axis conversion happened before recording.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufWriter, Seek, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use mcap::records::MessageHeader;
use serde::{Deserialize, Serialize};

use crate::frame::{MocapFrame, Quat, RigidBodyPose, Vec3};

/// The topic of the replayable frame messages.
pub const FRAMES_TOPIC: &str = "/mocap/frames";
/// Schema name of the frame messages.
pub const FRAME_SCHEMA_NAME: &str = "formation_gs.MocapFrame";
/// Foxglove's well-known pose schema name.
pub const POSE_SCHEMA_NAME: &str = "foxglove.PoseInFrame";
/// The Foxglove frame id of every pose: our Z-up world.
pub const WORLD_FRAME_ID: &str = "world";
/// Name of the MCAP metadata record describing the recording.
pub const METADATA_NAME: &str = "formation_gs.mocap";

/// JSON schema of [`FRAME_SCHEMA_NAME`] messages.
pub const FRAME_SCHEMA: &str = r##"{
  "$schema": "http://json-schema.org/draft-07/schema#",
  "title": "formation_gs.MocapFrame",
  "description": "One motion-capture frame as received: every rigid body, world frame (right-handed, Z up), metres.",
  "type": "object",
  "required": ["frame_number", "received", "bodies"],
  "properties": {
    "frame_number": { "type": "integer", "description": "Motive's frame counter; gaps are lost frames" },
    "source_timestamp": { "type": ["number", "null"], "description": "server timestamp of the frame, seconds (null when the bitstream has none)" },
    "received": {
      "type": "object", "title": "time", "description": "wall-clock reception time (also the MCAP log time)",
      "required": ["sec", "nsec"],
      "properties": {
        "sec": { "type": "integer", "minimum": 0 },
        "nsec": { "type": "integer", "minimum": 0, "maximum": 999999999 }
      }
    },
    "server_latency": { "type": ["number", "null"], "description": "server-side latency, seconds (transmit minus camera mid-exposure)" },
    "bodies": {
      "type": "array",
      "items": {
        "type": "object",
        "required": ["id", "position", "orientation", "tracking_valid"],
        "properties": {
          "id": { "type": "integer", "description": "Motive streaming id" },
          "name": { "type": ["string", "null"], "description": "rigid-body name from MODELDEF, null if not known yet" },
          "position": {
            "type": "object", "required": ["x", "y", "z"],
            "properties": { "x": { "type": "number" }, "y": { "type": "number" }, "z": { "type": "number" } }
          },
          "orientation": {
            "type": "object", "required": ["x", "y", "z", "w"], "description": "body-to-world unit quaternion, sign as sent",
            "properties": { "x": { "type": "number" }, "y": { "type": "number" }, "z": { "type": "number" }, "w": { "type": "number" } }
          },
          "tracking_valid": { "type": "boolean", "description": "false: Motive lost the body; its pose is not to be used" },
          "mean_error": { "type": ["number", "null"], "description": "mean marker error, metres" }
        }
      }
    }
  }
}"##;

/// Foxglove's JSON schema of `foxglove.PoseInFrame`.
pub const POSE_SCHEMA: &str = r##"{
  "title": "foxglove.PoseInFrame",
  "description": "A timestamped pose for an object or reference frame in 3D space",
  "$comment": "Foxglove schema foxglove.PoseInFrame",
  "type": "object",
  "properties": {
    "timestamp": {
      "type": "object", "title": "time", "description": "Timestamp of pose",
      "properties": {
        "sec": { "type": "integer", "minimum": 0 },
        "nsec": { "type": "integer", "minimum": 0, "maximum": 999999999 }
      }
    },
    "frame_id": { "type": "string", "description": "Frame of reference for pose position and orientation" },
    "pose": {
      "title": "foxglove.Pose", "type": "object", "description": "Pose in 3D space",
      "properties": {
        "position": {
          "title": "foxglove.Vector3", "type": "object", "description": "Point denoting position in 3D space",
          "properties": {
            "x": { "type": "number", "description": "x coordinate length" },
            "y": { "type": "number", "description": "y coordinate length" },
            "z": { "type": "number", "description": "z coordinate length" }
          }
        },
        "orientation": {
          "title": "foxglove.Quaternion", "type": "object", "description": "Quaternion denoting orientation in 3D space",
          "properties": {
            "x": { "type": "number", "description": "x value" },
            "y": { "type": "number", "description": "y value" },
            "z": { "type": "number", "description": "z value" },
            "w": { "type": "number", "description": "w value" }
          }
        }
      }
    }
  }
}"##;

/// Recording and reading errors, naming the file or message concerned.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("mocap recording {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("mocap recording: MCAP: {0}")]
    Mcap(#[from] mcap::McapError),
    #[error(
        "mocap recording: message {index} on {FRAMES_TOPIC} (log time {log_time} ns): {source}"
    )]
    BadFrame {
        index: usize,
        log_time: u64,
        source: serde_json::Error,
    },
    #[error("mocap recording: cannot encode a frame as JSON: {0}")]
    Encode(serde_json::Error),
    #[error("mocap recording has no `{FRAMES_TOPIC}` messages with schema `{FRAME_SCHEMA_NAME}`")]
    NoFrames,
}

/// What a recording says about where it came from (an MCAP metadata record).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RecordingInfo {
    /// Free-form key/value pairs: `source`, `server`, `natnet_version`, `up_axis`, …
    pub entries: BTreeMap<String, String>,
}

impl RecordingInfo {
    pub fn with(mut self, key: &str, value: impl Into<String>) -> Self {
        self.entries.insert(key.to_owned(), value.into());
        self
    }
}

#[derive(Serialize, Deserialize, Clone, Copy)]
struct TimeMsg {
    sec: u64,
    nsec: u32,
}

impl TimeMsg {
    fn from_ns(ns: u64) -> Self {
        Self {
            sec: ns / 1_000_000_000,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }

    fn to_ns(self) -> u64 {
        self.sec
            .saturating_mul(1_000_000_000)
            .saturating_add(u64::from(self.nsec))
    }
}

#[derive(Serialize, Deserialize)]
struct Vec3Msg {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(Serialize, Deserialize)]
struct QuatMsg {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

#[derive(Serialize, Deserialize)]
struct BodyMsg<'a> {
    id: i32,
    name: Option<&'a str>,
    position: Vec3Msg,
    orientation: QuatMsg,
    tracking_valid: bool,
    #[serde(default)]
    mean_error: Option<f32>,
}

#[derive(Serialize, Deserialize)]
struct FrameMsg<'a> {
    frame_number: i32,
    #[serde(default)]
    source_timestamp: Option<f64>,
    received: TimeMsg,
    #[serde(default)]
    server_latency: Option<f64>,
    #[serde(borrow)]
    bodies: Vec<BodyMsg<'a>>,
}

#[derive(Serialize)]
struct PoseMsg<'a> {
    timestamp: TimeMsg,
    frame_id: &'a str,
    pose: PoseBody,
}

#[derive(Serialize)]
struct PoseBody {
    position: Vec3Msg,
    orientation: QuatMsg,
}

fn vec_msg(v: Vec3) -> Vec3Msg {
    Vec3Msg {
        x: v.x,
        y: v.y,
        z: v.z,
    }
}

fn quat_msg(q: Quat) -> QuatMsg {
    QuatMsg {
        x: q.x,
        y: q.y,
        z: q.z,
        w: q.w,
    }
}

/// Encodes a frame as its `/mocap/frames` JSON message.
pub fn encode_frame(frame: &MocapFrame) -> Result<Vec<u8>, RecordError> {
    let msg = FrameMsg {
        frame_number: frame.frame_number,
        source_timestamp: frame.source_timestamp,
        received: TimeMsg::from_ns(frame.received_unix_ns),
        server_latency: frame.server_latency,
        bodies: frame
            .bodies
            .iter()
            .map(|b| BodyMsg {
                id: b.id,
                name: b.name.as_deref(),
                position: vec_msg(b.position),
                orientation: quat_msg(b.orientation),
                tracking_valid: b.tracking_valid,
                mean_error: b.mean_error,
            })
            .collect(),
    };
    serde_json::to_vec(&msg).map_err(RecordError::Encode)
}

/// Decodes a `/mocap/frames` JSON message. Names are interned in `names` so a long replay
/// shares one allocation per body name.
pub fn decode_frame(
    bytes: &[u8],
    names: &mut HashMap<String, Arc<str>>,
) -> Result<MocapFrame, serde_json::Error> {
    let msg: FrameMsg = serde_json::from_slice(bytes)?;
    let bodies = msg
        .bodies
        .into_iter()
        .map(|b| RigidBodyPose {
            id: b.id,
            name: b.name.map(|n| {
                names
                    .entry(n.to_owned())
                    .or_insert_with(|| Arc::from(n))
                    .clone()
            }),
            position: Vec3::new(b.position.x, b.position.y, b.position.z),
            orientation: Quat::new(
                b.orientation.x,
                b.orientation.y,
                b.orientation.z,
                b.orientation.w,
            ),
            tracking_valid: b.tracking_valid,
            mean_error: b.mean_error,
        })
        .collect();
    Ok(MocapFrame {
        frame_number: msg.frame_number,
        source_timestamp: msg.source_timestamp,
        received_unix_ns: msg.received.to_ns(),
        server_latency: msg.server_latency,
        bodies,
    })
}

/// The mocap channels inside any MCAP writer: the flight recorder registers them in its own
/// file, `MocapRecorder` in a file of its own.
#[derive(Debug)]
pub struct MocapChannels {
    frames_channel: u16,
    pose_schema: u16,
    pose_channels: HashMap<String, u16>,
    frames_sequence: u32,
    pose_sequence: u32,
}

impl MocapChannels {
    /// Adds the schemas, the frames channel and a metadata record describing the source.
    pub fn register<W: Write + Seek>(
        writer: &mut mcap::Writer<W>,
        info: &RecordingInfo,
    ) -> Result<Self, RecordError> {
        let frame_schema =
            writer.add_schema(FRAME_SCHEMA_NAME, "jsonschema", FRAME_SCHEMA.as_bytes())?;
        let pose_schema =
            writer.add_schema(POSE_SCHEMA_NAME, "jsonschema", POSE_SCHEMA.as_bytes())?;
        let frames_channel =
            writer.add_channel(frame_schema, FRAMES_TOPIC, "json", &info.entries)?;
        writer.write_metadata(&mcap::records::Metadata {
            name: METADATA_NAME.to_owned(),
            metadata: info.entries.clone(),
        })?;
        Ok(Self {
            frames_channel,
            pose_schema,
            pose_channels: HashMap::new(),
            frames_sequence: 0,
            pose_sequence: 0,
        })
    }

    /// Writes one frame: its `/mocap/frames` message and a pose per valid body.
    pub fn write<W: Write + Seek>(
        &mut self,
        writer: &mut mcap::Writer<W>,
        frame: &MocapFrame,
    ) -> Result<(), RecordError> {
        let time = frame.received_unix_ns;
        self.frames_sequence = self.frames_sequence.wrapping_add(1);
        writer.write_to_known_channel(
            &MessageHeader {
                channel_id: self.frames_channel,
                sequence: self.frames_sequence,
                log_time: time,
                publish_time: time,
            },
            &encode_frame(frame)?,
        )?;
        for body in frame.valid_bodies() {
            let topic = pose_topic(body);
            let channel = match self.pose_channels.get(&topic) {
                Some(&id) => id,
                None => {
                    let id =
                        writer.add_channel(self.pose_schema, &topic, "json", &BTreeMap::new())?;
                    self.pose_channels.insert(topic, id);
                    id
                }
            };
            let msg = PoseMsg {
                timestamp: TimeMsg::from_ns(time),
                frame_id: WORLD_FRAME_ID,
                pose: PoseBody {
                    position: vec_msg(body.position),
                    orientation: quat_msg(body.orientation),
                },
            };
            self.pose_sequence = self.pose_sequence.wrapping_add(1);
            writer.write_to_known_channel(
                &MessageHeader {
                    channel_id: channel,
                    sequence: self.pose_sequence,
                    log_time: time,
                    publish_time: time,
                },
                &serde_json::to_vec(&msg).map_err(RecordError::Encode)?,
            )?;
        }
        Ok(())
    }
}

/// The Foxglove topic of a body: `/mocap/<name>`, or `/mocap/id_<id>` while unnamed.
pub fn pose_topic(body: &RigidBodyPose) -> String {
    match body.name.as_deref() {
        Some(name) if !name.is_empty() => format!("/mocap/{name}"),
        _ => format!("/mocap/id_{}", body.id),
    }
}

/// Chunk size of recordings: small, so a crash loses at most a fraction of a second of a
/// 100 Hz session (readers stream every complete chunk of a cut-short file).
pub const CHUNK_SIZE: u64 = 64 * 1024;

/// A standalone mocap recording.
pub struct MocapRecorder<W: Write + Seek> {
    writer: mcap::Writer<W>,
    channels: MocapChannels,
    frames: u64,
}

impl MocapRecorder<BufWriter<File>> {
    /// Creates (or truncates) `path` and starts a recording in it.
    pub fn create(path: &Path, info: &RecordingInfo) -> Result<Self, RecordError> {
        let file = File::create(path).map_err(|source| RecordError::Io {
            path: path.to_owned(),
            source,
        })?;
        Self::new(BufWriter::new(file), info)
    }
}

impl<W: Write + Seek> MocapRecorder<W> {
    pub fn new(sink: W, info: &RecordingInfo) -> Result<Self, RecordError> {
        let mut writer = mcap::WriteOptions::new()
            .chunk_size(Some(CHUNK_SIZE))
            .profile("")
            .library(concat!("formation-gs mocap ", env!("CARGO_PKG_VERSION")))
            .create(sink)?;
        let channels = MocapChannels::register(&mut writer, info)?;
        Ok(Self {
            writer,
            channels,
            frames: 0,
        })
    }

    pub fn write_frame(&mut self, frame: &MocapFrame) -> Result<(), RecordError> {
        self.channels.write(&mut self.writer, frame)?;
        self.frames += 1;
        Ok(())
    }

    /// Frames written so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Writes the summary and footer (without this the file is only readable as a stream).
    pub fn finish(mut self) -> Result<W, RecordError> {
        self.writer.finish()?;
        Ok(self.writer.into_inner())
    }
}

/// Every `/mocap/frames` frame of an MCAP file's bytes, in file order; any damage is an error.
pub fn read_frames(bytes: &[u8]) -> Result<Vec<MocapFrame>, RecordError> {
    match read_frames_partial(bytes) {
        (_, Some(e)) => Err(e),
        (frames, None) if frames.is_empty() => Err(RecordError::NoFrames),
        (frames, None) => Ok(frames),
    }
}

/// The frames of an MCAP file up to the first damage, and the damage if any: what a
/// recording cut short by a crash still holds (every complete chunk).
pub fn read_frames_partial(bytes: &[u8]) -> (Vec<MocapFrame>, Option<RecordError>) {
    let mut names = HashMap::new();
    let mut frames = Vec::new();
    let stream = match mcap::MessageStream::new(bytes) {
        Ok(s) => s,
        Err(e) => return (frames, Some(e.into())),
    };
    for (index, message) in stream.enumerate() {
        let message = match message {
            Ok(m) => m,
            Err(e) => return (frames, Some(e.into())),
        };
        let is_frame = message.channel.topic == FRAMES_TOPIC
            && message
                .channel
                .schema
                .as_ref()
                .is_some_and(|s| s.name == FRAME_SCHEMA_NAME);
        if !is_frame {
            continue;
        }
        match decode_frame(&message.data, &mut names) {
            Ok(frame) => frames.push(frame),
            Err(source) => {
                let e = RecordError::BadFrame {
                    index,
                    log_time: message.log_time,
                    source,
                };
                return (frames, Some(e));
            }
        }
    }
    (frames, None)
}

/// [`read_frames_partial`] of a file; only an unreadable file is an error here.
pub fn read_frames_from_file(
    path: &Path,
) -> Result<(Vec<MocapFrame>, Option<RecordError>), RecordError> {
    let bytes = std::fs::read(path).map_err(|source| RecordError::Io {
        path: path.to_owned(),
        source,
    })?;
    Ok(read_frames_partial(&bytes))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(n: i32, valid: bool) -> MocapFrame {
        MocapFrame {
            frame_number: n,
            source_timestamp: Some(f64::from(n) * 0.01),
            received_unix_ns: 1_700_000_000_123_456_789 + n as u64 * 10_000_000,
            server_latency: Some(0.004),
            bodies: vec![
                RigidBodyPose {
                    id: 1,
                    name: Some("cf1".into()),
                    position: Vec3::new(0.1, -0.2, 1.0),
                    orientation: Quat::new(0.0, 0.0, 0.3826834, 0.9238795),
                    tracking_valid: true,
                    mean_error: Some(0.0005),
                },
                RigidBodyPose {
                    id: 9,
                    name: None,
                    position: Vec3::new(0.0, 0.0, 0.0),
                    orientation: Quat::new(0.0, 0.0, 0.0, -1.0),
                    tracking_valid: valid,
                    mean_error: None,
                },
            ],
        }
    }

    #[test]
    fn frames_round_trip_through_a_recording() {
        let frames = vec![frame(1, true), frame(2, false), frame(5, true)];
        let mut rec = MocapRecorder::new(
            std::io::Cursor::new(Vec::new()),
            &RecordingInfo::default().with("source", "test"),
        )
        .unwrap();
        for f in &frames {
            rec.write_frame(f).unwrap();
        }
        let bytes = rec.finish().unwrap().into_inner();
        assert_eq!(read_frames(&bytes).unwrap(), frames);

        // Foxglove channels: cf1 by name, the unnamed body by id only while valid.
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        let count = |topic: &str| {
            let stats = summary.stats.as_ref().unwrap();
            summary
                .channels
                .values()
                .find(|c| c.topic == topic)
                .map(|c| stats.channel_message_counts[&c.id])
        };
        assert_eq!(count(FRAMES_TOPIC), Some(3));
        assert_eq!(count("/mocap/cf1"), Some(3));
        assert_eq!(count("/mocap/id_9"), Some(2));
        let pose_channel = summary
            .channels
            .values()
            .find(|c| c.topic == "/mocap/cf1")
            .unwrap();
        assert_eq!(pose_channel.schema.as_ref().unwrap().name, POSE_SCHEMA_NAME);
    }

    #[test]
    fn schemas_are_json() {
        for schema in [FRAME_SCHEMA, POSE_SCHEMA] {
            let _: serde_json::Value = serde_json::from_str(schema).unwrap();
        }
    }

    #[test]
    fn bad_frame_names_the_message() {
        let mut names = HashMap::new();
        assert!(decode_frame(b"{\"frame_number\": 1}", &mut names).is_err());
        assert!(matches!(
            read_frames(b"not mcap"),
            Err(RecordError::Mcap(_))
        ));
    }
}
