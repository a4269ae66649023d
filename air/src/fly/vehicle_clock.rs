//! The vehicle's clock as air knows it: the `stamp_s` of the last vehicle
//! state, shared between threads. Every message air publishes is stamped
//! with it, so telemetry lines up with the vehicle's time (sim time in a
//! simulation, in lockstep or not).

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

#[derive(Clone, Default)]
pub struct VehicleClock(Arc<AtomicU64>);

impl VehicleClock {
    /// Seconds of the last vehicle state (0 before the first).
    pub fn now_s(&self) -> f64 {
        f64::from_bits(self.0.load(Ordering::SeqCst))
    }
    pub fn set(&self, stamp_s: f64) {
        self.0.store(stamp_s.to_bits(), Ordering::SeqCst);
    }
}

#[cfg(test)]
mod tests {
    use super::VehicleClock;

    #[test]
    fn clones_share_one_clock() {
        let clock = VehicleClock::default();
        assert_eq!(clock.now_s(), 0.0);
        let other = clock.clone();
        other.set(12.504);
        assert_eq!(clock.now_s(), 12.504);
    }
}
