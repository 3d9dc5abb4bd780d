//! Encoding one 100 Hz tick for 50 drones: a full-state setpoint each, plus the packed-pose
//! broadcasts (2 poses per packet) that forward all 50 mocap poses. Target: < 50 µs.
//!
//! Measured twice: by the wall clock, and by this thread's CPU time
//! (the `cpu-time` crate: Linux `CLOCK_THREAD_CPUTIME_ID`), which a machine shared with busy neighbours inflates far less.

use std::hint::black_box;

use cpu_time::ThreadTime;
use crazyradio::Packet;
use crazyradio::crtp::localization::pack_poses;
use crazyradio::crtp::{FullState, PackedPose, Quaternion, Setpoint};
use criterion::{Criterion, criterion_group, criterion_main};

const DRONES: usize = 50;

fn tick_inputs() -> (Vec<Setpoint>, Vec<PackedPose>) {
    let mut setpoints = Vec::with_capacity(DRONES);
    let mut poses = Vec::with_capacity(DRONES);
    for i in 0..DRONES {
        let a = i as f64 * 0.37;
        let position = [2.0 * a.cos(), 2.0 * a.sin(), 1.0 + 0.01 * i as f64];
        let orientation = Quaternion::from_yaw(a);
        setpoints.push(Setpoint::FullState(FullState {
            position,
            velocity: [-0.5 * a.sin(), 0.5 * a.cos(), 0.0],
            acceleration: [0.1, -0.2, 0.05],
            orientation,
            body_rates: [0.0, 0.0, 0.25],
        }));
        poses.push(PackedPose {
            id: i as u8,
            position,
            orientation,
        });
    }
    (setpoints, poses)
}

fn encode_tick(setpoints: &[Setpoint], poses: &[PackedPose], out: &mut Vec<Packet>) {
    out.clear();
    for s in setpoints {
        out.push(s.encode().expect("bench inputs are in range"));
    }
    for p in pack_poses(poses) {
        out.push(p.expect("bench inputs are in range"));
    }
}

fn bench(c: &mut Criterion) {
    let (setpoints, poses) = tick_inputs();
    let mut out = Vec::with_capacity(DRONES + DRONES / 2);
    encode_tick(&setpoints, &poses, &mut out);
    assert_eq!(out.len(), DRONES + DRONES / 2);
    c.bench_function("encode_100hz_tick_50_drones", |b| {
        b.iter(|| {
            encode_tick(black_box(&setpoints), black_box(&poses), &mut out);
            black_box(&out);
        })
    });
    c.bench_function("encode_100hz_tick_50_drones_thread_cpu", |b| {
        b.iter_custom(|iters| {
            let start = ThreadTime::now();
            for _ in 0..iters {
                encode_tick(black_box(&setpoints), black_box(&poses), &mut out);
                black_box(&out);
            }
            start.elapsed()
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
