//! Recursive least squares for the value–advantage critic: the same
//! Bellman residual (15)–(16) as the gradient law (20), solved for the
//! critic weights that fit every interval seen so far instead of stepping
//! down its gradient.
//!
//! Why: the off-policy residual's regressor is badly conditioned in flight.
//! During the PD law's transients e_v and e_p are nearly collinear (the
//! slow closed-loop pole), so the advantage block's velocity column is
//! excited far less than its position column; a normalised gradient moves
//! along the weak direction at a rate proportional to its eigenvalue and
//! stalls (k_d of the greedy gain stopped at 2.9 against the 2.1 of one
//! exact policy-evaluation step). Least squares weights each direction by
//! the information in it (Ioannou & Sun, ch. 4.3: least squares with
//! forgetting and a bounded covariance), which is the evaluation step of
//! off-policy policy iteration (Jiang & Jiang 2012) run recursively.
//!
//! Structure: the critic is restricted to the set the actor is projected
//! onto (`safety.isotropic`: one law on every axis, no cross terms), which
//! holds the optimum because M, R and P(T) are isotropic. Per basis node j:
//! - value S_j = [[a_j I, b_j I], [b_j I, c_j I]]: ½x̄ᵀS_jx̄ = ½a_j|e_p|² +
//!   b_j e_p·e_v + ½c_j|e_v|²;
//! - advantage G_j = Q_ux,j = [g_p,j I, g_v,j I] (Q_uu = R as (8) states).
//!
//! Five weights per node, θ ∈ ℝ²⁵. The terminal node's value is P(T)
//! exactly — (17) imposed as a constraint rather than a penalty — so its
//! three value weights carry no covariance and never move.
//!
//! Per interval the measurement is θᵀφ = −∫cost with the rate-form
//! regressor φ (see [`QLearner`](super::QLearner)), weighted by the same
//! normaliser as (20), 1/(1 + s²|φ|²). The covariance is forgotten with a
//! time constant (the critic evaluates an actor that moves) only while its
//! trace is below a bound, so directions the data does not excite do not
//! wind up. Dense fixed-size algebra on a 25 × 25: about 2 000 flops per
//! interval, no allocation.
//!
//! With `least_squares.instrument` the same measurement is solved by
//! recursive instrumental variables ([`LsCritic::update_iv`]): least
//! squares on the Bellman residual is biased when the regressor carries
//! the noise of the interval's end (the errors-in-variables bias, towards
//! a softer greedy gain in flight); the interval's start features
//! instrument the value block instead. On by default since 2026-12-24 (with
//! the whitened actor, plain least squares ends five flights at a gain
//! error no better than the PD law's); on the noise-free double integrator
//! it identifies less well than plain least squares (BENCHMARKS.md).
//!
//! [`LsCritic::readout`] is what the rest of the learner sees: the estimate
//! (value and advantage) at the nodes whose advantage block is identified
//! (its variance below a fraction of the prior), the weights of the last
//! reset elsewhere. The flight's data never identify the late nodes
//! (τ ≥ 0.75) by themselves; with independent nodes the raw estimate's
//! greedy gain there wandered to 5–24 against a Riccati gain of 1.9 → 0.
//! With `node_correlation_tau` the advantage weights' prior is correlated
//! over the nodes, so what the early nodes learn lowers a late advantage
//! block's variance too and moves its estimate with it. The value blocks
//! stay independent, and a late node's value, read out with its advantage,
//! is the raw estimate of weakly informative data (reading it out on its
//! own variance, or correlating the values too, was tried: BENCHMARKS.md).
//!
//! With `input_structure`, the terminal node, whose value is P(T) but
//! whose advantage no data identify, reads G = B̂ᵀP(T), the input matrix B̂
//! fitted to the nodes where both blocks are identified
//! ([`LsCritic::input_matrix`]): the Q-function of ẋ = f(x) + Bu has
//! Q_ux(τ) = BᵀS(τ) with one B. The interior nodes keep the rule above.

