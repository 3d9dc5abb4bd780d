//! A ground-station bench for the simulated-Crazyflie tests: drones on a simulated radio,
//! reached only through encoded CRTP over `SimLink` (safelink on), a 100 Hz tick that can
//! feed them mocap positions as a flight runtime would, and an inbox of decoded downlink.

#![allow(dead_code)]

use std::collections::VecDeque;
use std::time::Duration;

use crazyradio::Packet;
use crazyradio::crtp::{
    Downlink, HighLevel, Localization, LogReply, LogRequest, LogType, LogVariable, Quaternion,
    Setpoint, SupervisorCommand, SupervisorReply, SupervisorState, Uplink,
};
use crazyradio::link::{DataRate, Link, LinkConfig, RadioTarget, Target};
use crazyradio::sim_link::{SimConfig, SimLink, SimRadio};
use formation_gs::sim::crazyflie::{
    CrazyflieModel, SimCrazyflie, SimCrazyflieConfig, SimFleet, TruePose,
};
use nalgebra::Vector3;

pub const TICK: Duration = Duration::from_millis(10);

/// What the bench sends each tick as the drones' external localization.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Feed {
    Off,
    Position,
    Pose,
}

pub struct Bench {
    pub link: SimLink,
    pub fleet: SimFleet,
    pub targets: Vec<Target>,
    pub inbox: Vec<VecDeque<Downlink>>,
    /// Downlink packets no typed decoder knows.
    pub raw: Vec<VecDeque<Packet>>,
    pub t: Duration,
    pub feed: Feed,
    /// Added to the true position before it is sent (a biased mocap).
    pub offsets: Vec<Vector3<f64>>,
}

pub fn address(id: u8) -> [u8; 5] {
    [0xE7, 0xE7, 0xE7, 0xE7, id]
}

impl Bench {
    /// Drones of the given models, ids 1.., standing 1 m apart along y.
    pub fn new(models: &[CrazyflieModel]) -> Self {
        Self::with(models, SimConfig::default(), LinkConfig::default(), |_| {})
    }

    pub fn with(
        models: &[CrazyflieModel],
        air: SimConfig,
        link: LinkConfig,
        tweak: impl Fn(&mut SimCrazyflieConfig),
    ) -> Self {
        let mut radio = SimRadio::new(air);
        let mut fleet = SimFleet::new();
        let mut targets = Vec::new();
        for (i, &model) in models.iter().enumerate() {
            let id = i as u8 + 1;
            let at = RadioTarget::new(80, DataRate::Rate2M, address(id));
            let mut config = SimCrazyflieConfig::new(model, id, [0.0, i as f64, 0.0]);
            tweak(&mut config);
            fleet.add(&mut radio, at, config);
            targets.push(Target::new(at));
        }
        Self {
            link: SimLink::new(radio, link),
            fleet,
            inbox: vec![VecDeque::new(); models.len()],
            raw: vec![VecDeque::new(); models.len()],
            offsets: vec![Vector3::zeros(); models.len()],
            targets,
            t: Duration::ZERO,
            feed: Feed::Position,
        }
    }

    pub fn drone(&self, i: usize) -> &SimCrazyflie {
        &self.fleet.drones()[i].1
    }

    pub fn pose(&self, i: usize) -> TruePose {
        self.drone(i).true_pose()
    }

    pub fn secs(&self) -> f64 {
        self.t.as_secs_f64()
    }

    /// Sends one encoded packet to drone `i` and files its downlink.
    pub async fn send_packet(&mut self, i: usize, packet: Packet) {
        let ack = self
            .link
            .send(self.targets[i], packet)
            .await
            .expect("lossless air acks every packet");
        if let Some(p) = ack.downlink {
            match Downlink::decode(&p) {
                Ok(d) => self.inbox[i].push_back(d),
                // The high-level commander's answers (port 8) have no typed decoder.
                Err(_) => self.raw[i].push_back(p),
            }
        }
    }

