//! Safelink over the simulated radio: under packet and ack loss every uplink packet reaches
//! the Crazyflie exactly once and in order, and every downlink packet reaches the host exactly
//! once and in order. Without safelink the same air duplicates packets, which is what proves
//! the counters are doing the work.

mod link_peers;

use crazyradio::Packet;
use crazyradio::link::{DataRate, LinkConfig, LinkCore, LinkError, RadioTarget, Target};
use crazyradio::sim_link::{SimConfig, SimRadio};
use link_peers::TestCrazyflie;

const AT: RadioTarget = RadioTarget {
    channel: 80,
    rate: DataRate::Rate2M,
    address: [0xE7, 0xE7, 0xE7, 0xE7, 0x01],
};

fn numbered(i: u32) -> Packet {
    Packet::new(7, 0, &i.to_le_bytes()).unwrap()
}

fn seq_of(uplink: &[u8]) -> u32 {
    u32::from_le_bytes(uplink[1..5].try_into().unwrap())
}

fn lossy(seed: u64) -> SimConfig {
    SimConfig {
        seed,
        packet_loss: 0.2,
        ack_loss: 0.3,
        arc: 1,
        ..SimConfig::default()
    }
}

/// Resends generous enough that giving up (and re-handshaking) is vanishingly rare.
fn patient() -> LinkConfig {
    LinkConfig {
        resend_limit: 60,
        ..LinkConfig::default()
    }
}

#[test]
fn exactly_once_both_ways_under_loss() {
    const N: u32 = 2000;
    const DOWN: u16 = 500;
    for seed in [1, 2, 3] {
        let cf = TestCrazyflie::new().with_downlink(DOWN);
        let record = cf.record.clone();
        let mut radio = SimRadio::new(lossy(seed));
        radio.add_peer(AT, Box::new(cf));
        let mut core = LinkCore::new(radio, patient());
        let mut downlink = Vec::new();
        for i in 0..N {
            let ack = core.exchange(&Target::new(AT), &numbered(i)).unwrap();
            if let Some(packet) = ack.downlink {
                assert_eq!(packet.port(), 0);
                downlink.push(u16::from_le_bytes(packet.payload().try_into().unwrap()));
            }
        }
        let record = record.lock().unwrap();
        // The handshake may be heard several times (its ack can be lost too), but only before
        // the first packet: the link never had to resynchronize.
        let first_data = record
            .heard
            .iter()
            .position(|p| p[..] != [0xFF, 0x05, 0x01]);
        assert_eq!(first_data, Some(record.handshakes), "seed {seed}");
        let delivered: Vec<u32> = record.delivered.iter().map(|p| seq_of(p)).collect();
        assert_eq!(delivered, (0..N).collect::<Vec<_>>(), "seed {seed}: uplink");
        assert_eq!(
            downlink,
            (0..DOWN).collect::<Vec<_>>(),
            "seed {seed}: downlink"
        );
        // The air really did duplicate: the drone heard more packets than it delivered.
        assert!(
            record.heard.len() > N as usize + 100,
            "seed {seed}: {}",
            record.heard.len()
        );
        let stats = core.stats(&AT).unwrap();
        // The drone resends a downlink packet only while the host has not taken it, so a
        // correct pair of counters never shows the host a duplicate.
        assert_eq!(stats.duplicates_dropped, 0, "seed {seed}: {stats:?}");
        assert!(
            stats.ack_rate < 1.0 && stats.sent > stats.acked,
            "seed {seed}: {stats:?}"
        );
        assert_eq!(stats.downlink, u64::from(DOWN));
    }
}

#[test]
fn without_safelink_the_same_air_duplicates() {
    const N: u32 = 2000;
    let cf = TestCrazyflie::new().with_downlink(500);
    let record = cf.record.clone();
    let mut radio = SimRadio::new(lossy(1));
    radio.add_peer(AT, Box::new(cf));
    let mut core = LinkCore::new(radio, patient());
    let mut downlink = Vec::new();
    for i in 0..N {
        let ack = core
            .exchange(&Target::without_safelink(AT), &numbered(i))
            .unwrap();
        if let Some(packet) = ack.downlink {
            downlink.push(u16::from_le_bytes(packet.payload().try_into().unwrap()));
        }
    }
    let record = record.lock().unwrap();
    assert_eq!(record.handshakes, 0);
    let delivered: Vec<u32> = record.delivered.iter().map(|p| seq_of(p)).collect();
    let mut unique = delivered.clone();
    unique.dedup();
    assert!(
        delivered.len() > unique.len() + 100,
        "uplink duplicates expected"
    );
    // Lost acks lose downlink packets: the drone moved on without knowing.
    assert!(
        downlink.len() < 500 && !downlink.is_empty(),
        "{}",
        downlink.len()
    );
}

