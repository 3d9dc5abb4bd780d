//! SVG of the search stage, after the paper's figures 2 and 3: the map with its obstacles, the
//! safe corridors, the formation center's path (dashed) and every UAV's path, with start and
//! goal marks and a legend; and the same drawing with the paths a flight actually flew over it
//! ([`render_over`]). Plain SVG text; metres map to pixels with y up.

use std::fmt::Write as _;

use crate::planner::plan::Plan;

/// Distinct, colour-blind-friendly path colours (Okabe–Ito, then Tableau), cycled.
pub const COLOURS: [&str; 12] = [
    "#0072B2", "#E69F00", "#009E73", "#CC79A7", "#56B4E9", "#D55E00", "#F0E442", "#000000",
    "#8C564B", "#17BECF", "#BCBD22", "#7F7F7F",
];

/// A path flown by one drone of the plan (by id): horizontal positions, m, in time order.
#[derive(Debug, Clone, Copy)]
pub struct FlownPath<'a> {
    pub id: u32,
    pub points: &'a [[f64; 2]],
}

/// Draws the plan's search stage. `caption` is an optional line above the map.
pub fn render(plan: &Plan, caption: Option<&str>) -> String {
    render_over(plan, caption, &[])
}

/// Draws the plan's search stage with `flown` over it: each drone's flown path solid in its
/// colour (an SVG `<path class="flown">`), its planned path faded under it.
pub fn render_over(plan: &Plan, caption: Option<&str>, flown: &[FlownPath<'_>]) -> String {
    let canvas = Canvas::of(plan);
    let mut s = String::new();
    header(&mut s, plan, &canvas, !flown.is_empty());
    corridors(&mut s, plan, &canvas);
    obstacles(&mut s, plan, &canvas);
    uav_paths(&mut s, plan, &canvas, !flown.is_empty());
    center_path(&mut s, plan, &canvas);
    flown_paths(&mut s, plan, &canvas, flown);
    legend(&mut s, plan, &canvas, !flown.is_empty());
    if let Some(c) = caption {
        let _ = writeln!(
            s,
            r##"<text x="{:.1}" y="{:.1}" fill="#444">{}</text>"##,
            canvas.margin,
            canvas.margin - 6.0,
            escape(c)
        );
    }
    s.push_str("</svg>\n");
    s
}

/// Where the map lands in pixels: metres times `scale` off a `margin`, y up, and the
/// width of the paths' strokes.
struct Canvas {
    scale: f64,
    margin: f64,
    /// The map's height, m.
    h: f64,
    stroke: f64,
}

impl Canvas {
    fn of(plan: &Plan) -> Self {
        let (w, h) = (plan.map.width, plan.map.height);
        // About 800 px across the longer side.
        let scale = 800.0 / w.max(h);
        Self {
            scale,
            margin: 20.0,
            h,
            stroke: (0.6 * plan.map.resolution * scale).clamp(1.0, 3.0),
        }
    }

    fn x(&self, v: f64) -> f64 {
        self.margin + v * self.scale
    }

    fn y(&self, v: f64) -> f64 {
        self.margin + (self.h - v) * self.scale
    }

    /// The pixel row just below the map.
    fn below(&self) -> f64 {
        self.margin + self.h * self.scale
    }
}

/// The `<svg>` element sized for the map and a legend strip below it, its title, and the
/// map's frame.
fn header(s: &mut String, plan: &Plan, c: &Canvas, flown: bool) {
    let (w, h) = (plan.map.width, plan.map.height);
    let legend = 24.0 * (1.0 + (plan.drones.len() as f64 / 8.0).ceil()) + 10.0;
    let (pw, ph) = (
        w * c.scale + 2.0 * c.margin,
        h * c.scale + 2.0 * c.margin + legend,
    );
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{pw:.0}" height="{ph:.0}" viewBox="0 0 {pw:.1} {ph:.1}" font-family="sans-serif" font-size="13">"#
    );
    let what = if flown {
        "flown paths (mocap) over the plan: center path, planned UAV paths, safe corridors"
    } else {
        "search stage: center path, UAV paths, safe corridors"
    };
    let _ = writeln!(s, "<title>{} — {what}</title>", escape(&plan.scenario));
    let _ = writeln!(
        s,
        r##"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="#ffffff" stroke="#333333"/>"##,
        c.x(0.0),
        c.y(h),
        w * c.scale,
        h * c.scale
    );
}

