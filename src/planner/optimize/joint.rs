//! The simultaneous scheme's joint stage: once the rounds settle, the UAVs whose split
//! half-planes press against each other are solved together, a few at a time, each pressed
//! pair's two half-planes summed into the one row n·(q_i − q_j) ≥ R_safe.
//!
//! Why: where both UAVs of a pair keep exactly R_safe/2 from their dividing line, every place
//! of the line is a fixed point of the rounds (each keeps its half, and the midpoint of the
//! two is the line again), so the rounds leave the line about where they first pressed it,
//! though one of the pair would gain much by pushing it. Solved together, the pair puts the
//! line where their summed objective is least (on a six-UAV map of the scheme comparison,
//! 5.8 % above the priority-ordered plan before, 0.8 % below it after). A cluster keeps its
//! half-planes against every UAV outside it, so the clusters solve in parallel and stay
//! separated by construction, as a round's QPs do.

use std::collections::HashMap;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus};

use super::MARGIN_DISTANCE;
use super::qp::{Qp, RowKind, csc, solver_settings};
use super::separation::HalfPlane;
use super::watch::{WATCH_SOLVES, watched_rows, widen};
use crate::planner::geometry::Vec2;
use crate::planner::parallel;

/// A half-plane presses when its UAV is within this of it, m: an interior-point solution
/// sits a few micrometres off an active row.
const PRESSED: f64 = 1e-4;

/// The joint solve moves the samples within this many of a pressed half-plane between two
/// members and holds the rest where the rounds left them. On the scheme comparison's 470
/// maps 25 did what moving every sample did (3 maps more than 2 % above the ordered plan;
/// 10: 4), and it halved swarm50's stage (clusters of 4–6 UAVs over 632 samples).
const WINDOW: usize = 25;

/// A cluster's solution is kept only when it bought no separation: its slacks sum below
/// this, m (the rounds' solutions carry ~1e-6).
const SLACK_LEFT: f64 = 1e-4;

/// What the joint stage solves from: each UAV's QP of the settled round and its half-planes.
pub(super) struct Settled<'a> {
    /// UAV i's whole QP of the round (with all its rows).
    pub qp: &'a (dyn Fn(usize) -> Qp + Sync),
    pub planes: &'a [Vec<HalfPlane>],
    /// Each UAV's state columns and positions from the round.
    pub states: &'a [Vec<f64>],
    pub positions: &'a [Vec<Vec2>],
    pub a_max: f64,
}

/// The clusters to solve together: pairs with pressed half-planes, merged greedily (the pair
/// with most pressed half-planes first) while a cluster has at most `cap` UAVs.
pub(super) fn clusters(settled: &Settled, cap: usize) -> Vec<Vec<usize>> {
    let n = settled.planes.len();
    // The (UAV, other, sample) of every pressed half-plane.
    let mut on_edge = std::collections::HashSet::new();
    for (i, planes) in settled.planes.iter().enumerate() {
        let q = &settled.positions[i];
        for h in planes.iter().filter(|h| presses(h, q)) {
            on_edge.insert((i, h.j, h.k));
        }
    }
    let mut pressed: HashMap<(usize, usize), usize> = HashMap::new();
    for &(i, j, _) in &on_edge {
        *pressed.entry((i.min(j), i.max(j))).or_default() += 1;
    }
    let mut pairs: Vec<((usize, usize), usize)> = pressed.into_iter().collect();
    pairs.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
    let mut cluster_of: Vec<usize> = (0..n).collect();
    let mut members: Vec<Vec<usize>> = (0..n).map(|i| vec![i]).collect();
    for ((i, j), _) in pairs {
        let (a, b) = (cluster_of[i], cluster_of[j]);
        if a == b || members[a].len() + members[b].len() > cap {
            continue;
        }
        let moved = std::mem::take(&mut members[b]);
        for &m in &moved {
            cluster_of[m] = a;
        }
        members[a].extend(moved);
    }
    members
        .into_iter()
        .filter(|m| m.len() > 1)
        .map(|mut m| {
            m.sort_unstable();
            m
        })
        .collect()
}

/// Whether UAV i at positions `q` is on half-plane `h`'s edge.
fn presses(h: &HalfPlane, q: &[Vec2]) -> bool {
    q.get(h.k)
        .is_some_and(|p| h.n.dot(&(p - h.other)) - (h.distance + MARGIN_DISTANCE) < PRESSED)
}

