//! The control thread's update times (navigator + tracker per state), the
//! last 1 024 of them in a fixed ring, and their median and 99th percentile
//! for the `learning` telemetry. No allocation.

const N: usize = 1024;

pub struct UpdateTimes {
    ring: [f32; N],
    len: usize,
    next: usize,
}

impl UpdateTimes {
    pub fn new() -> UpdateTimes {
        UpdateTimes { ring: [0.0; N], len: 0, next: 0 }
    }

    pub fn push(&mut self, us: f64) {
        self.ring[self.next] = us as f32;
        self.next = (self.next + 1) % N;
        self.len = (self.len + 1).min(N);
    }

    /// (p50, p99) in µs; zeros before the first update.
    pub fn percentiles(&self) -> (f64, f64) {
        if self.len == 0 {
            return (0.0, 0.0);
        }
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
}
