//! Talking to Crazyflies through a Crazyradio PA / Crazyradio 2.0 dongle.
//!
//! This crate owns the bytes between a ground station and its drones: the USB driver for the
//! dongle, radio URIs, CRTP packets, safelink, link statistics, and the `Link` trait with a
//! USB and a simulated implementation. It knows nothing of planning or flights.

pub mod driver;
pub mod link;
pub mod packet;
pub mod safelink;
pub mod sim_link;
pub mod stats;
pub mod usb;

pub use packet::{Packet, PacketError};
