//! Replay of the committed recording `fixtures/mocap/natnet-serve-3-bodies.mcap` (made with
//! `mocap listen --record` from our NatNet server, see its README): original timing and
//! faster on a virtual clock, as fast as possible, and streamed back through the NatNet
//! server to the client with its lost frames and invalid bodies intact.

use std::path::PathBuf;
use std::time::Duration;

use mocap::client::{ClientConfig, NatNetClient, Transport};
use mocap::frame::MocapFrame;
use mocap::natnet::Version;
use mocap::record;
use mocap::replay::{ReplaySource, ReplaySpeed};
use mocap::server::{NatNetServer, ServerConfig, ServerTransport};
use mocap::source::{Clock, PoseSource, SystemClock, VirtualClock};

fn fixture() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../fixtures/mocap/natnet-serve-3-bodies.mcap")
}

fn recorded() -> Vec<MocapFrame> {
    record::read_frames(&std::fs::read(fixture()).unwrap()).unwrap()
}

const EPOCH_NS: u64 = 1_800_000_000_000_000_000;

/// Replays the whole fixture on a virtual clock; returns each frame with its emission time.
async fn replay_on_virtual_clock(speed: ReplaySpeed) -> Vec<(Duration, MocapFrame)> {
    let clock = VirtualClock::new(EPOCH_NS);
    let mut source = ReplaySource::open(&fixture(), speed, clock.clone()).unwrap();
    let mut out = Vec::new();
    while let Some(frame) = source.next_frame().await.unwrap() {
        assert_eq!(frame.received_unix_ns, clock.unix_time_ns());
        out.push((clock.now(), frame));
    }
    out
}

fn same_content(replayed: &MocapFrame, original: &MocapFrame) {
    assert_eq!(replayed.frame_number, original.frame_number);
    assert_eq!(replayed.source_timestamp, original.source_timestamp);
    assert_eq!(replayed.bodies, original.bodies);
}

#[test]
fn fixture_has_lost_frames_and_invalid_bodies() {
    let frames = recorded();
    assert_eq!(frames.len(), 150);
    let lost: i32 = frames
        .windows(2)
        .map(|w| w[1].frame_number - w[0].frame_number - 1)
        .sum();
    assert_eq!(lost, 6, "the server withheld every 25th frame");
    let invalid = frames
        .iter()
        .flat_map(|f| &f.bodies)
        .filter(|b| !b.tracking_valid)
        .count();
    assert!(invalid > 20, "cf3 is occluded part of the time: {invalid}");
    assert!(frames.iter().all(|f| f.bodies.len() == 3));
}

#[tokio::test]
async fn replays_with_the_original_inter_frame_timing() {
    let original = recorded();
    let replayed = replay_on_virtual_clock(ReplaySpeed::Original).await;
    assert_eq!(replayed.len(), original.len());
    let t0 = original[0].source_timestamp.unwrap();
    for ((at, frame), orig) in replayed.iter().zip(&original) {
        same_content(frame, orig);
        // Emitted exactly when the server stamped it, relative to the first frame.
        let want = orig.source_timestamp.unwrap() - t0;
        assert!(
            (at.as_secs_f64() - want).abs() < 1e-6,
            "frame {}: at {at:?}, want {want}",
            orig.frame_number
        );
    }
    // 100 Hz: 10 ms apart, 20 ms across each lost frame.
    for pair in replayed.windows(2) {
        let dt = (pair[1].0 - pair[0].0).as_secs_f64();
        let missing = pair[1].1.frame_number - pair[0].1.frame_number - 1;
        assert!((dt - 0.01 * f64::from(missing + 1)).abs() < 1e-6, "dt {dt}");
    }
}

#[tokio::test]
async fn replays_faster_by_a_factor() {
    let normal = replay_on_virtual_clock(ReplaySpeed::Original).await;
    let fast = replay_on_virtual_clock(ReplaySpeed::Factor(4.0)).await;
    assert_eq!(normal.len(), fast.len());
    for ((a, fa), (b, fb)) in normal.iter().zip(&fast) {
        same_content(fb, fa);
        assert!((a.as_secs_f64() / 4.0 - b.as_secs_f64()).abs() < 1e-6);
    }
}

