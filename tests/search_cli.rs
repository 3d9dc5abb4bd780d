//! The `plan` command end to end: its JSON and SVG on a shipped scenario, and bad input —
//! each refused with one message naming the file and the field or drone, exit status 2, and
//! never a panic.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_formation-gs");

/// A scratch directory unique to this test process and test.
fn scratch(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("formation-gs-{}-{test}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn plan(args: &[&str]) -> Output {
    Command::new(BIN).arg("plan").args(args).output().unwrap()
}

/// A small valid scenario: two drones side by side, a wall with a gap between them and their
/// goals. Each bad-input case edits one thing in it.
const GOOD: &str = r#"
name = "two"
[map]
width = 20.0
height = 20.0
resolution = 0.5
circles = [ { center = [10.0, 6.5], radius = 1.5 } ]
rects = [ { min = [0.0, 11.0], max = [8.0, 13.0] }, { min = [12.0, 11.0], max = [20.0, 13.0] } ]
[formation]
shape = [[0.0, 0.0], [2.0, 0.0]]
start_heading = 1.5707963267948966
goal_heading = 1.5707963267948966
[[drones]]
id = 1
start = [9.0, 1.0]
goal = [9.0, 18.0]
[[drones]]
id = 2
start = [11.0, 1.0]
goal = [11.0, 18.0]
"#;

fn write(dir: &Path, name: &str, text: &str) -> String {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path.display().to_string()
}

/// Runs `plan` on `text` and checks it is refused with exit status 2 and a one-line message
/// that names the file and contains every one of `needles`.
fn refused(dir: &Path, name: &str, text: &str, needles: &[&str]) {
    let file = write(dir, name, text);
    let out = plan(&[&file, "--search-only"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{name}: {stderr}");
    assert!(!stderr.contains("panicked"), "{name}: {stderr}");
    assert!(
        stderr.contains(&file),
        "{name}: message does not name the file: {stderr}"
    );
    for n in needles {
        assert!(stderr.contains(n), "{name}: message lacks {n:?}: {stderr}");
    }
}

#[test]
fn the_good_scenario_plans() {
    let dir = scratch("good");
    let file = write(&dir, "good.toml", GOOD);
    let out = plan(&[&file, "--search-only"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn bad_input_is_refused_with_a_message_naming_the_field() {
    let dir = scratch("bad");
    refused(
        &dir,
        "start-in-obstacle.toml",
        &GOOD.replace("start = [9.0, 1.0]", "start = [10.0, 6.5]"),
        &["drones[0].start", "drone 1", "map.circles[0]"],
    );
    refused(
        &dir,
        "goal-off-map.toml",
        &GOOD.replace("goal = [11.0, 18.0]", "goal = [11.0, 21.0]"),
        &["drones[1].goal", "drone 2", "off the"],
    );
    refused(
        &dir,
        "start-too-close.toml",
        &GOOD.replace("start = [9.0, 1.0]", "start = [8.3, 6.5]"),
        &["drone 1", "start", "safe_distance"],
    );
    // Close the gap: the goals are walled off.
    refused(
        &dir,
        "unreachable.toml",
        &GOOD.replace("max = [8.0, 13.0]", "max = [12.0, 13.0]"),
        &["no path"],
    );
    // Drone 2's goal boxed in by four thin walls: the center can get there, drone 2 cannot.
    refused(
        &dir,
        "drone-unreachable.toml",
        &GOOD.replace("goal = [11.0, 18.0]", "goal = [13.0, 18.0]").replace(
            "rects = [",
            "rects = [ { min = [12.2, 17.2], max = [13.8, 17.4] }, { min = [12.2, 18.6], max = [13.8, 18.8] }, \
             { min = [12.2, 17.2], max = [12.4, 18.8] }, { min = [13.6, 17.2], max = [13.8, 18.8] },",
        ),
        &["drone 2", "unreachable"],
    );
    refused(
        &dir,
        "shape-count.toml",
        &GOOD.replace(
            "[[0.0, 0.0], [2.0, 0.0]]",
            "[[0.0, 0.0], [2.0, 0.0], [1.0, 1.0]]",
        ),
        &["formation.shape", "3 points", "2 drones"],
    );
    refused(
        &dir,
        "duplicate-id.toml",
        &GOOD.replace("id = 2", "id = 1"),
        &["drones[1].id", "drone id 1"],
    );
    refused(
        &dir,
        "nan.toml",
        &GOOD.replace("radius = 1.5", "radius = nan"),
        &["map.circles[0].radius", "finite"],
    );
    refused(
        &dir,
        "inf.toml",
        &GOOD.replace("goal = [9.0, 18.0]", "goal = [9.0, inf]"),
        &["drones[0].goal", "finite"],
    );
    refused(
        &dir,
        "unknown-key.toml",
        &GOOD.replace("resolution = 0.5", "resolution = 0.5\nresolutoin = 1.0"),
        &["unknown field", "resolutoin"],
    );
    refused(
        &dir,
        "syntax.toml",
        &GOOD.replace("width = 20.0", "width = "),
        &["width"],
    );
    refused(
        &dir,
        "bad-dt.json",
        r#"{"name": "j", "map": {"width": 10.0, "height": 10.0, "resolution": 1.0},
            "formation": {"shape": [[0.0, 0.0]], "start_heading": 0.0, "goal_heading": 0.0},
            "drones": [{"id": 1, "start": [1.0, 1.0], "goal": [8.0, 8.0]}],
            "planner": {"dt": -0.2}}"#,
        &["planner.dt", "greater than zero"],
    );
    let missing = dir.join("missing.toml").display().to_string();
    let out = plan(&[&missing]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains(&missing));
}

#[test]
fn json_and_svg_hold_the_plan() {
    let dir = scratch("out");
    let scenario = format!(
        "{}/config/scenarios/lab-square.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    let json = dir.join("lab.json").display().to_string();
    let svg = dir.join("lab.svg").display().to_string();
    let out = plan(&[&scenario, "--search-only", "--json", &json, "--svg", &svg]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("cohesion"), "{stdout}");
    assert!(stdout.contains("α2 = 0"), "{stdout}");

    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(v["scenario"], "lab-square");
    assert_eq!(v["dt"], 0.25);
    let center = v["center"].as_array().unwrap();
    let len = center.len();
    assert!(len > 2);
    for c in center {
        assert!(c["x"].is_f64() && c["y"].is_f64() && c["heading"].is_f64());
    }
    let drones = v["drones"].as_array().unwrap();
    assert_eq!(drones.len(), 4);
    for d in drones {
        assert!(d["id"].is_u64());
        assert_eq!(d["path"].as_array().unwrap().len(), len);
        let corridors = d["corridors"].as_array().unwrap();
        assert_eq!(corridors.len(), len);
        assert_eq!(corridors[0].as_array().unwrap().len(), 4);
    }
    for stage in [
        "map",
        "hybrid_astar",
        "swarm_astar",
        "reallocation",
        "corridors",
    ] {
        assert!(v["timing_ms"][stage].is_f64(), "timing_ms lacks {stage}");
    }

    let svg = std::fs::read_to_string(&svg).unwrap();
    assert!(svg.starts_with("<svg"));
    assert!(
        svg.matches("<circle").count() >= 2,
        "both cylinders are drawn"
    );
    assert!(
        svg.contains("stroke-dasharray"),
        "the center path is drawn dashed"
    );
    assert!(svg.trim_end().ends_with("</svg>"));
}

/// `formation-gs plan … | head` closes the pipe early: the process ends quietly by SIGPIPE
/// (as Unix tools do), never with a panic from `println!`.
#[cfg(unix)]
#[test]
fn a_closed_stdout_ends_the_command_quietly() {
    use std::os::unix::process::ExitStatusExt;
    use std::process::Stdio;
    let scenario = format!(
        "{}/config/scenarios/lab-square.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    let mut child = Command::new(BIN)
        .args(["plan", &scenario, "--search-only"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Close the read end before the planner has written anything.
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(out.status.signal(), Some(libc::SIGPIPE), "{:?}", out.status);
}
