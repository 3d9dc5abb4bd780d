//! One UAV's QP in clarabel's form: the variables' columns (the free positions, [`Layout`]),
//! the inequality rows (acceleration box, sample boxes, separation half-planes), the cost,
//! and the solver settings.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, NonnegativeConeT, SolverStatus, SupportedConeT};

use super::separation::HalfPlane;
use super::{FormationProblem, MARGIN_ACCEL, MARGIN_DISTANCE};
use crate::planner::geometry::{Rect, Vec2};

/// The most columns an [`Affine`] holds: the widest stencil, the smoothness term's
/// s^k, spans q^k … q^(k+3) on one axis (a separation row spans two, both axes of q^k).
const MAX_TERMS: usize = 4;

/// A linear function of the QP's columns plus a constant: how one coordinate of a sample's
/// position, velocity or acceleration depends on the free positions. Its terms live inline
/// (at most [`MAX_TERMS`]): building the rows and the cost makes tens of thousands of
/// these per UAV, and a heap allocation each was most of a QP's setup (swarm16: 15 ms of
/// a 16-UAV build on two threads).
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Affine {
    terms: [(usize, f64); MAX_TERMS],
    len: usize,
    pub(super) constant: f64,
}

impl Affine {
    fn constant(c: f64) -> Self {
        Self {
            constant: c,
            ..Self::default()
        }
    }

    fn column(col: usize) -> Self {
        let mut e = Self::default();
        e.add(col, 1.0);
        e
    }

    /// The (column, coefficient) terms.
    pub(super) fn terms(&self) -> &[(usize, f64)] {
        &self.terms[..self.len]
    }

    /// Adds v to column `col`'s coefficient.
    fn add(&mut self, col: usize, v: f64) {
        if let Some(t) = self.terms[..self.len].iter_mut().find(|(c, _)| *c == col) {
            t.1 += v;
            return;
        }
        // The stencils are fixed by the double integrator (see MAX_TERMS): a wider one is a
        // bug here, not something an input can cause.
        assert!(
            self.len < MAX_TERMS,
            "an affine term wider than {MAX_TERMS} columns"
        );
        self.terms[self.len] = (col, v);
        self.len += 1;
    }

    /// Σ wᵢ·eᵢ, with the terms of one column merged.
    fn sum(parts: &[(f64, &Affine)]) -> Self {
        let mut out = Affine::default();
        for &(w, e) in parts {
            out.constant += w * e.constant;
            for &(col, v) in e.terms() {
                out.add(col, w * v);
            }
        }
        out
    }

    fn scaled(&self, w: f64) -> Self {
        Affine::sum(&[(w, self)])
    }

    /// The value at `x` (columns past its end read as 0).
    pub(super) fn at(&self, x: &[f64]) -> f64 {
        self.constant
            + self
                .terms()
                .iter()
                .map(|&(c, v)| v * x.get(c).copied().unwrap_or(0.0))
                .sum::<f64>()
    }
}

/// Which samples are free and how the rest of the state follows from them.
///
/// Only positions are variables: the double integrator (14) gives v^k = (q^(k+1) − q^k)/Δt
/// and a^k = (v^(k+1) − v^k)/Δt, so velocities and accelerations are differences of
/// positions and the dynamics need no equality rows. The ends (13b) fix q^0 = q^1 = start
/// (v^0 = 0), q^L = goal, v^L = 0 and a^L = 0, so the columns are q^2 … q^(L−1), two per
/// sample. A third of the variables and none of the equalities of the full-state form:
/// the KKT system clarabel factors every iteration is about half the size.
#[derive(Debug, Clone, Copy)]
pub(super) struct Layout {
    last: usize,
    dt: f64,
    start: Vec2,
    goal: Vec2,
}

impl Layout {
    pub(super) fn new(problem: &FormationProblem, i: usize) -> Self {
        let drone = &problem.drones[i];
        Self {
            last: problem.center.len().saturating_sub(1),
            dt: problem.dt,
            start: drone.start,
            goal: drone.goal,
        }
    }

