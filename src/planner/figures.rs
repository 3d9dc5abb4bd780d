//! SVG figures of an optimized plan, after the paper's: figs. 7 and 9 (the map with
//! obstacles and safe corridors, every UAV's trajectory, and formation snapshots at
//! k = 1, L/6, L/3, 2L/3, 5L/6, L) and figs. 8 and 10 (position and angle formation error of
//! every pair against time). Plain SVG text, no dependencies; coordinates in metres map to
//! pixels with y up.

use std::fmt::Write as _;

use crate::planner::geometry::{CenterPose, Rect, Vec2};
use crate::planner::metrics::PairSeries;
use crate::planner::plan::Plan;
use crate::planner::trajectory::TrajectorySample;
use crate::scenario::{MapSpec, Scenario};

/// One UAV as the trajectory figure draws it.
pub struct FigureDrone<'a> {
    pub id: u32,
    pub trajectory: &'a [TrajectorySample],
    pub corridors: &'a [Rect],
}

/// The samples the paper's figures show the formation at: k = 1, L/6, L/3, 2L/3, 5L/6, L.
pub fn snapshot_indices(last: usize) -> Vec<usize> {
    let mut ks: Vec<usize> = [1.0, 1.0 / 6.0, 1.0 / 3.0, 2.0 / 3.0, 5.0 / 6.0, 1.0]
        .iter()
        .enumerate()
        .map(|(n, f)| {
            if n == 0 {
                1.min(last)
            } else {
                (f * last as f64).round() as usize
            }
        })
        .collect();
    ks.sort_unstable();
    ks.dedup();
    ks
}

/// Both figures for a plan with trajectories: (figs. 7/9 trajectories, figs. 8/10 errors);
/// `None` before optimization.
pub fn plan_figures(plan: &Plan, scenario: &Scenario) -> Option<(String, String)> {
    if plan.drones.iter().any(|d| d.trajectory.is_empty()) {
        return None;
    }
    let drones: Vec<FigureDrone<'_>> = plan
        .drones
        .iter()
        .map(|d| FigureDrone {
            id: d.id,
            trajectory: &d.trajectory,
            corridors: &d.corridors,
        })
        .collect();
    let trajectories = trajectories_svg(&plan.scenario, &plan.map, &plan.center, &drones);
    let errors = errors_svg(&plan.scenario, &plan.formation_errors(scenario), plan.dt);
    Some((trajectories, errors))
}

/// A distinct, legible colour for drone `i` of `n`.
fn colour(i: usize, n: usize) -> String {
    let hue = (360.0 * i as f64 / n.max(1) as f64 + 210.0) % 360.0;
    format!("hsl({hue:.0},70%,42%)")
}

/// Where the map lands in pixels: metres times `scale` off a `margin`, y up.
struct Frame {
    scale: f64,
    margin: f64,
    height: f64,
}

impl Frame {
    fn x(&self, x: f64) -> f64 {
        self.margin + x * self.scale
    }
    fn y(&self, y: f64) -> f64 {
        self.margin + (self.height - y) * self.scale
    }
}

/// Convex hull (counter-clockwise) of a few points, for the formation outline.
fn hull(mut pts: Vec<Vec2>) -> Vec<Vec2> {
    pts.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let cross = |o: Vec2, a: Vec2, b: Vec2| (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x);
    let mut lower: Vec<Vec2> = Vec::new();
    for &p in &pts {
        while lower.len() >= 2 && cross(lower[lower.len() - 2], lower[lower.len() - 1], p) <= 0.0 {
            lower.pop();
        }
        lower.push(p);
    }
    let mut upper: Vec<Vec2> = Vec::new();
    for &p in pts.iter().rev() {
        while upper.len() >= 2 && cross(upper[upper.len() - 2], upper[upper.len() - 1], p) <= 0.0 {
            upper.pop();
        }
        upper.push(p);
    }
    lower.pop();
    upper.pop();
    lower.extend(upper);
    lower
}

