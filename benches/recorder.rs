//! The flight recorder's cost per control tick: one 100 Hz tick of a 16-drone flight is 16
//! setpoints and one mocap frame of 16 bodies, into an in-memory sink with the default
//! chunking and zstd compression (chunk closes and their compression are included, amortized
//! over the ticks that fill a chunk).

use std::hint::black_box;
use std::io::Cursor;

use criterion::{Criterion, criterion_group, criterion_main};
use formation_gs::recorder::{FlightRecorder, RecorderOptions, RecordingMeta};
use mocap::frame::{MocapFrame, Quat, RigidBodyPose, Vec3};

const DRONES: u32 = 16;
const TICK_NS: u64 = 10_000_000;

fn frame(tick: u64) -> MocapFrame {
    let t = tick as f64 * 0.01;
    MocapFrame {
        frame_number: tick as i32,
        source_timestamp: Some(t),
        received_unix_ns: 1_765_000_000_000_000_000 + tick * TICK_NS,
        server_latency: Some(0.0042),
        bodies: (0..DRONES)
            .map(|i| {
                let a = t * 0.3 + f64::from(i) * 0.39;
                RigidBodyPose {
                    id: i as i32 + 1,
                    name: Some(format!("cf{}", i + 1).into()),
                    position: Vec3::new(2.0 + a.cos(), 2.0 + a.sin(), 1.0),
                    orientation: Quat::from_yaw(a),
                    tracking_valid: true,
                    mean_error: Some(0.0004),
                }
            })
            .collect(),
    }
}

fn tick(c: &mut Criterion) {
    ticks(c, "", RecorderOptions::default());
    // The same without compression and with lz4, to tell encoding from compression.
    let plain = RecorderOptions {
        compression: None,
        ..RecorderOptions::default()
    };
    ticks(c, ", uncompressed", plain);
    let lz4 = RecorderOptions {
        compression: Some(mcap::Compression::Lz4),
        ..RecorderOptions::default()
    };
    ticks(c, ", lz4", lz4);
}

fn ticks(c: &mut Criterion, variant: &str, options: RecorderOptions) {
    let meta = RecordingMeta::new("bench", 1_765_000_000_000_000_000);
    let mut rec =
        FlightRecorder::new(Cursor::new(Vec::with_capacity(64 << 20)), &meta, options).unwrap();
    let frames: Vec<MocapFrame> = (0..100).map(frame).collect();
    let mut n: u64 = 0;
    let name = format!("record one 100 Hz tick, 16 drones (16 setpoints + 16-body frame){variant}");
    c.bench_function(&name, |b| {
        b.iter(|| {
            // Times move on every tick so the chunk time bound is exercised as in flight.
            let mut f = frames[(n % 100) as usize].clone();
            f.received_unix_ns = 1_765_000_000_000_000_000 + n * TICK_NS;
            let t = f.received_unix_ns;
            rec.mocap(black_box(&f)).unwrap();
            for d in 0..DRONES {
                let p = f.bodies[d as usize].position;
                rec.setpoint(t, d + 1, [p.x, p.y, p.z], [0.3, -0.1, 0.0], 0.5)
                    .unwrap();
            }
            n += 1;
        })
    });
    black_box(rec.stats());
}

criterion_group!(benches, tick);
criterion_main!(benches);