/// One cluster's solution: each member's new state columns, and how much the cluster's
/// summed objective fell.
pub(super) struct Joined {
    pub states: Vec<(usize, Vec<f64>)>,
    pub gain: f64,
}

/// Solves every cluster on `threads` threads; returns the clusters whose summed objective
/// fell, most fallen first. A cluster the solver does not solve is left out: the round's
/// plan is whole without it.
pub(super) fn solve(settled: &Settled, clusters: &[Vec<usize>], threads: usize) -> Vec<Joined> {
    let mut solved: Vec<Joined> = parallel::map(clusters.len(), threads, |c| {
        solve_cluster(settled, &clusters[c])
    })
    .into_iter()
    .flatten()
    .collect();
    solved.sort_by(|a, b| b.gain.total_cmp(&a.gain));
    solved
}

/// One cluster's joint QP, first without the bound rows that have room at the members'
/// states, widened as a round's solve is until the solution satisfies every row.
fn solve_cluster(settled: &Settled, members: &[usize]) -> Option<Joined> {
    let qps: Vec<Qp> = members.iter().map(|&i| (settled.qp)(i)).collect();
    let state = |a: usize| &settled.states[members[a]];
    let before: f64 = (0..members.len()).map(|a| qps[a].objective(state(a))).sum();
    let mut keeps: Vec<Vec<bool>> = (0..members.len())
        .map(|a| watched_rows(&qps[a], state(a), settled.a_max))
        .collect();
    let (start, free) = window(settled, members, &qps);
    for solves in 1.. {
        if solves > WATCH_SOLVES {
            keeps.iter_mut().for_each(|k| k.fill(true));
        }
        let joint = Joint::stack(&qps, settled.planes, members, &keeps);
        let x = joint.solve(&start, &free)?;
        let mut wider = false;
        let mut after = 0.0;
        let mut slack = 0.0;
        let mut out = Vec::with_capacity(members.len());
        for (a, (qp, keep)) in qps.iter().zip(keeps.iter_mut()).enumerate() {
            let x = &x[joint.columns[a]..joint.columns[a] + qp.a.n];
            wider |= widen(qp, x, settled.a_max, keep);
            after += qp.objective(x);
            let n_state = qp.layout.columns();
            slack += x[n_state..].iter().sum::<f64>();
            out.push((members[a], x[..n_state].to_vec()));
        }
        if !wider {
            let better = after < before && slack < SLACK_LEFT;
            return better.then_some(Joined {
                states: out,
                gain: before - after,
            });
        }
    }
    None
}

/// The members' states side by side (slacks at 0), and which columns the joint solve may
/// move: every slack, and each member's samples within [`WINDOW`] of a pressed half-plane
/// between it and another member (whichever of the two presses).
fn window(settled: &Settled, members: &[usize], qps: &[Qp]) -> (Vec<f64>, Vec<bool>) {
    // The samples of every pressed half-plane between two members, per member of the pair.
    let mut pressed: Vec<Vec<usize>> = vec![Vec::new(); members.len()];
    for (a, &i) in members.iter().enumerate() {
        let q = &settled.positions[i];
        for h in settled.planes[i].iter().filter(|h| presses(h, q)) {
            if let Some(b) = members.iter().position(|&m| m == h.j) {
                pressed[a].push(h.k);
                pressed[b].push(h.k);
            }
        }
    }
    let mut start = Vec::new();
    let mut free = Vec::new();
    for ((&i, qp), pressed) in members.iter().zip(qps).zip(&pressed) {
        let n_state = qp.layout.columns();
        let mut x = settled.states[i].clone();
        x.resize(qp.a.n, 0.0);
        start.extend(x);
        let samples = qp.layout.samples();
        let mut near = vec![false; samples];
        for &k in pressed {
            let to = (k + WINDOW + 1).min(samples);
            near[k.saturating_sub(WINDOW).min(to)..to].fill(true);
        }
        // Column 2(k − 2) + d is sample k's.
        free.extend((0..n_state).map(|col| near[col / 2 + 2]));
        free.extend(std::iter::repeat_n(true, qp.a.n - n_state));
    }
    (start, free)
}

