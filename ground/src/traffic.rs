//! A flight's link traffic, counted so that a lockstep run counts the same
//! bytes on any machine: by the vehicle's clock, not by when they arrived.
//!
//! - A window opens at the script's first status, stamped `t0`; what it
//!   counts is every payload stamped after `t0` (and every unstamped one
//!   arriving after the window opened). Everything stamped `t0` or earlier
//!   went out before ground released the first status, so whether it was
//!   seen depends on when ground connected and on how Zenoh ordered the
//!   keys of that one cycle: it is left out on every run.
//! - A payload identical to its key's previous one is a repeat, not flight
//!   traffic: a lockstep state re-sent after its answer seemed lost, air's
//!   answer to it, a status said again because ground asked. How often
//!   those happen depends on how loaded the machine is.

use std::collections::hash_map::DefaultHasher;
use std::collections::{BTreeMap, HashMap};
use std::hash::{Hash, Hasher};

#[derive(Default)]
pub struct Traffic {
    /// Counted bytes per key.
    by_key: BTreeMap<String, u64>,
    /// The stamp a payload must be later than to count; None: not counting.
    after_s: Option<f64>,
    /// A hash of each key's previous payload, to tell a repeat.
    previous: HashMap<String, u64>,
}

impl Traffic {
    /// Count from now on what is stamped after `t0_s`, from zero.
    pub fn restart(&mut self, t0_s: f64) {
        self.by_key.clear();
        self.after_s = Some(t0_s);
    }

    /// A payload on `key`, with its vehicle-clock stamp if it has one.
    pub fn on_payload(&mut self, key: &str, payload: &[u8], stamp_s: Option<f64>) {
        let mut h = DefaultHasher::new();
        payload.hash(&mut h);
        let hash = h.finish();
        let repeat = self.previous.insert(key.to_string(), hash) == Some(hash);
        let Some(after_s) = self.after_s else { return };
        if repeat || stamp_s.is_some_and(|t| t <= after_s) {
            return;
        }
        *self.by_key.entry(key.to_string()).or_default() += payload.len() as u64;
    }

    pub fn by_key(&self) -> &BTreeMap<String, u64> {
        &self.by_key
    }

    pub fn total(&self) -> u64 {
        self.by_key.values().sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nothing_counts_before_the_window_opens() {
        let mut t = Traffic::default();
        t.on_payload("a", &[1, 2, 3], Some(5.0));
        t.on_payload("b", &[1], None);
        assert_eq!(t.total(), 0);
    }

    #[test]
    fn only_what_is_stamped_after_the_first_status_counts() {
        let mut t = Traffic::default();
        t.restart(1.0);
        // The first status's own cycle, arriving late: left out.
        t.on_payload("map", &[9; 40], Some(1.0));
        t.on_payload("old", &[7; 10], Some(0.5));
        t.on_payload("status", &[1; 20], Some(1.04));
        t.on_payload("command", &[3; 5], None);
        assert_eq!(t.total(), 25);
        assert_eq!(t.by_key()["status"], 20);
        assert_eq!(t.by_key()["command"], 5);
    }

    #[test]
    fn a_repeated_payload_is_not_traffic_but_a_new_one_is() {
        let mut t = Traffic::default();
        t.restart(0.0);
        t.on_payload("state", &[1, 2], Some(0.1));
        t.on_payload("state", &[1, 2], Some(0.1));
        t.on_payload("setpoint", &[4, 2], Some(0.1));
        t.on_payload("state", &[1, 3], Some(0.2));
        t.on_payload("state", &[1, 2], Some(0.1));
        assert_eq!(t.by_key()["state"], 6, "a repeat counts once; an older one seen again counts");
        assert_eq!(t.by_key()["setpoint"], 2);
    }

    #[test]
    fn a_restart_counts_from_zero_and_still_knows_the_last_payloads() {
        let mut t = Traffic::default();
        t.restart(0.0);
        t.on_payload("status", &[5; 8], Some(1.0));
        t.restart(1.0);
        assert_eq!(t.total(), 0);
        t.on_payload("status", &[5; 8], Some(1.0));
        t.on_payload("status", &[6; 8], Some(1.1));
        assert_eq!(t.total(), 8);
    }
}
