//! Property tests for the CRTP messages: decode(encode(x)) == x within the wire's resolution
//! for every message type, arbitrary bytes into every decoder give a typed error (never a
//! panic), and the quaternion compression stays within its error bound.

use std::time::Duration;

use crazyradio::Packet;
use crazyradio::crtp::localization::{POSES_PER_PACKET, POSITIONS_PER_PACKET};
use crazyradio::crtp::quat::{compress, decompress};
use crazyradio::crtp::{
    CrtpError, Downlink, FullState, HighLevel, Localization, LogData, LogReply, LogRequest,
    LogType, LogVariable, PackedPose, PackedPoses, PackedPosition, PackedPositions, Quaternion,
    Setpoint, SupervisorCommand, SupervisorReply, SupervisorState, Uplink,
};
use proptest::prelude::*;

/// The resolution of the i16 milli-unit fields (truncation toward zero loses < 1 unit).
const MILLI: f64 = 1e-3 + 1e-12;
/// Worst-case rotation error of the 32-bit compression: each small component is quantized to
/// (1/√2)/511/2 ≈ 6.9e-4, the rebuilt largest one to at most 3× that; the rotation angle
/// 2·|Δq| stays under 5 mrad (≈ 0.29°).
const QUAT_ANGLE: f64 = 5e-3;

fn v3(range: f64) -> impl Strategy<Value = [f64; 3]> {
    prop::array::uniform3(-range..range)
}

/// Within the range an i16 in mm carries, after truncation.
fn milli3() -> impl Strategy<Value = [f64; 3]> {
    v3(32.767)
}

fn unit_quat() -> impl Strategy<Value = Quaternion> {
    prop::array::uniform4(-1.0f64..1.0)
        .prop_filter("not near zero", |q| {
            q.iter().map(|c| c * c).sum::<f64>() > 0.01
        })
        .prop_map(|q| {
            let n = q.iter().map(|c| c * c).sum::<f64>().sqrt();
            Quaternion::from_array(q.map(|c| c / n))
        })
}

fn angle(a: Quaternion, b: Quaternion) -> f64 {
    2.0 * a.abs_dot(b).min(1.0).acos()
}

fn f32_close(a: f64, b: f64) -> bool {
    (a - b).abs() <= a.abs() * 1e-6 + 1e-9
}

fn f32_close3(a: [f64; 3], b: [f64; 3]) -> bool {
    a.iter().zip(b).all(|(a, b)| f32_close(*a, b))
}

fn milli_close3(a: [f64; 3], b: [f64; 3]) -> bool {
    a.iter().zip(b).all(|(a, b)| (a - b).abs() <= MILLI)
}

fn setpoint() -> impl Strategy<Value = Setpoint> {
    prop_oneof![
        Just(Setpoint::Stop),
        (v3(100.0), -10.0f64..10.0)
            .prop_map(|(position, yaw)| Setpoint::Position { position, yaw }),
        (milli3(), milli3(), milli3(), unit_quat(), milli3()).prop_map(|(p, v, a, q, r)| {
            Setpoint::FullState(FullState {
                position: p,
                velocity: v,
                acceleration: a,
                orientation: q,
                body_rates: r,
            })
        }),
        (v3(10.0), -10.0f64..10.0, any::<bool>()).prop_map(|(velocity, yaw_rate, legacy)| {
            Setpoint::VelocityWorld {
                velocity,
                yaw_rate,
                legacy,
            }
        }),
        (v3(10.0), -10.0f64..10.0, any::<bool>()).prop_map(|(v, yaw_rate, legacy)| {
            Setpoint::Hover {
                vx: v[0],
                vy: v[1],
                yaw_rate,
                z: v[2].abs(),
                legacy,
            }
        }),
    ]
}

fn localization() -> impl Strategy<Value = Localization> {
    let pose =
        (any::<u8>(), milli3(), unit_quat()).prop_map(|(id, position, orientation)| PackedPose {
            id,
            position,
            orientation,
        });
    let position =
        (any::<u8>(), milli3()).prop_map(|(id, position)| PackedPosition { id, position });
    prop_oneof![
        v3(100.0).prop_map(|position| Localization::ExternalPosition { position }),
        (v3(100.0), unit_quat()).prop_map(|(position, orientation)| {
            Localization::ExternalPose {
                position,
                orientation,
            }
        }),
        prop::collection::vec(pose, 1..=POSES_PER_PACKET)
            .prop_map(|p| Localization::PackedPoses(PackedPoses::new(&p).unwrap())),
        prop::collection::vec(position, 1..=POSITIONS_PER_PACKET)
            .prop_map(|p| Localization::PackedPositions(PackedPositions::new(&p).unwrap())),
    ]
}

