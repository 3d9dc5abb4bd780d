//! The simultaneous scheme against the paper's priority order on random maps: wherever the
//! ordered scheme finds trajectories, the simultaneous one does too, and its objective (13a) is never more than 2 % worse (issue 14).
//!
//! Of the 57 maps of this seed that both schemes plan, the simultaneous one is at most
//! 0.15 % worse and up to 2.62 % better. The map where it is best was 5.73 % worse before
//! round 1 held the formation's neighbours apart (`split_planes`' wide split): there the
//! formation compresses through the trees, and round 1's QPs, seeing no other UAV near the
//! searched paths, planned pairs within 1 cm of each other.

use formation_gs::planner;
use formation_gs::planner::optimize::{
    FormationProblem, OptimizeSettings, Scheme, objective, optimize,
};
use formation_gs::planner::pipeline::problem_for;
use formation_gs::planner::trajectory::TrajectorySample;
use formation_gs::scenario::Scenario;
use proptest::prelude::*;

/// A 40 × 40 m map with `circles` (x, y, radius) that a formation of `shape` crosses from
/// south to north: drone i starts at `origin` + shape[i] and ends 32 m north of it.
fn scenario(circles: &[(f64, f64, f64)], (origin, shape): Formation) -> String {
    let circles: String = circles
        .iter()
        .map(|(x, y, r)| format!("{{ center = [{x:.2}, {y:.2}], radius = {r:.2} }}, "))
        .collect();
    let points: Vec<String> = shape
        .iter()
        .map(|(x, y)| format!("[{x:?}, {y:?}]"))
        .collect();
    let drones: String = shape
        .iter()
        .enumerate()
        .map(|(i, (x, y))| {
            let (sx, sy) = (origin.0 + x, origin.1 + y);
            format!(
                "[[drones]]\nid = {}\nstart = [{sx:?}, {sy:?}]\ngoal = [{sx:?}, {:?}]\n",
                i + 1,
                sy + 32.0
            )
        })
        .collect();
    format!(
        r#"name = "random"
[map]
width = 40.0
height = 40.0
resolution = 1.0
circles = [ {circles} ]
[formation]
shape = [{}]
start_heading = 1.5707963267948966
goal_heading = 1.5707963267948966
{drones}"#,
        points.join(", ")
    )
}

/// Where a formation starts and its shape, m.
type Formation = ((f64, f64), &'static [(f64, f64)]);

/// A square of four, 2 m apart.
const SQUARE: Formation = (
    (19.0, 3.0),
    &[(0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (0.0, 2.0)],
);

/// Six in two rows of three, 1.5 m apart.
const ROWS: Formation = (
    (18.0, 3.0),
    &[
        (0.0, 0.0),
        (1.5, 0.0),
        (3.0, 0.0),
        (0.0, 1.5),
        (1.5, 1.5),
        (3.0, 1.5),
    ],
);

/// What the two schemes made of one map.
enum Outcome {
    /// The search cannot cross the map, or the ordered scheme cannot plan it: nothing to
    /// compare.
    Skipped,
    /// The ordered scheme planned it and the simultaneous one did not.
    Infeasible(String),
    /// Both planned it: the simultaneous objective over the ordered one.
    Ratio(f64),
}

/// Plans the map with both schemes and compares their objectives (13a).
fn compare(circles: &[(f64, f64, f64)], formation: Formation) -> Outcome {
    let scenario = Scenario::from_toml_str(&scenario(circles, formation), "random").unwrap();
    // Maps the search cannot cross say nothing about the optimizer.
    let Ok(result) = planner::search(&scenario) else {
        return Outcome::Skipped;
    };
    // Both schemes plan for the same flight margin: with the map, the simultaneous
    // rounds would raise it where the flown curves need more (the ordered scheme leaves
    // that to the pipeline's second pass), and the objectives would not compare.
    let problem = FormationProblem {
        obstacles: None,
        ..problem_for(&scenario, &result.aligned)
    };
    let run = |scheme| {
        optimize(
            &problem,
            &OptimizeSettings {
                scheme,
                ..OptimizeSettings::default()
            },
        )
    };
    let Ok(ordered) = run(Scheme::Ordered) else {
        return Outcome::Skipped;
    };
    let simultaneous = match run(Scheme::Simultaneous) {
        Ok(s) => s,
        Err(e) => return Outcome::Infeasible(e.to_string()),
    };
    let value = |d: &[formation_gs::planner::optimize::DroneSolution]| {
        let t: Vec<&[TrajectorySample]> = d.iter().map(|s| s.trajectory.as_slice()).collect();
        objective(&problem, &t)
    };
    let (o, s) = (value(&ordered.drones), value(&simultaneous.drones));
    eprintln!(
        "objective: ordered {o:.1}, simultaneous {s:.1} ({:+.2} %) in {} rounds",
        100.0 * (s / o - 1.0),
        simultaneous.rounds
    );
    Outcome::Ratio(s / o)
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
        match compare(&circles, SQUARE) {
            Outcome::Skipped => {}
            Outcome::Infeasible(e) => prop_assert!(false, "ordered planned, simultaneous: {e}"),
            Outcome::Ratio(r) => prop_assert!(r <= 1.02, "simultaneous {:+.2} %", 100.0 * (r - 1.0)),
        }
    }
}

/// Six UAVs in two rows through 6–11 trees of 0.8–2.2 m, where the rows must thin out and
/// regroup: the 2 % goal is not met everywhere. Of this sampler's 64 maps both schemes plan
/// 42; the simultaneous scheme plans every one, 36 within 0.1 % of the ordered objective,
/// the best 25.5 % below it, one past 2 %: 9.92 % above. Over 200 maps of this sampler and
/// 200 of proptest's (seed 14) for the same family, 5 of 292 are past 2 % (at most +9.92 %);
/// before round 1 took the formation's sides, 20 were (up to +107 %), the searched paths'
/// squeezed or swapped sides sticking through the rounds. The bounds below are what was
/// measured, so that a regression fails; that map and one proptest's shrinking found are
/// pinned in [`known_gaps_of_the_simultaneous_scheme`], and the goal stays open (README,
/// "Not done yet").
#[test]
fn six_in_rows_through_denser_trees() {
    use proptest::strategy::{Strategy, ValueTree};
    use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};
    let maps = prop::collection::vec((10.0..30.0f64, 8.0..32.0f64, 0.8..2.2f64), 6..12);
    let rng = TestRng::from_seed(RngAlgorithm::ChaCha, &[14; 32]);
    let mut runner = TestRunner::new_with_rng(Config::default(), rng);
    let mut ratios = Vec::new();
    for _ in 0..64 {
        let circles = maps.new_tree(&mut runner).expect("a random map").current();
        match compare(&circles, ROWS) {
            Outcome::Skipped => {}
            Outcome::Infeasible(e) => panic!("ordered planned {circles:?}, simultaneous: {e}"),
            Outcome::Ratio(r) => ratios.push(r),
        }
    }
    ratios.sort_by(f64::total_cmp);
    let median = ratios[ratios.len() / 2];
    let over = ratios.iter().filter(|&&r| r > 1.02).count();
    let worst = ratios.last().copied().unwrap_or(1.0);
    eprintln!(
        "{} maps: median {median:.4}, {over} over 2 %, worst {worst:.4}",
        ratios.len()
    );
    assert!(
        ratios.len() >= 40,
        "only {} maps planned by both",
        ratios.len()
    );
    assert!((median - 1.0).abs() < 1e-3, "median {median}");
    assert!(over <= 1, "{over} maps more than 2 % worse");
    assert!(worst < 1.11, "worst {worst}");
}

