//! What went wrong, said so a person can act on it: the named violation (UAV, step,
//! constraint) and, when a QP is infeasible, the phase-one problem that finds it.

use std::fmt;

use clarabel::solver::{DefaultSolver, IPSolver, SolverStatus};

use super::qp::{RowKind, UavData, solver_settings};
use super::separation::HalfPlane;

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

/// Phase one: every inequality gets a slack, the slacks' sum is minimized, and the row
/// with the largest slack is the constraint that has to give.
pub(super) fn explain_infeasible(
    data: &UavData<'_>,
    planes: &[HalfPlane],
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
    let states = &s.solution.x[..qp.layout.columns().min(s.solution.x.len())];
    let room = qp.slacks(states);
    let mut best: Option<(usize, f64)> = None;
    for (r, kind) in qp.kinds.iter().enumerate() {
        if matches!(kind, RowKind::Slack) {
            continue;
        }
        let v = -room[r];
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
        RowKind::Separation { j, k } | RowKind::FarSeparation { j, k } => (
            k,
            Violation::Separation {
                other: problem.drones[j].id,
                distance: (problem.r_safe - by).max(0.0),
                r_safe: problem.r_safe,
            },
        ),
        RowKind::Slack => return fallback,
    };
    OptimizeError::Infeasible {
        id,
        step,
        t: t_of(step),
        violation,
    }
}
