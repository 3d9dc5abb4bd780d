//! Which rows a QP solve leaves out: the bound rows with room to spare at the UAV's
//! previous trajectory, and the far pairs' separation rows, added back where a solution
//! violates one ([`watched_rows`], [`widen`]).

use super::qp::{Qp, RowKind};

/// The first solve of a round leaves out the bound rows with room to spare at the UAV's
/// previous trajectory: acceleration rows with more than [`WATCH_ACCEL`] · a_max, corridor
/// rows with more than [`WATCH_DISTANCE`]. Most samples cruise far from both, and every row
/// left out shrinks the KKT system clarabel factors each iteration (on swarm16 about 85 % of
/// the rows). The solution is then checked against every row; where it violates one, the
/// rows of that kind within [`WATCH_WINDOW`] samples of it are added (an acceleration pushed
/// back at one sample moves to its neighbours; all of them past [`WATCH_MANY`]), with every
/// row it comes within the same room of, and the QP is solved again: what is returned
/// satisfies all the rows.
const WATCH_ACCEL: f64 = 0.5;
/// See [`WATCH_ACCEL`], m.
const WATCH_DISTANCE: f64 = 1.0;
/// See [`WATCH_ACCEL`], samples.
const WATCH_WINDOW: usize = 3;
/// The window for the far pairs' separation rows ([`RowKind::FarSeparation`]), samples:
/// they are left out of the first solve however little room they have, unless the
/// previous positions already violate them (only some of the many a wide split makes ever
/// bind), and where a solution crosses one, every such row within this many samples is
/// added (the pair passes through each other over several; with the bound rows' window,
/// swarm16's round 1 took 39 solves instead of 34, measured with the searched paths'
/// sides).
const FAR_WINDOW: usize = 10;
/// A solve that violates more acceleration rows left out than this strays from the
/// reference everywhere (round 1 on swarm16, from the searched paths: 1004 rows in 23
/// solves), so the next one keeps them all rather than a window around each: round 1's
/// QPs 39 → 32.
const WATCH_MANY: usize = 30;
/// After this many solves with rows left out, the QP is solved with all of them.
pub(super) const WATCH_SOLVES: u32 = 6;

/// Whether a row that may be left out has little room: true for the rows always kept.
fn tight(kind: &RowKind, room: f64, a_max: f64) -> bool {
    match kind {
        RowKind::Accel { .. } => room < WATCH_ACCEL * a_max,
        RowKind::Corridor { .. } => room < WATCH_DISTANCE,
        RowKind::FarSeparation { .. } => room < 0.0,
        RowKind::Separation { .. } | RowKind::Slack => true,
    }
}

/// The rows to solve with at `x`: the tight ones ([`tight`]).
pub(super) fn watched_rows(qp: &Qp, x: &[f64], a_max: f64) -> Vec<bool> {
    qp.slacks(x)
        .iter()
        .zip(&qp.kinds)
        .map(|(&room, kind)| tight(kind, room, a_max))
        .collect()
}

/// Adds to `keep` what a solution `x` of the kept rows asks for; false if it violates no
/// row left out (and so satisfies the whole QP).
pub(super) fn widen(qp: &Qp, x: &[f64], a_max: f64, keep: &mut [bool]) -> bool {
    let room = qp.slacks(x);
    let mut hit: Vec<(usize, usize)> = Vec::new();
    for ((&r, &kept), kind) in room.iter().zip(keep.iter()).zip(&qp.kinds) {
        if !kept
            && r < 0.0
            && let Some(h) = watched(kind)
        {
            hit.push(h);
        }
    }
    if hit.is_empty() {
        return false;
    }
    let all_accel = hit.iter().filter(|h| h.0 == ACCEL).count() > WATCH_MANY;
    // Which samples lie within the window of a violated row, per class: one pass over the
    // hits instead of one per row.
    let samples = qp.layout.samples();
    let mut near_hit = [
        vec![false; samples],
        vec![false; samples],
        vec![false; samples],
    ];
    for &(class, k) in &hit {
        let marks = &mut near_hit[class];
        let w = WINDOWS[class];
        let to = (k + w + 1).min(marks.len());
        if let Some(window) = marks.get_mut(k.saturating_sub(w)..to) {
            window.fill(true);
        }
    }
    for ((kept, kind), &r) in keep.iter_mut().zip(&qp.kinds).zip(&room) {
        let class = watched(kind);
        if all_accel && class.is_some_and(|c| c.0 == ACCEL) {
            *kept = true;
            continue;
        }
        let near = class.is_some_and(|(c, k)| near_hit[c].get(k).copied().unwrap_or(false));
        *kept |= near || tight(kind, r, a_max);
    }
    true
}

/// The classes of rows that may be left out, for [`watched`], and each one's window.
const CORRIDOR: usize = 0;
const ACCEL: usize = 1;
const FAR: usize = 2;
const WINDOWS: [usize; 3] = [WATCH_WINDOW, WATCH_WINDOW, FAR_WINDOW];

/// A row that may be left out: its class and sample.
fn watched(kind: &RowKind) -> Option<(usize, usize)> {
    match *kind {
        RowKind::Corridor { k } => Some((CORRIDOR, k)),
        RowKind::Accel { k, .. } => Some((ACCEL, k)),
        RowKind::FarSeparation { k, .. } => Some((FAR, k)),
        RowKind::Separation { .. } | RowKind::Slack => None,
    }
}
