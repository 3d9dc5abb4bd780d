//! Flight time: one clock that the tick sets, read by everything else (the mocap task stamps
//! poses with it, events carry it). Under simulation the tick advances it by exactly one
//! period per tick, so a whole flight runs as fast as the machine allows, and the same
//! inputs give the same timeline; against hardware the tick paces itself on real time and
//! the clock reads the same as the wall clock since the start.

use std::sync::Arc;
use std::time::Duration;

use mocap::source::{BoxFuture, Clock};
use tokio::sync::watch;

/// The flight's clock, set by the tick; implements the mocap crate's [`Clock`] so that pose
/// sources stamp and age frames on it.
#[derive(Debug)]
pub struct FlightClock {
    now: watch::Sender<Duration>,
    unix_epoch_ns: u64,
}

impl FlightClock {
    /// A clock at zero whose wall time starts now.
    pub fn new() -> Arc<Self> {
        Arc::new(Self {
            now: watch::Sender::new(Duration::ZERO),
            unix_epoch_ns: mocap::source::unix_now_ns(),
        })
    }

    /// Wall time of flight time zero, Unix ns.
    pub fn unix_epoch_ns(&self) -> u64 {
        self.unix_epoch_ns
    }

    /// Moves the clock to `t` (never backwards).
    pub fn set(&self, t: Duration) {
        self.now.send_if_modified(|now| {
            if t > *now {
                *now = t;
                true
            } else {
                false
            }
        });
    }
}

impl Clock for FlightClock {
    fn now(&self) -> Duration {
        *self.now.borrow()
    }

    fn unix_time_ns(&self) -> u64 {
        let ns = u64::try_from(self.now().as_nanos()).unwrap_or(u64::MAX);
        self.unix_epoch_ns.saturating_add(ns)
    }

    fn sleep_until(&self, deadline: Duration) -> BoxFuture<'_, ()> {
        let mut rx = self.now.subscribe();
        Box::pin(async move {
            // Ends early only if the clock is dropped, which ends the flight anyway.
            let _ = rx.wait_for(|now| *now >= deadline).await;
        })
    }
}
