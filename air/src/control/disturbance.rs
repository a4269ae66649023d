//! Horizontal disturbance estimate without a model: an extended-state
//! observer (ESO) on the measured velocity, the horizontal twin of the
//! hover-throttle estimate of [`super::thrust`].
//!
//! Per horizontal axis the vehicle obeys Newton's law with everything
//! unknown lumped into one acceleration d:
//!
//! `v̇ = c z_B,h + d`,
//!
//! where c is the commanded mass-normalised collective thrust and z_B,h the
//! horizontal part of the measured body z axis — both known without a
//! vehicle model (no mass, drag or wind). d holds the wind's drag, the drag
//! on the vehicle's own speed, a thrust-scale error (the part of c z_B,h the
//! vehicle does not produce) and any other slow force. The observer
//!
//! ```text
//! e  = v − v̂
//! v̂ ← v̂ + Δt (c z_B,h + d̂ + 2ω_o e)
//! d̂ ← d̂ + Δt (ω_o² e)
//! ```
//!
//! has both error poles at −ω_o; it integrates the velocity error instead of
//! differentiating the velocity, so measurement noise reaches d̂ through a
//! low-pass filter. The tracker subtracts d̂ from the learner's u, so the
//! plant the learner sees is the seed's double integrator (1) again, and a
//! steady wind leaves no steady error. The estimate's norm is bounded; it
//! runs only airborne (on the ground the contact force is no disturbance)
//! and holds its value otherwise.
//!
//! With `noise_adaptive`, ω_o follows the measured velocity noise, as a
//! steady-state Kalman filter's bandwidth follows (q/R)^(1/4): clean
//! velocity (mocap, the sim without noise) affords a fast observer whose
//! lag on the drag of the vehicle's own speed leaves the learner a plant
//! nearer the double integrator; noisy velocity a slow one that keeps the
//! noise out of u. The noise σ̂ is read from the first difference of the
//! innovation e (white noise doubles its variance there, while the smooth
//! part of e — attitude lag, a changing d — nearly cancels).

use super::params::DisturbanceParams;
use nalgebra::Vector2;
use rrtqx_common::geometry::Vec3;

/// The observer. Plain data.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DisturbanceObserver {
    params: DisturbanceParams,
    v_hat: Option<Vector2<f64>>,
    d_hat: Vector2<f64>,
    /// The horizontal specific force c z_B,h commanded for the interval that
    /// ends at the next measurement.
    force_h: Vector2<f64>,
    /// The last innovation, for the noise estimate's first difference.
    last_innovation: Option<Vector2<f64>>,
    /// σ̂², one velocity sample's noise variance per axis (m²/s²).
    noise_var: f64,
}

impl DisturbanceObserver {
    pub fn new(params: &DisturbanceParams) -> Self {
        Self {
            params: *params,
            v_hat: None,
            d_hat: Vector2::zeros(),
            force_h: Vector2::zeros(),
            last_innovation: None,
            noise_var: params.reference_noise_mps.powi(2),
        }
    }

    /// The observer's bandwidth ω_o now (rad/s).
    pub fn bandwidth(&self) -> f64 {
        let p = &self.params;
        if !p.noise_adaptive {
            return p.bandwidth_rad_s;
        }
        let ratio = p.reference_noise_mps / self.noise_var.sqrt().max(1e-9);
        (p.bandwidth_rad_s * ratio.sqrt()).clamp(p.min_bandwidth_rad_s, p.max_bandwidth_rad_s)
    }

    /// The velocity noise estimate σ̂ (m/s).
    pub fn noise(&self) -> f64 {
        self.noise_var.sqrt()
    }

    /// The estimate (world, m/s²; zero vertical component).
    pub fn estimate(&self) -> Vec3 {
        if self.params.enabled {
            Vec3::new(self.d_hat.x, self.d_hat.y, 0.0)
        } else {
            Vec3::zeros()
        }
    }

    /// Back to no estimate.
    pub fn reset(&mut self) {
        *self = Self::new(&self.params);
    }

    /// Forget the velocity history (a gap, an invalid state); keeps d̂ and
    /// the noise estimate.
    pub fn reset_history(&mut self) {
        self.v_hat = None;
        self.last_innovation = None;
    }

    /// One measurement: the time since the last one, the world velocity and
    /// altitude; `dt_ok` is the caller's Δt gate.
    pub fn observe(&mut self, dt: f64, v_world: &Vec3, altitude: f64, dt_ok: bool) {
        let p = self.params;
        let v = Vector2::new(v_world.x, v_world.y);
        let valid = p.enabled
            && dt_ok
            && dt > 0.0
            && v.iter().all(|x| x.is_finite())
            && altitude.is_finite()
            && altitude > p.min_altitude_m;
        if !valid {
            self.reset_history();
            return;
        }
        let Some(v_hat) = self.v_hat else {
            self.v_hat = Some(v);
            return;
        };
        let w = self.bandwidth();
        let e = v - v_hat;
        if let Some(last) = self.last_innovation {
            // var(e_k − e_{k−1}) ≈ 2σ² per axis, two axes pooled
            let sample = (e - last).norm_squared() / 4.0;
            let a = (dt / p.noise_time_s).min(1.0);
            if sample.is_finite() {
                self.noise_var += a * (sample - self.noise_var);
            }
        }
        self.last_innovation = e.iter().all(|x| x.is_finite()).then_some(e);
        let v_next = v_hat + (self.force_h + self.d_hat + e * (2.0 * w)) * dt;
        let mut d = self.d_hat + e * (w * w * dt);
        let n = d.norm();
        if n > p.max_accel {
            d *= p.max_accel / n;
        }
        if d.iter().all(|x| x.is_finite()) && v_next.iter().all(|x| x.is_finite()) {
            self.d_hat = d;
            self.v_hat = Some(v_next);
        } else {
            self.reset_history();
        }
    }

