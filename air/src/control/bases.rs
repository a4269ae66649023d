//! Time-varying bases ν(t), μ(t) over the finite horizon [t_k, t_k + T].
//!
//! The paper leaves the bases free. We use a piecewise-linear ("hat") basis in
//! the normalised horizon time τ = (t − t_k)/T ∈ [0, 1] with [`N_NODES`]
//! equally spaced nodes: `b_j(τ) ≥ 0`, `Σ_j b_j(τ) = 1`, `b_j(τ_i) = δ_ij`.
//!
//! - Critic: ν(t) = b(τ) ⊗ I₄₅ ∈ ℝ^{45·J × 45}, so with the critic weights
//!   stored as `W_c ∈ ℝ^{45 × J}` (column j = node j),
//!   `ν(t)ᵀ W_c = Σ_j b_j(τ) W_c[:, j] = ½ svec(Q̄(τ))`: Q̄(τ) is the linear
//!   interpolation of J node matrices. Genuinely time varying, and the
//!   terminal condition at τ = 1 touches only the last node (b(1) = e_J), so
//!   `Q(x̄; u; T) = ½ x̄ᵀP(T)x̄` is expressible exactly.
//! - Actor: μ(t) = b(τ) ⊗ I₆, `û = Σ_j b_j(τ) W_a,jᵀ x̄`.
//!
//! A piecewise-linear interpolant of the smooth Riccati solution P(t) of the
//! double integrator over T = 3 s with 5 nodes (0.75 s apart) is within a few
//! per cent of it (measured in `tests/control_optimum.rs`).

use nalgebra::SVector;

/// Number of basis nodes J over the horizon.
pub const N_NODES: usize = 5;

/// Hat-basis values b(τ) ∈ ℝᴶ; τ is clamped to [0, 1] (NaN → 0).
#[inline]
pub fn hat_basis(tau: f64) -> SVector<f64, N_NODES> {
    let tau = if tau.is_nan() { 0.0 } else { tau.clamp(0.0, 1.0) };
    let s = tau * (N_NODES - 1) as f64;
    let i = (s.floor() as usize).min(N_NODES - 2);
    let frac = s - i as f64;
    let mut b = SVector::<f64, N_NODES>::zeros();
    b[i] = 1.0 - frac;
    b[i + 1] = frac;
    b
}

/// Normalised horizon time τ = (t − t_k)/T, not clamped.
#[inline]
pub fn horizon_tau(t: f64, t_k: f64, horizon_s: f64) -> f64 {
    (t - t_k) / horizon_s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn partition_of_unity_and_interpolation() {
        for k in 0..=100 {
            let tau = k as f64 / 100.0;
            let b = hat_basis(tau);
            assert!((b.sum() - 1.0).abs() < 1e-12);
            assert!(b.iter().all(|&v| (0.0..=1.0).contains(&v)));
        }
        for j in 0..N_NODES {
            let b = hat_basis(j as f64 / (N_NODES - 1) as f64);
            assert!((b[j] - 1.0).abs() < 1e-12);
        }
        assert_eq!(hat_basis(1.0)[N_NODES - 1], 1.0);
        assert_eq!(hat_basis(7.0)[N_NODES - 1], 1.0);
        assert_eq!(hat_basis(-1.0)[0], 1.0);
        assert_eq!(hat_basis(f64::NAN)[0], 1.0);
    }

    #[test]
    fn time_varying() {
        assert!((hat_basis(0.1) - hat_basis(0.6)).norm() > 0.5);
    }
}
