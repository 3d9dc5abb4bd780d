//! The hardware lab of the tests, everything real but the air: `config/lab.toml` with a `usb`
//! radio whose dongles are emulated Crazyradios carrying the bytes to simulated Crazyflies
//! (the room), and `natnet` mocap from our NatNet server on loopback streaming their true
//! poses (Motive). Shared by `flight_hardware_path`, `flight_dry_run` and `api_lab`.

#![allow(dead_code)] // each test binary uses its share

use std::net::Ipv4Addr;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use crazyradio::crtp::{Setpoint, Uplink};
use crazyradio::emulated::{EmulatedDongle, EmulatedFirmware};
use crazyradio::link::RadioTarget;
use crazyradio::sim_link::{SimConfig, SimRadio};
use crazyradio::uri::{Dongle, RadioUri};
use crazyradio::usb::UsbDevice;
use crazyradio::{Packet, RadioError};
use formation_gs::flight::LabConfig;
use formation_gs::planner::plan::Plan;
use formation_gs::sim::crazyflie::{CrazyflieModel, SimCrazyflie, SimCrazyflieConfig};
use mocap::frame::{Quat, RigidBodyPose, Vec3};
use mocap::server::{NatNetServer, ServerConfig, ServerTransport};
use mocap::source::{FeedSource, PoseFeed, SystemClock};

pub const LOOPBACK: Ipv4Addr = Ipv4Addr::LOCALHOST;

pub fn free_port() -> u16 {
    let s = std::net::UdpSocket::bind((LOOPBACK, 0)).unwrap();
    s.local_addr().unwrap().port()
}

/// The `[mocap]` section of Motive at our loopback server on these ports.
pub fn natnet_section(command_port: u16, data_port: u16) -> String {
    format!(
        "kind = \"natnet\"\nserver = \"127.0.0.1\"\nlocal_interface = \"127.0.0.1\"\ntransport = \"unicast\"\ncommand_port = {command_port}\ndata_port = {data_port}\nup_axis = \"y\""
    )
}

/// The lab of `config/lab.toml` (four drones on two dongles) with a usb radio, Motive at
/// our loopback server, the given stand-ins, and a shorter vertical profile to keep CI fast.
pub fn hardware_lab(command_port: u16, data_port: u16, stand_ins: &[u32]) -> LabConfig {
    parse_hardware_lab(&hardware_lab_text(command_port, data_port, stand_ins))
}

/// [`hardware_lab`]'s TOML.
pub fn hardware_lab_text(command_port: u16, data_port: u16, stand_ins: &[u32]) -> String {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut text = std::fs::read_to_string(root.join("config/lab.toml"))
        .unwrap()
        .replace(
            "kind = \"sim\"\nrate_hz = 100.0",
            &natnet_section(command_port, data_port),
        )
        .replace("[radio]\n# \"sim\"", "[radio]\nkind = \"usb\"\n# \"sim\"")
        .replace("\nkind = \"sim\"\n# Keep", "\n# Keep")
        .replace("takeoff_duration_s = 2.5", "takeoff_duration_s = 1.5")
        .replace("hover_s = 1.0", "hover_s = 0.5")
        .replace("landing_duration_s = 2.5", "landing_duration_s = 1.5");
    for id in stand_ins {
        text = text.replace(
            &format!("body = \"cf{id}\"\n"),
            &format!("body = \"cf{id}\"\nstand_in = true\n"),
        );
    }
    text
}

/// A hardware lab's TOML, parsed and checked to be one (usb radio, NatNet mocap).
pub fn parse_hardware_lab(text: &str) -> LabConfig {
    let config = LabConfig::from_toml_str(text, "test lab").unwrap();
    assert_eq!(config.radio.kind.to_string(), "usb");
    assert_eq!(config.mocap.kind(), "natnet");
    config
}

/// The room: one emulated dongle per dongle index, the real (non-stand-in) drones as
/// simulated Crazyflies on its air.
pub struct Room {
    pub dongles: Vec<(u32, EmulatedDongle)>,
    pub drones: Vec<(u32, SimCrazyflie)>,
}

/// The room of `config`'s real drones at the plan's starts, each dongle with the firmware
/// `firmware` gives its index.
pub fn room(plan: &Plan, config: &LabConfig, firmware: impl Fn(u32) -> EmulatedFirmware) -> Room {
    let mut radios: Vec<(u32, SimRadio)> = Vec::new();
    let mut drones = Vec::new();
    for d in config.drones.iter().filter(|d| !d.stand_in) {
        let start = planned_start(plan, d.id);
        let uri: RadioUri = d.uri.parse().unwrap();
        let mut cf = SimCrazyflieConfig::new(
            CrazyflieModel::Cf21,
            uri.drone_id(),
            [start[0], start[1], 0.0],
        );
        cf.seed = u64::from(d.id);
        drones.push((d.id, install(&mut radios, &uri, cf)));
    }
    let dongles = radios
        .into_iter()
        .map(|(i, radio)| (i, EmulatedDongle::new(firmware(i), radio)))
        .collect();
    Room { dongles, drones }
}

