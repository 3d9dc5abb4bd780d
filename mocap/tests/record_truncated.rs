//! A recording cut short (the recorder crashed mid-session) still replays every frame of
//! its complete chunks, in order and unchanged; the damage is reported, not hidden.

use std::io::Cursor;
use std::sync::Arc;

use mocap::frame::{MocapFrame, Quat, RigidBodyPose, Vec3};
use mocap::record::{self, MocapRecorder, RecordError, RecordingInfo};
use mocap::replay::{ReplaySource, ReplaySpeed};
use mocap::source::{PoseSource, VirtualClock};

fn session(frames: i32) -> Vec<MocapFrame> {
    let names: Vec<Arc<str>> = (1..=4).map(|i| Arc::from(format!("cf{i}"))).collect();
    (1..=frames)
        .map(|n| MocapFrame {
            frame_number: n,
            source_timestamp: Some(f64::from(n) / 120.0),
            received_unix_ns: 1_750_000_000_000_000_000 + n as u64 * 8_333_333,
            server_latency: Some(0.0031),
            bodies: names
                .iter()
                .enumerate()
                .map(|(i, name)| RigidBodyPose {
                    id: i as i32 + 1,
                    name: Some(name.clone()),
                    position: Vec3::new(
                        f64::from(n) * 0.001,
                        i as f64,
                        0.5 + f64::from(n % 7) * 0.01,
                    ),
                    orientation: Quat::from_yaw(f64::from(n) * 0.01),
                    // Body 4 flickers in and out of tracking.
                    tracking_valid: i != 3 || n % 5 != 0,
                    mean_error: Some(0.0004),
                })
                .collect(),
        })
        .collect()
}

fn recording(frames: &[MocapFrame]) -> Vec<u8> {
    let info = RecordingInfo::default().with("source", "test");
    let mut rec = MocapRecorder::new(Cursor::new(Vec::new()), &info).unwrap();
    for f in frames {
        rec.write_frame(f).unwrap();
    }
    rec.finish().unwrap().into_inner()
}

#[test]
fn complete_recording_reads_back_exactly() {
    let frames = session(500);
    assert_eq!(record::read_frames(&recording(&frames)).unwrap(), frames);
}

#[tokio::test]
async fn cut_short_recording_keeps_its_complete_chunks() {
    let frames = session(3000);
    let bytes = recording(&frames);
    let cut = &bytes[..bytes.len() * 6 / 10];
    assert!(
        record::read_frames(cut).is_err(),
        "strict reading reports the damage"
    );
    let (kept, damage) = record::read_frames_partial(cut);
    assert!(damage.is_some());
    assert!(
        kept.len() > 1000 && kept.len() < 3000,
        "kept {}",
        kept.len()
    );
    assert_eq!(kept[..], frames[..kept.len()], "an unchanged prefix");

    // And the replay source takes the damaged file, replaying what survived.
    let path = std::env::temp_dir().join(format!("mocap-cut-{}.mcap", std::process::id()));
    std::fs::write(&path, cut).unwrap();
    let mut replay =
        ReplaySource::open(&path, ReplaySpeed::AsFastAsPossible, VirtualClock::new(0)).unwrap();
    let mut n = 0;
    while let Some(f) = replay.next_frame().await.unwrap() {
        assert_eq!(f.bodies, frames[n].bodies);
        n += 1;
    }
    assert_eq!(n, kept.len());
    std::fs::remove_file(&path).unwrap();
}

#[test]
fn a_file_without_frames_is_an_error_naming_the_topic() {
    let err = record::read_frames(&recording(&[])).unwrap_err();
    assert!(matches!(err, RecordError::NoFrames));
    assert!(err.to_string().contains("/mocap/frames"));
}
