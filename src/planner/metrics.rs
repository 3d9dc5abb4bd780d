//! The numbers a plan is judged by (the paper's section 5, Table 2): per pair of UAVs the
//! mean and standard deviation of the position and angle formation errors, plus the safety
//! margins of the whole plan — the smallest distance between two UAVs and between a UAV and
//! an obstacle, measured continuously along the straight segments between samples — and the
//! peak acceleration.
//!
//! The formation error of pair (i, j) at sample k compares the actual relative vector
//! q_i^k − q_j^k with the reference R_k (F_i^r − F_j^r), R_k = R(ω_c^k − ω_s): the position
//! error is the norm of their difference, the angle error the angle between them. Means and
//! standard deviations (population, over k = 0..L) follow.

use serde::{Deserialize, Serialize};

use crate::planner::clearance::segment_clearance;
use crate::planner::geometry::{CenterPose, Vec2, rotation, segment_closest_to_origin, vec2};
use crate::planner::optimize::{Scheme, SolveReport};
use crate::planner::parallel;
use crate::planner::trajectory::TrajectorySample;
use crate::scenario::MapSpec;

/// Table 2's row for one pair; `i` and `j` are drone ids, i before j in formation order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairMetrics {
    pub i: u32,
    pub j: u32,
    /// Position error, m.
    pub pos_err_mean: f64,
    pub pos_err_std: f64,
    /// Angle error, degrees.
    pub ang_err_mean_deg: f64,
    pub ang_err_std_deg: f64,
}

/// The plan's metrics, as they appear in the plan JSON.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanMetrics {
    pub pairs: Vec<PairMetrics>,
    /// Smallest distance between two UAVs along the trajectories, m.
    pub min_separation: f64,
    /// Smallest distance from a UAV to an obstacle's exact shape along the trajectories
    /// (negative inside), m.
    pub min_obstacle_clearance: f64,
    /// Largest per-axis |a| over all samples, m/s².
    pub max_abs_accel: f64,
    /// Per UAV, how the optimization went.
    pub solver: Vec<SolveReport>,
    /// The optimizer's scheme and the rounds it took (absent for flown trajectories).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub optimizer: Option<OptimizerReport>,
    /// What the flown curves through the samples are proven to keep (absent for flown
    /// trajectories).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flown: Option<FlownBound>,
    /// When the first horizon was infeasible and a longer one was used: the first L.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub horizon_repaired_from: Option<usize>,
    /// Why the first horizon was infeasible (the optimizer's error on it), when it was.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub horizon_repair_reason: Option<String>,
}

/// How the optimization stage went as a whole.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OptimizerReport {
    pub scheme: Scheme,
    /// Rounds of the simultaneous scheme until it converged (ordered: the most QP solves
    /// of one UAV).
    pub rounds: u32,
    /// UAVs the simultaneous scheme's joint stage moved after its rounds settled.
    #[serde(default)]
    pub joined: u32,
}

/// The formation error of one pair at every sample (figures 8 and 10).
#[derive(Debug, Clone, PartialEq)]
pub struct PairSeries {
    pub i: u32,
    pub j: u32,
    /// Position error per sample, m.
    pub pos_err: Vec<f64>,
    /// Angle error per sample, degrees.
    pub ang_err_deg: Vec<f64>,
}

/// Trajectories to judge — planned, or flown and resampled at the plan's instants — with
/// their drone ids, in formation order.
pub struct Trajectories<'a> {
    pub ids: &'a [u32],
    pub trajectories: &'a [&'a [TrajectorySample]],
}

