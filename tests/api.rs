//! The daemon's API over a real TCP socket on loopback: the whole flow (plan → flight →
//! telemetry → done → recording), a dry run, replays, auth, every bad-input class, two
//! concurrent starts, the emergency stop during planning and during preflight, and the
//! OpenAPI document against the router.

mod api_support;

use std::collections::BTreeSet;
use std::time::{Duration, Instant};

use api_support::{TOKEN, TestDaemon, is_final};
use formation_gs::flight::LabConfig;
use futures_util::StreamExt as _;
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::Message;

/// Flights run this many times faster than real time.
const SPEED: f64 = 5.0;

fn multi() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap()
}

/// Reads telemetry until `want` messages of `kind` came, for at most `limit`.
async fn telemetry(d: &TestDaemon, kind: &str, want: usize, limit: Duration) -> Vec<Value> {
    let (mut ws, _) = tokio_tungstenite::connect_async(format!("ws://{}/api/telemetry", d.addr))
        .await
        .expect("websocket");
    let mut got = Vec::new();
    let until = Instant::now() + limit;
    while got.len() < want && Instant::now() < until {
        let Ok(Some(Ok(Message::Text(text)))) =
            tokio::time::timeout(Duration::from_secs(5), ws.next()).await
        else {
            continue;
        };
        let v: Value = serde_json::from_str(&text).expect("JSON message");
        if v["kind"] == kind {
            got.push(v);
        }
    }
    got
}

#[test]
fn the_whole_flow_plan_fly_watch_record() {
    multi().block_on(async {
        let d = TestDaemon::start(LabConfig::default(), SPEED, "flow").await;
        let (status, health) = d.get("/api/health").await;
        assert_eq!((status, health["status"].as_str()), (200, Some("ok")));
        let (status, scenarios) = d.get("/api/scenarios").await;
        assert_eq!(status, 200);
        let names: Vec<&str> = scenarios
            .as_array()
            .unwrap()
            .iter()
            .filter_map(|s| s["name"].as_str())
            .collect();
        assert!(names.contains(&"lab-square"), "{names:?}");

        let plan = d.plan("lab-square").await;
        check_plan_view(&d, plan).await;

        // Telemetry from before the start: the events of the whole flight.
        let watcher = tokio::spawn(watch_flight(d.addr));
        tokio::time::sleep(Duration::from_millis(200)).await;

        let (status, started) = d
            .post("/api/flights", json!({ "plan": plan, "mode": "live" }))
            .await;
        assert_eq!(status, 202, "{started}");
        let id = started["id"].as_u64().unwrap();
        assert!(
            matches!(started["state"].as_str(), Some("takeoff" | "formation")),
            "{started}"
        );
        let (status, drones) = d.get("/api/drones").await;
        assert_eq!(status, 200);
        assert_eq!(drones.as_array().unwrap().len(), 4);
        assert!(drones[0]["vbat"].as_f64().unwrap() > 3.5, "{drones}");

        let flight = d.wait_state(id, Duration::from_secs(90), is_final).await;
        assert_eq!(flight["state"], "done", "{flight}");
        assert_eq!(flight["progress"], 1.0);
        let report = &flight["report"];
        assert_eq!(report["final_state"], "done");
        assert_eq!(report["drones"].as_array().unwrap().len(), 4);

        let (events, positions) = watcher.await.unwrap();
        check_timeline(&events, &positions);
        check_recording(&d, &flight).await;
        d.stop().await;
    });
}

/// A plan's view: its drones, horizon and duration agree, and its SVG is served.
async fn check_plan_view(d: &TestDaemon, plan: u64) {
    let (status, view) = d.get(&format!("/api/plans/{plan}")).await;
    assert_eq!(status, 200);
    assert_eq!(view["drones"], 4);
    assert!(view["metrics"]["min_separation"].as_f64().unwrap() > 0.0);
    // L steps of Δt from the first sample to the last (L + 1 samples).
    let samples = view["plan"]["drones"][0]["trajectory"]
        .as_array()
        .unwrap()
        .len();
    assert_eq!(view["horizon"].as_u64().unwrap() as usize + 1, samples);
    let dt = view["plan"]["dt"].as_f64().unwrap();
    let duration = view["duration_s"].as_f64().unwrap();
    assert!(
        (duration - (samples - 1) as f64 * dt).abs() < 1e-9,
        "{duration} s"
    );
    let svg = d.get_raw(&format!("/api/plans/{plan}/svg")).await;
    assert_eq!(svg.status(), 200);
    assert_eq!(svg.headers()["content-type"], "image/svg+xml");
    assert!(svg.text().await.unwrap().contains("<svg"));
}

