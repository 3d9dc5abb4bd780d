//! The simulated Crazyflie: a [`Peer`] of the simulated radio that answers the very CRTP
//! bytes a real Crazyflie would, flying the stand-in model and controller.
//!
//! It keeps the firmware's behaviour wherever a ground station can tell: safelink on the
//! radio; the commander's priorities (streaming setpoints outrank the high-level commander
//! until notify-setpoint-stop); the supervisor's state machine with the commander watchdog
//! (level out after 500 ms without a setpoint, motors cut and locked after 2000 ms), arming
//! (required on the 2.1 Brushless), the emergency stop that latches until reboot and its
//! 1000 ms watchdog; the high-level commander's smooth takeoff, land and go-to; external
//! positions fed to the state estimate the controller flies on; and `pm.vbat` streamed by
//! the log subsystem from a battery that sags with load and flight time. Replies travel as
//! ack payloads, so a ground station polls for them as it must with real hardware.
//!
//! Time is simulated: the owner advances each drone with [`SimCrazyflie::advance_to`] (or a
//! whole [`SimFleet`] at once), the firmware's 1 kHz loop runs that many ticks, and packets
//! take effect at the drone's current time. Everything random (sensor bias and noise) is
//! drawn from the configured seed, so a run repeats exactly. Link-level loss and hardware
//! retries are the simulated radio's business ([`crazyradio::sim_link::SimConfig`]), not
//! the drone's.
//!
//! Layout: [`commander`] (setpoint slot, priorities, setpoint modes), [`high_level`]
//! (on-board planner), [`supervisor`] (state machine), [`estimator`], [`battery`], [`log`]
//! (TOC and blocks); this module wires them into the firmware's loop and CRTP dispatch.
//!
//! Firmware version modelled: crazyflie-firmware with CRTP protocol 12 (2025 and later):
//! notify-setpoint-stop relaxes the priority at once (its remain-valid time is ignored, as
//! the firmware's own comment says, an artifact of the old pull-based high-level commander),
//! and a streaming setpoint stops the high-level planner, so after a hand-back the planner
//! asks for the motors off unless a high-level command follows within its next 10 ms tick.

pub mod battery;
pub mod commander;
pub mod estimator;
pub mod high_level;
pub mod log;
pub mod supervisor;

use std::collections::VecDeque;
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::Duration;

use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crazyradio::Packet;
use crazyradio::crtp::{
    Downlink, HighLevel as HighLevelCommand, Localization, SupervisorCommand, SupervisorReply,
    SupervisorState as StateBits, Uplink,
};
use crazyradio::link::{AckPayload, RadioTarget};
use crazyradio::safelink::CrazyflieSafelink;
use crazyradio::sim_link::{Peer, SimRadio};

use battery::Battery;
pub use battery::BatteryConfig;
use commander::{Commander, Demand, PRIORITY_CRTP, PRIORITY_HIGH_LEVEL, Tracker};
use estimator::Estimator;
pub use estimator::EstimatorConfig;
use high_level::{HighLevel, PlannerState};
use log::LogService;
pub use supervisor::SupervisorState;
use supervisor::{Conditions, Supervisor};

use super::params::CrazyflieParams;
use super::quadrotor::{QuadState, Quadrotor};
use super::smc::{SmcConfig, SmcController};

/// The firmware's main loop period (1 kHz).
pub const TICK: Duration = Duration::from_millis(1);
/// The high-level commander runs every this many ticks (`RATE_HL_COMMANDER` = 100 Hz).
pub const HIGH_LEVEL_EVERY_MS: u64 = 10;
/// Downlink packets waiting for an ack to carry them; when full, new ones are dropped, as a
/// non-blocking `crtpSendPacket` does with a full TX queue.
pub const TX_QUEUE_LEN: usize = 32;
/// The CRTP protocol version reported by default (supervisor port available).
pub const PROTOCOL_VERSION: i32 = 12;

