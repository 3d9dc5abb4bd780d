//! Encode → decode is the identity for every bitstream version 2.5 … 4.2 (random content that
//! the version can carry), and MODELDEF datasets of unknown type are skipped by their 4.1 size.

use mocap::natnet::owned::{self, Dataset};
use mocap::natnet::{
    self, AssetMarker, AssetRigidBody, Connect, DecodeError, EchoRequest, EchoResponse,
    FrameParams, FrameTicks, LabeledMarker, Message, MessageId, Name, PrecisionTimestamp,
    RigidBodyMarker, ServerDetails, ServerInfo, Version,
};
use proptest::collection::vec;
use proptest::prelude::*;
use proptest::strategy::BoxedStrategy;

/// One version per gate: 2.5 (no params, no timestamp), 2.6 (params, f32 timestamp), 2.7
/// (f64 timestamp), 2.9 (force plates), 2.11 (devices), 3.0 (no body markers, ticks,
/// residuals), 3.1, 4.0 (marker names), 4.1 (sizes, assets, precision time), 4.2
/// (orientation offsets).
const VERSIONS: [Version; 10] = [
    Version::V2_5,
    Version::V2_6,
    Version::V2_7,
    Version::V2_9,
    Version::V2_11,
    Version::V3_0,
    Version::V3_1,
    Version::V4_0,
    Version::V4_1,
    Version::V4_2,
];

fn real() -> impl Strategy<Value = f32> + Clone {
    -100.0f32..100.0
}
fn vec3() -> impl Strategy<Value = [f32; 3]> + Clone {
    prop::array::uniform3(real())
}
fn quat() -> impl Strategy<Value = [f32; 4]> + Clone {
    prop::array::uniform4(-1.0f32..1.0)
}
fn name() -> impl Strategy<Value = String> + Clone {
    // Any printable text, no NUL (which would end the string on the wire).
    "\\PC{0,16}"
}
/// `Some(value)` when the version carries the field, else `None`.
fn gated<T: std::fmt::Debug + Clone + 'static>(
    present: bool,
    s: impl Strategy<Value = T> + 'static,
) -> BoxedStrategy<Option<T>> {
    if present {
        s.prop_map(Some).boxed()
    } else {
        Just(None).boxed()
    }
}
/// Items when the version carries the list, else an empty list.
fn gated_vec<T: std::fmt::Debug + Clone + 'static>(
    present: bool,
    s: impl Strategy<Value = T> + 'static,
    max: usize,
) -> BoxedStrategy<Vec<T>> {
    if present {
        vec(s, 0..max).boxed()
    } else {
        Just(Vec::new()).boxed()
    }
}

fn rigid_body(v: Version) -> impl Strategy<Value = owned::RigidBody> + Clone {
    let marker = (vec3(), any::<i32>(), real()).prop_map(|(position, id, size)| RigidBodyMarker {
        position,
        id,
        size,
    });
    (
        any::<i32>(),
        vec3(),
        quat(),
        gated_vec(v.has_rigid_body_markers(), marker, 4),
        real(),
        gated(v.has_params(), any::<i16>()),
    )
        .prop_map(|(id, position, orientation, markers, mean_error, params)| {
            owned::RigidBody {
                id,
                position,
                orientation,
                markers,
                mean_error,
                params,
            }
        })
}

fn asset() -> impl Strategy<Value = owned::Asset> {
    let body = (any::<i32>(), vec3(), quat(), real(), any::<i16>()).prop_map(
        |(id, position, orientation, mean_error, params)| AssetRigidBody {
            id,
            position,
            orientation,
            mean_error,
            params,
        },
    );
    let marker = (any::<i32>(), vec3(), real(), any::<i16>(), real()).prop_map(
        |(id, position, size, params, residual)| AssetMarker {
            id,
            position,
            size,
            params,
            residual,
        },
    );
    (any::<i32>(), vec(body, 0..3), vec(marker, 0..3)).prop_map(|(id, rigid_bodies, markers)| {
        owned::Asset {
            id,
            rigid_bodies,
            markers,
        }
    })
}

fn analog() -> impl Strategy<Value = owned::Analog> {
    (any::<i32>(), vec(vec(real(), 0..4), 0..3))
        .prop_map(|(id, channels)| owned::Analog { id, channels })
}