/// The events and drone 1's positions in formation that the telemetry socket sends until
/// the flight lands (at most a minute).
async fn watch_flight(addr: std::net::SocketAddr) -> (Vec<Value>, Vec<Value>) {
    let (mut ws, _) = tokio_tungstenite::connect_async(format!("ws://{addr}/api/telemetry"))
        .await
        .expect("websocket");
    let mut events = Vec::new();
    let mut positions = Vec::new();
    let until = Instant::now() + Duration::from_secs(60);
    while Instant::now() < until {
        let Ok(Some(Ok(Message::Text(text)))) =
            tokio::time::timeout(Duration::from_secs(5), ws.next()).await
        else {
            continue;
        };
        let v: Value = serde_json::from_str(&text).unwrap();
        if v["kind"] == "event" {
            let done = v["event"]["message"]
                .as_str()
                .unwrap_or("")
                .starts_with("landing → done");
            events.push(v["event"].clone());
            if done {
                break;
            }
        } else if v["flight"]["state"] == "formation" {
            positions.push(v["drones"][0]["position"].clone());
        }
    }
    (events, positions)
}

/// Every state of a whole flight came over telemetry, and drone 1 moved in formation.
fn check_timeline(events: &[Value], positions: &[Value]) {
    let messages: Vec<&str> = events
        .iter()
        .filter_map(|e| e["message"].as_str())
        .collect();
    for step in [
        "planned → preflight",
        "preflight → takeoff",
        "takeoff → formation",
        "formation → landing",
        "landing → done",
    ] {
        // The timeline's own lines: the transition, then why (`landing → done: every
        // drone landed`).
        assert!(
            messages.iter().any(|m| m.starts_with(step)),
            "no `{step}` in {messages:?}"
        );
    }
    assert!(
        positions.len() >= 10,
        "{} snapshots in formation",
        positions.len()
    );
    assert_ne!(positions.first(), positions.last(), "drone 1 did not move");
}

/// The flight's recording: listed, downloadable whole and by range, read back whole, and its
/// report recomputed from the file matches the flight's own, drone by drone.
async fn check_recording(d: &TestDaemon, flight: &Value) {
    let report = &flight["report"];
    let name = flight["recording"].as_str().unwrap().to_owned();
    let (status, list) = d.get("/api/recordings").await;
    assert_eq!(status, 200);
    let listed = list
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["name"] == name.as_str())
        .unwrap_or_else(|| panic!("{name} not in {list}"));
    let bytes = listed["bytes"].as_u64().unwrap();
    let on_disk = std::fs::read(d.recordings.join(&name)).unwrap();
    assert_eq!(bytes, on_disk.len() as u64);
    let whole = d.get_raw(&format!("/api/recordings/{name}")).await;
    assert_eq!(whole.status(), 200);
    assert_eq!(whole.bytes().await.unwrap().as_ref(), on_disk.as_slice());
    let part = d
        .client
        .get(d.url(&format!("/api/recordings/{name}")))
        .header("Range", "bytes=0-7")
        .send()
        .await
        .unwrap();
    assert_eq!(part.status(), 206);
    assert_eq!(part.bytes().await.unwrap().as_ref(), &on_disk[..8]);
    // The recording reads back whole, with the flight's events.
    let recording = formation_gs::recorder::read_recording(&on_disk).unwrap();
    assert!(recording.plan_present());
    assert_eq!(recording.scenario(), Some("lab-square"));

    // The report recomputed from the file matches the flight's own, drone by drone.
    let (status, review) = d.get(&format!("/api/recordings/{name}/report")).await;
    assert_eq!(status, 200, "{review}");
    assert_eq!(review["final_state"], "done");
    same_tracking(report, &review, 0.01, "recorded");
}

