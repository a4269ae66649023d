//! Lockstep over MAVLink: the states come by UDP, the tracked obstacles by
//! Zenoh, so a tracked obstacle sensed before a state could arrive after it
//! — at a different state on every run. `rrtqx-sim` puts each step's tracked
//! obstacles on Zenoh before that step's judge view (`vehicle/state`, same
//! priority, in order), and only then sends the step's ODOMETRY. So once
//! the judge view of a step has arrived, every tracked obstacle sensed
//! before it is in. The gate pairs the two streams step by step: the n-th
//! distinct stamp of one with the n-th of the other (their stamps differ by
//! the sim's sensing latency, which air does not know). A MAVLink state
//! waits until its step's judge view is in.

/// Counts the distinct stamps of a stream (a lockstep sim repeats a state
/// until it is answered).
#[derive(Clone, Copy, Debug, Default)]
struct DistinctStamps {
    last_s: Option<f64>,
    count: u64,
}

impl DistinctStamps {
    fn push(&mut self, stamp_s: f64) {
        if self.last_s != Some(stamp_s) {
            self.last_s = Some(stamp_s);
            self.count += 1;
        }
    }
}

#[derive(Clone, Debug, Default)]
pub struct SensingGate {
    judged: DistinctStamps,
    flown: DistinctStamps,
    /// States that had to wait for their step's judge view.
    pub waits: u64,
    /// Waits given up (the judge view never came): the streams were paired
    /// again from that state on.
    pub gave_up: u64,
}

impl SensingGate {
    /// The judge view of a step arrived (Zenoh).
    pub fn on_judged(&mut self, stamp_s: f64) {
        self.judged.push(stamp_s);
    }

    /// A vehicle state to fly (MAVLink): must it wait for its judge view?
    pub fn on_state(&mut self, stamp_s: f64) -> bool {
        self.flown.push(stamp_s);
        let behind = self.behind();
        self.waits += u64::from(behind);
        behind
    }

    /// The judge view of the last state is not in yet.
    pub fn behind(&self) -> bool {
        self.judged.count < self.flown.count
    }

    /// The wait was given up: pair the streams again from here.
    pub fn give_up(&mut self) {
        self.gave_up += 1;
        self.judged.count = self.flown.count;
    }

    /// A new vehicle stream (a restarted simulator): start over.
    pub fn reset(&mut self) {
        *self = SensingGate { waits: self.waits, gave_up: self.gave_up, ..Default::default() };
    }
}

#[cfg(test)]
mod tests {
    use super::SensingGate;

    #[test]
    fn a_state_waits_until_its_steps_judge_view_is_in() {
        let mut g = SensingGate::default();
        // The sim repeats its first state until answered: both streams.
        g.on_judged(-0.05);
        g.on_judged(-0.05);
        assert!(!g.on_state(0.0));
        assert!(!g.on_state(0.0));
        // Step 2: the state came first.
        assert!(g.on_state(0.008));
        g.on_judged(-0.042);
        assert!(!g.behind());
        // Step 3: the judge view came first.
        g.on_judged(-0.034);
        assert!(!g.on_state(0.016));
        assert_eq!(g.waits, 1);
    }

    #[test]
    fn a_lost_judge_view_costs_one_wait_not_every_one_after() {
        let mut g = SensingGate::default();
        g.on_judged(0.0);
        assert!(!g.on_state(0.0));
        assert!(g.on_state(0.008));
        g.give_up();
        g.on_judged(0.016);
        assert!(!g.on_state(0.016));
        assert_eq!((g.waits, g.gave_up), (1, 1));
    }
}