fn frame(v: Version) -> impl Strategy<Value = owned::FrameOfData> {
    let marker_set =
        (name(), vec(vec3(), 0..4)).prop_map(|(name, markers)| owned::MarkerSet { name, markers });
    let skeleton = (any::<i32>(), vec(rigid_body(v), 0..3))
        .prop_map(|(id, rigid_bodies)| owned::Skeleton { id, rigid_bodies });
    let labeled = (
        any::<i32>(),
        vec3(),
        real(),
        gated(v.has_params(), any::<i16>()),
        gated(v.has_marker_residual(), real()),
    )
        .prop_map(|(id, position, size, params, residual)| LabeledMarker {
            id,
            position,
            size,
            params,
            residual,
        });
    let timestamp: BoxedStrategy<Option<f64>> = if v.has_f64_timestamp() {
        (0.0f64..1e6).prop_map(Some).boxed()
    } else if v.has_params() {
        // 2.6 carries an f32: only f32-representable times survive the wire.
        (0.0f32..1e6).prop_map(|t| Some(f64::from(t))).boxed()
    } else {
        Just(None).boxed()
    };
    let ticks = (any::<u64>(), any::<u64>(), any::<u64>()).prop_map(|(a, b, c)| FrameTicks {
        camera_mid_exposure: a,
        camera_data_received: b,
        transmit: c,
    });
    let precision = (any::<u32>(), any::<u32>())
        .prop_map(|(seconds, fraction)| PrecisionTimestamp { seconds, fraction });
    let suffix = (
        gated(v.has_latency(), real()),
        any::<u32>(),
        any::<u32>(),
        timestamp,
        gated(v.has_ticks(), ticks),
        gated(v.has_precision_timestamp(), precision),
        gated(v.has_params(), any::<i16>().prop_map(FrameParams)),
    );
    (
        any::<i32>(),
        vec(marker_set, 0..3),
        vec(vec3(), 0..4),
        vec(rigid_body(v), 0..6),
        gated_vec(v.has_skeletons(), skeleton, 3),
        gated_vec(v.has_assets(), asset(), 3),
        gated_vec(v.has_labeled_markers(), labeled, 4),
        gated_vec(v.has_force_plates(), analog(), 3),
        gated_vec(v.has_devices(), analog(), 3),
        suffix,
    )
        .prop_map(
            |(
                frame_number,
                marker_sets,
                legacy_markers,
                rigid_bodies,
                skeletons,
                assets,
                labeled_markers,
                force_plates,
                devices,
                (latency, timecode, timecode_subframe, timestamp, ticks, precision, params),
            )| owned::FrameOfData {
                frame_number,
                marker_sets,
                legacy_markers,
                rigid_bodies,
                skeletons,
                assets,
                labeled_markers,
                force_plates,
                devices,
                latency,
                timecode,
                timecode_subframe,
                timestamp,
                ticks,
                precision_timestamp: precision,
                params,
            },
        )
}

fn rb_desc(v: Version) -> impl Strategy<Value = owned::RigidBodyDesc> + Clone {
    let marker = (
        vec3(),
        any::<i32>(),
        gated(v.has_description_marker_names(), name()),
    )
        .prop_map(|(position, active_label, name)| owned::MarkerDesc {
            position,
            active_label,
            name,
        });
    (
        name(),
        any::<i32>(),
        any::<i32>(),
        vec3(),
        gated(v.has_orientation_offset(), quat()),
        gated_vec(v.has_description_markers(), marker, 4),
    )
        .prop_map(
            |(name, id, parent_id, offset, orientation_offset, markers)| owned::RigidBodyDesc {
                name,
                id,
                parent_id,
                offset,
                orientation_offset,
                markers,
            },
        )
}

fn modeldef(v: Version) -> impl Strategy<Value = owned::ModelDef> {
    let marker_set = (name(), vec(name(), 0..4)).prop_map(|(name, marker_names)| {
        Dataset::MarkerSet(owned::MarkerSetDesc { name, marker_names })
    });
    let skeleton =
        (name(), any::<i32>(), vec(rb_desc(v), 0..3)).prop_map(|(name, id, rigid_bodies)| {
            Dataset::Skeleton(owned::SkeletonDesc {
                name,
                id,
                rigid_bodies,
            })
        });
    // A camera description is skippable in every version: name, position, orientation.
    let camera = ("[a-z]{0,8}", vec(any::<u8>(), 28..=28)).prop_map(|(n, pose)| {
        let mut body = n.into_bytes();
        body.push(0);
        body.extend(pose);
        Dataset::Other {
            kind: natnet::kind::CAMERA,
            body,
        }
    });
    // From 4.1 any type is skippable by its size, even one this codec has never heard of.
    let other: BoxedStrategy<Dataset> = if v.has_dataset_sizes() {
        (
            prop_oneof![Just(3), Just(4), Just(6), 7..1000i32],
            vec(any::<u8>(), 0..40),
        )
            .prop_map(|(kind, body)| Dataset::Other { kind, body })
            .boxed()
    } else {
        camera.clone().boxed()
    };
    let dataset = prop_oneof![
        marker_set,
        rb_desc(v).prop_map(Dataset::RigidBody),
        skeleton,
        camera,
        other,
    ];
    vec(dataset, 0..6).prop_map(|datasets| owned::ModelDef { datasets })
}

