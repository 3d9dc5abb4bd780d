//! An independent checker for optimized plans, written from the problem's definitions (the
//! paper's problem 13 and Table 2) and deliberately sharing no code with the planner: it
//! reads plain numbers (or the plan JSON a user would read) and re-derives every claim.
#![allow(dead_code)]

use serde_json::Value;

#[derive(Debug, Clone)]
pub struct Sample {
    pub t: f64,
    pub p: [f64; 2],
    pub v: [f64; 2],
    pub a: [f64; 2],
}

#[derive(Debug, Clone)]
pub struct CheckDrone {
    pub id: u64,
    pub start: [f64; 2],
    pub goal: [f64; 2],
    /// [xmin, ymin, xmax, ymax] per sample.
    pub corridors: Vec<[f64; 4]>,
    pub trajectory: Vec<Sample>,
}

#[derive(Debug, Clone)]
pub struct CheckInput {
    pub dt: f64,
    pub a_max: f64,
    pub r_safe: f64,
    pub shape: Vec<[f64; 2]>,
    pub start_heading: f64,
    /// (x, y, heading) per sample.
    pub center: Vec<[f64; 3]>,
    pub drones: Vec<CheckDrone>,
    /// (cx, cy, r)
    pub circles: Vec<[f64; 3]>,
    /// [xmin, ymin, xmax, ymax]
    pub rects: Vec<[f64; 4]>,
}

/// Per-pair error statistics as Table 2 defines them, recomputed here.
#[derive(Debug, Clone, Copy)]
pub struct PairStats {
    pub i: u64,
    pub j: u64,
    pub pos_mean: f64,
    pub pos_std: f64,
    pub ang_mean_deg: f64,
    pub ang_std_deg: f64,
}

const DYN_TOL: f64 = 1e-6;

fn num(v: &Value, what: &str) -> f64 {
    v.as_f64()
        .unwrap_or_else(|| panic!("{what} is not a number: {v}"))
}

fn pair(v: &Value, what: &str) -> [f64; 2] {
    [num(&v[0], what), num(&v[1], what)]
}

impl CheckInput {
    /// From the scenario TOML text and the plan JSON, as a user would see them.
    pub fn from_files(scenario_toml: &str, plan: &Value) -> CheckInput {
        let sc: toml::Value = toml::from_str(scenario_toml).unwrap();
        let planner = sc.get("planner");
        let get = |key: &str, default: f64| {
            planner
                .and_then(|p| p.get(key))
                .and_then(|v| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)))
                .unwrap_or(default)
        };
        let fl = |v: &toml::Value| {
            v.as_float()
                .or_else(|| v.as_integer().map(|i| i as f64))
                .unwrap()
        };
        let p2 = |v: &toml::Value| [fl(&v[0]), fl(&v[1])];
        let map = &sc["map"];
        let circles = map
            .get("circles")
            .and_then(|c| c.as_array())
            .map(|a| {
                a.iter()
                    .map(|c| {
                        let cc = p2(&c["center"]);
                        [cc[0], cc[1], fl(&c["radius"])]
                    })
                    .collect()
            })
            .unwrap_or_default();
        let rects = map
            .get("rects")
            .and_then(|c| c.as_array())
            .map(|a| {
                a.iter()
                    .map(|r| {
                        let (lo, hi) = (p2(&r["min"]), p2(&r["max"]));
                        [lo[0], lo[1], hi[0], hi[1]]
                    })
                    .collect()
            })
            .unwrap_or_default();
        let formation = &sc["formation"];
        let shape = formation["shape"]
            .as_array()
            .unwrap()
            .iter()
            .map(p2)
            .collect();
        let scen_drones = sc["drones"].as_array().unwrap();
        let center = plan["center"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| {
                [
                    num(&c["x"], "x"),
                    num(&c["y"], "y"),
                    num(&c["heading"], "heading"),
                ]
            })
            .collect();
        let drones = plan["drones"]
            .as_array()
            .unwrap()
            .iter()
            .zip(scen_drones)
            .map(|(d, s)| {
                assert_eq!(d["id"].as_i64().unwrap(), s["id"].as_integer().unwrap());
                CheckDrone {
                    id: d["id"].as_u64().unwrap(),
                    start: p2(&s["start"]),
                    goal: p2(&s["goal"]),
                    corridors: d["corridors"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .map(|c| {
                            [
                                num(&c[0], "corridor"),
                                num(&c[1], "corridor"),
                                num(&c[2], "corridor"),
                                num(&c[3], "corridor"),
                            ]
                        })
                        .collect(),
                    trajectory: d["trajectory"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .map(|t| Sample {
                            t: num(&t["t"], "t"),
                            p: pair(&t["p"], "p"),
                            v: pair(&t["v"], "v"),
                            a: pair(&t["a"], "a"),
                        })
                        .collect(),
                }
            })
            .collect();
        CheckInput {
            dt: get("dt", 0.2),
            a_max: get("a_max", 3.0),
            r_safe: get("r_safe", 0.4),
            shape,
            start_heading: fl(&formation["start_heading"]),
            center,
            drones,
            circles,
            rects,
        }
    }
}

