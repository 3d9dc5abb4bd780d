//! Byte layouts that cflib has no encoder for (packed broadcasts, replies), checked against
//! the firmware's structs by hand, and the typed errors for values the wire cannot carry.

use std::time::Duration;

use crazyradio::Packet;
use crazyradio::crtp::localization::{pack_poses, pack_positions};
use crazyradio::crtp::quat::compress;
use crazyradio::crtp::{
    CrtpError, Downlink, FullState, HighLevel, Localization, LogData, LogReply, LogRequest,
    PackedPose, PackedPoses, PackedPosition, PackedPositions, Quaternion, Setpoint,
    SupervisorCommand, SupervisorReply, Uplink,
};
use crazyradio::packet::CrtpPort;
use crazyradio::uri::RadioUri;

fn bytes(msg: &Uplink) -> Vec<u8> {
    msg.encode().unwrap().to_bytes()
}

#[test]
fn packed_pose_layout_matches_the_firmware_struct() {
    // extPosePackedItem: u8 id; i16 x, y, z (mm); u32 quat — packed, little-endian, after the
    // type byte 9 on port 6 channel 1. The id is the drone's last address byte.
    let uri: RadioUri = "radio://0/80/2M/E7E7E7E705".parse().unwrap();
    let q = Quaternion::from_yaw(0.5);
    let pose = PackedPose {
        id: uri.drone_id(),
        position: [1.234, -0.5, 2.0],
        orientation: q,
    };
    let other = PackedPose {
        id: 7,
        position: [-32.767, 32.767, 0.0009],
        orientation: Quaternion::IDENTITY,
    };
    let msg = Uplink::Localization(Localization::PackedPoses(
        PackedPoses::new(&[pose, other]).unwrap(),
    ));
    let mut expected = vec![0x6D, 9, 5];
    for mm in [1234i16, -500, 2000] {
        expected.extend(mm.to_le_bytes());
    }
    expected.extend(compress(q).unwrap().to_le_bytes());
    expected.push(7);
    for mm in [-32767i16, 32767, 0] {
        expected.extend(mm.to_le_bytes());
    }
    expected.extend((3u32 << 30).to_le_bytes());
    assert_eq!(bytes(&msg), expected);
    assert_eq!(expected.len(), 1 + 1 + 2 * 11);
    assert!(msg.is_broadcast());
    assert!(!Uplink::Setpoint(Setpoint::Stop).is_broadcast());
}

#[test]
fn packed_position_layout_matches_the_firmware_struct() {
    // extPositionPackedItem: u8 id; i16 x, y, z (mm), on port 6 channel 2 with no type byte.
    let items: Vec<PackedPosition> = (1..=4)
        .map(|id| PackedPosition {
            id,
            position: [f64::from(id) * 0.1, -0.25, 1.0],
        })
        .collect();
    let msg = Uplink::Localization(Localization::PackedPositions(
        PackedPositions::new(&items).unwrap(),
    ));
    let mut expected = vec![0x6E];
    for id in 1..=4u8 {
        expected.push(id);
        for mm in [i16::from(id) * 100, -250, 1000] {
            expected.extend(mm.to_le_bytes());
        }
    }
    assert_eq!(bytes(&msg), expected);
    assert_eq!(expected.len(), 1 + 28);
}

#[test]
fn broadcasts_pack_two_poses_or_four_positions_per_packet() {
    let poses: Vec<PackedPose> = (0..5)
        .map(|id| PackedPose {
            id,
            position: [0.0, 0.0, f64::from(id)],
            orientation: Quaternion::IDENTITY,
        })
        .collect();
    let packets: Vec<Packet> = pack_poses(&poses).collect::<Result<_, _>>().unwrap();
    assert_eq!(
        packets
            .iter()
            .map(|p| p.payload().len())
            .collect::<Vec<_>>(),
        [23, 23, 12]
    );
    // Every drone is in exactly one packet, in order.
    let ids: Vec<u8> = packets
        .iter()
        .flat_map(|p| match Uplink::decode(p).unwrap() {
            Uplink::Localization(Localization::PackedPoses(pp)) => {
                pp.items().map(|i| i.id).collect::<Vec<_>>()
            }
            other => panic!("{other:?}"),
        })
        .collect();
    assert_eq!(ids, [0, 1, 2, 3, 4]);

    let positions: Vec<PackedPosition> = (0..9)
        .map(|id| PackedPosition {
            id,
            position: [0.0; 3],
        })
        .collect();
    let sizes: Vec<usize> = pack_positions(&positions)
        .map(|p| p.unwrap().payload().len())
        .collect();
    assert_eq!(sizes, [28, 28, 7]);
}

