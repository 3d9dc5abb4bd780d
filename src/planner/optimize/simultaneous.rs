//! The simultaneous scheme: rounds in which every UAV solves its QP at once, against the
//! other UAVs' trajectories of the round before, with each close pair's separation split
//! between the two. A free round first solves every UAV without separation rows, from the
//! searched paths ([`free_round`]), so that round 1 splits the pairs where the UAVs would
//! meet; round 1 splits them along the sides they pass on there, or the formation's sides
//! where they would nearly collide, and holds the formation's neighbours apart too
//! ([`split_planes`](super::split::split_planes)). A round's QPs are independent, so they
//! run on scoped worker threads, one per core. Each QP is first solved without the bound
//! rows that have room to spare at the UAV's previous trajectory (and the far pairs' rows),
//! then checked against all of them ([`super::watch`]). A UAV whose inputs did not move
//! keeps its trajectory when that satisfies its new QP ([`Round::idle`]).
//!
//! From round [`MARGIN_CHECKED_FROM`] on, when the problem names its obstacles, each round
//! checks what the flown curves keep ([`uncovered_deviation`]) and, where a curve would
//! stray past the flight margin into an obstacle or another UAV's curve, plans the next
//! round with the margin raised; the rounds converge only with a margin that covers them.
//!
//! Once they converge, the UAVs pressing on their dividing lines are solved together in
//! small clusters ([`joint`]); a cluster's trajectories are kept only where the plan with
//! them stays separated and covered ([`join_pressed`]).

use std::borrow::Cow;
use std::collections::HashMap;

use clarabel::solver::{DefaultSolver, IPSolver, SolverStatus};

use super::diagnose::{OptimizeError, Violation, explain_infeasible};
use super::flown::uncovered_deviation;
use super::joint::{self, Settled};
use super::qp::{FixedQp, Layout, Qp, UavData, solver_settings, status_name};
use super::separation::HalfPlane;
use super::split::{RoundOne, split_planes, worst_pair, worst_pair_where};
use super::watch::{WATCH_SOLVES, watched_rows, widen};
use super::{
    DAMPED_FROM, DroneSolution, FormationProblem, OptimizeSettings, Optimized, Scheme, ScpStatus,
    finish, formation_targets, sample_boxes,
};
use crate::planner::geometry::{Rect, Vec2};
use crate::planner::parallel;

/// One UAV's QP solution in a round.
struct UavSolution {
    /// The state (and slack) columns.
    x: Vec<f64>,
    /// Interior-point iterations over its solves.
    iterations: u32,
    /// The objective's value, with the constant the QP leaves out.
    objective: f64,
}

type Solved = Result<UavSolution, OptimizeError>;

/// The order a round takes the UAVs in: the slowest to solve in the round before first
/// (longest processing time first), so the round does not end waiting on one long QP
/// started last. Ties, and the first round, in drone order.
fn slowest_first(seconds: &[f64]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..seconds.len()).collect();
    order.sort_by(|&a, &b| seconds[b].total_cmp(&seconds[a]));
    order
}

/// The rounds stop once two rounds in a row are feasible and their summed objectives
/// differ by less than this fraction (or nothing moves more than the tolerance): samples may
/// still trade centimetres where pairs brush past each other, but the plan no longer
/// improves.
const OBJECTIVE_TOLERANCE: f64 = 1e-2;

