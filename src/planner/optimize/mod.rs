//! Distributed formation trajectory optimization (the paper's section 3.4, problem 13).
//!
//! Each UAV solves one sparse convex QP with clarabel ([`qp`]): the positions per sample are
//! the variables, and velocities and accelerations their differences under the double
//! integrator (14); start and goal are fixed with zero velocity; accelerations stay in the per-axis box (13f);
//! every sample stays in the corridors of the segments it ends (13e), so the straight
//! segment between two samples never leaves one safe corridor; the cost is the smoothness
//! (10) plus the formation terms (11–12) against the center path and UAV i−1.
//!
//! The separation (13g) is non-convex; it is handled by sequential convexification into
//! half-planes ([`separation`]), imposed at both ends of an interval [k, k+1]. Both UAVs move
//! linearly over the interval, so their relative position does too, and a half-plane that
//! holds at both ends holds along the whole segment, not only at samples. Half-planes carry
//! L1-penalized slacks: an infeasible first linearization does not stop the iteration, and a
//! slack left at the end names the pair and step that cannot be separated.
//!
//! Two schemes couple the UAVs ([`Scheme`]):
//! - **simultaneous** (the default; the paper's distributed setting, where each UAV plans
//!   with its neighbours' last broadcast trajectories): in every round all UAVs solve at
//!   once, on all cores, against the others' trajectories of the previous round. Each close
//!   pair is split by a line, and each UAV keeps R_safe/2 on its own side (as buffered
//!   Voronoi cells do), so the two new trajectories are separated by construction, whatever
//!   the other one does. Rounds repeat until the plan stops improving; then the UAVs
//!   pressing on their dividing lines are solved together, a few at a time ([`joint`]).
//! - **ordered** (the paper's fig. 5): UAV 1, then 2, …, n, each against the already
//!   optimized trajectories of the UAVs before it, which ignore it.
//!
//! When a QP itself is infeasible (corridors and acceleration bounds cannot both hold), a
//! phase-one problem with slacks on every inequality finds the step and constraint that
//! must give, and the error names them ([`diagnose`]). Nothing here ever returns a plan that
//! violates a constraint.

mod diagnose;
mod flown;
mod joint;
mod ordered;
mod qp;
mod separation;
mod simultaneous;
mod split;
mod watch;

use serde::{Deserialize, Serialize};

pub use diagnose::{OptimizeError, Violation};

use crate::planner::geometry::{CenterPose, Rect, Vec2, rotation};
use crate::planner::trajectory::TrajectorySample;
pub use crate::scenario::Scheme;
use crate::scenario::{MapSpec, Weights};
use qp::Layout;

/// Safety margins added inside the solver so that the returned samples satisfy the bounds
/// exactly, not only to the interior-point tolerance (about 1e-8).
pub(crate) const MARGIN_DISTANCE: f64 = 1e-6;
pub(crate) const MARGIN_ACCEL: f64 = 1e-6;

/// Everything the optimizer needs, as plain data: the searched center path, per-UAV paths
/// and corridors (all with L+1 points; index k is time k·Δt), and the planner parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct FormationProblem {
    /// Δt, s.
    pub dt: f64,
    /// Per-axis acceleration bound, m/s².
    pub a_max: f64,
    /// Minimum distance between two UAVs, m.
    pub r_safe: f64,
    /// How far the flown curve may stray from the straight segments between samples, m
    /// (see [`crate::planner::reference`]): the samples' boxes shrink by it and the
    /// separation aims at R_safe plus twice it, so a curve within it of the segments keeps
    /// the safe distance and R_safe. 0 plans the segments alone.
    pub flight_margin: f64,
    pub weights: Weights,
    /// F_i^r: UAV i relative to UAV 1 at heading `start_heading`, in drone order.
    pub shape: Vec<Vec2>,
    /// ω_s, rad.
    pub start_heading: f64,
    /// The center path with headings ω_c^k, L+1 poses.
    pub center: Vec<CenterPose>,
    /// The UAVs in formation order (the priority order of [`Scheme::Ordered`]).
    pub drones: Vec<DroneProblem>,
    /// The obstacles the flown curves must clear. With them, the simultaneous rounds check
    /// what the flown curves keep and raise the flight margin where it falls short (see
    /// [`Optimized::flight_margin`]); without them, the margin is planned for as given.
    pub obstacles: Option<Obstacles>,
}