/// A cluster's QP: its members' QPs side by side (columns and rows), each pair of matching
/// split half-planes between two members summed into one row, the rows a member's `keep`
/// leaves out left out.
struct Joint {
    p: CscMatrix<f64>,
    c: Vec<f64>,
    a: CscMatrix<f64>,
    b: Vec<f64>,
    /// Each member's first column.
    columns: Vec<usize>,
}

impl Joint {
    fn stack(
        qps: &[Qp],
        planes: &[Vec<HalfPlane>],
        members: &[usize],
        keeps: &[Vec<bool>],
    ) -> Self {
        let mut columns = Vec::with_capacity(qps.len());
        let mut n_cols = 0;
        for qp in qps {
            columns.push(n_cols);
            n_cols += qp.a.n;
        }
        let rows = merged_rows(qps, planes, members, keeps);
        let n_rows = rows
            .iter()
            .flatten()
            .flatten()
            .map(|&r| r + 1)
            .max()
            .unwrap_or(0);
        let (mut at, mut pt, mut b, mut c) =
            (Vec::new(), Vec::new(), vec![0.0; n_rows], Vec::new());
        for (a, qp) in qps.iter().enumerate() {
            let shift = columns[a];
            for (col, row, v) in entries(&qp.a) {
                if let Some(r) = rows[a][row] {
                    at.push((r, col + shift, v));
                }
            }
            for (col, row, v) in entries(&qp.p) {
                pt.push((row + shift, col + shift, v));
            }
            for (row, &v) in qp.b.iter().enumerate() {
                if let Some(r) = rows[a][row] {
                    b[r] += v;
                }
            }
            c.extend_from_slice(&qp.c);
        }
        Self {
            p: csc(n_cols, n_cols, pt),
            c,
            a: csc(n_rows, n_cols, at),
            b,
            columns,
        }
    }

    /// The solution with the columns not `free` held at `start`, or None if the solver
    /// does not find one.
    fn solve(&self, start: &[f64], free: &[bool]) -> Option<Vec<f64>> {
        let mut index = vec![usize::MAX; free.len()];
        let mut n = 0;
        for (col, _) in free.iter().enumerate().filter(|(_, f)| **f) {
            index[col] = n;
            n += 1;
        }
        let mut c: Vec<f64> = (0..free.len())
            .filter(|&col| free[col])
            .map(|col| self.c[col])
            .collect();
        let mut pt = Vec::new();
        for (col, row, v) in entries(&self.p) {
            match (free[row], free[col]) {
                (true, true) => pt.push((index[row], index[col], v)),
                (true, false) => c[index[row]] += v * start[col],
                (false, true) => c[index[col]] += v * start[row],
                (false, false) => {}
            }
        }
        // A row over held columns alone is left out: it holds at the round's solution, up to
        // the solver's tolerance, which a row 0 ≤ b − Ax could make infeasible.
        let mut moves = vec![false; self.b.len()];
        for (col, row, _) in entries(&self.a) {
            moves[row] |= free[col];
        }
        let mut row_index = vec![usize::MAX; self.b.len()];
        let mut b = Vec::new();
        for (row, _) in moves.iter().enumerate().filter(|(_, m)| **m) {
            row_index[row] = b.len();
            b.push(self.b[row]);
        }
        let mut at = Vec::new();
        for (col, row, v) in entries(&self.a) {
            let r = row_index[row];
            if r == usize::MAX {
                continue;
            }
            if free[col] {
                at.push((r, index[col], v));
            } else {
                b[r] -= v * start[col];
            }
        }
        let p = csc(n, n, pt);
        let a = csc(b.len(), n, at);
        let cones = [NonnegativeConeT(b.len())];
        let mut s = DefaultSolver::new(&p, &c, &a, &b, &cones, solver_settings()).ok()?;
        s.solve();
        if !matches!(
            s.solution.status,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        ) {
            return None;
        }
        Some(
            (0..free.len())
                .map(|col| {
                    if free[col] {
                        s.solution.x[index[col]]
                    } else {
                        start[col]
                    }
                })
                .collect(),
        )
    }
}

