//! Safe adaptation (the robust-adaptive tools of Ioannou & Sun): the
//! projection of the actor onto a set of stabilising gains, and the fallback
//! supervisor with hysteresis.
//!
//! **Projection.** Per node the actor's gain K (u = K x̄) is projected, after
//! every step of (21), onto the closed convex set
//!
//! - per axis i: k_p = −K[i, i] ∈ [kp_min, kp_max], k_d = −K[i, i+3] ∈
//!   [kd_min, kd_max], k_d ≥ max_lag_s · k_p;
//! - every other entry (cross-axis terms) in [−cross_gain_max, cross_gain_max].
//!
//! With `isotropic` (the default) the set is further restricted to
//! K = [k_p I, k_d I]: one pair for all three axes and no cross terms. The
//! planner checks straight edges, and only an isotropic law flies a step
//! along its line — with a softer k_p learned on x and y than on z (z's
//! regressor is excited less) the vehicle climbs ahead of its edge and
//! leaves it by twice the navigator's tolerance (forest-200, seeds 2 and 3:
//! contacts). The problem (7) is the same on every axis (M, R, P(T) are),
//! so its optimum is in the restricted set too. The projection onto it
//! averages the three diagonal pairs (the Frobenius-nearest isotropic gain)
//! and projects that pair onto the polygon below.
//!
//! For the double integrator behind a first-order lag τ_a (the inner loop),
//! s²(τ_a s + 1) + k_d s + k_p is Hurwitz iff k_p > 0, k_d > 0 and
//! k_d > τ_a k_p (Routh), so with kp_min > 0 every gain in the set
//! stabilises each axis for any lag shorter than max_lag_s; the cross terms
//! are a bounded perturbation of that. A positive feedback gain — which the
//! old element-wise bound of 50 accepted — is outside the set. The per-axis
//! pair is projected in the Euclidean sense onto its polygon (box ∩
//! half-plane), the other entries onto their interval, so the projection is
//! the Euclidean projection onto the whole set.
//!
//! **Supervisor.** V = ½x̄ᵀP(T)x̄ is watched at every update. It trips the
//! fallback when V exceeds `trip_growth` × max(V at the start of the current
//! horizon, V of a `trip_floor_m` position error): a stabilising law on a
//! fixed reference does not make the error grow like that. In fallback the
//! initial PD law flies and learning is off; it ends after `rearm_s` once
//! V is below the floor again — a new waypoint does not end it — and the
//! `max_trips`-th trip never ends.

use super::params::SafetyParams;
use super::qlearning::{Gain, XBar};
use nalgebra::Matrix6;

/// Project `k` onto the stabilising set of `s` (in place).
pub fn project_gain(k: &mut Gain, s: &SafetyParams) {
    if s.isotropic {
        let finite_or = |v: f64, d: f64| if v.is_finite() { v } else { d };
        let kp = (0..3).map(|i| finite_or(-k[(i, i)], s.kp_min)).sum::<f64>() / 3.0;
        let kd = (0..3).map(|i| finite_or(-k[(i, i + 3)], s.kd_max)).sum::<f64>() / 3.0;
        let (kp, kd) = project_pd(kp, kd, s);
        k.fill(0.0);
        for i in 0..3 {
            k[(i, i)] = -kp;
            k[(i, i + 3)] = -kd;
        }
        return;
    }
    for i in 0..3 {
        for c in 0..6 {
            if c != i && c != i + 3 {
                let v = k[(i, c)];
                k[(i, c)] =
                    if v.is_finite() { v.clamp(-s.cross_gain_max, s.cross_gain_max) } else { 0.0 };
            }
        }
        let (kp, kd) = project_pd(-k[(i, i)], -k[(i, i + 3)], s);
        k[(i, i)] = -kp;
        k[(i, i + 3)] = -kd;
    }
}

/// Is `k` inside the set (to a tolerance)?
pub fn gain_in_set(k: &Gain, s: &SafetyParams) -> bool {
    let mut p = *k;
    project_gain(&mut p, s);
    (p - k).norm() <= 1e-9 * (1.0 + k.norm())
}

/// Euclidean projection of (k_p, k_d) onto {kp_min ≤ k_p ≤ kp_max,
/// kd_min ≤ k_d ≤ kd_max, k_d ≥ ρ k_p}, ρ = max_lag_s.
fn project_pd(kp: f64, kd: f64, s: &SafetyParams) -> (f64, f64) {
    let (kp, kd) =
        (if kp.is_finite() { kp } else { s.kp_min }, if kd.is_finite() { kd } else { s.kd_max });
    let rho = s.max_lag_s;
    // the box projection is the answer when it satisfies the half-plane
    let (bp, bd) = (kp.clamp(s.kp_min, s.kp_max), kd.clamp(s.kd_min, s.kd_max));
    if bd >= rho * bp {
        return (bp, bd);
    }
    // otherwise the answer lies on the line k_d = ρ k_p inside the box:
    // project onto the line, clamp along the segment
    let lo = s.kp_min.max(if rho > 0.0 { s.kd_min / rho } else { s.kp_min });
    let hi = s.kp_max.min(if rho > 0.0 { s.kd_max / rho } else { s.kp_max });
    let t = ((kp + rho * kd) / (1.0 + rho * rho)).clamp(lo, hi.max(lo));
    (t, rho * t)
}