/// A map's obstacles and the clearance to keep from them.
#[derive(Debug, Clone, PartialEq)]
pub struct Obstacles {
    pub map: MapSpec,
    /// m.
    pub safe_distance: f64,
}

/// One UAV's share of the problem.
#[derive(Debug, Clone, PartialEq)]
pub struct DroneProblem {
    pub id: u32,
    pub start: Vec2,
    pub goal: Vec2,
    /// The searched, reallocated path (L+1 points): the simultaneous scheme's first
    /// linearization point, and the side to keep when an iterate runs straight through
    /// another UAV.
    pub path: Vec<Vec2>,
    /// The safe corridor of each path point (L+1 rectangles).
    pub corridors: Vec<Rect>,
}

/// Knobs of the sequential convexification. The defaults suit every shipped scenario.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OptimizeSettings {
    pub scheme: Scheme,
    /// Cap on QP solves per UAV (the ordered scheme) or on rounds (the simultaneous one, its
    /// free round not counted).
    pub max_scp_iterations: u32,
    /// Stop when no sample moves more than this between iterates, m.
    pub tolerance: f64,
    /// Pairs of samples closer than R_safe plus this get a half-plane, m.
    pub candidate_margin: f64,
    /// The simultaneous scheme's step: each round moves every UAV this fraction of the way
    /// from its previous trajectory to its new solution, from round [`DAMPED_FROM`] on
    /// (the first rounds take the whole step). Both ends of the step satisfy the round's
    /// linear constraints and split half-planes, so every point between does too: damping
    /// never costs safety, and it stops pairs from trading sides round after round.
    ///
    /// The default takes the whole step. Since round 1 splits along the formation's sides,
    /// the rounds converge undamped on every map measured (the shipped scenarios, swarm16 at
    /// 21 cruise speeds, 600 random maps of the scheme comparison's two families: the 470
    /// that both schemes plan, in at most 12 rounds), and a half step (the default before)
    /// left one random map unplanned: six UAVs crowding at a turn, two 5 cm apart when the
    /// rounds reached their cap, where the whole step plans it in 16 rounds (11 from the free
    /// round; `tests/optimize_schemes.rs`, `a_crowded_turn_plans_with_whole_steps`). Over
    /// four seeds' 800 random maps (2591 that both schemes plan) one took all 25 rounds and
    /// ended at the cap, feasible and 4.4 % below the ordered plan.
    pub damping: f64,
    /// Worker threads for the simultaneous rounds; 0 = one per available core.
    pub threads: usize,
    /// The simultaneous scheme's round 1 splits the pairs along the sides of the given
    /// paths ([`DroneProblem::path`]) as every later round does, instead of along the
    /// formation's sides with its neighbours held apart: for paths that already keep
    /// their distance, such as another plan refined. Started so from the ordered scheme's
    /// plan, the rounds keep it within 1 % (`tests/optimize_schemes.rs`).
    pub keep_sides: bool,
    /// Before its round 1 the simultaneous scheme runs a free round: every UAV solves its
    /// QP without separation rows, as if it flew alone, and round 1 starts from those
    /// trajectories instead of the searched paths (not with [`Self::keep_sides`]). Round 1
    /// gives a pair rows only where the trajectories it starts from come close, and a
    /// pair's side sticks from then on; the searched paths are not where the UAVs go, and
    /// from them round 1 left pairs closer than R_safe where it had no row between them
    /// and the first rounds moved UAVs metres at a time. Over the scheme comparison's 800
    /// random maps (657 that both schemes plan) the free round left 2 more than 2 %
    /// above the ordered plan, at most 2.6 %, where 4 were, up to 16.3 %
    /// (`tests/optimize_schemes.rs`, `the_free_round_finds_where_the_uavs_meet`), and
    /// the rounds settle sooner. Since round 1 keeps the sides pairs pass on in it (unless
    /// they nearly collide), none is past 2 %; without the free round, round 1 takes the
    /// formation's sides from the searched paths as before.
    pub free_round: bool,
    /// Once the simultaneous rounds settle, the UAVs whose split half-planes press against
    /// each other are solved together in clusters of at most this many, each pressed pair
    /// with one row n·(q_i − q_j) ≥ R_safe instead of a dividing line each keeps half from
    /// (the joint stage, [`joint`]); below 2, never. The rounds leave a pressed line where
    /// they first pressed it, and one of the pair may gain much by moving it. Larger
    /// clusters place more lines at once and cost more per solve: 6 (the scheme
    /// comparison's six-UAV maps whole) left 3 of its 470 maps more than 2 % above the
    /// ordered plan where the rounds alone left 6, and clusters of 2 left 5 (measured before
    /// the free round; with it and round 1 keeping the sides pairs pass on, none of 657
    /// where the rounds alone leave 4, up to 11.5 %).
    pub joint_cluster: usize,
}

