//! The simultaneous scheme: rounds in which every UAV solves its QP at once, against the
//! other UAVs' trajectories of the round before (the first round against the searched
//! paths), with each close pair's separation split between the two
//! ([`split_planes`](super::separation::split_planes)). A round's QPs are independent, so
//! they run on scoped worker threads, one per core. Each QP is first solved without the
//! bound rows that have room to spare at the UAV's previous trajectory, then checked
//! against all of them ([`WATCH_ACCEL`]).

use std::collections::HashMap;

use clarabel::solver::{DefaultSolver, IPSolver, SolverStatus};

use super::diagnose::{OptimizeError, Violation, explain_infeasible};
use super::qp::{Layout, Qp, RowKind, UavData, solver_settings, status_name};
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
        let references: Vec<Vec<f64>> = (0..n_uav)
            .map(|i| {
                states[i]
                    .clone()
                    .unwrap_or_else(|| layouts[i].columns_at(&positions[i]))
            })
            .collect();
        let solved = run_round(problem, boxes, &positions, &planes, &references, threads);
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
            let drones = (0..n_uav)
                .map(|i| {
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
    references: &[Vec<f64>],
    threads: usize,
) -> Vec<Solved> {
    let n_uav = problem.drones.len();
    let one = |i: usize| solve_uav(problem, &boxes[i], positions, &planes[i], &references[i], i);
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

/// The first solve of a round leaves out the bound rows with room to spare at the UAV's
/// previous trajectory: acceleration rows with more than [`WATCH_ACCEL`] · a_max, corridor
/// rows with more than [`WATCH_DISTANCE`]. Most samples cruise far from both, and every row
/// left out shrinks the KKT system clarabel factors each iteration (on swarm16 about 85 % of
/// the rows). The solution is then checked against every row; where it violates one, the
/// rows of that kind within [`WATCH_WINDOW`] samples of it are added (an acceleration pushed
/// back at one sample moves to its neighbours), with every row it comes within the same
/// room of, and the QP is solved again: what is returned satisfies all the rows.
const WATCH_ACCEL: f64 = 0.5;
/// See [`WATCH_ACCEL`], m.
const WATCH_DISTANCE: f64 = 1.0;
/// See [`WATCH_ACCEL`], samples.
const WATCH_WINDOW: usize = 3;
/// After this many solves with rows left out, the QP is solved with all of them.
const WATCH_SOLVES: u32 = 6;

/// Whether a bound row has little room: true for the rows that are always kept.
fn tight(kind: &RowKind, room: f64, a_max: f64) -> bool {
    match kind {
        RowKind::Accel { .. } => room < WATCH_ACCEL * a_max,
        RowKind::Corridor { .. } => room < WATCH_DISTANCE,
        RowKind::Separation { .. } | RowKind::Slack => true,
    }
}

/// The rows to solve with at `x`: the tight ones ([`tight`]).
fn watched_rows(qp: &Qp, x: &[f64], a_max: f64) -> Vec<bool> {
    qp.slacks(x)
        .iter()
        .zip(&qp.kinds)
        .map(|(&room, kind)| tight(kind, room, a_max))
        .collect()
}

/// Adds to `keep` what a solution `x` of the kept rows asks for; false if it violates no
/// row left out (and so satisfies the whole QP).
fn widen(qp: &Qp, x: &[f64], a_max: f64, keep: &mut [bool]) -> bool {
    let room = qp.slacks(x);
    let step = |kind: &RowKind| match kind {
        RowKind::Accel { k, .. } | RowKind::Corridor { k } => Some(*k),
        _ => None,
    };
    let mut hit: Vec<(bool, usize)> = Vec::new();
    for ((&r, &kept), kind) in room.iter().zip(keep.iter()).zip(&qp.kinds) {
        if !kept
            && r < 0.0
            && let Some(k) = step(kind)
        {
            hit.push((matches!(kind, RowKind::Accel { .. }), k));
        }
    }
    if hit.is_empty() {
        return false;
    }
    for ((kept, kind), &r) in keep.iter_mut().zip(&qp.kinds).zip(&room) {
        let near = step(kind).is_some_and(|k| {
            let accel = matches!(kind, RowKind::Accel { .. });
            hit.iter()
                .any(|&(a, h)| a == accel && k.abs_diff(h) <= WATCH_WINDOW)
        });
        *kept |= near || tight(kind, r, a_max);
    }
    true
}

/// UAV i's QP of one round: its half-planes, and the formation term against UAV i − 1's
/// previous-round positions; `reference` is its previous state (the watched rows').
fn solve_uav(
    problem: &FormationProblem,
    boxes: &[Option<Rect>],
    positions: &[Vec<Vec2>],
    planes: &[HalfPlane],
    reference: &[f64],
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
    let full = data.build(planes, false);
    let mut keep = watched_rows(&full, reference, problem.a_max);
    let mut iterations = 0;
    let mut solves = 0;
    loop {
        solves += 1;
        if solves > WATCH_SOLVES {
            keep.fill(true);
        }
        let qp = full.with_rows(&keep);
        let mut s = DefaultSolver::new(&qp.p, &qp.c, &qp.a, &qp.b, &qp.cones, solver_settings())
            .map_err(|e| OptimizeError::Input(format!("UAV {id}: {e}")))?;
        s.solve();
        iterations += s.solution.iterations;
        tracing::trace!(
            id,
            solves,
            rows = qp.b.len(),
            of = full.b.len(),
            "QP solved"
        );
        match s.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {}
            // Fewer rows than the whole QP: it is infeasible too, and phase one sees all.
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                return Err(explain_infeasible(&data, planes, id));
            }
            other => {
                return Err(OptimizeError::Solver {
                    id,
                    status: status_name(other),
                    iterations,
                });
            }
        }
        if !widen(&full, &s.solution.x, problem.a_max, &mut keep) {
            // The stopping rule compares objectives across rounds, whose targets move, so
            // it needs the constant the QP leaves out.
            return Ok((
                s.solution.x.clone(),
                iterations,
                s.solution.obj_val + full.constant,
            ));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::geometry::CenterPose;
    use crate::planner::optimize::DroneProblem;
    use crate::scenario::Weights;

    /// One UAV flying 6 m along x in a corridor 3 m wide, its formation target 3 m to the
    /// side of it: at the straight searched path every bound row has room, so the first
    /// solve leaves them all out and its solution runs off to the target.
    fn pulled_aside() -> (FormationProblem, Vec<Option<Rect>>) {
        let n = 31;
        let corridor = Rect::new(Vec2::new(-1.0, -1.5), Vec2::new(7.0, 1.5));
        let path: Vec<Vec2> = (0..n)
            .map(|k| Vec2::new(6.0 * k as f64 / (n - 1) as f64, 0.0))
            .collect();
        let problem = FormationProblem {
            dt: 0.2,
            a_max: 2.0,
            r_safe: 0.4,
            flight_margin: 0.0,
            weights: Weights::default(),
            shape: vec![Vec2::zeros()],
            start_heading: 0.0,
            center: path
                .iter()
                .map(|p| CenterPose {
                    x: p.x,
                    y: 3.0,
                    heading: 0.0,
                })
                .collect(),
            drones: vec![DroneProblem {
                id: 1,
                start: path[0],
                goal: path[n - 1],
                path: path.clone(),
                corridors: vec![corridor; n],
            }],
        };
        (problem, vec![Some(corridor); n])
    }

    #[test]
    fn a_solution_with_rows_left_out_is_solved_again_until_every_row_holds() {
        let (problem, boxes) = pulled_aside();
        let layout = Layout::new(&problem, 0);
        let positions = vec![problem.drones[0].path.clone()];
        let reference = layout.columns_at(&positions[0]);
        let (x, _, _) = solve_uav(&problem, &boxes, &positions, &[], &reference, 0).unwrap();

        let (targets, gain) = formation_targets(&problem, 0, None);
        let full = UavData {
            problem: &problem,
            i: 0,
            boxes: &boxes,
            targets,
            gain,
        }
        .build(&[], false);
        let left_out: Vec<bool> = watched_rows(&full, &reference, problem.a_max)
            .iter()
            .map(|kept| !kept)
            .collect();
        assert!(left_out.iter().filter(|&&l| l).count() > full.b.len() / 2);
        let room = full.slacks(&x);
        // Every row holds, to the solver's feasibility tolerance.
        let worst = room.iter().copied().fold(f64::INFINITY, f64::min);
        assert!(worst > -1e-7, "a row is violated by {worst}");
        // And some that the first solve left out bind: without the check they would not hold.
        let binding = room
            .iter()
            .zip(&left_out)
            .filter(|&(&r, &l)| l && r < 1e-6)
            .count();
        assert!(
            binding > 0,
            "no row left out at the reference binds at the solution"
        );
        let y_max = layout
            .positions(&x)
            .iter()
            .map(|p| p.y)
            .fold(f64::NEG_INFINITY, f64::max);
        assert!((1.4..=1.5).contains(&y_max), "flew at y = {y_max}");
    }
}
