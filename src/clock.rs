//! The station's clock, behind a trait so that tests and replays can drive
//! time themselves. Times are monotonic seconds from an arbitrary epoch,
//! never wall-clock time.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// A monotonic clock [s].
pub trait Clock: Send + Sync {
    /// Seconds since this clock's epoch; never decreases.
    fn now_s(&self) -> f64;
}

/// The machine's monotonic clock, counting from its creation.
#[derive(Debug, Clone, Copy)]
pub struct MonotonicClock {
    epoch: Instant,
}

impl MonotonicClock {
    /// A clock whose epoch is now.
    pub fn new() -> Self {
        Self {
            epoch: Instant::now(),
        }
    }
}

impl Default for MonotonicClock {
    fn default() -> Self {
        Self::new()
    }
}

impl Clock for MonotonicClock {
    fn now_s(&self) -> f64 {
        self.epoch.elapsed().as_secs_f64()
    }
}

/// A clock that moves only when told to (tests, replays). Clones share time.
#[derive(Debug, Clone, Default)]
pub struct ManualClock {
    now_ns: Arc<AtomicU64>,
}

impl ManualClock {
    /// A clock at 0 s.
    pub fn new() -> Self {
        Self::default()
    }
    /// Move time forward by `dt_s` [s] (negative or non-finite steps are ignored).
    pub fn advance(&self, dt_s: f64) {
        if dt_s.is_finite() && dt_s > 0.0 {
            self.now_ns
                .fetch_add((dt_s * 1e9).round() as u64, Ordering::SeqCst);
        }
    }
}

impl Clock for ManualClock {
    fn now_s(&self) -> f64 {
        self.now_ns.load(Ordering::SeqCst) as f64 * 1e-9
    }
}

/// Wall-clock time as nanoseconds since the Unix epoch (MCAP log times);
/// 0 if the system clock is before 1970.
pub fn unix_time_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn manual_clock_moves_only_forward_and_is_shared() {
        let c = ManualClock::new();
        let shared = c.clone();
        c.advance(0.25);
        c.advance(-1.0);
        c.advance(f64::NAN);
        assert!((shared.now_s() - 0.25).abs() < 1e-12);
    }

    #[test]
    fn monotonic_clock_never_decreases() {
        let c = MonotonicClock::new();
        let a = c.now_s();
        let b = c.now_s();
        assert!(b >= a && a >= 0.0);
    }
}