    /// The command just sent: collective c (m/s²) along the measured body z
    /// axis (world). Applies until the next measurement.
    pub fn command(&mut self, c: f64, z_b_world: &Vec3) {
        let f = Vector2::new(z_b_world.x, z_b_world.y) * c;
        self.force_h = if f.iter().all(|x| x.is_finite()) { f } else { Vector2::zeros() };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A point mass under the observer's compensation: v̇ = u − d̂ + d with a
    /// steady d; the estimate converges to d, and a step in d is followed
    /// with the observer's bandwidth.
    #[test]
    fn a_steady_force_is_estimated() {
        let params = DisturbanceParams { noise_adaptive: false, ..DisturbanceParams::default() };
        let mut obs = DisturbanceObserver::new(&params);
        let d_true = Vector2::new(1.2, -0.7);
        let (dt, mut v, mut p) = (0.008, Vector2::zeros(), Vector2::zeros());
        let mut t = 0.0;
        let mut after_step = None;
        for i in 0..2500 {
            t += dt;
            let d = if i < 1250 { d_true } else { d_true * 2.0 };
            obs.observe(dt, &Vec3::new(v.x, v.y, 0.0), 1.0, true);
            let est = obs.estimate();
            // PD on position, compensated by the estimate
            let u = -p * 2.0 - v * 3.0 - Vector2::new(est.x, est.y);
            obs.command(1.0, &Vec3::new(u.x, u.y, 1.0));
            v += (u + d) * dt;
            p += v * dt;
            if i == 1249 {
                assert!((Vector2::new(est.x, est.y) - d_true).norm() < 1e-3, "{est}");
                assert!(p.norm() < 1e-3, "no steady error: {p}");
            }
            if i >= 1250 && after_step.is_none() {
                let e = (Vector2::new(est.x, est.y) - d).norm() / d_true.norm();
                if e < 0.05 {
                    after_step = Some(t - 1250.0 * dt);
                }
            }
        }
        // two poles at −ω_o: within 5 % of the step after about 4.74 / ω_o
        // (1.2 s at 4 rad/s)
        let settle = after_step.expect("the step is followed");
        let expected = 4.74 / params.bandwidth_rad_s;
        assert!(settle < 1.35 * expected, "{settle} s against {expected} s");
        // never on the ground
        let mut ground = DisturbanceObserver::new(&params);
        for _ in 0..100 {
            ground.observe(dt, &Vec3::new(0.5, 0.0, 0.0), 0.0, true);
            ground.command(9.81, &Vec3::new(0.3, 0.0, 0.95));
        }
        assert_eq!(ground.estimate(), Vec3::zeros());
        let off = DisturbanceObserver::new(&DisturbanceParams { enabled: false, ..params });
        assert_eq!(off.estimate(), Vec3::zeros());
    }

    /// The bandwidth follows the velocity noise: a point mass held by a PD
    /// law against a drifting force, measured with white noise of σ. The
    /// noise estimate reads σ (the smooth force and the vehicle's motion
    /// do not inflate it), so a clean sensor gets the fastest observer and
    /// a noisy one a slower observer than the reference.
    #[test]
    fn the_bandwidth_follows_the_measured_noise() {
        use rand::{RngExt, SeedableRng};
        use rand_chacha::ChaCha8Rng;
        use rand_distr::StandardNormal;
        let params = DisturbanceParams::default();
        assert!(params.noise_adaptive, "the default adapts");
        let fly = |params: &DisturbanceParams, sigma: f64| {
            let mut obs = DisturbanceObserver::new(params);
            let mut rng = ChaCha8Rng::seed_from_u64(3);
            let (dt, mut v, mut p) = (0.008, Vector2::zeros(), Vector2::new(0.5, -0.3));
            for i in 0..2500 {
                let t = i as f64 * dt;
                let d = Vector2::new(0.8 * (0.7 * t).sin(), 0.4 + 0.3 * (0.3 * t).cos());
                let n =
                    Vector2::new(rng.sample::<f64, _>(StandardNormal), rng.sample(StandardNormal));
                let v_meas = v + n * sigma;
                obs.observe(dt, &Vec3::new(v_meas.x, v_meas.y, 0.0), 1.0, true);
                let est = obs.estimate();
                let u = -p * 2.0 - v_meas * 3.0 - Vector2::new(est.x, est.y);
                obs.command(1.0, &Vec3::new(u.x, u.y, 1.0));
                v += (u + d) * dt;
                p += v * dt;
            }
            (obs.noise(), obs.bandwidth())
        };
        let (clean, w_clean) = fly(&params, 0.0);
        assert!(clean < 1e-3, "no noise, σ̂ {clean}");
        assert_eq!(w_clean, params.max_bandwidth_rad_s);
        let (reference, w_reference) = fly(&params, params.reference_noise_mps);
        assert!((reference / params.reference_noise_mps - 1.0).abs() < 0.1, "σ̂ {reference}");
        assert!((w_reference / params.bandwidth_rad_s - 1.0).abs() < 0.05, "ω {w_reference}");
        let (noisy, w_noisy) = fly(&params, 0.03);
        assert!((noisy / 0.03 - 1.0).abs() < 0.1, "σ̂ {noisy}");
        assert!(w_noisy < 0.65 * params.bandwidth_rad_s, "ω {w_noisy}");
        // off: the configured bandwidth whatever the noise
        let fixed = DisturbanceParams { noise_adaptive: false, ..params };
        assert_eq!(fly(&fixed, 0.0).1, params.bandwidth_rad_s);
    }
}
