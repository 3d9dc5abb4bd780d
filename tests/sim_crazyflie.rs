//! The simulated Crazyflie against the firmware behaviour a ground station must respect
//! (protocols.md section 2), driven only through encoded CRTP over the simulated radio and
//! observed through CRTP replies and the true poses a simulated mocap would stream.
//!
//! Timings are asserted against the firmware's constants: the commander watchdog's 500 ms
//! and 2000 ms, the emergency-stop watchdog's 1000 ms, and the 25 Hz supervisor that acts
//! on them (so an event is seen up to 40 ms after its deadline).

mod sim_crazyflie_support;

use crazyradio::crtp::{
    Downlink, HighLevel, Localization, PackedPosition, PackedPositions, Setpoint,
    SupervisorCommand, Uplink,
};
use crazyradio::link::LinkConfig;
use crazyradio::sim_link::SimConfig;
use formation_gs::sim::crazyflie::CrazyflieModel::{Cf21, Cf21Brushless};
use nalgebra::Vector3;
use sim_crazyflie_support::{Bench, Feed, hold, yaw};

/// The supervisor's period: how late after a deadline it may act.
const SUPERVISOR_PERIOD: f64 = 0.040;

/// Boots, takes off with the high-level commander to 0.5 m and settles.
async fn hovering(bench: &mut Bench, i: usize) {
    bench.run(0.2).await;
    bench.takeoff(i, 0.5, 1.5).await;
    bench.run(2.5).await;
    let z = bench.pose(i).position.z;
    assert!((z - 0.5).abs() < 0.02, "hovering at {z}");
}

/// The first time (s, from `since`) at which drone `i` falls faster than 0.1 m/s, sampled
/// every tick for up to `secs`.
async fn time_of_fall(bench: &mut Bench, i: usize, since: f64, secs: f64) -> Option<f64> {
    for _ in 0..(secs * 100.0) as usize {
        bench.tick().await;
        if bench.pose(i).velocity.z < -0.1 {
            return Some(bench.secs() - since);
        }
    }
    None
}

#[tokio::test]
async fn watchdog_levels_out_at_500_ms_then_cuts_and_locks_at_2000_ms() {
    let mut bench = Bench::new(&[Cf21]);
    hovering(&mut bench, 0).await;
    // Spin in place on streaming setpoints: yaw rate 1 rad/s, no translation.
    let spin = Setpoint::VelocityWorld {
        velocity: [0.0; 3],
        yaw_rate: 1.0,
        legacy: false,
    };
    bench.stream(0, spin, 1.0).await;
    let t0 = bench.secs();
    let mut yaws = vec![(0.0, yaw(&bench.pose(0)))];
    let mut heights = Vec::new();
    while bench.secs() - t0 < 1.95 {
        bench.tick().await;
        yaws.push((bench.secs() - t0, yaw(&bench.pose(0))));
        heights.push(bench.pose(0).position.z);
    }
    let yaw_at = |t: f64| yaws.iter().find(|(s, _)| *s >= t - 1e-9).unwrap().1;
    // Before 500 ms the last setpoint still holds: it keeps spinning at 1 rad/s.
    let spun = yaw_at(0.45) - yaw_at(0.10);
    assert!((spun - 0.35).abs() < 0.03, "spun {spun} rad in 350 ms");
    // The level-out (yaw rate zero) begins after 500 ms, within one supervisor period.
    let rate = |t: f64| (yaw_at(t + 0.01) - yaw_at(t)) / 0.01;
    assert!(rate(0.49) > 0.8, "still spinning at 490 ms: {}", rate(0.49));
    assert!(
        rate(0.5 + SUPERVISOR_PERIOD + 0.06) < 0.3,
        "leveled by 600 ms"
    );
    let drift = (yaw_at(1.9) - yaw_at(0.7)).abs();
    assert!(
        drift < 0.01,
        "heading held while leveled out, drifted {drift}"
    );
    // Leveling out keeps the height.
    assert!(heights.iter().all(|z| (z - 0.5).abs() < 0.03));

    // At 2000 ms the motors stop: the drone falls.
    let fall = time_of_fall(&mut bench, 0, t0, 0.3).await.expect("falls");
    assert!(
        (2.0..=2.0 + SUPERVISOR_PERIOD + 0.02).contains(&fall),
        "motors cut {fall} s after the last setpoint"
    );
    bench.run(1.0).await;
    let state = bench.state(0).await;
    assert!(state.is_locked() && !state.can_fly() && !state.is_flying());
    // Locked until reboot: no setpoint makes it fly again.
    bench.stream(0, hold(0.0, 0.0, 0.5), 1.0).await;
    assert!(bench.pose(0).position.z < 0.01);
    assert!(bench.state(0).await.is_locked());
}

