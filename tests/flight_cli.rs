//! `formation-gs fly`: a clean flight exits 0 and prints the timeline and the errors; a
//! flight a safety response ends exits 1; bad input exits 2 with a message naming it.

use std::path::{Path, PathBuf};
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_formation-gs");

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn fly(lab: &Path) -> (i32, String, String) {
    let out = Command::new(BIN)
        .arg("fly")
        .arg(root().join("config/scenarios/lab-square.toml"))
        .arg("--lab")
        .arg(lab)
        .args(["--speed", "0"])
        .output()
        .unwrap();
    (
        out.status.code().unwrap(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn temp_lab(name: &str, edit: impl Fn(String) -> String) -> PathBuf {
    let text = std::fs::read_to_string(root().join("config/lab.toml")).unwrap();
    let path = std::env::temp_dir().join(format!("flight_cli_{}_{name}.toml", std::process::id()));
    std::fs::write(&path, edit(text)).unwrap();
    path
}

#[test]
fn a_clean_flight_exits_0_with_timeline_and_errors() {
    let (code, stdout, stderr) = fly(&root().join("config/lab.toml"));
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    for line in [
        "planned → preflight",
        "takeoff → formation",
        "landing → done",
        "rms",
        "ended done",
    ] {
        assert!(stdout.contains(line), "no `{line}` in\n{stdout}");
    }
    // One row per drone with its rms and max in mm.
    let rows = stdout
        .lines()
        .filter(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            f.len() == 4 && f.iter().all(|x| x.parse::<f64>().is_ok())
        })
        .count();
    assert_eq!(rows, 4, "{stdout}");
}

#[test]
fn a_plan_outside_the_geofence_exits_1_and_says_why() {
    let lab = temp_lab("fence", |t| {
        t.replace("min = [-0.5, -0.5, -0.2]", "min = [1.0, -0.5, -0.2]")
    });
    let (code, stdout, stderr) = fly(&lab);
    let _ = std::fs::remove_file(&lab);
    assert_eq!(code, 1, "{stdout}\n{stderr}");
    assert!(stdout.contains("leaves the geofence"), "{stdout}");
    assert!(stdout.contains("ended aborted"), "{stdout}");
    assert!(
        !stdout.contains("→ takeoff"),
        "refused before takeoff: {stdout}"
    );
}

#[test]
fn a_bad_lab_config_exits_2_naming_the_field() {
    let lab = temp_lab("bad", |t| {
        t.replace("deviation_m = 0.3", "deviation_m = -0.3")
    });
    let (code, stdout, stderr) = fly(&lab);
    let _ = std::fs::remove_file(&lab);
    assert_eq!(code, 2, "{stdout}\n{stderr}");
    assert!(stderr.contains("limits.deviation_m"), "{stderr}");
    let (code, _, stderr) = fly(Path::new("/nonexistent/lab.toml"));
    assert_eq!(code, 2);
    assert!(stderr.contains("/nonexistent/lab.toml"), "{stderr}");
}

#[test]
fn speed_paces_the_flight_on_the_wall_clock_and_flies_the_same() {
    let started = std::time::Instant::now();
    let out = Command::new(BIN)
        .arg("fly")
        .arg(root().join("config/scenarios/lab-square.toml"))
        .args(["--speed", "50"])
        .output()
        .unwrap();
    let elapsed = started.elapsed().as_secs_f64();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{stdout}");
    // A 24 s flight at 50× takes at least 0.48 s of wall time.
    let ended: f64 = stdout
        .lines()
        .find_map(|l| l.strip_prefix("ended done at "))
        .and_then(|s| s.trim_end_matches(" s").parse().ok())
        .unwrap();
    assert!(
        elapsed >= ended / 50.0,
        "{elapsed} s for {ended} s of flight"
    );
    // Paced or not, the simulated flight is the same.
    let (_, unpaced, _) = fly(&root().join("config/lab.toml"));
    let errors = |s: &str| -> Vec<String> {
        s.lines()
            .filter(|l| l.split_whitespace().count() == 4 && !l.contains("drone"))
            .map(str::to_owned)
            .collect()
    };
    assert_eq!(errors(&stdout), errors(&unpaced));
}

#[test]
fn json_writes_the_report_with_events_and_tracks() {
    let path = std::env::temp_dir().join(format!("flight_cli_{}_report.json", std::process::id()));
    let out = Command::new(BIN)
        .arg("fly")
        .arg(root().join("config/scenarios/lab-square.toml"))
        .args(["--speed", "0", "--json"])
        .arg(&path)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(0));
    let text = std::fs::read_to_string(&path).unwrap();
    let _ = std::fs::remove_file(&path);
    let report: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(report["final_state"], "done");
    let events = report["events"].as_array().unwrap();
    assert!(
        events
            .iter()
            .all(|e| e["t"].is_number() && e["kind"].is_string())
    );
    assert_eq!(report["drones"].as_array().unwrap().len(), 4);
    assert!(report["drones"][0]["track"].as_array().unwrap().len() > 1000);
}