pub(super) fn solve(
    given: &FormationProblem,
    settings: &OptimizeSettings,
    given_boxes: &[Vec<Option<Rect>>],
) -> Result<Optimized, OptimizeError> {
    // The problem and its sample boxes as the rounds have raised the flight margin.
    let mut problem = Cow::Borrowed(given);
    let mut boxes = Cow::Borrowed(given_boxes);
    let n_uav = problem.drones.len();
    let threads = parallel::threads(settings.threads, n_uav);
    let mut at = Iterates::start(&problem);
    let mut fixed = fixed_parts(&problem, &boxes, &at.positions, threads);
    let free = settings.free_round && !settings.keep_sides;
    if free {
        free_round(&problem, &boxes, &fixed, &mut at, threads)?;
    }
    let mut normals = HashMap::new();
    let mut round = 0u32;
    // The summed objective of the round before, if that round was feasible.
    let mut last_feasible: Option<f64> = None;
    loop {
        let threshold = problem.separation_target() + settings.candidate_margin;
        let planes = split_planes(
            &problem,
            &boxes,
            &at.positions,
            threshold,
            // The free round's sides are where the UAVs want to fly; the searched paths'
            // may be squeezed or swapped.
            (round == 0 && !settings.keep_sides).then_some(if free {
                RoundOne::Free
            } else {
                RoundOne::Searched
            }),
            &mut normals,
            threads,
        );
        let references = at.references();
        let idle = at.idle(&planes, settings.tolerance);
        // The round's inputs outlive its solutions: the joint stage solves the same QPs.
        let previous = at.positions.clone();
        let round_data = Round {
            idle: &idle,
            problem: &problem,
            boxes: &boxes,
            fixed: &fixed,
            positions: &previous,
            planes: &planes,
            references: &references,
        };
        let started = std::time::Instant::now();
        let solved = run_round(&round_data, &slowest_first(&at.seconds), threads)?;
        let ms = started.elapsed().as_secs_f64() * 1e3;
        round += 1;
        let step = if round > DAMPED_FROM {
            settings.damping.clamp(0.0, 1.0)
        } else {
            1.0
        };
        let objective = at.take(solved, step);
        let worst = worst_pair(&at.positions);
        let feasible = worst.is_none_or(|w| w.3 >= problem.r_safe);
        let moved = at.change.iter().copied().fold(0.0, f64::max);
        let deviation = match &problem.obstacles {
            Some(obstacles) if round >= MARGIN_CHECKED_FROM => {
                uncovered_deviation(&problem, obstacles, &at.positions)
            }
            _ => 0.0,
        };
        let margin_short = deviation > problem.flight_margin;
        tracing::debug!(
            round,
            moved,
            objective,
            worst = worst.map_or(f64::INFINITY, |w| w.3),
            // The closest pair (UAV indices) and interval, for reading a round's log.
            closest = ?worst.map(|w| (w.0, w.1, w.2)),
            planes = planes.iter().map(Vec::len).sum::<usize>(),
            margin = problem.flight_margin,
            deviation,
            idle = idle.iter().filter(|&&b| b).count(),
            ms,
            "simultaneous round"
        );
        // Only two feasible rounds in a row compare: an infeasible round's objective says
        // nothing of where the rounds are going (a six-UAV map stopped in round 3, its
        // objective within 0.4 % of round 2's infeasible one, 9.9 % above the ordered
        // plan; round 7 is 1.2 % below it).
        let settled = last_feasible.is_some_and(|last: f64| {
            (objective - last).abs() <= OBJECTIVE_TOLERANCE * objective.abs().max(1.0)
        });
        last_feasible = feasible.then_some(objective);
        let converged = feasible && !margin_short && (moved < settings.tolerance || settled);
        if converged || round >= settings.max_scp_iterations {
            if !feasible {
                return Err(too_close(&problem, worst.unwrap_or((0, 0, 0, 0.0))));
            }
            let (status, joined) = if converged {
                let joined = join_pressed(&round_data, &mut at, settings.joint_cluster, threads);
                (ScpStatus::Converged, joined)
            } else {
                (ScpStatus::IterationCap, 0)
            };
            return Ok(Optimized {
                drones: at.finish(&problem, status),
                scheme: Scheme::Simultaneous,
                rounds: round + u32::from(free),
                joined,
                flight_margin: problem.flight_margin,
            });
        }
        if margin_short {
            // The flown curves stray more than the margin planned for: plan the next round
            // with a quarter more than they strayed.
            problem.to_mut().flight_margin = MARGIN_GROWTH * deviation;
            boxes = Cow::Owned(sample_boxes(&problem)?);
            fixed = fixed_parts(&problem, &boxes, &at.positions, threads);
        }
    }
}