/// Each drone of report `other` tracked the plan as in the `live` report: the same drones,
/// their RMS errors within `mm`.
fn same_tracking(live: &Value, other: &Value, mm: f64, what: &str) {
    let (a, b) = (&live["drones"], &other["drones"]);
    assert_eq!(
        a.as_array().map(Vec::len),
        b.as_array().map(Vec::len),
        "{other}"
    );
    for (live, again) in a.as_array().unwrap().iter().zip(b.as_array().unwrap()) {
        assert_eq!(live["id"], again["id"]);
        let (a, b) = (
            live["rms_error_mm"].as_f64().unwrap(),
            again["rms_error_mm"].as_f64().unwrap(),
        );
        assert!(
            (a - b).abs() < mm,
            "drone {}: {a} mm live, {b} mm {what}",
            live["id"]
        );
    }
}

#[test]
fn a_dry_run_flies_and_says_so() {
    multi().block_on(async {
        let d = TestDaemon::start(LabConfig::default(), SPEED, "dry").await;
        let plan = d.plan("lab-square").await;
        let (status, started) = d
            .post("/api/flights", json!({ "plan": plan, "mode": "dry-run" }))
            .await;
        assert_eq!(status, 202, "{started}");
        assert_eq!(started["mode"], "dry-run");
        let id = started["id"].as_u64().unwrap();
        let flight = d.wait_state(id, Duration::from_secs(90), is_final).await;
        assert_eq!(flight["state"], "done", "{flight}");
        // Flown through the lab assembly's dry-run mode, which the report says.
        assert_eq!(flight["report"]["lab"]["mode"], "dry-run", "{flight}");
        let (_, list) = d.get("/api/flights").await;
        assert_eq!(list[0]["mode"], "dry-run");
        d.stop().await;
    });
}

#[test]
fn a_replay_flies_a_recording_again_and_refuses_what_is_not_one() {
    multi().block_on(async {
        let d = TestDaemon::start(LabConfig::default(), SPEED, "replay").await;
        let (status, body) = d
            .post("/api/replays", json!({ "recording": "nope.mcap" }))
            .await;
        assert_eq!(status, 404, "{body}");
        std::fs::create_dir_all(&d.recordings).unwrap();
        // Not MCAP at all, and a mocap session with no plan: neither is a flight recording.
        std::fs::write(d.recordings.join("text.mcap"), b"not a recording").unwrap();
        std::fs::copy(
            concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/fixtures/mocap/natnet-serve-3-bodies.mcap"
            ),
            d.recordings.join("session.mcap"),
        )
        .unwrap();
        for name in ["text.mcap", "session.mcap"] {
            let (status, body) = d.post("/api/replays", json!({ "recording": name })).await;
            assert_eq!(status, 422, "{name}: {body}");
            assert!(body["error"].as_str().unwrap().contains(name), "{body}");
        }
        let (status, body) = d
            .post("/api/replays", json!({ "recording": "../etc/passwd" }))
            .await;
        assert_eq!(status, 400, "{body}");

        // A flight's recording replays to the same end, its events the report's.
        let plan = d.plan("lab-square").await;
        let (status, started) = d.post("/api/flights", json!({ "plan": plan })).await;
        assert_eq!(status, 202, "{started}");
        let id = started["id"].as_u64().unwrap();
        let flight = d.wait_state(id, Duration::from_secs(90), is_final).await;
        assert_eq!(flight["state"], "done", "{flight}");
        let name = flight["recording"].as_str().unwrap();
        let (status, replay) = d.post("/api/replays", json!({ "recording": name })).await;
        assert_eq!(status, 200, "{replay}");
        assert_eq!(replay["recording"], name);
        assert_eq!(replay["report"]["final_state"], "done", "{replay}");
        assert_eq!(replay["events"], replay["report"]["events"]);
        let drones = replay["report"]["drones"].as_array().unwrap();
        assert_eq!(drones.len(), 4, "{replay}");
        // The detectors saw the recorded poses: each drone tracked the plan as it did live.
        same_tracking(&flight["report"], &replay["report"], 20.0, "replayed");
        d.stop().await;
    });
}

