//! Every real Motive capture in `fixtures/natnet/` decodes to the values its README states,
//! consuming exactly the declared payload length.

use std::net::Ipv4Addr;
use std::path::PathBuf;

use mocap::natnet::{self, Dataset, Message, Version};

fn fixture(name: &str) -> Vec<u8> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../fixtures/natnet/motive-2.1-natnet-3.0")
        .join(name);
    std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

const V3: Version = Version::V3_0;

fn close(a: f32, b: f32) -> bool {
    (a - b).abs() < 5e-5
}

fn close_all(a: &[f32], b: &[f32]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| close(*x, *y))
}

#[test]
fn serverinfo() {
    let p = fixture("serverinfo.bin");
    let Message::ServerInfo(info) = natnet::decode(&p, V3).unwrap() else {
        panic!("not SERVERINFO")
    };
    assert_eq!(info.name, "Motive");
    assert_eq!(info.app_version, Version::from_bytes([2, 1, 0, 0]));
    assert_eq!(info.natnet_version, Version::from_bytes([3, 0, 0, 0]));
    let d = info.details.unwrap();
    assert_eq!(d.clock_frequency, 3_312_787);
    assert_eq!(d.data_port, 1511);
    assert!(d.multicast);
    assert_eq!(d.multicast_group, Ipv4Addr::new(239, 255, 42, 99));
}

#[test]
fn modeldef() {
    let p = fixture("modeldef.bin");
    let Message::ModelDef(def) = natnet::decode(&p, V3).unwrap() else {
        panic!("not MODELDEF")
    };
    assert_eq!(def.datasets.len(), 3);
    let bodies: Vec<_> = def.rigid_bodies().collect();
    assert_eq!(bodies.len(), 1);
    let rb = bodies[0];
    assert_eq!(rb.name, "RaceQuad");
    assert_eq!(rb.id, 2);
    assert_eq!(rb.parent_id, -1);
    assert_eq!(rb.offset, [0.0; 3]);
    assert_eq!(rb.orientation_offset, None);
    assert_eq!(rb.markers.len(), 5);
    assert!(
        rb.markers
            .iter()
            .all(|m| m.name.is_none() && m.active_label == 0)
    );
    let sets: Vec<_> = def
        .datasets
        .iter()
        .filter_map(|d| match d {
            Dataset::MarkerSet(m) => Some(m),
            _ => None,
        })
        .collect();
    assert_eq!(sets.len(), 2);
    assert_eq!(sets[0].name, "RaceQuad");
    let names: Vec<_> = sets[0].marker_names.iter().map(|n| n.to_string()).collect();
    assert_eq!(
        names,
        ["Marker1", "Marker2", "Marker3", "Marker4", "Marker5"]
    );
    assert_eq!(sets[1].name, "all");
    assert_eq!(sets[1].marker_names.len(), 5);
    assert_eq!(sets[1].marker_names.get(4).unwrap(), "RaceQuad_5");
}

#[test]
fn mocapframe() {
    let p = fixture("mocapframe.bin");
    let Message::FrameOfData(f) = natnet::decode(&p, V3).unwrap() else {
        panic!("not FRAMEOFDATA")
    };
    assert_eq!(f.frame_number, 162_734);
    assert_eq!(f.marker_sets.len(), 0);
    assert_eq!(f.legacy_markers.len(), 5);
    assert_eq!(f.rigid_bodies.len(), 1);
    let rb = f.rigid_bodies.get(0).unwrap();
    assert_eq!(rb.id, 2);
    assert!(
        close_all(&rb.position, &[0.1744, 1.4471, -0.7343]),
        "{:?}",
        rb.position
    );
    assert!(
        close_all(&rb.orientation, &[-0.0546, 0.5099, 0.0437, -0.8574]),
        "{:?}",
        rb.orientation
    );
    assert!(rb.tracking_valid());
    assert!((rb.mean_error - 0.000515).abs() < 5e-7, "{}", rb.mean_error);
    assert!(rb.markers.is_empty());
    assert_eq!(f.skeletons.len(), 0);
    assert_eq!(f.labeled_markers.len(), 6);
    assert!((f.timestamp.unwrap() - 1356.11667).abs() < 1e-5);
    let t = f.ticks.unwrap();
    assert_eq!(t.camera_mid_exposure, 1_416_497_730_518);
    assert_eq!(t.camera_data_received, 1_416_497_745_808);
    assert_eq!(t.transmit, 1_416_497_748_722);
    assert_eq!(f.params.unwrap().0, 0);
    assert_eq!(f.latency, None);
    assert_eq!(f.precision_timestamp, None);
    // 5.5 ms from mid-exposure to transmit at 3.31 MHz.
    let dt = t.exposure_to_transmit(3_312_787).unwrap();
    assert!((dt - 18_204.0 / 3_312_787.0).abs() < 1e-12);
}

