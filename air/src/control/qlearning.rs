//! The continuous-time Q-learning actor-critic of the seed, equations
//! (7)–(21), on the finite horizon [t_k, t_k + T].
//!
//! - x̄ = [p − p_r; v − v_r] ∈ ℝ⁶, u ∈ ℝ³ (mass-normalised force minus
//!   gravity), U = [x̄; u] ∈ ℝ⁹, critic feature `U ⊗ₛ U = svec(UUᵀ)` ∈ ℝ⁴⁵.
//! - Critic (13): `Q̂ = Ŵ_cᵀ ν(t)(U ⊗ₛ U) = Σ_j b_j(τ) Ŵ_c[:, j]ᵀ svec(UUᵀ)`,
//!   the hat basis of [`super::bases`]; actor (14): `û = Σ_j b_j(τ) Ŵ_a,jᵀ x̄`.
//! - e_c1 (16): `Ŵ_cᵀσ + ½∫(x̄ᵀMx̄ + uᵀRu)` over the measured Δt (x̄
//!   trapezoidal, u held over the interval as it was applied), optionally as
//!   a rate (σ/Δt, e_c1/Δt; see [`LearningParams::ec1_rate_form`]).
//! - e_c2 (17), active: the terminal condition `Q(x̄; u*; T) = ½x̄ᵀP(T)x̄` of
//!   (15), imposed on the current sample x̄(t) with the bases at the horizon
//!   end, σ_f = ν(T)(U_f ⊗ₛ U_f), U_f = [x̄; û(x̄; T)]: the measured state is
//!   used as a regressor for the terminal node. Evaluating (17) literally with
//!   ν(t) would pull Q̂ towards ½x̄ᵀP(T)x̄ at every τ, i.e. contradict (16)
//!   everywhere except at τ = 1.
//! - e_a (18) with Q̂_uu⁻¹Q̂_ux read off the critic at τ.
//! - (20)–(21) by Euler at the measured Δt, written as gradient descent on
//!   (19) (the sign of the e_c2 term in the printed (20) would be ascent for
//!   e_c2 as defined in (17)); the actor step is normalised by 1 + x̄ᵀx̄ like
//!   the reference.
//! - Order per update (Algorithm 1): û(t) from the current actor (+ probing),
//!   limited by the caller; critic on U(t) = [x̄(t); u_applied(t)]; actor; the
//!   improved actor acts from the next update on.
//!
//! Initial (and fallback) weights: the PD law u = −K₀x̄, K₀ = [k_p I, k_d I],
//! and the critic consistent with it, `Q̄₀ = [[P(T) + K₀ᵀRK₀, K₀ᵀR], [RK₀, R]]`
//! at every node (Q_uu = R as (8) requires; Q̂_uu⁻¹Q̂_ux = K₀).

use super::bases::{hat_basis, N_NODES};
use super::params::{CriticForm, LearningParams, ParamError};
use super::svec::{quad_feature, smat, svec};
use nalgebra::{Matrix3, Matrix6, SMatrix, SVector, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// State error dimension n.
pub const N_X: usize = 6;
/// Input dimension m.
pub const N_IN: usize = 3;
/// Augmented dimension n + m.
pub const N_AUG: usize = 9;
/// Critic feature length (n + m)(n + m + 1)/2.
pub const N_FEAT: usize = 45;
/// svec length of a 6 × 6 (the value part in value–advantage coordinates).
pub const N_XFEAT: usize = 21;

pub type XBar = SVector<f64, N_X>;
pub type AugState = SVector<f64, N_AUG>;
pub type Feature = SVector<f64, N_FEAT>;
/// Critic weights, column j = node j (½ svec(Q̄_j)).
pub type CriticWeights = SMatrix<f64, N_FEAT, N_NODES>;
/// Actor weights per node, W_a,j ∈ ℝ⁶ˣ³.
pub type ActorWeights = [SMatrix<f64, N_X, N_IN>; N_NODES];
/// A 3 × 6 feedback gain (u = gain · x̄).
pub type Gain = SMatrix<f64, N_IN, N_X>;
pub type QBar = SMatrix<f64, N_AUG, N_AUG>;

/// Weights that [`QLearner::set_weights`] refuses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum WeightsError {
    #[error("critic node {node}: Q_uu is not positive definite")]
    QuuNotPositiveDefinite { node: usize },
}

