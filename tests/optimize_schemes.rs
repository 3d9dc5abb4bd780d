//! The simultaneous scheme against the paper's priority order on random maps. Issue 14 asks
//! that wherever the ordered scheme finds trajectories the simultaneous one does too, with an
//! objective (13a) never more than 2 % worse. The first holds on every map measured; the
//! second too on every map measured: over 800 maps of the two families below (200 of each
//! sampler, 200 of each of proptest's; [`the_scheme_comparison_over_800_maps`]), 657 that
//! both schemes plan, 594 are within 0.1 %, 20 more than 2 % better (up to 42.0 %), none
//! more than 2 % worse (the worst +0.74 %), and so on three more seeds' 800 maps (1934 that
//! both plan). Both schemes stop at fixed points of their iterations, and the simultaneous
//! rounds have more of them: a pair's side sticks from round 1 on, so the rounds start from
//! where each UAV would fly alone (the free round,
//! [`the_free_round_finds_where_the_uavs_meet`]; without it 4 were past 2 %, up to
//! 16.3 %), and round 1 keeps the side each pair passes on there unless they nearly collide
//! ([`the_maps_where_round_1_took_the_formations_sides`]; with the formation's sides 2 were
//! past 2 %, up to 2.6 %); and where both UAVs of a pair press on their dividing line, any
//! place of the line is one, so the joint stage solves such UAVs together and moves the line
//! ([`the_joint_stage_moves_a_pressed_line`]; without it 4 were past 2 %, up to 11.5 %).
//! Started from the ordered plan, the rounds keep it ([`the_rounds_keep_the_ordered_plan`]).
//!
//! Of the 57 maps of this seed that both schemes plan, the simultaneous one is at most
//! 0.15 % worse and up to 2.57 % better. Round 1 holds the formation's neighbours apart
//! (`split_planes`' wide split): without it, where the formation compresses through the
//! trees, round 1's QPs, seeing no other UAV near where they start, planned pairs within
//! 1 cm of each other (a map of these 5.73 % worse).

use formation_gs::planner;
use formation_gs::planner::geometry::Vec2;
use formation_gs::planner::optimize::{
    DroneSolution, FormationProblem, OptimizeSettings, Scheme, objective, optimize,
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
    /// Both planned it: the simultaneous objective over the ordered one, and the
    /// simultaneous scheme's rounds (its free round counted).
    Ratio(f64, u32),
}

/// Where the simultaneous rounds start.
#[derive(Clone, Copy)]
enum Start {
    /// From the searched paths, as a plan does.
    Searched,
    /// From the ordered scheme's plan, keeping its sides
    /// ([`OptimizeSettings::keep_sides`]).
    Ordered,
}

/// Plans the map with both schemes and compares their objectives (13a).
fn compare(circles: &[(f64, f64, f64)], formation: Formation, start: Start) -> Outcome {
    compare_with(circles, formation, start, OptimizeSettings::default())
}

/// [`compare`] with the simultaneous scheme's `settings` (`keep_sides` set by `start`).
fn compare_with(
    circles: &[(f64, f64, f64)],
    formation: Formation,
    start: Start,
    settings: OptimizeSettings,
) -> Outcome {
    let scenario = Scenario::from_toml_str(&scenario(circles, formation), "random").unwrap();
    // Maps the search cannot cross say nothing about the optimizer.
    let Ok(result) = planner::search(&scenario) else {
        return Outcome::Skipped;
    };
    // Both schemes plan for the same flight margin: with the map, the simultaneous
    // rounds would raise it where the flown curves need more (the ordered scheme leaves
    // that to the pipeline's second pass), and the objectives would not compare.
    let mut problem = FormationProblem {
        obstacles: None,
        ..problem_for(&scenario, &result.aligned)
    };
    let ordered_settings = OptimizeSettings {
        scheme: Scheme::Ordered,
        ..OptimizeSettings::default()
    };
    let Ok(ordered) = optimize(&problem, &ordered_settings) else {
        return Outcome::Skipped;
    };
    let o = value(&problem, &ordered.drones);
    if let Start::Ordered = start {
        for (drone, plan) in problem.drones.iter_mut().zip(&ordered.drones) {
            drone.path = plan.trajectory.iter().map(|t| Vec2::from(t.p)).collect();
        }
    }
    let settings = OptimizeSettings {
        keep_sides: matches!(start, Start::Ordered),
        ..settings
    };
    let simultaneous = match optimize(&problem, &settings) {
        Ok(s) => s,
        Err(e) => return Outcome::Infeasible(e.to_string()),
    };
    let s = value(&problem, &simultaneous.drones);
    eprintln!(
        "objective: ordered {o:.1}, simultaneous {s:.1} ({:+.2} %) in {} rounds, {} UAVs joined",
        100.0 * (s / o - 1.0),
        simultaneous.rounds,
        simultaneous.joined
    );
    Outcome::Ratio(s / o, simultaneous.rounds)
}

