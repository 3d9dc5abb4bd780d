//! Distributed formation trajectory optimization (the paper's section 3.4, problem 13).
//!
//! UAV 1, then 2, …, n (fig. 5's directed graph) each solve one sparse convex QP with
//! clarabel: positions, velocities and accelerations per sample are the variables, tied by
//! the double integrator (14); start and goal are fixed with zero velocity; accelerations
//! stay in the per-axis box (13f); every sample stays in the corridors of the segments it
//! ends (13e), so the straight segment between two samples never leaves one safe corridor;
//! the cost is the smoothness (10) plus the formation terms (11–12) against the center path
//! and the already-optimized UAV i−1.
//!
//! The separation (13g) against every earlier UAV is non-convex. It is handled by sequential
//! convexification: around the previous iterate, each interval [k, k+1] gets one half-plane
//! n·(q_i − q_j) ≥ R_safe, imposed at both ends of the interval. Because both UAVs move
//! linearly over the interval, the relative position moves linearly too, so the half-plane
//! (and therefore ‖q_i − q_j‖ ≥ R_safe) holds along the whole segment, not only at samples.
//! The normal is the direction to the point of the previous relative segment closest to the
//! origin, so a feasible iterate stays feasible for the next linearization (the iterates'
//! cost only falls). Half-planes carry L1-penalized slacks: an infeasible first
//! linearization does not stop the iteration, and a slack left at the end names the pair and
//! step that cannot be separated.
//!
//! When the QP itself is infeasible (corridors and acceleration bounds cannot both hold),
//! a phase-one problem with slacks on every inequality finds the step and constraint that
//! must give, and the error names them. Nothing here ever returns a plan that violates a
//! constraint.

use std::collections::BTreeSet;
use std::fmt;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, SupportedConeT,
    ZeroConeT,
};
use serde::{Deserialize, Serialize};

use crate::planner::geometry::{CenterPose, Rect, Vec2, rotation};
use crate::planner::metrics::segment_closest_to_origin;
use crate::planner::plan::{self, Aligned, PlanError, SearchResult};
use crate::planner::trajectory::TrajectorySample;
use crate::scenario::{Scenario, Weights};

/// Safety margins added inside the solver so that the returned samples satisfy the bounds
/// exactly, not only to the interior-point tolerance (about 1e-8).
const MARGIN_DISTANCE: f64 = 1e-6;
const MARGIN_ACCEL: f64 = 1e-6;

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
    pub weights: Weights,
    /// F_i^r: UAV i relative to UAV 1 at heading `start_heading`, in drone order.
    pub shape: Vec<Vec2>,
    /// ω_s, rad.
    pub start_heading: f64,
    /// The center path with headings ω_c^k, L+1 poses.
    pub center: Vec<CenterPose>,
    /// The UAVs in formation order (the order they are optimized in).
    pub drones: Vec<DroneProblem>,
}

/// One UAV's share of the problem.
#[derive(Debug, Clone, PartialEq)]
pub struct DroneProblem {
    pub id: u32,
    pub start: Vec2,
    pub goal: Vec2,
    /// The searched, reallocated path (L+1 points); used to pick a side when the first
    /// iterate runs straight through an earlier UAV.
    pub path: Vec<Vec2>,
    /// The safe corridor of each path point (L+1 rectangles).
    pub corridors: Vec<Rect>,
}

/// Knobs of the sequential convexification. The defaults suit every shipped scenario.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OptimizeSettings {
    /// Cap on QP solves per UAV.
    pub max_scp_iterations: u32,
    /// Stop when no sample moves more than this between iterates, m.
    pub tolerance: f64,
    /// Pairs of samples closer than R_safe plus this get a half-plane, m.
    pub candidate_margin: f64,
}

