//! The NatNet client against our NatNet server over real loopback UDP, multicast and unicast:
//! poses, ids and names, rates, gap counting, bitstream negotiation, reconnection after the
//! server restarts, and a 1000 frames/s × 50 bodies stream without drops.

use std::net::Ipv4Addr;
use std::sync::Arc;
use std::time::Duration;

use mocap::axes::UpAxis;
use mocap::client::{ClientConfig, ClientError, NatNetClient, Transport};
use mocap::frame::MocapFrame;
use mocap::natnet::{MULTICAST_GROUP, Version};
use mocap::server::{NatNetServer, ServerConfig, ServerTransport};
use mocap::source::{
    BodyInfo, BoxFuture, Clock, PoseSource, SimulatedSource, SourceError, SystemClock,
};

const LOOPBACK: Ipv4Addr = Ipv4Addr::LOCALHOST;

/// A free UDP port on loopback (bound, read, released).
fn free_port() -> u16 {
    let s = std::net::UdpSocket::bind((LOOPBACK, 0)).unwrap();
    s.local_addr().unwrap().port()
}

/// A simulated source that ends after `left` frames.
struct Limited {
    inner: SimulatedSource,
    left: usize,
}

impl PoseSource for Limited {
    fn next_frame(&mut self) -> BoxFuture<'_, Result<Option<MocapFrame>, SourceError>> {
        Box::pin(async move {
            if self.left == 0 {
                return Ok(None);
            }
            // Count only after the frame is out: the server polls this in a `select!`, and a
            // future dropped mid-sleep must not use up a frame (cancel safety).
            let frame = self.inner.next_frame().await;
            self.left -= 1;
            frame
        })
    }
    fn clock(&self) -> Arc<dyn Clock> {
        self.inner.clock()
    }
    fn bodies(&self) -> Vec<BodyInfo> {
        self.inner.bodies()
    }
    fn describe(&self) -> String {
        self.inner.describe()
    }
}

fn server_config(
    transport: ServerTransport,
    command_port: u16,
    data_port: u16,
    version: Version,
) -> ServerConfig {
    ServerConfig {
        bind: LOOPBACK,
        command_port,
        data_port,
        transport,
        version,
        ..ServerConfig::default()
    }
}

fn multicast_server() -> ServerTransport {
    ServerTransport::Multicast {
        group: MULTICAST_GROUP,
        interface: LOOPBACK,
    }
}

fn client_config(command_port: u16, data_port: u16, transport: Transport) -> ClientConfig {
    ClientConfig {
        command_port,
        data_port: Some(data_port),
        local_address: LOOPBACK,
        transport,
        connect_retry: Duration::from_millis(50),
        echo_interval: Duration::from_millis(50),
        keepalive_interval: Duration::from_millis(100),
        frame_timeout: Duration::from_millis(300),
        ..ClientConfig::new(LOOPBACK)
    }
}

fn multicast_client() -> Transport {
    Transport::Multicast {
        group: MULTICAST_GROUP,
        interface: Some(LOOPBACK),
    }
}

/// Starts a client, or returns `None` (after saying so loudly) if this machine cannot join
/// a multicast group on loopback — the one environment failure the multicast tests tolerate.
async fn start_client(config: ClientConfig) -> Option<NatNetClient> {
    match NatNetClient::start(config, SystemClock::shared()).await {
        Ok(c) => Some(c),
        Err(ClientError::Socket { what, source })
            if what.starts_with("joining multicast")
                && matches!(source.raw_os_error(), Some(19 | 99)) =>
        {
            eprintln!(
                "\n!!!!! SKIPPED: cannot join multicast on loopback here ({what}: {source}) !!!!!\n"
            );
            None
        }
        Err(e) => panic!("{e}"),
    }
}

async fn next(client: &mut NatNetClient) -> MocapFrame {
    match tokio::time::timeout(Duration::from_secs(5), client.next_frame()).await {
        Ok(frame) => frame.unwrap().expect("stream open"),
        Err(_) => panic!("no frame within 5 s; client status: {:?}", client.status()),
    }
}

/// The hover-circle pose of body `id` (1-based) of `count` at time `t`, Z-up.
fn expected_position(id: i32, count: usize, t: f64) -> (f64, f64, f64) {
    let angle = std::f64::consts::TAU * ((id - 1) as f64 / count as f64 + t / 20.0);
    (angle.cos(), angle.sin(), 1.0)
}