#[tokio::test]
async fn streaming_setpoints_outrank_high_level_until_notify_setpoint_stop() {
    let mut bench = Bench::new(&[Cf21]);
    hovering(&mut bench, 0).await;
    bench.stream(0, hold(0.0, 0.0, 0.5), 0.5).await;
    // A go-to while streaming is planned but never flown: streaming keeps the priority.
    bench
        .send(
            0,
            HighLevel::GoTo {
                group_mask: 0,
                relative: false,
                linear: false,
                position: [1.0, 0.0, 0.5],
                yaw: 0.0,
                duration: 1.0,
            },
        )
        .await;
    bench.stream(0, hold(0.0, 0.0, 0.5), 2.0).await;
    let p = bench.pose(0).position;
    assert!(
        (p - Vector3::new(0.0, 0.0, 0.5)).norm() < 0.02,
        "the streaming hold kept it at {p}"
    );

    // Hand back and command the high-level commander in the same tick.
    bench
        .send(
            0,
            Uplink::NotifySetpointStop {
                remain_valid: std::time::Duration::from_millis(100),
            },
        )
        .await;
    bench
        .send(
            0,
            HighLevel::GoTo {
                group_mask: 0,
                relative: false,
                linear: false,
                position: [1.0, 0.0, 0.5],
                yaw: 0.0,
                duration: 2.0,
            },
        )
        .await;
    bench.run(2.3).await;
    let p = bench.pose(0).position;
    assert!((p - Vector3::new(1.0, 0.0, 0.5)).norm() < 0.03, "at {p}");
    // The high-level commander keeps the watchdog fed: long after the last streaming
    // setpoint the drone still hovers.
    bench.run(2.5).await;
    let state = bench.state(0).await;
    assert!(state.is_flying() && !state.is_locked() && state.high_level_active());
}

#[tokio::test]
async fn notify_setpoint_stop_without_a_high_level_command_stops_the_motors() {
    // The firmware stops the planner when streaming takes over; relaxing the priority then
    // lets the stopped planner's motors-off setpoint through at its next 10 ms tick.
    let mut bench = Bench::new(&[Cf21]);
    hovering(&mut bench, 0).await;
    bench.stream(0, hold(0.0, 0.0, 0.5), 0.5).await;
    bench
        .send(
            0,
            Uplink::NotifySetpointStop {
                remain_valid: std::time::Duration::from_millis(1000),
            },
        )
        .await;
    let since = bench.secs();
    let fall = time_of_fall(&mut bench, 0, since, 0.5)
        .await
        .expect("falls");
    assert!(fall <= 0.04, "motors off {fall} s after the hand-back");
}