/// The joint QP's row of each member's row (None: left out). A member's split half-plane
/// against an earlier member takes the row of that member's matching half-plane (the same
/// sample and line, the opposite normal): the two rows n·q_i ≥ c + R/2 and −n·q_j ≥ −c + R/2
/// sum to n·(q_i − q_j) ≥ R, with no line left between them.
fn merged_rows(
    qps: &[Qp],
    planes: &[Vec<HalfPlane>],
    members: &[usize],
    keeps: &[Vec<bool>],
) -> Vec<Vec<Option<usize>>> {
    let plane_rows: Vec<Vec<usize>> = qps.iter().map(split_rows).collect();
    let mut matched: Vec<Vec<bool>> = members
        .iter()
        .map(|&i| vec![false; planes[i].len()])
        .collect();
    let mut rows: Vec<Vec<Option<usize>>> = Vec::with_capacity(qps.len());
    let mut next = 0;
    for (a, qp) in qps.iter().enumerate() {
        let mut mine: Vec<Option<usize>> = vec![None; qp.b.len()];
        for (p, h) in planes[members[a]].iter().enumerate() {
            let Some(b) = members[..a].iter().position(|&m| m == h.j) else {
                continue;
            };
            let partner = planes[members[b]].iter().enumerate().position(|(q, g)| {
                !matched[b][q] && g.j == members[a] && g.k == h.k && opposite(g, h)
            });
            if let Some(q) = partner {
                matched[b][q] = true;
                mine[plane_rows[a][p]] = rows[b][plane_rows[b][q]];
            }
        }
        for (row, kept) in mine.iter_mut().zip(&keeps[a]) {
            if row.is_none() && *kept {
                *row = Some(next);
                next += 1;
            }
        }
        rows.push(mine);
    }
    rows
}

/// Two half-planes of one dividing line, one for each side.
fn opposite(g: &HalfPlane, h: &HalfPlane) -> bool {
    (g.n + h.n).norm() < 1e-12 && (g.other - h.other).norm() < 1e-9
}

/// The rows of a QP's half-planes, in the half-planes' order.
fn split_rows(qp: &Qp) -> Vec<usize> {
    let split = |k: &RowKind| {
        matches!(
            k,
            RowKind::Separation { .. } | RowKind::FarSeparation { .. }
        )
    };
    qp.kinds
        .iter()
        .enumerate()
        .filter(|(_, k)| split(k))
        .map(|(r, _)| r)
        .collect()
}

/// A CSC matrix's entries as (column, row, value).
fn entries(m: &CscMatrix<f64>) -> impl Iterator<Item = (usize, usize, f64)> + '_ {
    (0..m.n).flat_map(move |col| {
        (m.colptr[col]..m.colptr[col + 1]).map(move |idx| (col, m.rowval[idx], m.nzval[idx]))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// UAV i's half-plane against j at sample 0: n·(q − o) ≥ distance, o on the line x = c.
    fn plane(j: usize, side: f64, c: f64, distance: f64) -> HalfPlane {
        HalfPlane {
            j,
            k: 0,
            n: Vec2::new(side, 0.0),
            other: Vec2::new(c, 0.0),
            distance,
            far: false,
        }
    }

    /// Four UAVs 1 m apart on a line: 0–1 and 1–2 each on their dividing line (R/2 = 0.5 m),
    /// 2–3 with 0.1 m to spare.
    fn in_a_line() -> (Vec<Vec<HalfPlane>>, Vec<Vec<Vec2>>) {
        let planes = vec![
            vec![plane(1, -1.0, 0.5, 0.5)],
            vec![plane(0, 1.0, 0.5, 0.5), plane(2, -1.0, 1.5, 0.5)],
            vec![plane(1, 1.0, 1.5, 0.5), plane(3, -1.0, 2.5, 0.4)],
            vec![plane(2, 1.0, 2.5, 0.4)],
        ];
        let positions = (0..4).map(|i| vec![Vec2::new(i as f64, 0.0)]).collect();
        (planes, positions)
    }

    #[test]
    fn pressed_pairs_merge_into_clusters_up_to_the_cap() {
        let (planes, positions) = in_a_line();
        let qp = |_: usize| -> Qp { unreachable!("clusters builds no QP") };
        let settled = Settled {
            qp: &qp,
            planes: &planes,
            states: &[],
            positions: &positions,
            a_max: 1.0,
        };
        // 2–3 has room: it joins no cluster, whatever the cap.
        assert_eq!(clusters(&settled, 4), vec![vec![0, 1, 2]]);
        // A cap of two keeps the first pair (by pressed half-planes, then by index).
        assert_eq!(clusters(&settled, 2), vec![vec![0, 1]]);
        assert!(clusters(&settled, 1).is_empty());
    }
}
