//! Signed distances from trajectory segments to a map's obstacles: what clearance the
//! metrics report and what the optimizer checks the flown curves against.

use crate::planner::geometry::{Rect, Vec2, segment_closest_to_origin, vec2};
use crate::planner::map::point_rect_distance;
use crate::scenario::MapSpec;

/// Signed distance from segment [a, b] to the nearest obstacle (negative inside one).
pub fn segment_clearance(a: Vec2, b: Vec2, map: &MapSpec) -> f64 {
    let circles = map.circles.iter().map(|c| {
        let center = vec2(c.center);
        segment_closest_to_origin(a - center, b - center).norm() - c.radius
    });
    let rects = map
        .rects
        .iter()
        .map(|r| segment_rect_signed_distance(a, b, vec2(r.min), vec2(r.max)));
    circles.chain(rects).fold(f64::INFINITY, f64::min)
}

/// Depth of `p` inside the rectangle (positive inside).
fn rect_depth(p: Vec2, min: Vec2, max: Vec2) -> f64 {
    (p.x - min.x)
        .min(max.x - p.x)
        .min(p.y - min.y)
        .min(max.y - p.y)
}

/// Signed distance from segment [a, b] to an axis-aligned rectangle: the gap when they are
/// apart, minus the deepest penetration when the segment enters it.
fn segment_rect_signed_distance(a: Vec2, b: Vec2, min: Vec2, max: Vec2) -> f64 {
    // Clip the segment to the rectangle (Liang–Barsky); a non-empty clip means contact.
    let d = b - a;
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    let mut hit = true;
    for axis in 0..2 {
        if d[axis].abs() < 1e-15 {
            if a[axis] < min[axis] || a[axis] > max[axis] {
                hit = false;
            }
        } else {
            let (mut lo, mut hi) = (
                (min[axis] - a[axis]) / d[axis],
                (max[axis] - a[axis]) / d[axis],
            );
            if lo > hi {
                std::mem::swap(&mut lo, &mut hi);
            }
            t0 = t0.max(lo);
            t1 = t1.min(hi);
        }
    }
    if hit && t0 <= t1 {
        // Depth is concave along the segment: ternary search for its maximum.
        let (mut lo, mut hi) = (t0, t1);
        for _ in 0..100 {
            let m1 = lo + (hi - lo) / 3.0;
            let m2 = hi - (hi - lo) / 3.0;
            if rect_depth(a + d * m1, min, max) < rect_depth(a + d * m2, min, max) {
                lo = m1;
            } else {
                hi = m2;
            }
        }
        return -rect_depth(a + d * (0.5 * (lo + hi)), min, max).max(0.0);
    }
    // Apart: the closest pair involves a segment end or a rectangle corner.
    let corners = [min, Vec2::new(max.x, min.y), max, Vec2::new(min.x, max.y)];
    let r = Rect::new(min, max);
    let mut best = point_rect_distance(a, &r).min(point_rect_distance(b, &r));
    for c in corners {
        best = best.min(segment_closest_to_origin(a - c, b - c).norm());
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rect_distance_apart_touching_and_through() {
        let (min, max) = (Vec2::new(0.0, 0.0), Vec2::new(2.0, 2.0));
        let d = segment_rect_signed_distance(Vec2::new(-1.0, 3.0), Vec2::new(3.0, 3.0), min, max);
        assert!((d - 1.0).abs() < 1e-12);
        // A diagonal passing a corner.
        let d = segment_rect_signed_distance(Vec2::new(3.0, 2.0), Vec2::new(2.0, 3.0), min, max);
        assert!((d - 0.5f64.sqrt()).abs() < 1e-9);
        // Straight through the middle: depth 1 at the center.
        let d = segment_rect_signed_distance(Vec2::new(-1.0, 1.0), Vec2::new(3.0, 1.0), min, max);
        assert!((d + 1.0).abs() < 1e-6, "{d}");
    }
}
