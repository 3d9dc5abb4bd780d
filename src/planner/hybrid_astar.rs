//! Hybrid A* for the formation center (Algorithm 1, line 2): a search over continuous
//! (x, y, heading) states whose successors are arcs of bounded curvature, pruned by one state
//! per (grid cell, heading bin). An analytic shot — the shortest Dubins curve to the goal pose —
//! ends the search, so the path arrives at g_c with heading ω_g exactly.
//!
//! The heading here is both the direction of travel and the formation's orientation ω_c^k, as
//! in the paper. It is kept unwrapped along the path (it changes continuously), so
//! ω_c^k − ω_s is the formation's actual rotation; the last heading equals ω_g modulo 2π.

use std::cmp::Ordering;
use std::collections::{BinaryHeap, HashMap, HashSet};
use std::f64::consts::{PI, TAU};
use std::hash::{BuildHasherDefault, Hasher};

use dubins_paths::f64::{DubinsPath, PosRot};

use crate::planner::geometry::{CenterPose, Vec2};
use crate::planner::map::GridMap;

/// Tuning of the center search.
#[derive(Debug, Clone, Copy)]
pub struct HybridParams {
    /// Minimum turning radius of the primitives and of the analytic shot, m.
    pub turning_radius: f64,
    /// Arc length of one primitive, m (more than a cell diagonal, so a successor leaves its
    /// parent's cell).
    pub step: f64,
    pub heading_bins: usize,
    /// Clearance every point of the path keeps from the exact obstacles, m.
    pub clearance: f64,
    /// Give up after this many expansions.
    pub max_expansions: usize,
    /// Weight on the heuristic (> 1 trades optimality for far fewer expansions).
    pub greed: f64,
    /// The room the whole formation wants around the center, m: its radius plus the safe
    /// distance. Zero plans the center as a point.
    pub footprint: f64,
    /// Extra cost per metre where the map leaves less than `footprint` of room, at its
    /// narrowest ([`Self::narrow_cost`]).
    pub footprint_weight: f64,
}

impl HybridParams {
    /// The paper's point search: no footprint.
    pub fn for_map(map: &GridMap, turning_radius: f64) -> Self {
        Self {
            turning_radius,
            step: 2.0 * map.resolution,
            heading_bins: 72,
            clearance: map.safe_distance,
            max_expansions: 200_000,
            greed: 1.5,
            footprint: 0.0,
            footprint_weight: 0.0,
        }
    }

    /// Sees the formation's footprint: the center keeps `footprint` of room where it can.
    pub fn with_footprint(self, footprint: f64, weight: f64) -> Self {
        Self {
            footprint,
            footprint_weight: weight,
            ..self
        }
    }

    /// The extra cost per metre of path at a point with `room` (the map's distance
    /// transform): `footprint_weight` where the room is the bare `clearance` the center
    /// needs, falling linearly to zero where the room reaches `footprint`. A narrower way is
    /// then taken only when the way with room is longer by more than `footprint_weight`
    /// times the narrow stretch (less where the narrowing is shallow).
    pub fn narrow_cost(&self, room: f64) -> f64 {
        let span = self.footprint - self.clearance;
        if span <= 0.0 || self.footprint_weight == 0.0 {
            return 0.0;
        }
        self.footprint_weight * ((self.footprint - room) / span).clamp(0.0, 1.0)
    }
}

#[derive(Debug, Clone, Copy)]
struct Node {
    pos: Vec2,
    heading: f64,
    g: f64,
    parent: u32,
    /// The curvature of the primitive that reached this node.
    curvature: f64,
}

/// Keys are already well-mixed cell and bin indices: a multiplicative hash is plenty, and
/// much cheaper than SipHash in this inner loop.
#[derive(Default)]
struct KeyHasher(u64);

impl Hasher for KeyHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 ^ u64::from(b)).wrapping_mul(0x100_0000_01b3);
        }
    }
    fn write_u64(&mut self, k: u64) {
        self.0 = k.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    }
}

type KeyBuild = BuildHasherDefault<KeyHasher>;

#[derive(PartialEq)]
struct Open {
    f: f64,
    node: u32,
}

impl Eq for Open {}