#[test]
fn values_outside_the_wire_are_errors_naming_the_field() {
    let full = |position: [f64; 3], body_rates: [f64; 3]| {
        Uplink::Setpoint(Setpoint::FullState(FullState {
            position,
            velocity: [0.0; 3],
            acceleration: [0.0; 3],
            orientation: Quaternion::IDENTITY,
            body_rates,
        }))
    };
    // 32.767 m is the last millimetre an i16 holds; 32.768 m would wrap to −32.768 m.
    assert!(full([32.767, 0.0, 0.0], [0.0; 3]).encode().is_ok());
    match full([32.768, 0.0, 0.0], [0.0; 3]).encode() {
        Err(CrtpError::OutOfRange { field, value, .. }) => {
            assert_eq!(field, "position.x");
            assert_eq!(value, 32.768);
        }
        other => panic!("{other:?}"),
    }
    assert!(matches!(
        full([0.0, -40.0, 0.0], [0.0; 3]).encode(),
        Err(CrtpError::OutOfRange {
            field: "position.y",
            ..
        })
    ));
    // 33 rad/s is beyond ±32.767 rad/s in mrad/s.
    assert!(matches!(
        full([0.0; 3], [0.0, 0.0, 33.0]).encode(),
        Err(CrtpError::OutOfRange {
            field: "yaw rate",
            ..
        })
    ));
    assert!(matches!(
        full([f64::NAN, 0.0, 0.0], [0.0; 3]).encode(),
        Err(CrtpError::NotFinite {
            field: "position.x"
        })
    ));
    let pose = PackedPose {
        id: 1,
        position: [40.0, 0.0, 0.0],
        orientation: Quaternion::IDENTITY,
    };
    assert!(matches!(
        Uplink::Localization(Localization::PackedPoses(
            PackedPoses::new(&[pose]).unwrap()
        ))
        .encode(),
        Err(CrtpError::OutOfRange {
            field: "position.x",
            ..
        })
    ));
    assert!(matches!(
        PackedPoses::new(&[pose, pose, pose]),
        Err(CrtpError::ItemCount { max: 2, got: 3, .. })
    ));
    assert!(matches!(
        PackedPositions::new(&[]),
        Err(CrtpError::ItemCount { got: 0, .. })
    ));
    assert!(matches!(
        Uplink::Setpoint(Setpoint::Position {
            position: [1e39, 0.0, 0.0],
            yaw: 0.0
        })
        .encode(),
        Err(CrtpError::OutOfRange {
            field: "position.x",
            ..
        })
    ));
    assert!(matches!(
        Uplink::HighLevel(HighLevel::Takeoff {
            group_mask: 0,
            height: 1.0,
            yaw: None,
            duration: -1.0
        })
        .encode(),
        Err(CrtpError::OutOfRange {
            field: "duration",
            ..
        })
    ));
    assert!(matches!(
        Uplink::NotifySetpointStop {
            remain_valid: Duration::from_secs(5_000_000)
        }
        .encode(),
        Err(CrtpError::OutOfRange { .. })
    ));
    for ms in [0, 5, 15, 2560] {
        assert!(
            matches!(
                Uplink::Log(LogRequest::StartBlock {
                    block_id: 1,
                    period: Duration::from_millis(ms)
                })
                .encode(),
                Err(CrtpError::OutOfRange { .. })
            ),
            "{ms} ms"
        );
    }
    assert!(matches!(
        Uplink::Echo(vec![0; 31]).encode(),
        Err(CrtpError::PayloadTooLong(31))
    ));
    assert_eq!(
        Uplink::Supervisor {
            command: SupervisorCommand::StateRequest,
            legacy: true
        }
        .encode(),
        Err(CrtpError::NoLegacyForm("supervisor state"))
    );
    assert!(matches!(
        Uplink::Setpoint(Setpoint::FullState(FullState {
            position: [0.0; 3],
            velocity: [0.0; 3],
            acceleration: [0.0; 3],
            orientation: Quaternion::new(0.0, 0.0, 0.0, 0.0),
            body_rates: [0.0; 3],
        }))
        .encode(),
        Err(CrtpError::ZeroQuaternion)
    ));
}

fn decode(bytes: &[u8]) -> Result<Uplink, CrtpError> {
    Uplink::decode(&Packet::from_bytes(bytes).unwrap())
}

#[test]
fn malformed_packets_are_typed_errors() {
    // A position setpoint one byte short (the firmware asserts the exact size).
    assert_eq!(
        decode(&[0x7C, 7, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]),
        Err(CrtpError::Length {
            what: "position setpoint",
            expected: 16,
            got: 15
        })
    );
    // Manual setpoints (type 11) are not ours to decode.
    assert_eq!(
        decode(&[0x7C, 11]),
        Err(CrtpError::UnknownCommand {
            port: 7,
            channel: 0,
            command: 11
        })
    );
    // A ragged packed-position broadcast (one and a half items).
    assert!(matches!(
        decode(&[0x6E, 1, 0, 0, 0, 0, 0, 0, 2, 0, 0]),
        Err(CrtpError::Length {
            what: "packed positions",
            ..
        })
    ));
    // NaN in a float field is refused rather than flown.
    let mut ext = vec![0x6C];
    ext.extend(f32::NAN.to_le_bytes());
    ext.extend([0; 8]);
    assert_eq!(
        decode(&ext),
        Err(CrtpError::NotFinite {
            field: "position.x"
        })
    );
    assert_eq!(
        decode(&[0x3C, 0]),
        Err(CrtpError::UnknownChannel {
            port: 3,
            channel: 0
        })
    );
    assert!(matches!(
        decode(&[0x9D]),
        Err(CrtpError::Length {
            expected: 1,
            got: 0,
            ..
        })
    ));
}