fn version_and<T: std::fmt::Debug, S: Strategy<Value = T>>(
    f: impl Fn(Version) -> S,
) -> impl Strategy<Value = (Version, T)> {
    prop::sample::select(&VERSIONS[..]).prop_flat_map(move |v| (Just(v), f(v)))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    #[test]
    fn frame_round_trip((v, f) in version_and(frame)) {
        let mut packet = Vec::new();
        f.encode(v, &mut packet).unwrap();
        let decoded = natnet::FrameOfData::decode(&packet, v).unwrap();
        prop_assert_eq!(decoded.version, v);
        prop_assert_eq!(&decoded.to_owned_frame(), &f);
        // And the generic entry point agrees.
        prop_assert!(matches!(natnet::decode(&packet, v), Ok(Message::FrameOfData(_))));
    }

    #[test]
    fn modeldef_round_trip((v, m) in version_and(modeldef)) {
        let mut packet = Vec::new();
        m.encode(v, &mut packet).unwrap();
        let decoded = natnet::ModelDef::decode(&packet, v).unwrap();
        prop_assert_eq!(&decoded.to_owned_modeldef(), &m);
    }

    #[test]
    fn serverinfo_round_trip(
        app in prop::array::uniform4(any::<u8>()),
        nat in prop::sample::select(&VERSIONS[..]),
        n in "[A-Za-z0-9 ]{0,255}",
        clock in any::<u64>(),
        port in any::<u16>(),
        multicast in any::<bool>(),
        group in any::<[u8; 4]>(),
    ) {
        let info = ServerInfo {
            name: Name::from(n.as_str()),
            app_version: Version::from_bytes(app),
            natnet_version: nat,
            details: nat.has_server_details().then_some(ServerDetails {
                clock_frequency: clock,
                data_port: port,
                multicast,
                multicast_group: group.into(),
            }),
        };
        let mut packet = Vec::new();
        info.encode(&mut packet).unwrap();
        prop_assert_eq!(natnet::decode(&packet, nat).unwrap(), Message::ServerInfo(info));
    }

    #[test]
    fn command_round_trip(
        n in "[A-Za-z0-9]{0,255}",
        app in any::<[u8; 4]>(),
        nat in any::<[u8; 4]>(),
        bitstream in prop::option::of(prop::sample::select(&VERSIONS[..])),
        subscribed in any::<bool>(),
        t in any::<u64>(),
        ticks in any::<u64>(),
        text in "\\PC{0,100}",
    ) {
        let c = Connect {
            name: Name::from(n.as_str()),
            app_version: Some(Version::from_bytes(app)),
            natnet_version: Some(Version::from_bytes(nat)),
            subscribed_data_only: subscribed,
            bitstream,
        };
        let v = Version::V3_0;
        let mut p = Vec::new();
        c.encode(MessageId::Connect, &mut p).unwrap();
        prop_assert_eq!(natnet::decode(&p, v).unwrap(), Message::Connect(c));

        p.clear();
        EchoRequest { client_time: t }.encode(&mut p);
        prop_assert_eq!(natnet::decode(&p, v).unwrap(), Message::EchoRequest(EchoRequest { client_time: t }));
        p.clear();
        let r = EchoResponse { client_time: t, server_ticks: ticks };
        r.encode(&mut p);
        prop_assert_eq!(natnet::decode(&p, v).unwrap(), Message::EchoResponse(r));

        p.clear();
        natnet::encode_string(MessageId::MessageString, &text, &mut p).unwrap();
        prop_assert_eq!(natnet::decode(&p, v).unwrap(), Message::MessageString(Name::from(text.as_str())));
        p.clear();
        natnet::encode_string(MessageId::Request, &text, &mut p).unwrap();
        prop_assert_eq!(natnet::decode(&p, v).unwrap(), Message::Request(Name::from(text.as_str())));
    }
}

