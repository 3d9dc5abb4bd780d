//! The [`Link`] trait the flight runtime talks to, and what both radios share under it.
//!
//! Two layers. Below, a [`Transceiver`] moves raw radio packets: "send these bytes to this
//! channel/rate/address and give me the ack", or send without an ack. The USB driver
//! ([`crate::driver::Crazyradio`]) and the simulated radio ([`crate::sim_link::SimRadio`]) are
//! transceivers. Above, [`LinkCore`] turns a transceiver into per-drone links: safelink
//! (handshake, sequence bits, resending unacked packets unchanged, dropping duplicate
//! downlink), link statistics, and decoding ack payloads into CRTP [`Packet`]s. The async
//! [`Link`] is implemented by [`RadioLink`] (a transceiver on its own thread, which is how the
//! blocking USB I/O stays off the tokio workers) and by [`crate::sim_link::SimLink`].

use std::collections::HashMap;
use std::fmt;
use std::future::Future;
use std::hash::{BuildHasherDefault, Hasher};
use std::pin::Pin;
use std::sync::{Arc, Mutex, PoisonError};
use std::thread;

use thiserror::Error;
use tokio::sync::{mpsc, oneshot};

use crate::driver::RadioError;
use crate::packet::Packet;
use crate::safelink::{self, Downlink, Handshake, HostSafelink};
use crate::stats::{LinkStats, StatsWindow};

/// The address every Crazyflie also listens on, never acking: broadcasts go here.
pub const BROADCAST_ADDRESS: [u8; 5] = [0xFF, 0xE7, 0xE7, 0xE7, 0xE7];

/// The most bytes one radio packet (or one ack payload) carries.
pub const MAX_RADIO_PAYLOAD: usize = 32;

/// The data rate type is the radio URI's, so that a URI's parts feed a target directly.
pub use crate::uri::DataRate;

/// Every data rate, in scan order.
pub const DATA_RATES: [DataRate; 3] = [DataRate::Rate250K, DataRate::Rate1M, DataRate::Rate2M];

/// Where a radio packet goes: channel (0..=125), data rate and 5-byte address (in the order
/// written in a URI, which is the order the dongle takes them).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct RadioTarget {
    pub channel: u8,
    pub rate: DataRate,
    pub address: [u8; 5],
}

impl RadioTarget {
    pub fn new(channel: u8, rate: DataRate, address: [u8; 5]) -> Self {
        Self {
            channel,
            rate,
            address,
        }
    }

    /// The broadcast address on `channel` at `rate`.
    pub fn broadcast(channel: u8, rate: DataRate) -> Self {
        Self::new(channel, rate, BROADCAST_ADDRESS)
    }
}

impl fmt::Display for RadioTarget {
    /// `channel/rate/ADDRESS`, the tail of a radio URI.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}/", self.channel, self.rate)?;
        for byte in self.address {
            write!(f, "{byte:02X}")?;
        }
        Ok(())
    }
}

/// Up to 32 bytes inline: an ack payload (or any radio packet) without an allocation.
#[derive(Clone, Copy, PartialEq, Eq, Default)]
pub struct AckPayload {
    len: u8,
    data: [u8; MAX_RADIO_PAYLOAD],
}

impl AckPayload {
    pub const EMPTY: AckPayload = AckPayload {
        len: 0,
        data: [0; MAX_RADIO_PAYLOAD],
    };

    /// `None` when `bytes` is longer than 32.
    pub fn from_slice(bytes: &[u8]) -> Option<Self> {
        if bytes.len() > MAX_RADIO_PAYLOAD {
            return None;
        }
        let mut data = [0; MAX_RADIO_PAYLOAD];
        data[..bytes.len()].copy_from_slice(bytes);
        Some(Self {
            len: bytes.len() as u8,
            data,
        })
    }