    pub async fn send(&mut self, i: usize, message: impl Into<UplinkOf>) {
        let packet = message.into().0.encode().expect("encodes");
        self.send_packet(i, packet).await;
    }

    pub async fn broadcast(&mut self, message: Uplink) {
        let group = crazyradio::link::BroadcastGroup {
            channel: 80,
            rate: DataRate::Rate2M,
        };
        self.link
            .broadcast(group, vec![message.encode().expect("encodes")])
            .await
            .expect("broadcast");
    }

    /// One 10 ms tick: localization (if fed, else a null packet: a ground station's radio
    /// keeps polling for downlink), then the drones run to the new time.
    pub async fn tick(&mut self) {
        if self.feed == Feed::Off {
            for i in 0..self.targets.len() {
                self.send_packet(i, Packet::null()).await;
            }
        } else {
            for i in 0..self.targets.len() {
                let pose = self.pose(i);
                let position = (pose.position + self.offsets[i]).into();
                let q = pose.orientation.quaternion();
                let localization = match self.feed {
                    Feed::Pose => Localization::ExternalPose {
                        position,
                        orientation: Quaternion::new(q.i, q.j, q.k, q.w),
                    },
                    _ => Localization::ExternalPosition { position },
                };
                self.send(i, Uplink::Localization(localization)).await;
            }
        }
        self.t += TICK;
        self.fleet.advance_to(self.t);
    }

    pub async fn run(&mut self, secs: f64) {
        for _ in 0..(secs * 100.0).round() as usize {
            self.tick().await;
        }
    }

    /// Streams `setpoint` to drone `i` every tick for `secs`.
    pub async fn stream(&mut self, i: usize, setpoint: Setpoint, secs: f64) {
        for _ in 0..(secs * 100.0).round() as usize {
            self.send(i, Uplink::Setpoint(setpoint)).await;
            self.tick().await;
        }
    }

    /// Polls drone `i` with null packets until a downlink matching `pick` arrives.
    pub async fn poll_for<T>(&mut self, i: usize, pick: impl Fn(&Downlink) -> Option<T>) -> T {
        for _ in 0..64 {
            if let Some(pos) = self.inbox[i].iter().position(|d| pick(d).is_some()) {
                let d = self.inbox[i].remove(pos).expect("present");
                return pick(&d).expect("matched");
            }
            self.send_packet(i, Packet::null()).await;
        }
        panic!("no such downlink from drone {i}; inbox {:?}", self.inbox[i]);
    }

    /// The next high-level commander answer from drone `i`: (command, result code).
    pub async fn high_level_result(&mut self, i: usize) -> (u8, u8) {
        for _ in 0..64 {
            if let Some(pos) = self.raw[i].iter().position(|p| p.port() == 8) {
                let p = self.raw[i].remove(pos).expect("present");
                assert_eq!(p.payload().len(), 4, "answer {p:?}");
                return (p.payload()[0], p.payload()[3]);
            }
            self.send_packet(i, Packet::null()).await;
        }
        panic!("no high-level answer from drone {i}");
    }

    /// The supervisor's state bitfield, asked over CRTP.
    pub async fn state(&mut self, i: usize) -> SupervisorState {
        self.send(
            i,
            Uplink::Supervisor {
                command: SupervisorCommand::StateRequest,
                legacy: false,
            },
        )
        .await;
        self.poll_for(i, |d| match d {
            Downlink::Supervisor(SupervisorReply::State(s)) => Some(*s),
            _ => None,
        })
        .await
    }

    pub async fn arm(&mut self, i: usize, arm: bool) -> (bool, bool) {
        self.send(
            i,
            Uplink::Supervisor {
                command: SupervisorCommand::Arm(arm),
                legacy: false,
            },
        )
        .await;
        self.poll_for(i, |d| match d {
            Downlink::Supervisor(SupervisorReply::Arm { success, armed }) => {
                Some((*success, *armed))
            }
            _ => None,
        })
        .await
    }