#[test]
fn empty_messages_round_trip() {
    for (id, want) in [
        (MessageId::KeepAlive, Message::KeepAlive),
        (MessageId::RequestModelDef, Message::RequestModelDef),
        (MessageId::RequestFrameOfData, Message::RequestFrameOfData),
        (MessageId::Disconnect, Message::Disconnect),
        (MessageId::DisconnectByTimeout, Message::DisconnectByTimeout),
        (MessageId::UnrecognizedRequest, Message::UnrecognizedRequest),
    ] {
        let mut p = Vec::new();
        natnet::encode_empty(id, &mut p);
        assert_eq!(p.len(), 4);
        assert_eq!(natnet::decode(&p, Version::V4_2).unwrap(), want);
    }
}

fn rb(name: &str, id: i32) -> Dataset {
    Dataset::RigidBody(owned::RigidBodyDesc {
        name: name.into(),
        id,
        parent_id: -1,
        offset: [0.0; 3],
        orientation_offset: None,
        markers: vec![owned::MarkerDesc {
            position: [0.01, 0.02, 0.03],
            active_label: 0,
            name: Some("m1".into()),
        }],
    })
}

/// A 4.1 MODELDEF with a dataset type no SDK defines, between two rigid bodies, written by
/// hand (not by this crate's encoder): the unknown dataset is skipped by its size and both
/// rigid bodies come through.
#[test]
fn unknown_dataset_is_skipped_by_its_4_1_size() {
    fn cstr(p: &mut Vec<u8>, s: &str) {
        p.extend_from_slice(s.as_bytes());
        p.push(0);
    }
    fn rb_body(name: &str, id: i32) -> Vec<u8> {
        let mut b = Vec::new();
        cstr(&mut b, name);
        b.extend_from_slice(&id.to_le_bytes());
        b.extend_from_slice(&(-1i32).to_le_bytes());
        b.extend_from_slice(&[0; 12]); // offset
        b.extend_from_slice(&1i32.to_le_bytes()); // one marker
        for x in [0.01f32, 0.02, 0.03] {
            b.extend_from_slice(&x.to_le_bytes());
        }
        b.extend_from_slice(&0i32.to_le_bytes()); // active label
        cstr(&mut b, "m1");
        b
    }
    let mut payload = Vec::new();
    payload.extend_from_slice(&3i32.to_le_bytes());
    let unknown: Vec<u8> = (0..37u8).map(|i| i.wrapping_mul(97)).collect();
    for (kind, body) in [
        (1i32, rb_body("cf1", 1)),
        (77, unknown.clone()),
        (1, rb_body("cf2", 2)),
    ] {
        payload.extend_from_slice(&kind.to_le_bytes());
        payload.extend_from_slice(&(body.len() as i32).to_le_bytes());
        payload.extend_from_slice(&body);
    }
    let mut packet = vec![5, 0];
    packet.extend_from_slice(&(payload.len() as u16).to_le_bytes());
    packet.extend_from_slice(&payload);

    let def = natnet::ModelDef::decode(&packet, Version::V4_1).unwrap();
    let names: Vec<String> = def.rigid_bodies().map(|b| b.name.to_string()).collect();
    assert_eq!(names, ["cf1", "cf2"]);
    assert_eq!(
        def.datasets.get(1),
        Some(natnet::Dataset::Other {
            kind: 77,
            body: &unknown
        })
    );
    // Our encoder writes the same bytes for the same content.
    let owned = owned::ModelDef {
        datasets: vec![
            rb("cf1", 1),
            Dataset::Other {
                kind: 77,
                body: unknown.clone(),
            },
            rb("cf2", 2),
        ],
    };
    let mut ours = Vec::new();
    owned.encode(Version::V4_1, &mut ours).unwrap();
    assert_eq!(ours, packet);

    // Before 4.1 there is no size, so the same unknown type is a typed error.
    let mut old = Vec::new();
    owned.encode(Version::V4_0, &mut old).unwrap();
    match natnet::ModelDef::decode(&old, Version::V4_0) {
        Err(DecodeError::UnknownDataset { index, kind, .. }) => {
            assert_eq!((index, kind), (1, 77));
        }
        other => panic!("expected UnknownDataset, got {other:?}"),
    }
}