#[test]
fn mocapframe_occluded() {
    let p = fixture("mocapframe_occluded.bin");
    let Message::FrameOfData(f) = natnet::decode(&p, V3).unwrap() else {
        panic!("not FRAMEOFDATA")
    };
    assert_eq!(f.frame_number, 269_007);
    let sets: Vec<_> = f.marker_sets.iter().collect();
    assert_eq!(sets.len(), 2);
    assert_eq!(sets[0].name, "FakeTree");
    assert_eq!(sets[0].markers.len(), 5);
    assert_eq!(sets[1].name, "all");
    assert_eq!(sets[1].markers.len(), 5);
    assert_eq!(f.rigid_bodies.len(), 1);
    let rb = f.rigid_body(7).unwrap();
    assert!(
        close_all(&rb.position, &[-0.1541, 0.2829, 0.4707]),
        "{:?}",
        rb.position
    );
    assert!(
        close_all(&rb.orientation, &[-0.0003, -0.0001, 0.0052, -1.0]),
        "{:?}",
        rb.orientation
    );
    assert!(rb.tracking_valid());
    assert_eq!(f.labeled_markers.len(), 4);
    assert!((f.timestamp.unwrap() - 8966.9).abs() < 1e-6);
}

#[test]
fn echo() {
    let req = fixture("echorequest.bin");
    let resp = fixture("echoresponse.bin");
    let Message::EchoRequest(q) = natnet::decode(&req, V3).unwrap() else {
        panic!("not ECHOREQUEST")
    };
    let Message::EchoResponse(r) = natnet::decode(&resp, V3).unwrap() else {
        panic!("not ECHORESPONSE")
    };
    assert_eq!(q.client_time, r.client_time, "the 8 bytes come back");
    assert_eq!(&req[4..12], &resp[4..12]);
    assert_eq!(
        r.server_ticks,
        u64::from_le_bytes(resp[12..20].try_into().unwrap())
    );
    // The server clock runs in the same tick domain as the frames' ticks.
    assert!(r.server_ticks > 1_000_000_000_000);
    // Re-encoding reproduces the captured bytes.
    let mut out = Vec::new();
    q.encode(&mut out);
    assert_eq!(out, req);
    out.clear();
    r.encode(&mut out);
    assert_eq!(out, resp);
}

#[test]
fn client_requests() {
    for (file, discovery) in [("connect.bin", false), ("discovery.bin", true)] {
        let p = fixture(file);
        let c = match natnet::decode(&p, V3).unwrap() {
            Message::Connect(c) if !discovery => c,
            Message::Discovery(c) if discovery => c,
            other => panic!("{file}: {other:?}"),
        };
        assert_eq!(c.name, "NatNetLib");
        assert_eq!(c.app_version, Some(Version::from_bytes([3, 0, 0, 0])));
        assert_eq!(c.natnet_version, Some(Version::from_bytes([3, 0, 0, 0])));
        assert_eq!(c.bitstream, None);
        let mut out = Vec::new();
        let id = if discovery {
            natnet::MessageId::Discovery
        } else {
            natnet::MessageId::Connect
        };
        c.encode(id, &mut out).unwrap();
        assert_eq!(out, p, "{file} re-encodes byte for byte");
    }
    let p = fixture("requestmodeldef.bin");
    assert_eq!(natnet::decode(&p, V3).unwrap(), Message::RequestModelDef);
}

/// Re-encoding the decoded frames and model definition reproduces the captured packets
/// exactly, so the encoder writes what Motive writes.
#[test]
fn reencode_is_byte_identical() {
    for file in ["mocapframe.bin", "mocapframe_occluded.bin"] {
        let p = fixture(file);
        let f = natnet::FrameOfData::decode(&p, V3).unwrap();
        let mut out = Vec::new();
        f.to_owned_frame().encode(V3, &mut out).unwrap();
        assert_eq!(out, p, "{file}");
    }
    let p = fixture("modeldef.bin");
    let def = natnet::ModelDef::decode(&p, V3).unwrap();
    let mut out = Vec::new();
    def.to_owned_modeldef().encode(V3, &mut out).unwrap();
    assert_eq!(out, p);
}

/// Every strict prefix of a fixture is rejected with an error, never a panic or a success.
#[test]
fn truncated_fixtures_are_errors() {
    for file in [
        "mocapframe.bin",
        "mocapframe_occluded.bin",
        "modeldef.bin",
        "serverinfo.bin",
    ] {
        let p = fixture(file);
        for n in 0..p.len() {
            let mut cut = p[..n].to_vec();
            if n >= 4 {
                // Keep the header consistent so the decoder has to find the truncation.
                let len = (n - 4) as u16;
                cut[2..4].copy_from_slice(&len.to_le_bytes());
            }
            assert!(
                natnet::decode(&cut, V3).is_err(),
                "{file} cut at {n} decoded"
            );
        }
    }
}
