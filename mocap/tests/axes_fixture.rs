//! The up-axis check on a real Motive capture (`fixtures/natnet/`, Motive 2.1 streaming Y-up):
//! converted with the right setting, the rigid body's height comes out as z; with the wrong
//! one, the check fails and names the setting that would fix it.

use std::collections::HashMap;
use std::sync::Arc;

use mocap::axes::{UpAxis, check_height};
use mocap::client::to_mocap_frame;
use mocap::natnet::{self, Message, Version};

fn fixture(name: &str) -> Vec<u8> {
    let path = format!(
        "{}/../fixtures/natnet/motive-2.1-natnet-3.0/{name}",
        env!("CARGO_MANIFEST_DIR")
    );
    std::fs::read(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

#[test]
fn real_y_up_frame_has_its_height_on_z() {
    let packet = fixture("mocapframe.bin");
    let Message::FrameOfData(frame) = natnet::decode(&packet, Version::V3_0).unwrap() else {
        panic!("not a frame");
    };
    let names: HashMap<i32, Arc<str>> = [(2, Arc::from("RaceQuad"))].into();
    let converted = to_mocap_frame(&frame, &names, UpAxis::Y, Some(3_312_787), 0);
    assert_eq!(converted.frame_number, 162734);
    let body = converted.body(2).expect("RaceQuad");
    assert_eq!(body.name.as_deref(), Some("RaceQuad"));
    assert!(body.tracking_valid);
    // Motive's (0.1744, 1.4471, -0.7343), y up → ours (0.1744, 0.7343, 1.4471), z up.
    let p = body.position;
    assert!(
        (p.x - 0.1744).abs() < 1e-4 && (p.y - 0.7343).abs() < 1e-4 && (p.z - 1.4471).abs() < 1e-4,
        "{p:?}"
    );
    // The quaternion's vector part rotates with the axes; w (negative here) is kept.
    let q = body.orientation;
    assert!(
        (q.x + 0.0546).abs() < 1e-4 && (q.y + 0.0437).abs() < 1e-4 && (q.z - 0.5099).abs() < 1e-4
    );
    assert!((q.w + 0.8574).abs() < 1e-4);
    assert_eq!(check_height(body, UpAxis::Y, 1.45, 0.05), Ok(()));
    // Server latency from the ticks: (transmit − mid-exposure) / clock frequency.
    let latency = converted.server_latency.unwrap();
    assert!((latency - (1416497748722u64 - 1416497730518) as f64 / 3_312_787.0).abs() < 1e-9);

    let wrong = to_mocap_frame(&frame, &names, UpAxis::Z, Some(3_312_787), 0);
    let err = check_height(wrong.body(2).unwrap(), UpAxis::Z, 1.45, 0.05).unwrap_err();
    assert!(
        err.to_string().contains("set the mocap up axis to `y`"),
        "{err}"
    );
}