/// A 4.1 frame whose rigid-body section size disagrees with its contents is rejected, with
/// the offset of the size field.
#[test]
fn section_size_mismatch_is_reported() {
    let f = owned::FrameOfData {
        rigid_bodies: vec![owned::RigidBody::default(); 2],
        ..Default::default()
    };
    let mut p = Vec::new();
    f.encode(Version::V4_1, &mut p).unwrap();
    // header 4, frame number 4, marker sets 8, legacy markers 8, rigid-body count 4 → size at 28.
    let size_at = 28;
    assert_eq!(
        i32::from_le_bytes(p[size_at..size_at + 4].try_into().unwrap()),
        2 * 38
    );
    p[size_at..size_at + 4].copy_from_slice(&(38i32).to_le_bytes());
    match natnet::FrameOfData::decode(&p, Version::V4_1) {
        Err(DecodeError::Truncated { .. } | DecodeError::SizeMismatch { .. }) => {}
        other => panic!("expected a size error, got {other:?}"),
    }
    p[size_at..size_at + 4].copy_from_slice(&(2 * 38 + 2i32).to_le_bytes());
    match natnet::FrameOfData::decode(&p, Version::V4_1) {
        Err(DecodeError::SizeMismatch {
            offset,
            declared,
            actual,
            ..
        }) => {
            assert_eq!((offset, declared, actual), (size_at, 78, 76));
        }
        other => panic!("expected SizeMismatch, got {other:?}"),
    }
}

/// Hostile counts are rejected up front with where they are, before any loop runs.
#[test]
fn hostile_count_is_a_typed_error() {
    let f = owned::FrameOfData::default();
    let mut p = Vec::new();
    f.encode(Version::V3_0, &mut p).unwrap();
    // Rigid-body count at 4 (header) + 4 (frame) + 4 (marker sets) + 4 (legacy) = 16.
    for bad in [i32::MAX, -1, 1_000_000] {
        p[16..20].copy_from_slice(&bad.to_le_bytes());
        match natnet::FrameOfData::decode(&p, Version::V3_0) {
            Err(DecodeError::BadCount {
                field,
                offset,
                value,
                ..
            }) => {
                assert_eq!(
                    (field, offset, value),
                    ("rigid body count", 16, i64::from(bad))
                );
            }
            other => panic!("expected BadCount, got {other:?}"),
        }
    }
}

#[test]
fn payload_length_mismatch_and_trailing_bytes() {
    let f = owned::FrameOfData::default();
    let mut p = Vec::new();
    f.encode(Version::V3_0, &mut p).unwrap();
    let mut longer = p.clone();
    longer.push(0);
    assert!(matches!(
        natnet::decode(&longer, Version::V3_0),
        Err(DecodeError::PayloadLength { declared, actual, .. }) if actual == declared + 1
    ));
    // Declared length includes an extra byte the frame does not use.
    let n = (longer.len() - 4) as u16;
    longer[2..4].copy_from_slice(&n.to_le_bytes());
    assert!(matches!(
        natnet::decode(&longer, Version::V3_0),
        Err(DecodeError::TrailingBytes { unused: 1, .. })
    ));
    // A non-zero end-of-data tag is reported where it is.
    let at = p.len() - 4;
    p[at] = 1;
    assert!(matches!(
        natnet::decode(&p, Version::V3_0),
        Err(DecodeError::EndOfData { offset, value: 1, .. }) if offset == at
    ));
}

/// The same owned frame encodes to different layouts per version; decoding it with the wrong
/// version is an error or at least not the same frame (frames carry no version).
#[test]
fn versions_differ_on_the_wire() {
    let f = owned::FrameOfData {
        rigid_bodies: vec![owned::RigidBody {
            id: 1,
            position: [1.0, 2.0, 3.0],
            orientation: [0.0, 0.0, 0.0, 1.0],
            ..Default::default()
        }],
        ..Default::default()
    };
    let mut lens = Vec::new();
    for v in VERSIONS {
        let mut p = Vec::new();
        f.encode(v, &mut p).unwrap();
        lens.push(p.len());
    }
    // 2.5 < 2.6 (params, timestamp) < 2.7 (f64 timestamp) < 2.9 (force plates) < 2.11
    // (devices); 3.0 drops latency and body markers but adds ticks and residual fields.
    assert!(lens[0] < lens[1] && lens[1] < lens[2] && lens[2] < lens[3] && lens[3] < lens[4]);
    assert!(
        lens[8] > lens[7],
        "4.1 adds sizes, assets and precision time"
    );
    assert!(
        natnet::decode(
            &{
                let mut p = Vec::new();
                f.encode(Version::V4_1, &mut p).unwrap();
                p
            },
            Version::V3_0
        )
        .is_err()
    );
}