#[derive(Debug, Clone, Copy)]
struct Sample {
    t: f64,
    b: SVector<f64, N_NODES>,
    xbar: XBar,
    u: Vector3<f64>,
    u_hat: Vector3<f64>,
    feat: Feature,
}

/// Probing noise for one horizon: per axis, three sinusoids.
#[derive(Debug, Clone, Copy)]
struct Probing {
    freq_hz: [[f64; 3]; 3],
    phase: [[f64; 3]; 3],
}

/// What one learning step produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LearnStep {
    /// The applied (limited) u.
    pub u: Vector3<f64>,
    /// Q̂(x̄; u; t) (13) at this update, before the weight step.
    pub q_hat: f64,
    pub e_c1: f64,
    pub e_c2: f64,
    pub e_a: Vector3<f64>,
    /// τ = (t − t_k)/T.
    pub tau: f64,
    /// The weights were updated at this step.
    pub learned: bool,
    /// A new horizon started at this step.
    pub new_horizon: bool,
    /// The fallback (initial law, learning off) is active.
    pub fallback: bool,
}

/// The actor-critic. Plain data; allocation free per update.
#[derive(Debug, Clone)]
pub struct QLearner {
    params: LearningParams,
    p_terminal: Matrix6<f64>,
    m: Matrix6<f64>,
    r: Matrix3<f64>,
    r_inv: Matrix3<f64>,
    gain0: Gain,
    wc0: CriticWeights,
    wa0: ActorWeights,
    wc: CriticWeights,
    wa: ActorWeights,
    /// Value–advantage coordinates of the critic (CriticForm::ValueAdvantage):
    /// ½svec(S_j) and G_j = Q_ux,j per node.
    va_s: SMatrix<f64, N_XFEAT, N_NODES>,
    va_g: [Gain; N_NODES],
    va_s0: SMatrix<f64, N_XFEAT, N_NODES>,
    va_g0: [Gain; N_NODES],
    /// Q_uu,j per node: R unless [`QLearner::set_weights`] supplied another
    /// (the value–advantage update never changes it).
    va_quu: [Matrix3<f64>; N_NODES],
    t_k: f64,
    started: bool,
    prev: Option<Sample>,
    fallback: bool,
    learning_enabled: bool,
    probing_enabled: bool,
    rng: ChaCha8Rng,
    probing: Probing,
}

impl QLearner {
    pub fn new(params: &LearningParams) -> Result<Self, ParamError> {
        params.validate()?;
        let p = *params;
        let p_terminal = Matrix6::from_diagonal(&XBar::from_column_slice(&p.p_terminal_diag));
        let m = Matrix6::from_diagonal(&XBar::from_column_slice(&p.m_diag));
        let r = Matrix3::from_diagonal(&Vector3::from_column_slice(&p.r_diag));
        let mut gain0 = Gain::zeros();
        for i in 0..3 {
            gain0[(i, i)] = -p.kp_init;
            gain0[(i, i + 3)] = -p.kd_init;
        }
        let k0 = -gain0;
        let mut q0 = QBar::zeros();
        q0.fixed_view_mut::<6, 6>(0, 0).copy_from(&(p_terminal + k0.transpose() * r * k0));
        q0.fixed_view_mut::<3, 6>(6, 0).copy_from(&(r * k0));
        q0.fixed_view_mut::<6, 3>(0, 6).copy_from(&(k0.transpose() * r));
        q0.fixed_view_mut::<3, 3>(6, 6).copy_from(&r);
        let w0: Feature = svec(&q0) * 0.5;
        let mut wc0 = CriticWeights::zeros();
        for j in 0..N_NODES {
            wc0.set_column(j, &w0);
        }
        let wa0 = [gain0.transpose(); N_NODES];
        let s0: SVector<f64, N_XFEAT> = svec(&p_terminal) * 0.5;
        let mut va_s0 = SMatrix::<f64, N_XFEAT, N_NODES>::zeros();
        for j in 0..N_NODES {
            va_s0.set_column(j, &s0);
        }
        let va_g0 = [r * k0; N_NODES];
        let mut rng = ChaCha8Rng::seed_from_u64(p.probing_seed);
        let probing = draw_probing(&mut rng);
        Ok(Self {
            params: p,
            p_terminal,
            m,
            r,
            r_inv: Matrix3::from_diagonal(&Vector3::from_iterator(
                p.r_diag.iter().map(|v| 1.0 / v),
            )),
            gain0,
            wc0,
            wa0,
            wc: wc0,
            wa: wa0,
            va_s: va_s0,
            va_g: va_g0,
            va_s0,
            va_g0,
            va_quu: [r; N_NODES],
            t_k: 0.0,
            started: false,
            prev: None,
            fallback: false,
            learning_enabled: true,
            probing_enabled: true,
            rng,
            probing,
        })
    }