fn high_level() -> impl Strategy<Value = HighLevel> {
    let yaw = prop::option::of(-4.0f64..4.0);
    prop_oneof![
        any::<u8>().prop_map(|group_mask| HighLevel::SetGroupMask { group_mask }),
        any::<u8>().prop_map(|group_mask| HighLevel::Stop { group_mask }),
        (
            any::<u8>(),
            0.0f64..3.0,
            yaw.clone(),
            0.0f64..10.0,
            any::<bool>()
        )
            .prop_map(|(group_mask, height, yaw, duration, takeoff)| if takeoff {
                HighLevel::Takeoff {
                    group_mask,
                    height,
                    yaw,
                    duration,
                }
            } else {
                HighLevel::Land {
                    group_mask,
                    height,
                    yaw,
                    duration,
                }
            }),
        (
            any::<u8>(),
            any::<bool>(),
            any::<bool>(),
            v3(50.0),
            -4.0f64..4.0,
            0.0f64..30.0
        )
            .prop_map(|(group_mask, relative, linear, position, yaw, duration)| {
                HighLevel::GoTo {
                    group_mask,
                    relative,
                    linear,
                    position,
                    yaw,
                    duration,
                }
            }),
    ]
}

fn supervisor() -> impl Strategy<Value = Uplink> {
    let command = prop_oneof![
        any::<bool>().prop_map(SupervisorCommand::Arm),
        Just(SupervisorCommand::CrashRecovery),
        Just(SupervisorCommand::EmergencyStop),
        Just(SupervisorCommand::EmergencyStopWatchdog),
        Just(SupervisorCommand::StateRequest),
    ];
    (command, any::<bool>())
        .prop_filter("the state request has no legacy form", |(c, legacy)| {
            !(*legacy && *c == SupervisorCommand::StateRequest)
        })
        .prop_map(|(command, legacy)| Uplink::Supervisor { command, legacy })
}

fn log_type() -> impl Strategy<Value = LogType> {
    prop::sample::select(vec![
        LogType::U8,
        LogType::U16,
        LogType::U32,
        LogType::I8,
        LogType::I16,
        LogType::I32,
        LogType::F32,
        LogType::F16,
    ])
}

fn log_request() -> impl Strategy<Value = LogRequest> {
    let variable =
        (any::<u16>(), log_type()).prop_map(|(toc_id, fetch_as)| LogVariable { toc_id, fetch_as });
    prop_oneof![
        Just(LogRequest::TocInfo),
        any::<u16>().prop_map(|index| LogRequest::TocItem { index }),
        (any::<u8>(), prop::collection::vec(variable, 1..=9)).prop_map(|(block_id, variables)| {
            LogRequest::CreateBlock {
                block_id,
                variables,
            }
        }),
        (any::<u8>(), 1u64..=255).prop_map(|(block_id, units)| LogRequest::StartBlock {
            block_id,
            period: Duration::from_millis(units * 10),
        }),
        any::<u8>().prop_map(|block_id| LogRequest::StopBlock { block_id }),
        any::<u8>().prop_map(|block_id| LogRequest::DeleteBlock { block_id }),
        Just(LogRequest::Reset),
    ]
}

fn uplink() -> impl Strategy<Value = Uplink> {
    prop_oneof![
        setpoint().prop_map(Uplink::Setpoint),
        (0u64..=u64::from(u32::MAX)).prop_map(|ms| Uplink::NotifySetpointStop {
            remain_valid: Duration::from_millis(ms)
        }),
        localization().prop_map(Uplink::Localization),
        high_level().prop_map(Uplink::HighLevel),
        supervisor(),
        log_request().prop_map(Uplink::Log),
        Just(Uplink::ProtocolVersionRequest),
        prop::collection::vec(any::<u8>(), 0..=30).prop_map(Uplink::Echo),
    ]
}

fn downlink() -> impl Strategy<Value = Downlink> {
    let name = "[a-zA-Z0-9_]{0,10}";
    prop_oneof![
        (any::<bool>(), any::<bool>()).prop_map(|(success, armed)| Downlink::Supervisor(
            SupervisorReply::Arm { success, armed }
        )),
        (any::<bool>(), any::<bool>()).prop_map(|(success, recovered)| {
            Downlink::Supervisor(SupervisorReply::CrashRecovery { success, recovered })
        }),
        any::<u16>().prop_map(|b| Downlink::Supervisor(SupervisorReply::State(SupervisorState(b)))),
        any::<i32>().prop_map(Downlink::ProtocolVersion),
        (any::<u16>(), any::<u32>(), any::<u8>(), any::<u8>()).prop_map(|(count, crc, p, o)| {
            Downlink::Log(LogReply::TocInfo {
                count,
                crc,
                max_packets: p,
                max_operations: o,
            })
        }),
        (any::<u16>(), log_type(), 0u8..16, name, name).prop_map(|(index, kind, f, group, n)| {
            Downlink::Log(LogReply::TocItem {
                index,
                kind,
                flags: f << 4,
                group,
                name: n,
            })
        }),
        (any::<u8>(), any::<u8>(), any::<u8>()).prop_map(|(command, block_id, status)| {
            Downlink::Log(LogReply::Control {
                command,
                block_id,
                status,
            })
        }),
        (
            any::<u8>(),
            0u32..(1 << 24),
            prop::collection::vec(any::<u8>(), 0..=26)
        )
            .prop_map(|(block_id, timestamp_ms, values)| {
                Downlink::Log(LogReply::Data(LogData {
                    block_id,
                    timestamp_ms,
                    values,
                }))
            }),
        prop::collection::vec(any::<u8>(), 0..=30).prop_map(Downlink::Echo),
    ]
}

