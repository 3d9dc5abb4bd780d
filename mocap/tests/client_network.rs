//! What a real Motive on a lab network does (issue 11 §2), against our server over loopback:
//! an announced multicast group other than the default, a server in the other mode than the
//! client's, unicast frames from the data port kept alive by KEEPALIVE only, a lost MODELDEF
//! reply, a looping take, and frames that do not decode told apart from silence.

use std::net::{Ipv4Addr, SocketAddr};
use std::sync::Arc;
use std::time::Duration;

use mocap::client::{ClientConfig, ClientError, NatNetClient, Transport};
use mocap::frame::MocapFrame;
use mocap::natnet::{self, MULTICAST_GROUP, MessageId, Version};
use mocap::server::{NatNetServer, ServerConfig, ServerTransport};
use mocap::source::{
    BodyInfo, BoxFuture, Clock, PoseSource, SimulatedSource, SourceError, SystemClock,
};

const LOOPBACK: Ipv4Addr = Ipv4Addr::LOCALHOST;
/// A lab's own group, not Motive's default 239.255.42.99.
const LAB_GROUP: Ipv4Addr = Ipv4Addr::new(239, 255, 42, 117);

fn free_port() -> u16 {
    let s = std::net::UdpSocket::bind((LOOPBACK, 0)).unwrap();
    s.local_addr().unwrap().port()
}

fn server_config(transport: ServerTransport, command_port: u16, data_port: u16) -> ServerConfig {
    ServerConfig {
        bind: LOOPBACK,
        command_port,
        data_port,
        transport,
        version: Version::V3_0,
        ..ServerConfig::default()
    }
}