#[test]
fn mutating_routes_need_the_token_and_reads_on_loopback_do_not() {
    multi().block_on(async {
        let d = TestDaemon::start(LabConfig::default(), SPEED, "auth").await;
        let post = |token: Option<&'static str>| {
            let mut r = d.client.post(d.url("/api/estop"));
            if let Some(t) = token {
                r = r.bearer_auth(t);
            }
            r.send()
        };
        let none = post(None).await.unwrap();
        assert_eq!(none.status(), 401);
        let body: Value = none.json().await.unwrap();
        assert!(body["error"].as_str().unwrap().contains("Bearer"), "{body}");
        assert!(!body.to_string().contains(TOKEN));
        assert_eq!(post(Some("wrong")).await.unwrap().status(), 401);
        assert_eq!(post(Some(TOKEN)).await.unwrap().status(), 200);
        let (status, _) = d.get("/api/drones").await;
        assert_eq!(status, 200, "a read on loopback needs no token");
        let plan = d
            .client
            .post(d.url("/api/plans"))
            .json(&json!({ "name": "lab-square" }))
            .send()
            .await
            .unwrap();
        assert_eq!(plan.status(), 401);
        d.stop().await;
    });
}

#[test]
fn a_non_loopback_bind_without_a_token_refuses_to_start() {
    multi().block_on(async {
        // TEST-NET-1: never this machine's; the refusal comes before any bind.
        let result = formation_gs::api::Daemon::bind(formation_gs::api::ServeConfig {
            bind: "192.0.2.1:8080".parse().unwrap(),
            token: None,
            station: formation_gs::api::station::StationOptions {
                config: LabConfig::default(),
                lab_name: "x".into(),
                speed: 1.0,
                recordings: api_support::scratch("nobind"),
                lab_env: None,
            },
        })
        .await;
        let err = result.err().expect("refused");
        assert!(err.to_string().contains("not a loopback address"), "{err}");
    });
}

#[test]
fn every_bad_input_gets_its_status_and_a_reason() {
    multi().block_on(async {
        let d = TestDaemon::start(LabConfig::default(), SPEED, "bad").await;
        let raw = |path: &str, body: &'static str, json_type: bool| {
            let mut r = d.client.post(d.url(path)).bearer_auth(TOKEN).body(body);
            if json_type {
                r = r.header("Content-Type", "application/json");
            }
            r.send()
        };
        let cases: Vec<(&str, u16, reqwest::Response)> = vec![
            (
                "malformed JSON",
                400,
                raw("/api/plans", "{\"name\": ", true).await.unwrap(),
            ),
            (
                "no content type",
                415,
                raw("/api/plans", "{}", false).await.unwrap(),
            ),
            (
                "unknown field",
                422,
                raw("/api/plans", "{\"nmae\": \"lab-square\"}", true)
                    .await
                    .unwrap(),
            ),
            (
                "wrong type",
                422,
                raw("/api/flights", "{\"plan\": \"one\"}", true)
                    .await
                    .unwrap(),
            ),
            (
                "unknown mode",
                422,
                raw("/api/flights", "{\"plan\": 1, \"mode\": \"fast\"}", true)
                    .await
                    .unwrap(),
            ),
            (
                "neither name nor scenario",
                422,
                raw("/api/plans", "{}", true).await.unwrap(),
            ),
            (
                "unknown scenario name",
                404,
                raw("/api/plans", "{\"name\": \"moon-base\"}", true)
                    .await
                    .unwrap(),
            ),
            (
                "unknown plan",
                404,
                raw("/api/flights", "{\"plan\": 999}", true).await.unwrap(),
            ),
            (
                "land an unknown flight",
                404,
                raw("/api/flights/999/land", "", false).await.unwrap(),
            ),
            (
                "bad recording name",
                400,
                raw("/api/replays", "{\"recording\": \"../etc/passwd\"}", true)
                    .await
                    .unwrap(),
            ),
        ];
        for (what, want, response) in cases {
            assert_eq!(response.status().as_u16(), want, "{what}");
            let body: Value = response.json().await.unwrap_or(Value::Null);
            assert!(
                body["error"].as_str().is_some_and(|e| e.len() > 5),
                "{what}: {body}"
            );
        }
        // A scenario out of range names the field.
        let mut scenario: Value = {
            let (_, list) = d.get("/api/scenarios").await;
            list[0]["scenario"].clone()
        };
        scenario["map"]["width"] = json!(-8.0);
        let (status, body) = d.post("/api/plans", json!({ "scenario": scenario })).await;
        assert_eq!(status, 422, "{body}");
        assert!(
            body["error"].as_str().unwrap().contains("map.width"),
            "{body}"
        );
        let (status, body) = d
            .post(
                "/api/plans",
                json!({ "toml": "name = \"x\"\n[map]\nwidth = " }),
            )
            .await;
        assert_eq!(status, 422, "{body}");
        // Too large a body: refused on its Content-Length, before any of it is read. (Sent
        // by hand: a client still writing the body when the 413 comes back gets a broken
        // pipe instead of the answer, depending on timing.)
        {
            use tokio::io::{AsyncReadExt, AsyncWriteExt};
            let mut tcp = tokio::net::TcpStream::connect(d.addr).await.unwrap();
            let head = format!(
                "POST /api/plans HTTP/1.1\r\nHost: {}\r\nAuthorization: Bearer {TOKEN}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
                d.addr,
                formation_gs::api::BODY_LIMIT + 10
            );
            tcp.write_all(head.as_bytes()).await.unwrap();
            let mut answer = Vec::new();
            let _ = tokio::time::timeout(Duration::from_secs(5), tcp.read_to_end(&mut answer)).await;
            let answer = String::from_utf8_lossy(&answer);
            assert!(answer.starts_with("HTTP/1.1 413"), "{answer}");
            assert!(answer.contains("\"error\""), "{answer}");
        }
        // Reads: unknown ids, ids that are no number, routes and methods that do not exist.
        for (path, want) in [
            ("/api/plans/999", 404),
            ("/api/plans/abc", 400),
            ("/api/flights/999", 404),
            ("/api/flights/-1", 400),
            ("/api/recordings/nope.mcap", 404),
            ("/api/recordings/..%2Fsecret.mcap", 400),
            ("/api/nothing", 404),
            ("/assets/nothing.js", 404),
        ] {
            let (status, body) = d.get(path).await;
            assert_eq!(status, want, "{path}: {body}");
            assert!(body["error"].is_string(), "{path}: {body}");
        }
        let wrong_method = d
            .client
            .delete(d.url("/api/plans"))
            .bearer_auth(TOKEN)
            .send()
            .await
            .unwrap();
        assert_eq!(wrong_method.status(), 405);
        let body: Value = wrong_method.json().await.unwrap();
        assert!(body["error"].is_string(), "{body}");
        // The daemon is still well.
        assert_eq!(d.get("/api/health").await.0, 200);
        d.stop().await;
    });
}

