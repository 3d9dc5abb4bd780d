//! The client's per-frame work on a 50-body NatNet 4.1 frame: decode the datagram and turn
//! it into the owned, Z-up `MocapFrame` (names, axes, validity, latency). At 1000 frames/s
//! the budget is 1 ms per frame; this is how much of it the client uses.

use std::collections::HashMap;
use std::hint::black_box;
use std::sync::Arc;

use criterion::{Criterion, criterion_group, criterion_main};
use mocap::axes::UpAxis;
use mocap::client::to_mocap_frame;
use mocap::natnet::{self, Message, Version, owned};

fn fifty_body_packet(version: Version) -> Vec<u8> {
    let frame = owned::FrameOfData {
        frame_number: 123_456,
        rigid_bodies: (1..=50)
            .map(|id| owned::RigidBody {
                id,
                position: [id as f32 * 0.1, 1.0, -(id as f32) * 0.05],
                orientation: [0.0, 0.3826834, 0.0, 0.9238795],
                markers: Vec::new(),
                mean_error: 0.0004,
                params: Some(1),
            })
            .collect(),
        timestamp: Some(1234.5),
        ticks: Some(owned::FrameTicks {
            camera_mid_exposure: 1_000_000,
            camera_data_received: 1_010_000,
            transmit: 1_030_000,
        }),
        params: Some(owned::FrameParams(0)),
        ..Default::default()
    };
    let mut out = Vec::new();
    frame.encode(version, &mut out).unwrap();
    out
}

fn client_frame(c: &mut Criterion) {
    let packet = fifty_body_packet(Version::V4_1);
    let names: HashMap<i32, Arc<str>> = (1..=50)
        .map(|id| (id, Arc::from(format!("cf{id}"))))
        .collect();
    c.bench_function("client: decode + convert 50-body 4.1 frame", |b| {
        b.iter(|| {
            let Ok(Message::FrameOfData(frame)) = natnet::decode(black_box(&packet), Version::V4_1)
            else {
                panic!("not a frame");
            };
            black_box(to_mocap_frame(
                &frame,
                &names,
                UpAxis::Y,
                Some(10_000_000),
                0,
            ))
        })
    });
}

criterion_group!(benches, client_frame);
criterion_main!(benches);
