//! swarm16 across cruise speeds. The priority-ordered scheme fell off a cliff at some (1.5 and
//! 2.2 m/s failed on a named separation error: UAV i ignored the UAVs after it); the
//! simultaneous scheme must plan at every one from 1.0 to 3.0 m/s in 0.1 m/s steps and pass
//! the independent checker. The 21 plans are spread over the cores: 15.7 s in the test
//! profile on a 2-core machine (README, swarm16).

mod optimize_support;

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use formation_gs::planner;
use formation_gs::scenario::Scenario;
use optimize_support::{CheckInput, check, check_metrics};

/// Plans swarm16 at `tenths` / 10 m/s and checks it: a line for the log, or the failure.
fn plan_at(base: &str, tenths: u32) -> Result<String, String> {
    let v = f64::from(tenths) / 10.0;
    let text = base.replace(
        "[planner]\n",
        &format!("[planner]\ncruise_speed = {v:.1}\n"),
    );
    let origin = format!("swarm16 at {v:.1} m/s");
    let scenario = Scenario::from_toml_str(&text, &origin).map_err(|e| e.to_string())?;
    let started = std::time::Instant::now();
    let plan = planner::plan(&scenario).map_err(|e| format!("{origin}: {e}"))?;
    let json = serde_json::to_value(&plan).map_err(|e| e.to_string())?;
    let input = CheckInput::from_files(&text, &json);
    let mut bad = check(&input);
    bad.extend(check_metrics(&input, &json["metrics"]));
    if !bad.is_empty() {
        return Err(format!("{origin}: {bad:#?}"));
    }
    let metrics = plan.metrics.as_ref().ok_or("no metrics")?;
    Ok(format!(
        "{origin}: L = {}, {:?}, min separation {:.3} m, planned in {:.2} s",
        plan.horizon(),
        metrics.optimizer,
        metrics.min_separation,
        started.elapsed().as_secs_f64()
    ))
}

/// Plans every speed, on as many threads as there are cores; every failure is returned.
fn sweep(speeds: &[u32]) -> Vec<String> {
    let base = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/config/scenarios/swarm16.toml"
    ))
    .unwrap();
    let next = AtomicUsize::new(0);
    let failures = Mutex::new(Vec::new());
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    std::thread::scope(|s| {
        for _ in 0..threads.min(speeds.len()) {
            s.spawn(|| {
                while let Some(&tenths) = speeds.get(next.fetch_add(1, Ordering::Relaxed)) {
                    match plan_at(&base, tenths) {
                        Ok(line) => eprintln!("{line}"),
                        Err(e) => failures.lock().unwrap().push(e),
                    }
                }
            });
        }
    });
    failures.into_inner().unwrap()
}

#[test]
fn swarm16_plans_at_every_cruise_speed_from_1_to_3_m_s() {
    let started = std::time::Instant::now();
    let speeds: Vec<u32> = (10..=30).collect();
    let failures = sweep(&speeds);
    eprintln!(
        "sweep of {} speeds: {:.1} s wall",
        speeds.len(),
        started.elapsed().as_secs_f64()
    );
    assert!(failures.is_empty(), "{failures:#?}");
}