impl Ord for Open {
    fn cmp(&self, other: &Self) -> Ordering {
        // Min-heap on f; the node index breaks ties so the search is deterministic.
        other
            .f
            .total_cmp(&self.f)
            .then_with(|| other.node.cmp(&self.node))
    }
}

impl PartialOrd for Open {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

const NO_PARENT: u32 = u32::MAX;

/// Searches a center path from `start` to `goal` (poses with headings). Returns the poses at
/// about `step` spacing, first exactly `start`, last exactly at `goal`'s position with its
/// heading (unwrapped), or `None` when no path was found.
pub fn hybrid_astar(
    map: &GridMap,
    start: CenterPose,
    goal: CenterPose,
    p: &HybridParams,
) -> Option<Vec<CenterPose>> {
    let d = p.clearance;
    if !map.point_clear(start.position(), d) || !map.point_clear(goal.position(), d) {
        return None;
    }
    let field = distance_field(map, goal.position(), d);
    let heuristic = |pos: Vec2| {
        let euclid = (goal.position() - pos).norm();
        match map.cell_of(pos).map(|c| field[map.index(c)]) {
            // The field runs between cell centers; a cell's slack keeps it from overestimating.
            Some(f) if f.is_finite() => euclid.max(f - map.resolution),
            _ => euclid + 1e6,
        }
    };
    // A shot (which ends the search, whatever its cost) may not pass narrower than its own
    // ends: otherwise, once the goal is in sight, it would cut past obstacle corners the
    // primitives kept the formation's room from. Nor narrower than every way from its start
    // to the goal must (its bottleneck): where a gap is the only way, the shot may take it
    // as the primitives would, only straighter.
    let bottleneck = (p.footprint_weight > 0.0).then(|| bottleneck_field(map, goal.position(), d));
    let room_floor = |pos: Vec2| {
        let Some(bottleneck) = &bottleneck else {
            return 0.0;
        };
        let through = map.cell_of(pos).map_or(0.0, |c| bottleneck[map.index(c)]);
        p.footprint
            .min(map.room(pos))
            .min(map.room(goal.position()))
            .min(through)
    };
    let kappa = 1.0 / p.turning_radius;
    let curvatures = [0.0, kappa, -kappa, 0.5 * kappa, -0.5 * kappa];
    let substeps = (p.step / (0.25 * map.resolution)).ceil().max(1.0) as usize;
    let bin_width = TAU / p.heading_bins as f64;
    let key = |pos: Vec2, heading: f64| -> Option<u64> {
        let cell = map.cell_of(pos)?;
        let bin = (heading.rem_euclid(TAU) / bin_width) as usize % p.heading_bins;
        Some((map.index(cell) * p.heading_bins + bin) as u64)
    };

    let mut nodes = vec![Node {
        pos: start.position(),
        heading: start.heading,
        g: 0.0,
        parent: NO_PARENT,
        curvature: 0.0,
    }];
    let mut best: HashMap<u64, f64, KeyBuild> = HashMap::default();
    let mut closed: HashSet<u64, KeyBuild> = HashSet::default();
    let mut open = BinaryHeap::new();
    open.push(Open {
        f: p.greed * heuristic(start.position()),
        node: 0,
    });
    let mut expansions = 0usize;
    while let Some(Open { node, .. }) = open.pop() {
        let n = nodes[node as usize];
        let k = key(n.pos, n.heading)?;
        if !closed.insert(k) {
            continue;
        }
        // The shot is tried often, but only where the straight line to the goal is clear:
        // far from the goal in clutter it would fail anyway, after many samples.
        if expansions.is_multiple_of(3)
            && map.segment_clear(n.pos, goal.position(), d)
            && let Some(shot) = analytic_shot(map, &n, goal, p, room_floor(n.pos))
        {
            return Some(assemble(map, &nodes, node, shot));
        }
        expansions += 1;
        if expansions > p.max_expansions {
            return None;
        }
        'primitive: for &c in &curvatures {
            let ds = p.step / substeps as f64;
            let (mut pos, mut heading) = (n.pos, n.heading);
            let mut narrow = 0.0;
            for _ in 0..substeps {
                (pos, heading) = advance(pos, heading, c, ds);
                if !map.point_clear(pos, d) {
                    continue 'primitive;
                }
                narrow += p.narrow_cost(map.room(pos));
            }
            narrow /= substeps as f64;
            let Some(k) = key(pos, heading) else {
                continue;
            };
            if closed.contains(&k) {
                continue;
            }
            // Turning costs a little more than going straight: fewer needless wiggles.
            // Narrow stretches cost more where the formation would not fit.
            let g = n.g + p.step * (1.0 + 0.1 * (c * p.turning_radius).abs() + narrow);
            if best.get(&k).is_some_and(|&b| b <= g) {
                continue;
            }
            best.insert(k, g);
            nodes.push(Node {
                pos,
                heading,
                g,
                parent: node,
                curvature: c,
            });
            open.push(Open {
                f: g + p.greed * heuristic(pos),
                node: (nodes.len() - 1) as u32,
            });
        }
    }
    None
}

