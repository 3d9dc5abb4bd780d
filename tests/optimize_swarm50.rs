//! Fifty UAVs (a 10 × 5 grid on a 300 × 300 m map with a seeded forest, `swarm50.toml`): the
//! whole planner, judged by the independent checker like every shipped scenario.
//!
//! The searched horizon (L = 528) is infeasible (UAV 9 would leave its corridor at step 442);
//! the horizon repair plans at L = 632, and the plan's metrics say so and why. About
//! 3.3 s in the test profile on a 2-core machine, 2.1–2.7 s in release (README, Planner).

mod optimize_support;

use formation_gs::planner;
use formation_gs::scenario::Scenario;
use optimize_support::{CheckInput, check, check_metrics};

#[test]
fn swarm50_plans_and_passes_the_independent_checker() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/config/scenarios/swarm50.toml"
    ))
    .unwrap();
    let scenario = Scenario::from_toml_str(&text, "swarm50").unwrap();
    let started = std::time::Instant::now();
    let plan = planner::plan(&scenario).unwrap_or_else(|e| panic!("swarm50: {e}"));
    let json = serde_json::to_value(&plan).unwrap();
    let input = CheckInput::from_files(&text, &json);
    let mut bad = check(&input);
    bad.extend(check_metrics(&input, &json["metrics"]));
    let metrics = plan.metrics.as_ref().unwrap();
    eprintln!(
        "swarm50: L = {}, {:?}, min separation {:.3} m, min clearance {:.3} m, planned in {:.1} s",
        plan.horizon(),
        metrics.optimizer,
        metrics.min_separation,
        metrics.min_obstacle_clearance,
        started.elapsed().as_secs_f64()
    );
    assert!(bad.is_empty(), "swarm50: {bad:#?}");
    // The plan says that, and why, so an operator sees why it flies longer than searched.
    assert_eq!(metrics.horizon_repaired_from, Some(528));
    let reason = metrics.horizon_repair_reason.as_deref().unwrap_or_default();
    assert!(
        reason.contains("safe corridor"),
        "repair reason: {reason:?}"
    );
}
