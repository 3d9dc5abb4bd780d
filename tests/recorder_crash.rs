//! A recording cut short — the daemon killed mid-flight, no summary, no footer — still yields
//! every message of its complete chunks, counted exactly.

use std::io::Cursor;
use std::path::PathBuf;

use formation_gs::recorder::{
    EventLevel, FlightRecorder, RecorderOptions, RecordingMeta, read_recording,
    read_recording_file, read_recording_partial,
};
use mocap::frame::{MocapFrame, Quat, RigidBodyPose, Vec3};

const T0: u64 = 1_765_600_000_000_000_000;
const TICK_NS: u64 = 10_000_000; // 100 Hz
const DRONES: u32 = 4;
/// Messages per tick: the frame, a pose per body, one /tf, a setpoint per drone.
const PER_TICK: u64 = 1 + DRONES as u64 + 1 + DRONES as u64;

fn frame(tick: u64) -> MocapFrame {
    MocapFrame {
        frame_number: tick as i32,
        source_timestamp: Some(tick as f64 * 0.01),
        received_unix_ns: T0 + tick * TICK_NS,
        server_latency: None,
        bodies: (0..DRONES)
            .map(|i| RigidBodyPose {
                id: i as i32 + 1,
                name: Some(format!("cf{}", i + 1).into()),
                position: Vec3::new(f64::from(i), tick as f64 * 0.001, 1.0),
                orientation: Quat::from_yaw(tick as f64 * 0.01),
                tracking_valid: true,
                mean_error: None,
            })
            .collect(),
    }
}

fn write_tick<W: std::io::Write + std::io::Seek>(rec: &mut FlightRecorder<W>, tick: u64) {
    let f = frame(tick);
    rec.mocap(&f).unwrap();
    for d in 0..DRONES {
        let p = f.bodies[d as usize].position;
        rec.setpoint(
            f.received_unix_ns,
            d + 1,
            [p.x, p.y, p.z],
            [0.1, 0.0, 0.0],
            0.0,
        )
        .unwrap();
    }
}

/// Chunks bounded by time only (1 s), so where they close is known from the tick count.
fn time_bounded() -> RecorderOptions {
    RecorderOptions {
        chunk_max_duration_ns: 1_000_000_000,
        chunk_max_bytes: u64::MAX,
        ..RecorderOptions::default()
    }
}

struct TempFile(PathBuf);

