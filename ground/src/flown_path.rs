//! The flown path by the vehicle's clock: each state's stamp with the
//! length flown up to it, so a script's path length counts exactly the
//! states stamped within the script, whenever ground reads it (states keep
//! arriving while a run winds down, and how many have arrived by then is
//! the machine's pace, not the flight's).

/// (stamp, length flown up to that state) for every state since the last
/// [`FlownPath::keep_from`].
#[derive(Debug, Default)]
pub struct FlownPath {
    samples: Vec<(f64, f64)>,
}

impl FlownPath {
    /// A state stamped `stamp_s`, `step_m` from the one before (0 when the
    /// vehicle was not flying).
    pub fn push(&mut self, stamp_s: f64, step_m: f64) {
        let flown = self.samples.last().map_or(0.0, |s| s.1);
        self.samples.push((stamp_s, flown + step_m));
    }

    /// The length flown up to the last state stamped at or before `t_s`
    /// (up to the first state kept, for a time before it).
    fn at(&self, t_s: f64) -> f64 {
        let first = self.samples.first().map_or(0.0, |s| s.1);
        self.samples.iter().rev().find(|s| s.0 <= t_s).map_or(first, |s| s.1)
    }

    /// The length flown between the states stamped `t0_s` and `t1_s`.
    pub fn between(&self, t0_s: f64, t1_s: f64) -> f64 {
        (self.at(t1_s) - self.at(t0_s)).max(0.0)
    }

    /// Forget the states before `t0_s`, but the last one at or before it
    /// (a soak flies many scripts on one monitor).
    pub fn keep_from(&mut self, t0_s: f64) {
        let before = self.samples.iter().take_while(|s| s.0 <= t0_s).count();
        if before > 1 {
            self.samples.drain(..before - 1);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_only_the_states_stamped_within_the_window_whenever_it_is_read() {
        let mut p = FlownPath::default();
        for i in 0..10 {
            p.push(i as f64, if i == 0 { 0.0 } else { 1.0 });
        }
        assert_eq!(p.between(2.0, 5.0), 3.0);
        // States that arrive later do not change it.
        p.push(10.0, 1.0);
        p.push(11.0, 1.0);
        assert_eq!(p.between(2.0, 5.0), 3.0);
        assert_eq!(p.between(2.5, 5.5), 3.0, "the last state at or before each end");
        p.keep_from(4.0);
        assert_eq!(p.between(4.0, 11.0), 7.0);
        assert_eq!(p.between(0.0, 4.0), 0.0, "forgotten before the kept state");
    }
}
