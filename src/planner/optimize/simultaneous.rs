//! The simultaneous scheme: rounds in which every UAV solves its QP at once, against the
//! other UAVs' trajectories of the round before (the first round against the searched
//! paths), with each close pair's separation split between the two
//! ([`split_planes`](super::separation::split_planes)). A round's QPs are independent, so
//! they run on scoped worker threads, one per core.

use std::collections::HashMap;

use clarabel::solver::{DefaultSolver, IPSolver, SolverStatus};

use super::diagnose::{OptimizeError, Violation, explain_infeasible};
use super::qp::{Layout, UavData, solver_settings, status_name};
use super::separation::{HalfPlane, split_planes, worst_pair};
use super::{
    DAMPED_FROM, FormationProblem, OptimizeSettings, Optimized, Scheme, ScpStatus, finish,
    formation_targets,
};
use crate::planner::geometry::{Rect, Vec2};

/// One UAV's QP solution in a round: the state vector, interior-point iterations and the
/// objective's value.
type Solved = Result<(Vec<f64>, u32, f64), OptimizeError>;

/// The rounds stop once they are feasible and the summed objective changes by less than
/// this fraction between rounds (or nothing moves more than the tolerance): samples may
/// still trade centimetres where pairs brush past each other, but the plan no longer
/// improves.
const OBJECTIVE_TOLERANCE: f64 = 1e-2;

pub(super) fn solve(
    problem: &FormationProblem,
    settings: &OptimizeSettings,
    boxes: &[Vec<Option<Rect>>],
) -> Result<Optimized, OptimizeError> {
    let n_uav = problem.drones.len();
    let threads = match settings.threads {
        0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
        t => t,
    }
    .min(n_uav)
    .max(1);
    let threshold = problem.separation_target() + settings.candidate_margin;
    let layouts: Vec<Layout> = (0..n_uav).map(|i| Layout::new(problem, i)).collect();

    // Round 0 linearizes around the searched paths, which keep the formation's spacing
    // (or R_safe, where it is squeezed) wherever the map lets them.
    let mut positions: Vec<Vec<Vec2>> = problem.drones.iter().map(|d| d.path.clone()).collect();
    let mut states: Vec<Option<Vec<f64>>> = vec![None; n_uav];
    let mut normals = HashMap::new();
    let mut solves = vec![0u32; n_uav];
    let mut ipm = vec![0u32; n_uav];
    let mut change = vec![f64::INFINITY; n_uav];
    let mut round = 0u32;
    let mut last_objective = f64::INFINITY;
    loop {
        let planes = split_planes(problem, boxes, &positions, threshold, &mut normals);
        let solved = run_round(problem, boxes, &positions, &planes, threads);
        round += 1;
        let mut objective = 0.0;
        let step = if round > DAMPED_FROM {
            settings.damping.clamp(0.0, 1.0)
        } else {
            1.0
        };
        for (i, result) in solved.into_iter().enumerate() {
            let (mut x, iterations, value) = result?;
            objective += value;
            // The state only: the slack columns vary with the planes.
            x.truncate(layouts[i].columns());
            solves[i] += 1;
            ipm[i] += iterations;
            let x = match &states[i] {
                Some(prev) if step < 1.0 => prev
                    .iter()
                    .zip(&x)
                    .map(|(a, b)| a + step * (b - a))
                    .collect(),
                _ => x,
            };
            let pos = layouts[i].positions(&x);
            change[i] = pos
                .iter()
                .zip(&positions[i])
                .map(|(a, b)| (a - b).norm())
                .fold(0.0, f64::max);
            positions[i] = pos;
            states[i] = Some(x);
        }
        let worst = worst_pair(&positions);
        let feasible = worst.is_none_or(|w| w.3 >= problem.r_safe);
        let moved = change.iter().copied().fold(0.0, f64::max);
        tracing::debug!(
            round,
            moved,
            objective,
            worst = worst.map_or(f64::INFINITY, |w| w.3),
            planes = planes.iter().map(Vec::len).sum::<usize>(),
            "simultaneous round"
        );
        let settled =
            (objective - last_objective).abs() <= OBJECTIVE_TOLERANCE * objective.abs().max(1.0);
        last_objective = objective;
        let converged = feasible && (moved < settings.tolerance || (round > 1 && settled));
        if converged || round >= settings.max_scp_iterations {
            if !feasible {
                let (i, j, k, distance) = worst.unwrap_or((0, 0, 0, 0.0));
                // Name the later UAV of the pair, as the ordered scheme would.
                let (a, b) = (problem.drones[i].id, problem.drones[j].id);
                return Err(OptimizeError::Infeasible {
                    id: b,
                    step: k,
                    t: k as f64 * problem.dt,
                    violation: Violation::Separation {
                        other: a,
                        distance,
                        r_safe: problem.r_safe,
                    },
                });
            }
            let status = if converged {
                ScpStatus::Converged
            } else {
                ScpStatus::IterationCap
            };
            let drones = problem
                .drones
                .iter()
                .enumerate()
                .map(|(i, _)| {
                    finish(
                        problem,
                        i,
                        states[i].as_deref(),
                        solves[i],
                        ipm[i],
                        status,
                        change[i],
                    )
                })
                .collect();
            return Ok(Optimized {
                drones,
                scheme: Scheme::Simultaneous,
                rounds: round,
            });
        }
    }
}