/// Figs. 7 and 9: map, obstacles, corridors, center path, trajectories and snapshots.
pub fn trajectories_svg(
    title: &str,
    map: &MapSpec,
    center: &[CenterPose],
    drones: &[FigureDrone<'_>],
) -> String {
    let side = 820.0;
    let scale = side / map.width.max(map.height).max(1e-9);
    let f = Frame {
        scale,
        margin: 40.0,
        height: map.height,
    };
    let (w, h) = (
        map.width * scale + 2.0 * f.margin,
        map.height * scale + 2.0 * f.margin + 30.0,
    );
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w:.0}" height="{h:.0}" viewBox="0 0 {w:.0} {h:.0}" font-family="sans-serif" font-size="13">"#
    );
    let _ = writeln!(s, r##"<rect width="100%" height="100%" fill="#fff"/>"##);
    let _ = writeln!(
        s,
        r##"<text x="{:.1}" y="24" font-size="16">{} — trajectories, corridors and formation at k = 1, L/6, L/3, 2L/3, 5L/6, L</text>"##,
        f.margin,
        crate::planner::svg::escape(title)
    );
    // Map border.
    let _ = writeln!(
        s,
        r##"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="none" stroke="#333" stroke-width="1"/>"##,
        f.x(0.0),
        f.y(map.height),
        map.width * scale,
        map.height * scale
    );
    corridors(&mut s, drones, &f);
    obstacles(&mut s, map, &f);
    paths(&mut s, center, drones, &f);
    snapshots(&mut s, drones, &f);
    legend(&mut s, drones, &f, (w, h));
    let _ = writeln!(s, "</svg>");
    s
}