/// The first round of the simultaneous scheme that is damped.
pub const DAMPED_FROM: u32 = 4;

impl Default for OptimizeSettings {
    fn default() -> Self {
        Self {
            scheme: Scheme::Simultaneous,
            max_scp_iterations: 25,
            tolerance: 1e-2,
            candidate_margin: 0.5,
            damping: 1.0,
            threads: 0,
            keep_sides: false,
            free_round: true,
            joint_cluster: 6,
        }
    }
}

/// How the sequential convexification of one UAV ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ScpStatus {
    /// The iterate stopped changing (or there was nothing to convexify).
    Converged,
    /// The iteration cap was reached; the last iterate is feasible but still moving.
    IterationCap,
}

/// Solver statistics for one UAV.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SolveReport {
    pub id: u32,
    /// QP solves (SCP iterations; rounds it took part in, in the simultaneous scheme).
    pub scp_iterations: u32,
    /// Interior-point iterations summed over those solves.
    pub solver_iterations: u32,
    pub status: ScpStatus,
    /// Largest sample displacement between the last two iterates, m.
    pub last_change: f64,
}

/// One UAV's optimized trajectory, one sample per path point.
#[derive(Debug, Clone, PartialEq)]
pub struct DroneSolution {
    pub id: u32,
    pub trajectory: Vec<TrajectorySample>,
    pub report: SolveReport,
}

/// The optimizer's result: one trajectory per UAV, in drone order, and how it went.
#[derive(Debug, Clone, PartialEq)]
pub struct Optimized {
    pub drones: Vec<DroneSolution>,
    pub scheme: Scheme,
    /// Rounds until the simultaneous scheme converged, its free round
    /// ([`OptimizeSettings::free_round`]) one of them (for the ordered scheme: the largest
    /// number of QP solves of one UAV).
    pub rounds: u32,
    /// The UAVs whose trajectories the simultaneous scheme's joint stage moved after its
    /// rounds settled ([`OptimizeSettings::joint_cluster`]); 0 for the ordered scheme.
    pub joined: u32,
    /// The flight margin the trajectories were planned with: the problem's, or the larger
    /// one the simultaneous rounds raised it to ([`FormationProblem::flight_margin`]).
    pub flight_margin: f64,
}

impl FormationProblem {
    /// The distance the separation half-planes keep: R_safe plus the flight margin of
    /// both UAVs.
    pub fn separation_target(&self) -> f64 {
        self.r_safe + 2.0 * self.flight_margin
    }
}

/// Section 3.4 on a problem, with the scheme the settings name.
pub fn optimize(
    problem: &FormationProblem,
    settings: &OptimizeSettings,
) -> Result<Optimized, OptimizeError> {
    validate(problem)?;
    let boxes = sample_boxes(problem)?;
    match settings.scheme {
        Scheme::Ordered => {
            let drones = ordered::solve(problem, settings, &boxes)?;
            let rounds = drones
                .iter()
                .map(|d| d.report.scp_iterations)
                .max()
                .unwrap_or(0);
            Ok(Optimized {
                drones,
                scheme: Scheme::Ordered,
                rounds,
                joined: 0,
                flight_margin: problem.flight_margin,
            })
        }
        Scheme::Simultaneous => simultaneous::solve(problem, settings, &boxes),
    }
}

