//! The shipped scenarios: each loads, plans, keeps the swarm on the center's side of every
//! obstacle with α2 = 2.5 (the paper's figure 2), and `swarm16`'s forest is the one its seeded
//! generator below makes.

use formation_gs::planner::cohesion;
use formation_gs::planner::plan;
use formation_gs::scenario::{Circle, Scenario};
use rand::{RngExt, SeedableRng};

const SCENARIOS: [&str; 4] = ["narrow-aisle", "circumvent", "lab-square", "swarm16"];

fn load(name: &str) -> Scenario {
    let path = format!(
        "{}/config/scenarios/{name}.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    Scenario::load(&path).unwrap()
}

#[test]
fn every_shipped_scenario_searches_to_equal_lengths_and_stays_cohesive() {
    for name in SCENARIOS {
        let s = load(name);
        let r = plan::search(&s).unwrap_or_else(|e| panic!("{name}: {e}"));
        let a = &r.aligned;
        let len = a.center.len();
        assert!(len >= 2, "{name}");
        assert!(a.paths.iter().all(|p| p.len() == len), "{name}");
        assert!(a.corridors.iter().all(|c| c.len() == len), "{name}");
        // The horizon gives the double integrator time: at least the rest-to-rest minimum.
        assert!(
            len >= formation_gs::planner::align::min_points(
                &s.planner,
                &r.paths_search,
                &r.center_search
            ),
            "{name}"
        );
        // Center path ends: the mean start with ω_s, the mean goal with ω_g (mod 2π).
        let first = a.center[0];
        let last = a.center[len - 1];
        assert_eq!(first.heading, s.formation.start_heading, "{name}");
        // The distance of the end heading from ω_g, modulo 2π.
        let off = (last.heading - s.formation.goal_heading + std::f64::consts::PI)
            .rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        assert!(off.abs() < 1e-9, "{name}: ends at heading {}", last.heading);

        let c = cohesion::compare(&s, &r).unwrap();
        assert_eq!(
            c.alpha2.split_count(),
            0,
            "{name}: with α2 = {} some UAV passes {:?} on the other side from the center",
            s.planner.weights.alpha2,
            c.alpha2.split_names(s.map.circles.len())
        );
        // Plain A* splits the swarm around some obstacle on every scenario but the lab's
        // gap and the aisle: each is the only way through for everyone, and their other
        // obstacles stand off the way.
        if !matches!(name, "lab-square" | "narrow-aisle") {
            assert!(
                c.plain.split_count() >= 1,
                "{name}: plain A* stayed cohesive"
            );
        }
    }
}

#[test]
fn json_of_the_same_shape_loads_the_same_scenario() {
    for name in SCENARIOS {
        let s = load(name);
        let json = serde_json::to_string(&s).unwrap();
        let back = Scenario::from_json_str(&json, "inline.json").unwrap();
        assert_eq!(back, s, "{name}");
    }
}

#[test]
fn starts_and_goals_stand_in_the_formation_shape() {
    // s_i − s_1 = F_i^r (the shape as it stands at ω_s) and g_i − g_1 = R(ω_g − ω_s) F_i^r:
    // the formation error is zero at both ends.
    for name in SCENARIOS {
        let s = load(name);
        let rot = formation_gs::planner::geometry::rotation(
            s.formation.goal_heading - s.formation.start_heading,
        );
        let (s1, g1) = (s.drones[0].start, s.drones[0].goal);
        for (d, f) in s.drones.iter().zip(&s.formation.shape) {
            let f0 = s.formation.shape[0];
            let rel = nalgebra::Vector2::new(f[0] - f0[0], f[1] - f0[1]);
            let at_goal = rot * rel;
            assert!(
                (d.start[0] - s1[0] - rel.x).abs() < 1e-9,
                "{name} drone {}",
                d.id
            );
            assert!(
                (d.start[1] - s1[1] - rel.y).abs() < 1e-9,
                "{name} drone {}",
                d.id
            );
            assert!(
                (d.goal[0] - g1[0] - at_goal.x).abs() < 1e-9,
                "{name} drone {}",
                d.id
            );
            assert!(
                (d.goal[1] - g1[1] - at_goal.y).abs() < 1e-9,
                "{name} drone {}",
                d.id
            );
        }
    }
}

/// The seeded forest of `swarm16.toml`: trees of radius 1–3 m, uniformly placed on the
/// 200 × 200 m map, at least 4 m apart surface to surface (so there are ways through), and
/// none within 22 m of the formation's start or goal center (so the square forms in the open).
fn forest(seed: u64, trees: usize) -> Vec<Circle> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let keep_clear = [[20.0, 20.0], [180.0, 180.0]];
    let mut out: Vec<Circle> = Vec::new();
    while out.len() < trees {
        let radius = (rng.random_range(1.0..3.0_f64) * 10.0).round() / 10.0;
        let center = [
            (rng.random_range(0.0..200.0_f64) * 10.0).round() / 10.0,
            (rng.random_range(0.0..200.0_f64) * 10.0).round() / 10.0,
        ];
        let dist = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
        if keep_clear.iter().any(|&c| dist(c, center) < 22.0 + radius) {
            continue;
        }
        if out
            .iter()
            .any(|t| dist(t.center, center) < t.radius + radius + 4.0)
        {
            continue;
        }
        out.push(Circle { center, radius });
    }
    out
}