    pub fn params(&self) -> &LearningParams {
        &self.params
    }

    /// Back to the initial weights (the PD law) and clear the fallback; the
    /// next step starts a new horizon. Algorithm 1 never does this between
    /// waypoints (see [`QLearner::restart`]).
    pub fn reset_weights(&mut self) {
        self.wc = self.wc0;
        self.wa = self.wa0;
        self.va_s = self.va_s0;
        self.va_g = self.va_g0;
        self.va_quu = [self.r; N_NODES];
        self.fallback = false;
        self.restart();
    }

    /// Forget the horizon and the last sample, keeping every weight: the
    /// next step starts a new horizon.
    pub fn restart(&mut self) {
        self.started = false;
        self.prev = None;
    }

    /// Start a new horizon at `t` keeping the learned weights.
    pub fn new_horizon(&mut self, t: f64) {
        self.t_k = t;
        self.started = true;
        self.prev = None;
        self.probing = draw_probing(&mut self.rng);
    }

    /// Enable or disable the weight updates (the policy still acts).
    pub fn set_learning_enabled(&mut self, on: bool) {
        self.learning_enabled = on;
    }

    /// Enable or disable the probing noise.
    pub fn set_probing_enabled(&mut self, on: bool) {
        self.probing_enabled = on;
    }

    pub fn critic_weights(&self) -> &CriticWeights {
        &self.wc
    }

    pub fn actor_weights(&self) -> &ActorWeights {
        &self.wa
    }

    /// Replace the weights (warm start from a stored solution, analysis):
    /// every block of each Q̄_j, Q_uu included, is taken as given. A Q_uu,j
    /// that is not positive definite is refused (the greedy gain
    /// −Q_uu⁻¹Q_ux would not exist) and nothing changes; non-finite or
    /// out-of-bound weights trip the fallback.
    pub fn set_weights(
        &mut self,
        wc: &CriticWeights,
        wa: &ActorWeights,
    ) -> Result<(), WeightsError> {
        let mut quu = [Matrix3::zeros(); N_NODES];
        for (j, q) in quu.iter_mut().enumerate() {
            let qbar: QBar = smat(&(wc.column(j) * 2.0).into_owned());
            *q = qbar.fixed_view::<3, 3>(6, 6).into_owned();
            if q.cholesky().is_none() {
                return Err(WeightsError::QuuNotPositiveDefinite { node: j });
            }
        }
        self.wc = *wc;
        self.wa = *wa;
        self.va_quu = quu;
        // value–advantage coordinates of the same Q̄_j
        for (j, wa_j) in wa.iter().enumerate() {
            let q: QBar = smat(&(wc.column(j) * 2.0).into_owned());
            let g: Gain = q.fixed_view::<3, 6>(6, 0).into_owned();
            let k = wa_j.transpose();
            let qxx: Matrix6<f64> = q.fixed_view::<6, 6>(0, 0).into_owned();
            let s_mat = qxx + k.transpose() * g + g.transpose() * k + k.transpose() * quu[j] * k;
            let col: SVector<f64, N_XFEAT> = svec(&s_mat) * 0.5;
            self.va_s.set_column(j, &col);
            self.va_g[j] = g;
        }
        if !self.weights_ok() {
            self.trip();
        }
        Ok(())
    }