#[test]
fn two_concurrent_starts_give_exactly_one_flight() {
    multi().block_on(async {
        let d = TestDaemon::start(LabConfig::default(), SPEED, "race").await;
        let plan = d.plan("lab-square").await;
        let body = json!({ "plan": plan });
        let (a, b) = tokio::join!(
            d.post("/api/flights", body.clone()),
            d.post("/api/flights", body)
        );
        let mut statuses = [a.0, b.0];
        statuses.sort_unstable();
        assert_eq!(statuses, [202, 409], "{a:?} {b:?}");
        let conflict = if a.0 == 409 { &a.1 } else { &b.1 };
        assert!(conflict["active"].as_u64().is_some(), "{conflict}");
        let (_, list) = d.get("/api/flights").await;
        assert_eq!(list.as_array().unwrap().len(), 1, "{list}");
        d.post("/api/estop", json!({})).await;
        let id = list[0]["id"].as_u64().unwrap();
        d.wait_state(id, Duration::from_secs(30), is_final).await;
        d.stop().await;
    });
}

#[test]
fn the_emergency_stop_answers_while_a_large_plan_is_computed() {
    multi().block_on(async {
        let d = TestDaemon::start(LabConfig::default(), SPEED, "estop-plan").await;
        let planning = {
            let client = d.client.clone();
            let url = d.url("/api/plans");
            tokio::spawn(async move {
                client
                    .post(url)
                    .bearer_auth(TOKEN)
                    .json(&json!({ "name": "swarm16" }))
                    .send()
                    .await
                    .map(|r| r.status().as_u16())
            })
        };
        tokio::time::sleep(Duration::from_millis(300)).await;
        let t0 = Instant::now();
        let (status, stop) = d.post("/api/estop", json!({})).await;
        let took = t0.elapsed();
        assert_eq!(status, 200, "{stop}");
        assert!(
            !planning.is_finished(),
            "the plan finished before the stop was asked: the test proves nothing"
        );
        assert!(
            took < Duration::from_millis(500),
            "e-stop took {took:?} during planning"
        );
        let (status, _) = d.get("/api/health").await;
        assert_eq!(status, 200);
        assert_eq!(planning.await.unwrap().unwrap(), 201);
        d.stop().await;
    });
}

