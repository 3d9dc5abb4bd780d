//! Swarm-A* (Algorithm 1): one grid search per UAV, 8-connected without corner cutting, scored
//! f = g + α1·h1 + α2·h2 where h1 is the straight distance to the UAV's goal and h2 the
//! distance to n_r, the center-path point nearest the parent being expanded. h2 pulls every UAV
//! toward the formation center's path, so the swarm passes each obstacle on the same side;
//! α2 = 0 leaves plain A* (the ablation the cohesion count compares against).
//!
//! The path's first point is the UAV's exact start and its last the exact goal; the points in
//! between are the centers of the cells it crosses, one grid move apart.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use crate::planner::geometry::Vec2;
use crate::planner::hybrid_astar::NEIGHBORS;
use crate::planner::map::{Cell, GridMap};

/// Nearest-point queries on the center path: points bucketed in a coarse grid, searched ring
/// by ring outward until no nearer point can exist.
#[derive(Debug, Clone)]
pub struct PointIndex {
    points: Vec<Vec2>,
    origin: Vec2,
    bucket: f64,
    nx: usize,
    ny: usize,
    /// Point indices per bucket, row-major (CSR: `starts[b]..starts[b + 1]` into `items`).
    starts: Vec<u32>,
    items: Vec<u32>,
}

impl PointIndex {
    /// Builds the index; `points` must not be empty.
    pub fn new(points: Vec<Vec2>, bucket: f64) -> Self {
        let min = points
            .iter()
            .fold(Vec2::repeat(f64::INFINITY), |a, p| a.inf(p));
        let max = points
            .iter()
            .fold(Vec2::repeat(f64::NEG_INFINITY), |a, p| a.sup(p));
        let nx = ((max.x - min.x) / bucket).floor() as usize + 1;
        let ny = ((max.y - min.y) / bucket).floor() as usize + 1;
        let slot = |p: &Vec2| {
            let i = (((p.x - min.x) / bucket) as usize).min(nx - 1);
            let j = (((p.y - min.y) / bucket) as usize).min(ny - 1);
            j * nx + i
        };
        let mut counts = vec![0u32; nx * ny + 1];
        for p in &points {
            counts[slot(p) + 1] += 1;
        }
        for b in 0..nx * ny {
            counts[b + 1] += counts[b];
        }
        let starts = counts.clone();
        let mut fill = counts;
        let mut items = vec![0u32; points.len()];
        for (k, p) in points.iter().enumerate() {
            let b = slot(p);
            items[fill[b] as usize] = k as u32;
            fill[b] += 1;
        }
        Self {
            points,
            origin: min,
            bucket,
            nx,
            ny,
            starts,
            items,
        }
    }

    pub fn points(&self) -> &[Vec2] {
        &self.points
    }

    /// The index of the point nearest `q` (the lowest index among equals).
    pub fn nearest(&self, q: Vec2) -> usize {
        let ci = ((q.x - self.origin.x) / self.bucket).floor();
        let cj = ((q.y - self.origin.y) / self.bucket).floor();
        let (ci, cj) = (
            ci.clamp(0.0, (self.nx - 1) as f64) as i64,
            cj.clamp(0.0, (self.ny - 1) as f64) as i64,
        );
        let mut best = (f64::INFINITY, usize::MAX);
        let max_ring = self.nx.max(self.ny) as i64;
        for ring in 0..=max_ring {
            // Every point in ring r or beyond is at least (r − 1)·bucket away from q's bucket
            // (plus q's own distance outside the grid, ignored: it only makes this weaker).
            if best.1 != usize::MAX && ((ring - 1) as f64) * self.bucket > best.0 {
                break;
            }
            for j in (cj - ring)..=(cj + ring) {
                for i in (ci - ring)..=(ci + ring) {
                    let on_ring = (i - ci).abs() == ring || (j - cj).abs() == ring;
                    if !on_ring || i < 0 || j < 0 || i >= self.nx as i64 || j >= self.ny as i64 {
                        continue;
                    }
                    let b = j as usize * self.nx + i as usize;
                    for &k in &self.items[self.starts[b] as usize..self.starts[b + 1] as usize] {
                        let d = (self.points[k as usize] - q).norm();
                        if d < best.0 || (d == best.0 && (k as usize) < best.1) {
                            best = (d, k as usize);
                        }
                    }
                }
            }
        }
        best.1
    }
}

