//! The simultaneous scheme's split of the separation (13g) between the two UAVs of each
//! close pair, and a round's closest pair. Both sweep every pair over every interval; a
//! broad phase over blocks of [`BLOCK`] intervals skips the blocks where two UAVs stay
//! farther apart than what is looked for (swarm50: 1225 pairs × 631 intervals a round,
//! most of them tens of metres apart).

use std::collections::HashMap;

use super::FormationProblem;
use super::MARGIN_DISTANCE;
use super::separation::{HalfPlane, fallback_normal};
use crate::planner::geometry::{Rect, Vec2, segment_closest_to_origin};
use crate::planner::parallel;

/// The last round's split directions per pair (i, j), i < j: (interval k, n), sorted by k.
pub(super) type Normals = HashMap<(usize, usize), Vec<(usize, Vec2)>>;

/// What round 1 starts from, which decides whose sides it trusts ([`split_planes`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum RoundOne {
    /// The searched paths, which may hold a pair on the side the search squeezed or swapped
    /// it to: the formation's sides decide.
    Searched,
    /// The free round's trajectories: a pair keeps the side it passes on where the two have
    /// room ([`FIRST_ROUND_KEEPS_SIDE`]).
    Free,
}

/// Intervals per block of the broad phase.
const BLOCK: usize = 16;

/// Per UAV, the bounding box of each block's samples: block b holds intervals
/// bB … (b+1)B − 1, so samples bB ..= (b+1)B. Two UAVs whose boxes of a block are d
/// apart stay at least d apart along all of its intervals (each interval's relative
/// segment joins two points of the difference of the boxes).
struct Blocks(Vec<Vec<Rect>>);

impl Blocks {
    fn of(positions: &[Vec<Vec2>]) -> Self {
        Self(
            positions
                .iter()
                .map(|p| {
                    let intervals = p.len().saturating_sub(1);
                    (0..intervals.div_ceil(BLOCK))
                        .map(|b| {
                            let end = ((b + 1) * BLOCK).min(intervals);
                            bounding(&p[b * BLOCK..=end])
                        })
                        .collect()
                })
                .collect(),
        )
    }

    /// How far apart UAVs i and j's boxes of block b are (0 where they overlap).
    fn gap(&self, i: usize, j: usize, b: usize) -> f64 {
        let (p, q) = (&self.0[i][b], &self.0[j][b]);
        let dx = (p.min.x - q.max.x).max(q.min.x - p.max.x).max(0.0);
        let dy = (p.min.y - q.max.y).max(q.min.y - p.max.y).max(0.0);
        dx.hypot(dy)
    }

    fn count(&self) -> usize {
        self.0.first().map_or(0, Vec::len)
    }
}

fn bounding(points: &[Vec2]) -> Rect {
    let first = points.first().copied().unwrap_or_else(Vec2::zeros);
    points.iter().fold(Rect::new(first, first), |r, p| {
        Rect::new(r.min.inf(p), r.max.sup(p))
    })
}

/// What the split of one pair works from.
struct Split<'a> {
    problem: &'a FormationProblem,
    boxes: &'a [Vec<Option<Rect>>],
    positions: &'a [Vec<Vec2>],
    blocks: Blocks,
    threshold: f64,
    /// Round 1's split and what it starts from ([`split_planes`]): sides as
    /// [`RoundOne`] says, and pairs farther than `threshold` but within `reach` get a wide
    /// split.
    first_round: Option<RoundOne>,
    reach: f64,
    /// The distance each pair is split for: R_safe's target and both sides' margins.
    r: f64,
}

/// One pair's half-planes (UAV i's, UAV j's, in interval order) and its directions.
struct PairSplit {
    mine: Vec<HalfPlane>,
    theirs: Vec<HalfPlane>,
    normals: Vec<(usize, Vec2)>,
}

