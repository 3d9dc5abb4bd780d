//! The up-axis convention at the crate boundary: Motive streams Y-up unless told otherwise,
//! and everything above this crate is Z-up.
//!
//! The Y-up → Z-up map is the right-handed rotation of +90° about x: (x, y, z) → (x, −z, y).
//! Quaternions get the same rotation *on both sides* (q' = r q r⁻¹), which rotates their vector
//! part the same way: (qx, qy, qz, qw) → (qx, −qz, qy, qw). Conjugating rather than only
//! pre-multiplying matters: Motive's rigid-body frame is Y-up too, so a drone created level in
//! Motive must still read as level (identity) in our world.

use std::fmt;
use std::str::FromStr;

use crate::frame::{MocapFrame, Quat, RigidBodyPose, Vec3};

/// Which axis points up in the coordinates the server streams.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum UpAxis {
    /// Motive's default: y up. Converted to Z-up on the way in.
    #[default]
    Y,
    /// Motive's "Up Axis: Z" setting (what Crazyswarm asks for): passed through.
    Z,
}

impl UpAxis {
    /// Server coordinates → world (Z-up).
    pub fn to_world(self, p: Vec3) -> Vec3 {
        match self {
            UpAxis::Y => Vec3::new(p.x, -p.z, p.y),
            UpAxis::Z => p,
        }
    }

    /// World (Z-up) → server coordinates; the inverse of [`UpAxis::to_world`].
    pub fn from_world(self, p: Vec3) -> Vec3 {
        match self {
            UpAxis::Y => Vec3::new(p.x, p.z, -p.y),
            UpAxis::Z => p,
        }
    }

    /// Server orientation → world orientation.
    pub fn quat_to_world(self, q: Quat) -> Quat {
        let v = self.to_world(Vec3::new(q.x, q.y, q.z));
        Quat::new(v.x, v.y, v.z, q.w)
    }

    /// World orientation → server orientation.
    pub fn quat_from_world(self, q: Quat) -> Quat {
        let v = self.from_world(Vec3::new(q.x, q.y, q.z));
        Quat::new(v.x, v.y, v.z, q.w)
    }

    /// Converts a whole body from server coordinates to world, in place.
    pub fn body_to_world(self, body: &mut RigidBodyPose) {
        body.position = self.to_world(body.position);
        body.orientation = self.quat_to_world(body.orientation);
    }

    /// Converts a whole body from world to server coordinates, in place.
    pub fn body_from_world(self, body: &mut RigidBodyPose) {
        body.position = self.from_world(body.position);
        body.orientation = self.quat_from_world(body.orientation);
    }

    /// Converts every body of a frame from server coordinates to world.
    pub fn frame_to_world(self, frame: &mut MocapFrame) {
        frame.bodies.iter_mut().for_each(|b| self.body_to_world(b));
    }

    pub fn name(self) -> &'static str {
        match self {
            UpAxis::Y => "y",
            UpAxis::Z => "z",
        }
    }
}

impl fmt::Display for UpAxis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}-up", self.name())
    }
}

/// An up-axis setting that is neither `y` nor `z`.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
#[error("up axis `{0}`: expected `y` (Motive's default) or `z`")]
pub struct UpAxisError(String);

impl FromStr for UpAxis {
    type Err = UpAxisError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "y" | "y-up" | "y_up" => Ok(UpAxis::Y),
            "z" | "z-up" | "z_up" => Ok(UpAxis::Z),
            _ => Err(UpAxisError(s.to_owned())),
        }
    }
}

/// The connect-time check that the up axis is configured right: a body known to rest on the
/// floor or hover at a known height must come out with that height as its world z.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum AxisCheckError {
    #[error(
        "rigid body {body}: world z is {z:.3} m but it should be {expected:.3} ± {tolerance:.3} m \
         with up axis {configured}; {hint}"
    )]
    HeightNotOnZ {
        body: String,
        z: f64,
        expected: f64,
        tolerance: f64,
        configured: UpAxis,
        hint: String,
    },
}

/// Checks that `body` (already converted to world with `configured`) is at `expected_height`
/// within `tolerance` metres, and if not, says which setting would have put it there.
pub fn check_height(
    body: &RigidBodyPose,
    configured: UpAxis,
    expected_height: f64,
    tolerance: f64,
) -> Result<(), AxisCheckError> {
    let z = body.position.z;
    if (z - expected_height).abs() <= tolerance {
        return Ok(());
    }
    let wire = configured.from_world(body.position);
    let hint = [UpAxis::Y, UpAxis::Z]
        .into_iter()
        .filter(|&other| other != configured)
        .find(|other| (other.to_world(wire).z - expected_height).abs() <= tolerance)
        .map(|other| format!("with up axis {other} it would be; set the mocap up axis to `{}`", other.name()))
        .unwrap_or_else(|| {
            "no up-axis setting explains it: is the body where you think, and is Motive's ground plane set?"
                .to_owned()
        });
    Err(AxisCheckError::HeightNotOnZ {
        body: body
            .name
            .as_deref()
            .map(str::to_owned)
            .unwrap_or_else(|| format!("id {}", body.id)),
        z,
        expected: expected_height,
        tolerance,
        configured,
        hint,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn resting(position: Vec3) -> RigidBodyPose {
        RigidBodyPose {
            id: 1,
            name: Some("cf1".into()),
            position,
            orientation: Quat::IDENTITY,
            tracking_valid: true,
            mean_error: None,
        }
    }

    #[test]
    fn y_up_height_becomes_z() {
        // The fixture's RaceQuad: height 1.4471 m on Motive's y.
        let p = UpAxis::Y.to_world(Vec3::new(0.1744, 1.4471, -0.7343));
        assert_eq!(p, Vec3::new(0.1744, 0.7343, 1.4471));
    }

    #[test]
    fn check_height_diagnoses_wrong_axis() {
        let wire = Vec3::new(0.5, 0.05, -1.8); // on the floor, Y-up
        let right = resting(UpAxis::Y.to_world(wire));
        assert_eq!(check_height(&right, UpAxis::Y, 0.05, 0.1), Ok(()));
        let wrong = resting(UpAxis::Z.to_world(wire));
        let err = check_height(&wrong, UpAxis::Z, 0.05, 0.1).unwrap_err();
        assert!(
            err.to_string().contains("set the mocap up axis to `y`"),
            "{err}"
        );
        let nowhere = resting(Vec3::new(0.0, 3.0, 3.0));
        let err = check_height(&nowhere, UpAxis::Z, 0.05, 0.1).unwrap_err();
        assert!(err.to_string().contains("no up-axis setting"), "{err}");
    }

    #[test]
    fn parses_settings() {
        assert_eq!("Y".parse(), Ok(UpAxis::Y));
        assert_eq!("z-up".parse(), Ok(UpAxis::Z));
        assert!("x".parse::<UpAxis>().is_err());
    }
}
