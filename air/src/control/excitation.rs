//! Excitation monitor: is the critic's regressor persistently exciting?
//!
//! For each basis node j and axis i the monitor keeps exponentially
//! forgotten Gram matrices (time constant `window_s`) of the parts of the
//! value–advantage regressors that belong to that axis:
//!
//! - value block: σ_S restricted to the entries of x̄_i², x̄_i v̄_i, v̄_i² of
//!   ½svec(S_j) (3 × 3 Gram);
//! - advantage block: σ_G restricted to G_j[i, i] and G_j[i, i + 3], i.e.
//!   (u_i − û_i) · (x̄_i, v̄_i) (2 × 2 Gram).
//!
//! The excitation level of a block at node j is the largest over the axes
//! of λ_min of these Grams: a block learns while some axis excites it in
//! every direction of that axis's sub-block. Only the per-axis diagonal
//! sub-blocks are watched (the cross-axis entries are driven by the same
//! signals, and watching them would mean λ_min of a 21 × 21 and an
//! 18 × 18 Gram at every update). The eigenvalues are in closed form, so
//! the monitor is a few hundred flops per IRL interval.

use super::bases::N_NODES;
use super::qlearning::{Gain, N_XFEAT};
use nalgebra::SMatrix;

/// svec index (lower triangle, column-major) of entry (row, col), row ≥ col,
/// of a 6 × 6.
const fn svec_index(row: usize, col: usize) -> usize {
    col * 6 - col * (col.saturating_sub(1)) / 2 + (row - col)
}

/// Packed symmetric 3 × 3: a00 a01 a02 a11 a12 a22.
type Sym3 = [f64; 6];
/// Packed symmetric 2 × 2: a00 a01 a11.
type Sym2 = [f64; 3];

/// The monitor. Plain data.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExcitationMonitor {
    window_s: f64,
    value: [[Sym3; 3]; N_NODES],
    advantage: [[Sym2; 3]; N_NODES],
}

impl ExcitationMonitor {
    pub fn new(window_s: f64) -> Self {
        Self { window_s, value: [[[0.0; 6]; 3]; N_NODES], advantage: [[[0.0; 3]; 3]; N_NODES] }
    }

    /// Forget everything.
    pub fn reset(&mut self) {
        *self = Self::new(self.window_s);
    }

    /// One IRL interval of length `dt` with the (rate-form) regressors.
    pub fn observe(
        &mut self,
        dt: f64,
        sig_s: &SMatrix<f64, N_XFEAT, N_NODES>,
        sig_g: &[Gain; N_NODES],
    ) {
        if !(dt > 0.0 && dt.is_finite()) {
            return;
        }
        let k = (dt / self.window_s).min(1.0);
        for j in 0..N_NODES {
            for i in 0..3 {
                let z = [
                    sig_s[(svec_index(i, i), j)],
                    sig_s[(svec_index(i + 3, i), j)],
                    sig_s[(svec_index(i + 3, i + 3), j)],
                ];
                let a = &mut self.value[j][i];
                let outer =
                    [z[0] * z[0], z[0] * z[1], z[0] * z[2], z[1] * z[1], z[1] * z[2], z[2] * z[2]];
                for (g, o) in a.iter_mut().zip(outer) {
                    *g += k * (o - *g);
                }
                let w = [sig_g[j][(i, i)], sig_g[j][(i, i + 3)]];
                let b = &mut self.advantage[j][i];
                let outer = [w[0] * w[0], w[0] * w[1], w[1] * w[1]];
                for (g, o) in b.iter_mut().zip(outer) {
                    *g += k * (o - *g);
                }
            }
        }
    }

    /// max over axes of λ_min of the value Gram at node j.
    pub fn value_level(&self, j: usize) -> f64 {
        self.value[j].iter().map(min_eig3).fold(0.0, f64::max)
    }

    /// max over axes of λ_min of the advantage Gram at node j.
    pub fn advantage_level(&self, j: usize) -> f64 {
        self.advantage[j].iter().map(min_eig2).fold(0.0, f64::max)
    }

    /// `value_level(j) ≥ threshold`, without an eigenvalue: some axis's
    /// Gram minus threshold · I is positive definite (Sylvester).
    pub fn value_exciting(&self, j: usize, threshold: f64) -> bool {
        self.value[j].iter().any(|a| {
            let [a00, a01, a02, a11, a12, a22] = *a;
            let (b00, b11, b22) = (a00 - threshold, a11 - threshold, a22 - threshold);
            b00 > 0.0
                && b00 * b11 - a01 * a01 > 0.0
                && b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02)
                    + a02 * (a01 * a12 - b11 * a02)
                    > 0.0
        })
    }

    /// `advantage_level(j) ≥ threshold`, without an eigenvalue.
    pub fn advantage_exciting(&self, j: usize, threshold: f64) -> bool {
        self.advantage[j].iter().any(|a| {
            let (b00, b11) = (a[0] - threshold, a[2] - threshold);
            b00 > 0.0 && b00 * b11 - a[1] * a[1] > 0.0
        })
    }
}

fn min_eig2(a: &Sym2) -> f64 {
    let m = 0.5 * (a[0] + a[2]);
    let d = (0.25 * (a[0] - a[2]).powi(2) + a[1] * a[1]).sqrt();
    (m - d).max(0.0)
}