/// Where drone `id` starts in `plan`.
pub fn planned_start(plan: &Plan, id: u32) -> [f64; 2] {
    plan.drones.iter().find(|p| p.id == id).unwrap().trajectory[0].p
}

/// A simulated Crazyflie at `uri`, on the simulated air of its dongle index in `radios`
/// (made on the first drone that names it).
pub fn install(
    radios: &mut Vec<(u32, SimRadio)>,
    uri: &RadioUri,
    cf: SimCrazyflieConfig,
) -> SimCrazyflie {
    let Dongle::Index(index) = uri.dongle else {
        panic!("test labs name dongles by index")
    };
    if !radios.iter().any(|(i, _)| *i == index) {
        radios.push((index, SimRadio::new(SimConfig::default())));
    }
    let radio = &mut radios.iter_mut().find(|(i, _)| *i == index).unwrap().1;
    let at = RadioTarget::new(uri.channel, uri.rate, uri.address);
    SimCrazyflie::install(radio, at, cf)
}

/// Motive on loopback: a unicast NatNet server streaming what the feed is given.
pub async fn motive(command_port: u16, data_port: u16) -> (NatNetServer, PoseFeed) {
    let (feed, source) = FeedSource::channel(64, SystemClock::shared());
    let server = NatNetServer::start(
        ServerConfig {
            bind: LOOPBACK,
            command_port,
            data_port,
            transport: ServerTransport::Unicast,
            ..ServerConfig::default()
        },
        Box::new(source),
    )
    .await
    .unwrap();
    (server, feed)
}

/// The world: advances the real drones on the wall clock and streams their true poses to
/// Motive at 100 Hz, until the returned handle is aborted.
pub fn run_world(drones: Vec<(u32, SimCrazyflie)>, feed: PoseFeed) -> tokio::task::JoinHandle<()> {
    run_world_to(drones, Arc::new(Mutex::new(feed)))
}

/// As [`run_world`], to whichever feed `feed` holds now (a restarted Motive has a new one).
pub fn run_world_to(
    drones: Vec<(u32, SimCrazyflie)>,
    feed: Arc<Mutex<PoseFeed>>,
) -> tokio::task::JoinHandle<()> {
    run_world_with(drones, feed, rigid_body)
}

/// The world loop itself: every 10 ms advances each drone to the wall clock and publishes
/// what `body` makes of it (its rigid body, after whatever the test watches).
pub fn run_world_with(
    drones: Vec<(u32, SimCrazyflie)>,
    feed: Arc<Mutex<PoseFeed>>,
    mut body: impl FnMut(u32, &SimCrazyflie) -> RigidBodyPose + Send + 'static,
) -> tokio::task::JoinHandle<()> {
    tokio::spawn(async move {
        let start = tokio::time::Instant::now();
        let mut tick = tokio::time::interval(Duration::from_millis(10));
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        loop {
            tick.tick().await;
            let t = start.elapsed();
            let bodies = drones
                .iter()
                .map(|(id, drone)| {
                    drone.advance_to(t);
                    body(*id, drone)
                })
                .collect();
            feed.lock().unwrap().publish(bodies);
        }
    })
}

/// `drone`'s true pose as Motive reports rigid body `cf<name>` (id `name`).
pub fn rigid_body(name: u32, drone: &SimCrazyflie) -> RigidBodyPose {
    let pose = drone.true_pose();
    let q = pose.orientation.quaternion();
    RigidBodyPose {
        id: name as i32,
        name: Some(format!("cf{name}").into()),
        position: Vec3::new(pose.position.x, pose.position.y, pose.position.z),
        orientation: Quat::new(q.i, q.j, q.k, q.w),
        tracking_valid: true,
        mean_error: Some(0.0002),
    }
}

/// Opens these emulated dongles by index, as rusb would open real ones (any other is not
/// found).
pub fn opener(
    dongles: &[(u32, EmulatedDongle)],
) -> impl Fn(&Dongle) -> Result<Box<dyn UsbDevice>, RadioError> + Send + Sync + 'static {
    let dongles = dongles.to_vec();
    move |wanted| {
        dongles
            .iter()
            .find(|(i, _)| matches!(wanted, Dongle::Index(w) if w == i))
            .map(|(_, d)| Box::new(d.clone()) as Box<dyn UsbDevice>)
            .ok_or(RadioError::NotFound)
    }
}

/// Full-state setpoints among the bytes a dongle took on bulk OUT.
pub fn full_state_setpoints(dongle: &EmulatedDongle) -> usize {
    dongle
        .written()
        .iter()
        .filter_map(|bytes| Packet::from_bytes(bytes).ok())
        .filter(|p| {
            matches!(
                Uplink::decode(p),
                Ok(Uplink::Setpoint(Setpoint::FullState(_)))
            )
        })
        .count()
}
