//! What is flown is what is checked: the reference a drone flies through its planned samples
//! (the clamped cubic spline of `planner::reference`) keeps the safe distance from obstacles
//! and R_safe from every other drone, on every shipped paper-size scenario. The plan proves
//! it (`metrics.flown`: each segment's clearance and each pair's distance less the spline's
//! deviation bound); this test checks that proof against the curve itself, sampled densely
//! against the exact obstacles.

use formation_gs::planner;
use formation_gs::planner::clearance::segment_clearance;
use formation_gs::planner::geometry::{Vec2, segment_closest_to_origin, vec2};
use formation_gs::planner::reference::{FlightProfile, Reference};
use formation_gs::scenario::Scenario;

/// Points of each flown curve per planned interval.
const PER_INTERVAL: usize = 16;

#[test]
fn the_flown_reference_keeps_the_safe_distance_and_r_safe() {
    for name in [
        "narrow-aisle",
        "circumvent",
        "lab-square",
        "wide-turns",
        "sparse-forest",
    ] {
        let scenario = Scenario::load(format!(
            "{}/config/scenarios/{name}.toml",
            env!("CARGO_MANIFEST_DIR")
        ))
        .unwrap();
        let plan = planner::plan(&scenario).unwrap();
        let params = &scenario.planner;
        let bound = plan.metrics.as_ref().unwrap().flown.unwrap();
        assert!(
            bound.min_clearance >= params.safe_distance,
            "{name}: proven clearance {bound:?}"
        );
        assert!(
            bound.min_separation >= params.r_safe,
            "{name}: proven separation {bound:?}"
        );
        let profile = FlightProfile::default();
        let refs: Vec<Reference> = plan
            .drones
            .iter()
            .map(|d| Reference::new(&d.trajectory, profile).unwrap())
            .collect();
        // The flown curves, densely, over the planned part of the flight.
        let (t0, t1) = (refs[0].formation_start(), refs[0].formation_end());
        let n = plan.horizon() * PER_INTERVAL;
        let curves: Vec<Vec<Vec2>> = refs
            .iter()
            .map(|r| {
                (0..=n)
                    .map(|s| {
                        let p = r.sample(t0 + (t1 - t0) * s as f64 / n as f64).position;
                        Vec2::new(p.x, p.y)
                    })
                    .collect()
            })
            .collect();
        let mut clearance = f64::INFINITY;
        for c in &curves {
            for w in c.windows(2) {
                clearance = clearance.min(segment_clearance(w[0], w[1], &plan.map));
            }
        }
        let mut separation = f64::INFINITY;
        for i in 0..curves.len() {
            for j in i + 1..curves.len() {
                for s in 0..n {
                    let d = segment_closest_to_origin(
                        curves[i][s] - curves[j][s],
                        curves[i][s + 1] - curves[j][s + 1],
                    );
                    separation = separation.min(d.norm());
                }
            }
        }
        // The dense polyline through the curve is within a hair of the curve itself.
        let hair = 1e-3;
        eprintln!(
            "{name}: flown clearance {clearance:.4} m (proven ≥ {:.4}), separation {separation:.4} m (proven ≥ {:.4}), max deviation {:.4} m, margin {:.4} m",
            bound.min_clearance, bound.min_separation, bound.max_deviation, bound.margin
        );
        assert!(
            clearance >= bound.min_clearance - hair,
            "{name}: {clearance}"
        );
        assert!(
            separation >= bound.min_separation - hair,
            "{name}: {separation}"
        );
        assert!(
            clearance >= params.safe_distance - hair,
            "{name}: {clearance}"
        );
        assert!(separation >= params.r_safe - hair, "{name}: {separation}");
        // The planned samples are where the curve passes at their instants.
        for (d, r) in plan.drones.iter().zip(&refs) {
            for s in &d.trajectory {
                let p = r.sample(r.flight_time_of(s.t)).position;
                assert!((Vec2::new(p.x, p.y) - vec2(s.p)).norm() < 1e-9);
            }
        }
    }
}