/// Squared distance from the origin to the segment [a, b], minimized in closed form over
/// the segment parameter s ∈ [0, 1].
fn seg_min_dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    let d = [b[0] - a[0], b[1] - a[1]];
    let dd = d[0] * d[0] + d[1] * d[1];
    let s = if dd == 0.0 {
        0.0
    } else {
        (-(a[0] * d[0] + a[1] * d[1]) / dd).clamp(0.0, 1.0)
    };
    let x = a[0] + s * d[0];
    let y = a[1] + s * d[1];
    (x * x + y * y).sqrt()
}

/// Whether segment [a, b] meets the open disc (c, r): solve |a + s(b − a) − c|² < r².
fn seg_hits_disc(a: [f64; 2], b: [f64; 2], c: [f64; 3]) -> bool {
    let f = [a[0] - c[0], a[1] - c[1]];
    let d = [b[0] - a[0], b[1] - a[1]];
    let qa = d[0] * d[0] + d[1] * d[1];
    let qb = 2.0 * (f[0] * d[0] + f[1] * d[1]);
    let qc = f[0] * f[0] + f[1] * f[1] - c[2] * c[2];
    if qc < 0.0 {
        return true;
    }
    if qa == 0.0 {
        return false;
    }
    let disc = qb * qb - 4.0 * qa * qc;
    if disc <= 0.0 {
        return false;
    }
    let sq = disc.sqrt();
    let s1 = (-qb - sq) / (2.0 * qa);
    let s2 = (-qb + sq) / (2.0 * qa);
    // The open interval (s1, s2) is inside the disc; it meets [0, 1]?
    s1 < 1.0 && s2 > 0.0
}

/// Whether segment [a, b] meets the open rectangle: separating-axis test on the box's axes
/// and the segment's normal.
fn seg_hits_open_rect(a: [f64; 2], b: [f64; 2], r: [f64; 4]) -> bool {
    let (lo, hi) = ([r[0], r[1]], [r[2], r[3]]);
    for ax in 0..2 {
        if a[ax].max(b[ax]) <= lo[ax] || a[ax].min(b[ax]) >= hi[ax] {
            return false;
        }
    }
    let n = [-(b[1] - a[1]), b[0] - a[0]];
    let corners = [
        [lo[0], lo[1]],
        [hi[0], lo[1]],
        [hi[0], hi[1]],
        [lo[0], hi[1]],
    ];
    let proj: Vec<f64> = corners
        .iter()
        .map(|c| n[0] * (c[0] - a[0]) + n[1] * (c[1] - a[1]))
        .collect();
    let (mn, mx) = proj
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
            (l.min(*v), h.max(*v))
        });
    // The segment's line is at projection 0; separated if every corner is strictly on one side
    // or touching.
    !(mn >= 0.0 || mx <= 0.0)
}