fn check_poses(frame: &MocapFrame, count: usize) {
    assert_eq!(frame.bodies.len(), count);
    let t = frame
        .source_timestamp
        .expect("3.0+ frames carry a timestamp");
    for (i, body) in frame.bodies.iter().enumerate() {
        assert_eq!(body.id, i as i32 + 1);
        assert!(body.tracking_valid);
        let (x, y, z) = expected_position(body.id, count, t);
        let p = body.position;
        // f32 on the wire; the Y-up round trip must land the height on z.
        assert!(
            (p.x - x).abs() < 1e-5 && (p.y - y).abs() < 1e-5 && (p.z - z).abs() < 1e-5,
            "{p:?} vs {x},{y},{z}"
        );
        let q = body.orientation;
        let norm = (q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w).sqrt();
        assert!(
            (norm - 1.0).abs() < 1e-5 && q.x.abs() < 1e-6 && q.y.abs() < 1e-6,
            "level yaw-only: {q:?}"
        );
    }
}

async fn poses_ids_and_rate(server_transport: ServerTransport, client_transport: Transport) {
    let (command_port, data_port) = (free_port(), free_port());
    let source = SimulatedSource::hover_circle(3, 200.0, SystemClock::shared());
    let _server = NatNetServer::start(
        server_config(server_transport, command_port, data_port, Version::V3_0),
        Box::new(source),
    )
    .await
    .unwrap();
    let Some(mut client) =
        start_client(client_config(command_port, data_port, client_transport)).await
    else {
        return;
    };
    let info = client.wait_connected(Duration::from_secs(5)).await.unwrap();
    assert_eq!(info.application, "formation-gs natnet-serve");
    assert_eq!(info.natnet_version, Version::V3_0);
    assert_eq!(info.data_port, Some(data_port));

    let mut frames = Vec::new();
    while frames.len() < 60 {
        frames.push(next(&mut client).await);
    }
    for f in &frames {
        check_poses(f, 3);
    }
    // Names come with MODELDEF, asked for right after SERVERINFO: by the end they are there.
    let names: Vec<_> = frames
        .last()
        .unwrap()
        .bodies
        .iter()
        .map(|b| b.name.as_deref().map(str::to_owned))
        .collect();
    assert_eq!(
        names,
        vec![
            Some("cf1".to_owned()),
            Some("cf2".to_owned()),
            Some("cf3".to_owned())
        ]
    );
    // 200 Hz: consecutive numbers, 5 ms apart in source time.
    for pair in frames.windows(2) {
        assert_eq!(pair[1].frame_number, pair[0].frame_number + 1);
        let dt = pair[1].source_timestamp.unwrap() - pair[0].source_timestamp.unwrap();
        assert!((dt - 0.005).abs() < 1e-9, "dt {dt}");
    }
    let status = client.status();
    assert_eq!(status.stats.missed_frames, 0);
    assert_eq!(status.stats.decode_errors, 0);
    assert!(status.round_trip.is_some(), "echo answered");
    assert!(status.clock_offset.is_some());
    let latency = status
        .latency
        .expect("latency estimated from ticks and echo");
    assert!(
        (-0.05..1.0).contains(&latency),
        "loopback latency {latency}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn multicast_poses_ids_and_rate() {
    poses_ids_and_rate(multicast_server(), multicast_client()).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unicast_poses_ids_and_rate() {
    poses_ids_and_rate(ServerTransport::Unicast, Transport::Unicast).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unicast_negotiates_bitstream_and_counts_gaps() {
    let (command_port, data_port) = (free_port(), free_port());
    let source = SimulatedSource::hover_circle(2, 200.0, SystemClock::shared());
    let config = ServerConfig {
        drop_every: Some(10),
        ..server_config(
            ServerTransport::Unicast,
            command_port,
            data_port,
            Version::V4_2,
        )
    };
    let _server = NatNetServer::start(config, Box::new(source)).await.unwrap();
    let mut config = client_config(command_port, data_port, Transport::Unicast);
    config.bitstream = Some(Version::V3_0);
    let mut client = NatNetClient::start(config, SystemClock::shared())
        .await
        .unwrap();
    let info = client.wait_connected(Duration::from_secs(5)).await.unwrap();
    assert_eq!(info.natnet_version, Version::V4_2);

    let mut frames = Vec::new();
    while frames.len() < 80 {
        frames.push(next(&mut client).await);
    }
    assert_eq!(
        client.status().version,
        Some(Version::V3_0),
        "switched to the requested bitstream"
    );
    for f in &frames {
        check_poses(f, 2);
        assert_ne!(
            f.frame_number % 10,
            0,
            "the server withholds every 10th frame"
        );
    }
    let (first, last) = (frames[0].frame_number, frames.last().unwrap().frame_number);
    let withheld = (first + 1..last).filter(|n| n % 10 == 0).count() as u64;
    let stats = client.status().stats;
    // Every frame number not delivered between the first and the last is a counted loss.
    assert!(withheld >= 7);
    assert_eq!(stats.missed_frames, stats.gaps);
    assert!(stats.missed_frames >= withheld, "{stats:?}");
    assert_eq!(stats.duplicates, 0);
    assert_eq!(
        stats.decode_errors,
        0,
        "{:?}",
        client.status().last_decode_error
    );
}

async fn reconnects_after_restart(server_transport: ServerTransport, client_transport: Transport) {
    let (command_port, data_port) = (free_port(), free_port());
    let start_server = || async {
        let source = SimulatedSource::hover_circle(3, 200.0, SystemClock::shared());
        NatNetServer::start(
            server_config(server_transport, command_port, data_port, Version::V4_1),
            Box::new(source),
        )
        .await
        .unwrap()
    };
    let server = start_server().await;
    let Some(mut client) =
        start_client(client_config(command_port, data_port, client_transport)).await
    else {
        return;
    };
    client.wait_connected(Duration::from_secs(5)).await.unwrap();
    let mut before = 0;
    while before < 40 {
        check_poses(&next(&mut client).await, 3);
        before += 1;
    }
    drop(server);
    // Longer than the client's frame timeout: it must notice and start saying CONNECT again.
    tokio::time::sleep(Duration::from_millis(600)).await;
    while client.frames_buffered() > 0 {
        next(&mut client).await;
    }
    let _server = start_server().await;
    let after = next(&mut client).await;
    check_poses(&after, 3);
    assert!(
        after.frame_number < 200,
        "frames of the new server (numbered afresh): {}",
        after.frame_number
    );
    for _ in 0..20 {
        check_poses(&next(&mut client).await, 3);
    }
    let stats = client.status().stats;
    assert!(stats.stream_losses >= 1, "{stats:?}");
    assert!(stats.connects >= 2, "{stats:?}");
    assert!(client.status().connected);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn multicast_reconnects_after_server_restart() {
    reconnects_after_restart(multicast_server(), multicast_client()).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unicast_reconnects_after_server_restart() {
    reconnects_after_restart(ServerTransport::Unicast, Transport::Unicast).await;
}

/// The speed goal as a bounded count: 2000 frames at 1000 frames/s with 50 bodies each, and
/// not one lost between the first frame the client took and the last.
async fn sustains_1000_hz_of_50_bodies(
    server_transport: ServerTransport,
    client_transport: Transport,
) {
    const FRAMES: usize = 2000;
    let (command_port, data_port) = (free_port(), free_port());
    let source = Limited {
        inner: SimulatedSource::hover_circle(50, 1000.0, SystemClock::shared()),
        left: FRAMES,
    };
    let mut config = client_config(command_port, data_port, client_transport);
    config.up_axis = UpAxis::Y;
    config.frame_timeout = Duration::from_secs(5);
    let Some(mut client) = start_client(config).await else {
        return;
    };
    let server = NatNetServer::start(
        server_config(server_transport, command_port, data_port, Version::V4_1),
        Box::new(source),
    )
    .await
    .unwrap();
    client.wait_connected(Duration::from_secs(5)).await.unwrap();
    let first = next(&mut client).await;
    assert_eq!(first.bodies.len(), 50);
    let mut received = 1u64;
    let mut last = first.frame_number;
    while last < FRAMES as i32 {
        let f = next(&mut client).await;
        assert_eq!(f.bodies.len(), 50);
        last = f.frame_number;
        received += 1;
    }
    let stats = client.status().stats;
    assert_eq!(
        received,
        (last - first.frame_number + 1) as u64,
        "{stats:?}"
    );
    assert_eq!(stats.missed_frames, 0, "{stats:?}");
    assert_eq!(stats.dropped_by_reader, 0);
    assert_eq!(
        stats.duplicates + stats.late + stats.decode_errors,
        0,
        "{stats:?}"
    );
    let server_stats = server.wait().await.unwrap();
    assert_eq!(server_stats.frames_sent, FRAMES as u64);
    eprintln!(
        "1000 Hz × 50 bodies: client took frames {}..={} ({received} frames), 0 lost",
        first.frame_number, last
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn multicast_sustains_1000_hz_of_50_bodies() {
    sustains_1000_hz_of_50_bodies(multicast_server(), multicast_client()).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unicast_sustains_1000_hz_of_50_bodies() {
    sustains_1000_hz_of_50_bodies(ServerTransport::Unicast, Transport::Unicast).await;
}
