//! The paper's priority order (fig. 5's directed graph): UAV 1, then 2, …, n, each by
//! sequential convexification against the already optimized trajectories of the UAVs
//! before it. Kept as an option, for comparison with the simultaneous scheme.

use std::collections::BTreeSet;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSolver, IPSolver, SolverStatus};

use super::diagnose::{OptimizeError, Violation, explain_infeasible};
use super::qp::{Qp, UavData, solver_settings, status_name};
use super::separation::{
    HalfPlane, close_intervals, fallback_normal, interval_normal, worst_separation,
};
use super::{
    DroneSolution, FormationProblem, OptimizeSettings, ScpStatus, finish, formation_targets,
};
use crate::planner::geometry::{Rect, Vec2, vec2};
use crate::planner::trajectory::TrajectorySample;

/// Optimizes every UAV in order, each against the trajectories of those before it.
pub(super) fn solve(
    problem: &FormationProblem,
    settings: &OptimizeSettings,
    boxes: &[Vec<Option<Rect>>],
) -> Result<Vec<DroneSolution>, OptimizeError> {
    let mut done: Vec<DroneSolution> = Vec::with_capacity(problem.drones.len());
    for (i, boxes) in boxes.iter().enumerate() {
        let earlier: Vec<&[TrajectorySample]> =
            done.iter().map(|d| d.trajectory.as_slice()).collect();
        let solution = solve_one(problem, settings, i, boxes, &earlier)?;
        done.push(solution);
    }
    Ok(done)
}

/// UAV i by sequential convexification against `earlier` (the UAVs before it).
fn solve_one(
    problem: &FormationProblem,
    settings: &OptimizeSettings,
    i: usize,
    boxes: &[Option<Rect>],
    earlier: &[&[TrajectorySample]],
) -> Result<DroneSolution, OptimizeError> {
    let drone = &problem.drones[i];
    let layout = super::qp::Layout::new(problem, i);
    let infeasible = |step: usize, violation: Violation| OptimizeError::Infeasible {
        id: drone.id,
        step,
        t: step as f64 * problem.dt,
        violation,
    };
    let neighbor: Option<Vec<Vec2>> =
        (i > 0).then(|| earlier[i - 1].iter().map(|s| vec2(s.p)).collect());
    let (targets, gain) = formation_targets(problem, i, neighbor.as_deref());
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
    let threshold = problem.separation_target() + settings.candidate_margin;

    loop {
        // Linearize around the previous iterate (none on the first pass).
        let positions: Option<Vec<Vec2>> = iterate.as_ref().map(|x| layout.positions(x));
        if let Some(pos) = &positions {
            candidates.extend(close_intervals(pos, earlier, threshold));
        }
        let planes = earlier_planes(&data, positions.as_deref(), earlier, &candidates);
        let qp = data.build(&planes, false);
        let s = solver_for(&mut solver, &qp, drone.id)?;
        s.solve();
        scp += 1;
        total_ipm += s.solution.iterations;
        match s.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {}
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                return Err(explain_infeasible(&data, &planes, drone.id));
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
        let pos = layout.positions(&x);
        let change = match &positions {
            Some(prev) => pos
                .iter()
                .zip(prev)
                .map(|(a, b)| (a - b).norm())
                .fold(0.0, f64::max),
            None => f64::INFINITY,
        };
        // Worst true (continuous) separation of this iterate against every earlier UAV.
        let worst = worst_separation(&pos, earlier);
        let feasible = worst.is_none_or(|(_, _, dist)| dist >= problem.r_safe);
        let uncovered = !close_intervals(&pos, earlier, threshold).is_subset(&candidates);
        iterate = Some(x);

        let done = |status| {
            finish(
                problem,
                i,
                iterate.as_deref(),
                (scp, total_ipm),
                status,
                change,
            )
        };
        let converged =
            feasible && !uncovered && (earlier.is_empty() || change < settings.tolerance);
        // With no earlier UAV there is nothing to convexify: one solve is exact.
        if converged || (feasible && !uncovered && candidates.is_empty()) {
            return Ok(done(ScpStatus::Converged));
        }
        if scp >= settings.max_scp_iterations {
            if feasible {
                return Ok(done(ScpStatus::IterationCap));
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

/// The half-planes UAV i keeps from the earlier UAVs' samples over the candidate intervals
/// (j, k), linearized at its `positions` (the formation's side on the first pass). The
/// intervals run in order, so a run of violated intervals can keep one side.
fn earlier_planes(
    data: &UavData,
    positions: Option<&[Vec2]>,
    earlier: &[&[TrajectorySample]],
    candidates: &BTreeSet<(usize, usize)>,
) -> Vec<HalfPlane> {
    let problem = data.problem;
    let mut planes: Vec<HalfPlane> = Vec::with_capacity(2 * candidates.len());
    let mut prev: Option<(usize, usize, Vec2)> = None;
    for &(j, k) in candidates {
        let traj = earlier[j];
        let prev_n = prev.and_then(|(pj, pk, n)| (pj == j && pk + 1 == k).then_some(n));
        let nrm = match positions {
            Some(pos) => interval_normal(data, pos, traj, j, k, prev_n),
            None => fallback_normal(problem, data.i, j, k),
        };
        prev = Some((j, k, nrm));
        for kk in [k, k + 1] {
            planes.push(HalfPlane {
                j,
                k: kk,
                n: nrm,
                other: vec2(traj[kk].p),
                distance: problem.separation_target(),
                far: false,
            });
        }
    }
    planes
}

/// The solver for `qp`: the previous one with its data updated where the constraint
/// matrix keeps its pattern (its factorization structure is reused), else a new one.
fn solver_for<'s>(
    solver: &'s mut Option<(DefaultSolver<f64>, CscMatrix<f64>)>,
    qp: &Qp,
    id: u32,
) -> Result<&'s mut DefaultSolver<f64>, OptimizeError> {
    let reuse =
        matches!(&*solver, Some((_, a)) if a.colptr == qp.a.colptr && a.rowval == qp.a.rowval);
    if reuse && let Some((s, a)) = solver.as_mut() {
        if s.update_A(&qp.a).and_then(|()| s.update_b(&qp.b)).is_ok() {
            *a = qp.a.clone();
        } else {
            *solver = None;
        }
    } else {
        *solver = None;
    }
    if solver.is_none() {
        let s = DefaultSolver::new(&qp.p, &qp.c, &qp.a, &qp.b, &qp.cones, solver_settings())
            .map_err(|e| OptimizeError::Input(format!("UAV {id}: {e}")))?;
        *solver = Some((s, qp.a.clone()));
    }
    match solver.as_mut() {
        Some((s, _)) => Ok(s),
        None => unreachable!("solver was just created"),
    }
}
