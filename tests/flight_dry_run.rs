//! Hardware-in-the-loop dry runs (`fly --dry-run`): lab-square assembled from a lab config
//! with `usb` radio and `natnet` mocap in [`FlightMode::DryRun`]. The dongles are
//! `crazyradio::emulated::EmulatedDongle`s whose air carries the bytes to simulated
//! Crazyflies standing on the bench; Motive is our NatNet server on loopback streaming those
//! bench drones' poses. The test reads back every byte the dongles took on bulk OUT and
//! decodes each packet's CRTP header: no setpoint, commander, high-level or arming packet
//! reached the bench, while the link checks, the battery log and the bench drones' own poses
//! did — and the bench drones never armed, spun a motor or left the floor, while the
//! stand-ins flew the plan to done.
//!
//! Also: a real part missing (a dongle, Motive) fails preflight naming it; swapped bodies
//! on the bench are refused by the identity check (the real mocap is what it sees); a dry
//! run on an all-simulated lab flies and says nothing was real.
//!
//! Real time on a real tokio runtime: the USB threads and the UDP sockets are real.

// Shared with the other flight tests; this one builds its own lab config.
#[allow(dead_code)]
mod flight_support;
mod hardware_support;

use hardware_support::{
    free_port, hardware_lab_text, install, motive, opener, parse_hardware_lab, planned_start,
    rigid_body, run_world_with,
};
use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use crazyradio::Packet;
use crazyradio::crtp::{Localization, SupervisorCommand, Uplink};
use crazyradio::emulated::{EmulatedDongle, EmulatedFirmware};
use crazyradio::packet::CrtpPort;
use crazyradio::safelink;
use crazyradio::sim_link::SimRadio;
use crazyradio::uri::RadioUri;
use formation_gs::flight::{
    AssembledLab, EventKind, Flight, FlightMode, FlightReport, FlightState, LabConfig, LabEnv,
    LabError, Pace, assemble,
};
use formation_gs::planner::plan::Plan;
use formation_gs::sim::crazyflie::supervisor::SupervisorState;
use formation_gs::sim::crazyflie::{CrazyflieModel, SimCrazyflie, SimCrazyflieConfig};
use mocap::source::PoseFeed;

/// The lab of `config/lab.toml` (four drones on two dongles) with a usb radio, Motive at
/// our loopback server, and a shorter vertical profile to keep CI fast.
fn lab(command_port: u16, data_port: u16) -> LabConfig {
    parse_hardware_lab(&lab_text(command_port, data_port))
}

fn lab_text(command_port: u16, data_port: u16) -> String {
    hardware_lab_text(command_port, data_port, &[])
        // Drone 4 a Crazyflie 2.1 Brushless: a live flight arms it through the supervisor.
        .replace(
            "body = \"cf4\"\n",
            "body = \"cf4\"\nmodel = \"cf21_brushless\"\n",
        )
}

/// The bench: one emulated dongle per dongle index, every drone of the lab a simulated
/// Crazyflie on its air, standing at its planned start.
struct Bench {
    dongles: Vec<(u32, EmulatedDongle)>,
    drones: Vec<(u32, SimCrazyflie)>,
}

fn bench(plan: &Plan, config: &LabConfig) -> Bench {
    let mut radios: Vec<(u32, SimRadio)> = Vec::new();
    let mut drones = Vec::new();
    for d in &config.drones {
        let uri: RadioUri = d.uri.parse().unwrap();
        let start = planned_start(plan, d.id);
        let model = if d.id == 4 {
            CrazyflieModel::Cf21Brushless
        } else {
            CrazyflieModel::Cf21
        };
        let mut cf = SimCrazyflieConfig::new(
            model,
            uri.drone_id(),
            // A few centimetres off the plan's start, as a drone put down by hand stands:
            // the stand-ins stand exactly on it, so the two are told apart.
            [start[0] + 0.03, start[1] - 0.02, 0.0],
        );
        cf.seed = 100 + u64::from(d.id);
        drones.push((d.id, install(&mut radios, &uri, cf)));
    }
    // Dongle 0 a PA on the development firmware Crazyswarm flashes, dongle 1 a Crazyradio
    // 2.0: both broadcast.
    let dongles = radios
        .into_iter()
        .map(|(i, radio)| {
            let firmware = if i == 0 {
                EmulatedFirmware::PA_99_55
            } else {
                EmulatedFirmware::RADIO2_5_4
            };
            (i, EmulatedDongle::new(firmware, radio))
        })
        .collect();
    Bench { dongles, drones }
}