#[derive(PartialEq)]
struct Open {
    f: f64,
    h: f64,
    cell: u32,
}

impl Eq for Open {}

impl Ord for Open {
    fn cmp(&self, other: &Self) -> Ordering {
        // Min-heap on f, then on the heuristic part (prefer nodes nearer the goal), then the
        // cell index: deterministic.
        other
            .f
            .total_cmp(&self.f)
            .then_with(|| other.h.total_cmp(&self.h))
            .then_with(|| other.cell.cmp(&self.cell))
    }
}

impl PartialOrd for Open {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

const NONE: u32 = u32::MAX;

/// Buffers reused across the UAVs' searches, and what they can share: the UAVs search the
/// same map against the same center path, mostly through the same cells, so which moves out of
/// a cell are feasible and which center-path point is nearest a cell are computed once.
/// A `Scratch` therefore belongs to one map and one center path.
#[derive(Debug, Default)]
pub struct Scratch {
    g: Vec<f64>,
    parent: Vec<u32>,
    closed: Vec<bool>,
    touched: Vec<u32>,
    /// Per cell: bit 8 set once known; bit k the feasibility of move `NEIGHBORS[k]` between
    /// cell centers.
    moves: Vec<u16>,
    /// Per cell: the center-path point nearest its center (`NONE` until asked).
    nearest: Vec<u32>,
}

const KNOWN: u16 = 1 << 8;

impl Scratch {
    fn prepare(&mut self, cells: usize) {
        if self.g.len() != cells {
            self.g = vec![f64::INFINITY; cells];
            self.parent = vec![NONE; cells];
            self.closed = vec![false; cells];
            self.moves = vec![0; cells];
            self.nearest = vec![NONE; cells];
            self.touched.clear();
        } else {
            for &c in &self.touched {
                self.g[c as usize] = f64::INFINITY;
                self.parent[c as usize] = NONE;
                self.closed[c as usize] = false;
            }
            self.touched.clear();
        }
    }
}

/// Whether the move `d` from cell `c` is feasible between cell centers: the target free, no
/// corner cut (both cells beside a diagonal free), and the segment clear by `clearance`.
fn move_ok(map: &GridMap, c: Cell, (di, dj): (i64, i64), clearance: f64) -> bool {
    let (ni, nj) = (c.0 as i64 + di, c.1 as i64 + dj);
    if ni < 0 || nj < 0 || ni >= map.nx as i64 || nj >= map.ny as i64 {
        return false;
    }
    let n = (ni as usize, nj as usize);
    if !map.is_free(n) {
        return false;
    }
    if di != 0 && dj != 0 && (!map.is_free((n.0, c.1)) || !map.is_free((c.0, n.1))) {
        return false;
    }
    map.segment_clear(map.cell_center(c), map.cell_center(n), clearance)
}

/// Weights of swarm-A*'s two heuristic terms.
#[derive(Debug, Clone, Copy)]
pub struct SwarmWeights {
    pub alpha1: f64,
    pub alpha2: f64,
}

/// One UAV's search from `start` to `goal` (both must be clear of obstacles by the map's
/// `safe_distance`), pulled toward `reference` (the center path). `None` when the goal cannot
/// be reached on the grid.
pub fn swarm_astar(
    map: &GridMap,
    start: Vec2,
    goal: Vec2,
    reference: &PointIndex,
    w: SwarmWeights,
    scratch: &mut Scratch,
) -> Option<Vec<Vec2>> {
    let sc = map.cell_of(start)?;
    let gc = map.cell_of(goal)?;
    if sc == gc {
        return Some(vec![start, goal]);
    }
    scratch.prepare(map.nx * map.ny);
    let si = map.index(sc) as u32;
    let gi = map.index(gc) as u32;
    let position = |c: Cell, idx: u32| {
        if idx == si {
            start
        } else if idx == gi {
            goal
        } else {
            map.cell_center(c)
        }
    };
    // The start and goal cells are usable whatever their centers' clearance: the search
    // works from the exact points there, which the caller has checked.
    let free = |c: Cell, idx: u32| idx == si || idx == gi || map.is_free(c);
    // Segments keep half the inflation margin; those touching the exact start or goal, only
    // the safe distance that those points are known to keep.
    let inner_clearance = 0.5 * (map.safe_distance + map.inflation);

    let near_end = |c: Cell| {
        let close = |e: Cell| c.0.abs_diff(e.0) <= 2 && c.1.abs_diff(e.1) <= 2;
        close(sc) || close(gc)
    };

    let mut open = BinaryHeap::new();
    scratch.g[si as usize] = 0.0;
    scratch.touched.push(si);
    open.push(Open {
        f: 0.0,
        h: 0.0,
        cell: si,
    });
    while let Some(Open { cell, .. }) = open.pop() {
        let ci = cell as usize;
        if scratch.closed[ci] {
            continue;
        }
        scratch.closed[ci] = true;
        if cell == gi {
            break;
        }
        let here = (ci % map.nx, ci / map.nx);
        let pos_p = position(here, cell);
        let r = if cell == si || cell == gi {
            reference.nearest(pos_p)
        } else {
            if scratch.nearest[ci] == NONE {
                scratch.nearest[ci] = reference.nearest(pos_p) as u32;
            }
            scratch.nearest[ci] as usize
        };
        let n_r = reference.points()[r];
        // Near this UAV's own start or goal, positions and free cells differ from the shared
        // grid's: decide those moves afresh. Elsewhere, use (or fill) the shared table.
        let special = near_end(here);
        if !special && scratch.moves[ci] & KNOWN == 0 {
            let mut bits = KNOWN;
            for (k, &d) in NEIGHBORS.iter().enumerate() {
                if move_ok(map, here, d, inner_clearance) {
                    bits |= 1 << k;
                }
            }
            scratch.moves[ci] = bits;
        }
        for (k, &(di, dj)) in NEIGHBORS.iter().enumerate() {
            let (ni, nj) = (here.0 as i64 + di, here.1 as i64 + dj);
            if ni < 0 || nj < 0 || ni >= map.nx as i64 || nj >= map.ny as i64 {
                continue;
            }
            let nc = (ni as usize, nj as usize);
            let nidx = map.index(nc) as u32;
            if scratch.closed[nidx as usize] {
                continue;
            }
            let pos_c = position(nc, nidx);
            let feasible = if special {
                let corner_ok = di == 0 || dj == 0 || {
                    let a = (ni as usize, here.1);
                    let b = (here.0, nj as usize);
                    free(a, map.index(a) as u32) && free(b, map.index(b) as u32)
                };
                let touches_end = cell == si || cell == gi || nidx == si || nidx == gi;
                let need = if touches_end {
                    map.safe_distance
                } else {
                    inner_clearance
                };
                free(nc, nidx) && corner_ok && map.segment_clear(pos_p, pos_c, need)
            } else {
                scratch.moves[ci] & (1 << k) != 0
            };
            if !feasible {
                continue;
            }
            let g = scratch.g[ci] + (pos_c - pos_p).norm();
            let old = scratch.g[nidx as usize];
            if g >= old {
                // "Judge" (line 17): keep the parent that gives the shorter path.
                continue;
            }
            if old.is_infinite() {
                scratch.touched.push(nidx);
            }
            scratch.g[nidx as usize] = g;
            scratch.parent[nidx as usize] = cell;
            let h = w.alpha1 * (pos_c - goal).norm() + w.alpha2 * (pos_c - n_r).norm();
            open.push(Open {
                f: g + h,
                h,
                cell: nidx,
            });
        }
    }
    if !scratch.closed[gi as usize] {
        return None;
    }
    let mut path = Vec::new();
    let mut c = gi;
    while c != NONE {
        let cell = (c as usize % map.nx, c as usize / map.nx);
        path.push(position(cell, c));
        c = scratch.parent[c as usize];
    }
    path.reverse();
    Some(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_point_matches_brute_force() {
        let pts: Vec<Vec2> = (0..200)
            .map(|k| {
                let t = k as f64 * 0.1;
                Vec2::new(10.0 + 8.0 * t.cos() + t, 10.0 + 5.0 * (1.3 * t).sin())
            })
            .collect();
        let index = PointIndex::new(pts.clone(), 1.5);
        for q in [
            Vec2::new(0.0, 0.0),
            Vec2::new(14.2, 9.1),
            Vec2::new(40.0, -3.0),
            Vec2::new(25.0, 16.0),
        ] {
            let brute = (0..pts.len())
                .min_by(|&a, &b| (pts[a] - q).norm().total_cmp(&(pts[b] - q).norm()))
                .unwrap();
            let got = index.nearest(q);
            assert!(((pts[got] - q).norm() - (pts[brute] - q).norm()).abs() < 1e-12);
        }
    }
}
