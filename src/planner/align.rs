//! Aligning the searched paths for the optimizer: the horizon L they need
//! ([`min_points`]), and [`densify`], which places center and paths on one clock, moves the
//! paths onto the formation's (squeezed) reference and builds corridors that hold every
//! segment, splitting segments until they do.

use crate::planner::corridor;
use crate::planner::formation::FormationRef;
use crate::planner::geometry::{CenterPose, Rect, Vec2};
use crate::planner::map::GridMap;
use crate::planner::parallel;
use crate::planner::plan::{Aligned, PlanError};
use crate::planner::realloc::{self, insert_evenly};
use crate::scenario::PlannerParams;

/// How many times [`densify`] splits segments whose corridors do not overlap.
const GAP_ROUNDS: usize = 6;

/// The fewest points (L + 1) that give the double integrator time to fly the longest path
/// with |a| ≤ a_max: rest to rest at half the bound (the box bound is per axis, and paths
/// turn), capped at the cruise speed when the scenario sets one.
pub fn min_points(params: &PlannerParams, paths: &[Vec<Vec2>], center: &[CenterPose]) -> usize {
    let length = |pts: &mut dyn Iterator<Item = Vec2>| {
        let mut total = 0.0;
        let mut prev: Option<Vec2> = None;
        for p in pts {
            if let Some(q) = prev {
                total += (p - q).norm();
            }
            prev = Some(p);
        }
        total
    };
    let longest = paths
        .iter()
        .map(|p| length(&mut p.iter().copied()))
        .chain([length(&mut center.iter().map(CenterPose::position))])
        .fold(0.0, f64::max);
    let a = 0.5 * params.a_max;
    let mut time = 2.0 * (longest / a).sqrt();
    if let Some(v) = params.cruise_speed
        && longest > v * v / a
    {
        // Trapezoid: speed up to v, cruise, slow down.
        time = longest / v + v / a;
    }
    (time / params.dt).ceil() as usize + 1
}

/// Densifies center and paths to `points` points each (never fewer than they have), with
/// the center's points placed along a rest-to-rest trapezoidal speed profile at half the
/// acceleration bound (as [`min_points`] sizes the horizon), so that the formation speeds
/// up from rest and slows down to rest; re-times the UAV paths to the center
/// (`FormationRef::pull`); builds the corridors, and splits the segments that some
/// drone's corridor does not hold whole (see [`corridor::corridors`]) — in every path and
/// the center at once, so indices stay aligned. The result therefore has at least `points`
/// points. `ids` name the drones in errors.
#[allow(clippy::too_many_arguments)]
pub fn densify(
    map: &GridMap,
    params: &PlannerParams,
    ids: &[u32],
    extent: f64,
    center: &[CenterPose],
    paths: &[Vec<Vec2>],
    points: usize,
    formation: &FormationRef,
) -> Result<Aligned, PlanError> {
    let len = paths
        .iter()
        .map(Vec::len)
        .chain([center.len(), points])
        .max()
        .unwrap_or(0);
    let center_length: f64 = center
        .windows(2)
        .map(|w| (w[1].position() - w[0].position()).norm())
        .sum();
    let fractions = realloc::trapezoid_fractions(len, params.dt, center_length, 0.5 * params.a_max);
    let mut center = realloc::retime(center, CenterPose::position, &fractions);
    let mut paths: Vec<Vec<Vec2>> = paths
        .iter()
        .map(|p| {
            let mut p = insert_evenly(p, len);
            realloc::extend(&mut p, len);
            p
        })
        .collect();
    formation.pull(map, &center, &mut paths);

    let mut round = 0;
    loop {
        let corridors = parallel::map(paths.len(), parallel::threads(0, paths.len()), |i| {
            let id = ids.get(i).copied().unwrap_or(i as u32 + 1);
            corridor::corridors(map, &paths[i], extent)
                .into_iter()
                .enumerate()
                .map(|(k, c)| c.ok_or(PlanError::NoCorridor { id, k }))
                .collect::<Result<Vec<Rect>, PlanError>>()
        })
        .into_iter()
        .collect::<Result<Vec<_>, _>>()?;
        // Segments k (between k and k + 1) that some drone's corridor k does not hold.
        let mut gaps: Vec<usize> = paths
            .iter()
            .zip(&corridors)
            .flat_map(|(p, c)| corridor::uncovered_segments(p, c))
            .collect();
        gaps.sort_unstable();
        let disjoint = |c: &Vec<Rect>, k: usize| c[k].intersection(&c[k + 1]).is_none();
        if round == GAP_ROUNDS {
            // Segments that still are not held keep their overlapping corridors (the
            // optimizer's sample boxes then decide); disjoint ones cannot be flown.
            if let Some((i, k)) = gaps.iter().find_map(|&k| {
                corridors
                    .iter()
                    .position(|c| disjoint(c, k))
                    .map(|i| (i, k))
            }) {
                let id = ids.get(i).copied().unwrap_or(i as u32 + 1);
                return Err(PlanError::CorridorGap { id, k });
            }
            gaps.clear();
        }
        if gaps.is_empty() {
            return Ok(Aligned {
                center,
                paths,
                corridors,
            });
        }
        gaps.dedup();
        center = split_segments(&center, &gaps);
        for p in &mut paths {
            *p = split_segments(p, &gaps);
        }
        round += 1;
    }
}

/// Inserts the midpoint of each listed segment (k between points k and k + 1; sorted).
fn split_segments<T: realloc::Lerp>(path: &[T], segments: &[usize]) -> Vec<T> {
    let mut out = Vec::with_capacity(path.len() + segments.len());
    let mut next = segments.iter().peekable();
    for (k, &p) in path.iter().enumerate() {
        out.push(p);
        if next.peek() == Some(&&k) && k + 1 < path.len() {
            out.push(T::lerp(p, path[k + 1], 0.5));
            next.next();
        }
    }
    out
}
