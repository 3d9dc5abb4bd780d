//! Simulated peers for link tests: a Crazyflie-like peer with the firmware's safelink that
//! records what it was delivered and streams numbered downlink packets.

#![allow(dead_code)]

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};

use crazyradio::link::AckPayload;
use crazyradio::safelink::CrazyflieSafelink;
use crazyradio::sim_link::Peer;

#[derive(Debug, Default)]
pub struct Record {
    /// Uplink packets handed to the CRTP stack (header included).
    pub delivered: Vec<Vec<u8>>,
    /// Every uplink that reached the radio, duplicates and handshakes included.
    pub heard: Vec<Vec<u8>>,
    pub broadcasts: Vec<Vec<u8>>,
    /// Safelink enable requests seen.
    pub handshakes: usize,
}

/// A peer as the Crazyflie's nRF firmware behaves on the radio. Clone the `record` handle
/// before boxing it to read what happened.
pub struct TestCrazyflie {
    pub safelink: CrazyflieSafelink,
    pub outbox: VecDeque<AckPayload>,
    pub record: Arc<Mutex<Record>>,
    /// Acks nothing while true (switched off).
    pub silent: Arc<Mutex<bool>>,
    /// Answers the handshake like firmware without safelink: plain ack, no echo.
    pub no_safelink_support: bool,
}

impl TestCrazyflie {
    pub fn new() -> Self {
        Self {
            safelink: CrazyflieSafelink::new(),
            outbox: VecDeque::new(),
            record: Arc::default(),
            silent: Arc::default(),
            no_safelink_support: false,
        }
    }

    /// Queues `count` console packets (port 0), payload = sequence number as u16 LE.
    pub fn with_downlink(mut self, count: u16) -> Self {
        for i in 0..count {
            let [lo, hi] = i.to_le_bytes();
            self.outbox
                .push_back(AckPayload::from_slice(&[0x00, lo, hi]).unwrap());
        }
        self
    }
}

impl Peer for TestCrazyflie {
    fn receive(&mut self, uplink: &[u8]) -> Option<AckPayload> {
        if *self.silent.lock().unwrap() {
            return None;
        }
        let mut record = self.record.lock().unwrap();
        record.heard.push(uplink.to_vec());
        if uplink == [0xFF, 0x05, 0x01] {
            record.handshakes += 1;
            if self.no_safelink_support {
                return Some(AckPayload::from_byte(0xF3));
            }
        }
        let outcome = self.safelink.on_uplink(uplink, &mut self.outbox);
        if let Some(packet) = outcome.deliver {
            record.delivered.push(packet.to_vec());
        }
        Some(outcome.ack)
    }

    fn receive_broadcast(&mut self, packet: &[u8]) {
        self.record.lock().unwrap().broadcasts.push(packet.to_vec());
    }
}