/// Which Crazyflie is simulated. Both fly the Crazyflie 2.1 airframe of
/// [`CrazyflieParams::CRAZYFLIE_2_1`] unless the config says otherwise; they differ in arming.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CrazyflieModel {
    /// Crazyflie 2.0/2.1: arms itself once the preflight checks pass.
    Cf21,
    /// Crazyflie 2.1 Brushless: must be armed over the supervisor port before it flies.
    Cf21Brushless,
}

impl CrazyflieModel {
    pub fn requires_arming(self) -> bool {
        matches!(self, CrazyflieModel::Cf21Brushless)
    }
}

/// One simulated Crazyflie.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimCrazyflieConfig {
    pub model: CrazyflieModel,
    /// The last byte of its radio address: its id in packed position and pose broadcasts.
    pub id: u8,
    /// Where it stands at boot, m (on the floor at z = 0 unless higher).
    pub initial_position: [f64; 3],
    /// Heading at boot, rad.
    #[serde(default)]
    pub initial_yaw: f64,
    #[serde(default)]
    pub params: CrazyflieParams,
    #[serde(default)]
    pub controller: SmcConfig,
    #[serde(default)]
    pub estimator: EstimatorConfig,
    #[serde(default)]
    pub battery: BatteryConfig,
    /// Seed of the sensor draws.
    #[serde(default)]
    pub seed: u64,
    #[serde(default = "default_protocol_version")]
    pub protocol_version: i32,
}

fn default_protocol_version() -> i32 {
    PROTOCOL_VERSION
}

impl SimCrazyflieConfig {
    /// A `model` with id `id` at `position`, every other setting at its default.
    pub fn new(model: CrazyflieModel, id: u8, position: [f64; 3]) -> Self {
        Self {
            model,
            id,
            initial_position: position,
            initial_yaw: 0.0,
            params: CrazyflieParams::default(),
            controller: SmcConfig::default(),
            estimator: EstimatorConfig::default(),
            battery: BatteryConfig::default(),
            seed: u64::from(id),
            protocol_version: PROTOCOL_VERSION,
        }
    }
}

/// Where the drone really is: what a simulated motion-capture system reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruePose {
    /// The drone's simulated time.
    pub time: Duration,
    /// m, world frame.
    pub position: Vector3<f64>,
    /// m/s.
    pub velocity: Vector3<f64>,
    /// Body to world.
    pub orientation: UnitQuaternion<f64>,
}

/// What the simulated firmware is doing, for displays and diagnostics (tests of behaviour
/// read the same facts over CRTP instead).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimStatus {
    pub supervisor: SupervisorState,
    pub armed: bool,
    pub planner: PlannerState,
    /// Terminal voltage, V.
    pub vbat: f64,
    pub estimated_position: Vector3<f64>,
    pub motors: [f64; 4],
}

/// Counts of what reached the simulated firmware.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PeerCounters {
    /// Uplink packets handed to the CRTP stack and understood.
    pub delivered: u64,
    /// Packets on ports or with contents this stand-in does not handle (ignored, as the
    /// firmware ignores what it does not know).
    pub ignored: u64,
    /// Broadcast packets heard.
    pub broadcasts: u64,
    /// Downlink packets dropped because the TX queue was full.
    pub downlink_dropped: u64,
}

/// A simulated Crazyflie. Cloning gives another handle on the same drone: one goes into the
/// [`SimRadio`] as its [`Peer`], the others advance time and read the true pose.
#[derive(Clone)]
pub struct SimCrazyflie {
    firmware: Arc<Mutex<Firmware>>,
}

impl std::fmt::Debug for SimCrazyflie {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let fw = self.lock();
        f.debug_struct("SimCrazyflie")
            .field("id", &fw.config.id)
            .field("time_ms", &fw.tick)
            .field("supervisor", &fw.supervisor.state())
            .finish()
    }
}