/// The objective (13a) of a plan.
fn value(problem: &FormationProblem, drones: &[DroneSolution]) -> f64 {
    let t: Vec<&[TrajectorySample]> = drones.iter().map(|s| s.trajectory.as_slice()).collect();
    objective(problem, &t)
}

/// The square family's trees: 3–6 of 1–3 m in the middle of the map.
fn square_trees() -> impl Strategy<Value = Vec<(f64, f64, f64)>> {
    prop::collection::vec((12.0..28.0f64, 10.0..30.0f64, 1.0..3.0f64), 3..7)
}

/// The six-in-rows family's trees: 6–11 of 0.8–2.2 m.
fn row_trees() -> impl Strategy<Value = Vec<(f64, f64, f64)>> {
    prop::collection::vec((10.0..30.0f64, 8.0..32.0f64, 0.8..2.2f64), 6..12)
}

/// The seed of the sampled maps and of proptest's draws.
const SEED: u8 = 14;

/// The first `n` maps proptest draws from `trees` with `seed`, as the `proptest!` tests
/// below do with [`SEED`] (the first 64 are [`simultaneous_is_feasible_where_ordered_is`]'
/// for the square).
fn drawn(
    trees: impl Strategy<Value = Vec<(f64, f64, f64)>>,
    n: u32,
    seed: u8,
) -> Vec<Vec<(f64, f64, f64)>> {
    use proptest::test_runner::{Config, RngSeed, TestRunner};
    let maps = std::sync::Mutex::new(Vec::new());
    let mut runner = TestRunner::new(Config {
        cases: n,
        rng_seed: RngSeed::Fixed(seed.into()),
        failure_persistence: None,
        ..Config::default()
    });
    runner
        .run(&trees, |circles| {
            maps.lock().expect("no panic while drawing").push(circles);
            Ok(())
        })
        .expect("drawing maps cannot fail");
    maps.into_inner().expect("no panic while drawing")
}

/// `n` maps of `trees`, the same on every run of a `seed`.
fn sample(
    trees: impl Strategy<Value = Vec<(f64, f64, f64)>>,
    n: usize,
    seed: u8,
) -> Vec<Vec<(f64, f64, f64)>> {
    use proptest::strategy::ValueTree;
    use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};
    let rng = TestRng::from_seed(RngAlgorithm::ChaCha, &[seed; 32]);
    let mut runner = TestRunner::new_with_rng(Config::default(), rng);
    (0..n)
        .map(|_| trees.new_tree(&mut runner).expect("a random map").current())
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig {
        // 64 random maps: 57 that both schemes plan, about 2 s in the test profile.
        cases: 64,
        rng_seed: proptest::test_runner::RngSeed::Fixed(SEED as u64),
        ..ProptestConfig::default()
    })]

    #[test]
    fn simultaneous_is_feasible_where_ordered_is(
        circles in square_trees()
    ) {
        match compare(&circles, SQUARE, Start::Searched) {
            Outcome::Skipped => {}
            Outcome::Infeasible(e) => prop_assert!(false, "ordered planned, simultaneous: {e}"),
            Outcome::Ratio(r, _) => prop_assert!(r <= 1.02, "simultaneous {:+.2} %", 100.0 * (r - 1.0)),
        }
    }
}

