//! Fifty UAVs (a 10 × 5 grid on a 300 × 300 m map with a seeded forest, `swarm50.toml`): the
//! whole planner, run as a user runs it (`formation-gs plan --json`), its plan judged by the
//! independent checker like every shipped scenario.
//!
//! The searched horizon (L = 528) is infeasible (UAV 9 would leave its corridor at step 442);
//! the horizon repair plans at L = 632, and the plan says so and why. About 4.6 s in the test
//! profile on a 2-core machine (the library's plan alone: 3.3 s), 2.1–2.7 s in release
//! (README, Planner).

mod optimize_support;

use optimize_support::{CheckInput, check, check_metrics};

#[test]
fn swarm50_plans_and_passes_the_independent_checker() {
    let scenario = concat!(env!("CARGO_MANIFEST_DIR"), "/config/scenarios/swarm50.toml");
    let text = std::fs::read_to_string(scenario).unwrap();
    let json_path = std::env::temp_dir().join(format!("swarm50_{}.json", std::process::id()));
    let started = std::time::Instant::now();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_formation-gs"))
        .args(["plan", scenario, "--json"])
        .arg(&json_path)
        .output()
        .unwrap();
    let seconds = started.elapsed().as_secs_f64();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "swarm50: {stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json_path).unwrap()).unwrap();
    let _ = std::fs::remove_file(&json_path);
    let input = CheckInput::from_files(&text, &json);
    let mut bad = check(&input);
    bad.extend(check_metrics(&input, &json["metrics"]));
    let metrics = &json["metrics"];
    eprintln!(
        "swarm50: L = {}, {}, min separation {:.3} m, min clearance {:.3} m, planned in {seconds:.1} s",
        input.center.len() - 1,
        metrics["optimizer"],
        metrics["min_separation"].as_f64().unwrap_or(f64::NAN),
        metrics["min_obstacle_clearance"]
            .as_f64()
            .unwrap_or(f64::NAN),
    );
    assert!(bad.is_empty(), "swarm50: {bad:#?}");
    // The plan says that, and why, so an operator sees why it flies longer than searched.
    assert_eq!(metrics["horizon_repaired_from"], 528);
    let reason = metrics["horizon_repair_reason"]
        .as_str()
        .unwrap_or_default();
    assert!(
        reason.contains("safe corridor"),
        "repair reason: {reason:?}"
    );
    assert!(
        stdout.contains("horizon repaired: the searched L = 528 was infeasible ("),
        "plan printed: {stdout}"
    );
}