    /// The number of samples, q^0 … q^L.
    pub(super) fn samples(&self) -> usize {
        self.last + 1
    }

    /// The number of state columns (the slacks come after them).
    pub(super) fn columns(&self) -> usize {
        2 * self.last.saturating_sub(2)
    }

    /// q^k along axis d.
    pub(super) fn q(&self, k: usize, d: usize) -> Affine {
        if k <= 1 {
            Affine::constant(self.start[d])
        } else if k >= self.last {
            Affine::constant(self.goal[d])
        } else {
            Affine::column(2 * (k - 2) + d)
        }
    }

    /// v^k along axis d.
    pub(super) fn v(&self, k: usize, d: usize) -> Affine {
        if k >= self.last {
            return Affine::constant(0.0);
        }
        let r = 1.0 / self.dt;
        Affine::sum(&[(r, &self.q(k + 1, d)), (-r, &self.q(k, d))])
    }

    /// a^k along axis d.
    pub(super) fn a(&self, k: usize, d: usize) -> Affine {
        if k >= self.last {
            return Affine::constant(0.0);
        }
        let r = 1.0 / self.dt;
        Affine::sum(&[(r, &self.v(k + 1, d)), (-r, &self.v(k, d))])
    }

    /// The state columns of a trajectory through `positions` (one per sample).
    pub(super) fn columns_at(&self, positions: &[Vec2]) -> Vec<f64> {
        (2..self.last)
            .flat_map(|k| {
                let p = positions.get(k).copied().unwrap_or(self.start);
                [p.x, p.y]
            })
            .collect()
    }

    /// The positions of a solution.
    pub(super) fn positions(&self, x: &[f64]) -> Vec<Vec2> {
        (0..=self.last)
            .map(|k| Vec2::new(self.q(k, 0).at(x), self.q(k, 1).at(x)))
            .collect()
    }

    /// Sample k of a solution: (position, velocity, acceleration).
    pub(super) fn state(&self, x: &[f64], k: usize) -> [[f64; 2]; 3] {
        let of = |f: fn(&Self, usize, usize) -> Affine| [f(self, k, 0).at(x), f(self, k, 1).at(x)];
        [of(Self::q), of(Self::v), of(Self::a)]
    }
}

/// What an inequality row of the QP stands for, for diagnostics.
#[derive(Debug, Clone, Copy)]
pub(super) enum RowKind {
    Accel {
        k: usize,
        d: usize,
    },
    Corridor {
        k: usize,
    },
    Separation {
        j: usize,
        k: usize,
    },
    /// A far pair's separation row ([`HalfPlane::far`]).
    FarSeparation {
        j: usize,
        k: usize,
    },
    Slack,
}

/// The UAV's QP in clarabel's form: min ½xᵀPx + cᵀx s.t. Ax + s = b, s ∈ cones.
pub(super) struct Qp {
    pub(super) p: CscMatrix<f64>,
    pub(super) c: Vec<f64>,
    pub(super) a: CscMatrix<f64>,
    pub(super) b: Vec<f64>,
    pub(super) cones: Vec<SupportedConeT<f64>>,
    /// Kind of each row (all rows are inequalities).
    pub(super) kinds: Vec<RowKind>,
    /// The objective's constant (what the fixed samples contribute), left out of P and c:
    /// the objective is ½xᵀPx + cᵀx + constant.
    pub(super) constant: f64,
    /// The state columns' layout.
    pub(super) layout: Layout,
}

impl Qp {
    /// Each row's slack b − Ax at `x` (columns past its end, such as the separation
    /// slacks of a state-only vector, read as 0): negative where x violates the row.
    pub(super) fn slacks(&self, x: &[f64]) -> Vec<f64> {
        let mut s = self.b.clone();
        for (col, &xc) in x.iter().enumerate().take(self.a.n) {
            for idx in self.a.colptr[col]..self.a.colptr[col + 1] {
                s[self.a.rowval[idx]] -= self.a.nzval[idx] * xc;
            }
        }
        s
    }