/// What the bench drones did while the world ran: the highest any stood, the most any motor
/// was driven, whether the brushless one (which must be armed to fly; the others arm
/// themselves) was ever armed, whether any supervisor ever said flying.
#[derive(Debug, Default, Clone, Copy)]
struct Stillness {
    max_z: f64,
    max_motor: f64,
    armed: bool,
    flying: bool,
}

/// The world: advances the bench drones on the wall clock and streams their true poses to
/// Motive at 100 Hz (bodies `cf<id>`, or with `swap` two of them exchanged), until the
/// returned handle is aborted.
fn run_world(
    drones: Vec<(u32, SimCrazyflie)>,
    feed: PoseFeed,
    swap: Option<(u32, u32)>,
    still: Arc<Mutex<Stillness>>,
) -> tokio::task::JoinHandle<()> {
    run_world_with(drones, Arc::new(Mutex::new(feed)), move |id, drone| {
        let pose = drone.true_pose();
        let status = drone.status();
        {
            let mut s = still.lock().unwrap();
            s.max_z = s.max_z.max(pose.position.z);
            s.max_motor = status.motors.iter().copied().fold(s.max_motor, f64::max);
            s.armed |= status.armed && drone.config().model.requires_arming();
            s.flying |= matches!(
                status.supervisor,
                SupervisorState::Flying | SupervisorState::WarningLevelOut
            );
        }
        let name = match swap {
            Some((a, b)) if id == a => b,
            Some((a, b)) if id == b => a,
            _ => id,
        };
        rigid_body(name, drone)
    })
}

fn env_with(dongles: &[(u32, EmulatedDongle)]) -> LabEnv {
    LabEnv::new(Pace::RealTime)
        .with_mode(FlightMode::DryRun)
        .with_dongles(opener(dongles))
}

struct DryRun {
    report: FlightReport,
    bench: Bench,
    stand_ins: Vec<(u32, SimCrazyflie)>,
    parts: Vec<String>,
    still: Stillness,
}

async fn dry_run(swap: Option<(u32, u32)>) -> DryRun {
    let (command_port, data_port) = (free_port(), free_port());
    let plan = flight_support::lab_square();
    let config = lab(command_port, data_port);
    let bench = bench(&plan, &config);
    let (_server, feed) = motive(command_port, data_port).await;
    let still = Arc::new(Mutex::new(Stillness::default()));
    let world = run_world(bench.drones.clone(), feed, swap, still.clone());
    let env = env_with(&bench.dongles);
    let lab: AssembledLab = assemble(plan, &config, &env).await.unwrap();
    assert_eq!(lab.mode, FlightMode::DryRun);
    let parts = lab.parts.iter().map(ToString::to_string).collect();
    let stand_ins = lab.simulated.clone();
    let flight = Flight::new(lab.setup).unwrap();
    let report = flight.run().await;
    // A second more of the bench after the end: nothing starts late.
    tokio::time::sleep(Duration::from_millis(300)).await;
    world.abort();
    let still = *still.lock().unwrap();
    DryRun {
        report,
        bench,
        stand_ins,
        parts,
        still,
    }
}

/// Every packet one emulated dongle carried, sorted by what it is.
#[derive(Debug, Default)]
struct Inspected {
    bytes: usize,
    packets: usize,
    by_port: BTreeMap<String, usize>,
    /// Setpoints, commander, high-level, arming, crash recovery, parameter writes and
    /// whatever does not decode: none may reach the bench.
    forbidden: Vec<String>,
    protocol_requests: usize,
    log_requests: usize,
    packed_poses: usize,
    external_poses: usize,
    /// The highest z any forwarded pose carried (the bench drones stand on the floor; the
    /// stand-ins flew at 1 m).
    max_forwarded_z: f64,
    watchdogs: usize,
}

