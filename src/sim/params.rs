//! Physical constants of the simulated Crazyflie 2.1, in one place with their sources, so the
//! model, the mixer and the controller cannot disagree about the airframe.

use serde::{Deserialize, Serialize};

/// Standard gravity, m/s² (the Crazyflie firmware's `GRAVITY_MAGNITUDE` is 9.81; we use the
/// same rounded value so hover thrust matches the firmware's arithmetic).
pub const GRAVITY: f64 = 9.81;

/// The airframe: mass, geometry, inertia and the propulsion limits.
///
/// Sources: Bitcraze platform defaults for the Crazyflie 2.1 (mass with battery, arm length,
/// per-motor thrust range, thrust-to-torque ratio) and the system identification of the
/// Crazyflie 2.0 by J. Förster (ETH Zürich, 2015) for the diagonal inertia, the values the
/// Bitcraze firmware and Crazyswarm use. The numbers are those fixed by this project's issue 4.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CrazyflieParams {
    /// Take-off mass, kg.
    pub mass: f64,
    /// Distance from the centre of mass to each motor axis, m.
    pub arm: f64,
    /// Principal moments of inertia I_x, I_y, I_z, kg·m².
    pub inertia: [f64; 3],
    /// Smallest thrust one motor can give, N (motors do not reverse).
    pub motor_thrust_min: f64,
    /// Largest thrust one motor can give, N.
    pub motor_thrust_max: f64,
    /// Reaction torque per newton of thrust, m (yaw torque = ratio × thrust).
    pub thrust_to_torque: f64,
    /// Gravity, m/s².
    pub gravity: f64,
    /// Radius of the disc the airframe sweeps, m: arm plus half a 45 mm propeller. Anything
    /// closer to an obstacle than this touches it.
    pub body_radius: f64,
}

impl CrazyflieParams {
    /// The Crazyflie 2.1 (see the type's documentation for the sources).
    pub const CRAZYFLIE_2_1: CrazyflieParams = CrazyflieParams {
        mass: 0.029,
        arm: 0.046,
        inertia: [16.57e-6, 16.66e-6, 29.26e-6],
        motor_thrust_min: 0.0,
        motor_thrust_max: 0.12,
        thrust_to_torque: 0.00699,
        gravity: GRAVITY,
        body_radius: 0.046 + 0.0225,
    };

    /// Collective thrust that balances the weight, N.
    pub fn hover_thrust(&self) -> f64 {
        self.mass * self.gravity
    }

    /// Largest collective thrust, N (all four motors at their maximum).
    pub fn max_thrust(&self) -> f64 {
        4.0 * self.motor_thrust_max
    }

    /// Largest vertical acceleration the airframe can produce while level, m/s².
    pub fn max_climb_acceleration(&self) -> f64 {
        self.max_thrust() / self.mass - self.gravity
    }
}

impl Default for CrazyflieParams {
    fn default() -> Self {
        Self::CRAZYFLIE_2_1
    }
}
