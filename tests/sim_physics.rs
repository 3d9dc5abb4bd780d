//! Physics sanity of the quadrotor model (eqs. 1a–1f), the mixer and the integrator.

use formation_gs::sim::params::CrazyflieParams;
use formation_gs::sim::quadrotor::{
    PositionNoise, QuadState, Quadrotor, Wrench, mix, motors_to_wrench,
};
use nalgebra::Vector3;
use proptest::prelude::*;

const CF: CrazyflieParams = CrazyflieParams::CRAZYFLIE_2_1;
const DT: f64 = 1e-3;

fn free(position: [f64; 3]) -> Quadrotor {
    Quadrotor::in_free_space(CF, QuadState::at_rest(Vector3::from(position), 0.0))
}

#[test]
fn hover_with_weight_balancing_thrust_holds() {
    let mut q = free([1.0, -2.0, 1.5]);
    let per_motor = CF.hover_thrust() / 4.0;
    for _ in 0..10_000 {
        assert!(!q.step_motors([per_motor; 4], DT));
    }
    let s = q.state;
    assert!(
        (s.position - Vector3::new(1.0, -2.0, 1.5)).norm() < 1e-9,
        "{s:?}"
    );
    assert!(s.velocity.norm() < 1e-9);
    assert!(s.attitude.norm() < 1e-12 && s.attitude_rate.norm() < 1e-12);
    assert!((q.time() - 10.0).abs() < 1e-9);
}

#[test]
fn hover_wrench_through_the_mixer_gives_equal_motors() {
    let (f, saturated) = mix(
        &CF,
        &Wrench {
            thrust: CF.hover_thrust(),
            torque: Vector3::zeros(),
        },
    );
    assert!(!saturated);
    for fi in f {
        assert!((fi - CF.hover_thrust() / 4.0).abs() < 1e-15);
    }
}

#[test]
fn free_fall_matches_g_and_conserves_energy_and_horizontal_momentum() {
    let mut q = free([0.0, 0.0, 100.0]);
    q.state.velocity = Vector3::new(0.7, -0.3, 2.0);
    let energy = |s: &QuadState| {
        0.5 * CF.mass * s.velocity.norm_squared() + CF.mass * CF.gravity * s.position.z
    };
    let e0 = energy(&q.state);
    let t = 3.0;
    for _ in 0..3000 {
        q.step_motors([0.0; 4], DT);
    }
    let s = q.state;
    let g = CF.gravity;
    assert!(
        (s.position.z - (100.0 + 2.0 * t - 0.5 * g * t * t)).abs() < 1e-9,
        "{s:?}"
    );
    assert!((s.velocity.z - (2.0 - g * t)).abs() < 1e-9);
    assert!((s.velocity.x - 0.7).abs() < 1e-12 && (s.velocity.y + 0.3).abs() < 1e-12);
    assert!((s.position.x - 0.7 * t).abs() < 1e-9 && (s.position.y + 0.3 * t).abs() < 1e-9);
    assert!((energy(&s) - e0).abs() < 1e-9 * e0.abs());
}

#[test]
fn pure_yaw_torque_turns_without_translating() {
    let mut q = free([0.0, 0.0, 1.0]);
    let tau_z = 2e-5;
    let w = Wrench {
        thrust: CF.hover_thrust(),
        torque: Vector3::new(0.0, 0.0, tau_z),
    };
    let t = 2.0;
    for _ in 0..2000 {
        assert!(!q.step_wrench(&w, DT));
    }
    let s = q.state;
    assert!(
        (s.position - Vector3::new(0.0, 0.0, 1.0)).norm() < 1e-12,
        "{s:?}"
    );
    assert!(s.velocity.norm() < 1e-12);
    assert!(s.attitude.x.abs() < 1e-15 && s.attitude.y.abs() < 1e-15);
    let alpha = tau_z / CF.inertia[2];
    assert!((s.attitude.z - 0.5 * alpha * t * t).abs() < 1e-9);
    assert!((s.attitude_rate.z - alpha * t).abs() < 1e-9);
}

#[test]
fn torque_free_rotation_conserves_kinetic_energy_and_angular_momentum() {
    // With τ = 0, (1d–1f) are Euler's equations: ½ Σ I ω² and Σ (I ω)² are invariants.
    let mut q = free([0.0, 0.0, 0.0]);
    q.state.attitude_rate = Vector3::new(1.0, -2.0, 3.0);
    let [ix, iy, iz] = CF.inertia;
    let ke = |r: &Vector3<f64>| 0.5 * (ix * r.x * r.x + iy * r.y * r.y + iz * r.z * r.z);
    let l2 = |r: &Vector3<f64>| (ix * r.x).powi(2) + (iy * r.y).powi(2) + (iz * r.z).powi(2);
    let (k0, l0) = (ke(&q.state.attitude_rate), l2(&q.state.attitude_rate));
    for _ in 0..5000 {
        q.step_motors([0.0; 4], DT);
    }
    let r = q.state.attitude_rate;
    assert!((ke(&r) - k0).abs() < 1e-9 * k0, "{} vs {k0}", ke(&r));
    assert!((l2(&r) - l0).abs() < 1e-9 * l0);
    // The rates did change (the intermediate axis exchanges energy), so this is not vacuous.
    assert!((r - Vector3::new(1.0, -2.0, 3.0)).norm() > 1e-3);
}