use super::bases::{NODE_TAU, N_NODES};
use super::params::LeastSquaresParams;
use super::qlearning::{Gain, XBar, N_XFEAT};
use super::svec::{smat, svec};
use nalgebra::{Matrix2, Matrix6, SMatrix, SVector, Vector2};

/// With `least_squares.instrument`, the value block's instrument is the
/// interval's start features per this time (s), so that it has the scale
/// of the rate-form regressor (features per second).
pub const INSTRUMENT_TIME_S: f64 = 1.0;

/// The longest `node_correlation_tau` accepted: longer, the nodes'
/// correlation rounds towards 1 and the prior towards singular.
pub const MAX_NODE_CORRELATION_TAU: f64 = 1.0e3;

/// Weights per node: a, b, c of S_j, then g_p, g_v of G_j.
pub const PER_NODE: usize = 5;
/// Length of θ.
pub const N_THETA: usize = PER_NODE * N_NODES;
/// The critic weights θ, and a regressor of the same length.
pub type Theta = SVector<f64, N_THETA>;
type Covariance = SMatrix<f64, N_THETA, N_THETA>;

/// The value features of x̄ under the isotropic structure:
/// (½|e_p|², e_p·e_v, ½|e_v|²).
pub fn value_feature(x: &XBar) -> [f64; 3] {
    let (p, v) = (x.fixed_rows::<3>(0), x.fixed_rows::<3>(3));
    [0.5 * p.norm_squared(), p.dot(&v), 0.5 * v.norm_squared()]
}

/// The advantage features of an off-policy correction regressor C (3 × 6,
/// its inner product with G is the correction): (Σ_i C[i, i], Σ_i C[i, i+3]).
pub fn advantage_feature(c: &Gain) -> [f64; 2] {
    let mut f = [0.0; 2];
    for i in 0..3 {
        f[0] += c[(i, i)];
        f[1] += c[(i, i + 3)];
    }
    f
}

/// ½svec(S) of S = [[a I, b I], [b I, c I]].
pub fn value_weights(a: f64, b: f64, c: f64) -> SVector<f64, N_XFEAT> {
    let mut s = Matrix6::zeros();
    for i in 0..3 {
        s[(i, i)] = a;
        s[(i + 3, i + 3)] = c;
        s[(i, i + 3)] = b;
        s[(i + 3, i)] = b;
    }
    svec(&s) * 0.5
}

/// G = [g_p I, g_v I].
pub fn advantage_weights(g_p: f64, g_v: f64) -> Gain {
    let mut g = Gain::zeros();
    for i in 0..3 {
        g[(i, i)] = g_p;
        g[(i, i + 3)] = g_v;
    }
    g
}

/// The isotropic weights nearest (Frobenius) to a node's ½svec(S) and G:
/// the means of the diagonal entries of each block.
pub fn node_theta(s_half: &SVector<f64, N_XFEAT>, g: &Gain) -> [f64; PER_NODE] {
    let s: Matrix6<f64> = smat(&(s_half * 2.0));
    let mean = |f: &dyn Fn(usize) -> f64| (0..3).map(f).sum::<f64>() / 3.0;
    [
        mean(&|i| s[(i, i)]),
        mean(&|i| s[(i, i + 3)]),
        mean(&|i| s[(i + 3, i + 3)]),
        mean(&|i| g[(i, i)]),
        mean(&|i| g[(i, i + 3)]),
    ]
}

/// The recursive least-squares state: θ and its covariance.
#[derive(Debug, Clone, PartialEq)]
pub struct LsCritic {
    params: LeastSquaresParams,
    theta: Theta,
    /// θ at the last reset: what an unidentified node reads out.
    theta_ref: Theta,
    cov: Covariance,
}

impl LsCritic {
    /// θ and the prior covariance: p0 on the diagonal of every weight but
    /// the terminal node's value, and across the nodes' advantage weights
    /// p0·exp(−|τ_i − τ_j|/ℓ) (ℓ = `node_correlation_tau`; 0 = none).
    pub fn new(params: LeastSquaresParams, theta: Theta) -> Self {
        let mut c = Self { params, theta, theta_ref: theta, cov: Covariance::zeros() };
        c.reset(theta);
        c
    }