/// The free round ([`OptimizeSettings::free_round`]): every UAV solves its QP without a
/// separation row, its formation term against its neighbour's searched path, and takes the
/// whole step; round 1 starts from these trajectories.
fn free_round(
    problem: &FormationProblem,
    boxes: &[Vec<Option<Rect>>],
    fixed: &[FixedQp],
    at: &mut Iterates,
    threads: usize,
) -> Result<(), OptimizeError> {
    let n_uav = problem.drones.len();
    let planes = vec![Vec::new(); n_uav];
    let references = at.references();
    let round = Round {
        idle: &vec![false; n_uav],
        problem,
        boxes,
        fixed,
        positions: &at.positions,
        planes: &planes,
        references: &references,
    };
    let solved = run_round(&round, &slowest_first(&at.seconds), threads)?;
    let objective = at.take(solved, 1.0);
    tracing::debug!(objective, "free round");
    Ok(())
}

/// Every UAV's iterate over the rounds, and what its solves cost.
struct Iterates {
    layouts: Vec<Layout>,
    /// The positions of the last round (before the first: the searched paths, which keep
    /// the formation's spacing, or R_safe where it is squeezed, wherever the map lets them).
    positions: Vec<Vec<Vec2>>,
    /// The state columns of the last round (none before round 1).
    states: Vec<Option<Vec<f64>>>,
    /// How far each UAV's samples moved at most in the last round, m.
    change: Vec<f64>,
    /// The seconds each UAV's QP took in the last round ([`slowest_first`]).
    seconds: Vec<f64>,
    /// QP solves and interior-point iterations per UAV.
    solves: Vec<u32>,
    ipm: Vec<u32>,
}

impl Iterates {
    fn start(problem: &FormationProblem) -> Self {
        let n = problem.drones.len();
        Self {
            layouts: (0..n).map(|i| Layout::new(problem, i)).collect(),
            positions: problem.drones.iter().map(|d| d.path.clone()).collect(),
            states: vec![None; n],
            change: vec![f64::INFINITY; n],
            seconds: vec![0.0; n],
            solves: vec![0; n],
            ipm: vec![0; n],
        }
    }

    /// Each UAV's last state, or its columns at its positions before round 1.
    fn references(&self) -> Vec<Vec<f64>> {
        (0..self.positions.len())
            .map(|i| {
                self.states[i]
                    .clone()
                    .unwrap_or_else(|| self.layouts[i].columns_at(&self.positions[i]))
            })
            .collect()
    }

    /// The UAVs that, with their formation neighbour and every separation partner in
    /// `planes`, moved less than `tolerance` in the last round ([`Round::idle`]).
    fn idle(&self, planes: &[Vec<HalfPlane>], tolerance: f64) -> Vec<bool> {
        let quiet = |j: usize| self.change[j] < tolerance;
        (0..self.positions.len())
            .map(|i| quiet(i) && (i == 0 || quiet(i - 1)) && planes[i].iter().all(|h| quiet(h.j)))
            .collect()
    }

    /// Takes a round's solutions (in drone order, with their seconds), each a `step` of the
    /// way from the last state; returns their summed objective.
    fn take(&mut self, solved: Vec<(UavSolution, f64)>, step: f64) -> f64 {
        let mut objective = 0.0;
        for (i, (solution, took)) in solved.into_iter().enumerate() {
            let UavSolution {
                mut x,
                iterations,
                objective: value,
            } = solution;
            self.seconds[i] = took;
            objective += value;
            self.solves[i] += 1;
            self.ipm[i] += iterations;
            // The state only: the slack columns vary with the planes.
            x.truncate(self.layouts[i].columns());
            let x = damped(self.states[i].as_deref(), x, step);
            let pos = self.layouts[i].positions(&x);
            self.change[i] = largest_move(&pos, &self.positions[i]);
            self.positions[i] = pos;
            self.states[i] = Some(x);
        }
        objective
    }

