//! Link statistics per drone: totals since the first packet, and a sliding window over the last
//! packets for the ack rate, the mean retry count and a link-quality figure.
//!
//! The quality figure follows cflib's definition (`radiodriver.py`): the mean of
//! `10 − retries` over the last 100 transfers, times 10, so 100 is a clean link and every
//! hardware retransmission costs 10 points. One deviation: cflib counts a lost packet as
//! ARC retries (with the default ARC = 3 a dead link still reads 70), here a lost packet
//! counts 0, so a dead link reads 0. crazyflie-link-rs's "acked / sent per second" is the
//! [`LinkStats::ack_rate`] here, over a packet-count window rather than a time window so that
//! it is deterministic under simulation.

use std::collections::VecDeque;

/// cflib's window: the last 100 transfers.
pub const DEFAULT_WINDOW: usize = 100;

/// A snapshot of one drone's link.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkStats {
    /// Radio transfers attempted (every resend and handshake packet counts).
    pub sent: u64,
    /// Transfers the drone acked.
    pub acked: u64,
    /// Hardware retransmissions summed over acked transfers.
    pub retries: u64,
    /// Acked transfers whose ack carried downlink data the link accepted.
    pub downlink: u64,
    /// Downlink payloads dropped as safelink duplicates.
    pub duplicates_dropped: u64,
    /// Transfers in the window (≤ its size).
    pub window: usize,
    /// Acked fraction of the window, 0..=1 (1 when the window is empty).
    pub ack_rate: f64,
    /// Mean hardware retries of the acked transfers in the window.
    pub mean_retries: f64,
    /// cflib's link quality over the window, 0..=100 (see the module doc).
    pub quality: f64,
}

/// Running statistics of one drone's link.
#[derive(Debug, Clone)]
pub struct StatsWindow {
    capacity: usize,
    /// Per transfer in the window: `Some(retries)` when acked, `None` when lost.
    recent: VecDeque<Option<u8>>,
    window_acked: usize,
    window_retries: u64,
    window_quality: u64,
    sent: u64,
    acked: u64,
    retries: u64,
    downlink: u64,
    duplicates_dropped: u64,
}

impl Default for StatsWindow {
    fn default() -> Self {
        Self::new(DEFAULT_WINDOW)
    }
}

impl StatsWindow {
    /// Statistics over a window of the last `capacity` transfers (at least 1).
    pub fn new(capacity: usize) -> Self {
        let capacity = capacity.max(1);
        Self {
            capacity,
            recent: VecDeque::with_capacity(capacity),
            window_acked: 0,
            window_retries: 0,
            window_quality: 0,
            sent: 0,
            acked: 0,
            retries: 0,
            downlink: 0,
            duplicates_dropped: 0,
        }
    }

    fn quality_term(entry: Option<u8>) -> u64 {
        entry.map_or(0, |retries| 10u64.saturating_sub(u64::from(retries)))
    }

    /// Records one transfer: acked after `retries` retransmissions, or lost.
    pub fn record(&mut self, acked: Option<u8>) {
        if self.recent.len() == self.capacity
            && let Some(old) = self.recent.pop_front()
        {
            if let Some(retries) = old {
                self.window_acked -= 1;
                self.window_retries -= u64::from(retries);
            }
            self.window_quality -= Self::quality_term(old);
        }
        self.recent.push_back(acked);
        self.window_quality += Self::quality_term(acked);
        self.sent += 1;
        if let Some(retries) = acked {
            self.window_acked += 1;
            self.window_retries += u64::from(retries);
            self.acked += 1;
            self.retries += u64::from(retries);
        }
    }

    /// Records that an ack carried downlink data the link accepted.
    pub fn record_downlink(&mut self) {
        self.downlink += 1;
    }

    /// Records a downlink payload dropped as a safelink duplicate.
    pub fn record_duplicate(&mut self) {
        self.duplicates_dropped += 1;
    }

    pub fn snapshot(&self) -> LinkStats {
        let window = self.recent.len();
        let (ack_rate, quality) = if window == 0 {
            (1.0, 100.0)
        } else {
            (
                self.window_acked as f64 / window as f64,
                self.window_quality as f64 / window as f64 * 10.0,
            )
        };
        let mean_retries = if self.window_acked == 0 {
            0.0
        } else {
            self.window_retries as f64 / self.window_acked as f64
        };
        LinkStats {
            sent: self.sent,
            acked: self.acked,
            retries: self.retries,
            downlink: self.downlink,
            duplicates_dropped: self.duplicates_dropped,
            window,
            ack_rate,
            mean_retries,
            quality,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clean_link_is_full_quality() {
        let mut w = StatsWindow::new(10);
        for _ in 0..25 {
            w.record(Some(0));
        }
        let s = w.snapshot();
        assert_eq!((s.sent, s.acked, s.window), (25, 25, 10));
        assert_eq!(s.ack_rate, 1.0);
        assert_eq!(s.quality, 100.0);
    }

    #[test]
    fn window_forgets_old_losses() {
        let mut w = StatsWindow::new(4);
        for _ in 0..4 {
            w.record(None);
        }
        assert_eq!(w.snapshot().ack_rate, 0.0);
        assert_eq!(w.snapshot().quality, 0.0);
        w.record(Some(2));
        w.record(Some(4));
        let s = w.snapshot();
        assert_eq!(s.ack_rate, 0.5);
        assert_eq!(s.mean_retries, 3.0);
        // (0 + 0 + 8 + 6) / 4 * 10
        assert_eq!(s.quality, 35.0);
        assert_eq!((s.sent, s.acked, s.retries), (6, 2, 6));
    }

    #[test]
    fn many_retries_floor_at_zero() {
        let mut w = StatsWindow::new(2);
        w.record(Some(15));
        w.record(Some(15));
        assert_eq!(w.snapshot().quality, 0.0);
    }
}