const FOREST_SEED: u64 = 16;
const FOREST_TREES: usize = 150;

#[test]
fn swarm16_forest_is_the_seeded_one() {
    let s = load("swarm16");
    assert_eq!(s.map.circles, forest(FOREST_SEED, FOREST_TREES));
}

/// `swarm50.toml`'s forest is data (placed once by a seeded script that is not in the
/// repository); what its comment promises is checked here: 200 trees of radius 1–3 m on the
/// 300 × 300 m map, at least 6 m apart surface to surface, none within 30 m of the grid's
/// start or goal center.
#[test]
fn swarm50_forest_is_as_described() {
    let s = load("swarm50");
    let trees = &s.map.circles;
    assert_eq!(trees.len(), 200);
    let dist = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
    let n = s.drones.len() as f64;
    let mean = |f: fn(&formation_gs::scenario::DroneSpec) -> [f64; 2]| {
        let (x, y) = s
            .drones
            .iter()
            .map(f)
            .fold((0.0, 0.0), |(x, y), p| (x + p[0], y + p[1]));
        [x / n, y / n]
    };
    let ends = [mean(|d| d.start), mean(|d| d.goal)];
    for (a, t) in trees.iter().enumerate() {
        assert!((1.0..=3.0).contains(&t.radius), "tree {a}: {t:?}");
        assert!(
            t.center.iter().all(|c| (0.0..=300.0).contains(c)),
            "tree {a}: {t:?}"
        );
        for end in ends {
            assert!(dist(t.center, end) >= 30.0 + t.radius, "tree {a}: {t:?}");
        }
        for (b, u) in trees.iter().enumerate().skip(a + 1) {
            assert!(
                dist(t.center, u.center) >= t.radius + u.radius + 6.0 - 1e-9,
                "trees {a} and {b}"
            );
        }
    }
}

/// Prints the forest as TOML, to paste into `swarm16.toml` after changing the generator:
/// `cargo test --test search_scenarios -- --ignored --nocapture print_swarm16_forest`.
#[test]
#[ignore]
fn print_swarm16_forest() {
    println!("circles = [");
    for c in forest(FOREST_SEED, FOREST_TREES) {
        println!(
            "  {{ center = [{:.1}, {:.1}], radius = {:.1} }},",
            c.center[0], c.center[1], c.radius
        );
    }
    println!("]");
}

/// lab-square's gap is the only way: the formation-aware search must not bend the center
/// round it (which a shot refused there once did: one step longer, its worst pair 14 % worse),
/// so with the default footprint weight its center path is the point search's.
#[test]
fn where_the_gap_is_the_only_way_the_footprint_changes_nothing() {
    let with = load("lab-square");
    assert!(with.planner.footprint_weight > 0.0);
    let mut without = with.clone();
    without.planner.footprint_weight = 0.0;
    let (a, b) = (
        formation_gs::planner::search(&with).unwrap(),
        formation_gs::planner::search(&without).unwrap(),
    );
    assert_eq!(a.center_search, b.center_search);
}