/// Moves along an arc of curvature `c` (straight when zero) by arc length `ds`.
fn advance(pos: Vec2, heading: f64, c: f64, ds: f64) -> (Vec2, f64) {
    if c == 0.0 {
        (pos + Vec2::new(heading.cos(), heading.sin()) * ds, heading)
    } else {
        let h1 = heading + c * ds;
        let r = 1.0 / c;
        let delta = Vec2::new(h1.sin() - heading.sin(), heading.cos() - h1.cos()) * r;
        (pos + delta, h1)
    }
}

/// The shortest Dubins curve from `n` to `goal`, sampled finely, if it stays clear and keeps
/// at least `room` everywhere (the map's distance transform).
fn analytic_shot(
    map: &GridMap,
    n: &Node,
    goal: CenterPose,
    p: &HybridParams,
    room: f64,
) -> Option<Vec<CenterPose>> {
    let q0 = PosRot::from_floats(n.pos.x, n.pos.y, n.heading.rem_euclid(TAU));
    let q1 = PosRot::from_floats(goal.x, goal.y, goal.heading.rem_euclid(TAU));
    let path = DubinsPath::shortest_from(q0, q1, p.turning_radius).ok()?;
    let fine = 0.25 * map.resolution;
    let mut samples = path.sample_many(fine);
    samples.push(path.endpoint());
    let mut out = Vec::with_capacity(samples.len());
    let mut heading = n.heading;
    for s in samples {
        let pos = Vec2::new(s.x(), s.y());
        // The room is per cell: a cell's slack keeps the ends themselves from failing.
        if !map.point_clear(pos, p.clearance) || map.room(pos) < room - map.resolution {
            return None;
        }
        heading = unwrap_near(s.rot(), heading);
        out.push(CenterPose {
            x: pos.x,
            y: pos.y,
            heading,
        });
    }
    // The last sample is the goal itself.
    if let Some(last) = out.last_mut() {
        *last = CenterPose {
            x: goal.x,
            y: goal.y,
            heading: unwrap_near(goal.heading, last.heading),
        };
    }
    Some(out)
}

/// The angle equal to `a` modulo 2π that is nearest `reference`.
pub fn unwrap_near(a: f64, reference: f64) -> f64 {
    a + TAU * ((reference - a + PI) / TAU).floor()
}

/// The node chain from the start to `last`, re-traced along its arcs, then the shot, all
/// resampled at about one cell: the center path then has about as many points as a UAV's
/// grid path, which keeps the reallocation's padding small.
fn assemble(map: &GridMap, nodes: &[Node], last: u32, shot: Vec<CenterPose>) -> Vec<CenterPose> {
    let mut chain = Vec::new();
    let mut i = last;
    while i != NO_PARENT {
        chain.push(nodes[i as usize]);
        i = nodes[i as usize].parent;
    }
    chain.reverse();
    let spacing = map.resolution;
    let pose = |pos: Vec2, heading: f64| CenterPose {
        x: pos.x,
        y: pos.y,
        heading,
    };
    let mut out = vec![pose(chain[0].pos, chain[0].heading)];
    for w in chain.windows(2) {
        let (from, to) = (w[0], w[1]);
        let arc = chord_arc_length(from, to);
        let pieces = (arc / spacing).round().max(1.0) as usize;
        let step = arc / pieces as f64;
        let (mut pos, mut heading) = (from.pos, from.heading);
        for _ in 1..pieces {
            (pos, heading) = advance(pos, heading, to.curvature, step);
            out.push(pose(pos, heading));
        }
        out.push(pose(to.pos, to.heading));
    }
    // The shot starts at the last node, already in the path.
    let mut travelled = 0.0;
    let mut prev = shot[0].position();
    let count = shot.len();
    for (k, s) in shot.into_iter().enumerate().skip(1) {
        travelled += (s.position() - prev).norm();
        prev = s.position();
        if travelled >= spacing - 1e-9 || k == count - 1 {
            out.push(s);
            travelled = 0.0;
        }
    }
    // A shot sample just before the goal may leave a tiny last step; merge it.
    let n = out.len();
    if n >= 3 && (out[n - 1].position() - out[n - 2].position()).norm() < 0.25 * spacing {
        out.remove(n - 2);
    }
    out
}