/// Every distinct corridor once, faint.
fn corridors(s: &mut String, drones: &[FigureDrone<'_>], f: &Frame) {
    let _ = writeln!(
        s,
        r##"<g fill="#4a90d9" fill-opacity="0.04" stroke="#4a90d9" stroke-opacity="0.25" stroke-width="0.6">"##
    );
    let mut drawn: Vec<Rect> = Vec::new();
    for d in drones {
        for r in d.corridors {
            if drawn.last() == Some(r) || drawn.contains(r) {
                continue;
            }
            drawn.push(*r);
            let _ = writeln!(
                s,
                r#"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}"/>"#,
                f.x(r.min.x),
                f.y(r.max.y),
                (r.max.x - r.min.x) * f.scale,
                (r.max.y - r.min.y) * f.scale
            );
        }
    }
    let _ = writeln!(s, "</g>");
}

/// The map's circles and rectangles.
fn obstacles(s: &mut String, map: &MapSpec, f: &Frame) {
    let _ = writeln!(s, r##"<g fill="#555" fill-opacity="0.85">"##);
    for c in &map.circles {
        let _ = writeln!(
            s,
            r#"<circle cx="{:.1}" cy="{:.1}" r="{:.1}"/>"#,
            f.x(c.center[0]),
            f.y(c.center[1]),
            c.radius * f.scale
        );
    }
    for r in &map.rects {
        let _ = writeln!(
            s,
            r#"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}"/>"#,
            f.x(r.min[0]),
            f.y(r.max[1]),
            (r.max[0] - r.min[0]) * f.scale,
            (r.max[1] - r.min[1]) * f.scale
        );
    }
    let _ = writeln!(s, "</g>");
}

/// The center path, dashed, and every UAV's trajectory in its colour.
fn paths(s: &mut String, center: &[CenterPose], drones: &[FigureDrone<'_>], f: &Frame) {
    let pts: Vec<String> = center
        .iter()
        .map(|c| format!("{:.1},{:.1}", f.x(c.x), f.y(c.y)))
        .collect();
    let _ = writeln!(
        s,
        r##"<polyline points="{}" fill="none" stroke="#000" stroke-width="1" stroke-dasharray="5,4"/>"##,
        pts.join(" ")
    );
    let n = drones.len();
    for (i, d) in drones.iter().enumerate() {
        let pts: Vec<String> = d
            .trajectory
            .iter()
            .map(|t| format!("{:.1},{:.1}", f.x(t.p[0]), f.y(t.p[1])))
            .collect();
        let _ = writeln!(
            s,
            r#"<polyline points="{}" fill="none" stroke="{}" stroke-width="1.6"/>"#,
            pts.join(" "),
            colour(i, n)
        );
    }
}

/// The formation at the paper's snapshot samples ([`snapshot_indices`]): its outline (the
/// UAVs' convex hull), each UAV as a dot, and the sample's k above it.
fn snapshots(s: &mut String, drones: &[FigureDrone<'_>], f: &Frame) {
    let last = drones
        .iter()
        .map(|d| d.trajectory.len())
        .min()
        .unwrap_or(0)
        .saturating_sub(1);
    if drones.is_empty() || last == 0 {
        return;
    }
    let n = drones.len();
    for k in snapshot_indices(last) {
        let pos: Vec<Vec2> = drones
            .iter()
            .map(|d| Vec2::new(d.trajectory[k].p[0], d.trajectory[k].p[1]))
            .collect();
        let outline: Vec<String> = hull(pos.clone())
            .iter()
            .map(|p| format!("{:.1},{:.1}", f.x(p.x), f.y(p.y)))
            .collect();
        let _ = writeln!(
            s,
            r##"<polygon points="{}" fill="#f5a623" fill-opacity="0.25" stroke="#c77c00" stroke-width="1.2"/>"##,
            outline.join(" ")
        );
        for (i, p) in pos.iter().enumerate() {
            let _ = writeln!(
                s,
                r##"<circle cx="{:.1}" cy="{:.1}" r="3.2" fill="{}" stroke="#000" stroke-width="0.5"/>"##,
                f.x(p.x),
                f.y(p.y),
                colour(i, n)
            );
        }
        let top = pos.iter().map(|p| p.y).fold(f64::NEG_INFINITY, f64::max);
        let mid = pos.iter().map(|p| p.x).sum::<f64>() / pos.len() as f64;
        let _ = writeln!(
            s,
            r##"<text x="{:.1}" y="{:.1}" font-size="11" text-anchor="middle" fill="#7a4a00">k={k}</text>"##,
            f.x(mid),
            f.y(top) - 6.0
        );
    }
}

/// One swatch per UAV along the bottom of a `w` × `h` px figure, as many as fit.
fn legend(s: &mut String, drones: &[FigureDrone<'_>], f: &Frame, (w, h): (f64, f64)) {
    let n = drones.len();
    let ly = h - 14.0;
    let mut lx = f.margin;
    for (i, d) in drones.iter().enumerate() {
        let _ = writeln!(
            s,
            r#"<line x1="{lx:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{}" stroke-width="3"/><text x="{:.1}" y="{ly:.1}">UAV {}</text>"#,
            ly - 4.0,
            lx + 18.0,
            ly - 4.0,
            colour(i, n),
            lx + 22.0,
            d.id
        );
        lx += 72.0;
        if lx > w - 80.0 {
            break;
        }
    }
}

/// Ticks at 1, 2 or 5 × 10^n covering [0, max].
fn ticks(max: f64) -> Vec<f64> {
    let max = if max > 0.0 && max.is_finite() {
        max
    } else {
        1.0
    };
    let raw = max / 5.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    (0..)
        .map(|i| i as f64 * step)
        .take_while(|t| *t <= max * 1.0001 + step)
        .collect()
}

/// Figs. 8 and 10: position (m) and angle (deg) formation error of every pair against time.
pub fn errors_svg(title: &str, series: &[PairSeries], dt: f64) -> String {
    let (w, ph) = (900.0, 300.0);
    let (ml, mt, gap) = (70.0, 40.0, 70.0);
    let pw = w - ml - 150.0;
    let h = mt + 2.0 * ph + gap + 50.0;
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w:.0}" height="{h:.0}" viewBox="0 0 {w:.0} {h:.0}" font-family="sans-serif" font-size="13">"#
    );
    let _ = writeln!(s, r##"<rect width="100%" height="100%" fill="#fff"/>"##);
    let _ = writeln!(
        s,
        r#"<text x="{ml}" y="24" font-size="16">{} — formation error per pair</text>"#,
        crate::planner::svg::escape(title)
    );
    let samples = series.iter().map(|p| p.pos_err.len()).max().unwrap_or(0);
    let t_max = (samples.saturating_sub(1) as f64 * dt).max(dt);
    let n = series.len();
    for (panel, (label, pick)) in [
        ("position error (m)", 0usize),
        ("angle error (deg)", 1usize),
    ]
    .into_iter()
    .enumerate()
    {
        let top = mt + panel as f64 * (ph + gap);
        let values = |p: &PairSeries| -> Vec<f64> {
            if pick == 0 {
                p.pos_err.clone()
            } else {
                p.ang_err_deg.clone()
            }
        };
        let v_max = series.iter().flat_map(values).fold(0.0f64, f64::max);
        let yt = ticks(v_max);
        let y_top = yt.last().copied().unwrap_or(1.0).max(1e-9);
        let px = |t: f64| ml + t / t_max * pw;
        let py = |v: f64| top + ph - v / y_top * ph;
        let _ = writeln!(
            s,
            r##"<rect x="{ml}" y="{top}" width="{pw}" height="{ph}" fill="none" stroke="#333"/>"##
        );
        for &t in &yt {
            let _ = writeln!(
                s,
                r##"<line x1="{ml}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#ddd"/><text x="{:.1}" y="{:.1}" text-anchor="end">{}</text>"##,
                ml + pw,
                ml - 6.0,
                py(t) + 4.0,
                trim(t),
                y = py(t)
            );
        }
        for &t in &ticks(t_max) {
            if t > t_max * 1.0001 {
                break;
            }
            let _ = writeln!(
                s,
                r##"<line x1="{x:.1}" y1="{:.1}" x2="{x:.1}" y2="{:.1}" stroke="#333"/><text x="{x:.1}" y="{:.1}" text-anchor="middle">{}</text>"##,
                top + ph,
                top + ph + 5.0,
                top + ph + 19.0,
                trim(t),
                x = px(t)
            );
        }
        let _ = writeln!(
            s,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">time (s)</text><text x="18" y="{:.1}" transform="rotate(-90 18 {:.1})" text-anchor="middle">{label}</text>"#,
            ml + pw / 2.0,
            top + ph + 36.0,
            top + ph / 2.0,
            top + ph / 2.0
        );
        for (idx, p) in series.iter().enumerate() {
            let pts: Vec<String> = values(p)
                .iter()
                .enumerate()
                .map(|(k, v)| format!("{:.1},{:.1}", px(k as f64 * dt), py(*v)))
                .collect();
            let _ = writeln!(
                s,
                r#"<polyline points="{}" fill="none" stroke="{}" stroke-width="1.3"/>"#,
                pts.join(" "),
                colour(idx, n)
            );
            if panel == 0 && idx < 24 {
                let ly = top + 14.0 + idx as f64 * 17.0;
                let _ = writeln!(
                    s,
                    r#"<line x1="{:.1}" y1="{:.1}" x2="{:.1}" y2="{:.1}" stroke="{}" stroke-width="3"/><text x="{:.1}" y="{:.1}">{}–{}</text>"#,
                    ml + pw + 12.0,
                    ly - 4.0,
                    ml + pw + 32.0,
                    ly - 4.0,
                    colour(idx, n),
                    ml + pw + 38.0,
                    ly,
                    p.i,
                    p.j
                );
            }
        }
    }
    let _ = writeln!(s, "</svg>");
    s
}

fn trim(v: f64) -> String {
    let t = format!("{v:.3}");
    t.trim_end_matches('0').trim_end_matches('.').to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn snapshots_follow_the_paper() {
        assert_eq!(snapshot_indices(120), vec![1, 20, 40, 80, 100, 120]);
        assert_eq!(snapshot_indices(2), vec![0, 1, 2]);
    }

    #[test]
    fn hull_of_square_with_inner_point() {
        let h = hull(vec![
            Vec2::new(0.0, 0.0),
            Vec2::new(1.0, 0.0),
            Vec2::new(1.0, 1.0),
            Vec2::new(0.0, 1.0),
            Vec2::new(0.5, 0.5),
        ]);
        assert_eq!(h.len(), 4);
    }
}
