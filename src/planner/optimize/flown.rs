//! What the flown curves keep, as the optimizer can tell between rounds: each UAV's curve
//! strays from its planned segments by at most the spline's deviation bound
//! ([`deviation_bounds_of`]); the flight margin covers that where the bound is within it,
//! and elsewhere the segment itself must leave the room: clear of the obstacles by the safe
//! distance, and of the other UAVs' curves by R_safe — the same test as the plan's
//! [`flown_bound`](crate::planner::metrics::flown_bound).

use super::{FormationProblem, Obstacles};
use crate::planner::clearance::segment_clearance;
use crate::planner::geometry::{Vec2, segment_closest_to_origin};
use crate::planner::reference::deviation_bounds_of;

/// The largest deviation bound of a segment that exceeds the problem's flight margin where
/// the room the segment leaves does not cover it (0 when there is none): the margin the
/// next round must plan for, before growth.
pub(super) fn uncovered_deviation(
    problem: &FormationProblem,
    obstacles: &Obstacles,
    positions: &[Vec<Vec2>],
) -> f64 {
    let margin = problem.flight_margin;
    let deviations: Vec<Vec<f64>> = positions
        .iter()
        .map(|p| deviation_bounds_of(p, problem.dt))
        .collect();
    let mut worst = 0.0f64;
    for (p, dev) in positions.iter().zip(&deviations) {
        for (k, &d) in dev.iter().enumerate() {
            if d <= margin.max(worst) {
                continue;
            }
            let room = segment_clearance(p[k], p[k + 1], &obstacles.map) - obstacles.safe_distance;
            if room < d {
                worst = d;
            }
        }
    }
    for i in 0..positions.len() {
        for j in i + 1..positions.len() {
            let n = deviations[i].len().min(deviations[j].len());
            for k in 0..n {
                let (di, dj) = (deviations[i][k], deviations[j][k]);
                if di.max(dj) <= margin.max(worst) {
                    continue;
                }
                let gap = segment_closest_to_origin(
                    positions[i][k] - positions[j][k],
                    positions[i][k + 1] - positions[j][k + 1],
                )
                .norm();
                if gap - di - dj < problem.r_safe {
                    worst = worst.max(di.max(dj));
                }
            }
        }
    }
    worst
}
