//! The owned mocap frame every pose source yields, and the latest-pose table the flight
//! runtime reads.
//!
//! A [`MocapFrame`] is already in the world frame (SI, right-handed, Z up): the wire codec's
//! borrowed frames are converted once, at the crate boundary (see [`crate::axes`]). Invalid
//! bodies stay in the frame with `tracking_valid == false` so a recording keeps them, but the
//! [`PoseTable`] drops them: a body Motive lost is *absent*, never frozen at its last position.

use std::fmt;
use std::str::FromStr;
use std::sync::Arc;
use std::time::Duration;

/// A position or displacement in metres.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Vec3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

impl Vec3 {
    pub const fn new(x: f64, y: f64, z: f64) -> Self {
        Self { x, y, z }
    }
}

/// A unit quaternion, (x, y, z, w) order as on the NatNet wire. The sign is kept as sent:
/// q and −q are the same rotation, and a recording should replay byte-for-byte what came in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Quat {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Quat {
    pub const IDENTITY: Quat = Quat {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    };

    pub const fn new(x: f64, y: f64, z: f64, w: f64) -> Self {
        Self { x, y, z, w }
    }

    /// A rotation of `angle` radians about the world z axis (yaw).
    pub fn from_yaw(angle: f64) -> Self {
        let (s, c) = (angle / 2.0).sin_cos();
        Self::new(0.0, 0.0, s, c)
    }

    /// Rotates `v` by this quaternion (assumed unit): q · v · q*.
    pub fn rotate(&self, v: Vec3) -> Vec3 {
        // t = 2 (q_vec × v); v' = v + w t + q_vec × t — the usual cheap form of q v q*.
        let (qx, qy, qz, w) = (self.x, self.y, self.z, self.w);
        let tx = 2.0 * (qy * v.z - qz * v.y);
        let ty = 2.0 * (qz * v.x - qx * v.z);
        let tz = 2.0 * (qx * v.y - qy * v.x);
        Vec3 {
            x: v.x + w * tx + (qy * tz - qz * ty),
            y: v.y + w * ty + (qz * tx - qx * tz),
            z: v.z + w * tz + (qx * ty - qy * tx),
        }
    }
}

impl Default for Quat {
    fn default() -> Self {
        Self::IDENTITY
    }
}

/// One rigid body in one frame, world frame.
#[derive(Clone, Debug, PartialEq)]
pub struct RigidBodyPose {
    /// Motive's streaming id of the rigid body.
    pub id: i32,
    /// The name MODELDEF gave this id, if the source knows it. Shared, so a frame clones cheaply.
    pub name: Option<Arc<str>>,
    /// Metres, world frame (Z up).
    pub position: Vec3,
    /// Body-to-world rotation, world frame.
    pub orientation: Quat,
    /// Motive's tracking-valid flag (params bit 0; always true before NatNet 2.6, which has no flag).
    pub tracking_valid: bool,
    /// Mean marker error in metres, if the bitstream carries it (2.0+).
    pub mean_error: Option<f32>,
}

/// One mocap frame as received (or replayed), with every rigid body Motive sent in it.
#[derive(Clone, Debug, PartialEq)]
pub struct MocapFrame {
    /// Motive's frame counter. Gaps mean lost frames; recordings keep it so replays show them.
    pub frame_number: i32,
    /// The server's own timestamp of the frame in seconds (absent in NatNet 2.5).
    pub source_timestamp: Option<f64>,
    /// Wall-clock time of reception, nanoseconds since the Unix epoch (the MCAP log time).
    pub received_unix_ns: u64,
    /// Server-side latency in seconds (transmit − camera mid-exposure), if the bitstream says.
    pub server_latency: Option<f64>,
    /// Every rigid body in the frame, valid or not, in wire order.
    pub bodies: Vec<RigidBodyPose>,
}

impl MocapFrame {
    /// The body with this id, valid or not.
    pub fn body(&self, id: i32) -> Option<&RigidBodyPose> {
        self.bodies.iter().find(|b| b.id == id)
    }

    /// The bodies that are tracked in this frame.
    pub fn valid_bodies(&self) -> impl Iterator<Item = &RigidBodyPose> {
        self.bodies.iter().filter(|b| b.tracking_valid)
    }
}

/// How a drone names its rigid body in the lab config: by Motive's rigid-body name (from
/// MODELDEF) or by streaming id. Parses from `"id:3"` or `"#3"` (an id) or any other text (a name).
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub enum BodyRef {
    Id(i32),
    Name(String),
}

impl BodyRef {
    pub fn matches(&self, body: &RigidBodyPose) -> bool {
        match self {
            BodyRef::Id(id) => body.id == *id,
            BodyRef::Name(name) => body.name.as_deref() == Some(name.as_str()),
        }
    }
}

/// A body reference that is neither a name nor a well-formed id.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum BodyRefError {
    #[error("rigid body reference is empty: give a Motive rigid-body name or `id:<number>`")]
    Empty,
    #[error("rigid body reference `{0}`: after `id:` expected an integer streaming id")]
    BadId(String),
}

impl FromStr for BodyRef {
    type Err = BodyRefError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let s = s.trim();
        if s.is_empty() {
            return Err(BodyRefError::Empty);
        }
        match s.strip_prefix("id:").or_else(|| s.strip_prefix('#')) {
            Some(digits) => digits
                .trim()
                .parse()
                .map(BodyRef::Id)
                .map_err(|_| BodyRefError::BadId(s.to_owned())),
            None => Ok(BodyRef::Name(s.to_owned())),
        }
    }
}