/// The corridors, first so they lie under everything: the union of light boxes reads as the
/// free channel. A box repeated from the sample before is drawn once.
fn corridors(s: &mut String, plan: &Plan, c: &Canvas) {
    let _ = writeln!(
        s,
        r##"<g fill="#2ca02c" fill-opacity="0.06" stroke="#2ca02c" stroke-opacity="0.45" stroke-width="0.8">"##
    );
    for d in &plan.drones {
        let mut last = None;
        for b in &d.corridors {
            if last == Some(b) {
                continue;
            }
            last = Some(b);
            let _ = writeln!(
                s,
                r#"<rect x="{:.2}" y="{:.2}" width="{:.2}" height="{:.2}"/>"#,
                c.x(b.min.x),
                c.y(b.max.y),
                (b.max.x - b.min.x) * c.scale,
                (b.max.y - b.min.y) * c.scale
            );
        }
    }
    let _ = writeln!(s, "</g>");
}

/// The map's circles and rectangles.
fn obstacles(s: &mut String, plan: &Plan, c: &Canvas) {
    let _ = writeln!(s, r##"<g fill="#7f7f7f" stroke="#404040">"##);
    for o in &plan.map.circles {
        let _ = writeln!(
            s,
            r#"<circle cx="{:.2}" cy="{:.2}" r="{:.2}"/>"#,
            c.x(o.center[0]),
            c.y(o.center[1]),
            o.radius * c.scale
        );
    }
    for r in &plan.map.rects {
        let _ = writeln!(
            s,
            r#"<rect x="{:.2}" y="{:.2}" width="{:.2}" height="{:.2}"/>"#,
            c.x(r.min[0]),
            c.y(r.max[1]),
            (r.max[0] - r.min[0]) * c.scale,
            (r.max[1] - r.min[1]) * c.scale
        );
    }
    let _ = writeln!(s, "</g>");
}

/// Every UAV's searched path in its colour (faded under flown paths), with a dot at its
/// start and a square at its goal.
fn uav_paths(s: &mut String, plan: &Plan, c: &Canvas, flown: bool) {
    for (n, d) in plan.drones.iter().enumerate() {
        let colour = COLOURS[n % COLOURS.len()];
        let points: Vec<String> = d
            .path
            .iter()
            .map(|p| format!("{:.2},{:.2}", c.x(p[0]), c.y(p[1])))
            .collect();
        let _ = writeln!(
            s,
            r#"<polyline points="{}" fill="none" stroke="{colour}" stroke-width="{:.1}" stroke-linejoin="round" opacity="{}"/>"#,
            points.join(" "),
            c.stroke,
            if flown { "0.35" } else { "0.9" }
        );
        if let (Some(a), Some(b)) = (d.path.first(), d.path.last()) {
            let _ = writeln!(
                s,
                r##"<circle cx="{:.2}" cy="{:.2}" r="4" fill="{colour}" stroke="#000" stroke-width="0.8"/>"##,
                c.x(a[0]),
                c.y(a[1])
            );
            let _ = writeln!(
                s,
                r##"<rect x="{:.2}" y="{:.2}" width="8" height="8" fill="{colour}" stroke="#000" stroke-width="0.8"/>"##,
                c.x(b[0]) - 4.0,
                c.y(b[1]) - 4.0
            );
        }
    }
}

/// The formation center's path, dashed, and its heading ω at a few samples as short arrows.
fn center_path(s: &mut String, plan: &Plan, c: &Canvas) {
    let centre: Vec<String> = plan
        .center
        .iter()
        .map(|p| format!("{:.2},{:.2}", c.x(p.x), c.y(p.y)))
        .collect();
    let _ = writeln!(
        s,
        r##"<polyline points="{}" fill="none" stroke="#d62728" stroke-width="{:.1}" stroke-dasharray="8 5"/>"##,
        centre.join(" "),
        c.stroke + 0.5
    );
    let every = (plan.center.len() / 10).max(1);
    for p in plan.center.iter().step_by(every) {
        let (tx, ty) = (c.x(p.x), c.y(p.y));
        // Pixel y points down.
        let (cos, sin) = (p.heading.cos(), -p.heading.sin());
        let len = 16.0;
        let _ = writeln!(
            s,
            r##"<path d="M{tx:.1},{ty:.1} l{:.1},{:.1}" stroke="#7a0000" stroke-width="1.5"/>"##,
            len * cos,
            len * sin
        );
        let _ = writeln!(
            s,
            r##"<path d="M{:.1},{:.1} l{:.1},{:.1} M{:.1},{:.1} l{:.1},{:.1}" stroke="#7a0000" stroke-width="1.5"/>"##,
            tx + len * cos,
            ty + len * sin,
            -5.0 * cos + 3.5 * sin,
            -5.0 * sin - 3.5 * cos,
            tx + len * cos,
            ty + len * sin,
            -5.0 * cos - 3.5 * sin,
            -5.0 * sin + 3.5 * cos
        );
    }
}

/// Each flown path solid, in the colour of its drone of the plan (paths of drones the plan
/// does not hold are left out).
fn flown_paths(s: &mut String, plan: &Plan, c: &Canvas, flown: &[FlownPath<'_>]) {
    for f in flown {
        let Some(n) = plan.drones.iter().position(|d| d.id == f.id) else {
            continue;
        };
        let colour = COLOURS[n % COLOURS.len()];
        let mut d = String::with_capacity(16 * f.points.len());
        for (k, p) in f.points.iter().enumerate() {
            let _ = write!(
                d,
                "{}{:.1},{:.1}",
                if k == 0 { "M" } else { " L" },
                c.x(p[0]),
                c.y(p[1])
            );
        }
        if !d.is_empty() {
            let _ = writeln!(
                s,
                r#"<path class="flown" id="flown-{}" d="{d}" fill="none" stroke="{colour}" stroke-width="{:.1}" stroke-linejoin="round"/>"#,
                f.id,
                c.stroke + 0.5
            );
        }
    }
}

/// The legend strip below the map: center path, corridors, the plan's name and horizon,
/// then one swatch per UAV, eight to a row.
fn legend(s: &mut String, plan: &Plan, c: &Canvas, flown: bool) {
    let m = c.margin;
    let ly = c.below() + 22.0;
    let _ = writeln!(
        s,
        r##"<line x1="{:.1}" y1="{ly:.1}" x2="{:.1}" y2="{ly:.1}" stroke="#d62728" stroke-width="2.5" stroke-dasharray="8 5"/><text x="{:.1}" y="{:.1}">center path (arrows: heading ω)</text>"##,
        m,
        m + 30.0,
        m + 36.0,
        ly + 4.0
    );
    let _ = writeln!(
        s,
        r##"<rect x="{:.1}" y="{:.1}" width="24" height="12" fill="#2ca02c" fill-opacity="0.15" stroke="#2ca02c"/><text x="{:.1}" y="{:.1}">safe corridors</text>"##,
        m + 290.0,
        ly - 6.0,
        m + 320.0,
        ly + 4.0
    );
    let _ = writeln!(
        s,
        r#"<text x="{:.1}" y="{:.1}">{} · L = {} · Δt = {} s · ● start ■ goal{}</text>"#,
        m + 440.0,
        ly + 4.0,
        escape(&plan.scenario),
        plan.horizon(),
        plan.dt,
        if flown {
            " · solid: flown, faint: planned"
        } else {
            ""
        }
    );
    for (row, chunk) in plan.drones.chunks(8).enumerate() {
        let ly = c.below() + 46.0 + 24.0 * row as f64;
        for (col, d) in chunk.iter().enumerate() {
            let colour = COLOURS[(row * 8 + col) % COLOURS.len()];
            let lx = m + 100.0 * col as f64;
            let _ = writeln!(
                s,
                r#"<line x1="{lx:.1}" y1="{ly:.1}" x2="{:.1}" y2="{ly:.1}" stroke="{colour}" stroke-width="3"/><text x="{:.1}" y="{:.1}">UAV {}</text>"#,
                lx + 24.0,
                lx + 30.0,
                ly + 4.0,
                d.id
            );
        }
    }
}

/// `t` with the characters XML reserves in text escaped.
pub(crate) fn escape(t: &str) -> String {
    t.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}