fn inspect(dongle: &EmulatedDongle) -> Inspected {
    let mut seen = Inspected::default();
    for bytes in dongle.written() {
        seen.bytes += bytes.len();
        seen.packets += 1;
        let Some(&header) = bytes.first() else {
            seen.forbidden.push("an empty transfer".into());
            continue;
        };
        // The CRTP header: port in bits 7..4, channel in bits 1..0.
        let (port, channel) = (header >> 4, header & 0x03);
        let name = CrtpPort::from_number(port)
            .map_or_else(|| format!("port {port}"), |p| format!("{p:?}"));
        *seen.by_port.entry(format!("{name}/{channel}")).or_default() += 1;
        let Ok(packet) = Packet::from_bytes(&bytes) else {
            seen.forbidden.push(format!("undecodable {bytes:02X?}"));
            continue;
        };
        match CrtpPort::from_number(port) {
            Some(
                CrtpPort::GenericSetpoint | CrtpPort::Commander | CrtpPort::HighLevelCommander,
            ) => {
                seen.forbidden
                    .push(format!("{name}/{channel} {bytes:02X?}"));
                continue;
            }
            Some(CrtpPort::Param) if channel >= 2 => {
                seen.forbidden.push(format!("param write {bytes:02X?}"));
                continue;
            }
            // The null poll, and the safelink handshake the driver itself sends (a link
            // check: it only agrees the sequence bits).
            Some(CrtpPort::Link) if channel == 3 => {
                if !packet.payload().is_empty() && bytes[..] != safelink::ENABLE_REQUEST {
                    seen.forbidden.push(format!("link service {bytes:02X?}"));
                }
                continue;
            }
            _ => {}
        }
        match Uplink::decode(&packet) {
            Ok(Uplink::ProtocolVersionRequest) => seen.protocol_requests += 1,
            Ok(Uplink::Log(_)) => seen.log_requests += 1,
            Ok(Uplink::Localization(Localization::PackedPoses(poses))) => {
                seen.packed_poses += 1;
                for item in poses.items() {
                    seen.max_forwarded_z = seen.max_forwarded_z.max(item.position[2]);
                }
            }
            Ok(Uplink::Localization(Localization::ExternalPose { position, .. })) => {
                seen.external_poses += 1;
                seen.max_forwarded_z = seen.max_forwarded_z.max(position[2]);
            }
            Ok(Uplink::Supervisor {
                command: SupervisorCommand::EmergencyStopWatchdog,
                ..
            }) => seen.watchdogs += 1,
            Ok(Uplink::Supervisor {
                command: SupervisorCommand::EmergencyStop | SupervisorCommand::StateRequest,
                ..
            })
            | Ok(Uplink::Echo(_)) => {}
            other => seen
                .forbidden
                .push(format!("{name}/{channel} {other:?} {bytes:02X?}")),
        }
    }
    seen
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_dry_run_of_lab_square_reaches_done_and_no_byte_to_the_bench_could_spin_a_motor() {
    let run = dry_run(None).await;
    let report = &run.report;
    let timeline: Vec<String> = report.events.iter().map(ToString::to_string).collect();
    assert_eq!(
        report.final_state,
        FlightState::Done,
        "{}",
        timeline.join("\n")
    );

    // Every byte the two dongles took, decoded.
    let mut totals = (0, 0);
    for (i, dongle) in &run.bench.dongles {
        let seen = inspect(dongle);
        eprintln!(
            "dongle {i}: {} bulk OUT transfers, {} bytes; by port/channel {:?}; {} protocol-version and {} log requests, {} packed-pose broadcasts, {} external poses, {} watchdog refreshes, highest forwarded z {:.3} m",
            seen.packets,
            seen.bytes,
            seen.by_port,
            seen.protocol_requests,
            seen.log_requests,
            seen.packed_poses,
            seen.external_poses,
            seen.watchdogs,
            seen.max_forwarded_z
        );
        totals.0 += seen.packets;
        totals.1 += seen.bytes;
        assert!(
            seen.forbidden.is_empty(),
            "dongle {i} carried {} packets that could move a drone: {:?}",
            seen.forbidden.len(),
            &seen.forbidden[..seen.forbidden.len().min(5)]
        );
        // The link checks and the battery log reached the bench (two drones per dongle)...
        assert!(seen.protocol_requests >= 2, "{seen:?}");
        assert!(seen.log_requests >= 2 * 3, "{seen:?}");
        // ...and so did the bench drones' own poses, the whole flight long: a broadcast
        // per tick, each carrying the poses of the drones standing on the floor.
        assert!(seen.packed_poses > 500, "{seen:?}");
        assert!(seen.max_forwarded_z < 0.05, "{seen:?}");
        assert!(seen.watchdogs > 0, "{seen:?}");
    }
    eprintln!(
        "inspected {} transfers, {} bytes in all",
        totals.0, totals.1
    );

    // The bench drones never armed, spun a motor or left the floor, and stand where they
    // were put; the stand-ins flew lab-square and landed.
    assert!(!run.still.armed && !run.still.flying, "{:?}", run.still);
    assert!(run.still.max_motor == 0.0, "{:?}", run.still);
    assert!(run.still.max_z < 0.02, "{:?}", run.still);
    assert_eq!(run.stand_ins.len(), 4);
    for (id, cf) in &run.stand_ins {
        let p = cf.true_pose().position;
        assert!(p.z < 0.05, "stand-in {id} not landed: {p:?}");
    }
    let (_, cf2) = run.stand_ins.iter().find(|(id, _)| *id == 2).unwrap();
    let p = cf2.true_pose().position;
    assert!((p.x - 1.5).abs() < 0.2 && (p.y - 2.5).abs() < 0.2, "{p:?}");
    // What the detectors and the report saw is the stand-ins' flight: tracked close to the
    // plan, hundreds of samples.
    for d in &report.drones {
        assert!(d.samples > 100, "drone {}: {} samples", d.id, d.samples);
        assert!(d.rms_error_mm < 60.0, "drone {}: {}", d.id, d.rms_error_mm);
    }

    // The report says it was a dry run, which parts were real, and per bench drone what
    // reached it and what was kept from it.
    assert_eq!(report.lab.mode, FlightMode::DryRun);
    assert!(report.lab.has_real_parts());
    assert!(
        report.lab.parts.iter().all(|p| p.real),
        "{:?}",
        report.lab.parts
    );
    assert!(
        run.parts[0].contains("dry run: drones 1, 2 on the bench"),
        "{:?}",
        run.parts
    );
    assert!(run.parts[2].starts_with("mocap (real)"), "{:?}", run.parts);
    assert_eq!(report.lab.bench.len(), 4);
    for b in &report.lab.bench {
        eprintln!("{b:?}");
        assert!(b.sent > 100 && b.acked * 10 >= b.sent * 9, "{b:?}");
        let setpoints = b
            .refused
            .iter()
            .find(|(k, _)| k == "setpoint")
            .map(|(_, n)| *n);
        assert!(setpoints.is_some_and(|n| n > 300), "{b:?}");
        assert!(b.refused.iter().any(|(k, _)| k == "high-level"), "{b:?}");
        // The brushless drone's arming request was kept from it too.
        if b.id == 4 {
            assert!(b.refused.iter().any(|(k, _)| k == "arming"), "{b:?}");
        }
        assert!(b.last_vbat.is_some_and(|v| v > 3.7), "{b:?}");
        assert!(b.handed_over_at_s.is_some(), "{b:?}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn swapped_bodies_on_the_bench_are_refused_by_the_identity_check() {
    // Motive sees cf1 where drone 2 stands and cf2 where drone 1 does: the real mocap is
    // what the at-start and identity checks look at, so the dry run stops at preflight.
    let run = dry_run(Some((1, 2))).await;
    assert_eq!(run.report.final_state, FlightState::Aborted);
    let swapped = run
        .report
        .events
        .iter()
        .filter(|e| e.kind == EventKind::Preflight && e.message.contains("swapped"))
        .count();
    assert!(swapped >= 2, "{:?}", run.report.events);
    assert!(
        run.still.max_motor == 0.0 && !run.still.armed && !run.still.flying,
        "{:?}",
        run.still
    );
    for (i, dongle) in &run.bench.dongles {
        assert!(inspect(dongle).forbidden.is_empty(), "dongle {i}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_dry_run_with_a_real_part_missing_fails_preflight_naming_it() {
    // Dongle 1 is not plugged in.
    let plan = flight_support::lab_square();
    let (command_port, data_port) = (free_port(), free_port());
    let config = lab(command_port, data_port);
    let bench = bench(&plan, &config);
    let (_server, _feed) = motive(command_port, data_port).await;
    let err = assemble(plan.clone(), &config, &env_with(&bench.dongles[..1]))
        .await
        .err()
        .unwrap();
    assert!(matches!(err, LabError::Dongle { drone: 3, .. }), "{err:?}");
    assert!(err.is_preflight());
    let message = err.to_string();
    assert!(message.contains("radio://1/90/2M/E7E7E7E703"), "{message}");
    assert!(!message.contains('\n'), "{message}");

    // No Motive at the configured address: the dry run fails naming the server.
    let config = lab(free_port(), free_port());
    let err = assemble(plan, &config, &env_with(&bench.dongles))
        .await
        .err()
        .unwrap();
    assert!(matches!(err, LabError::Mocap(_)), "{err:?}");
    assert!(err.is_preflight());
    let message = err.to_string();
    assert!(message.starts_with("preflight: mocap"), "{message}");
    assert!(message.contains("127.0.0.1"), "{message}");
    assert!(!message.contains('\n'), "{message}");
}

#[tokio::test(start_paused = true)]
async fn a_dry_run_on_an_all_simulated_lab_flies_and_says_nothing_was_real() {
    let env = LabEnv::new(Pace::Unpaced).with_mode(FlightMode::DryRun);
    let lab = assemble(flight_support::lab_square(), &flight_support::lab(), &env)
        .await
        .unwrap();
    assert_eq!(lab.mode, FlightMode::DryRun);
    assert!(!lab.has_real_parts());
    let report = Flight::new(lab.setup).unwrap().run().await;
    assert_eq!(report.final_state, FlightState::Done, "{:?}", report.events);
    assert_eq!(report.lab.mode, FlightMode::DryRun);
    assert!(!report.lab.has_real_parts());
    assert!(report.lab.bench.is_empty());
    // The JSON report carries it too.
    let json = serde_json::to_value(&report).unwrap();
    assert_eq!(json["lab"]["mode"], "dry-run");
}

// ---- `formation-gs fly --dry-run` ----

const BIN: &str = env!("CARGO_BIN_EXE_formation-gs");

fn fly_cli(lab: &std::path::Path, args: &[&str]) -> (i32, String, String) {
    let out = std::process::Command::new(BIN)
        .arg("fly")
        .arg(flight_support::root().join("config/scenarios/lab-square.toml"))
        .arg("--lab")
        .arg(lab)
        .arg("--dry-run")
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn fly_dry_run_on_the_simulated_lab_says_so_and_a_missing_part_is_one_line() {
    let root = flight_support::root();
    let dir = std::env::temp_dir().join(format!("formation-gs-dry-run-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let json = dir.join("report.json");

    // All simulated: it flies, and says nothing was real.
    let (code, stdout, stderr) = fly_cli(
        &root.join("config/lab.toml"),
        &["--speed", "0", "--json", json.to_str().unwrap()],
    );
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    assert!(
        stdout.starts_with("dry run of lab-square on an all-simulated lab: no part is real"),
        "{stdout}"
    );
    assert!(stdout.contains("ended done"), "{stdout}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(report["lab"]["mode"], "dry-run");
    assert_eq!(report["lab"]["parts"][0]["real"], false);

    // No Crazyradio here: the dry run fails preflight in one line naming the dongle.
    let (code, stdout, stderr) = fly_cli(&root.join("config/lab.toml"), &["--radio", "usb"]);
    assert_eq!(code, 1, "{stdout}\n{stderr}");
    let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "{stderr}");
    assert!(lines[0].contains("preflight"), "{stderr}");
    assert!(lines[0].contains("radio://0/80/2M/E7E7E7E701"), "{stderr}");

    // No Motive at the lab file's address: one line naming the server.
    let (command_port, data_port) = (free_port(), free_port());
    let natnet = dir.join("natnet-lab.toml");
    std::fs::write(&natnet, lab_text(command_port, data_port)).unwrap();
    let (code, stdout, stderr) = fly_cli(&natnet, &["--radio", "sim"]);
    assert_eq!(code, 1, "{stdout}\n{stderr}");
    let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "{stderr}");
    assert!(lines[0].contains("preflight: mocap"), "{stderr}");
    assert!(
        lines[0].contains(&format!("127.0.0.1:{command_port}")),
        "{stderr}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