impl TempFile {
    fn new(name: &str) -> Self {
        Self(std::env::temp_dir().join(format!(
            "formation-gs-recorder-{}-{name}.mcap",
            std::process::id()
        )))
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// Ticks whose messages are in closed chunks after `k` ticks: a chunk closes before the
/// message 1 s after its first, i.e. before ticks 100, 200, …
fn flushed_ticks(k: u64) -> u64 {
    if k == 0 { 0 } else { (k - 1) / 100 * 100 }
}

#[test]
fn killed_recorder_keeps_every_closed_chunk() {
    let file = TempFile::new("killed");
    let meta = RecordingMeta::new("crash", T0);
    let mut rec = FlightRecorder::create(&file.0, &meta, time_bounded()).unwrap();
    // 3.5 s of flight; read the file as it is on disk at several points while recording.
    for tick in 0..350 {
        write_tick(&mut rec, tick);
        if matches!(tick, 0 | 99 | 100 | 101 | 217 | 299 | 300 | 349) {
            let k = tick + 1;
            let (got, damage) = read_recording_file(&file.0).unwrap();
            assert_eq!(rec.stats().messages_flushed, flushed_ticks(k) * PER_TICK);
            assert_eq!(
                got.messages as u64,
                flushed_ticks(k) * PER_TICK,
                "after {k} ticks"
            );
            assert_eq!(got.frames.len() as u64, flushed_ticks(k));
            assert!(damage.is_some(), "a file without footer reads as damaged");
            assert_eq!(got.scenario(), Some("crash"));
        }
    }
    // The crash: no finish, no drop (which would write the footer), buffers lost.
    assert_eq!(rec.stats().chunks_flushed, 3);
    std::mem::forget(rec);

    let (got, damage) = read_recording_file(&file.0).unwrap();
    assert!(damage.is_some());
    assert_eq!(got.messages as u64, 300 * PER_TICK);
    assert_eq!(got.setpoints.len() as u64, 300 * u64::from(DRONES));
    let expected: Vec<MocapFrame> = (0..300).map(frame).collect();
    assert_eq!(got.frames, expected);
    // mocap's own reader (the replay's) agrees on the cut file.
    let bytes = std::fs::read(&file.0).unwrap();
    let (frames, damage) = mocap::record::read_frames_partial(&bytes);
    assert_eq!(frames, expected);
    assert!(damage.is_some());
}

#[test]
fn events_and_plans_are_durable_at_once() {
    let file = TempFile::new("events");
    let mut rec =
        FlightRecorder::create(&file.0, &RecordingMeta::new("ev", T0), time_bounded()).unwrap();
    for tick in 0..30 {
        write_tick(&mut rec, tick);
    }
    rec.event(
        T0 + 30 * TICK_NS,
        EventLevel::Error,
        Some(3),
        "lost tracking",
    )
    .unwrap();
    let (got, _) = read_recording_file(&file.0).unwrap();
    assert_eq!(got.events.len(), 1);
    assert_eq!(got.events[0].drone, Some(3));
    // The event's flush took the ticks before it along.
    assert_eq!(got.messages as u64, 30 * PER_TICK + 1);
    std::mem::forget(rec);
}

#[test]
fn truncation_anywhere_yields_exactly_the_complete_chunks() {
    // Small chunks (about 2 kB of messages) so there are many boundaries to cut at.
    let options = RecorderOptions {
        chunk_max_bytes: 2048,
        ..time_bounded()
    };
    let mut rec = FlightRecorder::new(
        Cursor::new(Vec::new()),
        &RecordingMeta::new("cut", T0),
        options,
    )
    .unwrap();
    for tick in 0..120 {
        write_tick(&mut rec, tick);
    }
    let total = rec.stats().messages;
    let bytes = rec.finish().unwrap().into_inner();
    assert_eq!(read_recording(&bytes).unwrap().messages as u64, total);

    // Where each chunk ends and how many messages it holds, from the finished file's index.
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let chunks: Vec<(usize, usize)> = summary
        .chunk_indexes
        .iter()
        .map(|c| {
            let end = (c.chunk_start_offset + c.chunk_length) as usize;
            (end, summary.stream_chunk(&bytes, c).unwrap().count())
        })
        .collect();
    assert!(chunks.len() > 20, "{} chunks", chunks.len());
    assert_eq!(
        chunks.iter().map(|c| c.1 as u64).sum::<u64>(),
        total,
        "every message is in a chunk"
    );
    let expected = |cut: usize| -> usize {
        chunks
            .iter()
            .filter(|(end, _)| *end <= cut)
            .map(|c| c.1)
            .sum()
    };

    // Every chunk boundary and its neighbours, plus a spread of arbitrary cuts.
    let mut cuts: Vec<usize> = chunks
        .iter()
        .flat_map(|(end, _)| [end - 1, *end, end + 1])
        .collect();
    let data_end = chunks.last().map_or(0, |c| c.0);
    cuts.extend((0..97).map(|i| i * data_end / 97));
    cuts.extend([0, 4, 8, 9]);
    for cut in cuts {
        let cut = cut.min(bytes.len());
        let (got, damage) = read_recording_partial(&bytes[..cut]);
        assert_eq!(
            got.messages,
            expected(cut),
            "cut at byte {cut} of {}",
            bytes.len()
        );
        assert!(damage.is_some(), "cut at {cut}: a cut file is damaged");
    }
}

#[test]
fn a_killed_flight_replays_as_a_pose_source_at_its_own_timing() {
    use mocap::replay::{ReplaySource, ReplaySpeed};
    use mocap::source::{PoseSource, VirtualClock};
    use std::time::Duration;

    let file = TempFile::new("replay");
    let mut rec =
        FlightRecorder::create(&file.0, &RecordingMeta::new("rp", T0), time_bounded()).unwrap();
    for tick in 0..150 {
        write_tick(&mut rec, tick);
    }
    std::mem::forget(rec);

    let clock = VirtualClock::new(T0);
    let mut source = ReplaySource::open(&file.0, ReplaySpeed::Original, clock.clone()).unwrap();
    assert_eq!(source.len(), 100, "the one complete chunk");
    let runtime = tokio::runtime::Builder::new_current_thread()
        .build()
        .unwrap();
    let mut numbers = Vec::new();
    while let Some(f) = runtime.block_on(source.next_frame()).unwrap() {
        assert_eq!(
            f.bodies,
            frame(u64::try_from(f.frame_number).unwrap()).bodies
        );
        numbers.push(f.frame_number);
    }
    assert_eq!(numbers, (0..100).collect::<Vec<i32>>());
    // Original timing: the replay waited for each frame 10 ms after the one before.
    let sleeps = clock.sleeps();
    assert_eq!(sleeps.len(), 100);
    for w in sleeps.windows(2) {
        assert_eq!(w[1] - w[0], Duration::from_millis(10));
    }
}
