//! The separation constraint (13g), convexified: half-planes n·(q_i − o) ≥ d per sample,
//! for the priority-ordered scheme (against an earlier UAV's trajectory, d = R_safe). The
//! simultaneous scheme's split of each pair is in [`super::split`].

use std::collections::BTreeSet;

use super::FormationProblem;
use super::MARGIN_DISTANCE;
use super::qp::UavData;
use crate::planner::geometry::{Rect, Vec2, rotation, segment_closest_to_origin, vec2};
use crate::planner::trajectory::TrajectorySample;

/// A half-plane of the separation linearization at sample k: n·(q_i^k − other) ≥ distance.
/// `j` is the other UAV of the pair (for diagnostics).
#[derive(Debug, Clone, Copy)]
pub(super) struct HalfPlane {
    pub j: usize,
    pub k: usize,
    pub n: Vec2,
    pub other: Vec2,
    pub distance: f64,
    /// A plane of round 1's wide split between a far pair ([`super::split::split_planes`]):
    /// a solve leaves it out until its solution crosses it.
    pub far: bool,
}

/// The candidate intervals (j, k) whose relative segment in `iterate` comes within
/// `threshold` of the origin.
pub(super) fn close_intervals(
    iterate: &[Vec2],
    earlier: &[&[TrajectorySample]],
    threshold: f64,
) -> BTreeSet<(usize, usize)> {
    let mut out = BTreeSet::new();
    for (j, traj) in earlier.iter().enumerate() {
        for k in 0..iterate.len() - 1 {
            let d0 = iterate[k] - vec2(traj[k].p);
            let d1 = iterate[k + 1] - vec2(traj[k + 1].p);
            if segment_closest_to_origin(d0, d1).norm() < threshold {
                out.insert((j, k));
            }
        }
    }
    out
}

/// The side to keep UAV i on when nothing better is known: the formation's (the reference
/// relative vector), else the searched paths', else +x.
pub(super) fn fallback_normal(problem: &FormationProblem, i: usize, j: usize, k: usize) -> Vec2 {
    let c = &problem.center[k];
    let reference =
        rotation(c.heading - problem.start_heading) * (problem.shape[i] - problem.shape[j]);
    let path_side = problem.drones[i].path[k] - problem.drones[j].path[k];
    [reference, path_side]
        .into_iter()
        .find(|v| v.norm() > 1e-9 && v.iter().all(|x| x.is_finite()))
        .map_or(Vec2::new(1.0, 0.0), |v| v.normalize())
}

/// The half-plane normal for interval [k, k+1] of UAV i against UAV j.
///
/// If the previous iterate keeps its distance along the interval, the normal points to the
/// closest point of the relative segment: the previous iterate then satisfies the new
/// half-planes, so the iteration never loses feasibility. If it does not, the normal points
/// from UAV j to the nearest point UAV i could actually occupy (its corridor box minus the
/// R_safe disc around j): linearizing at the violating iterate itself could point across a
/// narrow corridor, where no amount of moving helps, while this way a single file forms.
/// Within a run of violated intervals the side of the previous interval (`prev`) is kept
/// where a nearby point allows it: switching sides between consecutive intervals would ask
/// the relative position to jump across UAV j.
pub(super) fn interval_normal(
    data: &UavData<'_>,
    pos: &[Vec2],
    traj: &[TrajectorySample],
    j: usize,
    k: usize,
    prev: Option<Vec2>,
) -> Vec2 {
    let problem = data.problem;
    let r = problem.separation_target() + MARGIN_DISTANCE;
    let d0 = pos[k] - vec2(traj[k].p);
    let d1 = pos[k + 1] - vec2(traj[k + 1].p);
    let closest = segment_closest_to_origin(d0, d1);
    if closest.norm() >= r {
        return closest.normalize();
    }
    // The worse end decides.
    let s = if d0.norm() <= d1.norm() { k } else { k + 1 };
    let other = vec2(traj[s].p);
    let options: Vec<(f64, Vec2)> = data.boxes[s]
        .map(|b| reachable_outside_disc(pos[s], &b, other, r))
        .unwrap_or_default()
        .into_iter()
        .map(|(d, p)| (d, p - other))
        .filter(|(_, v)| v.norm() > 1e-9)
        .collect();
    let nearest = options.iter().map(|o| o.0).fold(f64::INFINITY, f64::min);
    // Among the nearby options, the one on the preferred side: the previous interval's,
    // else the formation's.
    let side = prev.unwrap_or_else(|| fallback_normal(problem, data.i, j, k));
    let target = options
        .iter()
        .filter(|(d, _)| *d <= nearest + if prev.is_some() { r } else { 1e-9 })
        .map(|(_, v)| v.normalize())
        .max_by(|a, b| a.dot(&side).total_cmp(&b.dot(&side)));
    match target {
        Some(v) => v.normalize(),
        None if closest.norm() > 1e-3 => closest.normalize(),
        None => fallback_normal(problem, data.i, j, k),
    }
}