#[tokio::test]
async fn takeoff_reaches_the_height_within_its_duration() {
    let mut bench = Bench::new(&[Cf21]);
    bench.run(0.2).await;
    bench.takeoff(0, 0.6, 2.0).await;
    let t0 = bench.secs();
    let mut peak: f64 = 0.0;
    let mut z_half = None;
    while bench.secs() - t0 < 2.5 {
        bench.tick().await;
        let p = bench.pose(0).position;
        peak = peak.max(p.z);
        assert!(p.x.hypot(p.y) < 0.01, "vertical takeoff, drifted to {p}");
        if z_half.is_none() && bench.secs() - t0 >= 1.0 - 1e-9 {
            z_half = Some(p.z);
        }
    }
    // The smooth 7th-order profile is half way at half time (less the tracking lag).
    let z_half = z_half.unwrap();
    assert!((0.2..=0.32).contains(&z_half), "at 1 s: {z_half}");
    let z = bench.pose(0).position.z;
    assert!((z - 0.6).abs() < 0.01, "at 2.5 s: {z}");
    assert!(peak < 0.62, "overshoot to {peak}");
    assert!(bench.state(0).await.is_flying());
}

#[tokio::test]
async fn land_descends_then_the_motors_stop() {
    let mut bench = Bench::new(&[Cf21]);
    hovering(&mut bench, 0).await;
    bench
        .send(
            0,
            HighLevel::Land {
                group_mask: 0,
                height: 0.0,
                yaw: None,
                duration: 2.0,
            },
        )
        .await;
    bench.run(1.0).await;
    let z = bench.pose(0).position.z;
    assert!((0.18..=0.32).contains(&z), "half way down at 1 s: {z}");
    bench.run(1.1).await;
    assert!(bench.pose(0).position.z < 0.01);
    // The landing ends with the planner idle, which asks for the motors off; after the
    // supervisor's 2 s "is flying" hysteresis it counts as landed and re-arms.
    bench.run(2.5).await;
    let state = bench.state(0).await;
    assert!(!state.is_flying() && state.can_fly() && state.high_level_trajectory_finished());
    // Idle again: a new takeoff is accepted (result code 0 in the port-8 answer).
    bench.raw[0].clear();
    bench.takeoff(0, 0.3, 1.0).await;
    assert_eq!(bench.high_level_result(0).await, (7, 0));
    bench.run(1.5).await;
    assert!((bench.pose(0).position.z - 0.3).abs() < 0.02);
}

#[tokio::test]
async fn go_to_reaches_its_target_and_honours_the_group_mask() {
    let mut bench = Bench::new(&[Cf21]);
    hovering(&mut bench, 0).await;
    // A takeoff while flying is refused (the planner takes off only when idle).
    bench.raw[0].clear();
    bench.takeoff(0, 1.0, 1.0).await;
    assert_eq!(bench.high_level_result(0).await, (7, 1));
    bench
        .send(0, HighLevel::SetGroupMask { group_mask: 0b01 })
        .await;
    let go_to = |group_mask, relative, position| HighLevel::GoTo {
        group_mask,
        relative,
        linear: false,
        position,
        yaw: 0.0,
        duration: 2.0,
    };
    bench.send(0, go_to(0b10, false, [1.0, 0.0, 0.5])).await;
    bench.run(2.0).await;
    assert!(
        bench.pose(0).position.x.abs() < 0.01,
        "other group's go-to ignored"
    );

    bench.send(0, go_to(0b01, false, [1.0, 0.5, 0.8])).await;
    bench.run(1.0).await;
    let mid = bench.pose(0).position;
    assert!(
        (mid - Vector3::new(0.5, 0.25, 0.65)).norm() < 0.06,
        "half way: {mid}"
    );
    bench.run(1.3).await;
    let p = bench.pose(0).position;
    assert!(
        (p - Vector3::new(1.0, 0.5, 0.8)).norm() < 0.02,
        "arrived: {p}"
    );

    bench.send(0, go_to(0, true, [-1.0, 0.0, 0.0])).await;
    bench.run(2.3).await;
    let p = bench.pose(0).position;
    assert!(
        (p - Vector3::new(0.0, 0.5, 0.8)).norm() < 0.02,
        "relative: {p}"
    );
}

