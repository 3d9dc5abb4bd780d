//! What `mocap listen --record` does, in CI: frames from a live NatNet stream (our server,
//! multicast on loopback, with withheld frames and an occluded body) recorded to MCAP read
//! back exactly as they were received.

use std::io::Cursor;
use std::net::Ipv4Addr;
use std::time::Duration;

use mocap::client::{ClientConfig, ClientError, NatNetClient, Transport};
use mocap::natnet::{MULTICAST_GROUP, Version};
use mocap::record::{self, MocapRecorder, RecordingInfo};
use mocap::server::{NatNetServer, ServerConfig, ServerTransport};
use mocap::source::{PoseSource, SimulatedSource, SystemClock};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn live_stream_records_and_reads_back_exactly() {
    let port = || {
        std::net::UdpSocket::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port()
    };
    let (command_port, data_port) = (port(), port());
    let source =
        SimulatedSource::hover_circle(3, 200.0, SystemClock::shared()).with_occlusion(2, 0.2, 0.05);
    let _server = NatNetServer::start(
        ServerConfig {
            bind: Ipv4Addr::LOCALHOST,
            command_port,
            data_port,
            transport: ServerTransport::Multicast {
                group: MULTICAST_GROUP,
                interface: Ipv4Addr::LOCALHOST,
            },
            version: Version::V3_0,
            drop_every: Some(7),
            ..ServerConfig::default()
        },
        Box::new(source),
    )
    .await
    .unwrap();
    let config = ClientConfig {
        command_port,
        data_port: Some(data_port),
        local_address: Ipv4Addr::LOCALHOST,
        transport: Transport::Multicast {
            group: MULTICAST_GROUP,
            interface: Some(Ipv4Addr::LOCALHOST),
        },
        connect_retry: Duration::from_millis(20),
        ..ClientConfig::new(Ipv4Addr::LOCALHOST)
    };
    let mut client = match NatNetClient::start(config, SystemClock::shared()).await {
        Ok(c) => c,
        Err(ClientError::Socket { what, source })
            if what.starts_with("joining multicast")
                && matches!(source.raw_os_error(), Some(19 | 99)) =>
        {
            eprintln!(
                "\n!!!!! SKIPPED: cannot join multicast on loopback here ({what}: {source}) !!!!!\n"
            );
            return;
        }
        Err(e) => panic!("{e}"),
    };
    client.wait_connected(Duration::from_secs(5)).await.unwrap();
    let mut recorder = MocapRecorder::new(
        Cursor::new(Vec::new()),
        &RecordingInfo::default().with("source", "natnet"),
    )
    .unwrap();
    let mut received = Vec::new();
    while received.len() < 120 {
        let frame = tokio::time::timeout(Duration::from_secs(5), client.next_frame())
            .await
            .expect("frames")
            .unwrap()
            .unwrap();
        recorder.write_frame(&frame).unwrap();
        received.push(frame);
    }
    let bytes = recorder.finish().unwrap().into_inner();
    let read = record::read_frames(&bytes).unwrap();
    assert_eq!(read, received);
    assert!(
        read.iter().all(|f| f.frame_number % 7 != 0),
        "withheld frames stay missing"
    );
    assert!(
        read.windows(2)
            .any(|w| w[1].frame_number - w[0].frame_number == 2)
    );
    assert!(
        read.iter()
            .flat_map(|f| &f.bodies)
            .any(|b| b.id == 2 && !b.tracking_valid),
        "occlusion recorded"
    );
}