    /// The objective ½xᵀPx + cᵀx + constant at `x` (columns past its end read as 0).
    pub(super) fn objective(&self, x: &[f64]) -> f64 {
        let at = |c: usize| x.get(c).copied().unwrap_or(0.0);
        let mut value = self.constant;
        for col in 0..self.p.n {
            value += self.c[col] * at(col);
            for idx in self.p.colptr[col]..self.p.colptr[col + 1] {
                // Upper triangle: an off-diagonal entry stands for two.
                let row = self.p.rowval[idx];
                let w = if row == col { 0.5 } else { 1.0 };
                value += w * self.p.nzval[idx] * at(row) * at(col);
            }
        }
        value
    }

    /// The same QP with only the rows `keep` marks, and without the slack columns that
    /// only rows left out use (with their rows σ ≥ 0): a separation row left out costs
    /// nothing, where its slack would otherwise still widen every factorization.
    pub(super) fn with_rows(&self, keep: &[bool]) -> Reduced {
        let n_state = self.layout.columns();
        // A slack column stays when a kept row other than its σ ≥ 0 uses it.
        let mut columns: Vec<usize> = (0..n_state).collect();
        let mut rows = keep.to_vec();
        for col in n_state..self.a.n {
            let entries = self.a.colptr[col]..self.a.colptr[col + 1];
            let used = entries.clone().any(|idx| {
                let r = self.a.rowval[idx];
                keep[r] && !matches!(self.kinds[r], RowKind::Slack)
            });
            if used {
                columns.push(col);
            } else {
                for idx in entries {
                    rows[self.a.rowval[idx]] = false;
                }
            }
        }
        let mut column_index = vec![usize::MAX; self.a.n];
        for (new, &old) in columns.iter().enumerate() {
            column_index[old] = new;
        }
        let mut index = vec![usize::MAX; self.b.len()];
        let mut b = Vec::new();
        let mut kinds = Vec::new();
        for (r, _) in rows.iter().enumerate().filter(|(_, k)| **k) {
            index[r] = b.len();
            b.push(self.b[r]);
            kinds.push(self.kinds[r]);
        }
        let n_rows = b.len();
        let qp = Qp {
            p: submatrix(&self.p, &columns, &column_index, columns.len()),
            c: columns.iter().map(|&c| self.c[c]).collect(),
            a: submatrix(&self.a, &columns, &index, n_rows),
            b,
            cones: vec![NonnegativeConeT(n_rows)],
            kinds,
            constant: self.constant,
            layout: self.layout,
        };
        Reduced {
            qp,
            columns,
            full: self.a.n,
        }
    }
}

/// A QP with rows and slack columns left out ([`Qp::with_rows`]).
pub(super) struct Reduced {
    pub(super) qp: Qp,
    /// The whole QP's column of each of this one's.
    columns: Vec<usize>,
    /// The whole QP's number of columns.
    full: usize,
}

impl Reduced {
    /// A solution of this QP as one of the whole QP's columns (the slacks left out at 0).
    pub(super) fn whole(&self, x: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; self.full];
        for (&c, &v) in self.columns.iter().zip(x) {
            out[c] = v;
        }
        out
    }
}

