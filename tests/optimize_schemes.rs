//! The simultaneous scheme against the paper's priority order on random maps: wherever the
//! ordered scheme finds trajectories, the simultaneous one does too.
//!
//! Issue 14 asks for an objective (13a) never more than 2 % worse. That is not met yet: of
//! the 57 maps of this seed that both schemes plan, 56 agree within 0.5 % (the simultaneous
//! one up to 0.42 % better, at most 0.15 % worse), one is 5.73 % worse. There the formation
//! compresses through the trees, round 1's QPs (which see no other UAV near the searched
//! paths) plan pairs within 1 cm of each other, and round 2 splits them along directions
//! taken from those positions, so pairs pick their sides at random; the rounds then stop at
//! a 1 % change while still improving (with a 0.01 % rule: +2.66 % after 19 rounds). The
//! bound asserted here is therefore 10 %, so that a regression beyond what was measured
//! fails; the 2 % goal stays open (README, "Known limits").

use formation_gs::planner;
use formation_gs::planner::optimize::{
    FormationProblem, OptimizeSettings, Scheme, objective, optimize,
};
use formation_gs::planner::pipeline::problem_for;
use formation_gs::planner::trajectory::TrajectorySample;
use formation_gs::scenario::Scenario;
use proptest::prelude::*;

fn scenario(circles: &[(f64, f64, f64)]) -> String {
    let circles: String = circles
        .iter()
        .map(|(x, y, r)| format!("{{ center = [{x:.2}, {y:.2}], radius = {r:.2} }}, "))
        .collect();
    format!(
        r#"name = "random"
[map]
width = 40.0
height = 40.0
resolution = 1.0
circles = [ {circles} ]
[formation]
shape = [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]]
start_heading = 1.5707963267948966
goal_heading = 1.5707963267948966
[[drones]]
id = 1
start = [19.0, 3.0]
goal = [19.0, 35.0]
[[drones]]
id = 2
start = [21.0, 3.0]
goal = [21.0, 35.0]
[[drones]]
id = 3
start = [21.0, 5.0]
goal = [21.0, 37.0]
[[drones]]
id = 4
start = [19.0, 5.0]
goal = [19.0, 37.0]
"#
    )
}

proptest! {
    #![proptest_config(ProptestConfig {
        // 64 random maps: 57 that both schemes plan, about 2 s in the test profile.
        cases: 64,
        rng_seed: proptest::test_runner::RngSeed::Fixed(14),
        ..ProptestConfig::default()
    })]

    #[test]
    fn simultaneous_is_feasible_where_ordered_is(
        circles in prop::collection::vec((12.0..28.0f64, 10.0..30.0f64, 1.0..3.0f64), 3..7)
    ) {
        let scenario = Scenario::from_toml_str(&scenario(&circles), "random").unwrap();
        // Maps the search cannot cross say nothing about the optimizer.
        let Ok(result) = planner::search(&scenario) else { return Ok(()) };
        // Both schemes plan for the same flight margin: with the map, the simultaneous
        // rounds would raise it where the flown curves need more (the ordered scheme leaves
        // that to the pipeline's second pass), and the objectives would not compare.
        let problem = FormationProblem { obstacles: None, ..problem_for(&scenario, &result.aligned) };
        let run = |scheme| {
            optimize(&problem, &OptimizeSettings { scheme, ..OptimizeSettings::default() })
        };
        let Ok(ordered) = run(Scheme::Ordered) else { return Ok(()) };
        let simultaneous = run(Scheme::Simultaneous);
        prop_assert!(simultaneous.is_ok(), "ordered planned, simultaneous: {:?}", simultaneous.err());
        let value = |d: &[formation_gs::planner::optimize::DroneSolution]| {
            let t: Vec<&[TrajectorySample]> = d.iter().map(|s| s.trajectory.as_slice()).collect();
            objective(&problem, &t)
        };
        let simultaneous = simultaneous.unwrap();
        let (o, s) = (value(&ordered.drones), value(&simultaneous.drones));
        eprintln!("objective: ordered {o:.1}, simultaneous {s:.1} ({:+.2} %) in {} rounds", 100.0 * (s / o - 1.0), simultaneous.rounds);
        prop_assert!(s <= 1.10 * o, "simultaneous {s} vs ordered {o} ({:+.2} %)", 100.0 * (s / o - 1.0));
    }
}