/// The arc length of the primitive from `from` to `to` (`to.curvature` applied).
fn chord_arc_length(from: Node, to: Node) -> f64 {
    let c = to.curvature;
    if c == 0.0 {
        (to.pos - from.pos).norm()
    } else {
        (to.heading - from.heading).abs() / c.abs()
    }
}

/// Grid distance (8-connected, no corner cutting) from `goal` to every cell center whose
/// clearance reaches `d`: the obstacle-aware part of the heuristic.
fn distance_field(map: &GridMap, goal: Vec2, d: f64) -> Vec<f64> {
    let mut dist = vec![f64::INFINITY; map.nx * map.ny];
    let Some(gc) = map.cell_of(goal) else {
        return dist;
    };
    let mut heap = BinaryHeap::new();
    let gi = map.index(gc);
    dist[gi] = (map.cell_center(gc) - goal).norm();
    heap.push(Open {
        f: dist[gi],
        node: gi as u32,
    });
    let res = map.resolution;
    while let Some(Open { f, node }) = heap.pop() {
        let idx = node as usize;
        if f > dist[idx] {
            continue;
        }
        for (nc, diagonal) in moves(map, idx, d) {
            let step = if diagonal { res * 2f64.sqrt() } else { res };
            let ni = map.index(nc);
            let nd = f + step;
            if nd < dist[ni] {
                dist[ni] = nd;
                heap.push(Open {
                    f: nd,
                    node: ni as u32,
                });
            }
        }
    }
    dist
}

/// The widest way from each cell to `goal`'s (8-connected, no corner cutting, over cells
/// whose clearance reaches `d`): the largest room r such that a way exists on which every
/// cell has at least r (the map's distance transform at the cell centers); 0 where no way is.
fn bottleneck_field(map: &GridMap, goal: Vec2, d: f64) -> Vec<f64> {
    let mut wide = vec![0.0f64; map.nx * map.ny];
    let Some(gc) = map.cell_of(goal) else {
        return wide;
    };
    let room = |c: (usize, usize)| map.room(map.cell_center(c));
    // `Open` is a min-heap on f: the widest cell first is the most negative.
    let mut heap = BinaryHeap::new();
    let gi = map.index(gc);
    wide[gi] = room(gc);
    heap.push(Open {
        f: -wide[gi],
        node: gi as u32,
    });
    while let Some(Open { f, node }) = heap.pop() {
        let idx = node as usize;
        if -f < wide[idx] {
            continue;
        }
        for (nc, _) in moves(map, idx, d) {
            let ni = map.index(nc);
            let w = wide[idx].min(room(nc));
            if w > wide[ni] {
                wide[ni] = w;
                heap.push(Open {
                    f: -w,
                    node: ni as u32,
                });
            }
        }
    }
    wide
}

/// The 8-neighbours of cell `idx` whose clearance reaches `d` (diagonals only where both
/// cells they pass between do too: no corner cutting), and whether each move is diagonal.
fn moves(map: &GridMap, idx: usize, d: f64) -> impl Iterator<Item = ((usize, usize), bool)> + '_ {
    let (i, j) = ((idx % map.nx) as i64, (idx / map.nx) as i64);
    let passable = move |x: i64, y: i64| {
        (x >= 0 && y >= 0 && x < map.nx as i64 && y < map.ny as i64)
            .then_some((x as usize, y as usize))
            .filter(|&c| map.cell_clearance(c) >= d && map.on_map(map.cell_center(c)))
    };
    NEIGHBORS.into_iter().filter_map(move |(di, dj)| {
        let nc = passable(i + di, j + dj)?;
        let diagonal = di != 0 && dj != 0;
        let cut = diagonal && (passable(i + di, j).is_none() || passable(i, j + dj).is_none());
        (!cut).then_some((nc, diagonal))
    })
}