    fn trip(&mut self) {
        self.wc = self.wc0;
        self.wa = self.wa0;
        self.va_s = self.va_s0;
        self.va_g = self.va_g0;
        self.va_quu = [self.r; N_NODES];
        self.fallback = true;
    }

    /// Q̄_j = [[S_j − K_jᵀG_j − G_jᵀK_j − K_jᵀQ_uu,jK_j, G_jᵀ], [G_j, Q_uu,j]]
    /// with the actor gain K_j = W_a,jᵀ: the critic matrix whose value along
    /// the actor is ½x̄ᵀS_jx̄ and whose greedy gain is −Q_uu,j⁻¹G_j.
    fn rebuild_critic_from_va(&mut self) {
        for j in 0..N_NODES {
            let s_mat: Matrix6<f64> = smat(&(self.va_s.column(j) * 2.0).into_owned());
            let g = self.va_g[j];
            let quu = self.va_quu[j];
            let k = self.wa[j].transpose();
            let qxx = s_mat - k.transpose() * g - g.transpose() * k - k.transpose() * quu * k;
            let mut q = QBar::zeros();
            q.fixed_view_mut::<6, 6>(0, 0).copy_from(&qxx);
            q.fixed_view_mut::<3, 6>(6, 0).copy_from(&g);
            q.fixed_view_mut::<6, 3>(0, 6).copy_from(&g.transpose());
            q.fixed_view_mut::<3, 3>(6, 6).copy_from(&quu);
            let col: Feature = svec(&q) * 0.5;
            self.wc.set_column(j, &col);
        }
    }

    pub fn fallback(&self) -> bool {
        self.fallback
    }

    /// Start of the current horizon t_k.
    pub fn horizon_start(&self) -> f64 {
        self.t_k
    }

    /// The initial PD gain (u = gain · x̄).
    pub fn initial_gain(&self) -> Gain {
        self.gain0
    }

    /// Q̄(τ) read off the critic: `smat(2 ν(τ)ᵀ Ŵ_c)`.
    pub fn critic_matrix(&self, tau: f64) -> QBar {
        let w: Feature = self.wc * hat_basis(tau) * 2.0;
        smat(&w)
    }

    /// The critic's greedy gain −Q̂_uu⁻¹Q̂_ux at τ (None if Q̂_uu is not
    /// positive definite).
    pub fn critic_gain(&self, tau: f64) -> Option<Gain> {
        critic_gain_of(&self.critic_matrix(tau))
    }

    /// The actor's gain Σ_j b_j(τ) Ŵ_a,jᵀ.
    pub fn actor_gain(&self, tau: f64) -> Gain {
        if self.fallback {
            return self.gain0;
        }
        actor_gain_of(&self.wa, &hat_basis(tau))
    }

    fn probe(&self, tau: f64, t_rel: f64) -> Vector3<f64> {
        let a = self.params.probing_amplitude;
        let frac = self.params.probing_fraction;
        if !self.probing_enabled || a <= 0.0 || frac <= 0.0 || tau >= frac || tau < 0.0 {
            return Vector3::zeros();
        }
        // smooth window: no jump in u when probing starts or stops
        let w = (std::f64::consts::PI * tau / frac).sin();
        let mut d = Vector3::zeros();
        for axis in 0..3 {
            let mut s = 0.0;
            for k in 0..3 {
                s += (std::f64::consts::TAU * self.probing.freq_hz[axis][k] * t_rel
                    + self.probing.phase[axis][k])
                    .sin();
            }
            d[axis] = a * w * s / 3.0_f64.sqrt();
        }
        d
    }