/// Points of `bx` at distance ≥ `r` from `c` that are locally nearest to `q` (on the circle
/// or the box's boundary), each with its distance from `q`; empty if the disc covers the
/// box.
pub(super) fn reachable_outside_disc(q: Vec2, bx: &Rect, c: Vec2, r: f64) -> Vec<(f64, Vec2)> {
    let mut found: Vec<(f64, Vec2)> = Vec::new();
    let mut offer = |p: Vec2| {
        let inside = p.x >= bx.min.x - 1e-12
            && p.x <= bx.max.x + 1e-12
            && p.y >= bx.min.y - 1e-12
            && p.y <= bx.max.y + 1e-12;
        if inside && (p - c).norm() >= r * (1.0 - 1e-12) {
            found.push(((p - q).norm(), p));
        }
    };
    let radial = q - c;
    if radial.norm() > 1e-9 {
        offer(c + radial * (r / radial.norm()));
    }
    let corners = [
        bx.min,
        Vec2::new(bx.max.x, bx.min.y),
        bx.max,
        Vec2::new(bx.min.x, bx.max.y),
    ];
    for e in 0..4 {
        let (u, w) = (corners[e], corners[(e + 1) % 4]);
        let dir = w - u;
        let len2 = dir.norm_squared();
        if len2 <= 0.0 {
            offer(u);
            continue;
        }
        let at = |t: f64| u + dir * t.clamp(0.0, 1.0);
        offer(at((q - u).dot(&dir) / len2));
        offer(u);
        // Where the edge's line leaves the circle: |u + t·dir − c| = r.
        let f = u - c;
        let (qa, qb, qc) = (len2, 2.0 * f.dot(&dir), f.norm_squared() - r * r);
        let disc = qb * qb - 4.0 * qa * qc;
        if disc >= 0.0 {
            for t in [
                (-qb - disc.sqrt()) / (2.0 * qa),
                (-qb + disc.sqrt()) / (2.0 * qa),
            ] {
                if (0.0..=1.0).contains(&t) {
                    // Nudge outward so rounding cannot put it back inside.
                    let p = u + dir * t;
                    let out = p - c;
                    offer(c + out * ((r * (1.0 + 1e-12)) / out.norm().max(1e-300)));
                    offer(p);
                }
            }
        }
    }
    found
}

/// The pair (j, interval k, distance) with the smallest continuous distance below R_safe.
pub(super) fn worst_separation(
    pos: &[Vec2],
    earlier: &[&[TrajectorySample]],
) -> Option<(usize, usize, f64)> {
    let mut worst: Option<(usize, usize, f64)> = None;
    for (j, traj) in earlier.iter().enumerate() {
        for k in 0..pos.len() - 1 {
            let d = segment_closest_to_origin(
                pos[k] - vec2(traj[k].p),
                pos[k + 1] - vec2(traj[k + 1].p),
            )
            .norm();
            if worst.is_none_or(|(_, _, w)| d < w) {
                worst = Some((j, k, d));
            }
        }
    }
    worst
}