    /// Start over from θ with the prior covariance.
    pub fn reset(&mut self, theta: Theta) {
        self.theta = theta;
        self.theta_ref = theta;
        self.cov = Covariance::zeros();
        for k in 0..N_THETA {
            if !is_fixed(k) {
                self.cov[(k, k)] = self.params.p0;
            }
        }
        let ell = self.params.node_correlation_tau;
        if ell > 0.0 {
            for (i, j) in (0..N_NODES).flat_map(|i| (0..N_NODES).map(move |j| (i, j))) {
                if i != j {
                    let rho = (-(NODE_TAU[i] - NODE_TAU[j]).abs() / ell).exp();
                    for c in 3..PER_NODE {
                        self.cov[(i * PER_NODE + c, j * PER_NODE + c)] = self.params.p0 * rho;
                    }
                }
            }
        }
    }

    pub fn theta(&self) -> &Theta {
        &self.theta
    }

    /// The advantage block's variance at node j relative to its prior
    /// (1 = nothing learned there or at a correlated node, → 0 as the data
    /// identify it).
    pub fn advantage_uncertainty(&self, j: usize) -> f64 {
        let k = j * PER_NODE + 3;
        (self.cov[(k, k)] + self.cov[(k + 1, k + 1)]) / (2.0 * self.params.p0)
    }

    /// The value block's variance at node j relative to its prior (0 at
    /// the terminal node, whose value is P(T)).
    pub fn value_uncertainty(&self, j: usize) -> f64 {
        let k = j * PER_NODE;
        (0..3).map(|c| self.cov[(k + c, k + c)]).sum::<f64>() / (3.0 * self.params.p0)
    }

    /// The input matrix B = [β_p I; β_v I] fitted to the non-terminal
    /// nodes whose value and advantage blocks are both identified (variance
    /// below `certainty`): per axis G_j = S_j β with S_j = [[a, b], [b, c]],
    /// so β minimises Σ_j |S_j β − g_j|². None without such a node or when
    /// the fit is singular or not finite.
    pub fn input_matrix(&self, certainty: f64) -> Option<[f64; 2]> {
        let (mut normal, mut rhs, mut used) = (Matrix2::zeros(), Vector2::zeros(), 0);
        for j in 0..N_NODES - 1 {
            if self.advantage_uncertainty(j) < certainty && self.value_uncertainty(j) < certainty {
                let t = &self.theta.as_slice()[j * PER_NODE..(j + 1) * PER_NODE];
                let s = Matrix2::new(t[0], t[1], t[1], t[2]);
                normal += s * s;
                rhs += s * Vector2::new(t[3], t[4]);
                used += 1;
            }
        }
        if used == 0 {
            return None;
        }
        let beta = normal.cholesky()?.solve(&rhs);
        beta.iter().all(|v| v.is_finite()).then(|| [beta[0], beta[1]])
    }

    /// With `input_structure`, the input matrix that the terminal node's
    /// advantage is read from: Some while that advantage is not identified
    /// by its own data and B̂ is ([`Self::input_matrix`]).
    pub fn terminal_structure(&self, certainty: f64) -> Option<[f64; 2]> {
        let unidentified = self.advantage_uncertainty(N_NODES - 1) >= certainty;
        if self.params.input_structure && unidentified {
            self.input_matrix(certainty)
        } else {
            None
        }
    }