impl SimCrazyflie {
    /// A drone just booted (time zero).
    pub fn new(config: SimCrazyflieConfig) -> Self {
        Self {
            firmware: Arc::new(Mutex::new(Firmware::new(config))),
        }
    }

    /// Creates a drone and puts it on `radio` at `at`. Returns the handle to drive it with.
    pub fn install(radio: &mut SimRadio, at: RadioTarget, config: SimCrazyflieConfig) -> Self {
        let drone = Self::new(config);
        radio.add_peer(at, drone.peer());
        drone
    }

    /// A handle to give the simulated radio.
    pub fn peer(&self) -> Box<dyn Peer> {
        Box::new(self.clone())
    }

    fn lock(&self) -> MutexGuard<'_, Firmware> {
        // A panic in another holder leaves the firmware state as consistent as any step.
        self.firmware.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Runs the firmware loop until its clock reads `t` (whole milliseconds; an earlier `t`
    /// does nothing).
    pub fn advance_to(&self, t: Duration) {
        let target = t.as_millis().min(u128::from(u64::MAX)) as u64;
        let mut fw = self.lock();
        while fw.tick < target {
            fw.step();
        }
    }

    /// Power-cycles the drone where it lies: the firmware starts over (supervisor, commander,
    /// planner, estimate, log blocks, safelink, emergency stops all reset) while the airframe,
    /// its battery and the simulated clock carry on. What clears a locked supervisor.
    pub fn reboot(&self) {
        let mut fw = self.lock();
        let mut config = fw.config;
        let state = fw.quad.state;
        config.initial_position = state.position.into();
        config.initial_yaw = state.attitude.z;
        let mut fresh = Firmware::new(config);
        fresh.tick = fw.tick;
        fresh.quad.state = QuadState::at_rest(state.position, state.attitude.z);
        fresh.battery = fw.battery.clone();
        fresh.counters = fw.counters;
        *fw = fresh;
    }

    /// Runs the firmware loop for `dt`.
    pub fn step(&self, dt: Duration) {
        let t = self.time() + dt;
        self.advance_to(t);
    }

    /// The drone's simulated time since boot.
    pub fn time(&self) -> Duration {
        Duration::from_millis(self.lock().tick)
    }

    pub fn true_pose(&self) -> TruePose {
        self.lock().true_pose()
    }

    pub fn status(&self) -> SimStatus {
        self.lock().status()
    }

    pub fn counters(&self) -> PeerCounters {
        self.lock().counters
    }

    pub fn config(&self) -> SimCrazyflieConfig {
        self.lock().config
    }
}

impl Peer for SimCrazyflie {
    fn receive(&mut self, uplink: &[u8]) -> Option<AckPayload> {
        Some(self.lock().receive(uplink))
    }

    fn receive_broadcast(&mut self, packet: &[u8]) {
        let mut fw = self.lock();
        fw.counters.broadcasts += 1;
        fw.deliver(packet, true);
    }
}

/// Several simulated Crazyflies on one simulated radio, advanced together: what a flight
/// runtime without hardware holds, and where a simulated mocap reads the true poses.
#[derive(Debug, Clone, Default)]
pub struct SimFleet {
    drones: Vec<(RadioTarget, SimCrazyflie)>,
}

impl SimFleet {
    pub fn new() -> Self {
        Self::default()
    }

    /// Creates a drone at `at` on `radio` and adds it to the fleet.
    pub fn add(
        &mut self,
        radio: &mut SimRadio,
        at: RadioTarget,
        config: SimCrazyflieConfig,
    ) -> SimCrazyflie {
        let drone = SimCrazyflie::install(radio, at, config);
        self.drones.push((at, drone.clone()));
        drone
    }

    pub fn drones(&self) -> &[(RadioTarget, SimCrazyflie)] {
        &self.drones
    }