/// Every violation found, as readable lines (empty: the plan is sound).
pub fn check(inp: &CheckInput) -> Vec<String> {
    let mut bad = Vec::new();
    let n = inp.center.len();
    for d in &inp.drones {
        let tr = &d.trajectory;
        if tr.len() != n || d.corridors.len() != n {
            bad.push(format!(
                "UAV {}: {} samples, {} corridors, center {}",
                d.id,
                tr.len(),
                d.corridors.len(),
                n
            ));
            continue;
        }
        if tr[0].p != d.start || tr[n - 1].p != d.goal {
            bad.push(format!(
                "UAV {}: starts at {:?} (want {:?}), ends at {:?} (want {:?})",
                d.id,
                tr[0].p,
                d.start,
                tr[n - 1].p,
                d.goal
            ));
        }
        if tr[0].v != [0.0, 0.0] || tr[n - 1].v != [0.0, 0.0] {
            bad.push(format!("UAV {}: not at rest at start or goal", d.id));
        }
        for k in 0..n {
            if (tr[k].t - k as f64 * inp.dt).abs() > 1e-9 {
                bad.push(format!("UAV {} step {k}: t = {}", d.id, tr[k].t));
            }
            for ax in 0..2 {
                if tr[k].a[ax].abs() > inp.a_max {
                    bad.push(format!(
                        "UAV {} step {k}: |a| = {} > {}",
                        d.id,
                        tr[k].a[ax].abs(),
                        inp.a_max
                    ));
                }
            }
            if k + 1 < n {
                for ax in 0..2 {
                    let q_err = tr[k + 1].p[ax] - tr[k].p[ax] - tr[k].v[ax] * inp.dt;
                    let v_err = tr[k + 1].v[ax] - tr[k].v[ax] - tr[k].a[ax] * inp.dt;
                    if q_err.abs() > DYN_TOL || v_err.abs() > DYN_TOL {
                        bad.push(format!(
                            "UAV {} step {k}: dynamics residual q {q_err:e}, v {v_err:e}",
                            d.id
                        ));
                    }
                }
                // The segment k → k+1 lies in corridor k: both its ends do (a box is convex).
                let c = d.corridors[k];
                for end in [tr[k].p, tr[k + 1].p] {
                    if end[0] < c[0] || end[0] > c[2] || end[1] < c[1] || end[1] > c[3] {
                        bad.push(format!(
                            "UAV {} segment {k}: end {end:?} outside corridor {c:?}",
                            d.id
                        ));
                    }
                }
                for circle in &inp.circles {
                    if seg_hits_disc(tr[k].p, tr[k + 1].p, *circle) {
                        bad.push(format!(
                            "UAV {} segment {k}: enters circle {circle:?}",
                            d.id
                        ));
                    }
                }
                for rect in &inp.rects {
                    if seg_hits_open_rect(tr[k].p, tr[k + 1].p, *rect) {
                        bad.push(format!("UAV {} segment {k}: enters rect {rect:?}", d.id));
                    }
                }
            }
        }
    }
    // Pairwise distance along segments: both UAVs move linearly over [t_k, t_k+1].
    for (a, da) in inp.drones.iter().enumerate() {
        for db in &inp.drones[a + 1..] {
            let m = da.trajectory.len().min(db.trajectory.len());
            for k in 0..m.saturating_sub(1) {
                let rel = |s: usize| {
                    [
                        da.trajectory[s].p[0] - db.trajectory[s].p[0],
                        da.trajectory[s].p[1] - db.trajectory[s].p[1],
                    ]
                };
                let dist = seg_min_dist(rel(k), rel(k + 1));
                if dist < inp.r_safe {
                    bad.push(format!(
                        "UAVs {} and {} on segment {k}: {dist} m < R_safe {}",
                        da.id, db.id, inp.r_safe
                    ));
                }
            }
        }
    }
    bad
}