/// Per-sample formation errors for every pair i < j.
pub fn formation_errors(
    set: &Trajectories<'_>,
    shape: &[Vec2],
    start_heading: f64,
    center: &[CenterPose],
) -> Vec<PairSeries> {
    let n = set.trajectories.len().min(shape.len());
    let mut out = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            let (ti, tj) = (set.trajectories[i], set.trajectories[j]);
            let samples = ti.len().min(tj.len()).min(center.len());
            let mut pos_err = Vec::with_capacity(samples);
            let mut ang_err_deg = Vec::with_capacity(samples);
            for k in 0..samples {
                let reference = rotation(center[k].heading - start_heading) * (shape[i] - shape[j]);
                let actual = vec2(ti[k].p) - vec2(tj[k].p);
                pos_err.push((actual - reference).norm());
                let cross = reference.x * actual.y - reference.y * actual.x;
                ang_err_deg.push(cross.atan2(reference.dot(&actual)).abs().to_degrees());
            }
            out.push(PairSeries {
                i: set.ids[i],
                j: set.ids[j],
                pos_err,
                ang_err_deg,
            });
        }
    }
    out
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    if v.is_empty() {
        return (0.0, 0.0);
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// All of Table 2 and the safety margins.
pub fn plan_metrics(
    set: &Trajectories<'_>,
    shape: &[Vec2],
    start_heading: f64,
    center: &[CenterPose],
    map: &MapSpec,
    solver: Vec<SolveReport>,
) -> PlanMetrics {
    let pairs = formation_errors(set, shape, start_heading, center)
        .into_iter()
        .map(|s| {
            let (pm, ps) = mean_std(&s.pos_err);
            let (am, as_) = mean_std(&s.ang_err_deg);
            PairMetrics {
                i: s.i,
                j: s.j,
                pos_err_mean: pm,
                pos_err_std: ps,
                ang_err_mean_deg: am,
                ang_err_std_deg: as_,
            }
        })
        .collect();
    PlanMetrics {
        pairs,
        min_separation: min_separation(set.trajectories),
        min_obstacle_clearance: min_obstacle_clearance(set.trajectories, map),
        max_abs_accel: set
            .trajectories
            .iter()
            .flat_map(|t| t.iter())
            .map(|s| s.a[0].abs().max(s.a[1].abs()))
            .fold(0.0, f64::max),
        solver,
        optimizer: None,
        flown: None,
        horizon_repaired_from: None,
        horizon_repair_reason: None,
    }
}

/// Smallest distance between two UAVs, over every pair and every interval: both move
/// linearly over an interval, so their difference sweeps a segment.
pub fn min_separation(trajectories: &[&[TrajectorySample]]) -> f64 {
    min_per_uav(trajectories.len(), |i| {
        pairs_after(trajectories, i, |d, _, _| d)
    })
}

/// Smallest signed distance from any trajectory segment to any obstacle (negative when a
/// segment enters one).
pub fn min_obstacle_clearance(trajectories: &[&[TrajectorySample]], map: &MapSpec) -> f64 {
    min_per_uav(trajectories.len(), |i| {
        segments_clear(trajectories[i], map, |_| 0.0)
    })
}

/// The smallest `f(i)` over the n UAVs, computed per UAV on every core (on swarm50 the
/// obstacle distances alone were 70 ms on one).
fn min_per_uav(n: usize, f: impl Fn(usize) -> f64 + Sync) -> f64 {
    parallel::map(n, parallel::threads(0, n), f)
        .into_iter()
        .fold(f64::INFINITY, f64::min)
}

/// Smallest `bound(d, j, k)` over every interval k and UAV j after UAV i, d the two
/// UAVs' distance over the interval.
fn pairs_after(
    trajectories: &[&[TrajectorySample]],
    i: usize,
    bound: impl Fn(f64, usize, usize) -> f64,
) -> f64 {
    let ti = trajectories[i];
    let mut best = f64::INFINITY;
    for (j, tj) in trajectories.iter().enumerate().skip(i + 1) {
        for k in 0..ti.len().min(tj.len()).saturating_sub(1) {
            let d0 = vec2(ti[k].p) - vec2(tj[k].p);
            let d1 = vec2(ti[k + 1].p) - vec2(tj[k + 1].p);
            best = best.min(bound(segment_closest_to_origin(d0, d1).norm(), j, k));
        }
    }
    best
}

/// Smallest clearance of a trajectory's segments k from the obstacles, less `less(k)`.
fn segments_clear(t: &[TrajectorySample], map: &MapSpec, less: impl Fn(usize) -> f64) -> f64 {
    t.windows(2)
        .enumerate()
        .map(|(k, w)| segment_clearance(vec2(w[0].p), vec2(w[1].p), map) - less(k))
        .fold(f64::INFINITY, f64::min)
}

/// What the flown curves keep, proven rather than sampled: each flown position is within
/// its interval's deviation bound of the planned segment's position at the same instant
/// ([`crate::planner::reference::Reference::deviation_bounds`]), so a segment's clearance
/// less its bound, and a pair's distance over an interval less both bounds, are lower
/// bounds for the flown curves.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FlownBound {
    /// The flight margin the optimizer kept beyond the safe distance and R_safe, m.
    pub margin: f64,
    /// The largest deviation bound of any interval of any drone, m.
    pub max_deviation: f64,
    /// Lower bound on the flown curves' clearance from obstacles, m.
    pub min_clearance: f64,
    /// Lower bound on the flown curves' pairwise separation, m.
    pub min_separation: f64,
}

/// The [`FlownBound`] of trajectories whose flown curves stray at most `deviations[i][k]`
/// from segment k of trajectory i.
pub fn flown_bound(
    trajectories: &[&[TrajectorySample]],
    deviations: &[Vec<f64>],
    map: &MapSpec,
    margin: f64,
) -> FlownBound {
    let dev = |i: usize, k: usize| deviations[i].get(k).copied().unwrap_or(0.0);
    let n = trajectories.len();
    let min_clearance = min_per_uav(n, |i| segments_clear(trajectories[i], map, |k| dev(i, k)));
    let min_separation = min_per_uav(n, |i| {
        pairs_after(trajectories, i, |d, j, k| d - dev(i, k) - dev(j, k))
    });
    FlownBound {
        margin,
        max_deviation: deviations.iter().flatten().copied().fold(0.0, f64::max),
        min_clearance,
        min_separation,
    }
}