#[tokio::test]
async fn emergency_stop_latches_until_reboot() {
    // Drone 0 gets the supervisor-port stop, drone 1 the legacy localization-port stop.
    let mut bench = Bench::new(&[Cf21, Cf21]);
    bench.run(0.2).await;
    bench.takeoff(0, 0.5, 1.5).await;
    bench.takeoff(1, 0.5, 1.5).await;
    bench.run(2.5).await;
    bench.supervisor(0, SupervisorCommand::EmergencyStop).await;
    bench
        .send(
            1,
            Uplink::Supervisor {
                command: SupervisorCommand::EmergencyStop,
                legacy: true,
            },
        )
        .await;
    let since = bench.secs();
    let fall = time_of_fall(&mut bench, 0, since, 0.2)
        .await
        .expect("falls");
    assert!(fall <= SUPERVISOR_PERIOD + 0.02, "stopped after {fall} s");
    bench.run(1.0).await;
    for i in 0..2 {
        assert!(bench.pose(i).position.z < 0.01);
        assert!(bench.state(i).await.is_locked());
        // Nothing makes it fly again: streaming, the high-level commander, arming.
        bench.stream(i, hold(0.0, i as f64, 0.5), 0.5).await;
        bench
            .send(
                i,
                Uplink::NotifySetpointStop {
                    remain_valid: std::time::Duration::ZERO,
                },
            )
            .await;
        bench.takeoff(i, 0.5, 1.0).await;
        bench.run(1.5).await;
        assert!(bench.pose(i).position.z < 0.01);
        assert_eq!(bench.arm(i, true).await, (false, false));
        assert!(bench.state(i).await.is_locked());
    }
    // Only a reboot clears it. (A rebooted Crazyflie has safelink off until the host redoes
    // the handshake, so replies are not read here: flying again is the evidence.)
    bench.drone(0).reboot();
    bench.run(0.2).await;
    bench.takeoff(0, 0.5, 1.0).await;
    bench.run(1.5).await;
    assert!((bench.pose(0).position.z - 0.5).abs() < 0.02);
}

#[tokio::test]
async fn emergency_stop_watchdog_stops_the_motors_1000_ms_after_the_last_one() {
    let mut bench = Bench::new(&[Cf21]);
    hovering(&mut bench, 0).await;
    for _ in 0..6 {
        bench
            .supervisor(0, SupervisorCommand::EmergencyStopWatchdog)
            .await;
        bench.run(0.5).await;
    }
    assert!((bench.pose(0).position.z - 0.5).abs() < 0.02, "kept alive");
    bench
        .supervisor(0, SupervisorCommand::EmergencyStopWatchdog)
        .await;
    let since = bench.secs();
    let fall = time_of_fall(&mut bench, 0, since, 1.5)
        .await
        .expect("falls");
    assert!(
        (1.0..=1.0 + SUPERVISOR_PERIOD + 0.02).contains(&fall),
        "stopped {fall} s after the last watchdog"
    );
    bench.run(0.5).await;
    assert!(bench.state(0).await.is_locked());
}

#[tokio::test]
async fn the_brushless_must_be_armed_and_the_2_1_arms_itself() {
    let mut bench = Bench::new(&[Cf21Brushless, Cf21]);
    bench.run(0.3).await;
    let brushless = bench.state(0).await;
    assert!(brushless.can_be_armed() && !brushless.is_armed() && !brushless.can_fly());
    assert!(!brushless.is_auto_armed());
    let cf21 = bench.state(1).await;
    assert!(cf21.is_auto_armed() && cf21.is_armed() && cf21.can_fly());
    assert_eq!(bench.arm(1, true).await, (true, true));

    // Unarmed, neither the high-level commander nor streaming setpoints spin the motors.
    bench.takeoff(0, 0.5, 1.0).await;
    bench.run(1.5).await;
    assert_eq!(bench.pose(0).position.z, 0.0);
    bench.stream(0, hold(0.0, 0.0, 0.5), 0.5).await;
    assert_eq!(bench.pose(0).position.z, 0.0);
    bench
        .send(
            0,
            Uplink::NotifySetpointStop {
                remain_valid: std::time::Duration::ZERO,
            },
        )
        .await;

    assert_eq!(bench.arm(0, true).await, (true, true));
    bench.run(0.1).await;
    let state = bench.state(0).await;
    assert!(state.is_armed() && state.can_fly());
    bench.takeoff(0, 0.5, 1.5).await;
    bench.run(2.0).await;
    assert!((bench.pose(0).position.z - 0.5).abs() < 0.02);

    // Disarming in flight drops it into the supervisor's exception state: locked.
    assert_eq!(bench.arm(0, false).await, (true, false));
    bench.run(1.0).await;
    assert!(bench.pose(0).position.z < 0.01);
    assert!(bench.state(0).await.is_locked());
}