/// What [`Supervisor::check`] decided.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SupervisorEvent {
    None,
    Trip,
    Rearm,
}

/// The fallback supervisor. Plain data.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Supervisor {
    params: SafetyParams,
    p_terminal: Matrix6<f64>,
    v_floor: f64,
    v_start: f64,
    since: Option<f64>,
    trips: u32,
}

impl Supervisor {
    pub fn new(params: &SafetyParams, p_terminal: &Matrix6<f64>) -> Self {
        let p_min = (0..3).map(|i| p_terminal[(i, i)]).fold(f64::INFINITY, f64::min);
        Self {
            params: *params,
            p_terminal: *p_terminal,
            v_floor: 0.5 * p_min * params.trip_floor_m * params.trip_floor_m,
            v_start: 0.0,
            since: None,
            trips: 0,
        }
    }

    pub fn value(&self, xbar: &XBar) -> f64 {
        0.5 * (xbar.transpose() * self.p_terminal * xbar)[0]
    }

    /// A horizon starts with error `xbar`.
    pub fn horizon_start(&mut self, xbar: &XBar) {
        let v = self.value(xbar);
        self.v_start = if v.is_finite() { v } else { 0.0 };
    }

    pub fn active(&self) -> bool {
        self.since.is_some()
    }

    pub fn trips(&self) -> u32 {
        self.trips
    }

    /// Trip now (non-finite or diverging weights).
    pub fn trip(&mut self, t: f64) {
        self.trips += 1;
        self.since = Some(t);
    }