/// Equal up to what the wire keeps: f32 rounding, mm truncation, 32-bit quaternions.
fn close(a: &Uplink, b: &Uplink) -> bool {
    use Setpoint as S;
    match (a, b) {
        (Uplink::Setpoint(x), Uplink::Setpoint(y)) => match (x, y) {
            (
                S::Position {
                    position: p,
                    yaw: w,
                },
                S::Position {
                    position: q,
                    yaw: v,
                },
            ) => f32_close3(*p, *q) && f32_close(*w, *v),
            (S::FullState(s), S::FullState(t)) => {
                milli_close3(s.position, t.position)
                    && milli_close3(s.velocity, t.velocity)
                    && milli_close3(s.acceleration, t.acceleration)
                    && milli_close3(s.body_rates, t.body_rates)
                    && angle(s.orientation, t.orientation) <= QUAT_ANGLE
            }
            (
                S::VelocityWorld {
                    velocity: p,
                    yaw_rate: w,
                    legacy: l,
                },
                S::VelocityWorld {
                    velocity: q,
                    yaw_rate: v,
                    legacy: m,
                },
            ) => f32_close3(*p, *q) && f32_close(*w, *v) && l == m,
            (
                S::Hover {
                    vx,
                    vy,
                    yaw_rate,
                    z,
                    legacy,
                },
                S::Hover {
                    vx: ux,
                    vy: uy,
                    yaw_rate: ur,
                    z: uz,
                    legacy: ul,
                },
            ) => {
                f32_close3([*vx, *vy, *z], [*ux, *uy, *uz])
                    && f32_close(*yaw_rate, *ur)
                    && legacy == ul
            }
            _ => x == y,
        },
        (Uplink::Localization(x), Uplink::Localization(y)) => match (x, y) {
            (
                Localization::ExternalPosition { position: p },
                Localization::ExternalPosition { position: q },
            ) => f32_close3(*p, *q),
            (
                Localization::ExternalPose {
                    position: p,
                    orientation: o,
                },
                Localization::ExternalPose {
                    position: q,
                    orientation: r,
                },
            ) => {
                f32_close3(*p, *q)
                    && o.to_array()
                        .iter()
                        .zip(r.to_array())
                        .all(|(a, b)| f32_close(*a, b))
            }
            (Localization::PackedPoses(p), Localization::PackedPoses(q)) => {
                p.len() == q.len()
                    && p.items().zip(q.items()).all(|(a, b)| {
                        a.id == b.id
                            && milli_close3(a.position, b.position)
                            && angle(a.orientation, b.orientation) <= QUAT_ANGLE
                    })
            }
            (Localization::PackedPositions(p), Localization::PackedPositions(q)) => {
                p.len() == q.len()
                    && p.items()
                        .zip(q.items())
                        .all(|(a, b)| a.id == b.id && milli_close3(a.position, b.position))
            }
            _ => false,
        },
        (Uplink::HighLevel(x), Uplink::HighLevel(y)) => match (x, y) {
            (
                HighLevel::Takeoff {
                    group_mask: g,
                    height: h,
                    yaw: w,
                    duration: d,
                },
                HighLevel::Takeoff {
                    group_mask: g2,
                    height: h2,
                    yaw: w2,
                    duration: d2,
                },
            )
            | (
                HighLevel::Land {
                    group_mask: g,
                    height: h,
                    yaw: w,
                    duration: d,
                },
                HighLevel::Land {
                    group_mask: g2,
                    height: h2,
                    yaw: w2,
                    duration: d2,
                },
            ) => {
                g == g2
                    && f32_close(*h, *h2)
                    && f32_close(*d, *d2)
                    && match (w, w2) {
                        (Some(a), Some(b)) => f32_close(*a, *b),
                        (None, None) => true,
                        _ => false,
                    }
            }
            (
                HighLevel::GoTo {
                    group_mask,
                    relative,
                    linear,
                    position,
                    yaw,
                    duration,
                },
                HighLevel::GoTo {
                    group_mask: g,
                    relative: r,
                    linear: l,
                    position: p,
                    yaw: w,
                    duration: d,
                },
            ) => {
                group_mask == g
                    && relative == r
                    && linear == l
                    && f32_close3(*position, *p)
                    && f32_close(*yaw, *w)
                    && f32_close(*duration, *d)
            }
            _ => x == y,
        },
        _ => a == b,
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    #[test]
    fn uplink_round_trips_within_wire_resolution(msg in uplink()) {
        let packet = msg.encode().unwrap();
        // Through the radio's bytes, as a Crazyflie would receive them.
        let received = Packet::from_bytes(&packet.to_bytes()).unwrap();
        let back = Uplink::decode(&received).unwrap();
        prop_assert!(close(&msg, &back), "{msg:?}\n  became {back:?}");
        // Decoding is a fixed point: what we decoded encodes to a packet that decodes to it.
        let again = Uplink::decode(&back.encode().unwrap()).unwrap();
        prop_assert!(close(&back, &again), "{back:?}\n  became {again:?}");
    }

    #[test]
    fn downlink_round_trips_exactly(msg in downlink()) {
        let packet = msg.encode().unwrap();
        let back = Downlink::decode(&Packet::from_bytes(&packet.to_bytes()).unwrap()).unwrap();
        prop_assert_eq!(back, msg);
    }

    #[test]
    fn quaternion_compression_error_is_bounded(q in unit_quat()) {
        let back = decompress(compress(q).unwrap()).unwrap();
        prop_assert!((back.norm() - 1.0).abs() < 1e-9);
        prop_assert!(angle(q, back) <= QUAT_ANGLE, "{q:?} -> {back:?}: {}", angle(q, back));
        // Per component, after choosing the sign of the same rotation.
        let s = if q.to_array().iter().zip(back.to_array()).map(|(a, b)| a * b).sum::<f64>() < 0.0 { -1.0 } else { 1.0 };
        for (a, b) in q.to_array().iter().zip(back.to_array()) {
            prop_assert!((a - s * b).abs() <= 2.2e-3, "{q:?} -> {back:?}");
        }
    }

    #[test]
    fn any_compressed_code_decodes_to_a_unit_quaternion_or_a_typed_error(code in any::<u32>()) {
        match decompress(code) {
            Ok(q) => prop_assert!((q.norm() - 1.0).abs() < 1e-9),
            Err(e) => prop_assert_eq!(e, CrtpError::BadCompressedQuaternion(code)),
        }
    }
}

/// A header aimed at the ports and channels we decode, or anything at all.
fn header() -> impl Strategy<Value = u8> {
    prop_oneof![
        (
            prop::sample::select(vec![5u8, 6, 7, 8, 9, 13, 15]),
            0u8..4,
            0u8..4
        )
            .prop_map(|(port, link, channel)| port << 4 | link << 2 | channel),
        any::<u8>(),
    ]
}

/// A payload that often starts with a command or type byte we know, so the fuzz reaches the
/// per-message decoders and not only the dispatch.
fn payload() -> impl Strategy<Value = Vec<u8>> {
    let known = prop::sample::select(vec![
        0u8, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 12, 0x0C, 0x81, 0x82, 0x8C,
    ]);
    (
        known,
        prop::collection::vec(any::<u8>(), 0..=29),
        any::<bool>(),
    )
        .prop_map(|(first, rest, lead)| {
            if lead {
                std::iter::once(first).chain(rest).collect()
            } else {
                rest
            }
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(3000))]

    #[test]
    fn arbitrary_bytes_never_panic_a_decoder(header in header(), payload in payload()) {
        let mut bytes = vec![header];
        bytes.extend(&payload);
        let packet = Packet::from_bytes(&bytes).unwrap();
        // Either a message or a typed error that says something.
        for result in [
            Uplink::decode(&packet).map(|_| ()),
            Downlink::decode(&packet).map(|_| ()),
        ] {
            if let Err(e) = result {
                prop_assert!(!e.to_string().is_empty());
            }
        }
        // And whatever decodes as an uplink, the simulated Crazyflie can re-encode (or
        // refuses with a typed error; never a panic).
        if let Ok(msg) = Uplink::decode(&packet) {
            let _ = msg.encode();
        }
    }

    #[test]
    fn arbitrary_lengths_never_panic_packet_parsing(bytes in prop::collection::vec(any::<u8>(), 0..40)) {
        match Packet::from_bytes(&bytes) {
            Ok(p) => prop_assert_eq!(p.to_bytes(), bytes),
            Err(e) => prop_assert!(bytes.is_empty() || bytes.len() > 31, "{e}"),
        }
    }
}