    /// Every UAV's solution from its last state.
    fn finish(&self, problem: &FormationProblem, status: ScpStatus) -> Vec<DroneSolution> {
        (0..self.positions.len())
            .map(|i| {
                let counts = (self.solves[i], self.ipm[i]);
                let x = self.states[i].as_deref();
                finish(problem, i, x, counts, status, self.change[i])
            })
            .collect()
    }
}

/// The joint stage ([`joint`]) on the round that settled the rounds, in clusters of at most
/// `cap` UAVs (none below 2). Its trajectories are kept only if every pair stays R_safe
/// apart and, where the problem names its obstacles, the flown curves stay within the
/// margin, as the round's had to; returns the number of UAVs it moved.
fn join_pressed(round: &Round, at: &mut Iterates, cap: usize, threads: usize) -> u32 {
    let Some(states) = at.states.iter().cloned().collect::<Option<Vec<_>>>() else {
        return 0;
    };
    let problem = round.problem;
    let qp = |i: usize| round.qp(i);
    let settled = Settled {
        qp: &qp,
        planes: round.planes,
        states: &states,
        positions: &at.positions,
        a_max: problem.a_max,
    };
    let clusters = if cap >= 2 {
        joint::clusters(&settled, cap)
    } else {
        Vec::new()
    };
    if clusters.is_empty() {
        return 0;
    }
    // A cluster moves its UAVs more than a round does (metres on swarm16), past UAVs they
    // had no half-plane against: each is kept only if the plan with it is still separated
    // and covered, the most improving first.
    let mut positions = at.positions.clone();
    let mut joined = 0;
    let mut kept = 0;
    let mut gain = 0.0;
    let started = std::time::Instant::now();
    for cluster in joint::solve(&settled, &clusters, threads) {
        let mut trial = positions.clone();
        let mut member = vec![false; trial.len()];
        for (i, x) in &cluster.states {
            trial[*i] = at.layouts[*i].positions(x);
            member[*i] = true;
        }
        if !keeps_cluster(problem, &trial, &member) {
            continue;
        }
        positions = trial;
        kept += 1;
        gain += cluster.gain;
        for (i, x) in cluster.states {
            at.change[i] = largest_move(&positions[i], &at.positions[i]);
            at.states[i] = Some(x);
            joined += 1;
        }
    }
    let ms = started.elapsed().as_secs_f64() * 1e3;
    tracing::debug!(
        clusters = clusters.len(),
        kept,
        joined,
        gain,
        ms,
        "joint stage"
    );
    at.positions = positions;
    joined
}

/// Whether the plan `trial`, in which the UAVs marked `member` fly a joint cluster's
/// trajectories, may be kept: every pair with a member stays R_safe apart over every
/// interval (the other pairs did not move), and where the problem names its obstacles the
/// flight margin covers every flown curve.
fn keeps_cluster(problem: &FormationProblem, trial: &[Vec<Vec2>], member: &[bool]) -> bool {
    let separated = worst_pair_where(trial, |i, j| member[i] || member[j])
        .is_none_or(|w| w.3 >= problem.r_safe);
    separated
        && problem.obstacles.as_ref().is_none_or(|obstacles| {
            uncovered_deviation(problem, obstacles, trial) <= problem.flight_margin
        })
}

/// How far a UAV's samples moved at most between two trajectories, m.
fn largest_move(now: &[Vec2], before: &[Vec2]) -> f64 {
    now.iter()
        .zip(before)
        .map(|(a, b)| (a - b).norm())
        .fold(0.0, f64::max)
}

