//! The flight recorder's channels round-trip through a finished MCAP file: every record
//! call, then a property test over random sequences of them.

use std::collections::BTreeMap;
use std::io::Cursor;

use crazyradio::stats::{LinkStats, StatsWindow};
use formation_gs::planner::geometry::{CenterPose, Rect, Vec2};
use formation_gs::planner::trajectory::TrajectorySample;
use formation_gs::planner::{DronePlan, Plan};
use formation_gs::recorder::foxglove::{LINE_LIST, LINE_STRIP, obstacle_height};
use formation_gs::recorder::{
    EventLevel, EventRecord, FlightRecorder, LinkStatsRecord, RecorderOptions, RecordingMeta,
    SetpointRecord, read_recording,
};
use formation_gs::scenario::{Circle, MapSpec, RectObstacle};
use mocap::frame::{MocapFrame, Quat, RigidBodyPose, Vec3};
use proptest::prelude::*;

const T0: u64 = 1_765_500_000_123_456_789;

fn frame(n: i32, t_ns: u64, valid2: bool) -> MocapFrame {
    MocapFrame {
        frame_number: n,
        source_timestamp: Some(f64::from(n) * 0.01),
        received_unix_ns: t_ns,
        server_latency: Some(0.0031),
        bodies: vec![
            RigidBodyPose {
                id: 1,
                name: Some("cf1".into()),
                position: Vec3::new(1.25, -0.5, 0.75),
                orientation: Quat::from_yaw(0.3),
                tracking_valid: true,
                mean_error: Some(0.0002),
            },
            RigidBodyPose {
                id: 2,
                name: None,
                position: Vec3::new(2.0, 1.0, 0.0),
                orientation: Quat::IDENTITY,
                tracking_valid: valid2,
                mean_error: None,
            },
        ],
    }
}

fn sample_plan() -> Plan {
    let drone = |id: u32, y: f64| DronePlan {
        id,
        path: vec![[0.5, y], [1.0, y + 0.1], [1.5, y + 0.3]],
        corridors: vec![
            Rect::new(Vec2::new(0.2, y - 0.3), Vec2::new(1.2, y + 0.3)),
            Rect::new(Vec2::new(0.8, y - 0.2), Vec2::new(1.4, y + 0.4)),
            Rect::new(Vec2::new(1.2, y), Vec2::new(1.8, y + 0.6)),
        ],
        trajectory: (0..3)
            .map(|k| TrajectorySample {
                t: f64::from(k) * 0.1,
                p: [0.5 + 0.5 * f64::from(k), y + 0.1 * f64::from(k)],
                v: [0.5, 0.1],
                a: [0.0, 0.0],
            })
            .collect(),
    };
    Plan {
        scenario: "two-by-gap".to_owned(),
        dt: 0.1,
        map: MapSpec {
            width: 6.0,
            height: 4.0,
            resolution: 0.1,
            circles: vec![Circle {
                center: [3.0, 2.0],
                radius: 0.4,
            }],
            rects: vec![RectObstacle {
                min: [4.0, 0.0],
                max: [4.5, 1.5],
            }],
        },
        center: vec![
            CenterPose {
                x: 0.5,
                y: 1.5,
                heading: 0.0,
            },
            CenterPose {
                x: 1.0,
                y: 1.6,
                heading: 0.2,
            },
        ],
        drones: vec![drone(1, 1.0), drone(2, 2.0)],
        timing_ms: BTreeMap::from([("search".to_owned(), 12.5)]),
        metrics: None,
    }
}

fn stats(n: u32) -> LinkStats {
    let mut w = StatsWindow::new(10);
    for k in 0..n {
        w.record(if k % 4 == 3 {
            None
        } else {
            Some((k % 3) as u8)
        });
    }
    w.snapshot()
}

