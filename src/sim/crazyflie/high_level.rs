//! The high-level commander: takeoff, land, go-to and stop planned on board as smooth
//! trajectories, as crazyflie-firmware's `crtp_commander_high_level.c` and `planner.c` do.
//!
//! Each command plans one 7th-order polynomial per axis (and for yaw) from the current
//! point (position, velocity, acceleration) to the target at rest, with zero jerk at both
//! ends (`piecewise_plan_7th_order_no_jerk`), so the target is reached exactly at the given
//! duration. The planner's states are the firmware's: idle (stopped: it asks for the motors
//! to be off), disabled (preempted: it produces nothing), flying and landing; a landing that
//! finishes goes back to idle, which cuts the motors. Takeoff is accepted only when idle,
//! land when not already landing. Commands carry a group mask; 0 addresses everyone.

use nalgebra::{Matrix4, Vector3, Vector4};

use crazyradio::crtp::HighLevel as Command;

use super::commander::Demand;
use crate::sim::quadrotor::QuadState;
use crate::sim::smc::wrap_angle;

/// The firmware's planner states (`TRAJECTORY_STATE_*`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlannerState {
    Idle,
    Disabled,
    Flying,
    Landing,
}

/// A point of a trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Eval {
    pub position: Vector3<f64>,
    pub velocity: Vector3<f64>,
    pub acceleration: Vector3<f64>,
    pub yaw: f64,
    pub yaw_rate: f64,
}

/// One coordinate from (p0, v0, a0, jerk 0) to (p1 at rest) over `duration`, in normalized
/// time τ = t / duration: coefficients of τ⁰…τ⁷.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Poly7 {
    c: [f64; 8],
}

impl Poly7 {
    fn plan(p0: f64, v0: f64, a0: f64, p1: f64, duration: f64) -> Self {
        let t = duration;
        let (b0, b1, b2) = (p0, v0 * t, a0 * t * t / 2.0);
        // End conditions at τ = 1: position p1, velocity, acceleration and jerk zero.
        let m = Matrix4::new(
            1.0, 1.0, 1.0, 1.0, //
            4.0, 5.0, 6.0, 7.0, //
            12.0, 20.0, 30.0, 42.0, //
            24.0, 60.0, 120.0, 210.0,
        );
        let rhs = Vector4::new(p1 - (b0 + b1 + b2), -(b1 + 2.0 * b2), -(2.0 * b2), 0.0);
        // The matrix is constant and invertible (a Hermite basis), so the solve cannot fail;
        // the fallback keeps the target anyway.
        let x = m
            .lu()
            .solve(&rhs)
            .unwrap_or_else(|| Vector4::new(rhs[0], 0.0, 0.0, 0.0));
        Self {
            c: [b0, b1, b2, 0.0, x[0], x[1], x[2], x[3]],
        }
    }