#[test]
fn uplink_header_carries_the_counters() {
    let cf = TestCrazyflie::new();
    let record = cf.record.clone();
    let mut radio = SimRadio::new(SimConfig::default());
    radio.add_peer(AT, Box::new(cf));
    let mut core = LinkCore::new(radio, LinkConfig::default());
    for i in 0..4 {
        core.exchange(&Target::new(AT), &numbered(i)).unwrap();
    }
    let record = record.lock().unwrap();
    let headers: Vec<u8> = record.heard.iter().map(|p| p[0]).collect();
    // Handshake, then up toggles every packet and down follows each (empty) ack.
    assert_eq!(headers, vec![0xFF, 0x70, 0x7C, 0x70, 0x7C]);
}

#[test]
fn firmware_without_safelink_falls_back_to_plain() {
    let mut cf = TestCrazyflie::new();
    cf.no_safelink_support = true;
    let record = cf.record.clone();
    let mut radio = SimRadio::new(SimConfig::default());
    radio.add_peer(AT, Box::new(cf));
    let mut core = LinkCore::new(radio, LinkConfig::default());
    let ack = core.exchange(&Target::new(AT), &numbered(7)).unwrap();
    assert_eq!(ack.attempts, 11, "10 handshake tries, then the packet");
    let ack = core.exchange(&Target::new(AT), &numbered(8)).unwrap();
    assert_eq!(ack.attempts, 1, "the fallback is remembered");
    let record = record.lock().unwrap();
    assert_eq!(record.handshakes, 10);
    let delivered: Vec<u32> = record.delivered.iter().map(|p| seq_of(p)).collect();
    assert_eq!(delivered, vec![7, 8]);
    // Plain packets keep cflib's link bits 0b11.
    assert_eq!(record.delivered[0][0], 0x7C);
}

#[test]
fn a_drone_that_went_away_is_resynchronized_when_it_returns() {
    let cf = TestCrazyflie::new().with_downlink(3);
    let record = cf.record.clone();
    let silent = cf.silent.clone();
    let mut radio = SimRadio::new(SimConfig::default());
    radio.add_peer(AT, Box::new(cf));
    let mut core = LinkCore::new(radio, LinkConfig::default());
    let to = Target::new(AT);
    core.exchange(&to, &numbered(0)).unwrap();

    *silent.lock().unwrap() = true;
    match core.exchange(&to, &numbered(1)) {
        Err(LinkError::NoAck { attempts, .. }) => assert_eq!(attempts, 3, "1 + resend_limit 2"),
        other => panic!("expected NoAck, got {other:?}"),
    }
    // While it stays away, each packet first retries the handshake.
    match core.exchange(&to, &numbered(2)) {
        Err(LinkError::NoAck { attempts, .. }) => assert_eq!(attempts, 10),
        other => panic!("expected NoAck, got {other:?}"),
    }

    *silent.lock().unwrap() = false;
    let ack = core.exchange(&to, &numbered(3)).unwrap();
    assert_eq!(ack.attempts, 2, "handshake, then the packet");
    let record = record.lock().unwrap();
    assert_eq!(record.handshakes, 2);
    let delivered: Vec<u32> = record.delivered.iter().map(|p| seq_of(p)).collect();
    assert_eq!(delivered, vec![0, 3]);
    let stats = core.stats(&AT).unwrap();
    assert_eq!(stats.sent, 1 + 1 + 3 + 10 + 2);
    assert_eq!(stats.acked, 4);
}

#[test]
fn turning_safelink_on_later_starts_with_a_handshake() {
    let cf = TestCrazyflie::new();
    let record = cf.record.clone();
    let mut radio = SimRadio::new(SimConfig::default());
    radio.add_peer(AT, Box::new(cf));
    let mut core = LinkCore::new(radio, LinkConfig::default());
    assert_eq!(
        core.exchange(&Target::without_safelink(AT), &numbered(0))
            .unwrap()
            .attempts,
        1
    );
    assert_eq!(
        core.exchange(&Target::new(AT), &numbered(1))
            .unwrap()
            .attempts,
        2
    );
    let record = record.lock().unwrap();
    assert_eq!(record.handshakes, 1);
    let delivered: Vec<u32> = record.delivered.iter().map(|p| seq_of(p)).collect();
    assert_eq!(delivered, vec![0, 1]);
}
