//! One UAV's QP in clarabel's form: the variables' columns (the free positions, [`Layout`]),
//! the inequality rows (acceleration box, sample boxes, separation half-planes), the cost,
//! and the solver settings.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, NonnegativeConeT, SolverStatus, SupportedConeT};

use super::separation::HalfPlane;
use super::{FormationProblem, MARGIN_ACCEL, MARGIN_DISTANCE};
use crate::planner::geometry::{Rect, Vec2};

/// A linear function of the QP's columns plus a constant: how one coordinate of a sample's
/// position, velocity or acceleration depends on the free positions.
#[derive(Debug, Clone, Default)]
pub(super) struct Affine {
    pub(super) terms: Vec<(usize, f64)>,
    pub(super) constant: f64,
}

impl Affine {
    fn constant(c: f64) -> Self {
        Self {
            terms: Vec::new(),
            constant: c,
        }
    }

    /// Σ wᵢ·eᵢ, with the terms of one column merged.
    fn sum(parts: &[(f64, &Affine)]) -> Self {
        let mut out = Affine::default();
        for &(w, e) in parts {
            out.constant += w * e.constant;
            for &(col, v) in &e.terms {
                match out.terms.iter_mut().find(|(c, _)| *c == col) {
                    Some(t) => t.1 += w * v,
                    None => out.terms.push((col, w * v)),
                }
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
                .terms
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
            Affine {
                terms: vec![(2 * (k - 2) + d, 1.0)],
                constant: 0.0,
            }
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
    Accel { k: usize, d: usize },
    Corridor { k: usize },
    Separation { j: usize, k: usize },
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

    /// The same QP with only the rows `keep` marks (the columns and the cost unchanged).
    pub(super) fn with_rows(&self, keep: &[bool]) -> Qp {
        let mut index = vec![usize::MAX; self.b.len()];
        let mut b = Vec::new();
        let mut kinds = Vec::new();
        for (r, _) in keep.iter().enumerate().filter(|(_, k)| **k) {
            index[r] = b.len();
            b.push(self.b[r]);
            kinds.push(self.kinds[r]);
        }
        let mut colptr = Vec::with_capacity(self.a.n + 1);
        let mut rowval = Vec::new();
        let mut nzval = Vec::new();
        colptr.push(0);
        for col in 0..self.a.n {
            for idx in self.a.colptr[col]..self.a.colptr[col + 1] {
                let r = index[self.a.rowval[idx]];
                if r != usize::MAX {
                    rowval.push(r);
                    nzval.push(self.a.nzval[idx]);
                }
            }
            colptr.push(rowval.len());
        }
        let rows = b.len();
        Qp {
            p: self.p.clone(),
            c: self.c.clone(),
            a: CscMatrix::new(rows, self.a.n, colptr, rowval, nzval),
            b,
            cones: vec![NonnegativeConeT(rows)],
            kinds,
            constant: self.constant,
            layout: self.layout,
        }
    }
}

/// Sorted sparse triplets → CSC, summing duplicates and keeping explicit zeros (so the
/// pattern depends only on the problem's structure, which lets clarabel update in place).
fn csc(nrows: usize, ncols: usize, mut t: Vec<(usize, usize, f64)>) -> CscMatrix<f64> {
    t.sort_by_key(|&(r, c, _)| (c, r));
    let mut colptr = vec![0usize; ncols + 1];
    let mut rowval = Vec::with_capacity(t.len());
    let mut nzval: Vec<f64> = Vec::with_capacity(t.len());
    let mut last: Option<(usize, usize)> = None;
    for (r, c, v) in t {
        if last == Some((r, c)) {
            if let Some(x) = nzval.last_mut() {
                *x += v;
            }
            continue;
        }
        last = Some((r, c));
        rowval.push(r);
        nzval.push(v);
        colptr[c + 1] += 1;
    }
    for c in 0..ncols {
        colptr[c + 1] += colptr[c];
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
}

impl Inequalities {
    /// Adds the row e(x) ≤ rhs (with its own slack column if `slack`). A row on fixed
    /// samples alone is left out when it holds, and kept (empty) when it does not, so the
    /// solver reports the infeasibility and phase one names it.
    fn push(&mut self, e: &Affine, rhs: f64, kind: RowKind, slack: bool) {
        let rhs = rhs - e.constant;
        if e.terms.is_empty() && !slack && rhs >= 0.0 {
            return;
        }
        for &(c, v) in &e.terms {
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
        let p = self.problem;
        let layout = Layout::new(p, self.i);
        let last = self.samples() - 1;
        let n_state = layout.columns();

        // Inequalities (Ax ≤ b). In phase one each gets its own slack column; separation
        // half-planes always carry one (elastic SCP).
        let mut ineq = Inequalities {
            at: Vec::with_capacity(12 * last + 3 * planes.len()),
            b: Vec::with_capacity(8 * last + 2 * planes.len()),
            kinds: Vec::new(),
            row: 0,
            slack_col: n_state,
        };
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
        for h in planes {
            // n·(q_i − o) ≥ d  ⇔  −n·q_i − σ ≤ −d − n·o
            let e = Affine::sum(&[(-h.n.x, &layout.q(h.k, 0)), (-h.n.y, &layout.q(h.k, 1))]);
            let rhs = -(h.distance + MARGIN_DISTANCE) - h.n.dot(&h.other);
            ineq.push(&e, rhs, RowKind::Separation { j: h.j, k: h.k }, true);
        }
        let Inequalities {
            mut at,
            mut b,
            mut kinds,
            mut row,
            slack_col,
        } = ineq;
        let n_slack = slack_col - n_state;
        for s in 0..n_slack {
            at.push((row, n_state + s, -1.0));
            b.push(0.0);
            kinds.push(RowKind::Slack);
            row += 1;
        }
        let ncols = n_state + n_slack;

        let mut cost = Cost {
            pt: Vec::with_capacity(12 * last + n_state),
            c: vec![0.0; ncols],
            constant: 0.0,
        };
        if phase_one {
            cost.c[n_state..].iter_mut().for_each(|x| *x = 1.0);
        } else {
            self.add_objective(&layout, &mut cost);
            // Exact L1 penalty on separation slacks: far above any multiplier the
            // formation and smoothness terms can produce.
            let w = &p.weights;
            let rho = 1e3 * (1.0 + w.q * self.gain * self.gain + w.p * (w.beta1 + w.beta2));
            cost.c[n_state..].iter_mut().for_each(|x| *x = rho);
        }
        // Keep the P pattern independent of the weights' values (and never empty).
        for col in 0..n_state.max(ncols.min(1)) {
            cost.pt.push((col, col, 0.0));
        }

        Qp {
            p: csc(ncols, ncols, cost.pt),
            c: cost.c,
            a: csc(row, ncols, at),
            b,
            cones: vec![NonnegativeConeT(row)],
            kinds,
            constant: cost.constant,
            layout,
        }
    }

    /// The objective (13a) in the free positions: the smoothness (10) and the formation
    /// terms (11–12), each a weighted square of an affine function.
    fn add_objective(&self, layout: &Layout, cost: &mut Cost) {
        let w = &self.problem.weights;
        let last = self.samples() - 1;
        // Smoothness (10): s^k = β1 (v^(k+1) − v^k) + β2 (a^(k+1) − a^k), k = 1..L−1.
        for k in 1..last {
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
        // Formation (11–12), k = 1..L: q‖c_k − g q^k‖².
        for k in 1..=last {
            for d in 0..2 {
                let e = Affine::sum(&[(self.gain, &layout.q(k, d))]);
                let e = Affine {
                    constant: e.constant - self.targets[k][d],
                    ..e
                };
                cost.add_square(w.q, &e);
            }
        }
    }
}

/// The cost under construction: P's upper-triangle triplets, c and the constant.
struct Cost {
    pt: Vec<(usize, usize, f64)>,
    c: Vec<f64>,
    constant: f64,
}

impl Cost {
    /// Adds w·e(x)² = ½xᵀ(2w eₓeₓᵀ)x + 2w e₀ eₓᵀx + w e₀².
    fn add_square(&mut self, w: f64, e: &Affine) {
        for &(ci, vi) in &e.terms {
            for &(cj, vj) in &e.terms {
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
