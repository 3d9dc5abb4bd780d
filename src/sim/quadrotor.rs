//! The quadrotor model of the paper's section 2 (eqs. 1a–1f) with Crazyflie 2.1 parameters:
//! state, an X-configuration mixer that saturates each motor, and a fixed-step RK4 integrator.
//!
//! A [`Quadrotor`] is plain data (no globals, no shared state), so any number of them can be
//! stepped side by side; with the same seed and the same inputs it always produces the same
//! trajectory. It knows nothing of controllers: it is stepped with motor forces
//! ([`Quadrotor::step_motors`]) or with a collective thrust and body torques
//! ([`Quadrotor::step_wrench`]), which go through the mixer first.

use nalgebra::Vector3;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::params::CrazyflieParams;

/// Position, velocity, attitude and attitude rate in the Z-up world frame.
///
/// The attitude is (φ roll, θ pitch, ψ yaw) in the Z-Y-X convention of eqs. (1a–1c); as in the
/// paper's (1d–1f), the attitude rates are the Euler-angle rates (φ̇, θ̇, ψ̇), which is the
/// model the sliding-mode controller was designed on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QuadState {
    /// m.
    pub position: Vector3<f64>,
    /// m/s.
    pub velocity: Vector3<f64>,
    /// (φ, θ, ψ), rad.
    pub attitude: Vector3<f64>,
    /// (φ̇, θ̇, ψ̇), rad/s.
    pub attitude_rate: Vector3<f64>,
}

impl QuadState {
    /// At rest, level, at `position`, with yaw `yaw`.
    pub fn at_rest(position: Vector3<f64>, yaw: f64) -> Self {
        Self {
            position,
            velocity: Vector3::zeros(),
            attitude: Vector3::new(0.0, 0.0, yaw),
            attitude_rate: Vector3::zeros(),
        }
    }

    /// Whether every component is a finite number.
    pub fn is_finite(&self) -> bool {
        [
            &self.position,
            &self.velocity,
            &self.attitude,
            &self.attitude_rate,
        ]
        .iter()
        .all(|v| v.iter().all(|x| x.is_finite()))
    }
}

/// Collective thrust along the body z axis (N) and body torques (τ_x, τ_y, τ_z) (N·m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wrench {
    pub thrust: f64,
    pub torque: Vector3<f64>,
}

/// The thrust of each motor, N, in Crazyflie order: M1 front-right, M2 back-right, M3
/// back-left, M4 front-left (body x forward, y left). M1 and M3 spin clockwise seen from
/// above, so their drag torque on the body is +z; M2 and M4 the opposite — the same signs as
/// the Crazyflie firmware's power distribution.
pub type MotorForces = [f64; 4];

/// The wrench that four motor forces produce.
pub fn motors_to_wrench(params: &CrazyflieParams, f: &MotorForces) -> Wrench {
    let d = params.arm * std::f64::consts::FRAC_1_SQRT_2;
    let k = params.thrust_to_torque;
    Wrench {
        thrust: f[0] + f[1] + f[2] + f[3],
        torque: Vector3::new(
            d * (-f[0] - f[1] + f[2] + f[3]),
            d * (-f[0] + f[1] + f[2] - f[3]),
            k * (f[0] - f[1] + f[2] - f[3]),
        ),
    }
}

/// The X mixer: motor forces for a wrench, each saturated to the motor's range, and whether
/// any had to be (the request was outside what the motors can give).
///
/// When a motor would exceed its maximum, all four are first lowered by the excess (as the
/// Crazyflie firmware's power distribution does), trading collective thrust for the torques so
/// the attitude stays controllable; what is still out of range is then clamped per motor. A
/// non-finite request gives that motor its minimum (off), so nothing non-finite ever reaches
/// the model.
pub fn mix(params: &CrazyflieParams, w: &Wrench) -> (MotorForces, bool) {
    let d = params.arm * std::f64::consts::FRAC_1_SQRT_2;
    let k = params.thrust_to_torque;
    let t = w.thrust / 4.0;
    let r = w.torque.x / (4.0 * d);
    let p = w.torque.y / (4.0 * d);
    let y = w.torque.z / (4.0 * k);
    let mut f = [t - r - p + y, t - r + p - y, t + r + p + y, t + r - p - y];
    let highest = f.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mut saturated = false;
    if highest.is_finite() && highest > params.motor_thrust_max {
        saturated = true;
        let excess = highest - params.motor_thrust_max;
        for fi in &mut f {
            *fi -= excess;
        }
    }
    let (forces, clamped) = saturate(params, f);
    (forces, saturated || clamped)
}

/// Each motor force clamped to the motor's range (non-finite → off), and whether any was out
/// of range.
pub fn saturate(params: &CrazyflieParams, f: MotorForces) -> (MotorForces, bool) {
    let mut clamped = false;
    let forces = f.map(|fi| {
        let out = if fi.is_finite() {
            fi.clamp(params.motor_thrust_min, params.motor_thrust_max)
        } else {
            params.motor_thrust_min
        };
        clamped |= out != fi;
        out
    });
    (forces, clamped)
}