/// Smallest eigenvalue of a symmetric 3 × 3 in closed form (the
/// trigonometric solution of the characteristic cubic).
fn min_eig3(a: &Sym3) -> f64 {
    let [a00, a01, a02, a11, a12, a22] = *a;
    let p1 = a01 * a01 + a02 * a02 + a12 * a12;
    let q = (a00 + a11 + a22) / 3.0;
    if p1 <= 1e-300 {
        return a00.min(a11).min(a22).max(0.0);
    }
    let p2 = (a00 - q).powi(2) + (a11 - q).powi(2) + (a22 - q).powi(2) + 2.0 * p1;
    let p = (p2 / 6.0).sqrt();
    if p <= 0.0 || !p.is_finite() {
        return q.max(0.0);
    }
    // B = (A − qI)/p, r = det(B)/2
    let (b00, b11, b22) = ((a00 - q) / p, (a11 - q) / p, (a22 - q) / p);
    let (b01, b02, b12) = (a01 / p, a02 / p, a12 / p);
    let det = b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02)
        + b02 * (b01 * b12 - b11 * b02);
    let r = (0.5 * det).clamp(-1.0, 1.0);
    let phi = r.acos() / 3.0;
    // eigenvalues q + 2p cos(φ + 2πk/3); the smallest is k = 1
    (q + 2.0 * p * (phi + 2.0 * std::f64::consts::PI / 3.0).cos()).max(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;

    #[test]
    fn closed_form_eigenvalues() {
        let cases: [Matrix3<f64>; 4] = [
            Matrix3::new(2.0, 0.3, -0.1, 0.3, 1.0, 0.2, -0.1, 0.2, 0.5),
            Matrix3::new(1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0),
            Matrix3::from_diagonal_element(0.7),
            Matrix3::new(4.0, 0.0, 0.0, 0.0, 1e-6, 0.0, 0.0, 0.0, 3.0),
        ];
        for (k, m) in cases.iter().enumerate() {
            let exact = m.symmetric_eigenvalues().min().max(0.0);
            let packed = [m[(0, 0)], m[(0, 1)], m[(0, 2)], m[(1, 1)], m[(1, 2)], m[(2, 2)]];
            assert!(
                (min_eig3(&packed) - exact).abs() < 1e-9,
                "case {k}: {} vs {exact}",
                min_eig3(&packed)
            );
        }
        assert!((min_eig2(&[2.0, 1.0, 2.0]) - 1.0).abs() < 1e-12);
        assert_eq!(min_eig2(&[1.0, 1.0, 1.0]), 0.0);
        // the svec layout of qlearning: (0,0) = 0, (3,0) = 3, (3,3) = 6+5+4 = 15
        assert_eq!((svec_index(0, 0), svec_index(3, 0), svec_index(3, 3)), (0, 3, 15));
        assert_eq!(svec_index(5, 5), 20);
    }

    #[test]
    fn a_regressor_in_one_direction_is_not_exciting_and_a_rich_one_is() {
        let mut m = ExcitationMonitor::new(1.0);
        let mut sig_s = SMatrix::<f64, N_XFEAT, N_NODES>::zeros();
        let mut sig_g = [Gain::zeros(); N_NODES];
        // one direction only: rank 1, λ_min = 0
        for _ in 0..200 {
            sig_s[(0, 1)] = 1.0;
            sig_g[1][(0, 0)] = 1.0;
            m.observe(0.01, &sig_s, &sig_g);
        }
        assert!(m.value_level(1) < 1e-12 && m.advantage_level(1) < 1e-12);
        // rotating directions: full rank on node 1, nothing on node 3
        for k in 0..400 {
            let a = k as f64 * 0.37;
            sig_s[(svec_index(0, 0), 1)] = a.sin();
            sig_s[(svec_index(3, 0), 1)] = (1.7 * a).cos();
            sig_s[(svec_index(3, 3), 1)] = (2.9 * a).sin();
            sig_g[1][(0, 0)] = a.cos();
            sig_g[1][(0, 3)] = (1.3 * a).sin();
            m.observe(0.01, &sig_s, &sig_g);
        }
        assert!(m.value_level(1) > 0.05, "{}", m.value_level(1));
        assert!(m.advantage_level(1) > 0.1, "{}", m.advantage_level(1));
        // the gate agrees with the eigenvalue
        for thr in [0.0, 0.01, 0.05, 0.1, 0.2, 1.0] {
            assert_eq!(m.value_exciting(1, thr), m.value_level(1) > thr, "{thr}");
            assert_eq!(m.advantage_exciting(1, thr), m.advantage_level(1) > thr, "{thr}");
        }
        assert!(!m.value_exciting(3, 0.0) && !m.advantage_exciting(3, 0.0));
        assert_eq!((m.value_level(3), m.advantage_level(3)), (0.0, 0.0));
        // forgetting: silence for a few windows
        sig_s.fill(0.0);
        sig_g = [Gain::zeros(); N_NODES];
        let before = m.advantage_level(1);
        for _ in 0..1000 {
            m.observe(0.01, &sig_s, &sig_g);
        }
        // ten windows: e^-10
        assert!(m.advantage_level(1) < 1e-4 * before, "{}", m.advantage_level(1));
    }
}