/// The `columns` of `m` (in that order), its rows renumbered by `rows` (usize::MAX: left
/// out) into `n_rows`.
fn submatrix(
    m: &CscMatrix<f64>,
    columns: &[usize],
    rows: &[usize],
    n_rows: usize,
) -> CscMatrix<f64> {
    let mut colptr = Vec::with_capacity(columns.len() + 1);
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    colptr.push(0);
    for &col in columns {
        for idx in m.colptr[col]..m.colptr[col + 1] {
            let r = rows[m.rowval[idx]];
            if r != usize::MAX {
                rowval.push(r);
                nzval.push(m.nzval[idx]);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(n_rows, columns.len(), colptr, rowval, nzval)
}

/// Sparse triplets → CSC, summing duplicates and keeping explicit zeros (so the
/// pattern depends only on the problem's structure, which lets clarabel update in place).
/// The triplets are bucketed by column in one pass and each column's few entries sorted by
/// row: a whole sort of the 20 000 triplets of a swarm50 UAV was most of building its QP.
pub(super) fn csc(nrows: usize, ncols: usize, t: Vec<(usize, usize, f64)>) -> CscMatrix<f64> {
    let mut start = vec![0usize; ncols + 1];
    for &(_, c, _) in &t {
        start[c + 1] += 1;
    }
    for c in 0..ncols {
        start[c + 1] += start[c];
    }
    let mut next = start.clone();
    let mut bucketed = vec![(0usize, 0.0f64); t.len()];
    for (r, c, v) in t {
        bucketed[next[c]] = (r, v);
        next[c] += 1;
    }
    let mut colptr = Vec::with_capacity(ncols + 1);
    let mut rowval = Vec::with_capacity(bucketed.len());
    let mut nzval: Vec<f64> = Vec::with_capacity(bucketed.len());
    colptr.push(0);
    for c in 0..ncols {
        let column = &mut bucketed[start[c]..start[c + 1]];
        // Stable, so duplicates sum in the order they were pushed.
        column.sort_by_key(|&(r, _)| r);
        let first = rowval.len();
        for &(r, v) in column.iter() {
            match nzval.last_mut() {
                Some(x) if rowval.len() > first && rowval.last() == Some(&r) => *x += v,
                _ => {
                    rowval.push(r);
                    nzval.push(v);
                }
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(nrows, ncols, colptr, rowval, nzval)
}

/// Inequality rows under construction: triplets, right-hand sides and what each row is.
struct Inequalities {
    at: Vec<(usize, usize, f64)>,
    b: Vec<f64>,
    kinds: Vec<RowKind>,
    /// The next row's index.
    row: usize,
    /// The next slack column's index.
    slack_col: usize,
    /// The first slack column.
    slack_from: usize,
}

impl Inequalities {
    /// Rows from `row` on, slack columns from `slack_col` on, room for about `samples`.
    fn new(row: usize, slack_col: usize, samples: usize) -> Self {
        Self {
            at: Vec::with_capacity(12 * samples),
            b: Vec::with_capacity(8 * samples),
            kinds: Vec::with_capacity(8 * samples),
            row,
            slack_col,
            slack_from: slack_col,
        }
    }

    /// The rows pushed, with a row σ ≥ 0 for each slack column, as a matrix over the state
    /// and slack columns (its row indices as pushed: a block that continues another one
    /// has that one's rows empty), their right-hand sides and kinds.
    fn with_slack_rows(mut self) -> (CscMatrix<f64>, Vec<f64>, Vec<RowKind>) {
        for s in self.slack_from..self.slack_col {
            self.at.push((self.row, s, -1.0));
            self.b.push(0.0);
            self.kinds.push(RowKind::Slack);
            self.row += 1;
        }
        (csc(self.row, self.slack_col, self.at), self.b, self.kinds)
    }

    /// Adds the row e(x) ≤ rhs (with its own slack column if `slack`). A row on fixed
    /// samples alone is left out when it holds, and kept (empty) when it does not, so the
    /// solver reports the infeasibility and phase one names it.
    fn push(&mut self, e: &Affine, rhs: f64, kind: RowKind, slack: bool) {
        let rhs = rhs - e.constant;
        if e.terms().is_empty() && !slack && rhs >= 0.0 {
            return;
        }
        for &(c, v) in e.terms() {
            self.at.push((self.row, c, v));
        }
        if slack {
            self.at.push((self.row, self.slack_col, -1.0));
            self.slack_col += 1;
        }
        self.b.push(rhs);
        self.kinds.push(kind);
        self.row += 1;
    }
}

/// The per-UAV data that stays fixed across SCP iterations.
pub(super) struct UavData<'a> {
    pub problem: &'a FormationProblem,
    pub i: usize,
    /// The box of each sample: S^(k−1) ∩ S^k (both segments it ends lie in one corridor).
    pub boxes: &'a [Option<Rect>],
    /// Per-sample formation target c_k and gain g (cost q‖c_k − g q^k‖²).
    pub targets: Vec<Vec2>,
    pub gain: f64,
}

impl UavData<'_> {
    pub fn samples(&self) -> usize {
        self.problem.center.len()
    }

    /// Builds the QP for the given half-planes; with `phase_one`, every inequality gets a
    /// slack and only the slacks are minimized (used to explain infeasibility).
    pub fn build(&self, planes: &[HalfPlane], phase_one: bool) -> Qp {
        if !phase_one {
            return self.fixed().with_round(self, planes);
        }
        let layout = Layout::new(self.problem, self.i);
        let n_state = layout.columns();
        let mut ineq = Inequalities::new(0, n_state, self.samples() + planes.len());
        self.bound_rows(&layout, &mut ineq, true);
        plane_rows(&layout, planes, &mut ineq);
        let (a, b, kinds) = ineq.with_slack_rows();
        let ncols = a.n;
        let mut c = vec![0.0; ncols];
        c[n_state..].iter_mut().for_each(|x| *x = 1.0);
        Qp {
            p: csc(ncols, ncols, pattern_only(n_state, ncols)),
            c,
            a,
            b,
            cones: vec![NonnegativeConeT(kinds.len())],
            kinds,
            constant: 0.0,
            layout,
        }
    }

    /// What stays the same from round to round while the boxes do: P (the smoothness and
    /// the formation terms' quadratic part, the gain being fixed), the smoothness's linear
    /// part, and the acceleration and corridor rows. Building these dominated a round's
    /// setup (2.7 ms a QP on swarm16, against 1.3 ms for clarabel's setup).
    pub fn fixed(&self) -> FixedQp {
        let layout = Layout::new(self.problem, self.i);
        let n_state = layout.columns();
        let mut ineq = Inequalities::new(0, n_state, self.samples());
        self.bound_rows(&layout, &mut ineq, false);
        let rows = ineq.row;
        let a = csc(rows, n_state, ineq.at);
        let mut smooth = Cost::new(n_state);
        self.add_smoothness(&layout, &mut smooth);
        // The formation terms' P part does not depend on the targets.
        let mut quadratic = Cost::new(n_state);
        self.add_formation(
            &layout,
            &vec![Vec2::zeros(); self.samples()],
            &mut quadratic,
        );
        let mut pt = smooth.pt;
        pt.append(&mut quadratic.pt);
        pt.extend(pattern_only(n_state, n_state));
        FixedQp {
            p: csc(n_state, n_state, pt),
            a,
            b: ineq.b,
            kinds: ineq.kinds,
            c: smooth.c,
            constant: smooth.constant,
            layout,
        }
    }

    /// The acceleration box (13d) and the sample boxes (13e) as rows.
    fn bound_rows(&self, layout: &Layout, ineq: &mut Inequalities, phase_one: bool) {
        let p = self.problem;
        let last = self.samples() - 1;
        let a_lim = p.a_max - MARGIN_ACCEL;
        for k in 0..last {
            for d in 0..2 {
                let kind = RowKind::Accel { k, d };
                let a = layout.a(k, d);
                ineq.push(&a, a_lim, kind, phase_one);
                ineq.push(&a.scaled(-1.0), a_lim, kind, phase_one);
            }
        }
        for k in 1..last {
            let Some(bx) = self.boxes[k] else { continue };
            for d in 0..2 {
                let kind = RowKind::Corridor { k };
                let q = layout.q(k, d);
                ineq.push(&q, bx.max[d] - MARGIN_DISTANCE, kind, phase_one);
                let rhs = -(bx.min[d] + MARGIN_DISTANCE);
                ineq.push(&q.scaled(-1.0), rhs, kind, phase_one);
            }
        }
    }

    /// The smoothness term (10): s^k = β1 (v^(k+1) − v^k) + β2 (a^(k+1) − a^k), k = 1..L−1.
    fn add_smoothness(&self, layout: &Layout, cost: &mut Cost) {
        let w = &self.problem.weights;
        for k in 1..self.samples() - 1 {
            for d in 0..2 {
                let s = Affine::sum(&[
                    (w.beta1, &layout.v(k + 1, d)),
                    (-w.beta1, &layout.v(k, d)),
                    (w.beta2, &layout.a(k + 1, d)),
                    (-w.beta2, &layout.a(k, d)),
                ]);
                cost.add_square(w.p, &s);
            }
        }
    }

    /// The formation terms (11–12), k = 1..L: q‖c_k − g q^k‖² for targets c_k.
    fn add_formation(&self, layout: &Layout, targets: &[Vec2], cost: &mut Cost) {
        let w = &self.problem.weights;
        for (k, target) in targets.iter().enumerate().take(self.samples()).skip(1) {
            for d in 0..2 {
                let mut e = layout.q(k, d).scaled(self.gain);
                e.constant -= target[d];
                cost.add_square(w.q, &e);
            }
        }
    }
}

/// A UAV's QP without its separation rows and formation targets ([`UavData::fixed`]).
pub(super) struct FixedQp {
    /// P's upper triangle over the state columns.
    p: CscMatrix<f64>,
    /// The acceleration and corridor rows over the state columns.
    a: CscMatrix<f64>,
    b: Vec<f64>,
    kinds: Vec<RowKind>,
    /// The smoothness term's linear part and constant.
    c: Vec<f64>,
    constant: f64,
    layout: Layout,
}

impl FixedQp {
    /// The whole QP of a round: `data`'s formation targets and the half-planes `planes`,
    /// each separation row with its own slack column (elastic SCP).
    pub fn with_round(&self, data: &UavData, planes: &[HalfPlane]) -> Qp {
        let n_state = self.layout.columns();
        let mut ineq = Inequalities::new(self.a.m, n_state, planes.len());
        plane_rows(&self.layout, planes, &mut ineq);
        let n_slack = ineq.slack_col - n_state;
        let ncols = n_state + n_slack;
        let mut cost = Cost {
            pt: Vec::new(),
            c: self.c.clone(),
            constant: self.constant,
        };
        cost.c.resize(ncols, 0.0);
        data.add_formation(&self.layout, &data.targets, &mut cost);
        // Exact L1 penalty on separation slacks: far above any multiplier the formation and
        // smoothness terms can produce.
        let w = &data.problem.weights;
        let rho = 1e3 * (1.0 + w.q * data.gain * data.gain + w.p * (w.beta1 + w.beta2));
        cost.c[n_state..].iter_mut().for_each(|x| *x = rho);
        let (extra, b_extra, kinds_extra) = ineq.with_slack_rows();
        let a = stack(&self.a, &extra, ncols);
        let mut b = self.b.clone();
        b.extend(b_extra);
        let mut kinds = self.kinds.clone();
        kinds.extend(kinds_extra);
        Qp {
            p: widened(&self.p, ncols),
            c: cost.c,
            a,
            cones: vec![NonnegativeConeT(b.len())],
            b,
            kinds,
            constant: cost.constant,
            layout: self.layout,
        }
    }
}

/// Each separation half-plane n·(q_i^k − o) ≥ d as a row with its slack:
/// −n·q_i − σ ≤ −d − n·o.
fn plane_rows(layout: &Layout, planes: &[HalfPlane], ineq: &mut Inequalities) {
    for h in planes {
        let e = Affine::sum(&[(-h.n.x, &layout.q(h.k, 0)), (-h.n.y, &layout.q(h.k, 1))]);
        let rhs = -(h.distance + MARGIN_DISTANCE) - h.n.dot(&h.other);
        let kind = if h.far {
            RowKind::FarSeparation { j: h.j, k: h.k }
        } else {
            RowKind::Separation { j: h.j, k: h.k }
        };
        ineq.push(&e, rhs, kind, true);
    }
}

/// Explicit zeros on P's diagonal for the state columns, so its pattern depends only on the
/// problem's structure, not on the weights' values (and is never empty).
fn pattern_only(n_state: usize, ncols: usize) -> Vec<(usize, usize, f64)> {
    (0..n_state.max(ncols.min(1)))
        .map(|c| (c, c, 0.0))
        .collect()
}

/// The square `p` with empty columns (and rows) added up to `n`; never without an entry,
/// even when it had none (see [`pattern_only`]).
fn widened(p: &CscMatrix<f64>, n: usize) -> CscMatrix<f64> {
    if p.nnz() == 0 {
        return csc(n, n, pattern_only(0, n));
    }
    let mut colptr = p.colptr.clone();
    colptr.resize(n + 1, p.nnz());
    CscMatrix::new(n, n, colptr, p.rowval.clone(), p.nzval.clone())
}

/// `top` with the rows of `bottom` (whose row indices continue `top`'s) below it, widened to
/// `ncols` columns: column by column, so nothing is sorted again.
fn stack(top: &CscMatrix<f64>, bottom: &CscMatrix<f64>, ncols: usize) -> CscMatrix<f64> {
    let mut colptr = Vec::with_capacity(ncols + 1);
    let mut rowval = Vec::with_capacity(top.nnz() + bottom.nnz());
    let mut nzval = Vec::with_capacity(top.nnz() + bottom.nnz());
    colptr.push(0);
    for col in 0..ncols {
        for m in [top, bottom] {
            if col < m.n {
                let range = m.colptr[col]..m.colptr[col + 1];
                rowval.extend_from_slice(&m.rowval[range.clone()]);
                nzval.extend_from_slice(&m.nzval[range]);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(bottom.m, ncols, colptr, rowval, nzval)
}

/// The cost under construction: P's upper-triangle triplets, c and the constant.
struct Cost {
    pt: Vec<(usize, usize, f64)>,
    c: Vec<f64>,
    constant: f64,
}

impl Cost {
    fn new(ncols: usize) -> Self {
        Self {
            pt: Vec::new(),
            c: vec![0.0; ncols],
            constant: 0.0,
        }
    }

    /// Adds w·e(x)² = ½xᵀ(2w eₓeₓᵀ)x + 2w e₀ eₓᵀx + w e₀².
    fn add_square(&mut self, w: f64, e: &Affine) {
        for &(ci, vi) in e.terms() {
            for &(cj, vj) in e.terms() {
                if ci <= cj {
                    self.pt.push((ci, cj, 2.0 * w * vi * vj));
                }
            }
            self.c[ci] += 2.0 * w * e.constant * vi;
        }
        self.constant += w * e.constant * e.constant;
    }
}

pub(super) fn solver_settings() -> DefaultSettings<f64> {
    DefaultSettings {
        verbose: false,
        // Needed for in-place data updates between SCP iterations.
        presolve_enable: false,
        input_sparse_dropzeros: false,
        max_iter: 200,
        // Optimality to 1e-6 is far below what a flight notices; feasibility keeps the
        // default 1e-8 so the distance margins above hold.
        tol_gap_abs: 1e-6,
        tol_gap_rel: 1e-6,
        // These KKT systems are small and well regularized: refining each solve cost a
        // quarter of the solver's time (narrow-aisle's optimization 53 → 41 ms without it)
        // and changed neither the iteration counts nor the plans' figures.
        iterative_refinement_enable: false,
        ..DefaultSettings::default()
    }
}

pub(super) fn status_name(s: SolverStatus) -> String {
    format!("{s:?}")
}