#[tokio::test]
async fn external_positions_move_the_estimate_the_controller_flies_on() {
    let mut bench = Bench::new(&[Cf21]);
    bench.feed = Feed::Pose;
    hovering(&mut bench, 0).await;
    bench
        .start_log(0, 1, &[("stateEstimate", "x"), ("stateEstimate", "z")], 50)
        .await;
    // A mocap 30 cm off in x: the estimate follows it, so the controller moves the drone
    // 30 cm the other way to hold the estimate at the setpoint.
    bench.offsets[0] = Vector3::new(0.3, 0.0, 0.0);
    bench.run(3.0).await;
    let p = bench.pose(0).position;
    assert!((p.x + 0.3).abs() < 0.02, "true x {}", p.x);
    let log = bench.take_log(0, 1);
    let (_, last) = log.last().expect("estimate logged");
    assert!(f64::from(last[0]).abs() < 0.02, "estimated x {}", last[0]);
    assert!((f64::from(last[1]) - 0.5).abs() < 0.02);
}

#[tokio::test]
async fn packed_position_broadcasts_reach_each_drone_by_id() {
    let mut bench = Bench::new(&[Cf21, Cf21]);
    bench.run(0.2).await;
    bench.takeoff(0, 0.5, 1.5).await;
    bench.takeoff(1, 0.5, 1.5).await;
    // Crazyswarm-style: one broadcast carries both drones' mocap positions, each
    // deliberately off by its own amount.
    bench.feed = Feed::Off;
    let offsets = [Vector3::new(0.0, 0.2, 0.0), Vector3::new(-0.2, 0.0, 0.0)];
    for _ in 0..500 {
        let items: Vec<PackedPosition> = (0..2)
            .map(|i| PackedPosition {
                id: i as u8 + 1,
                position: (bench.pose(i).position + offsets[i]).into(),
            })
            .collect();
        let packed = PackedPositions::new(&items).unwrap();
        bench
            .broadcast(Uplink::Localization(Localization::PackedPositions(packed)))
            .await;
        bench.tick().await;
    }
    let p0 = bench.pose(0).position;
    let p1 = bench.pose(1).position;
    assert!(
        (p0 - Vector3::new(0.0, -0.2, 0.5)).norm() < 0.02,
        "drone 1 at {p0}"
    );
    assert!(
        (p1 - Vector3::new(0.2, 1.0, 0.5)).norm() < 0.02,
        "drone 2 at {p1}"
    );
}