/// Table 2's statistics per pair, from the definitions: the reference relative vector of
/// pair (i, j) at k is R(ω_c^k − ω_s)(F_i − F_j); population mean and std over k = 0..L.
pub fn pair_stats(inp: &CheckInput) -> Vec<PairStats> {
    let mut out = Vec::new();
    let nd = inp.drones.len();
    for i in 0..nd {
        for j in i + 1..nd {
            let mut pos = Vec::new();
            let mut ang = Vec::new();
            for (k, c) in inp.center.iter().enumerate() {
                let eta = c[2] - inp.start_heading;
                let f = [
                    inp.shape[i][0] - inp.shape[j][0],
                    inp.shape[i][1] - inp.shape[j][1],
                ];
                let r = [
                    eta.cos() * f[0] - eta.sin() * f[1],
                    eta.sin() * f[0] + eta.cos() * f[1],
                ];
                let pi = inp.drones[i].trajectory[k].p;
                let pj = inp.drones[j].trajectory[k].p;
                let q = [pi[0] - pj[0], pi[1] - pj[1]];
                pos.push(((q[0] - r[0]).powi(2) + (q[1] - r[1]).powi(2)).sqrt());
                // Angle between the vectors via acos of the normalized dot product.
                let cosang = (q[0] * r[0] + q[1] * r[1])
                    / ((q[0] * q[0] + q[1] * q[1]).sqrt() * (r[0] * r[0] + r[1] * r[1]).sqrt());
                ang.push(cosang.clamp(-1.0, 1.0).acos().to_degrees());
            }
            let ms = |v: &[f64]| {
                let m = v.iter().sum::<f64>() / v.len() as f64;
                let s = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt();
                (m, s)
            };
            let (pm, ps) = ms(&pos);
            let (am, as_) = ms(&ang);
            out.push(PairStats {
                i: inp.drones[i].id,
                j: inp.drones[j].id,
                pos_mean: pm,
                pos_std: ps,
                ang_mean_deg: am,
                ang_std_deg: as_,
            });
        }
    }
    out
}

/// Per-pair position error series (for the compress-and-regroup checks).
pub fn pos_error_series(inp: &CheckInput, i: usize, j: usize) -> Vec<f64> {
    inp.center
        .iter()
        .enumerate()
        .map(|(k, c)| {
            let eta = c[2] - inp.start_heading;
            let f = [
                inp.shape[i][0] - inp.shape[j][0],
                inp.shape[i][1] - inp.shape[j][1],
            ];
            let r = [
                eta.cos() * f[0] - eta.sin() * f[1],
                eta.sin() * f[0] + eta.cos() * f[1],
            ];
            let pi = inp.drones[i].trajectory[k].p;
            let pj = inp.drones[j].trajectory[k].p;
            ((pi[0] - pj[0] - r[0]).powi(2) + (pi[1] - pj[1] - r[1]).powi(2)).sqrt()
        })
        .collect()
}