    /// θ where the node's advantage block is identified (uncertainty below
    /// `certainty`); with `input_structure`, at the terminal node otherwise
    /// G = B̂ᵀP(T) (its value, P(T), is fixed); the reset's θ elsewhere.
    /// Only the terminal node: an interior node's value is the raw estimate
    /// of data that say little about it (reading it out on its own variance
    /// was tried and undone, see the module doc).
    pub fn readout(&self, certainty: f64) -> Theta {
        let mut out = self.theta_ref;
        for j in 0..N_NODES {
            if self.advantage_uncertainty(j) < certainty {
                let k = j * PER_NODE;
                for c in 0..PER_NODE {
                    out[k + c] = self.theta[k + c];
                }
            }
        }
        if let Some([bp, bv]) = self.terminal_structure(certainty) {
            let k = (N_NODES - 1) * PER_NODE;
            let (a, b, c) = (self.theta[k], self.theta[k + 1], self.theta[k + 2]);
            out[k + 3] = a * bp + b * bv;
            out[k + 4] = b * bp + c * bv;
        }
        out
    }

    /// One measurement θᵀφ ≈ y by recursive instrumental variables, the
    /// instrument `z` correlated with φ but not with the measurement's
    /// error (Ljung, ch. 7.6): K = Pz / (1/w + φᵀPz), θ += K(y − θᵀφ),
    /// P −= KφᵀP. P is then not symmetric; its diagonal still falls as the
    /// data identify a weight. Forgetting as [`Self::update`]. Returns
    /// false, changing nothing, when φᵀPz < 0 or the result would not be
    /// finite.
    pub fn update_iv(&mut self, phi: &Theta, z: &Theta, y: f64, weight: f64, dt: f64) -> bool {
        let p_z = self.cov * z;
        // An instrument that disagrees with the regressor under P is
        // refused: the gain would have no sign to trust (with both learning
        // options on, the double integrator tripped its fallback without
        // this).
        let agreement = phi.dot(&p_z);
        let den = 1.0 / weight + agreement;
        if !(den.is_finite() && agreement >= 0.0) {
            return false;
        }
        let gain = p_z / den;
        let theta = self.theta + gain * (y - self.theta.dot(phi));
        if !theta.iter().all(|v| v.is_finite()) {
            return false;
        }
        self.theta = theta;
        let phi_p = self.cov.tr_mul(phi);
        self.cov -= gain * phi_p.transpose();
        self.forget(dt);
        true
    }

    /// P / λ while tr P is below the bound.
    fn forget(&mut self, dt: f64) {
        if self.params.forgetting_s > 0.0 && self.cov.trace() < self.params.trace_max {
            self.cov *= (dt / self.params.forgetting_s).exp();
        }
    }

    /// trace of the covariance (the remaining uncertainty).
    pub fn trace(&self) -> f64 {
        self.cov.trace()
    }

    /// One measurement θᵀφ ≈ y with weight `weight`, over an interval of
    /// `dt` seconds (the forgetting). Returns false, changing nothing, when
    /// the result would not be finite.
    pub fn update(&mut self, phi: &Theta, y: f64, weight: f64, dt: f64) -> bool {
        let p_phi = self.cov * phi;
        let den = 1.0 / weight + phi.dot(&p_phi);
        if !(den.is_finite() && den > 0.0) {
            return false;
        }
        let err = y - self.theta.dot(phi);
        let gain = p_phi / den;
        let theta = self.theta + gain * err;
        if !theta.iter().all(|v| v.is_finite()) {
            return false;
        }
        self.theta = theta;
        self.cov -= gain * p_phi.transpose();
        self.forget(dt);
        // keep the covariance symmetric against round-off
        let sym = (self.cov + self.cov.transpose()) * 0.5;
        self.cov = sym;
        true
    }
}