/// A lab whose drones never pass the battery check (a full simulated battery is about 4.2 V).
fn unflyable(preflight_timeout_s: f64) -> LabConfig {
    let mut config = LabConfig::default();
    config.limits.preflight_vbat_v = 4.6;
    config.limits.preflight_timeout_s = preflight_timeout_s;
    config
}

#[test]
fn an_emergency_stop_during_preflight_keeps_every_drone_on_the_ground() {
    multi().block_on(async {
        let d = TestDaemon::start(unflyable(30.0), SPEED, "estop-preflight").await;
        let plan = d.plan("lab-square").await;
        let start = {
            let client = d.client.clone();
            let url = d.url("/api/flights");
            tokio::spawn(async move {
                let r = client
                    .post(url)
                    .bearer_auth(TOKEN)
                    .json(&json!({ "plan": plan }))
                    .send()
                    .await
                    .unwrap();
                (r.status().as_u16(), r.json::<Value>().await.unwrap())
            })
        };
        // Wait until the flight is in preflight.
        let until = Instant::now() + Duration::from_secs(20);
        let id = loop {
            let (_, list) = d.get("/api/flights").await;
            if let Some(f) = list.as_array().and_then(|l| l.first())
                && f["state"] == "preflight"
            {
                break f["id"].as_u64().unwrap();
            }
            assert!(Instant::now() < until, "never in preflight: {list}");
            tokio::time::sleep(Duration::from_millis(20)).await;
        };
        let (status, stop) = d.post("/api/estop", json!({})).await;
        assert_eq!(status, 200, "{stop}");
        assert_eq!(stop["flight"], id);
        assert_eq!(stop["unconfirmed"], json!([]), "{stop}");
        let (status, started) = start.await.unwrap();
        assert_eq!(
            (status, started["state"].as_str()),
            (202, Some("emergency_stopped")),
            "{started}"
        );
        let flight = d.wait_state(id, Duration::from_secs(30), is_final).await;
        assert_eq!(flight["state"], "emergency_stopped");
        let states = flight["report"]["states"].as_array().unwrap();
        assert!(!states.contains(&json!("takeoff")), "{states:?}");
        let (_, drones) = d.get("/api/drones").await;
        for drone in drones.as_array().unwrap() {
            assert_eq!(drone["motors_running"], false, "{drone}");
            assert!(drone["position"][2].as_f64().unwrap() < 0.05, "{drone}");
        }
        d.stop().await;
    });
}

#[test]
fn a_failed_preflight_is_422_naming_every_check_with_its_value() {
    multi().block_on(async {
        let d = TestDaemon::start(unflyable(0.5), SPEED, "preflight").await;
        let plan = d.plan("lab-square").await;
        let (status, body) = d.post("/api/flights", json!({ "plan": plan })).await;
        assert_eq!(status, 422, "{body}");
        let checks: Vec<&str> = body["checks"]
            .as_array()
            .unwrap()
            .iter()
            .filter_map(Value::as_str)
            .collect();
        for id in 1..=4 {
            assert!(
                checks
                    .iter()
                    .any(|c| c.contains(&format!("drone {id}: battery"))
                        && c.contains(" V below 4.60 V")),
                "drone {id}: {checks:?}"
            );
        }
        // The flight is over and the lab free again.
        let id = body["flight"].as_u64().unwrap();
        let (_, flight) = d.get(&format!("/api/flights/{id}")).await;
        assert_eq!(flight["state"], "aborted");
        let (status, health) = d.get("/api/health").await;
        assert_eq!((status, &health["active_flight"]), (200, &Value::Null));
        d.stop().await;
    });
}

#[test]
fn landing_on_command_lands_every_drone() {
    multi().block_on(async {
        let d = TestDaemon::start(LabConfig::default(), SPEED, "land").await;
        let plan = d.plan("lab-square").await;
        let (status, started) = d.post("/api/flights", json!({ "plan": plan })).await;
        assert_eq!(status, 202);
        let id = started["id"].as_u64().unwrap();
        d.wait_state(id, Duration::from_secs(30), |s| s == "formation")
            .await;
        let (status, body) = d.post(&format!("/api/flights/{id}/land"), json!({})).await;
        assert_eq!(status, 202, "{body}");
        let flight = d.wait_state(id, Duration::from_secs(30), is_final).await;
        let states = flight["report"]["states"].as_array().unwrap();
        assert!(states.contains(&json!("landing")), "{states:?}");
        assert_ne!(flight["state"], "emergency_stopped", "{flight}");
        let (_, drones) = d.get("/api/drones").await;
        for drone in drones.as_array().unwrap() {
            assert!(drone["position"][2].as_f64().unwrap() < 0.05, "{drone}");
        }
        let (status, _) = d.post(&format!("/api/flights/{id}/land"), json!({})).await;
        assert_eq!(status, 409, "an ended flight");
        d.stop().await;
    });
}

