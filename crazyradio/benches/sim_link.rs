//! Throughput of the simulated radio: packets delivered per second to simulated Crazyflies,
//! raw (the air alone), through the link core (safelink, statistics, ack decoding), and
//! through the async `Link` trait.
//! Goal: at least 1 M packets/s.

use std::collections::VecDeque;

use crazyradio::Packet;
use crazyradio::link::Link;
use crazyradio::link::{
    AckPayload, DataRate, LinkConfig, LinkCore, RadioTarget, Target, Transceiver,
};
use crazyradio::safelink::CrazyflieSafelink;
use crazyradio::sim_link::{Peer, SimConfig, SimLink, SimRadio};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};

/// A peer with the Crazyflie's safelink that delivers into a counter.
#[derive(Default)]
struct CountingCrazyflie {
    safelink: CrazyflieSafelink,
    outbox: VecDeque<AckPayload>,
    delivered: u64,
}

impl Peer for CountingCrazyflie {
    fn receive(&mut self, uplink: &[u8]) -> Option<AckPayload> {
        let outcome = self.safelink.on_uplink(uplink, &mut self.outbox);
        if outcome.deliver.is_some() {
            self.delivered += 1;
        }
        Some(outcome.ack)
    }
}

const DRONES: u8 = 50;
const BATCH: usize = 1000;

fn targets() -> Vec<RadioTarget> {
    (0..DRONES)
        .map(|i| RadioTarget::new(80, DataRate::Rate2M, [0xE7, 0xE7, 0xE7, 0xE7, i]))
        .collect()
}

fn radio(packet_loss: f64) -> SimRadio {
    let mut radio = SimRadio::new(SimConfig {
        seed: 7,
        packet_loss,
        ..SimConfig::default()
    });
    for at in targets() {
        radio.add_peer(at, Box::new(CountingCrazyflie::default()));
    }
    radio
}

fn bench(c: &mut Criterion) {
    // A full-state setpoint is 29 bytes of payload plus the header.
    let payload = [0x5Au8; 29];
    let packet = Packet::new(7, 0, &payload).unwrap();
    let bytes = packet.to_bytes();
    let targets = targets();

    let mut group = c.benchmark_group("sim_radio");
    group.throughput(Throughput::Elements(BATCH as u64));

    let mut raw = radio(0.0);
    group.bench_function("raw_transfer_x1000", |b| {
        b.iter(|| {
            for i in 0..BATCH {
                let ack = raw
                    .send_packet(&targets[i % targets.len()], &bytes)
                    .unwrap();
                std::hint::black_box(ack);
            }
        })
    });

    let mut core = LinkCore::new(radio(0.0), LinkConfig::default());
    let drones: Vec<Target> = targets.iter().map(|&t| Target::new(t)).collect();
    group.bench_function("safelink_exchange_x1000", |b| {
        b.iter(|| {
            for i in 0..BATCH {
                let ack = core.exchange(&drones[i % drones.len()], &packet).unwrap();
                std::hint::black_box(ack);
            }
        })
    });

    let mut lossy = LinkCore::new(radio(0.1), LinkConfig::default());
    group.bench_function("safelink_exchange_10pct_loss_x1000", |b| {
        b.iter(|| {
            for i in 0..BATCH {
                let ack = lossy.exchange(&drones[i % drones.len()], &packet);
                let _ = std::hint::black_box(ack);
            }
        })
    });

    // Through the async `Link` trait, as the flight runtime calls it: one awaited send per
    // packet, and one tick-style batch.
    let runtime = tokio::runtime::Builder::new_current_thread()
        .build()
        .unwrap();
    let link = SimLink::new(radio(0.0), LinkConfig::default());
    group.bench_function("link_send_x1000", |b| {
        b.iter(|| {
            runtime.block_on(async {
                for i in 0..BATCH {
                    let ack = link.send(drones[i % drones.len()], packet.clone()).await;
                    let _ = std::hint::black_box(ack);
                }
            })
        })
    });
    group.bench_function("link_send_all_x1000", |b| {
        b.iter(|| {
            let batch: Vec<(Target, Packet)> = (0..BATCH)
                .map(|i| (drones[i % drones.len()], packet.clone()))
                .collect();
            let acks = runtime.block_on(link.send_all(batch));
            std::hint::black_box(acks)
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