impl Default for OptimizeSettings {
    fn default() -> Self {
        Self {
            max_scp_iterations: 25,
            tolerance: 1e-2,
            candidate_margin: 0.5,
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
    /// QP solves (SCP iterations).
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

/// The constraint that could not be met.
#[derive(Debug, Clone, PartialEq)]
pub enum Violation {
    /// The acceleration bound on one axis; `needed` is the smallest bound that would do.
    Acceleration { axis: char, needed: f64, limit: f64 },
    /// The corridor (or the overlap of two consecutive corridors), missed by `by` metres.
    Corridor { by: f64 },
    /// Two consecutive corridors do not overlap (a search-stage defect).
    CorridorGap,
    /// The start or goal lies outside its corridor.
    EndpointOutsideCorridor { what: &'static str },
    /// A start or goal closer than R_safe to an earlier UAV's: no trajectory can fix it.
    EndpointSeparation {
        what: &'static str,
        other: u32,
        distance: f64,
        r_safe: f64,
    },
    /// The separation from an earlier UAV; `distance` is the best achievable.
    Separation {
        other: u32,
        distance: f64,
        r_safe: f64,
    },
}

impl fmt::Display for Violation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Violation::Acceleration {
                axis,
                needed,
                limit,
            } => write!(
                f,
                "acceleration bound (13f): |a_{axis}| would have to reach {needed:.3} m/s² \
                 but a_max = {limit} m/s²"
            ),
            Violation::Corridor { by } => write!(
                f,
                "safe corridor (13e): the sample must leave its corridor by {by:.3} m"
            ),
            Violation::CorridorGap => write!(
                f,
                "safe corridor (13e): corridors k−1 and k do not overlap, so no segment can \
                 cross between them"
            ),
            Violation::EndpointOutsideCorridor { what } => {
                write!(
                    f,
                    "safe corridor (13e): the {what} lies outside its corridor"
                )
            }
            Violation::EndpointSeparation {
                what,
                other,
                distance,
                r_safe,
            } => write!(
                f,
                "separation (13g) from UAV {other}: the {what}s are {distance:.3} m apart, \
                 R_safe = {r_safe} m"
            ),
            Violation::Separation {
                other,
                distance,
                r_safe,
            } => write!(
                f,
                "separation (13g) from UAV {other}: at best {distance:.3} m apart, R_safe = \
                 {r_safe} m"
            ),
        }
    }
}

/// Why no trajectory came out.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OptimizeError {
    #[error("trajectory optimization input: {0}")]
    Input(String),
    #[error(
        "trajectory optimization: UAV {id} infeasible at step {step} (t = {t:.2} s): {violation}"
    )]
    Infeasible {
        id: u32,
        step: usize,
        t: f64,
        violation: Violation,
    },
    #[error(
        "{error} (a longer horizon did not help either: also tried L = {})",
        horizons.iter().map(|l| l.to_string()).collect::<Vec<_>>().join(", ")
    )]
    AfterRepair {
        error: Box<OptimizeError>,
        horizons: Vec<usize>,
    },
    #[error("UAV {id}: the QP solver stopped with status {status} after {iterations} iterations")]
    Solver {
        id: u32,
        status: String,
        iterations: u32,
    },
}

impl OptimizeError {
    /// Whether a longer horizon (more points along the same paths) could remove the cause:
    /// bounds on acceleration and corridor turns loosen as the same path takes more time,
    /// and a longer horizon leaves room for UAVs to reorder.
    pub fn horizon_may_help(&self) -> bool {
        matches!(
            self,
            OptimizeError::Infeasible {
                violation: Violation::Acceleration { .. }
                    | Violation::Corridor { .. }
                    | Violation::Separation { .. },
                ..
            }
        )
    }
}

/// Horizon factors tried, in order, when the first problem is infeasible for a reason a
/// longer horizon can remove.
const HORIZON_REPAIRS: [f64; 3] = [1.5, 2.0, 3.0];

/// The optimization stage's result on a search result.
#[derive(Debug, Clone)]
pub struct StageOutput {
    /// In drone order.
    pub solutions: Vec<DroneSolution>,
    /// L + 1 of the first attempt, and of the accepted one (larger after a repair).
    pub points_searched: usize,
    pub points_used: usize,
}

/// The problem for a scenario on aligned center, paths and corridors.
pub fn problem_for(scenario: &Scenario, aligned: &Aligned) -> FormationProblem {
    let params = &scenario.planner;
    FormationProblem {
        dt: params.dt,
        a_max: params.a_max,
        r_safe: params.r_safe,
        weights: params.weights,
        shape: scenario.formation.points(),
        start_heading: scenario.formation.start_heading,
        center: aligned.center.clone(),
        drones: scenario
            .drones
            .iter()
            .zip(aligned.paths.iter().zip(&aligned.corridors))
            .map(|(d, (path, corridors))| DroneProblem {
                id: d.id,
                start: Vec2::new(d.start[0], d.start[1]),
                goal: Vec2::new(d.goal[0], d.goal[1]),
                path: path.clone(),
                corridors: corridors.clone(),
            })
            .collect(),
    }
}

/// Section 3.4 on a search result. If the problem is infeasible for a reason a longer
/// horizon can remove (acceleration, corridor turns, no room to reorder), the center, paths
/// and corridors are re-densified together to more points (the same paths flown in more
/// time) and the optimization runs again; `result.aligned` then holds the longer version.
/// Without success, the error of the first attempt is returned, noting the horizons tried.
pub fn run_stage(scenario: &Scenario, result: &mut SearchResult) -> Result<StageOutput, PlanError> {
    let settings = OptimizeSettings::default();
    let points = result.aligned.center.len();
    let first = match optimize(&problem_for(scenario, &result.aligned), &settings) {
        Ok(solutions) => {
            return Ok(StageOutput {
                solutions,
                points_searched: points,
                points_used: points,
            });
        }
        Err(e) if e.horizon_may_help() => e,
        Err(e) => return Err(e.into()),
    };
    let ids: Vec<u32> = scenario.drones.iter().map(|d| d.id).collect();
    let mut tried = Vec::new();
    for factor in HORIZON_REPAIRS {
        let want = ((points - 1) as f64 * factor).ceil() as usize + 1;
        let aligned = plan::densify(
            &result.map,
            &scenario.planner,
            &ids,
            plan::corridor_extent(scenario),
            &result.aligned.center,
            &result.aligned.paths,
            want,
            &plan::FormationRef::of(scenario),
        )?;
        tried.push(aligned.horizon());
        if let Ok(solutions) = optimize(&problem_for(scenario, &aligned), &settings) {
            let used = aligned.center.len();
            result.aligned = aligned;
            return Ok(StageOutput {
                solutions,
                points_searched: points,
                points_used: used,
            });
        }
    }
    Err(OptimizeError::AfterRepair {
        error: Box::new(first),
        horizons: tried,
    }
    .into())
}