    /// One update at time `t` with state error `xbar`. `learn_gate` is the
    /// caller's gate (altitude); Δt gating is done here. `limit` maps the
    /// policy's u to the applied u (tilt/thrust limits).
    pub fn step(
        &mut self,
        t: f64,
        xbar: &XBar,
        learn_gate: bool,
        limit: impl FnOnce(Vector3<f64>) -> Vector3<f64>,
    ) -> LearnStep {
        let mut new_horizon = false;
        let horizon = self.params.horizon_s;
        let elapsed_ok = (t - self.t_k) < horizon; // false for NaN too
        if !self.started || !elapsed_ok || t < self.t_k {
            // first update, T elapsed (intermittent: restart from the current
            // state), or time went backwards
            self.new_horizon(if t.is_finite() { t } else { self.t_k });
            new_horizon = true;
        }
        let tau = ((t - self.t_k) / horizon).clamp(0.0, 1.0);
        let tau = if tau.is_finite() { tau } else { 0.0 };
        let b = hat_basis(tau);

        // actor (14) + probing, limited by the caller
        let gain = if self.fallback { self.gain0 } else { actor_gain_of(&self.wa, &b) };
        let u_hat = gain * xbar;
        let mut u_pol = u_hat;
        if !self.fallback {
            u_pol += self.probe(tau, t - self.t_k);
        }
        let mut u = limit(u_pol);
        if !u.iter().all(|v| v.is_finite()) {
            u = Vector3::zeros();
        }
        let form = self.params.critic_form;
        let off_policy = form != CriticForm::Paper;
        let mut aug = AugState::zeros();
        aug.fixed_rows_mut::<6>(0).copy_from(xbar);
        aug.fixed_rows_mut::<3>(6).copy_from(&u);
        let wb: Feature = self.wc * b;
        // Q̂(x̄; u; t) (13) at the applied U
        let q_hat = wb.dot(&quad_feature(&aug));
        // the critic regressor: U = [x̄; û] (off-policy form) or [x̄; u] (16)
        let mut aug_c = aug;
        if off_policy {
            aug_c.fixed_rows_mut::<3>(6).copy_from(&u_hat);
        }
        let feat: Feature = quad_feature(&aug_c);

        // terminal error (17) on the terminal node with U_f = [x̄; û(x̄; T)]
        let j_last = N_NODES - 1;
        let u_f = self.wa[j_last].transpose() * xbar;
        let mut aug_f = aug;
        aug_f.fixed_rows_mut::<3>(6).copy_from(&u_f);
        let feat_f: Feature = quad_feature(&aug_f);
        let e_c2 = 0.5 * (xbar.transpose() * self.p_terminal * xbar)[0]
            - self.wc.column(j_last).dot(&feat_f);

        let mut e_c1 = 0.0;
        let mut learned = false;
        let dt = self.prev.map_or(0.0, |p| t - p.t);
        if learn_gate
            && self.learning_enabled
            && !self.fallback
            && !new_horizon
            && dt > 0.0
            && dt < self.params.max_dt_s
        {
            if let (Some(prev), CriticForm::ValueAdvantage) = (self.prev, form) {
                e_c1 = self.learn_value_advantage(&prev, dt, &b, xbar, &u_hat, &gain);
                learned = true;
            } else if let Some(prev) = self.prev {
                let a = &self.params;
                // integral cost over Δt (16): x̄ trapezoidal; u as applied
                // (held over Δt), or the policy's û in the off-policy form
                let x_cost = 0.5 * (quad(&prev.xbar, &self.m) + quad(xbar, &self.m));
                let u_cost = if off_policy {
                    0.5 * (quad3(&prev.u_hat, &self.r) + quad3(&u_hat, &self.r))
                } else {
                    quad3(&prev.u, &self.r)
                };
                let integral = 0.5 * dt * (x_cost + u_cost);
                // σ = ν(t)(U ⊗ₛ U) − ν(t − Δt)(U ⊗ₛ U)(t − Δt), 45 × J
                let mut sigma: CriticWeights =
                    feat * b.transpose() - prev.feat * prev.b.transpose();
                if off_policy {
                    // − ∫ (u − û)ᵀ Q̂_ux x̄ dτ = − Ŵ_cᵀ ∫ ν 2 ([0; u − û] ⊗ₛ [x̄; 0]) dτ,
                    // trapezoidal with the applied u held over Δt
                    let c_prev = cross_feature(&prev.xbar, &(prev.u - prev.u_hat));
                    let c_now = cross_feature(xbar, &(prev.u - u_hat));
                    sigma -= (c_prev * prev.b.transpose() + c_now * b.transpose()) * (0.5 * dt);
                }
                let mut e1 = self.wc.dot(&sigma) + integral;
                if a.ec1_rate_form {
                    sigma /= dt;
                    e1 /= dt;
                }
                e_c1 = e1;
                let s2 = a.critic_basis_scale * a.critic_basis_scale;
                let n1 = 1.0 + s2 * sigma.norm_squared();
                let mut dwc = sigma
                    * (-a.alpha_c * s2 * dt * e1 / norm_pow(n1, a.critic_normalisation_power));
                if a.terminal_error {
                    let nf = 1.0 + s2 * feat_f.norm_squared();
                    let step =
                        a.alpha_c * s2 * dt * e_c2 / norm_pow(nf, a.critic_normalisation_power);
                    let mut col = dwc.column_mut(j_last);
                    col.axpy(step, &feat_f, 1.0);
                }
                if a.hold_quu {
                    dwc.fixed_rows_mut::<6>(QUU_START).fill(0.0);
                }
                self.wc += dwc;

                // actor error (18) and law (21)
                let qbar: QBar = smat(&(self.wc * b * 2.0));
                if let Some(g) = critic_gain_of(&qbar) {
                    let e_a = gain * xbar - g * xbar;
                    let na = 1.0 + xbar.norm_squared();
                    let dxe = xbar * e_a.transpose() * (-a.alpha_a * dt / na);
                    for j in 0..N_NODES {
                        if b[j] != 0.0 {
                            self.wa[j] += dxe * b[j];
                        }
                    }
                }
                learned = true;
                if !self.weights_ok() {
                    self.trip();
                }
            }
        }

        // e_a (18) for the status, with the (possibly updated) critic
        let e_a = match critic_gain_of(&smat(&(self.wc * b * 2.0))) {
            Some(g) => gain * xbar - g * xbar,
            None => Vector3::zeros(),
        };
        let e_a = if e_a.iter().all(|v| v.is_finite()) { e_a } else { Vector3::zeros() };

        self.prev = Some(Sample { t, b, xbar: *xbar, u, u_hat, feat });
        LearnStep {
            u,
            q_hat: finite_or_zero(q_hat),
            e_c1: finite_or_zero(e_c1),
            e_c2: finite_or_zero(e_c2),
            e_a,
            tau,
            learned,
            new_horizon,
            fallback: self.fallback,
        }
    }