fn validate(p: &FormationProblem) -> Result<(), OptimizeError> {
    let bad = |m: String| Err(OptimizeError::Input(m));
    for (name, v) in [("dt", p.dt), ("a_max", p.a_max), ("r_safe", p.r_safe)] {
        if !(v.is_finite() && v > 0.0) {
            return bad(format!("{name} must be a positive finite number, got {v}"));
        }
    }
    if !(p.flight_margin.is_finite() && p.flight_margin >= 0.0) {
        return bad(format!(
            "flight_margin must be finite and ≥ 0, got {}",
            p.flight_margin
        ));
    }
    let n_samples = p.center.len();
    if n_samples < 3 {
        return bad(format!(
            "the center path has {n_samples} points; at least 3 are needed"
        ));
    }
    if p.shape.len() != p.drones.len() {
        return bad(format!(
            "the formation has {} points but there are {} drones",
            p.shape.len(),
            p.drones.len()
        ));
    }
    for d in &p.drones {
        if d.path.len() != n_samples || d.corridors.len() != n_samples {
            return bad(format!(
                "UAV {}: path has {} points and {} corridors, the center path {} points",
                d.id,
                d.path.len(),
                d.corridors.len(),
                n_samples
            ));
        }
    }
    p.weights
        .validate()
        .map_err(|invalid| OptimizeError::Input(invalid.to_string()))?;
    Ok(())
}

/// Per UAV the box of each sample, S^(k−1) ∩ S^k, so both segments a sample ends lie in
/// one corridor; and the checks no trajectory can repair: consecutive corridors that do not
/// overlap, ends outside their corridors, starts or goals closer than R_safe.
fn sample_boxes(problem: &FormationProblem) -> Result<Vec<Vec<Option<Rect>>>, OptimizeError> {
    let last = problem.center.len() - 1;
    let mut all = Vec::with_capacity(problem.drones.len());
    for (i, drone) in problem.drones.iter().enumerate() {
        let infeasible = |step: usize, violation: Violation| OptimizeError::Infeasible {
            id: drone.id,
            step,
            t: step as f64 * problem.dt,
            violation,
        };
        let mut boxes = Vec::with_capacity(last + 1);
        boxes.push(Some(drone.corridors[0]));
        for (k, pair) in drone.corridors.windows(2).enumerate() {
            match pair[0].intersection(&pair[1]) {
                Some(b) => boxes.push(Some(b)),
                None => return Err(infeasible(k + 1, Violation::CorridorGap)),
            }
        }
        if !drone.corridors[0].contains(drone.start) {
            return Err(infeasible(
                0,
                Violation::EndpointOutsideCorridor { what: "start" },
            ));
        }
        for other in &problem.drones[..i] {
            for (what, step, mine, theirs) in [
                ("start", 0, drone.start, other.start),
                ("goal", last, drone.goal, other.goal),
            ] {
                let distance = (mine - theirs).norm();
                if distance < problem.r_safe {
                    return Err(infeasible(
                        step,
                        Violation::EndpointSeparation {
                            what,
                            other: other.id,
                            distance,
                            r_safe: problem.r_safe,
                        },
                    ));
                }
            }
        }
        if boxes[last].is_some_and(|b| !b.contains(drone.goal)) {
            return Err(infeasible(
                last,
                Violation::EndpointOutsideCorridor { what: "goal" },
            ));
        }
        // The flight margin: shrink the boxes of the free samples, never past their middle
        // and never off the start, where sample 1 must stay (v^0 = 0, so q^1 = q^0).
        let m = problem.flight_margin;
        for (k, b) in boxes.iter_mut().enumerate().take(last).skip(1) {
            if let Some(b) = b.as_mut() {
                let keep = (k == 1).then_some(drone.start);
                *b = shrink(b, m, keep);
            }
        }
        all.push(boxes);
    }
    Ok(all)
}

