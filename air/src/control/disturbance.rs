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
}

impl DisturbanceObserver {
    pub fn new(params: &DisturbanceParams) -> Self {
        Self { params: *params, v_hat: None, d_hat: Vector2::zeros(), force_h: Vector2::zeros() }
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

    /// Forget the velocity history (a gap, an invalid state); keeps d̂.
    pub fn reset_history(&mut self) {
        self.v_hat = None;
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
            self.v_hat = None;
            return;
        }
        let Some(v_hat) = self.v_hat else {
            self.v_hat = Some(v);
            return;
        };
        let w = p.bandwidth_rad_s;
        let e = v - v_hat;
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
            self.v_hat = None;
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
        let params = DisturbanceParams::default();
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
        // (1.2 s at 4 rad/s, 0.6 s at the default 8)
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
}