/// The terminal node's value weights are P(T), fixed.
fn is_fixed(k: usize) -> bool {
    k / PER_NODE == N_NODES - 1 && k % PER_NODE < 3
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> LeastSquaresParams {
        LeastSquaresParams {
            forgetting_s: 0.0,
            trace_max: 1.0e5,
            node_correlation_tau: 0.0,
            ..LeastSquaresParams::default()
        }
    }

    #[test]
    fn isotropic_weights_round_trip() {
        let s = value_weights(3.0, -1.5, 7.0);
        let g = advantage_weights(40.0, 60.0);
        assert_eq!(node_theta(&s, &g), [3.0, -1.5, 7.0, 40.0, 60.0]);
        // ½x̄ᵀSx̄ = ½a|p|² + b p·v + ½c|v|²
        let x = XBar::from_column_slice(&[1.0, -0.5, 0.2, 0.3, 0.1, -0.4]);
        let f = value_feature(&x);
        let fx: SVector<f64, N_XFEAT> = super::super::svec::quad_feature(&x);
        let direct = s.dot(&fx);
        assert!((direct - (3.0 * f[0] - 1.5 * f[1] + 7.0 * f[2])).abs() < 1e-12);
    }

    #[test]
    fn exact_data_is_fitted_and_the_terminal_value_never_moves() {
        let mut truth = Theta::zeros();
        for k in 0..N_THETA {
            truth[k] = 1.0 + k as f64;
        }
        let mut start = Theta::zeros();
        for k in 0..N_THETA {
            if is_fixed(k) {
                start[k] = truth[k];
            }
        }
        let mut c = LsCritic::new(params(), start);
        // pseudo-random regressors
        let mut s = 0.123_f64;
        for _ in 0..400 {
            let mut phi = Theta::zeros();
            for k in 0..N_THETA {
                s = (s * 9301.0 + 0.49297).fract();
                phi[k] = s - 0.5;
            }
            assert!(c.update(&phi, truth.dot(&phi), 1.0, 0.01));
        }
        assert!((c.theta() - truth).norm() < 1e-3 * truth.norm(), "{}", c.theta() - truth);
        for k in 0..N_THETA {
            if is_fixed(k) {
                assert_eq!(c.theta()[k], truth[k]);
            }
        }
    }

    /// Errors in the regressor (what a noisy interval end puts there) bias
    /// least squares towards zero; an instrument correlated with the true
    /// regressor but not with those errors removes the bias.
    #[test]
    fn instrumental_variables_remove_the_bias_of_a_noisy_regressor() {
        let mut truth = Theta::zeros();
        for k in 0..N_THETA {
            truth[k] = 1.0 + (k % 4) as f64;
        }
        let start = Theta::from_fn(|k, _| if is_fixed(k) { truth[k] } else { 0.0 });
        let (mut ls, mut iv) = (LsCritic::new(params(), start), LsCritic::new(params(), start));
        let mut s = 0.123_f64;
        let mut next = || {
            s = (s * 9301.0 + 0.49297).fract();
            s - 0.5
        };
        let mut refused = 0;
        for _ in 0..6_000 {
            let clean = Theta::from_fn(|_, _| next());
            let noisy = clean + Theta::from_fn(|_, _| 0.5 * next());
            let instrument = clean + Theta::from_fn(|_, _| 0.5 * next());
            let y = truth.dot(&clean);
            assert!(ls.update(&noisy, y, 1.0, 0.01));
            // (an instrument the regressor's noise turns against it makes
            // the denominator negative: refused, nothing changed)
            refused += usize::from(!iv.update_iv(&noisy, &instrument, y, 1.0, 0.01));
        }
        assert!(refused < 60, "{refused} of 6 000 refused");
        let free = |c: &LsCritic| {
            (0..N_THETA)
                .filter(|&k| !is_fixed(k))
                .map(|k| (c.theta()[k] - truth[k]).powi(2))
                .sum::<f64>()
                .sqrt()
        };
        let scale = truth.norm();
        assert!(free(&ls) > 0.1 * scale, "least squares unbiased? {}", free(&ls) / scale);
        assert!(free(&iv) < 0.05 * scale, "instrumental variables {}", free(&iv) / scale);
        for k in (0..N_THETA).filter(|&k| is_fixed(k)) {
            assert_eq!(iv.theta()[k], truth[k]);
        }
    }

    #[test]
    fn only_identified_nodes_read_out_the_estimate() {
        let mut c = LsCritic::new(params(), Theta::zeros());
        let (g1_p, g1_v) = (PER_NODE + 3, PER_NODE + 4);
        for k in 0..200 {
            // rich data on node 0's advantage block
            let mut phi = Theta::zeros();
            phi[3] = 1.0 + (k % 3) as f64;
            phi[4] = 1.0 - (k % 5) as f64 * 0.3;
            c.update(&phi, 2.0 * phi[3] + 3.0 * phi[4], 1.0, 0.01);
            // a faint signal on node 1's: the estimate moves, the data do
            // not identify it
            let mut phi = Theta::zeros();
            phi[g1_p] = 0.01;
            c.update(&phi, 0.5, 1.0, 0.01);
        }
        assert!(c.advantage_uncertainty(0) < 0.01, "{}", c.advantage_uncertainty(0));
        assert!(c.advantage_uncertainty(1) > 0.1, "{}", c.advantage_uncertainty(1));
        assert!(c.theta()[g1_p] > 10.0, "{}", c.theta()[g1_p]);
        let out = c.readout(0.1);
        assert!((out[3] - 2.0).abs() < 1e-3 && (out[4] - 3.0).abs() < 1e-3, "{out}");
        assert_eq!((out[g1_p], out[g1_v]), (0.0, 0.0), "node 1 reads the reset's weights");
        // with no certainty required, the raw estimate
        assert_eq!(c.readout(f64::INFINITY), *c.theta());
    }

    /// (15)'s structure Q_ux = BᵀS: with nodes 0 and 1 identified (value
    /// and advantage) on data of one B, the terminal node, which no data
    /// reach, reads G = B̂ᵀS(T); the unvisited interior nodes, whose start
    /// weights do not fit that B, neither enter the fit nor change; without
    /// the structure the terminal node reads the reset's weights.
    #[test]
    fn the_input_matrix_carries_to_the_terminal_node() {
        let beta = [0.05, 0.8];
        let node = |a: f64, b: f64, c: f64| {
            [a, b, c, a * beta[0] + b * beta[1], b * beta[0] + c * beta[1]]
        };
        let terminal = N_NODES - 1;
        let mut truth = Theta::zeros();
        for (j, w) in [(0, node(30.0, 16.0, 36.0)), (1, node(40.0, 26.0, 42.0))] {
            truth.as_mut_slice()[j * PER_NODE..(j + 1) * PER_NODE].copy_from_slice(&w);
        }
        // S(T) with a cross term (the readout's b terms count), and interior
        // nodes 2, 3 whose start weights are far from B̂ᵀS
        let s_t = [100.0, 5.0, 10.0];
        let mut start = Theta::zeros();
        start.as_mut_slice()[terminal * PER_NODE..terminal * PER_NODE + 3].copy_from_slice(&s_t);
        for j in [2, 3] {
            start.as_mut_slice()[j * PER_NODE..(j + 1) * PER_NODE]
                .copy_from_slice(&[50.0, 1.0, 5.0, 40.0, 60.0]);
        }
        for k in (0..N_THETA).filter(|&k| is_fixed(k)) {
            truth[k] = start[k];
        }
        let learn = |input_structure: bool| {
            let mut c = LsCritic::new(LeastSquaresParams { input_structure, ..params() }, start);
            let mut s = 0.321_f64;
            for _ in 0..400 {
                let mut phi = Theta::zeros();
                for k in 0..2 * PER_NODE {
                    s = (s * 9301.0 + 0.49297).fract();
                    phi[k] = s - 0.5;
                }
                assert!(c.update(&phi, truth.dot(&phi), 1.0, 0.01));
            }
            c
        };
        let c = learn(true);
        let got = c.input_matrix(0.1).expect("two identified nodes");
        assert!((got[0] - beta[0]).abs() < 1e-4 && (got[1] - beta[1]).abs() < 1e-4, "{got:?}");
        assert_eq!(c.terminal_structure(0.1), Some(got));
        let out = c.readout(0.1);
        let k = terminal * PER_NODE;
        let (g_p, g_v) = (s_t[0] * beta[0] + s_t[1] * beta[1], s_t[1] * beta[0] + s_t[2] * beta[1]);
        assert!((out[k + 3] - g_p).abs() < 0.02, "g_p(T) {} vs {g_p}", out[k + 3]);
        assert!((out[k + 4] - g_v).abs() < 0.02, "g_v(T) {} vs {g_v}", out[k + 4]);
        for j in [2, 3] {
            let r = j * PER_NODE;
            assert_eq!(out.rows(r, PER_NODE), start.rows(r, PER_NODE), "node {j}");
        }
        let off = learn(false);
        assert_eq!(off.terminal_structure(0.1), None);
        assert_eq!(off.readout(0.1)[k + 3], 0.0);
    }

    /// The correlated prior: data that identify one node's advantage
    /// carry to the nodes the data never reach, as far as the prior's
    /// correlation says, and nowhere with independent nodes.
    #[test]
    fn a_correlated_prior_carries_one_nodes_gain_to_the_unvisited_nodes() {
        let late = 2 * PER_NODE + 3; // τ = ¾, g_p
        let learn = |ell: f64| {
            let p = LeastSquaresParams { node_correlation_tau: ell, ..params() };
            let mut c = LsCritic::new(p, Theta::zeros());
            for k in 0..200 {
                // rich data on node 1 (τ = ½) alone: g_p = 2, g_v = 3
                let mut phi = Theta::zeros();
                phi[PER_NODE + 3] = 1.0 + (k % 3) as f64;
                phi[PER_NODE + 4] = 1.0 - (k % 5) as f64 * 0.3;
                assert!(c.update(
                    &phi,
                    2.0 * phi[PER_NODE + 3] + 3.0 * phi[PER_NODE + 4],
                    1.0,
                    0.01
                ));
            }
            c
        };
        let independent = learn(0.0);
        assert_eq!(independent.advantage_uncertainty(2), 1.0);
        assert_eq!(independent.theta()[late], 0.0);
        let correlated = learn(8.0);
        // ρ(½, ¾) = e^(−0.25/8): variance 1 − ρ² of the prior's
        let rho = (-0.25_f64 / 8.0).exp();
        let u = correlated.advantage_uncertainty(2);
        assert!((u - (1.0 - rho * rho)).abs() < 0.01, "{u}");
        assert!(u < 0.3, "τ = ¾ not read out at the default certainty: {u}");
        assert!(
            (correlated.theta()[late] - 2.0 * rho).abs() < 0.01,
            "{}",
            correlated.theta()[late]
        );
        // the value weights stay independent
        assert_eq!(correlated.theta()[2 * PER_NODE], 0.0);
    }

    /// The prior covariance is symmetric and positive definite over the
    /// range of correlation lengths the configuration accepts.
    #[test]
    fn the_correlated_prior_is_positive_definite() {
        for ell in [0.0, 0.1, 1.0, 8.0, 100.0, MAX_NODE_CORRELATION_TAU] {
            let c = LsCritic::new(
                LeastSquaresParams { node_correlation_tau: ell, ..params() },
                Theta::zeros(),
            );
            let free: Vec<usize> = (0..N_THETA).filter(|&k| !is_fixed(k)).collect();
            let m = nalgebra::DMatrix::from_fn(free.len(), free.len(), |i, j| {
                c.cov[(free[i], free[j])]
            });
            assert_eq!(m, m.transpose(), "ℓ = {ell}");
            assert!(m.cholesky().is_some(), "ℓ = {ell}");
        }
    }

    #[test]
    fn forgetting_is_bounded_in_unexcited_directions() {
        let p = LeastSquaresParams {
            p0: 10.0,
            forgetting_s: 1.0,
            trace_max: 500.0,
            ..LeastSquaresParams::default()
        };
        let mut c = LsCritic::new(p, Theta::zeros());
        let mut phi = Theta::zeros();
        phi[0] = 1.0; // one direction only
        for _ in 0..10_000 {
            c.update(&phi, 0.0, 1.0, 0.01);
        }
        assert!(c.trace() < 500.0 * 1.02, "wound up: {}", c.trace());
    }
}