    /// (15)/(16) off-policy in value–advantage coordinates, (17), (18),
    /// (20), (21). Returns e_c1.
    fn learn_value_advantage(
        &mut self,
        prev: &Sample,
        dt: f64,
        b: &SVector<f64, N_NODES>,
        xbar: &XBar,
        u_hat: &Vector3<f64>,
        gain: &Gain,
    ) -> f64 {
        let a = self.params;
        let x_cost = 0.5 * (quad(&prev.xbar, &self.m) + quad(xbar, &self.m));
        let u_cost = 0.5 * (quad3(&prev.u_hat, &self.r) + quad3(u_hat, &self.r));
        let integral = 0.5 * dt * (x_cost + u_cost);
        let fx: SVector<f64, N_XFEAT> = quad_feature(xbar);
        let fx_prev: SVector<f64, N_XFEAT> = quad_feature(&prev.xbar);
        // V̂(t) − V̂(t − Δt): σ_S = ν(t) svec(x̄x̄ᵀ) − ν(t − Δt) svec(x̄x̄ᵀ)(t − Δt)
        let mut sig_s = fx * b.transpose() - fx_prev * prev.b.transpose();
        // − ∫ (u − û)ᵀ G(τ) x̄ dτ, trapezoidal, the applied u held over Δt
        let d_prev = prev.u - prev.u_hat;
        let d_now = prev.u - u_hat;
        let c_prev = d_prev * prev.xbar.transpose() * (-0.5 * dt);
        let c_now = d_now * xbar.transpose() * (-0.5 * dt);
        let mut sig_g = [Gain::zeros(); N_NODES];
        let mut e1 = self.va_s.dot(&sig_s) + integral;
        for j in 0..N_NODES {
            sig_g[j] = c_prev * prev.b[j] + c_now * b[j];
            e1 += self.va_g[j].dot(&sig_g[j]);
        }
        if a.ec1_rate_form {
            sig_s /= dt;
            for g in sig_g.iter_mut() {
                *g /= dt;
            }
            e1 /= dt;
        }
        let s2 = a.critic_basis_scale * a.critic_basis_scale;
        let sg2 = a.advantage_basis_scale * a.advantage_basis_scale;
        let nsig = sig_s.norm_squared() + sg2 * sig_g.iter().map(|g| g.norm_squared()).sum::<f64>();
        let n1 = norm_pow(1.0 + s2 * nsig, a.critic_normalisation_power);
        let k1 = -a.alpha_c * s2 * dt * e1 / n1;
        self.va_s += sig_s * k1;
        for (g, sg) in self.va_g.iter_mut().zip(sig_g.iter()) {
            *g += sg * (k1 * sg2);
        }
        if a.terminal_error {
            // (17) at the horizon end: Q̂(x̄; û(x̄; T); T) = ½x̄ᵀS_J x̄ → ½x̄ᵀP(T)x̄
            let j = N_NODES - 1;
            let e2 = 0.5 * quad(xbar, &self.p_terminal) - self.va_s.column(j).dot(&fx);
            let nf = norm_pow(1.0 + s2 * fx.norm_squared(), a.critic_normalisation_power);
            let mut col = self.va_s.column_mut(j);
            col.axpy(a.alpha_c * s2 * dt * e2 / nf, &fx, 1.0);
        }
        // actor (18), (21): greedy gain −Q̂_uu⁻¹Q̂_ux = −Q_uu(τ)⁻¹G(τ)
        let mut g_tau = Gain::zeros();
        let mut quu_tau = Matrix3::zeros();
        for j in 0..N_NODES {
            if b[j] != 0.0 {
                g_tau += self.va_g[j] * b[j];
                quu_tau += self.va_quu[j] * b[j];
            }
        }
        let greedy = match quu_tau.cholesky() {
            Some(c) => -c.solve(&g_tau),
            None => -(self.r_inv * g_tau),
        };
        let e_a = gain * xbar - greedy * xbar;
        let na = 1.0 + xbar.norm_squared();
        let dxe = xbar * e_a.transpose() * (-a.alpha_a * dt / na);
        for j in 0..N_NODES {
            if b[j] != 0.0 {
                self.wa[j] += dxe * b[j];
            }
        }
        self.rebuild_critic_from_va();
        if !self.weights_ok() {
            self.trip();
        }
        e1
    }

