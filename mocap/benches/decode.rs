//! Decoding speed of FRAMEOFDATA: a frame with 50 rigid bodies (goal: < 5 µs), decoded and
//! every body's pose read, as the client does per packet; plus encoding the same frame.
//!
//! Each benchmark runs twice: with criterion's wall clock, and with this thread's CPU time
//! (the `cpu-time` crate: Linux `CLOCK_THREAD_CPUTIME_ID`). On a machine shared with busy neighbours the wall clock
//! also counts the time the thread waited for a core; CPU time is the cost of the code.

use std::hint::black_box;

use cpu_time::ThreadTime;
use criterion::measurement::{Measurement, ValueFormatter};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use mocap::natnet::{self, Message, Version, owned};

fn frame_with_bodies(n: i32) -> owned::FrameOfData {
    owned::FrameOfData {
        frame_number: 123_456,
        rigid_bodies: (1..=n)
            .map(|id| owned::RigidBody {
                id,
                position: [0.1 * id as f32, 1.0, -0.5],
                orientation: [0.0, 0.0, 0.0, 1.0],
                markers: Vec::new(),
                mean_error: 0.0005,
                params: Some(1),
            })
            .collect(),
        // Four labeled markers per body, as Motive streams them.
        labeled_markers: vec![natnet::LabeledMarker::default(); 4 * n as usize],
        timestamp: Some(1234.5),
        ..Default::default()
    }
}

fn bench<M: Measurement + 'static>(c: &mut Criterion<M>, clock: &str) {
    let frame = frame_with_bodies(50);
    for v in [Version::V3_0, Version::V4_1] {
        let mut packet = Vec::new();
        frame.encode(v, &mut packet).unwrap();
        let name = format!(
            "{clock}/decode_frame_50_bodies_natnet_{}.{}",
            v.major, v.minor
        );
        c.bench_function(&name, |b| {
            b.iter(|| {
                let Ok(Message::FrameOfData(f)) = natnet::decode(black_box(&packet), v) else {
                    panic!("decode failed")
                };
                let mut sum = 0f32;
                for rb in f.rigid_bodies.iter() {
                    if rb.tracking_valid() {
                        sum += rb.position[0] + rb.orientation[3];
                    }
                }
                black_box(sum)
            })
        });
    }
    let mut packet = Vec::new();
    c.bench_function(&format!("{clock}/encode_frame_50_bodies_natnet_4.1"), |b| {
        b.iter(|| {
            packet.clear();
            frame.encode(Version::V4_1, &mut packet).unwrap();
            black_box(packet.len())
        })
    });
}

fn wall(c: &mut Criterion) {
    bench(c, "wall");
}

fn cpu(c: &mut Criterion<ThreadCpuTime>) {
    bench(c, "cpu");
}

/// This thread's CPU time in nanoseconds.
#[derive(Clone, Copy)]
struct ThreadCpuTime;

impl Measurement for ThreadCpuTime {
    type Intermediate = ThreadTime;
    type Value = u64;
    fn start(&self) -> ThreadTime {
        ThreadTime::now()
    }
    fn end(&self, start: ThreadTime) -> u64 {
        start.elapsed().as_nanos() as u64
    }
    fn add(&self, a: &u64, b: &u64) -> u64 {
        a + b
    }
    fn zero(&self) -> u64 {
        0
    }
    fn to_f64(&self, v: &u64) -> f64 {
        *v as f64
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        &NanosFormatter
    }
}

struct NanosFormatter;

impl ValueFormatter for NanosFormatter {
    fn scale_values(&self, typical: f64, values: &mut [f64]) -> &'static str {
        let (div, unit) = if typical < 1e3 {
            (1.0, "ns")
        } else if typical < 1e6 {
            (1e3, "µs")
        } else {
            (1e6, "ms")
        };
        values.iter_mut().for_each(|v| *v /= div);
        unit
    }
    fn scale_throughputs(&self, _: f64, t: &Throughput, values: &mut [f64]) -> &'static str {
        let n = match *t {
            Throughput::Bytes(n) | Throughput::BytesDecimal(n) | Throughput::Elements(n) => n,
            Throughput::Bits(n) => n,
            Throughput::ElementsAndBytes { elements, .. } => elements,
        } as f64;
        values.iter_mut().for_each(|v| *v = n * 1e9 / *v);
        "/s"
    }
    fn scale_for_machines(&self, _: &mut [f64]) -> &'static str {
        "ns"
    }
}

criterion_group!(wall_clock, wall);
criterion_group! {
    name = cpu_time;
    config = Criterion::default().with_measurement(ThreadCpuTime);
    targets = cpu
}
criterion_main!(wall_clock, cpu_time);