/// Solves every UAV's QP of one round, on `threads` scoped threads (UAV i on thread
/// i mod threads). Results in drone order.
fn run_round(
    problem: &FormationProblem,
    boxes: &[Vec<Option<Rect>>],
    positions: &[Vec<Vec2>],
    planes: &[Vec<HalfPlane>],
    threads: usize,
) -> Vec<Solved> {
    let n_uav = problem.drones.len();
    let one = |i: usize| solve_uav(problem, &boxes[i], positions, &planes[i], i);
    if threads <= 1 {
        return (0..n_uav).map(one).collect();
    }
    let mut out: Vec<Option<Solved>> = (0..n_uav).map(|_| None).collect();
    std::thread::scope(|scope| {
        let workers: Vec<_> = (0..threads)
            .map(|t| {
                let one = &one;
                scope.spawn(move || {
                    (t..n_uav)
                        .step_by(threads)
                        .map(|i| (i, one(i)))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        for w in workers {
            match w.join() {
                Ok(done) => {
                    for (i, r) in done {
                        out[i] = Some(r);
                    }
                }
                Err(panic) => std::panic::resume_unwind(panic),
            }
        }
    });
    out.into_iter()
        .enumerate()
        .map(|(i, r)| {
            r.unwrap_or_else(|| {
                Err(OptimizeError::Input(format!(
                    "UAV {}: no result from its worker",
                    problem.drones[i].id
                )))
            })
        })
        .collect()
}

/// UAV i's QP of one round: its half-planes, and the formation term against UAV i − 1's
/// previous-round positions.
fn solve_uav(
    problem: &FormationProblem,
    boxes: &[Option<Rect>],
    positions: &[Vec<Vec2>],
    planes: &[HalfPlane],
    i: usize,
) -> Solved {
    let id = problem.drones[i].id;
    let neighbor = (i > 0).then(|| positions[i - 1].as_slice());
    let (targets, gain) = formation_targets(problem, i, neighbor);
    let data = UavData {
        problem,
        i,
        boxes,
        targets,
        gain,
    };
    let qp = data.build(planes, false);
    // The stopping rule compares objectives across rounds, whose targets move, so it
    // needs the constant the QP leaves out.
    let constant = qp.constant;
    let mut s = DefaultSolver::new(&qp.p, &qp.c, &qp.a, &qp.b, &qp.cones, solver_settings())
        .map_err(|e| OptimizeError::Input(format!("UAV {id}: {e}")))?;
    s.solve();
    match s.solution.status {
        SolverStatus::Solved | SolverStatus::AlmostSolved => Ok((
            s.solution.x.clone(),
            s.solution.iterations,
            s.solution.obj_val + constant,
        )),
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
            Err(explain_infeasible(&data, planes, id))
        }
        other => Err(OptimizeError::Solver {
            id,
            status: status_name(other),
            iterations: s.solution.iterations,
        }),
    }
}