/// The eight grid moves.
pub const NEIGHBORS: [(i64, i64); 8] = [
    (1, 0),
    (-1, 0),
    (0, 1),
    (0, -1),
    (1, 1),
    (1, -1),
    (-1, 1),
    (-1, -1),
];

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::{Circle, MapSpec, RectObstacle};

    #[test]
    fn the_bottleneck_is_the_gap_every_way_must_pass_and_the_room_where_none_must() {
        // A wall across the map at y = 10 with a 2 m gap: the only way from south to north.
        let spec = MapSpec {
            width: 20.0,
            height: 20.0,
            resolution: 0.25,
            circles: vec![],
            rects: vec![
                RectObstacle {
                    min: [0.0, 9.5],
                    max: [9.0, 10.5],
                },
                RectObstacle {
                    min: [11.0, 9.5],
                    max: [20.0, 10.5],
                },
            ],
        };
        let map = GridMap::new(&spec, 0.2);
        let goal = Vec2::new(10.0, 17.0);
        let wide = bottleneck_field(&map, goal, 0.2);
        let at = |x: f64, y: f64| wide[map.index(map.cell_of(Vec2::new(x, y)).unwrap())];
        let gap = map.room(Vec2::new(10.0, 10.0));
        assert!((0.5..=1.25).contains(&gap), "gap room {gap}");
        // South of the wall every way goes through the gap.
        for (x, y) in [(10.0, 3.0), (2.0, 2.0), (18.0, 6.0)] {
            assert!(
                (at(x, y) - gap).abs() <= map.resolution,
                "({x}, {y}): {}",
                at(x, y)
            );
        }
        // North of it the way to the goal is as wide as the cell itself allows, at most.
        let north = at(10.0, 14.0);
        assert!(north > gap + 1.0 && north <= map.room(Vec2::new(10.0, 14.0)) + 1e-9);
    }

    #[test]
    fn dubins_heading_convention_is_counterclockwise_from_x() {
        let q0 = PosRot::from_floats(0.0, 0.0, 0.0);
        let q1 = PosRot::from_floats(10.0, 0.0, 0.0);
        let path = DubinsPath::shortest_from(q0, q1, 1.0).unwrap();
        assert!((path.length() - 10.0).abs() < 1e-9);
        let q1 = PosRot::from_floats(0.0, 10.0, PI / 2.0);
        let q0 = PosRot::from_floats(0.0, 0.0, PI / 2.0);
        let mid = DubinsPath::shortest_from(q0, q1, 1.0).unwrap().sample(5.0);
        assert!(mid.x().abs() < 1e-9 && (mid.y() - 5.0).abs() < 1e-9);
    }

    #[test]
    fn center_path_goes_around_a_disc_and_ends_at_the_goal_heading() {
        let spec = MapSpec {
            width: 30.0,
            height: 30.0,
            resolution: 1.0,
            circles: vec![Circle {
                center: [15.0, 15.0],
                radius: 4.0,
            }],
            rects: vec![],
        };
        let map = GridMap::new(&spec, 0.4);
        let start = CenterPose {
            x: 15.0,
            y: 3.0,
            heading: PI / 2.0,
        };
        let goal = CenterPose {
            x: 15.0,
            y: 27.0,
            heading: PI,
        };
        let p = HybridParams::for_map(&map, 3.0);
        let path = hybrid_astar(&map, start, goal, &p).expect("a path");
        assert_eq!(path[0], start);
        let last = path.last().unwrap();
        assert!((last.x - goal.x).abs() < 1e-9 && (last.y - goal.y).abs() < 1e-9);
        assert!((last.heading - PI).rem_euclid(TAU) < 1e-6);
        for w in path.windows(2) {
            assert!(map.segment_clear(w[0].position(), w[1].position(), 0.0));
            assert!((w[1].heading - w[0].heading).abs() < 1.0);
        }
        for s in &path {
            assert!(map.clearance(s.position()) >= 0.4 - 1e-9);
        }
    }
}
