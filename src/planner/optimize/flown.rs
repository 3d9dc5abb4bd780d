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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::planner::geometry::CenterPose;
    use crate::planner::optimize::DroneProblem;
    use crate::planner::reference::deviation_bounds_of;
    use crate::scenario::{Circle, MapSpec, Weights};

    /// A UAV that dodges 0.3 m sideways for one sample in the middle of a straight 8 m run:
    /// the spline through it bends hard there, so that segment strays far past 10 mm.
    fn dodge() -> Vec<Vec2> {
        (0..41)
            .map(|k| Vec2::new(0.2 * k as f64, if k == 20 { 0.3 } else { 0.0 }))
            .collect()
    }

    fn problem(uavs: usize) -> FormationProblem {
        let n = 41;
        FormationProblem {
            dt: 0.2,
            a_max: 3.0,
            r_safe: 0.4,
            flight_margin: 0.01,
            weights: Weights::default(),
            shape: vec![Vec2::zeros(); uavs],
            start_heading: 0.0,
            center: vec![
                CenterPose {
                    x: 0.0,
                    y: 0.0,
                    heading: 0.0,
                };
                n
            ],
            drones: (0..uavs)
                .map(|i| DroneProblem {
                    id: i as u32 + 1,
                    start: Vec2::zeros(),
                    goal: Vec2::zeros(),
                    path: Vec::new(),
                    corridors: Vec::new(),
                })
                .collect(),
            obstacles: None,
        }
    }

    fn tree_at(y: f64) -> Obstacles {
        Obstacles {
            map: MapSpec {
                width: 10.0,
                height: 10.0,
                resolution: 0.1,
                circles: vec![Circle {
                    center: [4.0, y],
                    radius: 0.2,
                }],
                rects: Vec::new(),
            },
            safe_distance: 0.3,
        }
    }

    #[test]
    fn a_curve_straying_past_the_margin_counts_only_where_it_costs_room() {
        let path = dodge();
        let largest = deviation_bounds_of(&path, 0.2)
            .into_iter()
            .fold(0.0, f64::max);
        assert!(largest > 0.05, "the dodge strays only {largest} m");
        let p = problem(1);
        // A tree 0.8 m clear of the dodge: 0.5 m to spare over the safe distance, more than
        // it strays.
        let one = std::slice::from_ref(&path);
        assert_eq!(uncovered_deviation(&p, &tree_at(1.3), one), 0.0);
        // 0.35 m clear: 0.05 m to spare, less than it strays — that deviation counts.
        let short = uncovered_deviation(&p, &tree_at(0.85), one);
        assert!(short > 0.05 && short <= largest, "{short} of {largest}");
        // No room short where the margin already covers the curve.
        let covered = FormationProblem {
            flight_margin: largest,
            ..problem(1)
        };
        assert_eq!(uncovered_deviation(&covered, &tree_at(0.85), one), 0.0);
    }

    #[test]
    fn two_curves_that_would_stray_into_each_other_count() {
        let path = dodge();
        let far = tree_at(50.0);
        // A second UAV flying the straight line 0.75 m to the side the first dodges towards:
        // the segments keep 0.45 m ≥ R_safe, the curves may not.
        let beside: Vec<Vec2> = path
            .iter()
            .enumerate()
            .map(|(k, _)| Vec2::new(0.2 * k as f64, 0.75))
            .collect();
        let short = uncovered_deviation(&problem(2), &far, &[path.clone(), beside]);
        assert!(short > 0.05, "{short}");
        let apart: Vec<Vec2> = (0..41).map(|k| Vec2::new(0.2 * k as f64, 2.0)).collect();
        assert_eq!(uncovered_deviation(&problem(2), &far, &[path, apart]), 0.0);
    }
}
