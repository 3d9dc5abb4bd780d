//! Waypoint reallocation (Algorithm 2): make every UAV path and the center path the same
//! length, so index k is the same instant t_k = k·Δt for all of them.
//!
//! The paper's steps: extend the shorter UAV paths by repeating their last point up to the
//! longest (l_m points); insert h points evenly into every segment, with h chosen so the
//! densified length l = l_m + h(l_m − 1) comes closest to the center path's l_c; then extend
//! whichever of the two is shorter. Beyond the paper, [`insert_evenly`] densifies any path to
//! any longer length the same way (inserted points spread as evenly as the counts allow,
//! original points kept), which the horizon sizing and the optimizer use.

use crate::planner::geometry::{CenterPose, Vec2};

/// Extends `path` to `len` points by repeating its last point (the paper's Extend()).
pub fn extend<T: Clone>(path: &mut Vec<T>, len: usize) {
    if let Some(last) = path.last().cloned() {
        path.resize(len.max(path.len()), last);
    }
}

/// The paper's h (Algorithm 2, lines 3–10): the number of points to insert per segment so
/// that l_m + h(l_m − 1) comes closest to l_c, at most `h_max`.
pub fn inserted_per_segment(l_m: usize, l_c: usize, h_max: usize) -> usize {
    if l_m < 2 || l_c <= l_m {
        return 0;
    }
    let ideal = (l_c - l_m) as f64 / (l_m - 1) as f64;
    // Ties go to the larger h, as in line 5's strict comparison.
    let h = (ideal + 0.5).floor() as usize;
    h.min(h_max)
}

/// Something that can be interpolated along a path.
pub trait Lerp: Copy {
    fn lerp(a: Self, b: Self, t: f64) -> Self;
}

impl Lerp for Vec2 {
    fn lerp(a: Self, b: Self, t: f64) -> Self {
        a + (b - a) * t
    }
}

impl Lerp for CenterPose {
    /// Position and (unwrapped) heading both linearly.
    fn lerp(a: Self, b: Self, t: f64) -> Self {
        CenterPose {
            x: a.x + (b.x - a.x) * t,
            y: a.y + (b.y - a.y) * t,
            heading: a.heading + (b.heading - a.heading) * t,
        }
    }
}

/// Densifies `path` to exactly `len` points (`len` ≥ its length) by inserting points evenly
/// along its segments: the original points stay, segment s gets ⌊(s+1)·e/m⌋ − ⌊s·e/m⌋ of the
/// e = len − n new points (m segments). With e a multiple of m this is the paper's Insert().
/// A path shorter than two points is extended instead; a longer one is returned unchanged.
pub fn insert_evenly<T: Lerp>(path: &[T], len: usize) -> Vec<T> {
    let n = path.len();
    if n < 2 {
        let mut out = path.to_vec();
        extend(&mut out, len);
        return out;
    }
    if len <= n {
        return path.to_vec();
    }
    let segments = n - 1;
    let extra = len - n;
    let mut out = Vec::with_capacity(len);
    for s in 0..segments {
        let here = (s + 1) * extra / segments - s * extra / segments;
        out.push(path[s]);
        for k in 1..=here {
            out.push(T::lerp(path[s], path[s + 1], k as f64 / (here + 1) as f64));
        }
    }
    out.push(path[n - 1]);
    out
}

/// Algorithm 2: equal-length UAV paths and center path. Returns the reallocated center and
/// paths, each with the same number of points L + 1.
pub fn reallocate(
    center: &[CenterPose],
    paths: &[Vec<Vec2>],
    h_max: usize,
) -> (Vec<CenterPose>, Vec<Vec<Vec2>>) {
    let l_m = paths.iter().map(Vec::len).max().unwrap_or(0);
    let l_c = center.len();
    let h = inserted_per_segment(l_m, l_c, h_max);
    let l = if l_m >= 2 { l_m + h * (l_m - 1) } else { l_m };
    let mut out: Vec<Vec<Vec2>> = paths
        .iter()
        .map(|p| {
            let mut p = p.clone();
            extend(&mut p, l_m);
            insert_evenly(&p, l)
        })
        .collect();
    let mut c = center.to_vec();
    let total = l.max(l_c);
    extend(&mut c, total);
    for p in &mut out {
        extend(p, total);
    }
    (c, out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn h_is_the_closest_insert_count() {
        // l_m = 11: lengths 11, 21, 31, …; l_c = 24 is nearest 21 (h = 1), 27 nearest 31.
        assert_eq!(inserted_per_segment(11, 24, 10), 1);
        assert_eq!(inserted_per_segment(11, 27, 10), 2);
        assert_eq!(inserted_per_segment(11, 9, 10), 0);
        assert_eq!(inserted_per_segment(11, 500, 3), 3);
    }

    #[test]
    fn reallocation_equalizes_and_keeps_ends() {
        let center: Vec<CenterPose> = (0..24)
            .map(|k| CenterPose {
                x: k as f64,
                y: 0.0,
                heading: 0.0,
            })
            .collect();
        let long: Vec<Vec2> = (0..11).map(|k| Vec2::new(k as f64 * 2.0, 1.0)).collect();
        let short: Vec<Vec2> = (0..7).map(|k| Vec2::new(k as f64 * 3.0, -1.0)).collect();
        let (c, p) = reallocate(&center, &[long.clone(), short.clone()], 10);
        // h = 1: l = 21 < l_c = 24, so the UAV paths are extended to 24.
        assert_eq!(c.len(), 24);
        assert!(p.iter().all(|q| q.len() == 24));
        assert_eq!(p[0][0], long[0]);
        assert_eq!(p[0][2], long[1]);
        assert_eq!(p[0][1], Vec2::new(1.0, 1.0));
        assert_eq!(*p[1].last().unwrap(), *short.last().unwrap());
    }

    #[test]
    fn insert_evenly_keeps_original_points() {
        let path: Vec<Vec2> = (0..4).map(|k| Vec2::new(k as f64, 0.0)).collect();
        let out = insert_evenly(&path, 9);
        assert_eq!(out.len(), 9);
        for p in &path {
            assert!(out.contains(p));
        }
        assert!(out.windows(2).all(|w| w[1].x > w[0].x));
    }
}