    /// One update at `t` with error `xbar`.
    pub fn check(&mut self, t: f64, xbar: &XBar) -> SupervisorEvent {
        let v = self.value(xbar);
        match self.since {
            None => {
                let limit = self.params.trip_growth * self.v_start.max(self.v_floor);
                if v > limit || v.is_nan() {
                    self.trip(t);
                    SupervisorEvent::Trip
                } else {
                    SupervisorEvent::None
                }
            }
            Some(since) => {
                let settled = v < self.v_floor;
                if self.trips < self.params.max_trips && t - since >= self.params.rearm_s && settled
                {
                    self.since = None;
                    self.v_start = v;
                    SupervisorEvent::Rearm
                } else {
                    SupervisorEvent::None
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pd(kp: f64, kd: f64) -> Gain {
        let mut k = Gain::zeros();
        for i in 0..3 {
            k[(i, i)] = -kp;
            k[(i, i + 3)] = -kd;
        }
        k
    }

    #[test]
    fn projection_is_onto_the_stabilising_set() {
        let s = SafetyParams { isotropic: false, ..SafetyParams::default() };
        // inside: unchanged
        let k = pd(2.07, 3.0);
        assert!(gain_in_set(&k, &s));
        // a positive (destabilising) gain and a huge one are pulled in
        for (kp, kd) in [(-1.0, 2.0), (2.0, -3.0), (100.0, 100.0), (f64::NAN, 1.0)] {
            let mut k = pd(kp, kd);
            project_gain(&mut k, &s);
            assert!(gain_in_set(&k, &s), "{kp} {kd}: {k}");
            let (p, d) = (-k[(0, 0)], -k[(0, 3)]);
            assert!(p >= s.kp_min && d >= s.kd_min && d >= s.max_lag_s * p - 1e-12);
        }
        // the half-plane: (5, 0.5) violates k_d ≥ 0.3 k_p; its projection is
        // the nearest point of the line k_d = 0.3 k_p
        let mut k = pd(5.0, 0.5);
        project_gain(&mut k, &s);
        let (p, d) = (-k[(0, 0)], -k[(0, 3)]);
        assert!((d - 0.3 * p).abs() < 1e-12);
        let t = (5.0 + 0.3 * 0.5) / (1.0 + 0.09);
        assert!((p - t).abs() < 1e-12, "{p} vs {t}");
        // brute force: no point of the set is nearer
        let mut best = f64::INFINITY;
        for a in 0..=600 {
            for b in 0..=600 {
                let (q, e) = (a as f64 * 0.01, b as f64 * 0.01);
                if q >= s.kp_min && q <= s.kp_max && e >= s.kd_min && e <= s.kd_max && e >= 0.3 * q
                {
                    best = best.min((q - 5.0).hypot(e - 0.5));
                }
            }
        }
        assert!((p - 5.0).hypot(d - 0.5) <= best + 1e-9);
        // cross terms are bounded
        let mut k = pd(1.0, 2.0);
        k[(0, 1)] = 3.0;
        k[(2, 3)] = -3.0;
        project_gain(&mut k, &s);
        assert_eq!((k[(0, 1)], k[(2, 3)]), (s.cross_gain_max, -s.cross_gain_max));
    }

    /// The isotropic set: one (k_p, k_d) for every axis, no cross terms;
    /// the projection is the nearest such gain in the Frobenius norm.
    #[test]
    fn isotropic_projection_is_the_nearest_isotropic_gain() {
        let s = SafetyParams::default();
        assert!(s.isotropic);
        let mut k = pd(2.0, 3.0);
        k[(0, 0)] = -0.9; // x learned a softer k_p than y and z
        k[(2, 5)] = -2.4;
        k[(0, 1)] = 0.3;
        let raw = k;
        project_gain(&mut k, &s);
        let (kp, kd) = ((0.9 + 2.0 + 2.0) / 3.0, (3.0 + 3.0 + 2.4) / 3.0);
        assert!((k - pd(kp, kd)).norm() < 1e-12, "{k}");
        assert!(gain_in_set(&k, &s));
        // no isotropic gain of the set is nearer
        let d = (k - raw).norm();
        for a in 0..=300 {
            for b in 0..=300 {
                let (q, e) = (a as f64 * 0.02, b as f64 * 0.02);
                if q >= s.kp_min && q <= s.kp_max && e >= s.kd_min && e <= s.kd_max {
                    assert!((pd(q, e) - raw).norm() >= d - 1e-9, "{q} {e}");
                }
            }
        }
        // the per-axis bounds still apply to the common pair
        let mut k = pd(50.0, 0.0);
        project_gain(&mut k, &s);
        assert!(gain_in_set(&k, &s) && -k[(1, 4)] >= s.max_lag_s * -k[(1, 1)] - 1e-12);
    }

    /// Every gain of the set stabilises the double integrator behind a lag
    /// shorter than max_lag_s: the closed loop's eigenvalues, at the
    /// corners and edges of the set and just inside its half-plane.
    #[test]
    fn gains_of_the_set_stabilise_the_lagged_double_integrator() {
        let s = SafetyParams::default();
        let lag = 0.99 * s.max_lag_s;
        let corner = s.kd_max / s.max_lag_s;
        for (kp, kd) in [
            (s.kp_min, s.kd_min),
            (s.kp_max, s.kd_max),
            (corner, s.kd_max),
            (1.0, 0.3),
            (s.kp_max, s.max_lag_s * s.kp_max),
            (s.kp_min, s.kd_max),
            (50.0, 0.0),
        ] {
            let mut k = pd(kp, kd);
            project_gain(&mut k, &s);
            let (kp, kd) = (-k[(0, 0)], -k[(0, 3)]);
            // x' = v, v' = a, a' = (u − a)/lag, u = −kp x − kd v
            let a = nalgebra::Matrix3::new(
                0.0,
                1.0,
                0.0,
                0.0,
                0.0,
                1.0,
                -kp / lag,
                -kd / lag,
                -1.0 / lag,
            );
            let worst = a.complex_eigenvalues().iter().map(|e| e.re).fold(f64::MIN, f64::max);
            assert!(worst < 0.0, "kp {kp} kd {kd}: eigenvalue real part {worst}");
        }
        // and the boundary is sharp: just outside the half-plane is unstable
        let (kp, kd) = (4.0, 0.95 * lag * 4.0);
        let a =
            nalgebra::Matrix3::new(0.0, 1.0, 0.0, 0.0, 0.0, 1.0, -kp / lag, -kd / lag, -1.0 / lag);
        assert!(a.complex_eigenvalues().iter().any(|e| e.re > 0.0));
    }

    #[test]
    fn supervisor_trips_on_growth_and_rearms_with_hysteresis() {
        let s = SafetyParams::default();
        let p = Matrix6::from_diagonal(&XBar::from_column_slice(&[
            100.0, 100.0, 100.0, 10.0, 10.0, 10.0,
        ]));
        let mut sup = Supervisor::new(&s, &p);
        let at = |x: f64| XBar::from_column_slice(&[x, 0.0, 0.0, 0.0, 0.0, 0.0]);
        sup.horizon_start(&at(1.0));
        assert_eq!(sup.check(0.0, &at(1.0)), SupervisorEvent::None);
        assert_eq!(sup.check(0.1, &at(1.3)), SupervisorEvent::None);
        assert_eq!(sup.check(0.2, &at(1.5)), SupervisorEvent::Trip, "V doubled");
        assert!(sup.active());
        // a new horizon (waypoint) does not re-arm
        sup.horizon_start(&at(0.01));
        assert_eq!(sup.check(1.0, &at(0.01)), SupervisorEvent::None);
        assert!(sup.active());
        // settled but too early, then late enough
        assert_eq!(sup.check(5.0, &at(0.0)), SupervisorEvent::None);
        assert_eq!(sup.check(10.2, &at(0.0)), SupervisorEvent::Rearm);
        assert!(!sup.active());
        // small errors never trip (floor)
        sup.horizon_start(&at(0.0));
        assert_eq!(sup.check(11.0, &at(0.3)), SupervisorEvent::None);
        // after max_trips, no re-arm
        for k in 0..s.max_trips {
            sup.trip(20.0 + k as f64);
            sup.check(100.0 + k as f64, &at(0.0));
        }
        assert!(sup.active());
        assert_eq!(sup.check(1000.0, &at(0.0)), SupervisorEvent::None);
        assert!(sup.active());
    }
}
