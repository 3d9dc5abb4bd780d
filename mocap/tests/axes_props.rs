//! Property tests of the up-axis conversion: it is a proper rotation, it round-trips, and it
//! turns a Y-up pose into the same physical pose in Z-up coordinates.

use mocap::axes::UpAxis;
use mocap::frame::{Quat, Vec3};
use proptest::prelude::*;

fn vec3() -> impl Strategy<Value = Vec3> {
    (-10.0..10.0f64, -10.0..10.0f64, -10.0..10.0f64).prop_map(|(x, y, z)| Vec3::new(x, y, z))
}

fn unit_quat() -> impl Strategy<Value = Quat> {
    (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64)
        .prop_filter("not near zero", |(x, y, z, w)| {
            x * x + y * y + z * z + w * w > 1e-3
        })
        .prop_map(|(x, y, z, w)| {
            let n = (x * x + y * y + z * z + w * w).sqrt();
            Quat::new(x / n, y / n, z / n, w / n)
        })
}

fn close(a: Vec3, b: Vec3) -> bool {
    (a.x - b.x).abs() < 1e-9 && (a.y - b.y).abs() < 1e-9 && (a.z - b.z).abs() < 1e-9
}

fn dot(a: Vec3, b: Vec3) -> f64 {
    a.x * b.x + a.y * b.y + a.z * b.z
}

fn cross(a: Vec3, b: Vec3) -> Vec3 {
    Vec3::new(
        a.y * b.z - a.z * b.y,
        a.z * b.x - a.x * b.z,
        a.x * b.y - a.y * b.x,
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn round_trips(p in vec3(), q in unit_quat()) {
        for axis in [UpAxis::Y, UpAxis::Z] {
            prop_assert!(close(axis.from_world(axis.to_world(p)), p));
            let back = axis.quat_from_world(axis.quat_to_world(q));
            prop_assert_eq!(back, q);
        }
    }

    #[test]
    fn is_a_proper_rotation(a in vec3(), b in vec3()) {
        let m = |v| UpAxis::Y.to_world(v);
        // Lengths, angles and handedness are kept: a rotation, not a reflection.
        prop_assert!((dot(m(a), m(b)) - dot(a, b)).abs() < 1e-9);
        prop_assert!(close(m(cross(a, b)), cross(m(a), m(b))));
    }

    #[test]
    fn converts_the_physical_rotation(q in unit_quat(), v in vec3()) {
        // Rotating a body-frame vector in Motive's coordinates and then converting is the same
        // as converting both and rotating in ours: the quaternion means the same rotation.
        let axis = UpAxis::Y;
        let motive = axis.to_world(q.rotate(v));
        let ours = axis.quat_to_world(q).rotate(axis.to_world(v));
        prop_assert!(close(motive, ours));
    }
}

#[test]
fn motive_up_is_our_z_and_level_stays_level() {
    assert_eq!(
        UpAxis::Y.to_world(Vec3::new(0.0, 1.0, 0.0)),
        Vec3::new(0.0, 0.0, 1.0)
    );
    assert_eq!(UpAxis::Y.quat_to_world(Quat::IDENTITY), Quat::IDENTITY);
    // A yaw about Motive's y (its up) is a yaw about our z.
    let yaw_y = Quat::new(0.0, 0.5f64.sqrt(), 0.0, 0.5f64.sqrt());
    let q = UpAxis::Y.quat_to_world(yaw_y);
    assert!((q.z - 0.5f64.sqrt()).abs() < 1e-12 && q.x == 0.0 && q.y.abs() < 1e-12);
}