/// The objective (13a) of whole trajectories, summed over the UAVs: the smoothness (10)
/// and the formation terms (11–12), UAV i's neighbour term against UAV i − 1's trajectory
/// as given. The same function for both schemes, so their results can be compared.
pub fn objective(problem: &FormationProblem, trajectories: &[&[TrajectorySample]]) -> f64 {
    let w = &problem.weights;
    let mut total = 0.0;
    for (i, t) in trajectories.iter().enumerate().take(problem.drones.len()) {
        let n = t.len().min(problem.center.len());
        for k in 1..n.saturating_sub(1) {
            let s = (Vec2::from(t[k + 1].v) - Vec2::from(t[k].v)) * w.beta1
                + (Vec2::from(t[k + 1].a) - Vec2::from(t[k].a)) * w.beta2;
            total += w.p * s.norm_squared();
        }
        let neighbor: Option<Vec<Vec2>> = (i > 0).then(|| {
            trajectories[i - 1]
                .iter()
                .map(|s| Vec2::from(s.p))
                .collect()
        });
        let (targets, gain) = formation_targets(problem, i, neighbor.as_deref());
        for k in 1..n {
            total += w.q * (targets[k] - Vec2::from(t[k].p) * gain).norm_squared();
        }
    }
    total
}

/// `b` moved in by `m` on every side, but not past its middle nor past `keep`.
fn shrink(b: &Rect, m: f64, keep: Option<Vec2>) -> Rect {
    let mid = (b.min + b.max) * 0.5;
    let mut min = (b.min + Vec2::new(m, m)).inf(&mid);
    let mut max = (b.max - Vec2::new(m, m)).sup(&mid);
    if let Some(p) = keep {
        min = min.inf(&p);
        max = max.sup(&p);
    }
    Rect::new(min, max)
}

/// The formation terms (11–12) of UAV i as one quadratic q‖c_k − g q^k‖² per sample:
/// m = γ1 (R_k(F_i − F_c) − q_i + q_c) + γ2 (R_k(F_i − F_j) − q_i + q_j), j = i − 1 at the
/// positions `neighbor` (UAV i − 1's trajectory as this UAV knows it). Returns (c_k, g).
fn formation_targets(
    problem: &FormationProblem,
    i: usize,
    neighbor: Option<&[Vec2]>,
) -> (Vec<Vec2>, f64) {
    let w = &problem.weights;
    let f_c = problem.shape.iter().fold(Vec2::zeros(), |s, f| s + f) / problem.shape.len() as f64;
    let f_i = problem.shape[i];
    let neighbor = neighbor.filter(|_| i > 0);
    let gain = w.gamma1 + if neighbor.is_some() { w.gamma2 } else { 0.0 };
    let targets = problem
        .center
        .iter()
        .enumerate()
        .map(|(k, c)| {
            let rk = rotation(c.heading - problem.start_heading);
            let mut t = w.gamma1 * (rk * (f_i - f_c) + c.position());
            if let Some(q_j) = neighbor {
                t += w.gamma2 * (rk * (f_i - problem.shape[i - 1]) + q_j[k]);
            }
            t
        })
        .collect();
    (targets, gain)
}

/// UAV i's solution from its state `x`, with its counts of (QP solves, interior-point
/// iterations).
fn finish(
    problem: &FormationProblem,
    i: usize,
    x: Option<&[f64]>,
    (scp, ipm): (u32, u32),
    status: ScpStatus,
    change: f64,
) -> DroneSolution {
    let drone = &problem.drones[i];
    let id = drone.id;
    let x = x.unwrap_or(&[]);
    let layout = Layout::new(problem, i);
    let trajectory = (0..problem.center.len())
        .map(|k| {
            let [p, v, a] = layout.state(x, k);
            TrajectorySample {
                t: k as f64 * problem.dt,
                p,
                v,
                a,
            }
        })
        .collect::<Vec<_>>();
    // The ends are fixed; write their values as given, not their sums of rounded terms.
    let mut trajectory = trajectory;
    if let Some(first) = trajectory.first_mut() {
        first.p = [drone.start.x, drone.start.y];
        first.v = [0.0, 0.0];
    }
    if let Some(last) = trajectory.last_mut() {
        last.p = [drone.goal.x, drone.goal.y];
        last.v = [0.0, 0.0];
        last.a = [0.0, 0.0];
    }
    DroneSolution {
        id,
        trajectory,
        report: SolveReport {
            id,
            scp_iterations: scp,
            solver_iterations: ipm,
            status,
            last_change: if change.is_finite() { change } else { 0.0 },
        },
    }
}
