//! Injected time. Cores never read the wall clock: nodes hand them a [`Clock`] (ROS time, sim time
//! from `/clock`, or a [`ManualClock`] in tests), so replays and tests are reproducible.

use std::sync::atomic::{AtomicI64, Ordering};
use std::sync::Arc;

use serde::{Deserialize, Serialize};

/// A point in time, nanoseconds since an epoch chosen by the clock (ROS time: the Unix epoch).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize, Deserialize)]
pub struct Stamp {
    /// Nanoseconds since the clock's epoch.
    pub nanos: i64,
}

impl Stamp {
    /// A stamp from seconds.
    pub fn from_secs_f64(secs: f64) -> Self {
        Self { nanos: (secs * 1e9).round() as i64 }
    }

    /// A stamp from ROS's (sec, nsec) pair.
    pub fn from_sec_nsec(sec: i64, nsec: i64) -> Self {
        Self { nanos: sec * 1_000_000_000 + nsec }
    }

    /// The stamp in seconds.
    pub fn as_secs_f64(self) -> f64 {
        self.nanos as f64 * 1e-9
    }

    /// Seconds from `earlier` to `self` (negative if `earlier` is later).
    pub fn secs_since(self, earlier: Stamp) -> f64 {
        (self.nanos - earlier.nanos) as f64 * 1e-9
    }

    /// This stamp moved by `secs` seconds.
    pub fn plus_secs(self, secs: f64) -> Stamp {
        Stamp { nanos: self.nanos + (secs * 1e9).round() as i64 }
    }
}

/// A source of the current time.
pub trait Clock: Send + Sync {
    /// The current time.
    fn now(&self) -> Stamp;
}

/// A clock that only moves when told to; cheap to clone, clones share the same time.
#[derive(Debug, Clone, Default)]
pub struct ManualClock {
    nanos: Arc<AtomicI64>,
}

impl ManualClock {
    /// A clock standing at `start`.
    pub fn new(start: Stamp) -> Self {
        Self { nanos: Arc::new(AtomicI64::new(start.nanos)) }
    }

    /// Sets the time.
    pub fn set(&self, stamp: Stamp) {
        self.nanos.store(stamp.nanos, Ordering::SeqCst);
    }

    /// Moves the time forward by `secs` seconds.
    pub fn advance_secs(&self, secs: f64) {
        self.nanos.fetch_add((secs * 1e9).round() as i64, Ordering::SeqCst);
    }
}

impl Clock for ManualClock {
    fn now(&self) -> Stamp {
        Stamp { nanos: self.nanos.load(Ordering::SeqCst) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn manual_clock_clones_share_time() {
        let clock = ManualClock::new(Stamp::from_sec_nsec(10, 5));
        let other = clock.clone();
        clock.advance_secs(1.5);
        assert_eq!(other.now(), Stamp::from_sec_nsec(11, 500_000_005));
        assert!((other.now().secs_since(Stamp::from_secs_f64(10.0)) - 1.500_000_005).abs() < 1e-9);
    }
}
