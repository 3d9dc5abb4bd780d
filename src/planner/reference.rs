//! The reference flown from a plan: a takeoff to the configured altitude, the planar formation
//! trajectory flown at that altitude, and a landing — sampled at any instant with position,
//! velocity, acceleration and yaw, so the controller (or the flight runtime) can ask at its
//! own rate.
//!
//! The planner's samples are a forward-Euler double integrator (q^(k+1) = q^k + v^k Δt), so
//! their velocity jumps at every sample and their acceleration is a train of steps; flown
//! literally, the polyline would need impulses. The reference is therefore the clamped cubic
//! spline through the sampled *positions* at their times: it passes through every planned
//! point at its planned instant (so flown formation metrics compare like with like), its
//! velocity and acceleration are continuous, and it starts and ends at rest so it joins the
//! hover after takeoff and before landing without a jump in velocity.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::planner::geometry::Vec2;
use crate::planner::trajectory::TrajectorySample;

/// What a controller is asked to track: a point of the reference at one instant, in the
/// world frame, SI units. This is what a full-state setpoint on the radio carries.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DesiredState {
    /// m.
    pub position: Vector3<f64>,
    /// m/s.
    pub velocity: Vector3<f64>,
    /// m/s² (the feed-forward term ẍ_d of eq. 17).
    pub acceleration: Vector3<f64>,
    /// rad.
    pub yaw: f64,
}

impl DesiredState {
    /// Hold `position` at rest with heading `yaw`.
    pub fn hold(position: Vector3<f64>, yaw: f64) -> Self {
        Self {
            position,
            velocity: Vector3::zeros(),
            acceleration: Vector3::zeros(),
            yaw,
        }
    }
}

/// Why a reference could not be built from a trajectory.
#[derive(Debug, Error, PartialEq)]
pub enum ReferenceError {
    #[error("the trajectory has no samples")]
    Empty,
    #[error("trajectory sample {index} is not finite or not later than the one before it")]
    BadSample { index: usize },
    #[error("flight profile: {0}")]
    BadProfile(&'static str),
}

/// The vertical part of a flight and the heading held throughout.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FlightProfile {
    /// Height at which the planar trajectory is flown, m.
    pub altitude: f64,
    /// Floor height, where each drone starts and lands, m.
    pub floor: f64,
    /// Duration of the climb from the floor to `altitude`, s.
    pub takeoff_duration: f64,
    /// Hover at the start after takeoff, and at the goal before landing, s.
    pub hover_duration: f64,
    /// Duration of the descent to the floor, s.
    pub landing_duration: f64,
    /// Heading held by every drone, rad.
    pub yaw: f64,
}

impl Default for FlightProfile {
    fn default() -> Self {
        Self {
            altitude: 1.0,
            floor: 0.0,
            takeoff_duration: 2.5,
            hover_duration: 1.0,
            landing_duration: 2.5,
            yaw: 0.0,
        }
    }
}

impl FlightProfile {
    fn validate(&self) -> Result<(), ReferenceError> {
        let finite = [
            self.altitude,
            self.floor,
            self.takeoff_duration,
            self.hover_duration,
            self.landing_duration,
            self.yaw,
        ]
        .iter()
        .all(|x| x.is_finite());
        if !finite {
            return Err(ReferenceError::BadProfile("every value must be finite"));
        }
        if self.altitude <= self.floor {
            return Err(ReferenceError::BadProfile(
                "altitude must be above the floor",
            ));
        }
        if self.takeoff_duration <= 0.0 || self.landing_duration <= 0.0 {
            return Err(ReferenceError::BadProfile(
                "takeoff and landing durations must be positive",
            ));
        }
        if self.hover_duration < 0.0 {
            return Err(ReferenceError::BadProfile(
                "hover duration must not be negative",
            ));
        }
        Ok(())
    }
}