/// Optimizes every UAV in order, each against the trajectories of those before it.
pub fn optimize(
    problem: &FormationProblem,
    settings: &OptimizeSettings,
) -> Result<Vec<DroneSolution>, OptimizeError> {
    validate(problem)?;
    let mut done: Vec<DroneSolution> = Vec::with_capacity(problem.drones.len());
    for i in 0..problem.drones.len() {
        let earlier: Vec<&[TrajectorySample]> =
            done.iter().map(|d| d.trajectory.as_slice()).collect();
        let solution = optimize_one(problem, settings, i, &earlier)?;
        done.push(solution);
    }
    Ok(done)
}

fn validate(p: &FormationProblem) -> Result<(), OptimizeError> {
    let bad = |m: String| Err(OptimizeError::Input(m));
    for (name, v) in [("dt", p.dt), ("a_max", p.a_max), ("r_safe", p.r_safe)] {
        if !(v.is_finite() && v > 0.0) {
            return bad(format!("{name} must be a positive finite number, got {v}"));
        }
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
    let w = &p.weights;
    for (name, v) in [
        ("p", w.p),
        ("q", w.q),
        ("beta1", w.beta1),
        ("beta2", w.beta2),
        ("gamma1", w.gamma1),
        ("gamma2", w.gamma2),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return bad(format!("weight {name} must be finite and ≥ 0, got {v}"));
        }
    }
    Ok(())
}

/// Column of a sample's variable: per sample [qx, qy, vx, vy, ax, ay].
const fn q_col(k: usize, d: usize) -> usize {
    6 * k + d
}
const fn v_col(k: usize, d: usize) -> usize {
    6 * k + 2 + d
}
const fn a_col(k: usize, d: usize) -> usize {
    6 * k + 4 + d
}

/// What an inequality row of the QP stands for, for diagnostics.
#[derive(Debug, Clone, Copy)]
enum RowKind {
    Accel { k: usize, d: usize },
    Corridor { k: usize },
    Separation { j: usize, k: usize },
    Slack,
}

/// The UAV's QP in clarabel's form: min ½xᵀPx + cᵀx s.t. Ax + s = b, s ∈ cones.
struct Qp {
    p: CscMatrix<f64>,
    c: Vec<f64>,
    a: CscMatrix<f64>,
    b: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
    /// Kind of each row after the equality block.
    kinds: Vec<RowKind>,
    n_eq: usize,
}

/// Sorted sparse triplets → CSC, summing duplicates and keeping explicit zeros (so the
/// pattern depends only on the problem's structure, which lets clarabel update in place).
fn csc(nrows: usize, ncols: usize, mut t: Vec<(usize, usize, f64)>) -> CscMatrix<f64> {
    t.sort_by_key(|&(r, c, _)| (c, r));
    let mut colptr = vec![0usize; ncols + 1];
    let mut rowval = Vec::with_capacity(t.len());
    let mut nzval: Vec<f64> = Vec::with_capacity(t.len());
    let mut last: Option<(usize, usize)> = None;
    for (r, c, v) in t {
        if last == Some((r, c)) {
            if let Some(x) = nzval.last_mut() {
                *x += v;
            }
            continue;
        }
        last = Some((r, c));
        rowval.push(r);
        nzval.push(v);
        colptr[c + 1] += 1;
    }
    for c in 0..ncols {
        colptr[c + 1] += colptr[c];
    }
    CscMatrix::new(nrows, ncols, colptr, rowval, nzval)
}

/// A half-plane of the separation linearization: n·(q_i^k − q_j^k) ≥ R_safe at sample k.
#[derive(Debug, Clone, Copy)]
struct HalfPlane {
    j: usize,
    k: usize,
    n: Vec2,
    other: Vec2,
}

/// The per-UAV data that stays fixed across SCP iterations.
struct UavData<'a> {
    problem: &'a FormationProblem,
    i: usize,
    /// The box of each sample: S^(k−1) ∩ S^k (both segments it ends lie in one corridor).
    boxes: Vec<Option<Rect>>,
    /// Per-sample formation target c_k and gain g (cost q‖c_k − g q^k‖²).
    targets: Vec<Vec2>,
    gain: f64,
}