impl fmt::Display for BodyRef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BodyRef::Id(id) => write!(f, "id:{id}"),
            BodyRef::Name(name) => f.write_str(name),
        }
    }
}

/// A valid pose and when it arrived.
#[derive(Clone, Debug, PartialEq)]
pub struct TrackedPose {
    pub pose: RigidBodyPose,
    pub frame_number: i32,
    /// When the frame carrying it arrived, on the source's [`crate::source::Clock`].
    pub seen_at: Duration,
}

impl TrackedPose {
    /// How old the pose is at `now` (same clock as `seen_at`); zero if `now` is earlier.
    pub fn age(&self, now: Duration) -> Duration {
        now.saturating_sub(self.seen_at)
    }
}

/// The latest *valid* pose of each rigid body, for the flight runtime.
///
/// Each frame replaces the table: a body that is invalid in, or missing from, the newest frame
/// is absent. When frames stop coming, the poses stay but their [`TrackedPose::age`] grows, so
/// the runtime's tracking-loss check sees both kinds of loss.
#[derive(Clone, Debug, Default)]
pub struct PoseTable {
    poses: Vec<TrackedPose>,
    last_frame: Option<(i32, Duration)>,
}

impl PoseTable {
    pub fn new() -> Self {
        Self::default()
    }

    /// Takes in the newest frame, received at `now`.
    pub fn update(&mut self, frame: &MocapFrame, now: Duration) {
        self.poses.clear();
        self.poses.extend(frame.valid_bodies().map(|b| TrackedPose {
            pose: b.clone(),
            frame_number: frame.frame_number,
            seen_at: now,
        }));
        self.last_frame = Some((frame.frame_number, now));
    }

    /// The latest valid pose of the body, if it is tracked.
    pub fn get(&self, body: &BodyRef) -> Option<&TrackedPose> {
        self.poses.iter().find(|p| body.matches(&p.pose))
    }

    /// The body's pose if it is tracked and no older than `max_age` at `now`.
    pub fn fresh(&self, body: &BodyRef, now: Duration, max_age: Duration) -> Option<&TrackedPose> {
        self.get(body).filter(|p| p.age(now) <= max_age)
    }

    /// Every tracked pose of the newest frame.
    pub fn iter(&self) -> impl Iterator<Item = &TrackedPose> {
        self.poses.iter()
    }

    /// Frame number and arrival time of the newest frame.
    pub fn last_frame(&self) -> Option<(i32, Duration)> {
        self.last_frame
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn body(id: i32, name: &str, valid: bool) -> RigidBodyPose {
        RigidBodyPose {
            id,
            name: Some(name.into()),
            position: Vec3::new(id as f64, 0.0, 1.0),
            orientation: Quat::IDENTITY,
            tracking_valid: valid,
            mean_error: None,
        }
    }

    fn frame(n: i32, bodies: Vec<RigidBodyPose>) -> MocapFrame {
        MocapFrame {
            frame_number: n,
            source_timestamp: Some(n as f64 / 100.0),
            received_unix_ns: 0,
            server_latency: None,
            bodies,
        }
    }

    #[test]
    fn body_refs_parse_ids_and_names() {
        assert_eq!("id:3".parse(), Ok(BodyRef::Id(3)));
        assert_eq!("#12".parse(), Ok(BodyRef::Id(12)));
        assert_eq!(" cf1 ".parse(), Ok(BodyRef::Name("cf1".into())));
        assert_eq!("".parse::<BodyRef>(), Err(BodyRefError::Empty));
        assert!(matches!(
            "id:x".parse::<BodyRef>(),
            Err(BodyRefError::BadId(_))
        ));
        assert_eq!(BodyRef::Id(4).to_string().parse(), Ok(BodyRef::Id(4)));
    }

    #[test]
    fn invalid_body_is_absent_not_frozen() {
        let mut table = PoseTable::new();
        let cf1 = BodyRef::Name("cf1".into());
        table.update(
            &frame(1, vec![body(1, "cf1", true), body(2, "cf2", true)]),
            Duration::from_millis(10),
        );
        assert_eq!(table.get(&cf1).map(|p| p.frame_number), Some(1));
        assert!(table.get(&BodyRef::Id(2)).is_some());
        table.update(
            &frame(2, vec![body(1, "cf1", false), body(2, "cf2", true)]),
            Duration::from_millis(20),
        );
        assert_eq!(table.get(&cf1), None);
        assert_eq!(
            table.get(&BodyRef::Id(2)).map(|p| p.seen_at),
            Some(Duration::from_millis(20))
        );
    }

    #[test]
    fn age_grows_when_frames_stop() {
        let mut table = PoseTable::new();
        table.update(
            &frame(1, vec![body(1, "cf1", true)]),
            Duration::from_millis(10),
        );
        let cf1 = BodyRef::Id(1);
        let max = Duration::from_millis(50);
        assert!(table.fresh(&cf1, Duration::from_millis(40), max).is_some());
        assert!(table.fresh(&cf1, Duration::from_millis(61), max).is_none());
        assert_eq!(
            table.get(&cf1).map(|p| p.age(Duration::from_millis(61))),
            Some(Duration::from_millis(51))
        );
    }

    #[test]
    fn yaw_quaternion_rotates_x_to_y() {
        let q = Quat::from_yaw(std::f64::consts::FRAC_PI_2);
        let v = q.rotate(Vec3::new(1.0, 0.0, 0.0));
        assert!((v.x).abs() < 1e-12 && (v.y - 1.0).abs() < 1e-12 && v.z.abs() < 1e-12);
    }
}