    /// Advances every drone to `t`.
    pub fn advance_to(&self, t: Duration) {
        for (_, drone) in &self.drones {
            drone.advance_to(t);
        }
    }

    /// Every drone's true pose, with its id, in the order they were added.
    pub fn true_poses(&self) -> Vec<(u8, TruePose)> {
        self.drones
            .iter()
            .map(|(at, drone)| (at.address[4], drone.true_pose()))
            .collect()
    }
}

/// The simulated firmware of one drone.
struct Firmware {
    config: SimCrazyflieConfig,
    /// Milliseconds since boot: the firmware's tick count.
    tick: u64,
    quad: Quadrotor,
    controller: SmcController,
    tracker: Tracker,
    estimator: Estimator,
    commander: Commander,
    high_level: HighLevel,
    supervisor: Supervisor,
    battery: Battery,
    log: LogService,
    safelink: CrazyflieSafelink,
    outbox: VecDeque<AckPayload>,
    /// The last tick with a motor above idle (the supervisor's "is flying" check).
    latest_thrust_ms: Option<u64>,
    emergency_stop: bool,
    emergency_stop_watchdog_ms: Option<u64>,
    counters: PeerCounters,
}

impl Firmware {
    fn new(config: SimCrazyflieConfig) -> Self {
        let initial =
            QuadState::at_rest(Vector3::from(config.initial_position), config.initial_yaw);
        Self {
            tick: 0,
            quad: Quadrotor::new(config.params, initial),
            controller: SmcController::new(config.params, config.controller),
            tracker: Tracker::default(),
            estimator: Estimator::new(config.estimator, &initial, config.seed),
            commander: Commander::default(),
            high_level: HighLevel::new(&initial),
            supervisor: Supervisor::new(!config.model.requires_arming()),
            battery: Battery::new(config.battery),
            log: LogService::default(),
            safelink: CrazyflieSafelink::new(),
            outbox: VecDeque::new(),
            latest_thrust_ms: None,
            emergency_stop: false,
            emergency_stop_watchdog_ms: None,
            counters: PeerCounters::default(),
            config,
        }
    }

    fn seconds(&self) -> f64 {
        self.tick as f64 / 1000.0
    }

    fn estimate(&self) -> QuadState {
        self.estimator.estimate(&self.quad.state)
    }

    /// One tick of the stabilizer loop, in the firmware's order: high-level commander,
    /// commander, supervisor, supervisor override, controller and motors; then the sensors
    /// and the log.
    fn step(&mut self) {
        let now = self.tick;
        let estimate = self.estimate();
        if now.is_multiple_of(HIGH_LEVEL_EVERY_MS)
            && let Some(demand) = self.high_level.tick(&estimate, self.seconds())
        {
            self.commander.set(demand, PRIORITY_HIGH_LEVEL, now);
        }
        if now.is_multiple_of(supervisor::UPDATE_EVERY_MS) {
            let age = self.commander.age_ms(now);
            self.supervisor.update(Conditions {
                armed: self.supervisor.is_armed(),
                is_flying: self
                    .latest_thrust_ms
                    .is_some_and(|t| now - t < supervisor::IS_FLYING_HYSTERESIS_MS),
                commander_wdt_warning: age > supervisor::WDT_TIMEOUT_STABILIZE_MS,
                commander_wdt_timeout: age > supervisor::WDT_TIMEOUT_SHUTDOWN_MS,
                emergency_stop: self.emergency_stop
                    || self
                        .emergency_stop_watchdog_ms
                        .is_some_and(|t| now >= t + supervisor::EMERGENCY_STOP_WATCHDOG_TIMEOUT_MS),
            });
            self.high_level
                .set_blocked(!self.supervisor.motors_allowed());
        }
        let demand = match self.supervisor.state() {
            SupervisorState::ReadyToFly | SupervisorState::Landed | SupervisorState::Flying => {
                self.commander.demand()
            }
            SupervisorState::WarningLevelOut => self.commander.demand().leveled(),
            _ => Demand::NULL,
        };

        let dt = TICK.as_secs_f64();
        let velocity_before = self.quad.state.velocity;
        match self.tracker.setpoint(&demand, &estimate, dt) {
            Some(setpoint) => {
                let wrench = self.controller.update(&setpoint, &estimate, dt);
                self.quad.step_wrench(&wrench, dt);
            }
            None => {
                self.controller.reset();
                self.quad.step_motors([0.0; 4], dt);
            }
        }
        let acceleration = (self.quad.state.velocity - velocity_before) / dt;
        self.estimator.predict(&acceleration, dt);
        let motors = self.quad.motors();
        if motors.iter().any(|&f| f > 0.0) {
            self.latest_thrust_ms = Some(now);
        }
        self.battery
            .step(&motors, self.config.params.hover_thrust() / 4.0, dt);
        self.tick += 1;

        if self.log.any_due(self.tick) {
            let values = self.log_values();
            for reply in self.log.due(self.tick, &values) {
                self.send(Downlink::Log(reply));
            }
        }
    }