    /// A one-byte payload (a bare header, as the Crazyflie's empty ack).
    pub fn from_byte(byte: u8) -> Self {
        let mut data = [0; MAX_RADIO_PAYLOAD];
        data[0] = byte;
        Self { len: 1, data }
    }

    /// The payload of a CRTP packet: its header and payload bytes.
    pub fn from_packet(packet: &Packet) -> Self {
        let mut data = [0; MAX_RADIO_PAYLOAD];
        data[0] = packet.header();
        let payload = packet.payload();
        data[1..1 + payload.len()].copy_from_slice(payload);
        Self {
            len: 1 + payload.len() as u8,
            data,
        }
    }

    pub fn as_slice(&self) -> &[u8] {
        &self.data[..self.len as usize]
    }

    pub fn len(&self) -> usize {
        self.len as usize
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The first byte (0 when empty).
    pub fn header(&self) -> u8 {
        self.data[0]
    }

    /// Replaces the first byte; no effect on an empty payload.
    pub fn set_header(&mut self, header: u8) {
        if self.len > 0 {
            self.data[0] = header;
        }
    }
}

impl fmt::Debug for AckPayload {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "AckPayload({:02X?})", self.as_slice())
    }
}

/// One transfer's result as the dongle reports it: the status byte decoded, and the ack
/// payload.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RawAck {
    /// Status bit 0: an ack came back.
    pub received: bool,
    /// Status bit 1: the power detector saw more than −64 dBm.
    pub power_detector: bool,
    /// Status bits 7..4: hardware retransmissions (ARC when no ack came back).
    pub retries: u8,
    pub payload: AckPayload,
}

impl RawAck {
    /// The result of a transfer nobody acked after `arc` retransmissions.
    pub fn lost(arc: u8) -> Self {
        Self {
            received: false,
            power_detector: false,
            retries: arc,
            payload: AckPayload::EMPTY,
        }
    }
}

/// A radio that sends raw packets: the USB dongle or the simulated radio.
pub trait Transceiver {
    /// Sends 1..=32 bytes to `to` and waits for the ack (or its absence).
    fn send_packet(&mut self, to: &RadioTarget, bytes: &[u8]) -> Result<RawAck, RadioError>;

    /// Sends 1..=32 bytes to `to` once, asking for no ack.
    fn send_no_ack(&mut self, to: &RadioTarget, bytes: &[u8]) -> Result<(), RadioError>;

    /// Sends several packets without acks. The dongle can carry two equal-length packets in
    /// one USB transfer; the default sends them one by one.
    fn send_many_no_ack(&mut self, to: &RadioTarget, packets: &[&[u8]]) -> Result<(), RadioError> {
        for packet in packets {
            self.send_no_ack(to, packet)?;
        }
        Ok(())
    }
}

impl<T: Transceiver + ?Sized> Transceiver for Box<T> {
    fn send_packet(&mut self, to: &RadioTarget, bytes: &[u8]) -> Result<RawAck, RadioError> {
        (**self).send_packet(to, bytes)
    }

    fn send_no_ack(&mut self, to: &RadioTarget, bytes: &[u8]) -> Result<(), RadioError> {
        (**self).send_no_ack(to, bytes)
    }

    fn send_many_no_ack(&mut self, to: &RadioTarget, packets: &[&[u8]]) -> Result<(), RadioError> {
        (**self).send_many_no_ack(to, packets)
    }
}

/// A drone as the link addresses it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Target {
    pub radio: RadioTarget,
    /// Use safelink (a radio URI's `safelink=0` turns it off).
    pub safelink: bool,
}

impl Target {
    pub fn new(radio: RadioTarget) -> Self {
        Self {
            radio,
            safelink: true,
        }
    }

    pub fn without_safelink(radio: RadioTarget) -> Self {
        Self {
            radio,
            safelink: false,
        }
    }
}

