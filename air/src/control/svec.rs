//! Symmetric half-vectorisation `svec` and the symmetric Kronecker product.
//!
//! `svec(A)` stacks the lower triangle of a symmetric `A ∈ ℝⁿˣⁿ` column by
//! column, diagonal entries as they are and off-diagonal entries scaled by √2,
//! so that `svec(A)ᵀ svec(B) = tr(AB)` (Schäcke 2013). For n + m = 9 it has 45
//! entries. The symmetric Kronecker product of vectors is
//! `u ⊗ₛ v = ½ svec(u vᵀ + v uᵀ)`, hence `U ⊗ₛ U = svec(U Uᵀ)`; for matrices,
//! `(A ⊗ₛ B) svec(S) = ½ svec(B S Aᵀ + A S Bᵀ)`.
//!
//! Everything here is allocation free (fixed-size nalgebra types); the length
//! `K` must equal `N (N + 1) / 2` (checked at compile time).

use nalgebra::{SMatrix, SVector};
use std::f64::consts::SQRT_2;

/// Length of `svec` of an `N × N` matrix.
pub const fn svec_len(n: usize) -> usize {
    n * (n + 1) / 2
}

struct Check<const N: usize, const K: usize>;
impl<const N: usize, const K: usize> Check<N, K> {
    const OK: () = assert!(K == N * (N + 1) / 2, "svec length K must be N(N+1)/2");
}

/// `svec(A)`: lower triangle column by column, off-diagonals × √2.
/// Only the lower triangle of `a` is read.
#[inline]
pub fn svec<const N: usize, const K: usize>(a: &SMatrix<f64, N, N>) -> SVector<f64, K> {
    let () = Check::<N, K>::OK;
    let mut out = SVector::<f64, K>::zeros();
    let mut k = 0;
    for j in 0..N {
        out[k] = a[(j, j)];
        k += 1;
        for i in (j + 1)..N {
            out[k] = SQRT_2 * a[(i, j)];
            k += 1;
        }
    }
    out
}

/// Inverse of [`svec`]: the symmetric matrix with `svec(smat(w)) = w`.
#[inline]
pub fn smat<const N: usize, const K: usize>(w: &SVector<f64, K>) -> SMatrix<f64, N, N> {
    let () = Check::<N, K>::OK;
    let mut a = SMatrix::<f64, N, N>::zeros();
    let mut k = 0;
    for j in 0..N {
        a[(j, j)] = w[k];
        k += 1;
        for i in (j + 1)..N {
            let v = w[k] / SQRT_2;
            a[(i, j)] = v;
            a[(j, i)] = v;
            k += 1;
        }
    }
    a
}

/// Symmetric Kronecker product of two vectors, `½ svec(u vᵀ + v uᵀ)`.
#[inline]
pub fn sym_kron_vec<const N: usize, const K: usize>(
    u: &SVector<f64, N>,
    v: &SVector<f64, N>,
) -> SVector<f64, K> {
    let () = Check::<N, K>::OK;
    let mut out = SVector::<f64, K>::zeros();
    let mut k = 0;
    for j in 0..N {
        out[k] = u[j] * v[j];
        k += 1;
        for i in (j + 1)..N {
            out[k] = SQRT_2 * 0.5 * (u[i] * v[j] + v[i] * u[j]);
            k += 1;
        }
    }
    out
}

/// The critic feature `U ⊗ₛ U = svec(U Uᵀ)` (faster special case of
/// [`sym_kron_vec`]).
#[inline]
pub fn quad_feature<const N: usize, const K: usize>(u: &SVector<f64, N>) -> SVector<f64, K> {
    let () = Check::<N, K>::OK;
    let mut out = SVector::<f64, K>::zeros();
    let mut k = 0;
    for j in 0..N {
        out[k] = u[j] * u[j];
        k += 1;
        let s = SQRT_2 * u[j];
        for i in (j + 1)..N {
            out[k] = s * u[i];
            k += 1;
        }
    }
    out
}

/// Symmetric Kronecker product of two matrices as the `K × K` matrix with
/// `(A ⊗ₛ B) svec(S) = ½ svec(B S Aᵀ + A S Bᵀ)` for every symmetric `S`.
/// Not used per update (it is `K × K`); provided for analysis and tests.
pub fn sym_kron<const N: usize, const K: usize>(
    a: &SMatrix<f64, N, N>,
    b: &SMatrix<f64, N, N>,
) -> SMatrix<f64, K, K> {
    let () = Check::<N, K>::OK;
    let mut out = SMatrix::<f64, K, K>::zeros();
    for c in 0..K {
        let mut e = SVector::<f64, K>::zeros();
        e[c] = 1.0;
        let s: SMatrix<f64, N, N> = smat(&e);
        let img = (b * s * a.transpose() + a * s * b.transpose()) * 0.5;
        out.set_column(c, &svec(&img));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, SMatrix, SVector};

    type M9 = SMatrix<f64, 9, 9>;
    type V9 = SVector<f64, 9>;
    type V45 = SVector<f64, 45>;

    fn sym(seed: f64) -> M9 {
        let a = M9::from_fn(|i, j| ((i * 7 + j * 3) as f64 * seed).sin());
        a + a.transpose()
    }

    #[test]
    fn svec_inner_product_is_trace() {
        let a = sym(0.37);
        let b = sym(1.91);
        let sa: V45 = svec(&a);
        let sb: V45 = svec(&b);
        assert_eq!(sa.len(), 45);
        assert!((sa.dot(&sb) - (a * b).trace()).abs() < 1e-9);
        let back: M9 = smat(&sa);
        assert!((back - a).norm() < 1e-12);
    }

    #[test]
    fn feature_is_svec_of_outer_product() {
        let u = V9::from_fn(|i, _| (i as f64 * 0.7).cos());
        let f: V45 = quad_feature(&u);
        let g: V45 = svec(&(u * u.transpose()));
        let h: V45 = sym_kron_vec(&u, &u);
        assert!((f - g).norm() < 1e-12 && (f - h).norm() < 1e-12);
        // ½ Uᵀ Q U = ½ svec(Q)ᵀ (U ⊗ₛ U)
        let q = sym(0.5);
        let sq: V45 = svec(&q);
        assert!((0.5 * (u.transpose() * q * u)[0] - 0.5 * sq.dot(&f)).abs() < 1e-9);
    }

    #[test]
    fn sym_kron_matches_definition() {
        let a = Matrix3::new(1.0, 2.0, 0.5, -1.0, 0.3, 0.2, 0.0, 1.5, -0.7);
        let b = Matrix3::new(0.2, -0.4, 1.0, 0.9, 0.1, 0.0, -0.3, 0.8, 1.1);
        let k: SMatrix<f64, 6, 6> = sym_kron(&a, &b);
        let s = Matrix3::new(1.0, 0.2, -0.5, 0.2, 2.0, 0.3, -0.5, 0.3, 0.7);
        let lhs = k * svec::<3, 6>(&s);
        let rhs: SVector<f64, 6> = svec(&((b * s * a.transpose() + a * s * b.transpose()) * 0.5));
        assert!((lhs - rhs).norm() < 1e-12);
        // vectors: (u ⊗ₛ v) = ½ svec(u vᵀ + v uᵀ)
        let u = nalgebra::Vector3::new(1.0, -2.0, 0.5);
        let v = nalgebra::Vector3::new(0.3, 0.4, -1.0);
        let w: SVector<f64, 6> = sym_kron_vec(&u, &v);
        let d: SVector<f64, 6> = svec(&((u * v.transpose() + v * u.transpose()) * 0.5));
        assert!((w - d).norm() < 1e-12);
    }
}