/// Sines and cosines of (φ, θ, ψ).
#[derive(Debug, Clone, Copy)]
struct Trig {
    s: [f64; 3],
    c: [f64; 3],
}

impl Trig {
    fn of(a: &Vector3<f64>) -> Self {
        let (s0, c0) = a.x.sin_cos();
        let (s1, c1) = a.y.sin_cos();
        let (s2, c2) = a.z.sin_cos();
        Self {
            s: [s0, s1, s2],
            c: [c0, c1, c2],
        }
    }

    /// The trig of `a`, from that of the nearby `base` (attitude `base_a`) by the angle-sum
    /// formulas. Within one RK4 step the stages' angles differ from the step's start by
    /// δ = O(Δt · rate), so short series for sin δ and cos δ are exact to rounding and three
    /// `sin_cos` calls per step replace twelve (the dominant cost of a step); a larger δ falls
    /// back to `sin_cos`.
    fn near(base: &Trig, base_a: &Vector3<f64>, a: &Vector3<f64>) -> Self {
        let mut out = *base;
        for k in 0..3 {
            let d = a[k] - base_a[k];
            if d == 0.0 {
                continue;
            }
            if d.abs() < 1e-2 {
                let d2 = d * d;
                // Truncation below 1e-17 relative for |δ| < 0.01.
                let sd = d * (1.0 - d2 / 6.0 * (1.0 - d2 / 20.0));
                let cd = 1.0 - d2 / 2.0 * (1.0 - d2 / 12.0 * (1.0 - d2 / 30.0));
                out.s[k] = base.s[k] * cd + base.c[k] * sd;
                out.c[k] = base.c[k] * cd - base.s[k] * sd;
            } else {
                let (sk, ck) = a[k].sin_cos();
                out.s[k] = sk;
                out.c[k] = ck;
            }
        }
        out
    }
}

/// What one RK4 step needs of the parameters and the held wrench, with the divisions done
/// once per step instead of once per stage.
struct StepConstants {
    /// F/m, m/s².
    f_m: f64,
    gravity: f64,
    /// τ_i / I_i, rad/s².
    tau_i: [f64; 3],
    /// (I_y − I_z)/I_x, (I_z − I_x)/I_y, (I_x − I_y)/I_z.
    gyro: [f64; 3],
}

impl StepConstants {
    fn new(p: &CrazyflieParams, w: &Wrench) -> Self {
        let [ix, iy, iz] = p.inertia;
        Self {
            f_m: w.thrust / p.mass,
            gravity: p.gravity,
            tau_i: [w.torque.x / ix, w.torque.y / iy, w.torque.z / iz],
            gyro: [(iy - iz) / ix, (iz - ix) / iy, (ix - iy) / iz],
        }
    }
}

/// The time derivative of the state under a constant wrench: eqs. (1a–1f), with the trig of
/// the state's attitude given.
fn derivative(k: &StepConstants, s: &QuadState, t: &Trig) -> QuadState {
    let [sphi, sth, spsi] = t.s;
    let [cphi, cth, cpsi] = t.c;
    let f_m = k.f_m;
    let accel = Vector3::new(
        (cpsi * sth * cphi + spsi * sphi) * f_m,
        (spsi * sth * cphi - cpsi * sphi) * f_m,
        cphi * cth * f_m - k.gravity,
    );
    let r = &s.attitude_rate;
    let ang_accel = Vector3::new(
        k.tau_i[0] + r.y * r.z * k.gyro[0],
        k.tau_i[1] + r.x * r.z * k.gyro[1],
        k.tau_i[2] + r.x * r.y * k.gyro[2],
    );
    QuadState {
        position: s.velocity,
        velocity: accel,
        attitude: s.attitude_rate,
        attitude_rate: ang_accel,
    }
}

/// `s + h·d`, componentwise.
fn advance(s: &QuadState, d: &QuadState, h: f64) -> QuadState {
    QuadState {
        position: s.position + d.position * h,
        velocity: s.velocity + d.velocity * h,
        attitude: s.attitude + d.attitude * h,
        attitude_rate: s.attitude_rate + d.attitude_rate * h,
    }
}