/// `x` a `step` of the way from the previous state (all of it without one).
fn damped(previous: Option<&[f64]>, x: Vec<f64>, step: f64) -> Vec<f64> {
    match previous {
        Some(prev) if step < 1.0 => prev
            .iter()
            .zip(&x)
            .map(|(a, b)| a + step * (b - a))
            .collect(),
        _ => x,
    }
}

/// The error for rounds that end with pair (i, j) closer than R_safe over interval k,
/// naming the later UAV of the pair, as the ordered scheme would.
fn too_close(
    problem: &FormationProblem,
    (i, j, k, distance): (usize, usize, usize, f64),
) -> OptimizeError {
    OptimizeError::Infeasible {
        id: problem.drones[j].id,
        step: k,
        t: k as f64 * problem.dt,
        violation: Violation::Separation {
            other: problem.drones[i].id,
            distance,
            r_safe: problem.r_safe,
        },
    }
}

/// How much more than the largest deviation found the raised flight margin is.
const MARGIN_GROWTH: f64 = 1.25;

/// The first round whose trajectories are checked against the flight margin. Round 1's
/// are still far from the result (on swarm16 the next round moves them 1.9 m, 4.4 m
/// before the free round); a margin raised for them stays raised (it only grows, so the
/// rounds cannot chase it up and down), which cost narrow-aisle 4 mm of its worst pair's
/// error for a curve it no longer flies.
const MARGIN_CHECKED_FROM: u32 = 2;

/// Solves every UAV's QP of one round on `threads` threads, taking them in `order`.
/// Results in drone order, each with the seconds it took (for the next round's order,
/// [`slowest_first`]); or the error of the first UAV (in drone order) whose QP fails,
/// without solving the later ones not yet started.
fn run_round(
    round: &Round,
    order: &[usize],
    threads: usize,
) -> Result<Vec<(UavSolution, f64)>, OptimizeError> {
    parallel::try_map(order, threads, |i| {
        let t = std::time::Instant::now();
        solve_uav(round, i).map(|s| (s, t.elapsed().as_secs_f64()))
    })
}

impl Round<'_> {
    /// UAV i's whole QP of the round: its half-planes, and the formation term against UAV
    /// i − 1's previous-round positions.
    fn qp(&self, i: usize) -> Qp {
        let data = uav_data(self.problem, &self.boxes[i], self.positions, i);
        self.fixed[i].with_round(&data, &self.planes[i])
    }
}

/// What one round's QPs are built from, per UAV in drone order where a slice.
struct Round<'a> {
    problem: &'a FormationProblem,
    boxes: &'a [Vec<Option<Rect>>],
    /// The rows and cost terms that stay the same between rounds.
    fixed: &'a [FixedQp],
    /// The positions of the round before.
    positions: &'a [Vec<Vec2>],
    planes: &'a [Vec<HalfPlane>],
    /// The state of the round before (the watched rows').
    references: &'a [Vec<f64>],
    /// The UAVs whose trajectory, formation neighbour and separation partners all moved
    /// less than the tolerance in the round before: their QP is nearly the one they just
    /// solved, so they keep their state if it satisfies every row of this one.
    idle: &'a [bool],
}

/// The rows and cost terms of every UAV's QP that stay the same while the boxes do, built
/// on the round's threads.
fn fixed_parts(
    problem: &FormationProblem,
    boxes: &[Vec<Option<Rect>>],
    positions: &[Vec<Vec2>],
    threads: usize,
) -> Vec<FixedQp> {
    parallel::map(problem.drones.len(), threads, |i| {
        uav_data(problem, &boxes[i], positions, i).fixed()
    })
}

/// UAV i's data for a round: the formation term against UAV i − 1's `positions`.
fn uav_data<'a>(
    problem: &'a FormationProblem,
    boxes: &'a [Option<Rect>],
    positions: &[Vec<Vec2>],
    i: usize,
) -> UavData<'a> {
    let neighbor = (i > 0).then(|| positions[i - 1].as_slice());
    let (targets, gain) = formation_targets(problem, i, neighbor);
    UavData {
        problem,
        i,
        boxes,
        targets,
        gain,
    }
}