#[test]
fn every_channel_round_trips() {
    let meta = RecordingMeta::new("two-by-gap", T0).with("radio", "sim");
    let mut rec =
        FlightRecorder::new(Cursor::new(Vec::new()), &meta, RecorderOptions::default()).unwrap();
    let plan = sample_plan();
    rec.plan(T0, &plan, 1.0).unwrap();
    rec.event(T0 + 1, EventLevel::Info, None, "takeoff")
        .unwrap();
    let frames = vec![
        frame(10, T0 + 10_000_000, true),
        frame(11, T0 + 20_000_000, false),
    ];
    for f in &frames {
        rec.mocap(f).unwrap();
    }
    rec.setpoint(T0 + 20_000_000, 1, [1.0, 2.0, 1.0], [0.1, 0.0, -0.2], 0.5)
        .unwrap();
    rec.setpoint(T0 + 20_000_000, 2, [-1.0, 0.0, 1.0], [0.0; 3], -3.0)
        .unwrap();
    rec.link_stats(T0 + 25_000_000, 2, &stats(13)).unwrap();
    rec.event(
        T0 + 30_000_000,
        EventLevel::Warning,
        Some(2),
        "link quality 60",
    )
    .unwrap();
    let written = rec.stats().messages;
    let bytes = rec.finish().unwrap().into_inner();

    let got = read_recording(&bytes).unwrap();
    assert_eq!(got.scenario(), Some("two-by-gap"));
    assert_eq!(got.meta["start_unix_ns"], T0.to_string());
    assert_eq!(got.meta["software_version"], env!("CARGO_PKG_VERSION"));
    assert_eq!(got.meta["radio"], "sim");
    assert_eq!(got.messages as u64, written);
    assert_eq!(got.frames, frames);
    assert_eq!(
        got.setpoints,
        vec![
            SetpointRecord {
                t_ns: T0 + 20_000_000,
                drone: 1,
                position: [1.0, 2.0, 1.0],
                velocity: [0.1, 0.0, -0.2],
                yaw: 0.5,
            },
            SetpointRecord {
                t_ns: T0 + 20_000_000,
                drone: 2,
                position: [-1.0, 0.0, 1.0],
                velocity: [0.0; 3],
                yaw: -3.0,
            },
        ]
    );
    assert_eq!(
        got.link_stats,
        vec![LinkStatsRecord {
            t_ns: T0 + 25_000_000,
            drone: 2,
            stats: stats(13),
        }]
    );
    assert_eq!(
        got.events,
        vec![
            EventRecord {
                t_ns: T0 + 1,
                level: EventLevel::Info,
                drone: None,
                text: "takeoff".into(),
            },
            EventRecord {
                t_ns: T0 + 30_000_000,
                level: EventLevel::Warning,
                drone: Some(2),
                text: "link quality 60".into(),
            },
        ]
    );
    assert!(got.plan_present());
    assert_eq!(got.plans, vec![plan.clone()]);

    // Topics: per-drone setpoint and radio channels, Foxglove poses and transforms.
    let count = |t: &str| got.topic_counts.get(t).copied().unwrap_or(0);
    assert_eq!(count("/setpoints/1"), 1);
    assert_eq!(count("/setpoints/2"), 1);
    assert_eq!(count("/radio/2"), 1);
    assert_eq!(count("/mocap/cf1"), 2);
    assert_eq!(count("/mocap/id_2"), 1);
    assert_eq!(count("/tf"), 2);
    assert_eq!(count("/events"), 2);
    let tf: Vec<Vec<&str>> = got
        .transforms
        .iter()
        .map(|m| {
            m.transforms
                .iter()
                .map(|t| t.child_frame_id.as_str())
                .collect()
        })
        .collect();
    assert_eq!(tf, vec![vec!["cf1", "id_2"], vec!["cf1"]]);
    assert_eq!(got.transforms[0].transforms[0].translation.x, 1.25);

    // The scene: previous plan deleted, obstacles floor to twice the altitude, paths and
    // corridors at the altitude.
    let scene = &got.plan_scenes[0];
    assert_eq!(scene.deletions.len(), 1);
    let entity = |id: &str| scene.entities.iter().find(|e| e.id == id).unwrap();
    let map = entity("map");
    assert_eq!(map.cylinders.len(), 1);
    assert_eq!(map.cylinders[0].size.x, 0.8);
    assert_eq!(map.cylinders[0].size.z, obstacle_height(1.0));
    assert_eq!(map.cubes.len(), 1);
    assert_eq!(map.cubes[0].pose.position.x, 4.25);
    let path = &entity("drone/2/path").lines[0];
    assert_eq!(path.kind, LINE_STRIP);
    assert_eq!(path.points.len(), 3);
    assert!(path.points.iter().all(|p| p.z == 1.0));
    let corridors = &entity("drone/1/corridors").lines[0];
    assert_eq!(corridors.kind, LINE_LIST);
    assert_eq!(corridors.points.len(), 3 * 8);
    assert_eq!(entity("drone/1/trajectory").lines[0].points.len(), 3);
    assert_eq!(entity("center").lines[0].points.len(), 2);
}

