//! Time-varying bases ν(t), μ(t) over the finite horizon [t_k, t_k + T].
//!
//! The paper leaves the bases free. We use a piecewise-linear ("hat") basis in
//! the normalised horizon time τ = (t − t_k)/T ∈ [0, 1] with [`N_NODES`]
//! nodes at [`NODE_TAU`]: `b_j(τ) ≥ 0`, `Σ_j b_j(τ) = 1`, `b_j(τ_i) = δ_ij`.
//!
//! - Critic: ν(t) = b(τ) ⊗ I₄₅ ∈ ℝ^{45·J × 45}, so with the critic weights
//!   stored as `W_c ∈ ℝ^{45 × J}` (column j = node j),
//!   `ν(t)ᵀ W_c = Σ_j b_j(τ) W_c[:, j] = ½ svec(Q̄(τ))`: Q̄(τ) is the linear
//!   interpolation of J node matrices. Genuinely time varying, and the
//!   terminal condition at τ = 1 touches only the last node (b(1) = e_J), so
//!   `Q(x̄; u; T) = ½ x̄ᵀP(T)x̄` is expressible exactly.
//! - Actor: μ(t) = b(τ) ⊗ I₆, `û = Σ_j b_j(τ) W_a,jᵀ x̄`.
//!
//! How well the basis can represent the solution it has to learn, measured
//! by `interpolation_error_of_the_riccati_solution` below on the seed's
//! problem (double integrator per axis, T = 3 s, P(T) = diag(100, 10),
//! M = diag(10, 30), R = 20), interpolating the exact P(τ) between its
//! values at the nodes:
//!
//! | nodes at τ | max ‖P̂ − P‖/‖P‖ | max gain-row error | mean gain error |
//! |---|---|---|---|
//! | 0, ¼, ½, ¾, 1 (uniform, before) | 17.3 % | 32.4 % (τ ≈ 0.9) | 5.6 % |
//! | 0, 0.5, 0.75, 0.9, 1 (now) | 9.0 % | 9.9 % | 4.0 % |
//!
//! The Riccati solution of this problem is nearly constant over the first
//! half of the horizon and bends in the last 0.5 s (where the position gain
//! falls to 0 at τ = 1), so the nodes are closer there. "Within a few per
//! cent" holds for the mean, not the maximum: the largest gain-row error is
//! about 10 % (a row of K* = −R⁻¹BᵀP(τ), relative to its norm).

use nalgebra::SVector;

/// Number of basis nodes J over the horizon.
pub const N_NODES: usize = 5;

/// Node positions τ_j in the normalised horizon, increasing, from 0 to 1.
pub const NODE_TAU: [f64; N_NODES] = [0.0, 0.5, 0.75, 0.9, 1.0];