/// A clamped cubic spline through (t_i, y_i) with given end slopes.
#[derive(Debug, Clone, PartialEq)]
pub struct CubicSpline {
    t: Vec<f64>,
    y: Vec<f64>,
    /// Per segment i, the polynomial y_i + b τ + c τ² + d τ³ in τ = t − t_i.
    coeffs: Vec<[f64; 3]>,
    /// The knot spacing when it is uniform (the planner's Δt), for direct indexing.
    uniform: Option<f64>,
}

impl CubicSpline {
    /// The spline through `(t[i], y[i])` with slopes `d0` and `dn` at the ends. `t` must be
    /// strictly increasing and as long as `y` (checked by the caller).
    pub fn clamped(t: Vec<f64>, y: Vec<f64>, d0: f64, dn: f64) -> Self {
        let n = t.len();
        if n < 2 {
            return Self {
                t,
                y,
                coeffs: Vec::new(),
                uniform: None,
            };
        }
        let h: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
        // Second derivatives M_i at the knots from the tridiagonal system
        // a_i M_(i−1) + b_i M_i + c_i M_(i+1) = r_i, solved by the Thomas algorithm
        // (diagonally dominant, so no pivoting is needed).
        let mut a = vec![0.0; n];
        let mut b = vec![0.0; n];
        let mut c = vec![0.0; n];
        let mut r = vec![0.0; n];
        b[0] = 2.0 * h[0];
        c[0] = h[0];
        r[0] = 6.0 * ((y[1] - y[0]) / h[0] - d0);
        for i in 1..n - 1 {
            a[i] = h[i - 1];
            b[i] = 2.0 * (h[i - 1] + h[i]);
            c[i] = h[i];
            r[i] = 6.0 * ((y[i + 1] - y[i]) / h[i] - (y[i] - y[i - 1]) / h[i - 1]);
        }
        a[n - 1] = h[n - 2];
        b[n - 1] = 2.0 * h[n - 2];
        r[n - 1] = 6.0 * (dn - (y[n - 1] - y[n - 2]) / h[n - 2]);
        for i in 1..n {
            let w = a[i] / b[i - 1];
            b[i] -= w * c[i - 1];
            r[i] -= w * r[i - 1];
        }
        let mut m = vec![0.0; n];
        m[n - 1] = r[n - 1] / b[n - 1];
        for i in (0..n - 1).rev() {
            m[i] = (r[i] - c[i] * m[i + 1]) / b[i];
        }
        let coeffs = (0..n - 1)
            .map(|i| {
                let slope = (y[i + 1] - y[i]) / h[i] - h[i] * (2.0 * m[i] + m[i + 1]) / 6.0;
                [slope, m[i] / 2.0, (m[i + 1] - m[i]) / (6.0 * h[i])]
            })
            .collect();
        let uniform = h
            .iter()
            .all(|&hi| (hi - h[0]).abs() <= 1e-9 * h[0])
            .then_some(h[0]);
        Self {
            t,
            y,
            coeffs,
            uniform,
        }
    }

    /// Per segment [t_i, t_(i+1)], a bound on how far the spline strays from the straight
    /// line between its two knots (at the same instant): the difference vanishes at both
    /// knots and its second derivative is the spline's, which is linear between M_i and
    /// M_(i+1), so |s(t) − ℓ(t)| ≤ τ(h − τ)/2 · max(|M_i|, |M_(i+1)|) ≤ h²/8 · max(…).
    pub fn deviation_bounds(&self) -> Vec<f64> {
        self.coeffs
            .iter()
            .zip(self.t.windows(2))
            .map(|(&[_, c, d], w)| {
                let h = w[1] - w[0];
                let (m0, m1) = (2.0 * c, 2.0 * c + 6.0 * d * h);
                h * h / 8.0 * m0.abs().max(m1.abs())
            })
            .collect()
    }