    fn weights_ok(&self) -> bool {
        let bound = self.params.weight_bound;
        self.va_s.iter().all(|w| w.is_finite() && w.abs() <= bound)
            && self.va_g.iter().all(|m| m.iter().all(|w| w.is_finite() && w.abs() <= bound))
            && self.wc.iter().all(|w| w.is_finite() && w.abs() <= bound)
            && self.wa.iter().all(|m| {
                m.iter().all(|w| w.is_finite() && w.abs() <= self.params.actor_weight_bound)
            })
    }
}

/// First svec index of the Q_uu block (rows/columns 6..9 of a 9 × 9).
const QUU_START: usize = 39;

fn quad(x: &XBar, m: &Matrix6<f64>) -> f64 {
    (x.transpose() * m * x)[0]
}

fn quad3(u: &Vector3<f64>, r: &Matrix3<f64>) -> f64 {
    (u.transpose() * r * u)[0]
}

/// `2 ([0; d] ⊗ₛ [x̄; 0])`: its inner product with ½svec(Q̄) is dᵀ Q_ux x̄.
fn cross_feature(xbar: &XBar, d: &Vector3<f64>) -> Feature {
    let mut f = Feature::zeros();
    // column j < 6 (x̄ index), row i ≥ 6 (u index): index of (i, j)
    let mut k = 0;
    for j in 0..N_AUG {
        k += 1; // diagonal
        for i in (j + 1)..N_AUG {
            if j < N_X && i >= N_X {
                f[k] = std::f64::consts::SQRT_2 * d[i - N_X] * xbar[j];
            }
            k += 1;
        }
    }
    f
}