    /// (value, d/dτ, d²/dτ²) at τ.
    fn eval(&self, tau: f64) -> (f64, f64, f64) {
        let (mut p, mut d, mut dd) = (0.0, 0.0, 0.0);
        for k in (0..8).rev() {
            let kf = k as f64;
            p = p * tau + self.c[k];
            if k >= 1 {
                d = d * tau + kf * self.c[k];
            }
            if k >= 2 {
                dd = dd * tau + kf * (kf - 1.0) * self.c[k];
            }
        }
        (p, d, dd)
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Shape {
    /// x, y, z, yaw.
    Smooth([Poly7; 4]),
    /// Straight line at constant speed (go-to with the linear flag).
    Linear {
        from: Eval,
        to: Vector3<f64>,
        yaw: f64,
    },
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Trajectory {
    shape: Shape,
    t_begin: f64,
    duration: f64,
}

impl Trajectory {
    fn eval(&self, t: f64) -> Eval {
        let duration = self.duration.max(1e-9);
        let tau = ((t - self.t_begin) / duration).clamp(0.0, 1.0);
        let moving = tau < 1.0 && self.duration > 0.0;
        match self.shape {
            Shape::Smooth(polys) => {
                let e = polys.map(|p| p.eval(if self.duration > 0.0 { tau } else { 1.0 }));
                Eval {
                    position: Vector3::new(e[0].0, e[1].0, e[2].0),
                    velocity: Vector3::new(e[0].1, e[1].1, e[2].1) / duration,
                    acceleration: Vector3::new(e[0].2, e[1].2, e[2].2) / (duration * duration),
                    yaw: e[3].0,
                    yaw_rate: e[3].1 / duration,
                }
            }
            Shape::Linear { from, to, yaw } => {
                let tau = if self.duration > 0.0 { tau } else { 1.0 };
                let rate = if moving { 1.0 / duration } else { 0.0 };
                Eval {
                    position: from.position + (to - from.position) * tau,
                    velocity: (to - from.position) * rate,
                    acceleration: Vector3::zeros(),
                    yaw: from.yaw + (yaw - from.yaw) * tau,
                    yaw_rate: (yaw - from.yaw) * rate,
                }
            }
        }
    }

    fn is_finished(&self, t: f64) -> bool {
        t >= self.t_begin + self.duration
    }
}

/// The on-board planner and what it last told the commander.
#[derive(Debug, Clone)]
pub struct HighLevel {
    state: PlannerState,
    trajectory: Option<Trajectory>,
    group_mask: u8,
    /// The last known setpoint (or, while idle or disabled, the state estimate): where the
    /// next takeoff, land or go-to starts from.
    position: Vector3<f64>,
    velocity: Vector3<f64>,
    yaw: f64,
    /// The supervisor forbids flying: commands that would move the drone are refused.
    blocked: bool,
}

impl HighLevel {
    /// Idle at the drone's initial state, in no group (the firmware's zeroed `group_mask`).
    pub fn new(initial: &QuadState) -> Self {
        Self {
            state: PlannerState::Idle,
            trajectory: None,
            group_mask: 0,
            position: initial.position,
            velocity: Vector3::zeros(),
            yaw: initial.attitude.z,
            blocked: false,
        }
    }

    pub fn state(&self) -> PlannerState {
        self.state
    }

    /// `crtpCommanderHighLevelIsTrajectoryFinished` at `t`.
    pub fn is_finished(&self, t: f64) -> bool {
        self.trajectory.is_none_or(|tr| tr.is_finished(t))
    }

    /// A streaming setpoint took over (`crtpCommanderHighLevelStop` from the commander).
    pub fn stop(&mut self) {
        self.state = PlannerState::Idle;
    }

    /// `crtpCommanderHighLevelTellState`: start the next plan from the estimate.
    pub fn tell_state(&mut self, estimate: &QuadState) {
        self.position = estimate.position;
        self.velocity = estimate.velocity;
        self.yaw = estimate.attitude.z;
    }

    /// The supervisor's block: entering it stops any trajectory.
    pub fn set_blocked(&mut self, blocked: bool) {
        if blocked && !self.blocked && self.state != PlannerState::Disabled {
            self.state = PlannerState::Idle;
        }
        self.blocked = blocked;
    }

    fn in_group(&self, mask: u8) -> bool {
        mask == 0 || mask & self.group_mask != 0
    }

    /// Handles one command at time `t` (s). Returns the firmware's result code: 0 when
    /// accepted or not addressed to this drone's groups, nonzero when refused.
    pub fn command(&mut self, command: &Command, t: f64) -> i32 {
        const REFUSED: i32 = 1;
        match *command {
            Command::SetGroupMask { group_mask } => {
                self.group_mask = group_mask;
                0
            }
            Command::Stop { group_mask } => {
                if self.in_group(group_mask) {
                    self.state = PlannerState::Idle;
                }
                0
            }
            Command::Takeoff {
                group_mask,
                height,
                yaw,
                duration,
            } => {
                if !self.in_group(group_mask) {
                    return 0;
                }
                if self.blocked || self.state != PlannerState::Idle {
                    return REFUSED;
                }
                let hover_yaw = yaw.unwrap_or(self.yaw);
                self.vertical(height, hover_yaw, duration, t);
                self.state = PlannerState::Flying;
                0
            }
            Command::Land {
                group_mask,
                height,
                yaw,
                duration,
            } => {
                if !self.in_group(group_mask) {
                    return 0;
                }
                if self.blocked || self.state == PlannerState::Landing {
                    return REFUSED;
                }
                let hover_yaw = yaw.unwrap_or(self.yaw);
                self.vertical(height, hover_yaw, duration, t);
                self.state = PlannerState::Landing;
                0
            }
            Command::GoTo {
                group_mask,
                relative,
                linear,
                position,
                yaw,
                duration,
            } => {
                if !self.in_group(group_mask) {
                    return 0;
                }
                if self.blocked {
                    return REFUSED;
                }
                let from = match (self.state, self.trajectory) {
                    (PlannerState::Flying | PlannerState::Landing, Some(tr)) => tr.eval(t),
                    _ => Eval {
                        position: self.position,
                        velocity: self.velocity,
                        acceleration: Vector3::zeros(),
                        yaw: self.yaw,
                        yaw_rate: 0.0,
                    },
                };
                let mut target = Vector3::from(position);
                let mut goal_yaw = yaw;
                if relative {
                    target += from.position;
                    goal_yaw += from.yaw;
                }
                let goal_yaw = shortest_towards(from.yaw, goal_yaw);
                let shape = if linear {
                    Shape::Linear {
                        from,
                        to: target,
                        yaw: goal_yaw,
                    }
                } else {
                    Shape::Smooth([
                        Poly7::plan(
                            from.position.x,
                            from.velocity.x,
                            from.acceleration.x,
                            target.x,
                            duration,
                        ),
                        Poly7::plan(
                            from.position.y,
                            from.velocity.y,
                            from.acceleration.y,
                            target.y,
                            duration,
                        ),
                        Poly7::plan(
                            from.position.z,
                            from.velocity.z,
                            from.acceleration.z,
                            target.z,
                            duration,
                        ),
                        Poly7::plan(from.yaw, from.yaw_rate, 0.0, goal_yaw, duration),
                    ])
                };
                self.trajectory = Some(Trajectory {
                    shape,
                    t_begin: t,
                    duration: duration.max(0.0),
                });
                self.state = PlannerState::Flying;
                0
            }
        }
    }

    /// Takeoff and landing: straight up or down from the last known point, starting at rest
    /// (`plan_takeoff_or_landing`).
    fn vertical(&mut self, height: f64, hover_yaw: f64, duration: f64, t: f64) {
        let p = self.position;
        let goal_yaw = shortest_towards(self.yaw, hover_yaw);
        self.trajectory = Some(Trajectory {
            shape: Shape::Smooth([
                Poly7::plan(p.x, 0.0, 0.0, p.x, duration),
                Poly7::plan(p.y, 0.0, 0.0, p.y, duration),
                Poly7::plan(p.z, 0.0, 0.0, height, duration),
                Poly7::plan(self.yaw, 0.0, 0.0, goal_yaw, duration),
            ]),
            t_begin: t,
            duration: duration.max(0.0),
        });
    }

    /// One high-level tick (100 Hz) at `t`: the setpoint to push to the commander, if any.
    /// Idle asks for the motors off; disabled pushes nothing.
    pub fn tick(&mut self, estimate: &QuadState, t: f64) -> Option<Demand> {
        match (self.state, self.trajectory) {
            (PlannerState::Flying | PlannerState::Landing, Some(tr)) => {
                if self.state == PlannerState::Landing && tr.is_finished(t) {
                    self.state = PlannerState::Idle;
                }
                let e = tr.eval(t);
                self.position = e.position;
                self.velocity = e.velocity;
                self.yaw = e.yaw;
                Some(Demand::track(e.position, e.velocity, e.acceleration, e.yaw))
            }
            (PlannerState::Disabled, _) => {
                self.tell_state(estimate);
                None
            }
            _ => {
                self.state = PlannerState::Idle;
                self.tell_state(estimate);
                Some(Demand::NULL)
            }
        }
    }
}

/// `goal` unwrapped to the turn of less than half a revolution from `current`.
fn shortest_towards(current: f64, goal: f64) -> f64 {
    current + wrap_angle(goal - current)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poly_meets_both_ends() {
        let p = Poly7::plan(1.0, 0.5, -0.2, 3.0, 2.0);
        let (p0, d0, dd0) = p.eval(0.0);
        assert!((p0 - 1.0).abs() < 1e-12);
        assert!((d0 / 2.0 - 0.5).abs() < 1e-12);
        assert!((dd0 / 4.0 + 0.2).abs() < 1e-12);
        let (p1, d1, dd1) = p.eval(1.0);
        assert!((p1 - 3.0).abs() < 1e-9);
        assert!(d1.abs() < 1e-9 && dd1.abs() < 1e-9);
    }

    #[test]
    fn rest_to_rest_passes_the_middle_at_half_time() {
        let p = Poly7::plan(0.0, 0.0, 0.0, 1.0, 3.0);
        assert!((p.eval(0.5).0 - 0.5).abs() < 1e-9);
    }
}