impl From<&crate::uri::RadioUri> for Target {
    /// The URI's channel, rate and address; safelink on unless the URI says `safelink=0`.
    fn from(uri: &crate::uri::RadioUri) -> Self {
        Self {
            radio: RadioTarget::new(uri.channel, uri.rate, uri.address),
            safelink: uri.safelink.unwrap_or(true),
        }
    }
}

/// All drones listening on one channel and rate: the broadcast address there.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct BroadcastGroup {
    pub channel: u8,
    pub rate: DataRate,
}

impl BroadcastGroup {
    pub fn target(&self) -> RadioTarget {
        RadioTarget::broadcast(self.channel, self.rate)
    }
}

/// A drone's answer to one packet.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Ack {
    /// Hardware retransmissions of the transfer that got through.
    pub retries: u8,
    pub power_detector: bool,
    /// Radio transfers spent on this packet, resends and handshake included.
    pub attempts: u32,
    /// The CRTP packet the drone sent back in the ack, if any (null packets and safelink
    /// duplicates are not downlink).
    pub downlink: Option<Packet>,
}

/// Why a packet did not get through.
#[derive(Debug, Error)]
pub enum LinkError {
    #[error("no ack from {target} after {attempts} transfers")]
    NoAck { target: RadioTarget, attempts: u32 },
    #[error("radio: {0}")]
    Radio(#[from] RadioError),
    #[error("the radio thread has stopped")]
    Closed,
    #[error("{count} packets for one broadcast: at most {max}")]
    TooManyPackets { count: usize, max: usize },
}

/// Safelink and retry settings of a link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LinkConfig {
    /// Enable handshake tries (cflib: 10).
    pub safelink_tries: u32,
    /// Resends of an unacked packet, unchanged, before giving up (each transfer already has
    /// the dongle's ARC hardware retries). After giving up on a safelink drone the link
    /// redoes the handshake before its next packet, because the drone may or may not have
    /// the abandoned packet, and only a reset puts both counters in a known state.
    pub resend_limit: u32,
    /// Statistics window in transfers (cflib: 100).
    pub stats_window: usize,
}

impl Default for LinkConfig {
    fn default() -> Self {
        Self {
            safelink_tries: safelink::DEFAULT_ENABLE_TRIES,
            resend_limit: 2,
            stats_window: crate::stats::DEFAULT_WINDOW,
        }
    }
}

/// FNV-1a, for the per-drone tables: their keys are seven bytes and looked up on every
/// packet, where std's DoS-resistant SipHash costs more than the rest of a simulated transfer.
#[derive(Debug, Clone, Copy)]
pub struct FnvHasher(u64);

impl Default for FnvHasher {
    fn default() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
}

impl Hasher for FnvHasher {
    fn write(&mut self, bytes: &[u8]) {
        for &byte in bytes {
            self.0 = (self.0 ^ u64::from(byte)).wrapping_mul(0x0100_0000_01b3);
        }
    }

    fn finish(&self) -> u64 {
        self.0
    }
}

/// A table keyed by radio target.
pub type TargetMap<V> = HashMap<RadioTarget, V, BuildHasherDefault<FnvHasher>>;

/// Statistics snapshots of every drone a link has talked to, readable from any thread.
pub type SharedStats = Arc<Mutex<TargetMap<LinkStats>>>;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    /// Safelink wanted, handshake not done (or to be redone).
    NeedsHandshake,
    Safe(HostSafelink),
    /// The firmware acked the handshake but never echoed it: sent without safelink.
    Unsupported,
    /// Safelink not asked for (`safelink=0`).
    Off,
}

/// One drone's link state.
#[derive(Debug, Clone)]
struct Session {
    mode: Mode,
    stats: StatsWindow,
}

/// Per-drone links over one transceiver: safelink, resends, statistics, ack decoding.
pub struct LinkCore<T> {
    radio: T,
    config: LinkConfig,
    sessions: TargetMap<Session>,
}

impl<T: Transceiver> LinkCore<T> {
    pub fn new(radio: T, config: LinkConfig) -> Self {
        Self {
            radio,
            config,
            sessions: TargetMap::default(),
        }
    }