#[test]
fn legacy_forms_decode_to_the_same_commands() {
    assert_eq!(
        decode(&[0x6D, 3]).unwrap(),
        Uplink::Supervisor {
            command: SupervisorCommand::EmergencyStop,
            legacy: true
        }
    );
    assert_eq!(
        decode(&[0xDC, 1, 1]).unwrap(),
        Uplink::Supervisor {
            command: SupervisorCommand::Arm(true),
            legacy: true
        }
    );
    assert_eq!(
        decode(&[0x9D, 4]).unwrap(),
        Uplink::Supervisor {
            command: SupervisorCommand::EmergencyStopWatchdog,
            legacy: false
        }
    );
    // Legacy velocity setpoints carry the yaw rate negated; the typed value is the same.
    let modern = Setpoint::VelocityWorld {
        velocity: [0.0; 3],
        yaw_rate: 1.0,
        legacy: false,
    };
    let legacy = Setpoint::VelocityWorld {
        velocity: [0.0; 3],
        yaw_rate: 1.0,
        legacy: true,
    };
    let (m, l) = (modern.encode().unwrap(), legacy.encode().unwrap());
    assert_eq!(m.payload()[0], 8);
    assert_eq!(l.payload()[0], 1);
    let rate = |p: &Packet| f32::from_le_bytes(p.payload()[13..17].try_into().unwrap());
    assert_eq!(rate(&m), -rate(&l));
    assert!((rate(&m) - 57.29578).abs() < 1e-4);
}

#[test]
fn replies_decode_from_firmware_bytes() {
    let reply = |bytes: &[u8]| Downlink::decode(&Packet::from_bytes(bytes).unwrap());
    // crtp_supervisor.c: [CMD_RESPONSE | cmd, success, isArmed] on the command channel.
    assert_eq!(
        reply(&[0x9D, 0x81, 1, 1]).unwrap(),
        Downlink::Supervisor(SupervisorReply::Arm {
            success: true,
            armed: true
        })
    );
    assert_eq!(
        reply(&[0x9D, 0x81, 0, 0]).unwrap(),
        Downlink::Supervisor(SupervisorReply::Arm {
            success: false,
            armed: false
        })
    );
    let Downlink::Supervisor(SupervisorReply::State(state)) =
        reply(&[0x9C, 0x8C, 0b0001_1010, 0b0000_0001]).unwrap()
    else {
        panic!()
    };
    assert!(state.is_armed() && state.can_fly() && state.is_flying());
    assert!(state.high_level_active() && !state.is_locked() && !state.can_be_armed());
    // Log data for a vbat block: [block id, u24 timestamp, f32].
    let mut data = vec![0x5E, 3, 0x10, 0x27, 0x00];
    data.extend(3.9f32.to_le_bytes());
    let Downlink::Log(LogReply::Data(d)) = reply(&data).unwrap() else {
        panic!()
    };
    assert_eq!(
        d,
        LogData {
            block_id: 3,
            timestamp_ms: 10_000,
            values: 3.9f32.to_le_bytes().to_vec()
        }
    );
    assert_eq!(d.f32_at(0).unwrap(), 3.9);
    assert!(matches!(d.f32_at(1), Err(CrtpError::Length { .. })));
    // A log control answer with an errno (17 = EEXIST: the block already exists).
    assert_eq!(
        reply(&[0x5D, 6, 1, 17]).unwrap(),
        Downlink::Log(LogReply::Control {
            command: 6,
            block_id: 1,
            status: 17
        })
    );
}

#[test]
fn named_ports_match_header_numbers() {
    for n in 0..16u8 {
        if let Some(port) = CrtpPort::from_number(n) {
            assert_eq!(port.number(), n);
            assert_eq!(u8::from(port), n);
        }
    }
    assert_eq!(CrtpPort::from_number(1), None);
    let p = Packet::new(CrtpPort::Supervisor.into(), 1, &[3]).unwrap();
    assert_eq!(p.crtp_port(), Some(CrtpPort::Supervisor));
    assert_eq!(p.header(), 0x9D);
    assert!(Packet::null().is_null());
    assert_eq!(Packet::null().to_bytes(), [0xFF]);
}