#[tokio::test]
async fn replays_as_fast_as_possible() {
    let clock = VirtualClock::new(EPOCH_NS);
    let mut source =
        ReplaySource::open(&fixture(), ReplaySpeed::AsFastAsPossible, clock.clone()).unwrap();
    let original = recorded();
    let mut n = 0;
    while let Some(frame) = source.next_frame().await.unwrap() {
        same_content(&frame, &original[n]);
        n += 1;
    }
    assert_eq!(n, original.len());
    assert!(clock.sleeps().is_empty(), "never waited");
    assert_eq!(clock.now(), Duration::ZERO);
    assert!(source.next_frame().await.unwrap().is_none(), "stays ended");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn streams_back_through_the_server_with_losses_and_occlusions() {
    let original = recorded();
    let port = |_| {
        std::net::UdpSocket::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port()
    };
    let (command_port, data_port) = (port(0), port(1));
    // The server holds the replay until a client connects, so nothing is streamed to no one.
    let source =
        ReplaySource::open(&fixture(), ReplaySpeed::Factor(3.0), SystemClock::shared()).unwrap();
    let server = NatNetServer::start(
        ServerConfig {
            bind: std::net::Ipv4Addr::LOCALHOST,
            command_port,
            data_port,
            transport: ServerTransport::Unicast,
            version: Version::V4_2,
            wait_for_client: true,
            ..ServerConfig::default()
        },
        Box::new(source),
    )
    .await
    .unwrap();
    tokio::time::sleep(Duration::from_millis(200)).await;
    assert_eq!(
        server.stats().frames_sent,
        0,
        "held until a client connects"
    );
    let config = ClientConfig {
        command_port,
        data_port: Some(data_port),
        local_address: std::net::Ipv4Addr::LOCALHOST,
        transport: Transport::Unicast,
        connect_retry: Duration::from_millis(20),
        ..ClientConfig::new(std::net::Ipv4Addr::LOCALHOST)
    };
    let mut client = NatNetClient::start(config, SystemClock::shared())
        .await
        .unwrap();
    client.wait_connected(Duration::from_secs(5)).await.unwrap();
    let last = original.last().unwrap().frame_number;
    let mut received = Vec::new();
    loop {
        let frame = tokio::time::timeout(Duration::from_secs(5), client.next_frame())
            .await
            .expect("frames keep coming")
            .unwrap()
            .unwrap();
        let done = frame.frame_number == last;
        received.push(frame);
        if done {
            break;
        }
    }
    assert_eq!(
        received[0].frame_number, original[0].frame_number,
        "from the very first frame"
    );
    for frame in &received {
        let orig = original
            .iter()
            .find(|o| o.frame_number == frame.frame_number)
            .expect("a recorded frame");
        assert_eq!(frame.source_timestamp, orig.source_timestamp);
        assert_eq!(frame.bodies.len(), orig.bodies.len());
        for (b, o) in frame.bodies.iter().zip(&orig.bodies) {
            assert_eq!((b.id, b.tracking_valid), (o.id, o.tracking_valid));
            for (x, y) in [
                (b.position.x, o.position.x),
                (b.position.y, o.position.y),
                (b.position.z, o.position.z),
            ] {
                assert!((x - y).abs() < 1e-5);
            }
        }
    }
    // The recording's lost frames are lost again, and counted; nothing else is.
    let first = received[0].frame_number;
    let recorded_gaps = original
        .windows(2)
        .filter(|w| w[0].frame_number >= first)
        .map(|w| (w[1].frame_number - w[0].frame_number - 1) as u64)
        .sum::<u64>();
    let stats = client.status().stats;
    assert_eq!(stats.missed_frames, recorded_gaps, "{stats:?}");
    assert_eq!(
        received.len(),
        original.iter().filter(|o| o.frame_number >= first).count()
    );
    drop(server);
}