    pub fn radio(&self) -> &T {
        &self.radio
    }

    pub fn radio_mut(&mut self) -> &mut T {
        &mut self.radio
    }

    pub fn stats(&self, to: &RadioTarget) -> Option<LinkStats> {
        self.sessions.get(to).map(|s| s.stats.snapshot())
    }

    /// Sends `packet` to `to` and returns the drone's ack: handshake first if safelink is
    /// wanted and not yet on; the packet resent unchanged while unacked, up to the limit.
    pub fn exchange(&mut self, to: &Target, packet: &Packet) -> Result<Ack, LinkError> {
        let config = self.config;
        let session = self.sessions.entry(to.radio).or_insert_with(|| Session {
            mode: Mode::NeedsHandshake,
            stats: StatsWindow::new(config.stats_window),
        });
        exchange(&mut self.radio, &config, session, to, packet)
    }

    /// Sends `packets` to every drone of `group`, without acks.
    pub fn broadcast(
        &mut self,
        group: &BroadcastGroup,
        packets: &[Packet],
    ) -> Result<(), LinkError> {
        const MAX: usize = 16;
        if packets.len() > MAX {
            return Err(LinkError::TooManyPackets {
                count: packets.len(),
                max: MAX,
            });
        }
        let mut encoded = [AckPayload::EMPTY; MAX];
        let mut slices: [&[u8]; MAX] = [&[]; MAX];
        for (slot, packet) in encoded.iter_mut().zip(packets) {
            *slot = AckPayload::from_packet(packet);
        }
        for (slice, payload) in slices.iter_mut().zip(&encoded) {
            *slice = payload.as_slice();
        }
        self.radio
            .send_many_no_ack(&group.target(), &slices[..packets.len()])?;
        Ok(())
    }
}

fn record(stats: &mut StatsWindow, raw: &RawAck) {
    stats.record(raw.received.then_some(raw.retries));
}

fn exchange<T: Transceiver>(
    radio: &mut T,
    config: &LinkConfig,
    session: &mut Session,
    to: &Target,
    packet: &Packet,
) -> Result<Ack, LinkError> {
    let mut attempts = 0;
    if !to.safelink {
        session.mode = Mode::Off;
    } else if session.mode == Mode::Off {
        // Asked for again after packets without it: start from a handshake.
        session.mode = Mode::NeedsHandshake;
    }
    if session.mode == Mode::NeedsHandshake {
        let stats = &mut session.stats;
        let outcome = safelink::enable(radio, &to.radio, config.safelink_tries, |raw| {
            record(stats, raw)
        })?;
        session.mode = match outcome {
            Handshake::Enabled { attempts: n } => {
                attempts += n;
                Mode::Safe(HostSafelink::new())
            }
            Handshake::Unsupported { attempts: n } => {
                attempts += n;
                tracing::warn!(target = %to.radio, "drone acks but does not echo the safelink handshake: sending without safelink");
                Mode::Unsupported
            }
            Handshake::NoAck { attempts: n } => {
                return Err(LinkError::NoAck {
                    target: to.radio,
                    attempts: n,
                });
            }
        };
    }

    let mut bytes = AckPayload::from_packet(packet);
    if let Mode::Safe(counters) = session.mode {
        bytes.set_header(counters.stamp(bytes.header()));
    }
    for _ in 0..=config.resend_limit {
        let raw = radio.send_packet(&to.radio, bytes.as_slice())?;
        attempts += 1;
        record(&mut session.stats, &raw);
        if !raw.received {
            continue;
        }
        let payload = raw.payload.as_slice();
        let downlink = match &mut session.mode {
            Mode::Safe(counters) => match counters.on_acked(payload) {
                Downlink::New(bytes) => Some(bytes),
                Downlink::Duplicate => {
                    session.stats.record_duplicate();
                    None
                }
                Downlink::None => None,
            },
            _ => Some(payload),
        };
        let downlink = match downlink {
            // Empty, or a null packet (header & 0xF3 == 0xF3): nothing to deliver.
            None | Some([]) => None,
            Some([header, ..]) if header & 0xF3 == 0xF3 => None,
            Some(bytes) => match Packet::from_bytes(bytes) {
                Ok(packet) => {
                    session.stats.record_downlink();
                    Some(packet)
                }
                Err(err) => {
                    // A payload that is no CRTP packet (32 bytes is one too many): the ack
                    // counts, the bytes are dropped.
                    tracing::warn!(target = %to.radio, %err, "undecodable ack payload dropped");
                    None
                }
            },
        };
        return Ok(Ack {
            retries: raw.retries,
            power_detector: raw.power_detector,
            attempts,
            downlink,
        });
    }
    if matches!(session.mode, Mode::Safe(_)) {
        session.mode = Mode::NeedsHandshake;
    }
    Err(LinkError::NoAck {
        target: to.radio,
        attempts,
    })
}