    /// Value, first and second derivative at `t`; outside the knots the end value is held (at
    /// rest).
    pub fn eval(&self, t: f64) -> (f64, f64, f64) {
        let n = self.t.len();
        if n == 0 {
            return (0.0, 0.0, 0.0);
        }
        if n == 1 || t < self.t[0] {
            return (self.y[0], 0.0, 0.0);
        }
        if t > self.t[n - 1] {
            return (self.y[n - 1], 0.0, 0.0);
        }
        // The segment [t_i, t_(i+1)] holding t.
        let i = match self.uniform {
            Some(h) => (((t - self.t[0]) / h) as usize).min(n - 2),
            None => self.t.partition_point(|&ti| ti <= t).clamp(1, n - 1) - 1,
        };
        let tau = t - self.t[i];
        let [b, c, d] = self.coeffs[i];
        let value = self.y[i] + tau * (b + tau * (c + tau * d));
        let slope = b + tau * (2.0 * c + tau * 3.0 * d);
        let curvature = 2.0 * c + tau * 6.0 * d;
        (value, slope, curvature)
    }
}

/// [`Reference::deviation_bounds`] of a trajectory through planar `positions` sampled every
/// `dt` from rest to rest, without building the reference: what the optimizer checks its
/// flight margin against between rounds.
pub fn deviation_bounds_of(positions: &[Vec2], dt: f64) -> Vec<f64> {
    if positions.len() < 2 {
        return Vec::new();
    }
    let t: Vec<f64> = (0..positions.len()).map(|k| k as f64 * dt).collect();
    let axis = |d: usize| {
        CubicSpline::clamped(
            t.clone(),
            positions.iter().map(|p| p[d]).collect(),
            0.0,
            0.0,
        )
        .deviation_bounds()
    };
    combined(axis(0), axis(1))
}

/// Per interval, the two axes' deviation bounds as one distance.
fn combined(x: Vec<f64>, y: Vec<f64>) -> Vec<f64> {
    x.into_iter().zip(y).map(|(ex, ey)| ex.hypot(ey)).collect()
}

/// Minimum-jerk blend 10τ³ − 15τ⁴ + 6τ⁵ from 0 to 1 over `duration`: value, rate, accel.
fn min_jerk(t: f64, duration: f64) -> (f64, f64, f64) {
    let tau = (t / duration).clamp(0.0, 1.0);
    let t2 = tau * tau;
    let t3 = t2 * tau;
    let value = t3 * (10.0 - 15.0 * tau + 6.0 * t2);
    let rate = 30.0 * t2 * (1.0 - tau) * (1.0 - tau) / duration;
    let accel = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / (duration * duration);
    (value, rate, accel)
}

/// The part of the flight an instant falls in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    Takeoff,
    Hover,
    Formation,
    Landing,
    Landed,
}

/// One drone's whole reference: takeoff, hover, the planned trajectory, hover, landing.
#[derive(Debug, Clone, PartialEq)]
pub struct Reference {
    profile: FlightProfile,
    x: CubicSpline,
    y: CubicSpline,
    start: [f64; 2],
    goal: [f64; 2],
    /// Time of the first trajectory sample (the plan's clock).
    plan_t0: f64,
    /// Duration of the planned trajectory, s.
    plan_duration: f64,
}

impl Reference {
    /// The reference for one drone's planned trajectory.
    pub fn new(
        samples: &[TrajectorySample],
        profile: FlightProfile,
    ) -> Result<Self, ReferenceError> {
        profile.validate()?;
        let first = samples.first().ok_or(ReferenceError::Empty)?;
        for (index, s) in samples.iter().enumerate() {
            let finite = s.t.is_finite() && s.p.iter().all(|x| x.is_finite());
            let later = index == 0 || s.t > samples[index - 1].t;
            if !finite || !later {
                return Err(ReferenceError::BadSample { index });
            }
        }
        let last = samples[samples.len() - 1];
        let t: Vec<f64> = samples.iter().map(|s| s.t).collect();
        let xs = samples.iter().map(|s| s.p[0]).collect();
        let ys = samples.iter().map(|s| s.p[1]).collect();
        Ok(Self {
            profile,
            x: CubicSpline::clamped(t.clone(), xs, 0.0, 0.0),
            y: CubicSpline::clamped(t, ys, 0.0, 0.0),
            start: first.p,
            goal: last.p,
            plan_t0: first.t,
            plan_duration: last.t - first.t,
        })
    }