impl UavData<'_> {
    fn samples(&self) -> usize {
        self.problem.center.len()
    }

    /// Builds the QP for the given half-planes; with `phase_one`, every inequality gets a
    /// slack and only the slacks are minimized (used to explain infeasibility).
    fn build(&self, planes: &[HalfPlane], phase_one: bool) -> Qp {
        let p = self.problem;
        let drone = &p.drones[self.i];
        let n = self.samples();
        let last = n - 1;
        let dt = p.dt;
        let w = &p.weights;
        let n_state = 6 * n;

        let mut rows = 0usize;
        let mut at: Vec<(usize, usize, f64)> = Vec::with_capacity(40 * n + 6 * planes.len());
        let mut b: Vec<f64> = Vec::with_capacity(16 * n + 4 * planes.len());

        // Equalities: the double integrator (14) and the fixed ends (13b).
        for k in 0..last {
            for d in 0..2 {
                at.push((rows, q_col(k + 1, d), 1.0));
                at.push((rows, q_col(k, d), -1.0));
                at.push((rows, v_col(k, d), -dt));
                b.push(0.0);
                rows += 1;
                at.push((rows, v_col(k + 1, d), 1.0));
                at.push((rows, v_col(k, d), -1.0));
                at.push((rows, a_col(k, d), -dt));
                b.push(0.0);
                rows += 1;
            }
        }
        for d in 0..2 {
            for (col, val) in [
                (q_col(0, d), drone.start[d]),
                (v_col(0, d), 0.0),
                (q_col(last, d), drone.goal[d]),
                (v_col(last, d), 0.0),
                // The last sample hovers: its acceleration only enters the cost.
                (a_col(last, d), 0.0),
            ] {
                at.push((rows, col, 1.0));
                b.push(val);
                rows += 1;
            }
        }
        let n_eq = rows;

        // Inequalities (Ax ≤ b). In phase one each gets its own slack column.
        let mut kinds = Vec::new();
        let mut slack_cols = 0usize;
        let mut ineq = |at: &mut Vec<(usize, usize, f64)>,
                        b: &mut Vec<f64>,
                        rows: &mut usize,
                        kinds: &mut Vec<RowKind>,
                        coeffs: &[(usize, f64)],
                        rhs: f64,
                        kind: RowKind,
                        slack: bool| {
            for &(c, v) in coeffs {
                at.push((*rows, c, v));
            }
            if slack {
                at.push((*rows, n_state + slack_cols, -1.0));
                slack_cols += 1;
            }
            b.push(rhs);
            kinds.push(kind);
            *rows += 1;
        };
        let a_lim = p.a_max - MARGIN_ACCEL;
        for k in 0..last {
            for d in 0..2 {
                let kind = RowKind::Accel { k, d };
                let col = a_col(k, d);
                ineq(
                    &mut at,
                    &mut b,
                    &mut rows,
                    &mut kinds,
                    &[(col, 1.0)],
                    a_lim,
                    kind,
                    phase_one,
                );
                ineq(
                    &mut at,
                    &mut b,
                    &mut rows,
                    &mut kinds,
                    &[(col, -1.0)],
                    a_lim,
                    kind,
                    phase_one,
                );
            }
        }
        for k in 1..last {
            let Some(bx) = self.boxes[k] else { continue };
            for d in 0..2 {
                let kind = RowKind::Corridor { k };
                let col = q_col(k, d);
                ineq(
                    &mut at,
                    &mut b,
                    &mut rows,
                    &mut kinds,
                    &[(col, 1.0)],
                    bx.max[d] - MARGIN_DISTANCE,
                    kind,
                    phase_one,
                );
                ineq(
                    &mut at,
                    &mut b,
                    &mut rows,
                    &mut kinds,
                    &[(col, -1.0)],
                    -(bx.min[d] + MARGIN_DISTANCE),
                    kind,
                    phase_one,
                );
            }
        }
        // Separation half-planes always carry a slack (elastic SCP).
        let r = p.r_safe + MARGIN_DISTANCE;
        for h in planes {
            // −n·q_i − σ ≤ −R_safe − n·q_j
            ineq(
                &mut at,
                &mut b,
                &mut rows,
                &mut kinds,
                &[(q_col(h.k, 0), -h.n.x), (q_col(h.k, 1), -h.n.y)],
                -r - h.n.dot(&h.other),
                RowKind::Separation { j: h.j, k: h.k },
                true,
            );
        }
        let n_slack = slack_cols;
        for s in 0..n_slack {
            at.push((rows, n_state + s, -1.0));
            b.push(0.0);
            kinds.push(RowKind::Slack);
            rows += 1;
        }
        let ncols = n_state + n_slack;

        // Cost.
        let mut pt: Vec<(usize, usize, f64)> = Vec::with_capacity(20 * n);
        let mut c = vec![0.0; ncols];
        if phase_one {
            c[n_state..].iter_mut().for_each(|x| *x = 1.0);
        } else {
            // Smoothness (10): s^k = β1 (v^(k+1) − v^k) + β2 (a^(k+1) − a^k), k = 1..L−1.
            for k in 1..last {
                for d in 0..2 {
                    let terms = [
                        (v_col(k, d), -w.beta1),
                        (v_col(k + 1, d), w.beta1),
                        (a_col(k, d), -w.beta2),
                        (a_col(k + 1, d), w.beta2),
                    ];
                    for &(ci, wi) in &terms {
                        for &(cj, wj) in &terms {
                            if ci <= cj {
                                pt.push((ci, cj, 2.0 * w.p * wi * wj));
                            }
                        }
                    }
                }
            }
            // Formation (11–12), k = 1..L: q‖c_k − g q^k‖².
            for k in 1..n {
                for d in 0..2 {
                    let col = q_col(k, d);
                    pt.push((col, col, 2.0 * w.q * self.gain * self.gain));
                    c[col] -= 2.0 * w.q * self.gain * self.targets[k][d];
                }
            }
            // Exact L1 penalty on separation slacks: far above any multiplier the
            // formation and smoothness terms can produce.
            let rho = 1e3 * (1.0 + w.q * self.gain * self.gain + w.p * (w.beta1 + w.beta2));
            c[n_state..].iter_mut().for_each(|x| *x = rho);
        }
        // Keep the P pattern independent of the weights' values (and never empty).
        for col in 0..n_state {
            pt.push((col, col, 0.0));
        }

        let n_ineq = rows - n_eq;
        Qp {
            p: csc(ncols, ncols, pt),
            c,
            a: csc(rows, ncols, at),
            b,
            cones: vec![ZeroConeT(n_eq), NonnegativeConeT(n_ineq)],
            kinds,
            n_eq,
        }
    }
}