/// Six UAVs in two rows through 6–11 trees of 0.8–2.2 m, where the rows must thin out and
/// regroup. Of this sampler's 64 maps both schemes plan 42; the simultaneous scheme plans
/// every one, none past 2 % of the ordered objective (the worst 0.14 % above it, the best
/// 25.7 % below). Before round 1 took the formation's
/// sides 20 were (up to +107 %), the searched paths' squeezed or swapped sides sticking
/// through the rounds; before the rounds compared only feasible rounds, 5 (a map of these 64
/// at +9.92 %, [`a_tight_horizon_runs_past_a_chance_match`]). The bounds below are what was
/// measured, so that a regression fails.
#[test]
fn six_in_rows_through_denser_trees() {
    let mut ratios = Vec::new();
    for circles in sample(row_trees(), 64, SEED) {
        match compare(&circles, ROWS, Start::Searched) {
            Outcome::Skipped => {}
            Outcome::Infeasible(e) => panic!("ordered planned {circles:?}, simultaneous: {e}"),
            Outcome::Ratio(r, _) => ratios.push(r),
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
    assert!(over == 0, "{over} maps more than 2 % worse");
    assert!(worst < 1.005, "worst {worst}");
}

/// Started from the ordered scheme's plan, keeping its sides, the simultaneous rounds keep
/// it: the split of the separation costs nothing where the two schemes meet, and where the
/// simultaneous scheme ended worse (the maps of
/// [`the_maps_where_round_1_took_the_formations_sides`] before round 1 kept the sides pairs
/// pass on, [`LOOP`] without the free round), its rounds stopped at another of their fixed points: a
/// pair crossing at another place, or a dividing line that both UAVs press on, left where
/// the rounds put it. Over 200 maps of each family's sampler and 200
/// of proptest's six-in-rows maps (470 that both schemes plan), the worst ended 0.95 %
/// above the ordered plan, and one 24.5 % below it.
#[test]
fn the_rounds_keep_the_ordered_plan() {
    let maps = [
        (SQUARE, sample(square_trees(), 32, SEED)),
        (ROWS, sample(row_trees(), 32, SEED)),
    ];
    let mut ratios = Vec::new();
    for (formation, maps) in maps {
        for circles in maps {
            match compare(&circles, formation, Start::Ordered) {
                Outcome::Skipped => {}
                Outcome::Infeasible(e) => panic!("from the ordered plan of {circles:?}: {e}"),
                Outcome::Ratio(r, _) => ratios.push(r),
            }
        }
    }
    let worst = ratios.iter().copied().fold(0.0, f64::max);
    eprintln!("{} maps, worst {worst:.4}", ratios.len());
    assert!(ratios.len() >= 40, "only {} maps planned", ratios.len());
    assert!(
        worst <= 1.01,
        "the rounds lost {:+.2} % of the ordered plan",
        100.0 * (worst - 1.0)
    );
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
/// [`CROWDED`] with two UAVs 5 cm apart; whole steps plan it, in 16 rounds from the searched
/// paths (0.74 % above the ordered plan), in 8 from the free round with the formation's
/// sides in round 1 (2.29 % below it), and in 11 keeping the sides the pairs pass on (0.21 %
/// above it).
#[test]
fn a_crowded_turn_plans_with_whole_steps() {
    planned_ratio(CROWDED, ROWS, "the crowded turn");
}

/// The simultaneous objective over the ordered one on a map both schemes must plan (from
/// the searched paths); panics naming `what` where one does not.
fn planned_ratio(circles: &[(f64, f64, f64)], formation: Formation, what: &str) -> f64 {
    planned_ratio_with(circles, formation, OptimizeSettings::default(), what)
}

/// [`planned_ratio`] with the simultaneous scheme's `settings`.
fn planned_ratio_with(
    circles: &[(f64, f64, f64)],
    formation: Formation,
    settings: OptimizeSettings,
    what: &str,
) -> f64 {
    match compare_with(circles, formation, Start::Searched, settings) {
        Outcome::Skipped => panic!("the ordered scheme no longer plans {what}"),
        Outcome::Infeasible(e) => panic!("ordered planned {what}, simultaneous: {e}"),
        Outcome::Ratio(r, _) => r,
    }
}

/// Six in rows through eight trees where UAVs press on their dividing lines (a map of
/// proptest's 200 for this family, past the 64 [`six_in_rows_through_denser_trees`] runs):
/// the rounds alone stop 11.5 % above the ordered plan in 9 rounds, since any place of a line
/// both press is a fixed point of theirs; the joint stage solves the pressed UAVs together
/// (3 moved) and ends 16.6 % below it. (The map this test used before, rounds alone 4.7 %
/// above, no longer stops at a pressed line since round 1 keeps the sides pairs pass on:
/// −0.9 % alone, −1.5 % with the joint stage.)
#[test]
fn the_joint_stage_moves_a_pressed_line() {
    const PRESSED: &[(f64, f64, f64)] = &[
        (12.47, 24.78, 1.17),
        (25.33, 31.63, 2.07),
        (15.26, 22.91, 1.87),
        (18.88, 11.22, 1.62),
        (13.81, 19.47, 1.61),
        (17.36, 16.50, 1.50),
        (12.37, 28.95, 1.20),
        (25.86, 9.98, 0.92),
    ];
    let ratio = |joint_cluster| {
        let settings = OptimizeSettings {
            joint_cluster,
            ..OptimizeSettings::default()
        };
        planned_ratio_with(PRESSED, ROWS, settings, "the pressed lines")
    };
    let rounds_only = ratio(0);
    let joined = ratio(OptimizeSettings::default().joint_cluster);
    assert!(
        rounds_only > 1.05,
        "the rounds alone: {:+.2} % (the map no longer shows a pressed line)",
        100.0 * (rounds_only - 1.0)
    );
    assert!(
        joined < 0.9,
        "with the joint stage: {:+.2} %",
        100.0 * (joined - 1.0)
    );
}

/// A tight horizon (59 points, objective 1.87 million) where the rounds stopped in round 3,
/// 9.92 % above the ordered plan, when a feasible round's objective came within 0.4 % of
/// the infeasible round before; the rounds now compare only feasible rounds.
#[test]
fn a_tight_horizon_runs_past_a_chance_match() {
    const TIGHT: &[(f64, f64, f64)] = &[
        (25.85, 12.48, 2.04),
        (12.33, 31.30, 1.91),
        (15.45, 8.93, 0.81),
        (19.31, 19.52, 1.51),
        (19.34, 18.09, 1.53),
        (15.93, 21.45, 1.29),
        (19.82, 10.23, 2.10),
        (16.66, 29.77, 1.83),
    ];
    let r = planned_ratio(TIGHT, ROWS, "the tight horizon");
    assert!(r <= 1.02, "simultaneous {:+.2} %", 100.0 * (r - 1.0));
}

/// A square of four looping to its goal through four trees, where UAVs 0 and 3 cross each
/// other's paths (a map of proptest's 200 for [`simultaneous_is_feasible_where_ordered_is`],
/// past the 64 it runs).
const LOOP: &[(f64, f64, f64)] = &[
    (21.34, 29.99, 2.13),
    (23.19, 24.32, 2.65),
    (24.70, 26.30, 2.96),
    (12.67, 29.69, 1.33),
];

/// Six in rows through nine trees (a map of [`six_in_rows_through_denser_trees`]' sampler,
/// past the 64 it runs).
const NINE: &[(f64, f64, f64)] = &[
    (15.49, 19.30, 2.00),
    (14.81, 27.18, 1.41),
    (14.62, 9.01, 0.81),
    (21.50, 17.44, 1.67),
    (27.30, 17.69, 1.69),
    (12.07, 19.68, 1.05),
    (17.61, 21.89, 1.91),
    (11.81, 24.13, 1.51),
    (26.76, 21.23, 1.39),
];

/// Round 1 gives a pair rows only where the trajectories it starts from come close, and a
/// pair's side sticks from then on. Started from the searched paths, round 1 of [`LOOP`]
/// left UAVs 2 and 3 0.27 m apart where it had no row between them, the first rounds moved
/// UAVs 3.1, 3.2 and 2.2 m, and the rounds settled in 7 with UAVs 0 and 3 crossing at
/// another place of the loop than in the ordered plan: 16.3 % worse; [`NINE`] 3.9 % worse.
/// Started from the free round (each UAV solved alone), round 1 moves them 0.68 m and keeps
/// every pair 0.48 m apart, and the rounds end 0.1 % better in 4 (the free round one of
/// them); [`NINE`] 1.5 % worse. (Measured with the formation's sides in round 1; round 1
/// now keeps the sides the free round's pairs pass on, and from the free round the loop
/// ends 0.2 % better, [`NINE`] 0.01 % worse; from the searched paths round 1 takes the
/// formation's sides as before.)
#[test]
fn the_free_round_finds_where_the_uavs_meet() {
    for (circles, formation, what) in [(LOOP, SQUARE, "the loop"), (NINE, ROWS, "six through nine")]
    {
        let ratio = |free_round| {
            let settings = OptimizeSettings {
                free_round,
                ..OptimizeSettings::default()
            };
            planned_ratio_with(circles, formation, settings, what)
        };
        let searched = ratio(false);
        let free = ratio(true);
        assert!(
            searched > 1.03,
            "{what} from the searched paths: {:+.2} % (no longer worse from there)",
            100.0 * (searched - 1.0)
        );
        assert!(
            free <= 1.02,
            "{what} from the free round: {:+.2} %",
            100.0 * (free - 1.0)
        );
    }
}

/// The two maps where the simultaneous scheme missed issue 14's 2 % while round 1 split
/// every close pair along the formation's side: a square through three trees, 2.6 % worse
/// (the rounds settled 3.3 % above the ordered plan, and run to 1e-5 of their objective
/// they stayed there; the joint stage took 0.6 % off), and a square through six, 2.5 %
/// worse: a map of proptest's 200 for [`simultaneous_is_feasible_where_ordered_is`], past
/// the 64 it runs, and one of its sampler's 200. On both the two plans passed UAVs on
/// different sides: through three trees the ordered plan swings UAV 1 round the outside of
/// UAV 0 at a turn (against the formation's side) and UAV 1 pays 21 % less there; through
/// six the square folded along the other diagonal (ordered: UAVs 0 and 2 close, rounds: 1
/// and 3). A pair split in round 1 keeps that side through the rounds and the joint stage,
/// so round 1 now keeps the side a pair passes on in the free round unless the two nearly
/// collide there: +0.13 % and +0.30 %.
#[test]
fn the_maps_where_round_1_took_the_formations_sides() {
    const THREE: &[(f64, f64, f64)] = &[
        (13.82, 17.43, 1.48),
        (22.69, 28.90, 2.68),
        (17.20, 29.22, 2.18),
    ];
    const SIX: &[(f64, f64, f64)] = &[
        (21.40, 14.21, 1.67),
        (26.22, 14.35, 2.02),
        (26.20, 28.29, 2.56),
        (19.04, 28.76, 1.31),
        (25.32, 13.28, 1.46),
        (21.99, 22.31, 1.95),
    ];
    for (circles, what) in [(THREE, "three trees"), (SIX, "six trees")] {
        let r = planned_ratio(circles, SQUARE, what);
        assert!(
            r <= 1.01,
            "{what}: simultaneous {:+.2} %",
            100.0 * (r - 1.0)
        );
    }
}

/// The scheme comparison's figures (this file's doc, the README's "Simultaneous vs
/// ordered"): 800 maps, 200 of each family's sampler ([`sample`]) and 200 of each family's
/// strategy as proptest draws them ([`drawn`]), planned by both schemes. Prints the counts
/// the README gives and asserts them, so that a change that loses a map fails here. 12–14 s
/// in release on two cores, after the build; run with
/// `cargo test --release --test optimize_schemes -- --ignored --nocapture over_800`.
#[test]
#[ignore = "minutes: the 800 maps behind the README's scheme comparison"]
fn the_scheme_comparison_over_800_maps() {
    // Another seed's maps by hand (the README's seeds 15–17): SCHEMES_SEED=15.
    let seed = match std::env::var("SCHEMES_SEED") {
        Ok(v) => v.parse().expect("SCHEMES_SEED: a seed 0–255"),
        Err(_) => SEED,
    };
    let sets = [
        ("square, sampler", SQUARE, sample(square_trees(), 200, seed)),
        ("square, proptest", SQUARE, drawn(square_trees(), 200, seed)),
        ("six in rows, sampler", ROWS, sample(row_trees(), 200, seed)),
        ("six in rows, proptest", ROWS, drawn(row_trees(), 200, seed)),
    ];
    // Each set on its own thread; a map's outcome does not depend on the threads.
    let outcomes: Vec<(&str, usize, Outcome)> = std::thread::scope(|scope| {
        let running: Vec<_> = sets
            .iter()
            .map(|(name, formation, maps)| {
                scope.spawn(move || {
                    maps.iter()
                        .enumerate()
                        .map(|(k, circles)| {
                            (*name, k, compare(circles, *formation, Start::Searched))
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        running
            .into_iter()
            .flat_map(|h| h.join().expect("a set's thread panicked"))
            .collect()
    });
    let mut ratios = Vec::new();
    let mut rounds = Vec::new();
    let mut only_ordered = Vec::new();
    let mut past = Vec::new();
    for (name, k, outcome) in &outcomes {
        match outcome {
            Outcome::Skipped => {}
            Outcome::Infeasible(e) => only_ordered.push(format!("{name} {k}: {e}")),
            Outcome::Ratio(r, n) => {
                ratios.push(*r);
                rounds.push(*n);
                if *r > 1.02 {
                    past.push(format!("{name} {k}: {:+.2} %", 100.0 * (r - 1.0)));
                }
            }
        }
    }
    ratios.sort_by(f64::total_cmp);
    let count = |f: &dyn Fn(f64) -> bool| ratios.iter().filter(|&&r| f(r)).count();
    let within = count(&|r| (r - 1.0).abs() <= 1e-3);
    let better = count(&|r| r < 0.98);
    let slightly_worse = count(&|r| r > 1.001 && r <= 1.02);
    let median = ratios[ratios.len() / 2];
    let mean = ratios.iter().sum::<f64>() / ratios.len() as f64;
    let mean_rounds = f64::from(rounds.iter().sum::<u32>()) / rounds.len() as f64;
    let best = ratios.first().copied().unwrap_or(1.0);
    eprintln!(
        "{} maps planned by both: {within} within 0.1 %, {better} more than 2 % better (best \
         {:+.2} %), {slightly_worse} 0.1–2 % worse, {} past 2 % {past:?}; median {median:.5}, \
         mean {mean:.5}; rounds {mean_rounds:.2} on average, at most {}; only the ordered \
         scheme plans {only_ordered:?}",
        ratios.len(),
        100.0 * (best - 1.0),
        past.len(),
        rounds.iter().max().copied().unwrap_or(0),
    );
    assert!(
        only_ordered.is_empty(),
        "only the ordered scheme plans {only_ordered:?}"
    );
    assert!((median - 1.0).abs() < 1e-3, "median {median}");
    if seed == SEED {
        assert!(
            ratios.len() >= 650,
            "only {} maps planned by both",
            ratios.len()
        );
        assert!(within >= 590, "{within} within 0.1 %");
    }
    // Issue 14 asks for none.
    assert!(past.is_empty(), "past 2 %: {past:?}");
}