fn norm_pow(n: f64, power: u8) -> f64 {
    if power == 1 {
        n
    } else {
        n * n
    }
}

fn finite_or_zero(v: f64) -> f64 {
    if v.is_finite() {
        v
    } else {
        0.0
    }
}

fn actor_gain_of(wa: &ActorWeights, b: &SVector<f64, N_NODES>) -> Gain {
    let mut g = Gain::zeros();
    for j in 0..N_NODES {
        if b[j] != 0.0 {
            g += wa[j].transpose() * b[j];
        }
    }
    g
}

/// −Q̂_uu⁻¹ Q̂_ux from a critic matrix, None unless Q̂_uu ≻ 0.
pub fn critic_gain_of(qbar: &QBar) -> Option<Gain> {
    let quu: Matrix3<f64> = qbar.fixed_view::<3, 3>(6, 6).into_owned();
    let qux: Gain = qbar.fixed_view::<3, 6>(6, 0).into_owned();
    let chol = quu.cholesky()?;
    let g = -chol.solve(&qux);
    g.iter().all(|v| v.is_finite()).then_some(g)
}

fn draw_probing(rng: &mut ChaCha8Rng) -> Probing {
    let mut freq_hz = [[0.0; 3]; 3];
    let mut phase = [[0.0; 3]; 3];
    for axis in 0..3 {
        for k in 0..3 {
            freq_hz[axis][k] = rng.random_range(0.3..2.5);
            phase[axis][k] = rng.random_range(0.0..std::f64::consts::TAU);
        }
    }
    Probing { freq_hz, phase }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn set_weights_takes_the_supplied_quu() {
        let params = LearningParams::default();
        let mut l = QLearner::new(&params).unwrap();
        let r = Matrix3::from_diagonal(&Vector3::from_column_slice(&params.r_diag));
        let mut q = l.critic_matrix(0.3);
        // Q_uu = 2R: the greedy gain halves
        q.fixed_view_mut::<3, 3>(6, 6).copy_from(&(r * 2.0));
        let col: Feature = svec(&q) * 0.5;
        let mut wc = CriticWeights::zeros();
        for j in 0..N_NODES {
            wc.set_column(j, &col);
        }
        let wa = *l.actor_weights();
        l.set_weights(&wc, &wa).unwrap();
        let back = l.critic_matrix(0.3);
        assert!((back - q).norm() < 1e-9 * q.norm(), "{}", (back - q).norm());
        let g = l.critic_gain(0.3).unwrap();
        assert!((g - l.initial_gain() * 0.5).norm() < 1e-9, "{g}");
        // not positive definite: refused, nothing changes
        let mut bad = q;
        bad[(7, 7)] = -1.0;
        let col: Feature = svec(&bad) * 0.5;
        wc.set_column(2, &col);
        assert_eq!(l.set_weights(&wc, &wa), Err(WeightsError::QuuNotPositiveDefinite { node: 2 }));
        assert!((l.critic_matrix(0.3) - q).norm() < 1e-9 * q.norm());
    }
}