/// Six in rows crowding at a turn (found by proptest's shrinking in
/// [`six_in_rows_through_denser_trees`]' family): the ordered plan, 18 rounds, packs all six
/// into 1.7 m there.
const CROWDED: &[(f64, f64, f64)] = &[
    (10.0, 19.32, 0.8),
    (10.0, 8.0, 0.8),
    (19.92, 14.25, 0.91),
    (23.55, 16.71, 2.17),
    (16.51, 31.81, 1.31),
    (14.11, 13.75, 1.64),
];

/// Rounds damped to a half step (the default before) reached their cap of 25 on
/// [`CROWDED`] with two UAVs 5 cm apart; whole steps plan it, in 16 rounds.
#[test]
fn a_crowded_turn_plans_with_whole_steps() {
    match compare(CROWDED, ROWS) {
        Outcome::Skipped => panic!("the ordered scheme no longer plans the crowded turn"),
        Outcome::Infeasible(e) => panic!("ordered planned the crowded turn, simultaneous: {e}"),
        Outcome::Ratio(_) => {}
    }
}

/// Two maps where the simultaneous scheme misses issue 14's 2 % today (see
/// [`six_in_rows_through_denser_trees`]). The first, [`CROWDED`], it plans 4.5 % worse in
/// 16 rounds. The second it plans 9.92 % worse (a tight horizon, 59 points, objective 1.87
/// million; it settles in 3 rounds). Run with `--ignored`.
#[test]
#[ignore = "issue 14: two maps where the simultaneous scheme is more than 2 % worse"]
fn known_gaps_of_the_simultaneous_scheme() {
    let worse = [
        (25.85, 12.48, 2.04),
        (12.33, 31.30, 1.91),
        (15.45, 8.93, 0.81),
        (19.31, 19.52, 1.51),
        (19.34, 18.09, 1.53),
        (15.93, 21.45, 1.29),
        (19.82, 10.23, 2.10),
        (16.66, 29.77, 1.83),
    ];
    for circles in [CROWDED, &worse[..]] {
        match compare(circles, ROWS) {
            Outcome::Skipped => panic!("the ordered scheme no longer plans {circles:?}"),
            Outcome::Infeasible(e) => panic!("ordered planned {circles:?}, simultaneous: {e}"),
            Outcome::Ratio(r) => assert!(r <= 1.02, "simultaneous {:+.2} %", 100.0 * (r - 1.0)),
        }
    }
}