impl Split<'_> {
    /// Where UAV i may be at sample s: its box, or its fixed start / goal.
    fn region(&self, i: usize, s: usize) -> Rect {
        let d = &self.problem.drones[i];
        match s {
            0 => Rect::new(d.start, d.start),
            s if s == self.problem.center.len() - 1 => Rect::new(d.goal, d.goal),
            s => self.boxes[i][s].unwrap_or(Rect::new(self.positions[i][s], self.positions[i][s])),
        }
    }

    /// The dividing value range along n at sample s for which both sides have room.
    fn room(&self, i: usize, j: usize, s: usize, n: Vec2) -> (f64, f64) {
        // max over a box of n·q.
        let support = |b: &Rect, n: Vec2| -> f64 {
            (if n.x >= 0.0 { b.max.x } else { b.min.x }) * n.x
                + (if n.y >= 0.0 { b.max.y } else { b.min.y }) * n.y
        };
        let (bi, bj) = (self.region(i, s), self.region(j, s));
        (
            -support(&bj, -n) + 0.5 * self.r,
            support(&bi, n) - 0.5 * self.r,
        )
    }

    fn fits(&self, i: usize, j: usize, k: usize, n: Vec2) -> bool {
        [k, k + 1].into_iter().all(|s| {
            let (lo, hi) = self.room(i, j, s, n);
            lo <= hi
        })
    }

    /// The direction for interval k of a close pair: see [`split_planes`].
    fn direction(
        &self,
        i: usize,
        j: usize,
        k: usize,
        closest: Vec2,
        preferred: Option<Vec2>,
    ) -> Vec2 {
        let dist = closest.norm();
        if let Some(start) = self.first_round {
            // The side they pass on only where the boxes have room for it as it is: a
            // direction turned to fit (a single file) is the formation's to choose, or the
            // pair's order could flip from one interval to the next.
            let passing = closest / dist;
            if start == RoundOne::Free
                && dist >= FIRST_ROUND_KEEPS_SIDE * self.r
                && self.fits(i, j, k, passing)
            {
                return passing;
            }
            return self.fitting(i, j, k, fallback_normal(self.problem, i, j, k));
        }
        if dist >= self.r {
            return closest / dist;
        }
        let preferred = preferred
            .or_else(|| (dist > 1e-3).then(|| closest / dist))
            .unwrap_or_else(|| fallback_normal(self.problem, i, j, k));
        self.fitting(i, j, k, preferred)
    }

    /// `preferred` if both sample boxes have room for the pair R_safe apart along it, else
    /// the direction nearest it, of 64, that has.
    fn fitting(&self, i: usize, j: usize, k: usize, preferred: Vec2) -> Vec2 {
        if self.fits(i, j, k, preferred) {
            return preferred;
        }
        (0..64)
            .map(|a| {
                let (s, c) = (a as f64 * std::f64::consts::TAU / 64.0).sin_cos();
                Vec2::new(c, s)
            })
            .filter(|&v| self.fits(i, j, k, v))
            .max_by(|a, b| a.dot(&preferred).total_cmp(&b.dot(&preferred)))
            .unwrap_or(preferred)
    }

    fn pair(&self, i: usize, j: usize, previous: &[(usize, Vec2)]) -> PairSplit {
        let mut out = PairSplit {
            mine: Vec::new(),
            theirs: Vec::new(),
            normals: Vec::new(),
        };
        let (pi, pj) = (&self.positions[i], &self.positions[j]);
        let intervals = pi.len().saturating_sub(1);
        let half = 0.5 * self.problem.separation_target();
        let mut run: Option<Vec2> = None;
        // The first of `previous` not before the interval looked at.
        let mut cursor = 0;
        for b in 0..self.blocks.count() {
            let (from, to) = (b * BLOCK, ((b + 1) * BLOCK).min(intervals));
            let split_before = previous.get(cursor).is_some_and(|&(k, _)| k < to);
            if !split_before && self.blocks.gap(i, j, b) >= self.reach {
                run = None;
                continue;
            }
            for k in from..to {
                while previous.get(cursor).is_some_and(|&(pk, _)| pk < k) {
                    cursor += 1;
                }
                let before = previous
                    .get(cursor)
                    .filter(|&&(pk, _)| pk == k)
                    .map(|p| p.1);
                let closest = segment_closest_to_origin(pi[k] - pj[k], pi[k + 1] - pj[k + 1]);
                // Once split, a pair stays split: a plane that came and went with the
                // threshold would let the pair trade places round after round.
                if closest.norm() >= self.threshold && before.is_none() {
                    run = None;
                    if k % WIDE_STRIDE == 0 && closest.norm() < self.reach {
                        self.wide(i, j, k, &mut out);
                    }
                    continue;
                }
                let n = self.direction(i, j, k, closest, run.or(before));
                run = Some(n);
                out.normals.push((k, n));
                for s in [k, k + 1] {
                    let mid = 0.5 * n.dot(&(pi[s] + pj[s]));
                    let (lo, hi) = self.room(i, j, s, n);
                    let c = if lo <= hi { mid.clamp(lo, hi) } else { mid };
                    out.divide(i, j, Line { s, n, c }, half, false);
                }
            }
        }
        out
    }
}