/// A boxed future, so that [`Link`] can be used as `dyn Link`.
pub type LinkFuture<'a, T> = Pin<Box<dyn Future<Output = T> + Send + 'a>>;

/// What the flight runtime sends packets through: one radio (a dongle, or the simulation).
pub trait Link: Send + Sync {
    /// Sends `packet` to one drone and waits for its ack.
    fn send(&self, to: Target, packet: Packet) -> LinkFuture<'_, Result<Ack, LinkError>>;

    /// Sends one packet to each of several drones, in order, in one trip to the radio (a
    /// tick's setpoints); one result per packet.
    fn send_all(&self, batch: Vec<(Target, Packet)>)
    -> LinkFuture<'_, Vec<Result<Ack, LinkError>>>;

    /// Sends `packets` (at most 16) to every drone of `group`, without acks.
    fn broadcast(
        &self,
        group: BroadcastGroup,
        packets: Vec<Packet>,
    ) -> LinkFuture<'_, Result<(), LinkError>>;

    /// Statistics of the link to one drone, once a packet has been sent to it.
    fn stats(&self, to: &RadioTarget) -> Option<LinkStats>;
}

impl<L: Link + ?Sized> Link for Arc<L> {
    fn send(&self, to: Target, packet: Packet) -> LinkFuture<'_, Result<Ack, LinkError>> {
        (**self).send(to, packet)
    }

    fn send_all(
        &self,
        batch: Vec<(Target, Packet)>,
    ) -> LinkFuture<'_, Vec<Result<Ack, LinkError>>> {
        (**self).send_all(batch)
    }

    fn broadcast(
        &self,
        group: BroadcastGroup,
        packets: Vec<Packet>,
    ) -> LinkFuture<'_, Result<(), LinkError>> {
        (**self).broadcast(group, packets)
    }

    fn stats(&self, to: &RadioTarget) -> Option<LinkStats> {
        (**self).stats(to)
    }
}

enum Request {
    Send {
        to: Target,
        packet: Packet,
        reply: oneshot::Sender<Result<Ack, LinkError>>,
    },
    SendAll {
        batch: Vec<(Target, Packet)>,
        reply: oneshot::Sender<Vec<Result<Ack, LinkError>>>,
    },
    Broadcast {
        group: BroadcastGroup,
        packets: Vec<Packet>,
        reply: oneshot::Sender<Result<(), LinkError>>,
    },
}

/// One exchange, then that drone's statistics published for [`Link::stats`].
fn exchange_and_publish<T: Transceiver>(
    core: &mut LinkCore<T>,
    published: &SharedStats,
    to: &Target,
    packet: &Packet,
) -> Result<Ack, LinkError> {
    let result = core.exchange(to, packet);
    if let Some(snapshot) = core.stats(&to.radio) {
        let mut table = published.lock().unwrap_or_else(PoisonError::into_inner);
        table.insert(to.radio, snapshot);
    }
    result
}