#[test]
fn encode_errors() {
    let f = owned::FrameOfData {
        marker_sets: vec![owned::MarkerSet {
            name: "a\0b".into(),
            markers: vec![],
        }],
        ..Default::default()
    };
    let mut p = vec![9, 9];
    assert!(matches!(
        f.encode(Version::V3_0, &mut p),
        Err(natnet::EncodeError::NulInString { .. })
    ));
    assert_eq!(p, [9, 9], "a failed encode leaves the buffer as it was");
    let big = owned::FrameOfData {
        legacy_markers: vec![[0.0; 3]; 6000],
        ..Default::default()
    };
    assert!(matches!(
        big.encode(Version::V3_0, &mut p),
        Err(natnet::EncodeError::PayloadTooLarge { .. })
    ));
    assert!(matches!(
        f.encode(Version::new(2, 4), &mut p),
        Err(natnet::EncodeError::UnsupportedVersion { .. })
    ));
    let info = ServerInfo {
        name: Name::from("Motive"),
        app_version: Version::new(3, 1),
        natnet_version: Version::V4_1,
        details: None,
    };
    assert!(matches!(
        info.encode(&mut p),
        Err(natnet::EncodeError::Missing { .. })
    ));
    assert_eq!(p, [9, 9]);
}

/// Content a version cannot carry is left out by the encoder (never mis-encoded): a frame
/// with everything encodes to a packet that decodes cleanly at every version, with exactly
/// the parts that version has.
#[test]
fn out_of_version_content_is_dropped_cleanly() {
    let body = owned::RigidBody {
        id: 1,
        position: [1.0, 2.0, 3.0],
        orientation: [0.0, 0.0, 0.0, 1.0],
        markers: vec![RigidBodyMarker::default(); 2],
        mean_error: 0.5,
        params: None,
    };
    let full = owned::FrameOfData {
        frame_number: 7,
        rigid_bodies: vec![body.clone()],
        skeletons: vec![owned::Skeleton {
            id: 2,
            rigid_bodies: vec![body],
        }],
        assets: vec![owned::Asset::default()],
        labeled_markers: vec![LabeledMarker {
            params: Some(1),
            residual: Some(0.25),
            ..Default::default()
        }],
        force_plates: vec![owned::Analog::default()],
        devices: vec![owned::Analog::default()],
        latency: Some(0.004),
        timestamp: Some(1.5),
        ticks: Some(FrameTicks::default()),
        precision_timestamp: Some(PrecisionTimestamp::default()),
        params: Some(FrameParams(FrameParams::MODELS_CHANGED)),
        ..Default::default()
    };
    for v in VERSIONS {
        let mut p = Vec::new();
        full.encode(v, &mut p).unwrap();
        let f = natnet::FrameOfData::decode(&p, v).unwrap();
        let rb = f.rigid_bodies.get(0).unwrap();
        assert_eq!(
            rb.markers.len(),
            if v < Version::V3_0 { 2 } else { 0 },
            "{v}"
        );
        assert!(rb.tracking_valid(), "{v}: params None is sent as tracked");
        assert_eq!(rb.params.is_some(), v >= Version::V2_6, "{v}");
        assert_eq!(f.skeletons.len(), 1, "{v}");
        assert_eq!(f.assets.len(), usize::from(v >= Version::V4_1), "{v}");
        assert_eq!(f.force_plates.len(), usize::from(v >= Version::V2_9), "{v}");
        assert_eq!(f.devices.len(), usize::from(v >= Version::V2_11), "{v}");
        let m = f.labeled_markers.get(0).unwrap();
        assert_eq!(m.params.is_some(), v >= Version::V2_6, "{v}");
        assert_eq!(m.residual.is_some(), v >= Version::V3_0, "{v}");
        assert_eq!(f.latency.is_some(), v < Version::V3_0, "{v}");
        assert_eq!(f.timestamp, (v >= Version::V2_6).then_some(1.5), "{v}");
        assert_eq!(f.ticks.is_some(), v >= Version::V3_0, "{v}");
        assert_eq!(f.precision_timestamp.is_some(), v >= Version::V4_1, "{v}");
        assert_eq!(f.models_changed(), v >= Version::V2_6, "{v}");
    }
}