fn solver_settings() -> DefaultSettings<f64> {
    DefaultSettings {
        verbose: false,
        // Needed for in-place data updates between SCP iterations.
        presolve_enable: false,
        input_sparse_dropzeros: false,
        max_iter: 200,
        // Optimality to 1e-6 is far below what a flight notices; feasibility keeps the
        // default 1e-8 so the distance margins above hold.
        tol_gap_abs: 1e-6,
        tol_gap_rel: 1e-6,
        ..DefaultSettings::default()
    }
}

fn status_name(s: SolverStatus) -> String {
    format!("{s:?}")
}

/// The candidate intervals (j, k) whose relative segment in `iterate` comes within
/// `threshold` of the origin.
fn close_intervals(
    iterate: &[Vec2],
    earlier: &[&[TrajectorySample]],
    threshold: f64,
) -> BTreeSet<(usize, usize)> {
    let mut out = BTreeSet::new();
    for (j, traj) in earlier.iter().enumerate() {
        for k in 0..iterate.len() - 1 {
            let d0 = iterate[k] - p2(traj[k].p);
            let d1 = iterate[k + 1] - p2(traj[k + 1].p);
            if segment_closest_to_origin(d0, d1).norm() < threshold {
                out.insert((j, k));
            }
        }
    }
    out
}

fn p2(p: [f64; 2]) -> Vec2 {
    Vec2::new(p[0], p[1])
}