/// A [`Link`] over a transceiver that lives on its own thread: blocking USB calls never run
/// on a tokio worker. The async side sends requests through a channel and awaits a oneshot
/// reply. Dropping the link closes the channel and the thread ends after its current request.
pub struct RadioLink {
    requests: mpsc::Sender<Request>,
    stats: SharedStats,
}

impl RadioLink {
    /// Moves `radio` onto a new thread named `name`.
    pub fn spawn<T>(radio: T, config: LinkConfig, name: &str) -> std::io::Result<Self>
    where
        T: Transceiver + Send + 'static,
    {
        let mut core = LinkCore::new(radio, config);
        let stats = SharedStats::default();
        let published = Arc::clone(&stats);
        let (requests, mut inbox) = mpsc::channel::<Request>(64);
        thread::Builder::new()
            .name(name.to_owned())
            .spawn(move || {
                while let Some(request) = inbox.blocking_recv() {
                    // A dropped reply means the caller stopped waiting; nothing to do about it.
                    match request {
                        Request::Send { to, packet, reply } => {
                            let _ = reply
                                .send(exchange_and_publish(&mut core, &published, &to, &packet));
                        }
                        Request::SendAll { batch, reply } => {
                            let results = batch
                                .iter()
                                .map(|(to, packet)| {
                                    exchange_and_publish(&mut core, &published, to, packet)
                                })
                                .collect();
                            let _ = reply.send(results);
                        }
                        Request::Broadcast {
                            group,
                            packets,
                            reply,
                        } => {
                            let _ = reply.send(core.broadcast(&group, &packets));
                        }
                    }
                }
            })?;
        Ok(Self { requests, stats })
    }

    /// Opens a real dongle, configures it, and moves it onto its own thread.
    pub fn open_usb(dongle: &crate::uri::Dongle, config: LinkConfig) -> Result<Self, RadioError> {
        let radio = crate::driver::Crazyradio::open(dongle)?;
        let name = match dongle {
            crate::uri::Dongle::Index(i) => format!("crazyradio-{i}"),
            crate::uri::Dongle::Serial(s) => format!("crazyradio-{s}"),
        };
        Self::spawn(radio, config, &name).map_err(|err| RadioError::Thread(err.to_string()))
    }

    async fn call<R>(&self, request: Request, reply: oneshot::Receiver<R>) -> Result<R, LinkError> {
        self.requests
            .send(request)
            .await
            .map_err(|_| LinkError::Closed)?;
        reply.await.map_err(|_| LinkError::Closed)
    }
}

impl Link for RadioLink {
    fn send(&self, to: Target, packet: Packet) -> LinkFuture<'_, Result<Ack, LinkError>> {
        Box::pin(async move {
            let (reply, rx) = oneshot::channel();
            self.call(Request::Send { to, packet, reply }, rx).await?
        })
    }

    fn send_all(
        &self,
        batch: Vec<(Target, Packet)>,
    ) -> LinkFuture<'_, Vec<Result<Ack, LinkError>>> {
        Box::pin(async move {
            let count = batch.len();
            let (reply, rx) = oneshot::channel();
            match self.call(Request::SendAll { batch, reply }, rx).await {
                Ok(results) => results,
                Err(_) => (0..count).map(|_| Err(LinkError::Closed)).collect(),
            }
        })
    }

    fn broadcast(
        &self,
        group: BroadcastGroup,
        packets: Vec<Packet>,
    ) -> LinkFuture<'_, Result<(), LinkError>> {
        Box::pin(async move {
            let (reply, rx) = oneshot::channel();
            self.call(
                Request::Broadcast {
                    group,
                    packets,
                    reply,
                },
                rx,
            )
            .await?
        })
    }

    fn stats(&self, to: &RadioTarget) -> Option<LinkStats> {
        let table = self.stats.lock().unwrap_or_else(PoisonError::into_inner);
        table.get(to).copied()
    }
}
