//! The optimizer on hand-made problems (no search stage): an open field with a turn, a
//! corridor too narrow for two abreast, and infeasible inputs. Every result goes through the
//! independent checker.

mod optimize_support;

use formation_gs::planner::geometry::{CenterPose, Rect, Vec2, rotation};
use formation_gs::planner::optimize::{
    DroneProblem, FormationProblem, OptimizeError, OptimizeSettings, Scheme, Violation, optimize,
};
use formation_gs::scenario::Weights;
use optimize_support::{CheckDrone, CheckInput, Sample, check, pair_stats};

/// A formation flying a straight line from `from` to `to` while turning from ω_s to ω_g,
/// with every corridor given by `corridor(k, position)`.
fn straight_problem(
    samples: usize,
    from: Vec2,
    to: Vec2,
    headings: (f64, f64),
    shape: &[Vec2],
    corridor: impl Fn(usize, Vec2) -> Rect,
) -> FormationProblem {
    let last = samples - 1;
    let center: Vec<CenterPose> = (0..samples)
        .map(|k| {
            // Smoothstep in time so the reference itself starts and ends at rest.
            let u = k as f64 / last as f64;
            let s = u * u * (3.0 - 2.0 * u);
            let p = from + (to - from) * s;
            CenterPose {
                x: p.x,
                y: p.y,
                heading: headings.0 + (headings.1 - headings.0) * s,
            }
        })
        .collect();
    let f_c = shape.iter().sum::<Vec2>() / shape.len() as f64;
    let drones = shape
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let at = |k: usize| {
                let c = &center[k];
                c.position() + rotation(c.heading - headings.0) * (f - f_c)
            };
            let path: Vec<Vec2> = (0..samples).map(at).collect();
            DroneProblem {
                id: i as u32 + 1,
                start: at(0),
                goal: at(last),
                corridors: path
                    .iter()
                    .enumerate()
                    .map(|(k, p)| corridor(k, *p))
                    .collect(),
                path,
            }
        })
        .collect();
    FormationProblem {
        dt: 0.2,
        a_max: 3.0,
        r_safe: 0.4,
        flight_margin: 0.0,
        weights: Weights::default(),
        shape: shape.to_vec(),
        start_heading: headings.0,
        center,
        drones,
        obstacles: None,
    }
}

fn square() -> Vec<Vec2> {
    vec![
        Vec2::new(0.0, 0.0),
        Vec2::new(2.0, 0.0),
        Vec2::new(2.0, 2.0),
        Vec2::new(0.0, 2.0),
    ]
}

fn to_check(
    p: &FormationProblem,
    sol: &[formation_gs::planner::optimize::DroneSolution],
) -> CheckInput {
    CheckInput {
        dt: p.dt,
        a_max: p.a_max,
        r_safe: p.r_safe,
        shape: p.shape.iter().map(|v| [v.x, v.y]).collect(),
        start_heading: p.start_heading,
        center: p.center.iter().map(|c| [c.x, c.y, c.heading]).collect(),
        drones: p
            .drones
            .iter()
            .zip(sol)
            .map(|(d, s)| CheckDrone {
                id: d.id as u64,
                start: [d.start.x, d.start.y],
                goal: [d.goal.x, d.goal.y],
                corridors: d
                    .corridors
                    .iter()
                    .map(|r| [r.min.x, r.min.y, r.max.x, r.max.y])
                    .collect(),
                trajectory: s
                    .trajectory
                    .iter()
                    .map(|t| Sample {
                        t: t.t,
                        p: t.p,
                        v: t.v,
                        a: t.a,
                    })
                    .collect(),
            })
            .collect(),
        circles: vec![],
        rects: vec![],
    }
}

#[test]
fn open_field_turn_tracks_the_formation() {
    let whole = Rect::new(Vec2::new(0.0, 0.0), Vec2::new(40.0, 30.0));
    let p = straight_problem(
        101,
        Vec2::new(5.0, 10.0),
        Vec2::new(30.0, 20.0),
        (std::f64::consts::FRAC_PI_2, std::f64::consts::PI),
        &square(),
        |_, _| whole,
    );
    for scheme in [Scheme::Ordered, Scheme::Simultaneous] {
        let settings = OptimizeSettings {
            scheme,
            ..OptimizeSettings::default()
        };
        let out = optimize(&p, &settings).unwrap();
        let sol = &out.drones;
        let inp = to_check(&p, sol);
        let bad = check(&inp);
        assert!(bad.is_empty(), "{scheme:?}: {bad:#?}");
        // The reference is itself feasible here, so the formation is held closely.
        for s in pair_stats(&inp) {
            assert!(s.pos_mean < 0.05, "{scheme:?}: {s:?}");
            assert!(s.ang_mean_deg < 1.5, "{scheme:?}: {s:?}");
        }
        // Nothing to convexify in open space: in priority order every UAV needs one solve;
        // simultaneously, a few rounds while the neighbour terms settle.
        let most = sol.iter().map(|s| s.report.scp_iterations).max().unwrap();
        match scheme {
            Scheme::Ordered => assert_eq!(most, 1, "{:?}", out),
            Scheme::Simultaneous => assert!(out.rounds <= 4, "{} rounds", out.rounds),
        }
    }
}

