//! The pipeline, top to bottom: [`search`] runs the search half of the paper's planner
//! (grid map, Hybrid A* for the center, swarm-A* per UAV, waypoint reallocation and safe
//! corridors via [`align`](crate::planner::align)); [`plan_from`] optimizes the
//! trajectories (section 3.4, repairing the horizon when a longer one can help) and
//! attaches the metrics; [`plan`] does both.

use std::collections::BTreeMap;
use std::time::Instant;

use crate::planner::align::{self, min_points};
use crate::planner::formation::FormationRef;
use crate::planner::geometry::{CenterPose, Vec2, shape_points, vec2};
use crate::planner::hybrid_astar::{self, HybridParams};
use crate::planner::map::GridMap;
use crate::planner::metrics::{self, FlownBound, OptimizerReport, Trajectories};
use crate::planner::optimize::{
    self, DroneProblem, FormationProblem, Obstacles, OptimizeError, OptimizeSettings, Optimized,
};
use crate::planner::parallel;
use crate::planner::plan::{Aligned, Plan, PlanError, SearchResult};
use crate::planner::realloc;
use crate::planner::reference::{FlightProfile, Reference};
use crate::planner::swarm_astar::{self, PointIndex, Scratch, SwarmWeights};
use crate::planner::trajectory::TrajectorySample;
use crate::scenario::Scenario;

/// The largest h of Algorithm 2 (points inserted per segment).
const MAX_INSERTED: usize = 10;