/// Hat-basis values b(τ) ∈ ℝᴶ; τ is clamped to [0, 1] (NaN → 0).
#[inline]
pub fn hat_basis(tau: f64) -> SVector<f64, N_NODES> {
    let tau = if tau.is_nan() { 0.0 } else { tau.clamp(0.0, 1.0) };
    let mut i = 0;
    while i < N_NODES - 2 && tau > NODE_TAU[i + 1] {
        i += 1;
    }
    let frac = ((tau - NODE_TAU[i]) / (NODE_TAU[i + 1] - NODE_TAU[i])).clamp(0.0, 1.0);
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
        for (j, &tau_j) in NODE_TAU.iter().enumerate() {
            let b = hat_basis(tau_j);
            assert!((b[j] - 1.0).abs() < 1e-12);
        }
        assert!(NODE_TAU.windows(2).all(|w| w[0] < w[1]));
        assert_eq!((NODE_TAU[0], NODE_TAU[N_NODES - 1]), (0.0, 1.0));
        assert_eq!(hat_basis(1.0)[N_NODES - 1], 1.0);
        assert_eq!(hat_basis(7.0)[N_NODES - 1], 1.0);
        assert_eq!(hat_basis(-1.0)[0], 1.0);
        assert_eq!(hat_basis(f64::NAN)[0], 1.0);
    }

    #[test]
    fn time_varying() {
        assert!((hat_basis(0.1) - hat_basis(0.6)).norm() > 0.5);
    }

    /// P(τ) of the seed's per-axis problem on a fine grid (RK4 backwards
    /// from P(T); the model is the test's, not the controller's).
    fn riccati_grid(n: usize) -> Vec<[[f64; 2]; 2]> {
        let (m, r, horizon) = ([10.0, 30.0], 20.0, 3.0);
        let rhs = |p: &[[f64; 2]; 2]| {
            // dP/ds = PA + AᵀP + M − PBR⁻¹BᵀP, A = [[0, 1], [0, 0]], B = [0; 1]
            let pb = [p[0][1], p[1][1]];
            let mut d = [[0.0; 2]; 2];
            for i in 0..2 {
                for j in 0..2 {
                    let pa = if j == 1 { p[i][0] } else { 0.0 };
                    let atp = if i == 1 { p[0][j] } else { 0.0 };
                    d[i][j] = pa + atp - pb[i] * pb[j] / r;
                }
            }
            d[0][0] += m[0];
            d[1][1] += m[1];
            d
        };
        let axpy = |p: &[[f64; 2]; 2], k: &[[f64; 2]; 2], h: f64| {
            let mut o = *p;
            for i in 0..2 {
                for j in 0..2 {
                    o[i][j] += h * k[i][j];
                }
            }
            o
        };
        let h = horizon / n as f64;
        let mut p = [[100.0, 0.0], [0.0, 10.0]];
        let mut out = vec![p; n + 1];
        for i in (0..n).rev() {
            let k1 = rhs(&p);
            let k2 = rhs(&axpy(&p, &k1, h / 2.0));
            let k3 = rhs(&axpy(&p, &k2, h / 2.0));
            let k4 = rhs(&axpy(&p, &k3, h));
            for a in 0..2 {
                for b in 0..2 {
                    p[a][b] += h / 6.0 * (k1[a][b] + 2.0 * k2[a][b] + 2.0 * k3[a][b] + k4[a][b]);
                }
            }
            out[i] = p;
        }
        out
    }

    /// The figures in the module docs: interpolating the exact P(τ) between
    /// its node values.
    #[test]
    fn interpolation_error_of_the_riccati_solution() {
        let n = 3000;
        let ps = riccati_grid(n);
        let at = |tau: f64| ps[((tau * n as f64).round() as usize).min(n)];
        let nodes: Vec<_> = NODE_TAU.iter().map(|&t| at(t)).collect();
        let (mut max_p, mut max_row, mut sum_err, mut sum_norm) = (0.0_f64, 0.0_f64, 0.0, 0.0);
        for k in 0..=1000 {
            let tau = k as f64 / 1000.0;
            let p = at(tau);
            let b = hat_basis(tau);
            let mut q = [[0.0; 2]; 2];
            for (j, node) in nodes.iter().enumerate() {
                for a in 0..2 {
                    for c in 0..2 {
                        q[a][c] += b[j] * node[a][c];
                    }
                }
            }
            let fro = |m: &[[f64; 2]; 2]| m.iter().flatten().map(|v| v * v).sum::<f64>().sqrt();
            let mut d = q;
            for a in 0..2 {
                for c in 0..2 {
                    d[a][c] -= p[a][c];
                }
            }
            max_p = max_p.max(fro(&d) / fro(&p));
            // the gain row −R⁻¹BᵀP is the second row of P over R
            let row = (p[1][0].hypot(p[1][1]), d[1][0].hypot(d[1][1]));
            max_row = max_row.max(row.1 / row.0);
            sum_err += row.1;
            sum_norm += row.0;
        }
        let mean = sum_err / sum_norm;
        eprintln!("hat basis at {NODE_TAU:?}: max ‖P‖ error {max_p:.3}, max gain-row error {max_row:.3}, mean gain error {mean:.3}");
        assert!(max_p < 0.095 && max_row < 0.105 && mean < 0.045, "{max_p} {max_row} {mean}");
    }
}