#[test]
fn the_openapi_document_lists_every_route_the_router_has() {
    multi().block_on(async {
        let d = TestDaemon::start(LabConfig::default(), SPEED, "openapi").await;
        let (status, doc) = d.get("/api/openapi.json").await;
        assert_eq!(status, 200);
        assert!(doc["openapi"].as_str().unwrap().starts_with("3."));
        let mut documented = BTreeSet::new();
        for (path, item) in doc["paths"].as_object().unwrap() {
            for method in item.as_object().unwrap().keys() {
                if ["get", "post", "put", "delete", "patch"].contains(&method.as_str()) {
                    documented.insert((method.to_uppercase(), path.clone()));
                }
            }
        }
        // The routes (and the page): every one documented, nothing else.
        let expected: BTreeSet<(String, String)> = [
            ("GET", "/"),
            ("GET", "/assets/{file}"),
            ("GET", "/api/openapi.json"),
            ("GET", "/api/health"),
            ("GET", "/api/lab"),
            ("GET", "/api/drones"),
            ("GET", "/api/scenarios"),
            ("POST", "/api/plans"),
            ("GET", "/api/plans/{id}"),
            ("GET", "/api/plans/{id}/svg"),
            ("POST", "/api/flights"),
            ("GET", "/api/flights"),
            ("GET", "/api/flights/{id}"),
            ("POST", "/api/flights/{id}/land"),
            ("POST", "/api/estop"),
            ("GET", "/api/recordings"),
            ("GET", "/api/recordings/{name}"),
            ("GET", "/api/recordings/{name}/report"),
            ("POST", "/api/replays"),
            ("GET", "/api/telemetry"),
        ]
        .into_iter()
        .map(|(m, p)| (m.to_owned(), p.to_owned()))
        .collect();
        assert_eq!(documented, expected);
        // And the router answers each documented operation (not 404 for the route, not 405):
        // the two come from one registration, this proves the document is the router's.
        for (method, path) in &documented {
            let concrete = path
                .replace("{id}", "999")
                .replace("{name}", "nope.mcap")
                .replace("{file}", "app.js");
            let request = d
                .client
                .request(method.parse().unwrap(), d.url(&concrete))
                .bearer_auth(TOKEN)
                .header("Content-Type", "application/json")
                .body("{}");
            let response = request.send().await.unwrap();
            let status = response.status().as_u16();
            let body: Value = response.json().await.unwrap_or(Value::Null);
            let route_missing = status == 405
                || (status == 404
                    && body["error"]
                        .as_str()
                        .is_some_and(|e| e.contains("no such route")));
            assert!(!route_missing, "{method} {concrete}: {status} {body}");
        }
        d.stop().await;
    });
}

#[test]
fn a_slow_telemetry_client_does_not_hold_up_the_others() {
    multi().block_on(async {
        let d = TestDaemon::start(LabConfig::default(), SPEED, "slow").await;
        // A client that never reads: the daemon must drop it, not wait for it.
        let (_stalled, _) =
            tokio_tungstenite::connect_async(format!("ws://{}/api/telemetry", d.addr))
                .await
                .unwrap();
        let snapshots = telemetry(&d, "snapshot", 30, Duration::from_secs(10)).await;
        assert!(
            snapshots.len() >= 30,
            "{} snapshots in 10 s",
            snapshots.len()
        );
        let t: Vec<u64> = snapshots
            .iter()
            .map(|s| s["t_unix_ms"].as_u64().unwrap())
            .collect();
        let span = (t[t.len() - 1] - t[0]) as f64 / 1e3;
        let rate = (t.len() - 1) as f64 / span;
        assert!((10.0..=30.0).contains(&rate), "{rate:.1} snapshots/s");
        d.stop().await;
    });
}