#[test]
fn non_finite_setpoint_is_kept_as_nan() {
    let meta = RecordingMeta::new("nan", T0);
    let mut rec =
        FlightRecorder::new(Cursor::new(Vec::new()), &meta, RecorderOptions::default()).unwrap();
    rec.setpoint(T0, 4, [f64::NAN, 1.0, f64::INFINITY], [0.0; 3], f64::NAN)
        .unwrap();
    let got = read_recording(&rec.finish().unwrap().into_inner()).unwrap();
    let s = &got.setpoints[0];
    assert!(s.position[0].is_nan() && s.position[2].is_nan() && s.yaw.is_nan());
    assert_eq!(s.position[1], 1.0);
}

#[test]
fn damage_is_an_error_naming_the_recording() {
    let err = read_recording(b"definitely not an mcap file").unwrap_err();
    assert!(err.to_string().contains("flight recording"), "{err}");
}

#[derive(Clone, Debug)]
enum Op {
    Mocap(u8, bool),
    Setpoint(u32, [f64; 3], [f64; 3], f64),
    Link(u32, u32),
    Event(u8, Option<u32>, String),
    Plan,
}

fn op() -> impl Strategy<Value = Op> {
    let coord = -50.0f64..50.0;
    prop_oneof![
        (any::<u8>(), any::<bool>()).prop_map(|(n, v)| Op::Mocap(n, v)),
        (
            0u32..20,
            [coord.clone(), coord.clone(), coord.clone()],
            [coord.clone(), coord.clone(), coord.clone()],
            -4.0f64..4.0
        )
            .prop_map(|(d, p, v, y)| Op::Setpoint(d, p, v, y)),
        (0u32..20, 0u32..300).prop_map(|(d, n)| Op::Link(d, n)),
        (1u8..=5, proptest::option::of(0u32..20), "\\PC{0,40}")
            .prop_map(|(l, d, t)| Op::Event(l, d, t)),
        Just(Op::Plan),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Random interleavings of every record kind, with times that jump and repeat and small
    /// chunk bounds so chunks close at random places, read back exactly and in order.
    #[test]
    fn random_sequences_round_trip(
        ops in proptest::collection::vec((op(), 0u64..400_000_000), 0..60),
        chunk_ms in 1u64..500,
    ) {
        let options = RecorderOptions {
            chunk_max_duration_ns: chunk_ms * 1_000_000,
            chunk_max_bytes: 4096,
            ..RecorderOptions::default()
        };
        let mut rec = FlightRecorder::new(Cursor::new(Vec::new()), &RecordingMeta::new("prop", T0), options).unwrap();
        let plan = sample_plan();
        let (mut frames, mut setpoints, mut links, mut events, mut plans) =
            (Vec::new(), Vec::new(), Vec::new(), Vec::new(), 0);
        let mut t = T0;
        for (op, dt) in ops {
            t += dt;
            match op {
                Op::Mocap(n, valid) => {
                    let f = frame(i32::from(n), t, valid);
                    rec.mocap(&f).unwrap();
                    frames.push(f);
                }
                Op::Setpoint(drone, position, velocity, yaw) => {
                    rec.setpoint(t, drone, position, velocity, yaw).unwrap();
                    setpoints.push(SetpointRecord { t_ns: t, drone, position, velocity, yaw });
                }
                Op::Link(drone, n) => {
                    rec.link_stats(t, drone, &stats(n)).unwrap();
                    links.push(LinkStatsRecord { t_ns: t, drone, stats: stats(n) });
                }
                Op::Event(level, drone, text) => {
                    let level = EventLevel::from_foxglove(level).unwrap();
                    rec.event(t, level, drone, &text).unwrap();
                    events.push(EventRecord { t_ns: t, level, drone, text });
                }
                Op::Plan => {
                    rec.plan(t, &plan, 0.8).unwrap();
                    plans += 1;
                }
            }
        }
        let written = rec.stats().messages;
        let got = read_recording(&rec.finish().unwrap().into_inner()).unwrap();
        prop_assert_eq!(got.messages as u64, written);
        prop_assert_eq!(got.frames, frames);
        prop_assert_eq!(got.setpoints, setpoints);
        prop_assert_eq!(got.link_stats, links);
        prop_assert_eq!(got.events, events);
        prop_assert_eq!(got.plans.len(), plans);
        prop_assert_eq!(got.plan_scenes.len(), plans);
    }
}