    fn log_values(&self) -> log::Values {
        let p = self.estimator.position();
        let var = self.estimator.position_variance();
        [
            self.battery.voltage(),
            f64::from(self.battery.pm_state()),
            p.x,
            p.y,
            p.z,
            var.x,
            var.y,
            var.z,
            f64::from(self.info_bitfield()),
        ]
    }

    /// The supervisor's info bitfield (`supervisor.info`, and the state reply).
    fn info_bitfield(&self) -> u16 {
        let s = &self.supervisor;
        let planner = self.high_level.state();
        let bits = [
            s.can_arm(),
            s.is_armed(),
            s.auto_arming(),
            s.motors_allowed(),
            s.is_flying(),
            false, // tumbled: not modelled
            s.is_locked(),
            false, // crashed: not modelled
            matches!(planner, PlannerState::Flying | PlannerState::Landing),
            self.high_level.is_finished(self.seconds()),
            planner == PlannerState::Disabled,
        ];
        bits.iter()
            .enumerate()
            .fold(0u16, |acc, (i, &b)| acc | (u16::from(b) << i))
    }

    /// One uplink packet off the air: safelink first (the ack carries what was queued
    /// before), then the CRTP stack.
    fn receive(&mut self, uplink: &[u8]) -> AckPayload {
        let outcome = self.safelink.on_uplink(uplink, &mut self.outbox);
        if let Some(bytes) = outcome.deliver {
            self.deliver(bytes, false);
        }
        outcome.ack
    }

    fn deliver(&mut self, bytes: &[u8], broadcast: bool) {
        let Ok(packet) = Packet::from_bytes(bytes) else {
            self.counters.ignored += 1;
            return;
        };
        if packet.is_null() {
            return;
        }
        match Uplink::decode(&packet) {
            Ok(message) => {
                if !broadcast {
                    self.counters.delivered += 1;
                }
                self.handle(message);
            }
            Err(_) => self.counters.ignored += 1,
        }
    }

