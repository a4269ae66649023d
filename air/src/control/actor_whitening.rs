//! The actor's regressor information per basis node, and the step (21)
//! preconditioned by its inverse (`least_squares.actor_whitening`).
//!
//! Under the isotropic structure the actor at node j is one (k_p, k_d) for
//! every axis, and (21) steps it along Σ_axes (e_p, e_v)·e_a. In the PD
//! law's transients e_v ≈ −1.1 e_p, so that step moves k_p and k_d only in
//! the one combination the transients excite; the other (what tells k_d
//! apart) is excited by probing alone and moves at the rate of its small
//! eigenvalue. Preconditioned by (R_j/λ_max + δI)⁻¹(1 + δ), δ = 1/w, with
//! R_j the forgotten average of b_j(τ) Σ_axes (e_p, e_v)(e_p, e_v)ᵀ, the
//! dominant direction keeps the rate of (21) and the weak one gets up to
//! 1 + w times it: a normalised least-squares step with a bounded gain
//! (Ioannou & Sun, ch. 4.3). Fixed-size 2 × 2 algebra, no allocation.

use super::bases::N_NODES;
use super::qlearning::{XBar, N_IN, N_X};
use nalgebra::{Matrix2, SMatrix, SVector, Vector2};

/// A step of the actor weights at one node (W_a,j, 6 × 3).
pub type ActorStep = SMatrix<f64, N_X, N_IN>;

/// R_j per node, forgotten.
#[derive(Clone, Debug, Default)]
pub struct ActorInformation {
    info: [Matrix2<f64>; N_NODES],
}

impl ActorInformation {
    /// One sample x̄ at hat weights `b`; `k` = Δt / time constant.
    pub fn observe(&mut self, xbar: &XBar, b: &SVector<f64, N_NODES>, k: f64) {
        let mut sample = Matrix2::zeros();
        for i in 0..3 {
            let phi = Vector2::new(xbar[i], xbar[i + 3]);
            sample += phi * phi.transpose();
        }
        for (j, info) in self.info.iter_mut().enumerate() {
            if b[j] != 0.0 {
                *info += (sample - *info) * (k * b[j]).min(1.0);
            }
        }
    }

    /// λ_max(R_j): the node's regressor scale (0 before any data).
    pub fn largest(&self, j: usize) -> f64 {
        self.info[j].symmetric_eigenvalues().max()
    }

    /// Per node, how much its step is scaled up so that it moves at the
    /// rate of the best-informed node: that node's λ_max over λ_max(R_j),
    /// within [1, `max`] (1 before the node has data).
    pub fn equalising_factors(&self, max: f64) -> [f64; N_NODES] {
        if max <= 1.0 {
            return [1.0; N_NODES];
        }
        let largest: [f64; N_NODES] = std::array::from_fn(|j| self.largest(j));
        let best = largest.iter().copied().fold(0.0, f64::max);
        largest.map(|own| {
            if own > 0.0 && own.is_finite() && best.is_finite() {
                (best / own).clamp(1.0, max.max(1.0))
            } else {
                1.0
            }
        })
    }

    /// The isotropic part of `step` (its mean diagonal k_p and k_d
    /// entries, what the projection keeps) preconditioned at node `j` with
    /// gain bound `w`; `step` itself until the node has information.
    pub fn whiten(&self, j: usize, step: &ActorStep, w: f64) -> ActorStep {
        let r = self.info[j];
        let largest = r.symmetric_eigenvalues().max();
        if !(largest > 0.0 && largest.is_finite() && w > 0.0) {
            return *step;
        }
        let delta = 1.0 / w;
        let Some(pre) = (r / largest + Matrix2::identity() * delta).try_inverse() else {
            return *step;
        };
        let mean = |c: usize| (0..3).map(|i| step[(i + c, i)]).sum::<f64>() / 3.0;
        let h = pre * Vector2::new(mean(0), mean(3)) * (1.0 + delta);
        let mut out = ActorStep::zeros();
        for i in 0..3 {
            out[(i, i)] = h[0];
            out[(i + 3, i)] = h[1];
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A step along (k_p, k_d) = (a, c) on every axis.
    fn step(a: f64, c: f64) -> ActorStep {
        let mut s = ActorStep::zeros();
        for i in 0..3 {
            s[(i, i)] = a;
            s[(i + 3, i)] = c;
        }
        s
    }

    fn collinear_information() -> ActorInformation {
        let mut info = ActorInformation::default();
        let b = SVector::<f64, N_NODES>::from_fn(|j, _| if j == 0 { 1.0 } else { 0.0 });
        for k in 0..2_000 {
            // e_v ≈ −1.1 e_p, with a little of the other direction
            let e_p = 0.5 * (k as f64 * 0.01).cos();
            let side = 0.01 * (k as f64 * 0.37).sin();
            let x = XBar::from_column_slice(&[e_p, 0.0, 0.0, -1.1 * e_p + side, 0.0, 0.0]);
            info.observe(&x, &b, 0.01);
        }
        info
    }

    #[test]
    fn the_weak_direction_moves_faster_and_the_dominant_one_as_before() {
        let info = collinear_information();
        let w = 10.0;
        // the dominant direction (1, −1.1)/|·|: the same step
        let d = Vector2::new(1.0, -1.1).normalize();
        let along = info.whiten(0, &step(d[0], d[1]), w);
        let got = Vector2::new(along[(0, 0)], along[(3, 0)]);
        assert!((got - d).norm() < 0.05, "{got:?} vs {d:?}");
        // the weak one, (1.1, 1)/|·|: amplified, by at most 1 + w
        let q = Vector2::new(1.1, 1.0).normalize();
        let across = info.whiten(0, &step(q[0], q[1]), w);
        let got = Vector2::new(across[(0, 0)], across[(3, 0)]);
        assert!(got.dot(&q) > 3.0 && got.norm() <= 1.0 + w + 1e-9, "{got:?}");
        // off-diagonal entries are dropped (the isotropic set has none)
        let mut s = step(d[0], d[1]);
        s[(1, 0)] = 5.0;
        assert_eq!(info.whiten(0, &s, w)[(1, 0)], 0.0);
    }

    #[test]
    fn a_faintly_excited_node_is_equalised_to_the_best_informed_one() {
        let mut info = collinear_information();
        // node 3 sees errors a tenth of node 0's: a hundredth of its scale
        let b = SVector::<f64, N_NODES>::from_fn(|j, _| if j == 3 { 1.0 } else { 0.0 });
        for k in 0..2_000 {
            let e_p = 0.05 * (k as f64 * 0.01).cos();
            let x = XBar::from_column_slice(&[e_p, 0.0, 0.0, -1.1 * e_p, 0.0, 0.0]);
            info.observe(&x, &b, 0.01);
        }
        let ratio = info.largest(0) / info.largest(3);
        assert!((50.0..200.0).contains(&ratio), "{ratio}");
        let k = info.equalising_factors(1.0e3);
        assert!((k[3] - ratio).abs() < 1e-9, "{k:?}");
        assert_eq!(k[0], 1.0, "the best-informed node as before");
        assert_eq!(k[2], 1.0, "no data yet");
        assert_eq!(info.equalising_factors(10.0)[3], 10.0, "capped");
    }

    #[test]
    fn a_node_without_information_keeps_the_plain_step() {
        let info = collinear_information();
        let s = step(0.3, -0.2);
        assert_eq!(info.whiten(2, &s, 10.0), s);
        assert_eq!(ActorInformation::default().whiten(0, &s, 10.0), s);
    }
}