#[test]
fn single_file_through_a_slot_keeps_separation_along_segments() {
    // Two UAVs abreast (across y); in the middle the corridor is a slot 0.3 m tall, narrower
    // than R_safe, so they must pass one after the other.
    let shape = vec![Vec2::new(0.0, 0.0), Vec2::new(0.0, 2.0)];
    let wide = Rect::new(Vec2::new(0.0, 0.0), Vec2::new(40.0, 20.0));
    let slot = Rect::new(Vec2::new(0.0, 9.85), Vec2::new(40.0, 10.15));
    let p = straight_problem(
        121,
        Vec2::new(5.0, 10.0),
        Vec2::new(35.0, 10.0),
        (0.0, 0.0),
        &shape,
        |_, pos| {
            if (15.0..25.0).contains(&pos.x) {
                slot
            } else {
                wide
            }
        },
    );
    // The reference paths (abreast) leave the slot; corridors must contain path points, so
    // pull the paths into the slot where it applies.
    let mut p = p;
    for d in &mut p.drones {
        for (k, c) in d.corridors.iter().enumerate() {
            if *c == slot {
                d.path[k].y = 10.0;
            }
        }
    }
    for scheme in [Scheme::Ordered, Scheme::Simultaneous] {
        let settings = OptimizeSettings {
            scheme,
            ..OptimizeSettings::default()
        };
        let out = optimize(&p, &settings).unwrap();
        let bad = check(&to_check(&p, &out.drones));
        assert!(bad.is_empty(), "{scheme:?}: {bad:#?}");
        assert!(out.rounds > 1, "{scheme:?}");
    }
}

#[test]
fn acceleration_far_too_small_names_the_constraint() {
    let whole = Rect::new(Vec2::new(0.0, 0.0), Vec2::new(40.0, 30.0));
    let mut p = straight_problem(
        41,
        Vec2::new(5.0, 10.0),
        Vec2::new(30.0, 10.0),
        (0.0, 0.0),
        &square(),
        |_, _| whole,
    );
    p.a_max = 0.05;
    let err = optimize(&p, &OptimizeSettings::default()).unwrap_err();
    let msg = err.to_string();
    assert!(
        matches!(
            err,
            OptimizeError::Infeasible {
                id: 1,
                violation: Violation::Acceleration { .. },
                ..
            }
        ),
        "{msg}"
    );
    assert!(
        msg.contains("UAV 1") && msg.contains("step") && msg.contains("acceleration"),
        "{msg}"
    );
    assert!(err.horizon_may_help());
}

#[test]
fn slot_too_narrow_with_no_time_to_reorder_is_a_separation_error() {
    // Two UAVs abreast must be in a 0.3 m slot at the same instants for the whole flight:
    // no ordering exists.
    let shape = vec![Vec2::new(0.0, 0.0), Vec2::new(0.0, 2.0)];
    let slot = Rect::new(Vec2::new(0.0, 9.85), Vec2::new(40.0, 10.15));
    let mut p = straight_problem(
        61,
        Vec2::new(5.0, 10.0),
        Vec2::new(35.0, 10.0),
        (0.0, 0.0),
        &shape,
        |_, _| slot,
    );
    // Both start and end at the same x: one must overtake the other inside the slot.
    p.drones[0].start = Vec2::new(5.0, 9.9);
    p.drones[0].goal = Vec2::new(35.0, 9.9);
    p.drones[1].start = Vec2::new(5.5, 10.1);
    p.drones[1].goal = Vec2::new(34.5, 10.1);
    for d in &mut p.drones {
        d.path = d.path.iter().map(|q| Vec2::new(q.x, 10.0)).collect();
    }
    let err = optimize(&p, &OptimizeSettings::default()).unwrap_err();
    let msg = err.to_string();
    assert!(
        matches!(
            err,
            OptimizeError::Infeasible {
                id: 2,
                violation: Violation::Separation { other: 1, .. },
                ..
            }
        ),
        "{msg}"
    );
}

#[test]
fn disjoint_corridors_are_reported_with_their_step() {
    let a = Rect::new(Vec2::new(0.0, 0.0), Vec2::new(20.0, 30.0));
    let b = Rect::new(Vec2::new(21.0, 0.0), Vec2::new(40.0, 30.0));
    let p = straight_problem(
        41,
        Vec2::new(5.0, 10.0),
        Vec2::new(30.0, 10.0),
        (0.0, 0.0),
        &square(),
        |_, pos| if pos.x < 20.5 { a } else { b },
    );
    let err = optimize(&p, &OptimizeSettings::default()).unwrap_err();
    assert!(
        matches!(
            err,
            OptimizeError::Infeasible {
                id: 1,
                violation: Violation::CorridorGap,
                ..
            }
        ),
        "{err}"
    );
}