/// Round 1 keeps the side a close pair passes on in the trajectories it starts from where
/// they stay at least this fraction of the split distance apart over the interval (and the
/// boxes have room for that side); closer, the formation's side. Where each UAV flying
/// alone (the free round) passes its neighbour with room, that side is where the two want
/// to be; where they would collide, their side says little and the formation's decides.
/// Over the scheme comparison's 800 random maps and three more seeds' 800 (2591 that both
/// schemes plan) this left none more than 2 % above the priority order, where the
/// formation's side everywhere left 9 (up to +23.1 %; through three trees the priority
/// order swings a UAV round the outside of its neighbour at a turn, against the
/// formation's side). Of the fractions tried, 0.3 left two maps unplanned, 0.4 and 0.45 one
/// or two past 2 %, 0.5 one (+4.75 %).
const FIRST_ROUND_KEEPS_SIDE: f64 = 0.35;

/// A wide split holds a far pair apart at every this many samples: enough that a UAV cannot
/// pass through its neighbour between two of them without the smoothness term noticing.
/// (Measured before round 1 took the formation's sides: every 8th and the scheme
/// comparison's hardest square map settled 1.7 % above the priority order, every 16th
/// 7.7 %; every 4th 2.5 % below it.)
const WIDE_STRIDE: usize = 4;

/// Round 1 also splits the far pairs whose searched paths come within the candidate
/// distance plus this many formation spacings ([`neighbour_spacing`]): the formation's
/// neighbours. (1.5 spacings, a square grid's diagonals too, did as well on that map and on
/// swarm16 but cost swarm50 2.8 % of objective; measured with the searched paths' sides.)
const FIRST_ROUND_REACH: f64 = 1.0;

/// The largest distance from a UAV of the formation to its nearest other, m.
fn neighbour_spacing(shape: &[Vec2]) -> f64 {
    shape
        .iter()
        .enumerate()
        .map(|(i, a)| {
            shape
                .iter()
                .enumerate()
                .filter(|&(j, _)| j != i)
                .map(|(_, b)| (a - b).norm())
                .fold(f64::INFINITY, f64::min)
        })
        .filter(|d| d.is_finite())
        .fold(0.0, f64::max)
}

impl Split<'_> {
    /// A far pair's wide split at sample k: the line through the midpoint of the two
    /// previous positions, square to the formation's side.
    fn wide(&self, i: usize, j: usize, k: usize, out: &mut PairSplit) {
        let (p, q) = (self.positions[i][k], self.positions[j][k]);
        let n = fallback_normal(self.problem, i, j, k);
        let half = 0.5 * self.problem.separation_target();
        let c = 0.5 * n.dot(&(p + q));
        out.divide(i, j, Line { s: k, n, c }, half, true);
    }
}

/// A pair's dividing line n·q = c at sample s.
struct Line {
    s: usize,
    n: Vec2,
    c: f64,
}

impl PairSplit {
    /// UAV i keeps `half` from `line` on the side n points to, UAV j on the other.
    fn divide(&mut self, i: usize, j: usize, line: Line, half: f64, far: bool) {
        let Line { s, n, c } = line;
        let on_line = n * c;
        let plane = |j, n| HalfPlane {
            j,
            k: s,
            n,
            other: on_line,
            distance: half,
            far,
        };
        self.mine.push(plane(j, n));
        self.theirs.push(plane(i, -n));
    }
}