fn multicast(group: Ipv4Addr) -> ServerTransport {
    ServerTransport::Multicast {
        group,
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

/// As in client_loopback: the one environment failure tolerated is a machine that cannot
/// join multicast on loopback, said loudly.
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

async fn hover_server(config: ServerConfig) -> NatNetServer {
    let source = SimulatedSource::hover_circle(2, 200.0, SystemClock::shared());
    NatNetServer::start(config, Box::new(source)).await.unwrap()
}

#[tokio::test]
async fn the_client_joins_the_group_the_server_announces() {
    let (command_port, data_port) = (free_port(), free_port());
    let _server = hover_server(server_config(multicast(LAB_GROUP), command_port, data_port)).await;
    // Configured for Motive's default group, as a lab that changed it would forget to.
    let Some(mut client) =
        start_client(client_config(command_port, data_port, multicast_client())).await
    else {
        return;
    };
    for _ in 0..20 {
        next(&mut client).await;
    }
    let status = client.status();
    assert!(
        matches!(status.transport, Some(Transport::Multicast { group, .. }) if group == LAB_GROUP),
        "{:?}",
        status.transport
    );
    let note = status.mode_note.unwrap();
    assert!(
        note.contains("239.255.42.117") && note.contains("239.255.42.99"),
        "{note}"
    );
    assert!(
        client.describe().contains("239.255.42.117"),
        "{}",
        client.describe()
    );
}

#[tokio::test]
async fn a_multicast_client_follows_a_unicast_server_with_keepalives() {
    let (command_port, data_port) = (free_port(), free_port());
    let config = ServerConfig {
        client_timeout: Duration::from_millis(300),
        ..server_config(ServerTransport::Unicast, command_port, data_port)
    };
    let server = hover_server(config).await;
    let Some(mut client) =
        start_client(client_config(command_port, data_port, multicast_client())).await
    else {
        return;
    };
    // 200 Hz for 1.5 s: five client timeouts, survived only by keepalives.
    let mut last = next(&mut client).await.frame_number;
    for _ in 0..300 {
        last = next(&mut client).await.frame_number;
    }
    let status = client.status();
    assert_eq!(status.transport, Some(Transport::Unicast));
    assert!(status.mode_note.unwrap().contains("unicast"));
    assert!(
        client.describe().contains("unicast"),
        "{}",
        client.describe()
    );
    assert_eq!(
        status.stats.connects, 1,
        "never reconnected: {:?}",
        status.stats
    );
    assert_eq!(server.stats().clients, 1);
    assert!(last > 300);
}

#[tokio::test]
async fn a_unicast_client_follows_a_multicast_server() {
    let (command_port, data_port) = (free_port(), free_port());
    let _server = hover_server(server_config(multicast(LAB_GROUP), command_port, data_port)).await;
    let Some(mut client) =
        start_client(client_config(command_port, data_port, Transport::Unicast)).await
    else {
        return;
    };
    for _ in 0..20 {
        next(&mut client).await;
    }
    let status = client.status();
    assert!(
        matches!(status.transport, Some(Transport::Multicast { group, .. }) if group == LAB_GROUP),
        "{:?}",
        status.transport
    );
    assert!(status.mode_note.unwrap().contains("not unicast"));
}

/// A raw client: CONNECT, then only ECHOREQUESTs (or KEEPALIVEs); counts the frames and
/// notes the port they come from.
async fn raw_client(
    command_port: u16,
    keepalive: bool,
    for_how_long: Duration,
) -> (usize, usize, Option<u16>) {
    let socket = tokio::net::UdpSocket::bind((LOOPBACK, 0)).await.unwrap();
    let server = SocketAddr::from((LOOPBACK, command_port));
    let mut connect = Vec::new();
    natnet::Connect {
        name: natnet::Name::from_bytes(b"raw"),
        app_version: None,
        natnet_version: Some(Version::V3_0),
        subscribed_data_only: false,
        bitstream: None,
    }
    .encode(MessageId::Connect, &mut connect)
    .unwrap();
    socket.send_to(&connect, server).await.unwrap();
    let started = tokio::time::Instant::now();
    let half = for_how_long / 2;
    let (mut early, mut late, mut from_port) = (0, 0, None);
    let mut buf = vec![0u8; natnet::MAX_PACKET_LEN];
    let mut tick = tokio::time::interval(Duration::from_millis(50));
    while started.elapsed() < for_how_long {
        tokio::select! {
            got = socket.recv_from(&mut buf) => {
                let (len, from) = got.unwrap();
                if natnet::Header::split(&buf[..len]).is_ok_and(|(h, _)| h.id == MessageId::FrameOfData as u16) {
                    from_port = Some(from.port());
                    if started.elapsed() < half { early += 1 } else { late += 1 }
                }
            }
            _ = tick.tick() => {
                let mut packet = Vec::new();
                if keepalive {
                    natnet::encode_empty(MessageId::KeepAlive, &mut packet);
                } else {
                    natnet::EchoRequest { client_time: 1 }.encode(&mut packet);
                }
                socket.send_to(&packet, server).await.unwrap();
            }
        }
    }
    (early, late, from_port)
}

#[tokio::test]
async fn unicast_frames_come_from_the_data_port_and_only_keepalive_keeps_them_coming() {
    let (command_port, data_port) = (free_port(), free_port());
    let config = ServerConfig {
        client_timeout: Duration::from_millis(300),
        ..server_config(ServerTransport::Unicast, command_port, data_port)
    };
    let _server = hover_server(config).await;
    let (early, late, from) = raw_client(command_port, true, Duration::from_millis(1600)).await;
    assert_eq!(
        from,
        Some(data_port),
        "sent from the data port, as Motive does"
    );
    assert!(early > 50 && late > 50, "kept alive: {early} then {late}");
    // ECHOREQUEST is answered but does not keep the subscription.
    let (early, late, _) = raw_client(command_port, false, Duration::from_millis(1600)).await;
    assert!(early > 0, "subscribed by CONNECT");
    assert_eq!(late, 0, "dropped after the client timeout");
}

#[tokio::test]
async fn a_lost_modeldef_reply_is_asked_for_again() {
    let (command_port, data_port) = (free_port(), free_port());
    let config = ServerConfig {
        drop_modeldef_replies: 2,
        ..server_config(ServerTransport::Unicast, command_port, data_port)
    };
    let _server = hover_server(config).await;
    let Some(mut client) =
        start_client(client_config(command_port, data_port, Transport::Unicast)).await
    else {
        return;
    };
    let deadline = tokio::time::Instant::now() + Duration::from_secs(5);
    loop {
        let frame = next(&mut client).await;
        if frame.bodies.iter().all(|b| b.name.is_some()) {
            break;
        }
        assert!(
            tokio::time::Instant::now() < deadline,
            "{:?}",
            client.status()
        );
    }
    let status = client.status();
    assert!(status.stats.modeldef_retries >= 2, "{:?}", status.stats);
    assert_eq!(status.bodies.len(), 2);
}

/// A take of `length` frames that Motive plays in a loop: frame numbers 1..=length, again.
struct LoopingTake {
    inner: SimulatedSource,
    length: i32,
    played: i32,
}

impl PoseSource for LoopingTake {
    fn next_frame(&mut self) -> BoxFuture<'_, Result<Option<MocapFrame>, SourceError>> {
        Box::pin(async move {
            let frame = self.inner.next_frame().await?;
            let number = self.played % self.length + 1;
            self.played += 1;
            Ok(frame.map(|mut f| {
                f.frame_number = number;
                f
            }))
        })
    }
    fn clock(&self) -> Arc<dyn Clock> {
        self.inner.clock()
    }
    fn bodies(&self) -> Vec<BodyInfo> {
        self.inner.bodies()
    }
    fn describe(&self) -> String {
        "looping take".to_owned()
    }
}

#[tokio::test]
async fn a_looping_take_is_a_restart_not_late_frames() {
    let (command_port, data_port) = (free_port(), free_port());
    let take = LoopingTake {
        inner: SimulatedSource::hover_circle(2, 200.0, SystemClock::shared()),
        // 0.2 s at 200 Hz: a 40-frame jump back, far less than the old 1000-frame threshold.
        length: 40,
        played: 0,
    };
    let _server = NatNetServer::start(
        server_config(ServerTransport::Unicast, command_port, data_port),
        Box::new(take),
    )
    .await
    .unwrap();
    let Some(mut client) =
        start_client(client_config(command_port, data_port, Transport::Unicast)).await
    else {
        return;
    };
    let mut numbers = Vec::new();
    for _ in 0..130 {
        numbers.push(next(&mut client).await.frame_number);
    }
    let status = client.status();
    assert_eq!(status.stats.late, 0, "{:?}", status.stats);
    assert!(status.stats.counter_resets >= 2, "{:?}", status.stats);
    // Every loop's frames were delivered, from its start.
    assert!(
        numbers.windows(2).any(|w| w[0] == 40 && w[1] == 1),
        "{numbers:?}"
    );
}

#[tokio::test]
async fn undecodable_frames_are_counted_apart_from_silence() {
    let (command_port, data_port) = (free_port(), free_port());
    // SERVERINFO says 4.1 but frames are written as 3.0: the layout slips.
    let config = ServerConfig {
        announce_version: Some(Version::V4_1),
        ..server_config(ServerTransport::Unicast, command_port, data_port)
    };
    let _server = hover_server(config).await;
    let Some(mut client) =
        start_client(client_config(command_port, data_port, Transport::Unicast)).await
    else {
        return;
    };
    client.wait_connected(Duration::from_secs(5)).await.unwrap();
    tokio::time::sleep(Duration::from_millis(800)).await;
    let status = client.status();
    assert_eq!(status.stats.frames, 0);
    assert!(status.stats.decode_errors > 50, "{:?}", status.stats);
    assert!(status.stats.undecodable_streams >= 1, "{:?}", status.stats);
    assert_eq!(
        status.stats.stream_losses, 0,
        "not silence: {:?}",
        status.stats
    );
    // The client names the first error of each connection; a stream declared undecodable
    // connects again, and SERVERINFO clears it until the next frame fails (a few ms later).
    // Read at the wrong instant it is empty: wait for it, briefly.
    let mut first = status.first_decode_error;
    let deadline = tokio::time::Instant::now() + Duration::from_secs(2);
    while first.is_none() && tokio::time::Instant::now() < deadline {
        tokio::time::sleep(Duration::from_millis(10)).await;
        first = client.status().first_decode_error;
    }
    let first = first.expect("a decode error is named within 2 s");
    assert!(first.contains("byte"), "names the offset: {first}");

    // A server that goes away is silence.
    let (command_port, data_port) = (free_port(), free_port());
    let server = hover_server(server_config(
        ServerTransport::Unicast,
        command_port,
        data_port,
    ))
    .await;
    let Some(mut client) =
        start_client(client_config(command_port, data_port, Transport::Unicast)).await
    else {
        return;
    };
    next(&mut client).await;
    drop(server);
    tokio::time::sleep(Duration::from_millis(800)).await;
    let status = client.status();
    assert!(status.stats.stream_losses >= 1, "{:?}", status.stats);
    assert_eq!(status.stats.undecodable_streams, 0, "{:?}", status.stats);
}

#[tokio::test]
async fn before_natnet_3_no_latency_is_stored() {
    let (command_port, data_port) = (free_port(), free_port());
    let config = ServerConfig {
        version: Version::new(2, 9),
        ..server_config(ServerTransport::Unicast, command_port, data_port)
    };
    let _server = hover_server(config).await;
    let Some(mut client) =
        start_client(client_config(command_port, data_port, Transport::Unicast)).await
    else {
        return;
    };
    for _ in 0..10 {
        let frame = next(&mut client).await;
        assert_eq!(frame.server_latency, None, "{frame:?}");
        assert!(frame.source_timestamp.is_some());
    }
    assert_eq!(client.status().latency, None);
}

#[tokio::test]
async fn a_restarted_unicast_server_streams_again_within_a_few_silent_intervals() {
    // Motive restarted: the new server has forgotten its unicast clients and streams to
    // nobody until one says CONNECT again. The client's usual timings (keepalive every 1 s,
    // stream lost after 2 s) would leave it blind for seconds; its silence reconnect (100 ms)
    // must bring the frames back in a few hundred milliseconds.
    let (command_port, data_port) = (free_port(), free_port());
    let config = server_config(ServerTransport::Unicast, command_port, data_port);
    let server = hover_server(config.clone()).await;
    let Some(mut client) = start_client(ClientConfig {
        keepalive_interval: Duration::from_secs(1),
        frame_timeout: Duration::from_secs(2),
        ..client_config(command_port, data_port, Transport::Unicast)
    })
    .await
    else {
        return;
    };
    for _ in 0..20 {
        next(&mut client).await;
    }
    drop(server);
    tokio::time::sleep(Duration::from_millis(300)).await;
    // Whatever was still buffered from the old server is read away.
    while tokio::time::timeout(Duration::from_millis(1), client.next_frame())
        .await
        .is_ok()
    {}
    let restarted = tokio::time::Instant::now();
    let _server = hover_server(config).await;
    next(&mut client).await;
    let resumed = restarted.elapsed();
    let status = client.status();
    assert!(
        resumed < Duration::from_millis(400),
        "frames resumed {resumed:?} after the restart; {:?}",
        status.stats
    );
    assert!(status.stats.silence_reconnects >= 1, "{:?}", status.stats);
    assert_eq!(
        status.stats.stream_losses, 0,
        "not a lost stream: {:?}",
        status.stats
    );
    eprintln!("frames resumed {resumed:?} after the server restarted");
}
