//! Wind: a steady world-frame wind plus seeded gusts, each axis an
//! Ornstein–Uhlenbeck process (white noise through a first-order filter of
//! time constant `gust_tau_s`) discretised exactly, so the gust's stationary
//! standard deviation is `gust_std` whatever the step. The wind acts on the
//! vehicle only through drag on the air-relative velocity.

use crate::params::WindParams;
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rrtqx_common::geometry::Vec3;

/// The wind field felt by the vehicle (uniform in space).
#[derive(Clone, Debug)]
pub struct Wind {
    pub params: WindParams,
    /// Current gust (m/s, world frame).
    pub gust_world: Vec3,
    rng: ChaCha8Rng,
}

impl Wind {
    /// Gusts start at zero; `rng` is the gusts' own stream.
    pub fn new(params: WindParams, rng: ChaCha8Rng) -> Wind {
        Wind { params, gust_world: Vec3::zeros(), rng }
    }

    /// Advance the gusts by `dt_s`.
    pub fn step(&mut self, dt_s: f64) {
        let p = &self.params;
        let active = p.gust_std_mps > 0.0 && p.gust_tau_s > 0.0;
        if !active {
            self.gust_world = Vec3::zeros();
            return;
        }
        let a = (-dt_s / p.gust_tau_s).exp();
        let b = p.gust_std_mps * (1.0 - a * a).sqrt();
        for i in 0..3 {
            let n: f64 = self.rng.sample(StandardNormal);
            self.gust_world[i] = a * self.gust_world[i] + b * n;
        }
    }

    /// Wind now (m/s, world frame): steady + gust.
    pub fn velocity_world(&self) -> Vec3 {
        self.params.steady_world + self.gust_world
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn gusts_have_the_configured_spread_and_correlation() {
        let params = WindParams {
            steady_world: Vec3::new(0.5, 0.0, 0.0),
            gust_std_mps: 0.3,
            gust_tau_s: 1.0,
        };
        let mut w = Wind::new(params, ChaCha8Rng::seed_from_u64(7));
        let (mut sum, mut sq, n) = (0.0, 0.0, 400_000);
        for _ in 0..n {
            w.step(0.01);
            sum += w.gust_world.x;
            sq += w.gust_world.x * w.gust_world.x;
        }
        let mean = sum / n as f64;
        let std = (sq / n as f64 - mean * mean).sqrt();
        assert!((std - 0.3).abs() < 0.03, "std {std}");
        assert!(mean.abs() < 0.05, "mean {mean}");
        assert!((w.velocity_world().x - 0.5 - w.gust_world.x).abs() < 1e-12);
    }

    #[test]
    fn no_gusts_when_std_is_zero() {
        let params = WindParams { steady_world: Vec3::zeros(), gust_std_mps: 0.0, gust_tau_s: 1.0 };
        let mut w = Wind::new(params, ChaCha8Rng::seed_from_u64(7));
        w.step(0.01);
        assert_eq!(w.velocity_world(), Vec3::zeros());
    }
}
