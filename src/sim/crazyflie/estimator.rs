//! The state estimate the controller flies on: a stand-in for the firmware's Kalman filter
//! (`stabilizer.estimator` = 2) fed by external positions and poses from the ground station.
//!
//! What is modelled: per axis, a two-state (position, velocity) Kalman filter predicted at
//! 1 kHz from a simulated accelerometer — the true acceleration plus a constant bias drawn
//! from the seed and white noise — and corrected by every external position with the
//! firmware's default `extPosStdDev` (1 cm). Without external positions the estimate dead-
//! reckons: it drifts (quadratically, from the bias) and its variance grows, which the log
//! exposes as `kalman.varPX/Y/Z`, as on the real filter. What is not: the attitude estimate
//! is taken from the model (the IMU keeps roll and pitch well observed; the orientation of
//! an external pose is accepted and not used), and the firmware's reset of a filter that
//! runs out of bounds.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::sim::quadrotor::{PositionNoise, QuadState};

/// Sensor and filter constants.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorConfig {
    /// Standard deviation of the accelerometer bias drawn per axis from the seed, m/s².
    pub accel_bias_std: f64,
    /// Accelerometer white noise per 1 kHz sample, m/s².
    pub accel_noise_std: f64,
    /// Process noise of the filter on the acceleration, m/s² (the firmware's
    /// `procNoiseAcc_xy` = 0.5 and `procNoiseAcc_z` = 1.0).
    pub process_noise: [f64; 3],
    /// Standard deviation the filter assumes for an external position, m (`extPosStdDev`).
    pub position_std: f64,
    /// Initial standard deviation of the position estimate, m.
    pub initial_position_std: f64,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        Self {
            accel_bias_std: 0.02,
            accel_noise_std: 0.05,
            process_noise: [0.5, 0.5, 1.0],
            position_std: 0.01,
            initial_position_std: 0.01,
        }
    }
}

/// One axis: position, velocity and their covariance.
#[derive(Debug, Clone, Copy, PartialEq)]
struct AxisFilter {
    p: f64,
    v: f64,
    pp: f64,
    pv: f64,
    vv: f64,
}

impl AxisFilter {
    fn predict(&mut self, a: f64, q: f64, dt: f64) {
        self.p += self.v * dt + 0.5 * a * dt * dt;
        self.v += a * dt;
        let dt2 = dt * dt;
        self.pp += 2.0 * dt * self.pv + dt2 * self.vv + q * dt2 * dt2 / 4.0;
        self.pv += dt * self.vv + q * dt2 * dt / 2.0;
        self.vv += q * dt2;
    }

    fn correct(&mut self, z: f64, r: f64) {
        let s = self.pp + r;
        let (k0, k1) = (self.pp / s, self.pv / s);
        let y = z - self.p;
        self.p += k0 * y;
        self.v += k1 * y;
        let (pp, pv) = (self.pp, self.pv);
        self.pp = (1.0 - k0) * pp;
        self.pv = (1.0 - k0) * pv;
        self.vv -= k1 * pv;
    }
}

/// The estimator of one simulated Crazyflie.
#[derive(Debug, Clone)]
pub struct Estimator {
    config: EstimatorConfig,
    axes: [AxisFilter; 3],
    bias: Vector3<f64>,
    noise: PositionNoise,
}

impl Estimator {
    /// Starts at the true initial position, at rest (as after `kalman.initialX/Y/Z` are set
    /// and the filter is reset before a flight).
    pub fn new(config: EstimatorConfig, initial: &QuadState, seed: u64) -> Self {
        let mut bias_draw = PositionNoise::new(config.accel_bias_std, seed ^ 0xB1A5);
        let bias = bias_draw.corrupt(&Vector3::zeros());
        let var = config.initial_position_std.powi(2);
        let axis = |i: usize| AxisFilter {
            p: initial.position[i],
            v: initial.velocity[i],
            pp: var,
            pv: 0.0,
            vv: 1e-4,
        };
        Self {
            config,
            axes: [axis(0), axis(1), axis(2)],
            bias,
            noise: PositionNoise::new(config.accel_noise_std, seed ^ 0xACCE),
        }
    }

    /// One prediction over `dt` from the true world-frame acceleration (what the IMU sees,
    /// gravity removed).
    pub fn predict(&mut self, true_acceleration: &Vector3<f64>, dt: f64) {
        let measured = self.noise.corrupt(&(true_acceleration + self.bias));
        for (i, axis) in self.axes.iter_mut().enumerate() {
            let q = self.config.process_noise[i].powi(2);
            axis.predict(measured[i], q, dt);
        }
    }

    /// An external position (or the position of an external pose).
    pub fn correct_position(&mut self, position: &Vector3<f64>) {
        let r = self.config.position_std.powi(2);
        for (i, axis) in self.axes.iter_mut().enumerate() {
            axis.correct(position[i], r);
        }
    }

    pub fn position(&self) -> Vector3<f64> {
        Vector3::new(self.axes[0].p, self.axes[1].p, self.axes[2].p)
    }

    pub fn velocity(&self) -> Vector3<f64> {
        Vector3::new(self.axes[0].v, self.axes[1].v, self.axes[2].v)
    }

    /// Position variances, m² (`kalman.varPX/Y/Z`).
    pub fn position_variance(&self) -> Vector3<f64> {
        Vector3::new(self.axes[0].pp, self.axes[1].pp, self.axes[2].pp)
    }

    /// The estimate the controller acts on: estimated position and velocity, attitude and
    /// rates from `truth` (see the module doc).
    pub fn estimate(&self, truth: &QuadState) -> QuadState {
        QuadState {
            position: self.position(),
            velocity: self.velocity(),
            ..*truth
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn measurements_pull_the_estimate_and_shrink_the_variance() {
        let start = QuadState::at_rest(Vector3::zeros(), 0.0);
        let mut e = Estimator::new(EstimatorConfig::default(), &start, 1);
        for _ in 0..1000 {
            e.predict(&Vector3::zeros(), 1e-3);
        }
        let grown = e.position_variance().x;
        for _ in 0..50 {
            e.correct_position(&Vector3::new(0.2, 0.0, 0.0));
        }
        assert!((e.position().x - 0.2).abs() < 5e-3);
        assert!(e.position_variance().x < grown);
    }
}