    pub async fn supervisor(&mut self, i: usize, command: SupervisorCommand) {
        self.send(
            i,
            Uplink::Supervisor {
                command,
                legacy: false,
            },
        )
        .await;
    }

    pub async fn takeoff(&mut self, i: usize, height: f64, duration: f64) {
        self.send(
            i,
            HighLevel::Takeoff {
                group_mask: 0,
                height,
                yaw: None,
                duration,
            },
        )
        .await;
    }

    /// Looks `group.name` up in the log TOC, as a ground station does.
    pub async fn toc_id(&mut self, i: usize, group: &str, name: &str) -> (u16, LogType) {
        self.send(i, LogRequest::TocInfo).await;
        let count = self
            .poll_for(i, |d| match d {
                Downlink::Log(LogReply::TocInfo { count, .. }) => Some(*count),
                _ => None,
            })
            .await;
        for index in 0..count {
            self.send(i, LogRequest::TocItem { index }).await;
            let (g, n, kind) = self
                .poll_for(i, |d| match d {
                    Downlink::Log(LogReply::TocItem {
                        index: got,
                        kind,
                        group,
                        name,
                        ..
                    }) if *got == index => Some((group.clone(), name.clone(), *kind)),
                    _ => None,
                })
                .await;
            if g == group && n == name {
                return (index, kind);
            }
        }
        panic!("{group}.{name} not in the TOC");
    }

    /// Creates block `block` of float variables and starts it with `period`.
    pub async fn start_log(&mut self, i: usize, block: u8, vars: &[(&str, &str)], period_ms: u64) {
        let mut variables = Vec::new();
        for (g, n) in vars {
            let (toc_id, _) = self.toc_id(i, g, n).await;
            variables.push(LogVariable {
                toc_id,
                fetch_as: LogType::F32,
            });
        }
        self.send(
            i,
            LogRequest::CreateBlock {
                block_id: block,
                variables,
            },
        )
        .await;
        let status = self.control_status(i).await;
        assert_eq!(status, 0, "create block");
        self.send(
            i,
            LogRequest::StartBlock {
                block_id: block,
                period: Duration::from_millis(period_ms),
            },
        )
        .await;
        assert_eq!(self.control_status(i).await, 0, "start block");
    }

    async fn control_status(&mut self, i: usize) -> u8 {
        self.poll_for(i, |d| match d {
            Downlink::Log(LogReply::Control { status, .. }) => Some(*status),
            _ => None,
        })
        .await
    }

    /// Takes every log data packet of `block` received so far: (timestamp ms, floats).
    pub fn take_log(&mut self, i: usize, block: u8) -> Vec<(u32, Vec<f32>)> {
        let mut out = Vec::new();
        self.inbox[i].retain(|d| match d {
            Downlink::Log(LogReply::Data(data)) if data.block_id == block => {
                let values = (0..data.values.len() / 4)
                    .map(|k| data.f32_at(4 * k).expect("float"))
                    .collect();
                out.push((data.timestamp_ms, values));
                false
            }
            _ => true,
        });
        out
    }
}

/// Lets `send` take any typed uplink message.
pub struct UplinkOf(pub Uplink);

impl From<Uplink> for UplinkOf {
    fn from(u: Uplink) -> Self {
        UplinkOf(u)
    }
}

impl From<HighLevel> for UplinkOf {
    fn from(h: HighLevel) -> Self {
        UplinkOf(Uplink::HighLevel(h))
    }
}

impl From<Setpoint> for UplinkOf {
    fn from(s: Setpoint) -> Self {
        UplinkOf(Uplink::Setpoint(s))
    }
}

impl From<LogRequest> for UplinkOf {
    fn from(l: LogRequest) -> Self {
        UplinkOf(Uplink::Log(l))
    }
}

pub fn yaw(pose: &TruePose) -> f64 {
    pose.orientation.euler_angles().2
}

pub fn hold(x: f64, y: f64, z: f64) -> Setpoint {
    Setpoint::Position {
        position: [x, y, z],
        yaw: 0.0,
    }
}