fn optimize_one(
    problem: &FormationProblem,
    settings: &OptimizeSettings,
    i: usize,
    earlier: &[&[TrajectorySample]],
) -> Result<DroneSolution, OptimizeError> {
    let drone = &problem.drones[i];
    let n = problem.center.len();
    let last = n - 1;
    let t_of = |k: usize| k as f64 * problem.dt;
    let infeasible = |step: usize, violation: Violation| OptimizeError::Infeasible {
        id: drone.id,
        step,
        t: t_of(step),
        violation,
    };

    // Sample boxes: S^(k−1) ∩ S^k, so both ends of each segment share its corridor.
    let mut boxes = Vec::with_capacity(n);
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

    // Formation targets (11–12): m = γ1 (R_k(F_i − F_c) − q_i + q_c) + γ2 (R_k(F_i − F_j) − q_i + q_j).
    let w = &problem.weights;
    let f_c = problem.shape.iter().fold(Vec2::zeros(), |s, f| s + f) / problem.shape.len() as f64;
    let f_i = problem.shape[i];
    let with_neighbor = i > 0;
    let gain = w.gamma1 + if with_neighbor { w.gamma2 } else { 0.0 };
    let targets: Vec<Vec2> = (0..n)
        .map(|k| {
            let c = &problem.center[k];
            let rk = rotation(c.heading - problem.start_heading);
            let mut t = w.gamma1 * (rk * (f_i - f_c) + c.position());
            if with_neighbor {
                let f_j = problem.shape[i - 1];
                t += w.gamma2 * (rk * (f_i - f_j) + p2(earlier[i - 1][k].p));
            }
            t
        })
        .collect();
    let data = UavData {
        problem,
        i,
        boxes,
        targets,
        gain,
    };

    let mut candidates: BTreeSet<(usize, usize)> = BTreeSet::new();
    let mut solver: Option<(DefaultSolver<f64>, CscMatrix<f64>)> = None;
    let mut iterate: Option<Vec<f64>> = None;
    let mut total_ipm = 0u32;
    let mut scp = 0u32;
    let threshold = problem.r_safe + settings.candidate_margin;

    loop {
        // Linearize around the previous iterate (none on the first pass).
        let positions: Option<Vec<Vec2>> = iterate.as_ref().map(|x| {
            (0..n)
                .map(|k| Vec2::new(x[q_col(k, 0)], x[q_col(k, 1)]))
                .collect()
        });
        if let Some(pos) = &positions {
            candidates.extend(close_intervals(pos, earlier, threshold));
        }
        // Intervals run in order, so a run of violated intervals can keep one side.
        let mut planes: Vec<HalfPlane> = Vec::with_capacity(2 * candidates.len());
        let mut prev: Option<(usize, usize, Vec2)> = None;
        for &(j, k) in &candidates {
            let traj = earlier[j];
            let prev_n = prev.and_then(|(pj, pk, n)| (pj == j && pk + 1 == k).then_some(n));
            let nrm = match &positions {
                Some(pos) => interval_normal(&data, pos, traj, j, k, prev_n),
                None => fallback_normal(problem, i, j, k),
            };
            prev = Some((j, k, nrm));
            for kk in [k, k + 1] {
                planes.push(HalfPlane {
                    j,
                    k: kk,
                    n: nrm,
                    other: p2(traj[kk].p),
                });
            }
        }

        let qp = data.build(&planes, false);
        // Reuse the factorization structure when the pattern is unchanged.
        let reuse =
            matches!(&solver, Some((_, a)) if a.colptr == qp.a.colptr && a.rowval == qp.a.rowval);
        if reuse {
            if let Some((s, a)) = solver.as_mut() {
                let updated = s.update_A(&qp.a).and_then(|()| s.update_b(&qp.b));
                if updated.is_err() {
                    solver = None;
                } else {
                    *a = qp.a.clone();
                }
            }
        } else {
            solver = None;
        }
        if solver.is_none() {
            let s = DefaultSolver::new(&qp.p, &qp.c, &qp.a, &qp.b, &qp.cones, solver_settings())
                .map_err(|e| OptimizeError::Input(format!("UAV {}: {e}", drone.id)))?;
            solver = Some((s, qp.a.clone()));
        }
        let Some((s, _)) = solver.as_mut() else {
            unreachable!("solver was just created")
        };
        s.solve();
        scp += 1;
        total_ipm += s.solution.iterations;
        match s.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {}
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                return Err(explain_infeasible(&data, &planes, earlier, drone.id));
            }
            other => {
                return Err(OptimizeError::Solver {
                    id: drone.id,
                    status: status_name(other),
                    iterations: s.solution.iterations,
                });
            }
        }
        let x = s.solution.x.clone();
        let change = match &iterate {
            Some(prev) => (0..n)
                .map(|k| {
                    Vec2::new(
                        x[q_col(k, 0)] - prev[q_col(k, 0)],
                        x[q_col(k, 1)] - prev[q_col(k, 1)],
                    )
                    .norm()
                })
                .fold(0.0, f64::max),
            None => f64::INFINITY,
        };
        let pos: Vec<Vec2> = (0..n)
            .map(|k| Vec2::new(x[q_col(k, 0)], x[q_col(k, 1)]))
            .collect();
        // Worst true (continuous) separation of this iterate against every earlier UAV.
        let worst = worst_separation(&pos, earlier);
        let feasible = worst.is_none_or(|(_, _, dist)| dist >= problem.r_safe);
        let uncovered = !close_intervals(&pos, earlier, threshold).is_subset(&candidates);
        iterate = Some(x);

        let converged =
            feasible && !uncovered && (earlier.is_empty() || change < settings.tolerance);
        // With no earlier UAV there is nothing to convexify: one solve is exact.
        if converged || (feasible && !uncovered && candidates.is_empty()) {
            return Ok(finish(
                problem,
                drone,
                iterate.as_deref(),
                scp,
                total_ipm,
                ScpStatus::Converged,
                change,
            ));
        }
        if scp >= settings.max_scp_iterations {
            if feasible {
                return Ok(finish(
                    problem,
                    drone,
                    iterate.as_deref(),
                    scp,
                    total_ipm,
                    ScpStatus::IterationCap,
                    change,
                ));
            }
            let (j, k, dist) = worst.unwrap_or((0, 0, 0.0));
            return Err(infeasible(
                k,
                Violation::Separation {
                    other: problem.drones[j].id,
                    distance: dist,
                    r_safe: problem.r_safe,
                },
            ));
        }
    }
}

