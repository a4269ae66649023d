//! Throttle → force: the thrust curve, the battery that sags over armed time,
//! and the first-order lag of the rotors.
//!
//! The curve is PX4's thrust model (`THR_MDL_FAC`):
//! `f(u) = F_max · b · ((1 − k)·u + k·u²)` for normalised throttle u ∈ [0, 1],
//! battery fraction b ∈ (0, 1] and mix k ∈ [0, 1] (k = 1: force ∝ rotor speed²
//! with speed ∝ throttle; k = 0: linear). F_max is sized so the hover throttle
//! is 0.5 at full battery.

use crate::params::BatteryParams;

/// Normalised throttle → collective force at full battery.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ThrustCurve {
    /// Collective force at throttle 1 and full battery (N).
    pub max_force_n: f64,
    /// Quadratic share k of the curve, in [0, 1].
    pub quad_mix: f64,
}

impl ThrustCurve {
    /// PX4's typical `THR_MDL_FAC` for small quadrotors.
    pub const DEFAULT_QUAD_MIX: f64 = 0.3;

    /// The curve with mix `quad_mix` whose force at `hover_throttle` (full
    /// battery) equals `weight_n`.
    pub fn sized_for_hover(weight_n: f64, hover_throttle: f64, quad_mix: f64) -> ThrustCurve {
        let shape = (1.0 - quad_mix) * hover_throttle + quad_mix * hover_throttle * hover_throttle;
        ThrustCurve { max_force_n: weight_n / shape, quad_mix }
    }

    /// The curve's shape s(u) ∈ [0, 1] (throttle clamped to [0, 1]).
    pub fn shape(&self, throttle: f64) -> f64 {
        let u = throttle.clamp(0.0, 1.0);
        (1.0 - self.quad_mix) * u + self.quad_mix * u * u
    }

    /// Collective force (N) at `throttle` with `battery_fraction` of full thrust.
    pub fn force_n(&self, throttle: f64, battery_fraction: f64) -> f64 {
        self.max_force_n * battery_fraction * self.shape(throttle)
    }

    /// Largest force available at `battery_fraction` (N).
    pub fn max_available_n(&self, battery_fraction: f64) -> f64 {
        self.max_force_n * battery_fraction
    }

    /// The throttle that produces `force_n` at `battery_fraction`, clamped to
    /// [0, 1] (the exact inverse of [`force_n`](Self::force_n) inside the range).
    pub fn throttle_for_force(&self, force_n: f64, battery_fraction: f64) -> f64 {
        let avail = self.max_available_n(battery_fraction);
        if avail.is_nan() || force_n.is_nan() || avail <= 0.0 || force_n <= 0.0 {
            return 0.0;
        }
        let c = force_n / avail;
        if c >= 1.0 {
            return 1.0;
        }
        let k = self.quad_mix;
        let u = if k < 1e-9 {
            c
        } else {
            // k u² + (1 − k) u − c = 0, positive root, in the cancellation-free form.
            2.0 * c / ((1.0 - k) + ((1.0 - k) * (1.0 - k) + 4.0 * k * c).sqrt())
        };
        u.clamp(0.0, 1.0)
    }
}

/// The battery: available thrust fraction as a function of armed time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Battery {
    pub params: BatteryParams,
    /// Time spent armed so far (s): motors spinning draw the pack down.
    pub armed_time_s: f64,
}

impl Battery {
    pub fn new(params: BatteryParams) -> Battery {
        Battery { params, armed_time_s: 0.0 }
    }

    /// Fraction of full thrust available now, in [min_fraction, 1].
    pub fn fraction(&self) -> f64 {
        let f = 1.0 - self.params.sag_per_min * self.armed_time_s / 60.0;
        f.clamp(self.params.min_fraction.min(1.0), 1.0)
    }

    /// Account `dt_s` of armed time.
    pub fn drain(&mut self, dt_s: f64) {
        self.armed_time_s += dt_s;
    }
}

/// First-order lag of the four rotors on their commanded forces (rotor
/// speed does not change at once), discretised exactly for a command held
/// over the step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotorLag {
    /// Time constant (s); 0 = the rotors follow the command at once.
    pub tau_s: f64,
    /// What each rotor pushes now (N).
    pub rotor_forces_n: [f64; 4],
}

impl MotorLag {
    pub fn new(tau_s: f64) -> MotorLag {
        MotorLag { tau_s, rotor_forces_n: [0.0; 4] }
    }

    /// Move the rotor forces towards `command_n` over `dt_s`.
    pub fn update(&mut self, command_n: &[f64; 4], dt_s: f64) -> [f64; 4] {
        let alpha = if self.tau_s > 0.0 { 1.0 - (-dt_s / self.tau_s).exp() } else { 1.0 };
        for (f, c) in self.rotor_forces_n.iter_mut().zip(command_n) {
            *f += alpha * (c - *f);
        }
        self.rotor_forces_n
    }

    /// Motors stopped at once (kill, disarm).
    pub fn stop(&mut self) {
        self.rotor_forces_n = [0.0; 4];
    }

    /// Rotors already spinning at `forces_n` (tests, starting airborne).
    pub fn prime(&mut self, forces_n: [f64; 4]) {
        self.rotor_forces_n = forces_n;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hover_throttle_is_half_at_full_battery() {
        let c = ThrustCurve::sized_for_hover(7.0, 0.5, 0.3);
        assert!((c.force_n(0.5, 1.0) - 7.0).abs() < 1e-12);
        assert!((c.throttle_for_force(7.0, 1.0) - 0.5).abs() < 1e-12);
        assert_eq!(c.force_n(0.0, 1.0), 0.0);
        assert!((c.force_n(1.0, 1.0) - c.max_force_n).abs() < 1e-12);
    }

    #[test]
    fn inverse_round_trips_and_clamps() {
        for k in [0.0, 0.3, 1.0] {
            let c = ThrustCurve { max_force_n: 20.0, quad_mix: k };
            for i in 0..=100 {
                let u = i as f64 / 100.0;
                let f = c.force_n(u, 0.8);
                assert!((c.throttle_for_force(f, 0.8) - u).abs() < 1e-9, "k {k} u {u}");
            }
            assert_eq!(c.throttle_for_force(100.0, 1.0), 1.0);
            assert_eq!(c.throttle_for_force(-1.0, 1.0), 0.0);
        }
    }

    #[test]
    fn battery_sags_linearly_to_its_floor() {
        let mut b = Battery::new(BatteryParams { sag_per_min: 0.1, min_fraction: 0.6 });
        assert_eq!(b.fraction(), 1.0);
        b.drain(60.0);
        assert!((b.fraction() - 0.9).abs() < 1e-12);
        b.drain(600.0);
        assert_eq!(b.fraction(), 0.6);
    }

    #[test]
    fn motor_lag_reaches_63_percent_after_one_tau() {
        let mut m = MotorLag::new(0.02);
        for _ in 0..20 {
            m.update(&[2.5; 4], 0.001);
        }
        for f in m.rotor_forces_n {
            assert!((f - 2.5 * (1.0 - (-1.0f64).exp())).abs() < 1e-9);
        }
    }
}
