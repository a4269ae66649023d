//! Lockstep over MAVLink: the states come by UDP, the tracked obstacles by
//! Zenoh, so a tracked obstacle sensed before a state could arrive after it
//! — at a different state on every run. `rrtqx-sim` puts each step's tracked
//! obstacles on Zenoh before that step's judge view (`vehicle/state`, same
//! priority, in order), and only then sends the step's ODOMETRY. So once
//! the judge view of a step has arrived, every tracked obstacle sensed
//! before it is in. A MAVLink state waits until its step's judge view is in.
//!
//! The two streams' stamps differ by the sim's sensing latency, which air
//! does not know: the judge view is stamped when it was true, the ODOMETRY
//! when it was sent. Both repeat their first step until air answers it, so
//! the first stamp of each is the same step, and their difference is the
//! offset from then on. Pairing by stamp (not by counting) keeps a view
//! that came late, after its wait was given up, from putting every later
//! pair out of step.

/// Two stamps this close (s) are the same step: far below a state period
/// (8 ms), far above the ODOMETRY's microsecond rounding.
const SAME_STEP_S: f64 = 1e-3;

/// Waits given up in a row after which the gate stops waiting: the judge
/// views no longer come (a lost Zenoh link), and every state would wait.
const GIVE_UP_FOR_GOOD: u64 = 3;

#[derive(Clone, Debug, Default)]
pub struct SensingGate {
    /// The first stamp of each stream: (ODOMETRY, judge view).
    first: (Option<f64>, Option<f64>),
    /// The latest judge view's stamp.
    judged_s: Option<f64>,
    /// The state waiting for its view (its ODOMETRY stamp).
    flying_s: Option<f64>,
    /// States that had to wait for their step's judge view.
    pub waits: u64,
    /// Waits given up (the judge view did not come in time).
    pub gave_up: u64,
    given_up_in_a_row: u64,
}

impl SensingGate {
    /// The judge view of a step arrived (Zenoh).
    pub fn on_judged(&mut self, stamp_s: f64) {
        self.first.1.get_or_insert(stamp_s);
        self.judged_s = Some(self.judged_s.map_or(stamp_s, |s| s.max(stamp_s)));
    }

    /// A vehicle state to fly (MAVLink): must it wait for its judge view?
    pub fn on_state(&mut self, stamp_s: f64) -> bool {
        self.first.0.get_or_insert(stamp_s);
        self.flying_s = Some(stamp_s);
        let behind = self.behind();
        self.waits += u64::from(behind);
        if !behind {
            self.in_step();
        }
        behind
    }

    /// The judge view of the state being flown is not in yet.
    pub fn behind(&self) -> bool {
        if self.given_up_in_a_row >= GIVE_UP_FOR_GOOD {
            return false;
        }
        let Some(flying_s) = self.flying_s else { return false };
        match (self.first, self.judged_s) {
            ((Some(first_flown), Some(first_judged)), Some(judged_s)) => {
                judged_s - first_judged < flying_s - first_flown - SAME_STEP_S
            }
            _ => true,
        }
    }

    /// Has any judge view come? Until one has, the streams are not paired.
    pub fn has_views(&self) -> bool {
        self.first.1.is_some()
    }

    /// The wait was given up: fly the state without its view. Returns
    /// whether the gate now stops waiting for good: after a few in a row,
    /// or at once before any view came (the first pair would not be the
    /// same step once the sim's clock runs).
    pub fn give_up(&mut self) -> bool {
        self.gave_up += 1;
        self.given_up_in_a_row += 1;
        if !self.has_views() {
            self.given_up_in_a_row = GIVE_UP_FOR_GOOD;
        }
        self.given_up_in_a_row >= GIVE_UP_FOR_GOOD
    }

    /// The state's view came: the next give-up starts a new count.
    pub fn in_step(&mut self) {
        self.given_up_in_a_row = 0;
    }

    /// A new vehicle stream (a restarted simulator): start over.
    pub fn reset(&mut self) {
        *self = SensingGate { waits: self.waits, gave_up: self.gave_up, ..Default::default() };
    }
}

#[cfg(test)]
mod tests {
    use super::SensingGate;

    const LATENCY_S: f64 = 0.05;

    #[test]
    fn a_state_waits_until_its_steps_judge_view_is_in() {
        let mut g = SensingGate::default();
        // The sim repeats its first state until answered: both streams.
        g.on_judged(-LATENCY_S);
        g.on_judged(-LATENCY_S);
        assert!(!g.on_state(0.0));
        assert!(!g.on_state(0.0));
        // Step 2: the state came first.
        assert!(g.on_state(0.008));
        g.on_judged(0.008 - LATENCY_S);
        assert!(!g.behind());
        // Step 3: the judge view came first.
        g.on_judged(0.016 - LATENCY_S);
        assert!(!g.on_state(0.016));
        assert_eq!(g.waits, 1);
    }

    #[test]
    fn the_first_state_waits_for_the_first_view() {
        let mut g = SensingGate::default();
        assert!(g.on_state(0.0), "no view yet");
        g.on_judged(-LATENCY_S);
        assert!(!g.behind());
        // No view at all: given up once, for good.
        let mut g = SensingGate::default();
        assert!(g.on_state(0.0));
        assert!(g.give_up());
        assert!(!g.on_state(0.008));
    }

    #[test]
    fn a_view_that_comes_after_its_wait_was_given_up_puts_nothing_out_of_step() {
        let mut g = SensingGate::default();
        g.on_judged(-LATENCY_S);
        assert!(!g.on_state(0.0));
        assert!(g.on_state(0.008));
        assert!(!g.give_up(), "one give-up is not for good");
        // The late view, then the next state before its own view.
        g.on_judged(0.008 - LATENCY_S);
        assert!(g.on_state(0.016), "the next state still waits for its own view");
        g.on_judged(0.016 - LATENCY_S);
        assert!(!g.behind());
        assert_eq!((g.waits, g.gave_up), (2, 1));
    }

    #[test]
    fn views_that_stop_coming_stop_the_waiting_after_three_give_ups() {
        let mut g = SensingGate::default();
        g.on_judged(-LATENCY_S);
        assert!(!g.on_state(0.0));
        for k in 1..=3 {
            assert!(g.on_state(0.008 * k as f64));
            assert_eq!(g.give_up(), k == 3);
        }
        assert!(!g.on_state(0.032), "no longer waiting");
    }
}