#[tokio::test]
async fn without_external_positions_the_estimate_drifts_and_its_variance_grows() {
    let mut bench = Bench::with(&[Cf21], SimConfig::default(), LinkConfig::default(), |c| {
        c.estimator.accel_bias_std = 0.05
    });
    hovering(&mut bench, 0).await;
    bench
        .start_log(0, 1, &[("kalman", "varPX"), ("stateEstimate", "x")], 100)
        .await;
    bench.run(0.5).await;
    let fed = bench.take_log(0, 1);
    let var_fed = fed.last().unwrap().1[0];
    bench.feed = Feed::Off;
    bench.run(3.0).await;
    let blind = bench.take_log(0, 1);
    let variances: Vec<f32> = blind.iter().map(|(_, v)| v[0]).collect();
    assert!(variances.windows(2).all(|w| w[1] > w[0]), "variance grows");
    assert!(*variances.last().unwrap() > 100.0 * var_fed);
    let estimated_x = f64::from(blind.last().unwrap().1[1]);
    let error = (estimated_x - bench.pose(0).position.x).abs();
    assert!(error > 0.01, "dead reckoning drifted only {error} m in 3 s");
    // Positions again: the estimate snaps back.
    bench.feed = Feed::Position;
    bench.run(1.0).await;
    let back = bench.take_log(0, 1);
    let (_, v) = back.last().unwrap();
    assert!(v[0] < 2.0 * var_fed);
    assert!((f64::from(v[1]) - bench.pose(0).position.x).abs() < 0.01);
}

#[tokio::test]
async fn vbat_streams_by_log_and_sags_with_load_and_flight_time() {
    let mut bench = Bench::new(&[Cf21]);
    bench.run(0.2).await;
    bench.start_log(0, 3, &[("pm", "vbat")], 100).await;
    bench.run(1.0).await;
    let rest = bench.take_log(0, 3);
    assert!(rest.len() >= 9);
    assert!(
        rest.windows(2).all(|w| w[1].0 - w[0].0 == 100),
        "100 ms period"
    );
    let v_rest = rest.last().unwrap().1[0];
    bench.takeoff(0, 0.5, 1.0).await;
    bench.run(3.0).await;
    let early = bench.take_log(0, 3).last().unwrap().1[0];
    bench.run(20.0).await;
    let late = bench.take_log(0, 3).last().unwrap().1[0];
    assert!((3.9..4.25).contains(&v_rest), "at rest {v_rest} V");
    assert!(
        v_rest - early > 0.15,
        "sag under load: {v_rest} → {early} V"
    );
    assert!(
        early - late > 0.01,
        "falls with flight time: {early} → {late} V"
    );
}

#[tokio::test]
async fn replies_arrive_exactly_once_over_a_lossy_link() {
    let air = SimConfig {
        seed: 7,
        packet_loss: 0.3,
        ack_loss: 0.3,
        ..SimConfig::default()
    };
    let link = LinkConfig {
        resend_limit: 20,
        ..LinkConfig::default()
    };
    let mut bench = Bench::with(&[Cf21], air, link, |_| {});
    for i in 0..30u8 {
        bench.send(0, Uplink::Echo(vec![i, 0xEC])).await;
    }
    let mut echoes = Vec::new();
    for _ in 0..30 {
        let e = bench
            .poll_for(0, |d| match d {
                Downlink::Echo(data) => Some(data.clone()),
                _ => None,
            })
            .await;
        echoes.push(e[0]);
    }
    assert_eq!(echoes, (0..30).collect::<Vec<u8>>());
    assert_eq!(
        bench.drone(0).counters().delivered,
        30,
        "no duplicate delivered"
    );
    bench.send(0, Uplink::ProtocolVersionRequest).await;
    let v = bench
        .poll_for(0, |d| match d {
            Downlink::ProtocolVersion(v) => Some(*v),
            _ => None,
        })
        .await;
    assert_eq!(v, 12);
}

#[tokio::test]
async fn the_same_seed_flies_the_same_flight() {
    async fn flight(seed: u64) -> Vec<[f64; 3]> {
        let air = SimConfig {
            seed,
            packet_loss: 0.1,
            ..SimConfig::default()
        };
        let mut bench = Bench::with(&[Cf21], air, LinkConfig::default(), |c| c.seed = seed);
        bench.run(0.2).await;
        bench.takeoff(0, 0.5, 1.0).await;
        let mut path = Vec::new();
        for _ in 0..150 {
            bench.tick().await;
            path.push(bench.pose(0).position.into());
        }
        path
    }
    let a = flight(3).await;
    assert_eq!(a, flight(3).await);
    assert_ne!(a, flight(4).await);
}
