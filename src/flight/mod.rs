//! The flight runtime: flies a [`Plan`](crate::planner::Plan) with Crazyflies under mocap,
//! through the same CRTP bytes whether the drones are real or simulated.
//!
//! # Layout
//!
//! - [`config`]: the lab and safety settings ([`LabConfig`]): drones (radio URI, mocap body),
//!   flight profile, rates, limits and the response to each fault; TOML with defaults,
//!   validated with messages that name the field.
//! - [`state`]: the flight state machine (planned → preflight → takeoff → formation →
//!   landing → done; aborted and emergency-stopped as exits) and its [`Event`] timeline.
//! - [`clock`]: [`FlightClock`], flight time set by the tick and read by mocap and events.
//! - [`radio`]: one worker task per dongle with a bounded queue of ticks, and the
//!   [`EmergencyStop`], which bypasses those queues.
//! - [`runtime`]: the [`Flight`] itself: mocap task, the fixed-rate tick (plan sampling,
//!   full-state setpoints, packed pose broadcasts), preflight, the safety detectors and
//!   responses, and the [`FlightReport`].
//! - [`record`]: the live recording: the tick hands plain records to a [`RecordSink`] and a
//!   recorder thread writes the MCAP file.
//! - [`sim_lab`]: the simulated lab ([`SimLab`]): simulated Crazyflies on simulated radios
//!   and a simulated mocap, with injectable faults.

pub mod clock;
pub mod config;
pub mod radio;
pub mod record;
pub mod runtime;
pub mod sim_lab;
pub mod state;

pub use clock::FlightClock;
pub use config::{LabConfig, Response};
pub use radio::EmergencyStop;
pub use record::{RecordSink, RecorderThread, RecordingSummary};
pub use runtime::{Flight, FlightError, FlightHandle, FlightReport, FlightSetup, Pace, Plant};
pub use sim_lab::{Fault, SimFaults, SimLab, SimLabParts, SimulatedFlight};
pub use state::{Event, EventKind, FlightState, Timeline};