/// The simultaneous scheme's split of the separation: for every pair (i, j) and interval
/// [k, k+1] whose previous relative segment comes within `threshold` of the origin, a
/// direction n and, at each end s, a dividing line n·q = c_s; UAV i keeps
/// n·q_i^s ≥ c_s + R_safe/2 and UAV j keeps n·q_j^s ≤ c_s − R_safe/2. Whatever each does
/// inside its own half-plane, n·(q_i − q_j) ≥ R_safe at both ends, and so along the whole
/// interval: the pair is safe by construction although neither waits for the other.
///
/// Where the previous pair keeps its distance, n points to the closest point of their
/// relative segment and c_s is the midpoint of their previous positions, so both previous
/// trajectories satisfy the new half-planes (no round loses feasibility). Where it does not,
/// n keeps the side of the interval before (a pair never jumps across itself), else the
/// side of the previous round, else the formation's; if the two sample boxes cannot be
/// R_safe apart along that n (a single-file corridor), the nearest direction that can be
/// is taken. c_s is then the midpoint clamped to what both boxes allow.
///
/// Round 1 (`first_round`) starts from trajectories that ignore each other (the free
/// round's, or the searched paths, which may hold a pair on the side the search squeezed or
/// swapped it to), and a pair's side sticks from round to round. So round 1 splits a close
/// pair along the side it passes on where it starts from the free round
/// ([`RoundOne::Free`]), the two stay [`FIRST_ROUND_KEEPS_SIDE`] of the split distance apart
/// and the sample boxes have room for that side, and otherwise along the formation's side
/// (the shape's relative vector, turned with the center; the nearest direction with room
/// where the boxes have none), and also the pairs farther apart than `threshold` whose
/// previous positions come within one formation spacing more ([`FIRST_ROUND_REACH`]): at
/// every [`WIDE_STRIDE`]th sample each keeps R_safe/2 on its side of the line through the
/// midpoint of their previous positions ([`HalfPlane::far`]). Without these the QPs, which
/// all start from trajectories that ignore each other, plan formation neighbours through
/// each other wherever the formation compresses, and the next round splits them from where
/// they collided. These far splits are not kept for later rounds.
///
/// `previous` holds the directions of the last round and is updated; every interval in it
/// is split again. The pairs are split on `threads` threads. Returns each UAV's half-planes.
pub(super) fn split_planes(
    problem: &FormationProblem,
    boxes: &[Vec<Option<Rect>>],
    positions: &[Vec<Vec2>],
    threshold: f64,
    first_round: Option<RoundOne>,
    previous: &mut Normals,
    threads: usize,
) -> Vec<Vec<HalfPlane>> {
    let n_uav = positions.len();
    let split = Split {
        problem,
        boxes,
        positions,
        blocks: Blocks::of(positions),
        threshold,
        first_round,
        reach: if first_round.is_some() {
            threshold + FIRST_ROUND_REACH * neighbour_spacing(&problem.shape)
        } else {
            threshold
        },
        r: problem.separation_target() + 2.0 * MARGIN_DISTANCE,
    };
    let before: &Normals = previous;
    let pairs: Vec<Vec<PairSplit>> = parallel::map(n_uav, threads, |i| {
        (i + 1..n_uav)
            .map(|j| split.pair(i, j, before.get(&(i, j)).map_or(&[], Vec::as_slice)))
            .collect()
    });
    // Each UAV's planes in the order of a sweep over i < j: those it keeps against the
    // UAVs before it, then those against the UAVs after it.
    let mut planes: Vec<Vec<HalfPlane>> = vec![Vec::new(); n_uav];
    let mut normals = Normals::new();
    for (i, row) in pairs.into_iter().enumerate() {
        for (j, pair) in (i + 1..n_uav).zip(row) {
            planes[i].extend(pair.mine);
            planes[j].extend(pair.theirs);
            if !pair.normals.is_empty() {
                normals.insert((i, j), pair.normals);
            }
        }
    }
    *previous = normals;
    planes
}

/// The closest pair over every interval: (i, j, interval k, continuous distance); the
/// first such in (i, j, k) order.
pub(super) fn worst_pair(positions: &[Vec<Vec2>]) -> Option<(usize, usize, usize, f64)> {
    worst_pair_where(positions, |_, _| true)
}

/// [`worst_pair`] over the pairs (i, j), i < j, that `pick` accepts.
pub(super) fn worst_pair_where(
    positions: &[Vec<Vec2>],
    pick: impl Fn(usize, usize) -> bool,
) -> Option<(usize, usize, usize, f64)> {
    let blocks = Blocks::of(positions);
    let mut worst: Option<(usize, usize, usize, f64)> = None;
    for i in 0..positions.len() {
        for j in (i + 1..positions.len()).filter(|&j| pick(i, j)) {
            let intervals = positions[i].len().saturating_sub(1);
            for b in 0..blocks.count() {
                // No interval of a block farther apart can be closer than the worst so far.
                if worst.is_some_and(|w| blocks.gap(i, j, b) >= w.3) {
                    continue;
                }
                for k in b * BLOCK..((b + 1) * BLOCK).min(intervals) {
                    let d = segment_closest_to_origin(
                        positions[i][k] - positions[j][k],
                        positions[i][k + 1] - positions[j][k + 1],
                    )
                    .norm();
                    if worst.is_none_or(|w| d < w.3) {
                        worst = Some((i, j, k, d));
                    }
                }
            }
        }
    }
    worst
}