fn ms_since(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// The minimum turning radius the center search uses. Default: three cells, or the
/// formation's radius (its farthest UAV from the center) if that is larger — turning
/// tighter than that would ask the inner UAVs to fly backwards while the formation turns.
pub fn turning_radius(scenario: &Scenario) -> f64 {
    scenario
        .planner
        .turning_radius
        .unwrap_or_else(|| (3.0 * scenario.map.resolution).max(FormationRef::of(scenario).radius()))
}

/// The corridors' growth limit per side (default: ten cells).
pub fn corridor_extent(scenario: &Scenario) -> f64 {
    scenario
        .planner
        .corridor_extent
        .unwrap_or(10.0 * scenario.map.resolution)
}

/// The search half of the planner (Algorithms 1 and 2, section 3.3) on a validated scenario.
pub fn search(scenario: &Scenario) -> Result<SearchResult, PlanError> {
    let mut timing = BTreeMap::new();
    let t_all = Instant::now();
    let params = &scenario.planner;

    let t = Instant::now();
    let map = GridMap::new(&scenario.map, params.safe_distance);
    timing.insert("map".to_owned(), ms_since(t));
    for d in &scenario.drones {
        for (what, p) in [("start", d.start), ("goal", d.goal)] {
            if !map.point_clear(Vec2::new(p[0], p[1]), params.safe_distance) {
                return Err(PlanError::TooClose {
                    id: d.id,
                    what,
                    point: p,
                    clearance: params.safe_distance,
                });
            }
        }
    }

    let t = Instant::now();
    let n = scenario.drones.len() as f64;
    let mean = |f: fn(&crate::scenario::DroneSpec) -> [f64; 2]| {
        scenario
            .drones
            .iter()
            .map(|d| {
                let p = f(d);
                Vec2::new(p[0], p[1])
            })
            .sum::<Vec2>()
            / n
    };
    let (s_c, g_c) = (mean(|d| d.start), mean(|d| d.goal));
    for (what, p) in [("start", s_c), ("goal", g_c)] {
        if !map.point_clear(p, params.safe_distance) {
            return Err(PlanError::CenterTooClose {
                what,
                point: [p.x, p.y],
                clearance: params.safe_distance,
            });
        }
    }
    let radius = turning_radius(scenario);
    let start = CenterPose {
        x: s_c.x,
        y: s_c.y,
        heading: scenario.formation.start_heading,
    };
    let goal = CenterPose {
        x: g_c.x,
        y: g_c.y,
        heading: scenario.formation.goal_heading,
    };
    let hybrid = HybridParams::for_map(&map, radius).with_footprint(
        FormationRef::of(scenario).radius() + params.safe_distance,
        params.footprint_weight,
    );
    let center_search = hybrid_astar::hybrid_astar(&map, start, goal, &hybrid).ok_or(
        PlanError::CenterUnreachable {
            turning_radius: radius,
        },
    )?;
    timing.insert("hybrid_astar".to_owned(), ms_since(t));

    let t = Instant::now();
    let paths_search = swarm_paths(scenario, &map, &center_search, params.weights.alpha2)?;
    timing.insert("swarm_astar".to_owned(), ms_since(t));

    let t = Instant::now();
    let (center, paths) = realloc::reallocate(&center_search, &paths_search, MAX_INSERTED);
    let points = center.len().max(min_points(params, &paths, &center));
    timing.insert("reallocation".to_owned(), ms_since(t));

    let t = Instant::now();
    let ids: Vec<u32> = scenario.drones.iter().map(|d| d.id).collect();
    let aligned = align::densify(
        &map,
        params,
        &ids,
        corridor_extent(scenario),
        &center,
        &paths,
        points,
        &FormationRef::of(scenario),
    )?;
    timing.insert("corridors".to_owned(), ms_since(t));
    timing.insert("search".to_owned(), ms_since(t_all));

    Ok(SearchResult {
        map,
        center_search,
        paths_search,
        aligned,
        timing_ms: timing,
    })
}

/// Swarm-A* for every drone against the center path, with the scenario's α1 and the given
/// α2 (the scenario's own, or 0 for the plain-A* ablation).
pub fn swarm_paths(
    scenario: &Scenario,
    map: &GridMap,
    center: &[CenterPose],
    alpha2: f64,
) -> Result<Vec<Vec<Vec2>>, PlanError> {
    let reference = PointIndex::new(
        center.iter().map(CenterPose::position).collect(),
        4.0 * map.resolution,
    );
    let weights = SwarmWeights {
        alpha1: scenario.planner.weights.alpha1,
        alpha2,
    };
    let drones = &scenario.drones;
    // One scratch per worker: what it caches (moves, nearest center point) is shared by the
    // drones that worker searches for.
    parallel::map_with(
        drones.len(),
        parallel::threads(0, drones.len()),
        Scratch::default,
        |scratch, i| {
            let d = &drones[i];
            swarm_astar::swarm_astar(
                map,
                Vec2::new(d.start[0], d.start[1]),
                Vec2::new(d.goal[0], d.goal[1]),
                &reference,
                weights,
                scratch,
            )
            .ok_or(PlanError::Unreachable { id: d.id })
        },
    )
    .into_iter()
    .collect()
}

/// Plans a validated scenario: [`search`], then [`plan_from`].
pub fn plan(scenario: &Scenario) -> Result<Plan, PlanError> {
    plan_from(scenario, search(scenario)?)
}

/// The stages after the search, on its result.
pub fn plan_from(scenario: &Scenario, mut result: SearchResult) -> Result<Plan, PlanError> {
    // Optimization (section 3.4); it may re-densify `result.aligned` to a longer horizon.
    let t = Instant::now();
    let stage = optimize_stage(scenario, &mut result)?;
    result.timing_ms.insert("optimize".to_owned(), ms_since(t));
    let mut plan = Plan::from_search(scenario, &result);
    attach(&mut plan, scenario, stage);
    Ok(plan)
}

/// Horizon factors tried, in order, when the first problem is infeasible for a reason a
/// longer horizon can remove. Factor 1 re-densifies the aligned center and paths at the same
/// number of points: the corridors are rebuilt around the pulled paths and the segments they
/// do not hold are split again, so points are added only where the corridors turn. On
/// swarm50 the first problem (L = 528) failed on a corridor (13e) and this step gave a
/// feasible L = 632 (37 s in release); without it the repair ended at L = 1097 (221 s).
const HORIZON_REPAIRS: [f64; 4] = [1.0, 1.5, 2.0, 3.0];

/// The optimization stage's result on a search result.
#[derive(Debug, Clone)]
pub struct StageOutput {
    pub optimized: Optimized,
    /// What the flown curves keep ([`flown_optimize`]).
    pub flown: FlownBound,
    /// L + 1 of the first attempt, and of the accepted one (larger after a repair).
    pub points_searched: usize,
    pub points_used: usize,
    /// Why the first attempt failed, when a longer horizon was used.
    pub repair_reason: Option<String>,
}

/// The problem for a scenario on aligned center, paths and corridors.
pub fn problem_for(scenario: &Scenario, aligned: &Aligned) -> FormationProblem {
    let params = &scenario.planner;
    FormationProblem {
        obstacles: Some(Obstacles {
            map: scenario.map.clone(),
            safe_distance: params.safe_distance,
        }),
        dt: params.dt,
        a_max: params.a_max,
        r_safe: params.r_safe,
        flight_margin: first_flight_margin(params.a_max, params.dt),
        weights: params.weights,
        shape: shape_points(&scenario.formation),
        start_heading: scenario.formation.start_heading,
        center: aligned.center.clone(),
        drones: scenario
            .drones
            .iter()
            .zip(aligned.paths.iter().zip(&aligned.corridors))
            .map(|(d, (path, corridors))| DroneProblem {
                id: d.id,
                start: vec2(d.start),
                goal: vec2(d.goal),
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
pub fn optimize_stage(
    scenario: &Scenario,
    result: &mut SearchResult,
) -> Result<StageOutput, PlanError> {
    let settings = OptimizeSettings {
        scheme: scenario.planner.scheme,
        ..OptimizeSettings::default()
    };
    let points = result.aligned.center.len();
    let started = std::time::Instant::now();
    let first = match flown_optimize(scenario, problem_for(scenario, &result.aligned), &settings) {
        Ok((optimized, flown)) => {
            return Ok(StageOutput {
                optimized,
                flown,
                points_searched: points,
                points_used: points,
                repair_reason: None,
            });
        }
        Err(e) if e.horizon_may_help() => e,
        Err(e) => return Err(e.into()),
    };
    // An operator who sees a longer flight than searched should find why in the log.
    let ms = started.elapsed().as_secs_f64() * 1e3;
    tracing::info!(
        horizon = points - 1,
        reason = %first,
        ms,
        "searched horizon infeasible; re-densifying"
    );
    let ids: Vec<u32> = scenario.drones.iter().map(|d| d.id).collect();
    let mut tried = Vec::new();
    for factor in HORIZON_REPAIRS {
        let want = ((points - 1) as f64 * factor).ceil() as usize + 1;
        let aligned = align::densify(
            &result.map,
            &scenario.planner,
            &ids,
            corridor_extent(scenario),
            &result.aligned.center,
            &result.aligned.paths,
            want,
            &FormationRef::of(scenario),
        )?;
        tried.push(aligned.horizon());
        if let Ok((optimized, flown)) =
            flown_optimize(scenario, problem_for(scenario, &aligned), &settings)
        {
            let used = aligned.center.len();
            result.aligned = aligned;
            return Ok(StageOutput {
                optimized,
                flown,
                points_searched: points,
                points_used: used,
                repair_reason: Some(first.to_string()),
            });
        }
    }
    Err(OptimizeError::AfterRepair {
        error: Box::new(first),
        horizons: tried,
    }
    .into())
}

/// The flight margin planned for first: the flown spline strays from a segment by at most
/// h²/8 times its second derivative there (per axis, see
/// [`crate::planner::reference::CubicSpline::deviation_bounds`]), and where the planned
/// accelerations vary smoothly — what the smoothness cost (10) asks for — the spline's second
/// derivative is the planned acceleration, at most a_max per axis: √2 · a_max Δt² / 8 for
/// both axes. Where the planned accelerations jump (on swarm16 the spline's second
/// derivative reaches 2.3 a_max) the curves stray further: the simultaneous rounds raise
/// the margin when that costs clearance or separation, and [`flown_optimize`] checks the
/// result.
pub fn first_flight_margin(a_max: f64, dt: f64) -> f64 {
    std::f64::consts::SQRT_2 * a_max * dt * dt / 8.0
}

/// How many times [`flown_optimize`] plans again with a larger flight margin.
const MARGIN_REPAIRS: usize = 2;

/// Optimizes `problem` and proves what the flown curves keep. The simultaneous rounds
/// already raise the margin where the curves would stray past it into an obstacle or
/// another UAV's curve; for what they leave short (the ordered scheme, or a round cap),
/// if the bound falls short of the safe distance or R_safe because the curves stray more
/// than the margin planned for, the optimization runs again with the margin raised to a
/// quarter more than the largest deviation found, starting from the trajectories it had.
/// (Before the rounds raised it, swarm16 planned twice: 6 rounds, then 3 more with the
/// margin 21 → 46 mm; now 7 rounds in one pass.)
pub fn flown_optimize(
    scenario: &Scenario,
    mut problem: FormationProblem,
    settings: &OptimizeSettings,
) -> Result<(Optimized, FlownBound), OptimizeError> {
    let params = &scenario.planner;
    let mut repairs = 0;
    loop {
        let optimized = optimize::optimize(&problem, settings)?;
        let trajectories: Vec<&[TrajectorySample]> = optimized
            .drones
            .iter()
            .map(|d| d.trajectory.as_slice())
            .collect();
        let n = trajectories.len();
        let deviations = parallel::map(n, parallel::threads(0, n), |i| {
            Reference::new(trajectories[i], FlightProfile::default())
                .map(|r| r.deviation_bounds())
                .map_err(|e| OptimizeError::Input(format!("UAV {}: {e}", problem.drones[i].id)))
        })
        .into_iter()
        .collect::<Result<Vec<_>, _>>()?;
        let margin = optimized.flight_margin;
        let bound = metrics::flown_bound(&trajectories, &deviations, &scenario.map, margin);
        let kept =
            bound.min_clearance >= params.safe_distance && bound.min_separation >= params.r_safe;
        if kept || repairs == MARGIN_REPAIRS || bound.max_deviation <= margin {
            return Ok((optimized, bound));
        }
        problem.flight_margin = 1.25 * bound.max_deviation;
        // Plan again from where this pass ended: its trajectories are separated and inside
        // the corridors, short only of the wider margin, so they are a far better first
        // linearization (and side to keep) than the searched paths.
        for (drone, solved) in problem.drones.iter_mut().zip(&optimized.drones) {
            drone.path = solved.trajectory.iter().map(|s| Vec2::from(s.p)).collect();
        }
        repairs += 1;
    }
}

/// Puts the optimization stage's trajectories on the plan (whose center, paths and
/// corridors must be the ones optimized) and computes its metrics.
fn attach(plan: &mut Plan, scenario: &Scenario, stage: StageOutput) {
    let mut reports = Vec::with_capacity(stage.optimized.drones.len());
    for (drone, solution) in plan.drones.iter_mut().zip(stage.optimized.drones) {
        drone.trajectory = solution.trajectory;
        reports.push(solution.report);
    }
    let ids: Vec<u32> = plan.drones.iter().map(|d| d.id).collect();
    let trajectories: Vec<&[TrajectorySample]> = plan
        .drones
        .iter()
        .map(|d| d.trajectory.as_slice())
        .collect();
    let mut metrics = metrics::plan_metrics(
        &Trajectories {
            ids: &ids,
            trajectories: &trajectories,
        },
        &shape_points(&scenario.formation),
        scenario.formation.start_heading,
        &plan.center,
        &plan.map,
        reports,
    );
    metrics.flown = Some(stage.flown);
    metrics.optimizer = Some(OptimizerReport {
        scheme: stage.optimized.scheme,
        rounds: stage.optimized.rounds,
        joined: stage.optimized.joined,
    });
    // A repair may end at the searched number of points (re-densified, not longer): that
    // the first attempt failed says it was repaired, not the count.
    if let Some(reason) = stage.repair_reason {
        metrics.horizon_repaired_from = Some(stage.points_searched.saturating_sub(1));
        metrics.horizon_repair_reason = Some(reason);
    }
    plan.metrics = Some(metrics);
}