/// One classical Runge–Kutta step of length `dt` with the wrench held constant (the motors
/// are commanded at the controller rate and hold their force between commands).
pub fn rk4_step(p: &CrazyflieParams, s: &QuadState, w: &Wrench, dt: f64) -> QuadState {
    let c = StepConstants::new(p, w);
    let t1 = Trig::of(&s.attitude);
    let k1 = derivative(&c, s, &t1);
    let s2 = advance(s, &k1, dt / 2.0);
    let k2 = derivative(&c, &s2, &Trig::near(&t1, &s.attitude, &s2.attitude));
    let s3 = advance(s, &k2, dt / 2.0);
    let k3 = derivative(&c, &s3, &Trig::near(&t1, &s.attitude, &s3.attitude));
    let s4 = advance(s, &k3, dt);
    let k4 = derivative(&c, &s4, &Trig::near(&t1, &s.attitude, &s4.attitude));
    let sum = |a: &Vector3<f64>, b: &Vector3<f64>, c: &Vector3<f64>, d: &Vector3<f64>| {
        (a + (b + c) * 2.0 + d) * (dt / 6.0)
    };
    QuadState {
        position: s.position + sum(&k1.position, &k2.position, &k3.position, &k4.position),
        velocity: s.velocity + sum(&k1.velocity, &k2.velocity, &k3.velocity, &k4.velocity),
        attitude: s.attitude + sum(&k1.attitude, &k2.attitude, &k3.attitude, &k4.attitude),
        attitude_rate: s.attitude_rate
            + sum(
                &k1.attitude_rate,
                &k2.attitude_rate,
                &k3.attitude_rate,
                &k4.attitude_rate,
            ),
    }
}

/// Mocap-like measurement noise on the position: independent zero-mean Gaussian per axis,
/// from a seeded generator so runs are reproducible.
#[derive(Debug, Clone)]
pub struct PositionNoise {
    /// Standard deviation per axis, m (OptiTrack in a small lab: well under a millimetre).
    pub std_dev: f64,
    rng: ChaCha8Rng,
}

impl PositionNoise {
    pub fn new(std_dev: f64, seed: u64) -> Self {
        Self {
            std_dev,
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// One standard-normal draw (Box–Muller; one of the pair is discarded to keep the stream
    /// simple — the cost is irrelevant next to the dynamics).
    fn standard_normal(&mut self) -> f64 {
        // 1 − U lies in (0, 1], so the logarithm is finite.
        let u1: f64 = 1.0 - self.rng.random::<f64>();
        let u2: f64 = self.rng.random::<f64>();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// `position` plus one draw of the noise.
    pub fn corrupt(&mut self, position: &Vector3<f64>) -> Vector3<f64> {
        let n = Vector3::new(
            self.standard_normal(),
            self.standard_normal(),
            self.standard_normal(),
        );
        position + n * self.std_dev
    }
}

/// One simulated quadrotor: parameters, state, the floor it stands on, and the motor forces
/// last applied.
#[derive(Debug, Clone)]
pub struct Quadrotor {
    pub params: CrazyflieParams,
    pub state: QuadState,
    /// Height of the floor, m; `None` for free space (physics tests). The floor is crude on
    /// purpose: it stops the drone (no bounce, no tipping) and levels it, as a Crazyflie resting
    /// on its legs.
    pub floor: Option<f64>,
    motors: MotorForces,
    noise: Option<PositionNoise>,
    time: f64,
}

impl Quadrotor {
    /// A quadrotor at rest on a floor at z = 0 (if `state` is on or above it).
    pub fn new(params: CrazyflieParams, state: QuadState) -> Self {
        Self {
            params,
            state,
            floor: Some(0.0),
            motors: [0.0; 4],
            noise: None,
            time: 0.0,
        }
    }

    /// The same, in free space: no floor.
    pub fn in_free_space(params: CrazyflieParams, state: QuadState) -> Self {
        Self {
            floor: None,
            ..Self::new(params, state)
        }
    }

    /// Adds mocap-like noise to what [`Quadrotor::measured_position`] reports.
    pub fn with_position_noise(mut self, noise: PositionNoise) -> Self {
        self.noise = Some(noise);
        self
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// The motor forces applied during the last step, N.
    pub fn motors(&self) -> MotorForces {
        self.motors
    }

    /// The position a motion-capture system would report now: the true position, plus noise
    /// if configured (each call draws anew).
    pub fn measured_position(&mut self) -> Vector3<f64> {
        match &mut self.noise {
            Some(noise) => noise.corrupt(&self.state.position),
            None => self.state.position,
        }
    }

    /// Advances `dt` seconds with the given motor forces, each saturated to the motor's range.
    /// Returns whether any had to be saturated.
    pub fn step_motors(&mut self, motors: MotorForces, dt: f64) -> bool {
        let (motors, saturated) = saturate(&self.params, motors);
        self.apply(motors, dt);
        saturated
    }

    /// Advances `dt` seconds with a collective thrust and body torques, through the mixer.
    /// Returns whether the mixer had to saturate a motor.
    pub fn step_wrench(&mut self, wrench: &Wrench, dt: f64) -> bool {
        let (motors, saturated) = mix(&self.params, wrench);
        self.apply(motors, dt);
        saturated
    }

    fn apply(&mut self, motors: MotorForces, dt: f64) {
        self.motors = motors;
        let w = motors_to_wrench(&self.params, &motors);
        self.state = rk4_step(&self.params, &self.state, &w, dt);
        if let Some(floor) = self.floor
            && self.state.position.z < floor
        {
            let s = &mut self.state;
            s.position.z = floor;
            s.velocity = Vector3::zeros();
            s.attitude.x = 0.0;
            s.attitude.y = 0.0;
            s.attitude_rate = Vector3::zeros();
        }
        self.time += dt;
    }
}