#[test]
fn tilted_thrust_accelerates_as_eq_1() {
    // Rolled by φ and held there (no rates, no torque): ÿ = −sin φ F/m, z̈ = cos φ F/m − g.
    let phi: f64 = 0.2;
    let mut q = free([0.0, 0.0, 10.0]);
    q.state.attitude.x = phi;
    let thrust = CF.hover_thrust() / phi.cos();
    let w = Wrench {
        thrust,
        torque: Vector3::zeros(),
    };
    for _ in 0..1000 {
        q.step_wrench(&w, DT);
    }
    let ay = -phi.sin() * thrust / CF.mass;
    assert!(
        (q.state.position.y - 0.5 * ay).abs() < 1e-9,
        "{:?}",
        q.state
    );
    assert!((q.state.position.z - 10.0).abs() < 1e-9);
    assert!(q.state.position.x.abs() < 1e-12);
}

#[test]
fn floor_holds_a_drone_with_motors_off() {
    let mut q = Quadrotor::new(CF, QuadState::at_rest(Vector3::zeros(), 0.0));
    for _ in 0..1000 {
        q.step_motors([0.0; 4], DT);
    }
    assert_eq!(q.state.position, Vector3::zeros());
    assert_eq!(q.state.velocity, Vector3::zeros());
}

#[test]
fn impossible_motor_commands_are_saturated_not_propagated() {
    let mut q = free([0.0, 0.0, 1.0]);
    assert!(q.step_motors([f64::NAN, f64::INFINITY, -1.0, 5.0], DT));
    assert_eq!(q.motors(), [0.0, 0.0, 0.0, CF.motor_thrust_max]);
    assert!(q.state.is_finite());
}

#[test]
fn position_noise_is_seeded_and_has_the_configured_spread() {
    let make = |seed| free([1.0, 2.0, 3.0]).with_position_noise(PositionNoise::new(0.001, seed));
    let (mut a, mut b, mut c) = (make(7), make(7), make(8));
    let mut sum = 0.0;
    let mut sum_sq = 0.0;
    let n = 20_000;
    for _ in 0..n {
        let pa = a.measured_position();
        assert_eq!(pa, b.measured_position());
        assert_ne!(pa, c.measured_position());
        let dx = pa.x - 1.0;
        sum += dx;
        sum_sq += dx * dx;
    }
    let mean = sum / n as f64;
    let std = (sum_sq / n as f64 - mean * mean).sqrt();
    assert!(mean.abs() < 5e-5, "mean {mean}");
    assert!((std - 0.001).abs() < 5e-5, "std {std}");
    // The truth is untouched by measuring it.
    assert_eq!(a.state.position, Vector3::new(1.0, 2.0, 3.0));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn mixer_round_trips_every_feasible_wrench(f in prop::array::uniform4(0.0..0.12f64)) {
        let w = motors_to_wrench(&CF, &f);
        let (back, saturated) = mix(&CF, &w);
        prop_assert!(!saturated || f.iter().any(|&x| !(1e-12..=0.12 - 1e-12).contains(&x)));
        for (a, b) in back.iter().zip(f) {
            prop_assert!((a - b).abs() < 1e-12, "{back:?} vs {f:?}");
        }
    }

    #[test]
    fn mixer_output_is_always_within_the_motor_range(
        thrust in prop_oneof![-10.0..10.0f64, Just(f64::NAN), Just(f64::INFINITY)],
        tx in -1.0..1.0f64, ty in -1.0..1.0f64, tz in -1.0..1.0f64,
    ) {
        let (f, _) = mix(&CF, &Wrench { thrust, torque: Vector3::new(tx, ty, tz) });
        for fi in f {
            prop_assert!(fi.is_finite() && (0.0..=0.12).contains(&fi), "{f:?}");
        }
    }

    #[test]
    fn mixer_keeps_torque_when_one_motor_would_exceed_the_maximum(
        tx in -0.002..0.002f64, ty in -0.002..0.002f64,
    ) {
        // Thrust near the top with a roll/pitch request: lowering all motors keeps the
        // torques exact as long as nothing hits the floor of the range.
        let w = Wrench { thrust: 0.46, torque: Vector3::new(tx, ty, 0.0) };
        let (f, _) = mix(&CF, &w);
        if f.iter().all(|&x| x > 1e-12) {
            let back = motors_to_wrench(&CF, &f);
            prop_assert!((back.torque - w.torque).norm() < 1e-12);
            prop_assert!(back.thrust <= w.thrust + 1e-12);
        }
    }
}