/// The side to keep UAV i on when nothing better is known: the formation's (the reference
/// relative vector), else the searched paths', else +x.
fn fallback_normal(problem: &FormationProblem, i: usize, j: usize, k: usize) -> Vec2 {
    let c = &problem.center[k];
    let reference =
        rotation(c.heading - problem.start_heading) * (problem.shape[i] - problem.shape[j]);
    let path_side = problem.drones[i].path[k] - problem.drones[j].path[k];
    [reference, path_side]
        .into_iter()
        .find(|v| v.norm() > 1e-9 && v.iter().all(|x| x.is_finite()))
        .map_or(Vec2::new(1.0, 0.0), |v| v.normalize())
}

/// The half-plane normal for interval [k, k+1] of UAV i against UAV j.
///
/// If the previous iterate keeps its distance along the interval, the normal points to the
/// closest point of the relative segment: the previous iterate then satisfies the new
/// half-planes, so the iteration never loses feasibility. If it does not, the normal points
/// from UAV j to the nearest point UAV i could actually occupy (its corridor box minus the
/// R_safe disc around j): linearizing at the violating iterate itself could point across a
/// narrow corridor, where no amount of moving helps, while this way a single file forms.
/// Within a run of violated intervals the side of the previous interval (`prev`) is kept
/// where a nearby point allows it: switching sides between consecutive intervals would ask
/// the relative position to jump across UAV j.
fn interval_normal(
    data: &UavData<'_>,
    pos: &[Vec2],
    traj: &[TrajectorySample],
    j: usize,
    k: usize,
    prev: Option<Vec2>,
) -> Vec2 {
    let problem = data.problem;
    let r = problem.r_safe + MARGIN_DISTANCE;
    let d0 = pos[k] - p2(traj[k].p);
    let d1 = pos[k + 1] - p2(traj[k + 1].p);
    let closest = segment_closest_to_origin(d0, d1);
    if closest.norm() >= r {
        return closest.normalize();
    }
    // The worse end decides.
    let s = if d0.norm() <= d1.norm() { k } else { k + 1 };
    let other = p2(traj[s].p);
    let options: Vec<(f64, Vec2)> = data.boxes[s]
        .map(|b| reachable_outside_disc(pos[s], &b, other, r))
        .unwrap_or_default()
        .into_iter()
        .map(|(d, p)| (d, p - other))
        .filter(|(_, v)| v.norm() > 1e-9)
        .collect();
    let nearest = options.iter().map(|o| o.0).fold(f64::INFINITY, f64::min);
    // Among the nearby options, the one on the preferred side: the previous interval's,
    // else the formation's.
    let side = prev.unwrap_or_else(|| fallback_normal(problem, data.i, j, k));
    let target = options
        .iter()
        .filter(|(d, _)| *d <= nearest + if prev.is_some() { r } else { 1e-9 })
        .map(|(_, v)| v.normalize())
        .max_by(|a, b| a.dot(&side).total_cmp(&b.dot(&side)));
    match target {
        Some(v) => v.normalize(),
        None if closest.norm() > 1e-3 => closest.normalize(),
        None => fallback_normal(problem, data.i, j, k),
    }
}

/// Points of `bx` at distance ≥ `r` from `c` that are locally nearest to `q` (on the circle
/// or the box's boundary), each with its distance from `q`; empty if the disc covers the
/// box.
fn reachable_outside_disc(q: Vec2, bx: &Rect, c: Vec2, r: f64) -> Vec<(f64, Vec2)> {
    let mut found: Vec<(f64, Vec2)> = Vec::new();
    let mut offer = |p: Vec2| {
        let inside = p.x >= bx.min.x - 1e-12
            && p.x <= bx.max.x + 1e-12
            && p.y >= bx.min.y - 1e-12
            && p.y <= bx.max.y + 1e-12;
        if inside && (p - c).norm() >= r * (1.0 - 1e-12) {
            found.push(((p - q).norm(), p));
        }
    };
    let radial = q - c;
    if radial.norm() > 1e-9 {
        offer(c + radial * (r / radial.norm()));
    }
    let corners = [
        bx.min,
        Vec2::new(bx.max.x, bx.min.y),
        bx.max,
        Vec2::new(bx.min.x, bx.max.y),
    ];
    for e in 0..4 {
        let (u, w) = (corners[e], corners[(e + 1) % 4]);
        let dir = w - u;
        let len2 = dir.norm_squared();
        if len2 <= 0.0 {
            offer(u);
            continue;
        }
        let at = |t: f64| u + dir * t.clamp(0.0, 1.0);
        offer(at((q - u).dot(&dir) / len2));
        offer(u);
        // Where the edge's line leaves the circle: |u + t·dir − c| = r.
        let f = u - c;
        let (qa, qb, qc) = (len2, 2.0 * f.dot(&dir), f.norm_squared() - r * r);
        let disc = qb * qb - 4.0 * qa * qc;
        if disc >= 0.0 {
            for t in [
                (-qb - disc.sqrt()) / (2.0 * qa),
                (-qb + disc.sqrt()) / (2.0 * qa),
            ] {
                if (0.0..=1.0).contains(&t) {
                    // Nudge outward so rounding cannot put it back inside.
                    let p = u + dir * t;
                    let out = p - c;
                    offer(c + out * ((r * (1.0 + 1e-12)) / out.norm().max(1e-300)));
                    offer(p);
                }
            }
        }
    }
    found
}