/// Compares the plan JSON's `metrics` with a recomputation; returns mismatches.
pub fn check_metrics(inp: &CheckInput, metrics: &Value) -> Vec<String> {
    let mut bad = Vec::new();
    let close = |a: f64, b: f64, tol: f64| (a - b).abs() <= tol * (1.0 + b.abs());
    let stats = pair_stats(inp);
    let pairs = metrics["pairs"].as_array().cloned().unwrap_or_default();
    if pairs.len() != stats.len() {
        bad.push(format!(
            "{} pairs reported, {} expected",
            pairs.len(),
            stats.len()
        ));
    }
    for (p, s) in pairs.iter().zip(&stats) {
        let got = |k: &str| p[k].as_f64().unwrap_or(f64::NAN);
        if p["i"].as_u64() != Some(s.i) || p["j"].as_u64() != Some(s.j) {
            bad.push(format!("pair ({}, {}) reported as {p}", s.i, s.j));
        }
        for (key, want, tol) in [
            ("pos_err_mean", s.pos_mean, 1e-9),
            ("pos_err_std", s.pos_std, 1e-9),
            // acos loses precision near 0°; 1e-6 degrees is far below any table digit.
            ("ang_err_mean_deg", s.ang_mean_deg, 1e-6),
            ("ang_err_std_deg", s.ang_std_deg, 1e-6),
        ] {
            if !close(got(key), want, tol) {
                bad.push(format!(
                    "pair {}-{} {key}: reported {} vs {want}",
                    s.i,
                    s.j,
                    got(key)
                ));
            }
        }
    }
    // Separation and peak acceleration.
    let mut min_sep = f64::INFINITY;
    for (a, da) in inp.drones.iter().enumerate() {
        for db in &inp.drones[a + 1..] {
            for k in 0..da.trajectory.len() - 1 {
                let rel = |s: usize| {
                    [
                        da.trajectory[s].p[0] - db.trajectory[s].p[0],
                        da.trajectory[s].p[1] - db.trajectory[s].p[1],
                    ]
                };
                min_sep = min_sep.min(seg_min_dist(rel(k), rel(k + 1)));
            }
        }
    }
    if inp.drones.len() > 1
        && !close(
            metrics["min_separation"].as_f64().unwrap_or(f64::NAN),
            min_sep,
            1e-9,
        )
    {
        bad.push(format!(
            "min_separation {} vs {min_sep}",
            metrics["min_separation"]
        ));
    }
    let max_a = inp
        .drones
        .iter()
        .flat_map(|d| d.trajectory.iter())
        .flat_map(|s| [s.a[0].abs(), s.a[1].abs()])
        .fold(0.0, f64::max);
    if !close(
        metrics["max_abs_accel"].as_f64().unwrap_or(f64::NAN),
        max_a,
        1e-12,
    ) {
        bad.push(format!(
            "max_abs_accel {} vs {max_a}",
            metrics["max_abs_accel"]
        ));
    }
    // Obstacle clearance by dense sampling along each segment: a lower-precision but
    // independent estimate; the reported exact value must be ≤ it and close to it.
    let mut clear = f64::INFINITY;
    for d in &inp.drones {
        for w in d.trajectory.windows(2) {
            for s in 0..=20 {
                let u = s as f64 / 20.0;
                let p = [
                    w[0].p[0] + u * (w[1].p[0] - w[0].p[0]),
                    w[0].p[1] + u * (w[1].p[1] - w[0].p[1]),
                ];
                for c in &inp.circles {
                    clear =
                        clear.min(((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2)).sqrt() - c[2]);
                }
                for r in &inp.rects {
                    let dx = (r[0] - p[0]).max(p[0] - r[2]);
                    let dy = (r[1] - p[1]).max(p[1] - r[3]);
                    let sd = if dx <= 0.0 && dy <= 0.0 {
                        dx.max(dy)
                    } else {
                        (dx.max(0.0).powi(2) + dy.max(0.0).powi(2)).sqrt()
                    };
                    clear = clear.min(sd);
                }
            }
        }
    }
    if clear.is_finite() {
        let rep = metrics["min_obstacle_clearance"]
            .as_f64()
            .unwrap_or(f64::NAN);
        let seg_len_max = inp
            .drones
            .iter()
            .flat_map(|d| d.trajectory.windows(2))
            .map(|w| ((w[1].p[0] - w[0].p[0]).powi(2) + (w[1].p[1] - w[0].p[1]).powi(2)).sqrt())
            .fold(0.0, f64::max);
        if !(rep <= clear + 1e-9 && rep >= clear - seg_len_max / 20.0 - 1e-9) {
            bad.push(format!("min_obstacle_clearance {rep} vs sampled {clear}"));
        }
        if rep < 0.0 {
            bad.push(format!("min_obstacle_clearance {rep} < 0"));
        }
    }
    bad
}