    /// Per interval [k, k+1] of the planned trajectory, a bound on the distance between
    /// the flown (spline) position and the planned straight segment's position at the same
    /// instant, m: the per-axis bounds of [`CubicSpline::deviation_bounds`] combined.
    /// Anything the segments keep — clearance, separation — the flown curve keeps less at
    /// most this much (twice, for a pair).
    pub fn deviation_bounds(&self) -> Vec<f64> {
        combined(self.x.deviation_bounds(), self.y.deviation_bounds())
    }

    pub fn profile(&self) -> &FlightProfile {
        &self.profile
    }

    /// Where the drone stands before takeoff (on the floor under the first sample).
    pub fn initial_position(&self) -> Vector3<f64> {
        Vector3::new(self.start[0], self.start[1], self.profile.floor)
    }

    /// Flight time at which the planned trajectory starts.
    pub fn formation_start(&self) -> f64 {
        self.profile.takeoff_duration + self.profile.hover_duration
    }

    /// Flight time at which the planned trajectory ends.
    pub fn formation_end(&self) -> f64 {
        self.formation_start() + self.plan_duration
    }

    /// Flight time at which the landing ends.
    pub fn duration(&self) -> f64 {
        self.formation_end() + self.profile.hover_duration + self.profile.landing_duration
    }

    /// The flight time at which the plan's clock reads `plan_t`.
    pub fn flight_time_of(&self, plan_t: f64) -> f64 {
        self.formation_start() + (plan_t - self.plan_t0)
    }

    pub fn phase(&self, t: f64) -> Phase {
        let p = &self.profile;
        if t < p.takeoff_duration {
            Phase::Takeoff
        } else if t < self.formation_start() {
            Phase::Hover
        } else if t < self.formation_end() {
            Phase::Formation
        } else if t < self.formation_end() + p.hover_duration {
            Phase::Hover
        } else if t < self.duration() {
            Phase::Landing
        } else {
            Phase::Landed
        }
    }

    /// The setpoint at flight time `t` (s from the start of the takeoff).
    pub fn sample(&self, t: f64) -> DesiredState {
        let p = &self.profile;
        let climb = p.altitude - p.floor;
        let landing_start = self.formation_end() + p.hover_duration;
        let (xy, vxy, axy) = if t < self.formation_start() {
            (self.start, [0.0; 2], [0.0; 2])
        } else if t >= self.formation_end() {
            (self.goal, [0.0; 2], [0.0; 2])
        } else {
            let tp = self.plan_t0 + (t - self.formation_start());
            let (x, vx, ax) = self.x.eval(tp);
            let (y, vy, ay) = self.y.eval(tp);
            ([x, y], [vx, vy], [ax, ay])
        };
        let (z, vz, az) = if t < p.takeoff_duration {
            let (s, ds, dds) = min_jerk(t, p.takeoff_duration);
            (p.floor + climb * s, climb * ds, climb * dds)
        } else if t < landing_start {
            (p.altitude, 0.0, 0.0)
        } else {
            let (s, ds, dds) = min_jerk(t - landing_start, p.landing_duration);
            (p.altitude - climb * s, -climb * ds, -climb * dds)
        };
        DesiredState {
            position: Vector3::new(xy[0], xy[1], z),
            velocity: Vector3::new(vxy[0], vxy[1], vz),
            acceleration: Vector3::new(axy[0], axy[1], az),
            yaw: p.yaw,
        }
    }
}
