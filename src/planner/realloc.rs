//! Waypoint reallocation (Algorithm 2): make every UAV path and the center path the same
//! length, so index k is the same instant t_k = k·Δt for all of them.
//!
//! The paper's steps: extend the shorter UAV paths by repeating their last point up to the
//! longest (l_m points); insert h points evenly into every segment, with h chosen so the
//! densified length l = l_m + h(l_m − 1) comes closest to the center path's l_c; then extend
//! whichever of the two is shorter. Beyond the paper, [`insert_evenly`] densifies any path to
//! any longer length the same way (inserted points spread as evenly as the counts allow,
//! original points kept), which the horizon sizing and the optimizer use; and
//! [`retime`] places a path's points along a rest-to-rest speed profile, so that index k is
//! where a vehicle that speeds up, cruises and slows down within its acceleration bound
//! would be at k·Δt (evenly spaced points would ask for full speed from the first step to
//! the last).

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

/// A rest-to-rest trapezoidal speed profile: constant acceleration `accel` up to a cruise
/// speed, cruise, the same deceleration to rest, covering `length` in `(points − 1)·dt`.
/// Returns the fraction of `length` covered at each of the `points` instants (0 first, 1
/// last, non-decreasing). The cruise speed is the lowest that covers the length in the
/// time; when even a triangle at `accel` cannot, the triangle's acceleration is raised to
/// fit (the optimizer then reports, or repairs, what that asks for).
pub fn trapezoid_fractions(points: usize, dt: f64, length: f64, accel: f64) -> Vec<f64> {
    if points < 2 {
        return vec![1.0; points];
    }
    let last = points - 1;
    let total = last as f64 * dt;
    if !(length > 0.0 && total > 0.0 && accel > 0.0) {
        return (0..points).map(|k| k as f64 / last as f64).collect();
    }
    // length = v (T − v/a): the smaller root is the profile's cruise speed.
    let a = accel.max(4.0 * length / (total * total));
    let disc = (a * total).powi(2) - 4.0 * a * length;
    let v = 0.5 * (a * total - disc.max(0.0).sqrt());
    let ramp = v / a;
    (0..points)
        .map(|k| {
            let t = k as f64 * dt;
            let s = if t <= ramp {
                0.5 * a * t * t
            } else if t >= total - ramp {
                length - 0.5 * a * (total - t).powi(2)
            } else {
                0.5 * v * ramp + v * (t - ramp)
            };
            if k == last {
                1.0
            } else {
                (s / length).clamp(0.0, 1.0)
            }
        })
        .collect()
}

/// Resamples `path` at the given fractions of its arc length (as [`trapezoid_fractions`]
/// gives), interpolating within segments; `position` says where a point is. The first and
/// last points are kept exactly.
pub fn retime<T: Lerp>(path: &[T], position: impl Fn(&T) -> Vec2, fractions: &[f64]) -> Vec<T> {
    let Some((&first, &last)) = path.first().zip(path.last()) else {
        return Vec::new();
    };
    let mut arc = Vec::with_capacity(path.len());
    let mut total = 0.0;
    arc.push(0.0);
    for w in path.windows(2) {
        total += (position(&w[1]) - position(&w[0])).norm();
        arc.push(total);
    }
    if total <= 0.0 {
        return vec![first; fractions.len()];
    }
    let mut seg = 0;
    let n = fractions.len();
    fractions
        .iter()
        .enumerate()
        .map(|(k, &f)| {
            if k == 0 {
                return first;
            }
            if k + 1 == n {
                return last;
            }
            let s = f.clamp(0.0, 1.0) * total;
            while seg + 2 < path.len() && arc[seg + 1] < s {
                seg += 1;
            }
            let len = arc[seg + 1] - arc[seg];
            let t = if len > 0.0 {
                ((s - arc[seg]) / len).clamp(0.0, 1.0)
            } else {
                0.0
            };
            T::lerp(path[seg], path[seg + 1], t)
        })
        .collect()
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
    fn trapezoid_speeds_up_cruises_and_slows_down() {
        // 20 m in 10 s at 1 m/s²: cruise v = (10 − √20)/2 ≈ 2.76 m/s, ramps of 2.76 s.
        let (dt, a, len) = (0.1, 1.0, 20.0);
        let f = trapezoid_fractions(101, dt, len, a);
        assert_eq!((f[0], f[100]), (0.0, 1.0));
        assert!(f.windows(2).all(|w| w[1] >= w[0]));
        let speed: Vec<f64> = f.windows(2).map(|w| (w[1] - w[0]) * len / dt).collect();
        let v = 0.5 * (10.0 - 20f64.sqrt());
        assert!((speed[50] - v).abs() < 1e-9, "{}", speed[50]);
        assert!(speed[0] < 0.1 && speed[99] < 0.1);
        // Acceleration never exceeds the bound (second differences of position).
        for w in f.windows(3) {
            let acc = (w[2] - 2.0 * w[1] + w[0]) * len / (dt * dt);
            assert!(acc.abs() <= a + 1e-6, "{acc}");
        }
        // Too little time for a triangle at a: the acceleration is raised to fit.
        let g = trapezoid_fractions(11, 0.1, 20.0, 1.0);
        assert_eq!((g[0], g[10]), (0.0, 1.0));
        assert!((g[5] - 0.5).abs() < 1e-9);
    }

    #[test]
    fn retime_follows_the_polyline() {
        let path: Vec<Vec2> = [(0.0, 0.0), (3.0, 0.0), (3.0, 4.0)]
            .iter()
            .map(|&(x, y)| Vec2::new(x, y))
            .collect();
        let out = retime(&path, |p| *p, &[0.0, 0.25, 0.5, 0.9, 1.0]);
        let want = [(0.0, 0.0), (1.75, 0.0), (3.0, 0.5), (3.0, 3.3), (3.0, 4.0)];
        for (p, w) in out.iter().zip(want) {
            assert!((p - Vec2::new(w.0, w.1)).norm() < 1e-12, "{p:?} vs {w:?}");
        }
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