/// UAV i's QP of one round: its half-planes, and the formation term against UAV i − 1's
/// previous-round positions.
fn solve_uav(round: &Round, i: usize) -> Solved {
    let problem = round.problem;
    let id = problem.drones[i].id;
    let planes = &round.planes[i];
    let full = round.qp(i);
    let reference = &round.references[i];
    if round.idle[i] && full.slacks(reference).iter().all(|&r| r >= 0.0) {
        return Ok(UavSolution {
            x: reference.clone(),
            iterations: 0,
            objective: full.objective(reference),
        });
    }
    let mut keep = watched_rows(&full, reference, problem.a_max);

    let mut iterations = 0;
    let mut solves = 0;
    loop {
        solves += 1;
        if solves > WATCH_SOLVES {
            keep.fill(true);
        }
        let reduced = full.with_rows(&keep);
        let qp = &reduced.qp;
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
                let data = uav_data(problem, &round.boxes[i], round.positions, i);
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
        let x = reduced.whole(&s.solution.x);
        if !widen(&full, &x, problem.a_max, &mut keep) {
            // The stopping rule compares objectives across rounds, whose targets move, so
            // it needs the constant the QP leaves out.
            return Ok(UavSolution {
                x,
                iterations,
                objective: s.solution.obj_val + full.constant,
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::geometry::CenterPose;
    use crate::planner::optimize::{DroneProblem, Obstacles};
    use crate::scenario::{Circle, MapSpec, Weights};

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
            obstacles: None,
        };
        (problem, vec![Some(corridor); n])
    }

    /// Three UAVs flying 8 m along x side by side, 1 m apart, and a tree 0.2 m across.
    fn three_abreast(tree_y: f64) -> (FormationProblem, Vec<Vec<Vec2>>) {
        let n = 41;
        let line = |y: f64| -> Vec<Vec2> { (0..n).map(|k| Vec2::new(0.2 * k as f64, y)).collect() };
        let problem = FormationProblem {
            dt: 0.2,
            a_max: 3.0,
            r_safe: 0.4,
            flight_margin: 0.01,
            weights: Weights::default(),
            shape: vec![Vec2::zeros(); 3],
            start_heading: 0.0,
            center: vec![
                CenterPose {
                    x: 0.0,
                    y: 1.0,
                    heading: 0.0
                };
                n
            ],
            drones: (0..3)
                .map(|i| DroneProblem {
                    id: i + 1,
                    start: Vec2::zeros(),
                    goal: Vec2::zeros(),
                    path: Vec::new(),
                    corridors: Vec::new(),
                })
                .collect(),
            obstacles: Some(Obstacles {
                map: MapSpec {
                    width: 10.0,
                    height: 10.0,
                    resolution: 0.1,
                    circles: vec![Circle {
                        center: [4.0, tree_y],
                        radius: 0.2,
                    }],
                    rects: Vec::new(),
                },
                safe_distance: 0.3,
            }),
        };
        (problem, vec![line(0.0), line(1.0), line(2.0)])
    }

    /// `positions` with UAV 0 dodging to `y` for one sample mid-run.
    fn dodging(positions: &[Vec<Vec2>], y: f64) -> Vec<Vec<Vec2>> {
        let mut trial = positions.to_vec();
        trial[0][20].y = y;
        trial
    }

    #[test]
    fn a_joint_cluster_that_breaks_separation_or_strays_is_refused() {
        let only_0 = [true, false, false];
        // Without the map only the separation counts: UAV 0 dodging 0.5 m towards UAV 1
        // keeps R_safe from it.
        let (mut problem, positions) = three_abreast(-5.0);
        let map = problem.obstacles.take();
        assert!(keeps_cluster(&problem, &dodging(&positions, 0.5), &only_0));
        // 0.7 m: 0.3 m from UAV 1, which was not in the cluster and had no row against it.
        assert!(!keeps_cluster(&problem, &dodging(&positions, 0.7), &only_0));
        // UAVs 1 and 2 closer than R_safe is not the cluster's doing (a round checked them).
        let mut squeezed = dodging(&positions, 0.5);
        squeezed[2] = squeezed[2].iter().map(|p| Vec2::new(p.x, 1.3)).collect();
        assert!(keeps_cluster(&problem, &squeezed, &only_0));
        // With it the flown curves count too: the spline through the 0.5 m dodge strays
        // towards UAV 1 by more than the 10 mm margin and the 0.1 m to spare.
        problem.obstacles = map;
        assert!(!keeps_cluster(&problem, &dodging(&positions, 0.5), &only_0));
        // Dodging 0.3 m away from the others, 0.35 m from a tree's edge: the curve strays
        // past the 50 mm to spare there; 0.8 m from it, it does not.
        let (near_tree, positions) = three_abreast(-0.85);
        assert!(!keeps_cluster(
            &near_tree,
            &dodging(&positions, -0.3),
            &only_0
        ));
        let (far_tree, positions) = three_abreast(-1.3);
        assert!(keeps_cluster(
            &far_tree,
            &dodging(&positions, -0.3),
            &only_0
        ));
    }

    #[test]
    fn a_solution_with_rows_left_out_is_solved_again_until_every_row_holds() {
        let (problem, boxes) = pulled_aside();
        let layout = Layout::new(&problem, 0);
        let positions = vec![problem.drones[0].path.clone()];
        let reference = layout.columns_at(&positions[0]);
        let all_boxes = vec![boxes.clone()];
        let fixed = fixed_parts(&problem, &all_boxes, &positions, 1);
        let round = Round {
            problem: &problem,
            boxes: &all_boxes,
            fixed: &fixed,
            positions: &positions,
            planes: &[vec![]],
            references: std::slice::from_ref(&reference),
            idle: &[false],
        };
        let x = solve_uav(&round, 0).unwrap().x;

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

    /// [`pulled_aside`] with a second UAV flying alongside 1.2 m to the side it is pulled
    /// to, its formation neighbour: far enough apart that no close pair is split, so
    /// without round 1's wide split UAV 1's QP flies straight through UAV 2's path.
    fn beside_a_neighbour() -> (FormationProblem, Vec<Vec<Option<Rect>>>) {
        let (mut problem, boxes) = pulled_aside();
        let n = problem.center.len();
        let corridor = Rect::new(Vec2::new(-1.0, 0.0), Vec2::new(7.0, 3.0));
        let path: Vec<Vec2> = problem.drones[0]
            .path
            .iter()
            .map(|p| p + Vec2::new(0.0, 1.2))
            .collect();
        problem.shape = vec![Vec2::zeros(), Vec2::new(0.0, 1.2)];
        problem.drones.push(DroneProblem {
            id: 2,
            start: path[0],
            goal: path[n - 1],
            path,
            corridors: vec![corridor; n],
        });
        (problem, vec![boxes, vec![Some(corridor); n]])
    }

    /// UAV 1's positions when it solves with round 1's split (`first_round`) or a later
    /// round's, and its number of planes.
    fn round_one(
        problem: &FormationProblem,
        boxes: &[Vec<Option<Rect>>],
        first_round: bool,
    ) -> (Vec<Vec2>, usize) {
        let positions: Vec<Vec<Vec2>> = problem.drones.iter().map(|d| d.path.clone()).collect();
        let threshold = problem.separation_target() + OptimizeSettings::default().candidate_margin;
        let mut normals = HashMap::new();
        let planes = split_planes(
            problem,
            boxes,
            &positions,
            threshold,
            first_round.then_some(RoundOne::Searched),
            &mut normals,
            1,
        );
        assert!(
            normals.is_empty(),
            "a wide split is not kept for the next round"
        );
        let layouts: Vec<Layout> = (0..2).map(|i| Layout::new(problem, i)).collect();
        let references: Vec<Vec<f64>> = (0..2)
            .map(|i| layouts[i].columns_at(&positions[i]))
            .collect();
        let fixed = fixed_parts(problem, boxes, &positions, 1);
        let round = Round {
            problem,
            boxes,
            fixed: &fixed,
            positions: &positions,
            planes: &planes,
            references: &references,
            idle: &[false, false],
        };
        let x = solve_uav(&round, 0).unwrap().x;
        // Every row of the whole QP holds, the far pair's too.
        let data = uav_data(problem, &boxes[0], &positions, 0);
        let full = fixed[0].with_round(&data, &planes[0]);
        let worst = full
            .slacks(&x)
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        assert!(worst > -1e-7, "a row is violated by {worst}");
        (layouts[0].positions(&x), planes[0].len())
    }

    #[test]
    fn round_one_holds_a_formation_neighbour_apart_that_the_searched_paths_keep_apart() {
        let (problem, boxes) = beside_a_neighbour();
        let (crossing, none) = round_one(&problem, &boxes, false);
        assert_eq!(none, 0);
        let y_max = crossing
            .iter()
            .map(|p| p.y)
            .fold(f64::NEG_INFINITY, f64::max);
        assert!(
            y_max > 1.2,
            "without the wide split it stays below its neighbour: {y_max}"
        );

        let (held, planes) = round_one(&problem, &boxes, true);
        // One plane every WIDE_STRIDE samples but the fixed ends'.
        assert!(planes >= problem.center.len() / 4 - 2, "{planes} planes");
        // Each keeps R_safe/2 below the midline (0.6 m) at its samples.
        for k in (0..problem.center.len()).step_by(4) {
            assert!(
                held[k].y <= 0.6 - 0.5 * problem.r_safe + 1e-6,
                "y = {} at {k}",
                held[k].y
            );
        }
    }

    #[test]
    fn round_one_splits_a_pair_the_search_swapped_along_the_formations_side() {
        let (mut problem, boxes) = beside_a_neighbour();
        // The formation has UAV 2 below UAV 1; the searched paths hold it 0.6 m above.
        problem.shape = vec![Vec2::zeros(), Vec2::new(0.0, -1.2)];
        for p in &mut problem.drones[1].path {
            p.y = 0.6;
        }
        let positions: Vec<Vec<Vec2>> = problem.drones.iter().map(|d| d.path.clone()).collect();
        let threshold = problem.separation_target() + OptimizeSettings::default().candidate_margin;
        let sides = |first_round: Option<RoundOne>| {
            let mut normals = HashMap::new();
            let planes = split_planes(
                &problem,
                &boxes,
                &positions,
                threshold,
                first_round,
                &mut normals,
                1,
            );
            // UAV 1's planes (against UAV 2, the only pair): the side each keeps it on.
            planes[0].iter().map(|h| h.n.y.signum()).collect::<Vec<_>>()
        };
        let later = sides(None);
        assert!(
            !later.is_empty() && later.iter().all(|&s| s < 0.0),
            "{later:?}"
        );
        // Where the starts and goals are fixed (the first and last interval) they decide:
        // the formation's side has no room there.
        let first = sides(Some(RoundOne::Searched));
        let n = first.len();
        assert!(n > 4, "{first:?}");
        assert!(first[2..n - 2].iter().all(|&s| s > 0.0), "{first:?}");
        assert!(
            first[..2].iter().chain(&first[n - 2..]).all(|&s| s < 0.0),
            "{first:?}"
        );
        // From the free round the pair 0.6 m apart keeps the side it passes on.
        let free = sides(Some(RoundOne::Free));
        assert!(
            !free.is_empty() && free.iter().all(|&s| s < 0.0),
            "{free:?}"
        );
    }
}