/// The pair (j, interval k, distance) with the smallest continuous distance below R_safe.
fn worst_separation(pos: &[Vec2], earlier: &[&[TrajectorySample]]) -> Option<(usize, usize, f64)> {
    let mut worst: Option<(usize, usize, f64)> = None;
    for (j, traj) in earlier.iter().enumerate() {
        for k in 0..pos.len() - 1 {
            let d =
                segment_closest_to_origin(pos[k] - p2(traj[k].p), pos[k + 1] - p2(traj[k + 1].p))
                    .norm();
            if worst.is_none_or(|(_, _, w)| d < w) {
                worst = Some((j, k, d));
            }
        }
    }
    worst
}

fn finish(
    problem: &FormationProblem,
    drone: &DroneProblem,
    x: Option<&[f64]>,
    scp: u32,
    ipm: u32,
    status: ScpStatus,
    change: f64,
) -> DroneSolution {
    let id = drone.id;
    let x = x.unwrap_or(&[]);
    let n = problem.center.len();
    let get = |c: usize| x.get(c).copied().unwrap_or(0.0);
    let trajectory = (0..n)
        .map(|k| TrajectorySample {
            t: k as f64 * problem.dt,
            p: [get(q_col(k, 0)), get(q_col(k, 1))],
            v: [get(v_col(k, 0)), get(v_col(k, 1))],
            a: [get(a_col(k, 0)), get(a_col(k, 1))],
        })
        .collect::<Vec<_>>();
    // The ends are equality constraints; write their exact values, not the solver's
    // 1e-10-accurate copies.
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

/// Phase one: every inequality gets a slack, the slacks' sum is minimized, and the row
/// with the largest slack is the constraint that has to give.
fn explain_infeasible(
    data: &UavData<'_>,
    planes: &[HalfPlane],
    earlier: &[&[TrajectorySample]],
    id: u32,
) -> OptimizeError {
    let problem = data.problem;
    let qp = data.build(planes, true);
    let t_of = |k: usize| k as f64 * problem.dt;
    let fallback = OptimizeError::Solver {
        id,
        status: "PrimalInfeasible (and the diagnosis failed)".into(),
        iterations: 0,
    };
    let Ok(mut s) = DefaultSolver::new(&qp.p, &qp.c, &qp.a, &qp.b, &qp.cones, solver_settings())
    else {
        return fallback;
    };
    s.solve();
    if !matches!(
        s.solution.status,
        SolverStatus::Solved | SolverStatus::AlmostSolved
    ) {
        return fallback;
    }
    // How far each inequality row is violated by the phase-one states (without its slack).
    let n_state = 6 * problem.center.len();
    let mut row_violation = vec![0.0f64; qp.kinds.len()];
    for (col, &xc) in s.solution.x.iter().enumerate().take(n_state) {
        for idx in qp.a.colptr[col]..qp.a.colptr[col + 1] {
            let r = qp.a.rowval[idx];
            if r >= qp.n_eq {
                row_violation[r - qp.n_eq] += qp.a.nzval[idx] * xc;
            }
        }
    }
    let mut best: Option<(usize, f64)> = None;
    for (r, kind) in qp.kinds.iter().enumerate() {
        if matches!(kind, RowKind::Slack) {
            continue;
        }
        let v = row_violation[r] - qp.b[qp.n_eq + r];
        if best.is_none_or(|(_, bv)| v > bv) {
            best = Some((r, v));
        }
    }
    let Some((r, by)) = best else { return fallback };
    let (step, violation) = match qp.kinds[r] {
        RowKind::Accel { k, d } => (
            k,
            Violation::Acceleration {
                axis: if d == 0 { 'x' } else { 'y' },
                needed: problem.a_max + by.max(0.0),
                limit: problem.a_max,
            },
        ),
        RowKind::Corridor { k } => (k, Violation::Corridor { by: by.max(0.0) }),
        RowKind::Separation { j, k } => {
            let _ = earlier;
            (
                k,
                Violation::Separation {
                    other: problem.drones[j].id,
                    distance: (problem.r_safe - by).max(0.0),
                    r_safe: problem.r_safe,
                },
            )
        }
        RowKind::Slack => return fallback,
    };
    OptimizeError::Infeasible {
        id,
        step,
        t: t_of(step),
        violation,
    }
}