    fn handle(&mut self, message: Uplink) {
        let now = self.tick;
        match message {
            Uplink::Setpoint(setpoint) => {
                if self
                    .commander
                    .set(Demand::from_crtp(&setpoint), PRIORITY_CRTP, now)
                {
                    self.high_level.stop();
                }
            }
            Uplink::NotifySetpointStop { .. } => {
                self.commander.relax();
                let estimate = self.estimate();
                self.high_level.tell_state(&estimate);
            }
            Uplink::Localization(localization) => self.localize(&localization),
            Uplink::HighLevel(command) => {
                let code = self.high_level.command(&command, self.seconds());
                self.answer_high_level(&command, code);
            }
            Uplink::Supervisor { command, legacy } => match command {
                SupervisorCommand::Arm(arm) => {
                    let success = self.supervisor.request_arming(arm);
                    if !legacy {
                        let armed = self.supervisor.is_armed();
                        self.send(Downlink::Supervisor(SupervisorReply::Arm {
                            success,
                            armed,
                        }));
                    }
                }
                SupervisorCommand::CrashRecovery => {
                    if !legacy {
                        self.send(Downlink::Supervisor(SupervisorReply::CrashRecovery {
                            success: true,
                            recovered: true,
                        }));
                    }
                }
                SupervisorCommand::EmergencyStop => self.emergency_stop = true,
                SupervisorCommand::EmergencyStopWatchdog => {
                    self.emergency_stop_watchdog_ms = Some(now);
                }
                SupervisorCommand::StateRequest => {
                    let bits = StateBits(self.info_bitfield());
                    self.send(Downlink::Supervisor(SupervisorReply::State(bits)));
                }
            },
            Uplink::Log(request) => {
                if let Some(reply) = self.log.handle(&request, now) {
                    self.send(Downlink::Log(reply));
                }
            }
            Uplink::ProtocolVersionRequest => {
                self.send(Downlink::ProtocolVersion(self.config.protocol_version));
            }
            Uplink::Echo(data) => self.send(Downlink::Echo(data)),
        }
    }

    fn localize(&mut self, localization: &Localization) {
        let id = self.config.id;
        match localization {
            Localization::ExternalPosition { position }
            | Localization::ExternalPose { position, .. } => {
                self.estimator.correct_position(&Vector3::from(*position));
            }
            Localization::PackedPoses(poses) => {
                for pose in poses.items().filter(|p| p.id == id) {
                    self.estimator
                        .correct_position(&Vector3::from(pose.position));
                }
            }
            Localization::PackedPositions(positions) => {
                for item in positions.items().filter(|p| p.id == id) {
                    self.estimator
                        .correct_position(&Vector3::from(item.position));
                }
            }
        }
    }

    /// `crtpCommanderHighLevelTask` answers every command on port 8 with the request's
    /// first three bytes and the result code in the fourth (0 accepted, nonzero refused).
    fn answer_high_level(&mut self, command: &HighLevelCommand, code: i32) {
        let Ok(request) = Uplink::HighLevel(*command).encode() else {
            return;
        };
        let mut reply = [0u8; 4];
        for (r, b) in reply.iter_mut().zip(request.payload().iter().take(3)) {
            *r = *b;
        }
        reply[3] = code.clamp(0, 255) as u8;
        if let Ok(packet) = Packet::new(request.port(), request.channel(), &reply) {
            self.queue(packet);
        }
    }

    /// Queues a downlink message for a later ack.
    fn send(&mut self, message: Downlink) {
        let Ok(packet) = message.encode() else {
            // Every reply this firmware builds fits the wire; a failure would be a bug here,
            // and the firmware would drop such a packet too.
            self.counters.downlink_dropped += 1;
            return;
        };
        self.queue(packet);
    }

    fn queue(&mut self, packet: Packet) {
        if self.outbox.len() >= TX_QUEUE_LEN {
            self.counters.downlink_dropped += 1;
            return;
        }
        self.outbox.push_back(AckPayload::from_packet(&packet));
    }

    fn true_pose(&self) -> TruePose {
        let s = &self.quad.state;
        TruePose {
            time: Duration::from_millis(self.tick),
            position: s.position,
            velocity: s.velocity,
            orientation: UnitQuaternion::from_euler_angles(
                s.attitude.x,
                s.attitude.y,
                s.attitude.z,
            ),
        }
    }

    fn status(&self) -> SimStatus {
        SimStatus {
            supervisor: self.supervisor.state(),
            armed: self.supervisor.is_armed(),
            planner: self.high_level.state(),
            vbat: self.battery.voltage(),
            estimated_position: self.estimator.position(),
            motors: self.quad.motors(),
        }
    }
}
