//! The control thread's update times (navigator + tracker per state), the
//! last 1 024 of them in a fixed ring, and their median and 99th percentile
//! for the `learning` telemetry. No allocation.

const N: usize = 1024;

/// The percentiles are selected again once this many updates came in since
/// the last selection (about 1 s of states at 125 Hz). Selecting over the
/// ring at every `learning` message (25 Hz) took about 4 % of air's CPU in
/// a lockstep lab flight, which runs on one CPU.
const REFRESH: usize = 128;

pub struct UpdateTimes {
    ring: [f32; N],
    len: usize,
    next: usize,
    /// (p50, p99) of the last selection, and the updates since it (`None`:
    /// none yet).
    selected: Option<(f64, f64)>,
    since: usize,
}

impl UpdateTimes {
    pub fn new() -> UpdateTimes {
        UpdateTimes { ring: [0.0; N], len: 0, next: 0, selected: None, since: 0 }
    }

    pub fn push(&mut self, us: f64) {
        self.ring[self.next] = us as f32;
        self.next = (self.next + 1) % N;
        self.len = (self.len + 1).min(N);
        self.since += 1;
    }

    /// (p50, p99) in µs of the last updates, at most [`REFRESH`] updates
    /// old; zeros before the first update.
    pub fn percentiles(&mut self) -> (f64, f64) {
        if self.len == 0 {
            return (0.0, 0.0);
        }
        match self.selected {
            Some(p) if self.since < REFRESH => p,
            _ => {
                let p = self.select();
                (self.selected, self.since) = (Some(p), 0);
                p
            }
        }
    }

    fn select(&self) -> (f64, f64) {
        let mut v = self.ring;
        let v = &mut v[..self.len];
        let at = |q: f64| ((self.len - 1) as f64 * q).round() as usize;
        let p50 = *v.select_nth_unstable_by(at(0.5), f32::total_cmp).1;
        let p99 = *v.select_nth_unstable_by(at(0.99), f32::total_cmp).1;
        (f64::from(p50), f64::from(p99))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_of_the_last_updates() {
        let mut t = UpdateTimes::new();
        assert_eq!(t.percentiles(), (0.0, 0.0));
        for k in 0..2000 {
            t.push(if k < 976 { 1000.0 } else { (k - 976) as f64 / 10.0 });
        }
        // The last 1 024: 0.0 … 102.3 µs.
        let (p50, p99) = t.percentiles();
        assert!((p50 - 51.2).abs() < 0.2 && (p99 - 101.3).abs() < 0.2, "{p50} {p99}");
    }

    #[test]
    fn percentiles_are_selected_again_after_refresh_updates() {
        let mut t = UpdateTimes::new();
        t.push(10.0);
        assert_eq!(t.percentiles(), (10.0, 10.0), "the first update is reported at once");
        for _ in 0..REFRESH - 1 {
            t.push(30.0);
        }
        assert_eq!(t.percentiles(), (10.0, 10.0), "kept until REFRESH new updates");
        t.push(30.0);
        assert_eq!(t.percentiles(), (30.0, 30.0), "then selected again");
    }
}
