//! The continuous-time Q-learning actor-critic of the seed, equations
//! (7)–(21), on the finite horizon [t_k, t_k + T], learning in flight.
//!
//! - x̄ = [p − p_r; v − v_r] ∈ ℝ⁶, u ∈ ℝ³ (mass-normalised force minus
//!   gravity and minus the disturbance estimate), U = [x̄; u] ∈ ℝ⁹, critic
//!   feature `U ⊗ₛ U = svec(UUᵀ)` ∈ ℝ⁴⁵.
//! - Critic (13): `Q̂ = Ŵ_cᵀ ν(t)(U ⊗ₛ U) = Σ_j b_j(τ) Ŵ_c[:, j]ᵀ svec(UUᵀ)`,
//!   the hat basis of [`super::bases`]; actor (14): `û = Σ_j b_j(τ) Ŵ_a,jᵀ x̄`.
//! - Algorithm 1: Ŵ_c and Ŵ_a persist across waypoints; a new waypoint
//!   ([`QLearner::new_segment`]) restarts the horizon clock t_k only, and a
//!   horizon that runs out restarts it from the current state.
//! - e_c1 (16) over the IRL interval Δt ([`LearningParams::irl_interval_s`];
//!   by default one sample, Algorithm 1's Δt = t_i − t_{i−1}): x̄ integrals
//!   by the trapezoid per sample, u held over each sample interval as it
//!   acted — the realised input when the caller measures it
//!   ([`QLearner::set_realised_input`]: the inner loop's lag then is an
//!   off-policy deviation, not a model error), else the commanded u;
//!   optionally as a rate (σ/Δt, e_c1/Δt; see
//!   [`LearningParams::ec1_rate_form`]). The default reading
//!   ([`CriticForm::ValueAdvantage`]) is (15) at the actor's action with the
//!   off-policy correction −∫(u − û)ᵀQ̂_ux x̄ dτ (trapezoid: −½Δt per end).
//! - e_c2 (17), active: the terminal condition `Q(x̄; u*; T) = ½x̄ᵀP(T)x̄` of
//!   (15), imposed on the current sample x̄(t) with the bases at the horizon
//!   end, U_f = [x̄; û(x̄; T)]. Evaluating (17) literally with ν(t) would pull
//!   Q̂ towards ½x̄ᵀP(T)x̄ at every τ, i.e. contradict (16) everywhere except
//!   at τ = 1.
//! - e_a (18) with Q̂_uu⁻¹Q̂_ux read off the critic at τ.
//! - (20)–(21) by Euler once per IRL interval, written as gradient descent on
//!   (19); the actor step is normalised by 1 + x̄ᵀx̄ like the reference.
//!   Or the critic by recursive least squares on the same residual
//!   ([`super::ls_critic`], `critic_update = "least_squares"`), the actor
//!   then stepping only at nodes whose advantage block the data identify.
//! - Safe adaptation ([`super::safety`]): the actor is projected onto a set
//!   of stabilising gains after every step; the critic has a dead-zone on its
//!   normalised residual; each block (value S_j, advantage G_j) of each node
//!   learns only while the excitation monitor ([`super::excitation`]) finds
//!   its regressor exciting; a supervisor trips a fallback to the PD law
//!   (with hysteresis) when the error grows, and the weights go back to the
//!   last segment flown without a trip.
//! - Excitation: probing noise, a decaying sum of sinusoids in the first part
//!   of each horizon, added only while learning.
//! - α_c = α_a = 0: the fixed initial law — no learning, no probing, no
//!   supervisor.
//! - Order per update (Algorithm 1): û(t) from the current actor (+ probing),
//!   limited by the caller; critic on the interval ending at U(t); actor; the
//!   improved actor acts from the next update on.
//!
//! Initial (and fallback) weights: the PD law u = −K₀x̄, K₀ = [k_p I, k_d I],
//! and the critic consistent with it, `Q̄₀ = [[P(T) + K₀ᵀRK₀, K₀ᵀR], [RK₀, R]]`
//! at every node (Q_uu = R as (8) requires; Q̂_uu⁻¹Q̂_ux = K₀).

use super::actor_whitening::ActorInformation;
use super::bases::{hat_basis, N_NODES};
use super::excitation::ExcitationMonitor;
use super::ls_critic::{self, LsCritic, Theta, INSTRUMENT_TIME_S, PER_NODE};
use super::params::{CriticForm, CriticUpdate, LearningParams, ParamError};
use super::safety::{project_gain, Supervisor, SupervisorEvent};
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
/// Value weights in value–advantage coordinates, column j = ½svec(S_j).
pub type ValueWeights = SMatrix<f64, N_XFEAT, N_NODES>;

/// Weights that [`QLearner::set_weights`] refuses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum WeightsError {
    #[error("critic node {node}: Q_uu is not positive definite")]
    QuuNotPositiveDefinite { node: usize },
    #[error("weights are not finite or exceed the weight bound")]
    OutOfBounds,
}

/// What the caller allows at one update.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StepGate {
    /// The weights may learn (a segment above the minimum altitude); the Δt
    /// gate is the learner's.
    pub learn: bool,
    /// Probing may be added (a segment above the minimum altitude).
    pub probe: bool,
    /// Hold (loiter, blocked): the receding-horizon law when
    /// `receding_hold`; no learning, no probing.
    pub hold: bool,
}

impl StepGate {
    /// Everything allowed (a segment in the air).
    pub const SEGMENT: StepGate = StepGate { learn: true, probe: true, hold: false };
}

#[derive(Debug, Clone, Copy)]
struct Sample {
    t: f64,
    b: SVector<f64, N_NODES>,
    xbar: XBar,
    u: Vector3<f64>,
    u_hat: Vector3<f64>,
}

/// One IRL interval being integrated: its first sample and the integrals
/// since.
#[derive(Debug, Clone)]
struct Interval {
    open: bool,
    t0: f64,
    b0: SVector<f64, N_NODES>,
    fx0: SVector<f64, N_XFEAT>,
    /// The isotropic value features at the first sample (least squares).
    iso0: [f64; 3],
    feat0: Feature,
    cost: f64,
    /// −∫(u − û) x̄ᵀ b_j dτ per node (value–advantage correction regressor).
    corr_g: [Gain; N_NODES],
    /// The same in Q̄ coordinates (CriticForm::OffPolicy only).
    corr_q: CriticWeights,
}

/// Probing noise for one horizon: per axis, three sinusoids.
#[derive(Debug, Clone, Copy)]
struct Probing {
    freq_hz: [[f64; 3]; 3],
    phase: [[f64; 3]; 3],
}

/// Every learned weight, in the learner's own coordinates.
#[derive(Debug, Clone, PartialEq)]
struct Weights {
    wc: CriticWeights,
    wa: ActorWeights,
    va_s: ValueWeights,
    va_g: [Gain; N_NODES],
    va_quu: [Matrix3<f64>; N_NODES],
}

/// What one learning step produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LearnStep {
    /// The applied (limited) u.
    pub u: Vector3<f64>,
    /// The probing added to the policy's u at this step.
    pub probe: Vector3<f64>,
    /// Q̂(x̄; u; t) (13) at this update, before the weight step.
    pub q_hat: f64,
    /// e_c1 of the last completed IRL interval (held in between).
    pub e_c1: f64,
    pub e_c2: f64,
    pub e_a: Vector3<f64>,
    /// τ = (t − t_k)/T.
    pub tau: f64,
    /// An IRL interval completed and the weights were stepped.
    pub learned: bool,
    /// Learning is running (the gates are open; an interval is integrating).
    pub learning: bool,
    /// A new horizon started at this step.
    pub new_horizon: bool,
    /// The fallback (initial law, learning off) is active.
    pub fallback: bool,
    /// The receding-horizon hold law flew this step.
    pub hold: bool,
}

/// Running diagnostics of the learner (for telemetry).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Diagnostics {
    /// Running RMS (time constant T) of e_c1 over the IRL intervals.
    pub e_c1_rms: f64,
    /// Running RMS (time constant T) of ‖e_a‖ while learning.
    pub e_a_rms: f64,
    /// Excitation level (λ_min) of the value and advantage blocks at the
    /// node the last interval ended on.
    pub excitation_value: f64,
    pub excitation_advantage: f64,
    /// The relative change of G over the last full horizon.
    pub advantage_change: f64,
    /// Intervals that stepped the critic / fell in the dead-zone (the
    /// least-squares critic keeps their information, not their residual).
    pub intervals: u64,
    pub dead_zone_skips: u64,
    /// Intervals in which the value / advantage block of some node was
    /// exciting enough to learn.
    pub value_steps: u64,
    pub advantage_steps: u64,
    /// The learner reports itself converged.
    pub converged: bool,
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
    init: Weights,
    w: Weights,
    /// The weights at the start of the last segment that began without a
    /// trip behind it: what a trip goes back to.
    checkpoint: Weights,
    checkpoint_trips: u32,
    t_k: f64,
    started: bool,
    prev: Option<Sample>,
    interval: Interval,
    learning_enabled: bool,
    probing_enabled: bool,
    /// The probing amplitude flown (m/s²): `probing_amplitude`, or
    /// `probing_amplitude_early` for a learned file's first flights.
    probing_amplitude: f64,
    rng: ChaCha8Rng,
    probing: Probing,
    excitation: ExcitationMonitor,
    supervisor: Supervisor,
    diag: Diagnostics,
    /// G at the start of the current horizon and whether the horizon learned.
    g_at_horizon: [Gain; N_NODES],
    horizon_learned: bool,
    last_e_c1: f64,
    /// A horizon was started outside `step` (a new segment); the next step
    /// reports it.
    fresh_horizon: bool,
    /// The basis node the last IRL interval ended on (for the diagnostics).
    excitation_node: usize,
    /// The input that acted over the sample interval ending at the next
    /// step, when the caller measured it.
    realised: Option<Vector3<f64>>,
    /// The current horizon started in hold (it does not learn) / the next
    /// horizon is a segment's.
    horizon_in_hold: bool,
    segment_started_horizon: bool,
    /// The least-squares critic (`critic_update = "least_squares"`).
    ls: Option<LsCritic>,
    /// The actor's regressor information per node (`actor_whitening`).
    actor_info: ActorInformation,
}

impl QLearner {
    pub fn new(params: &LearningParams) -> Result<Self, ParamError> {
        params.validate()?;
        let p = params.clone();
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
        let s0: SVector<f64, N_XFEAT> = svec(&p_terminal) * 0.5;
        let mut va_s0 = ValueWeights::zeros();
        for j in 0..N_NODES {
            va_s0.set_column(j, &s0);
        }
        let init = Weights {
            wc: wc0,
            wa: [gain0.transpose(); N_NODES],
            va_s: va_s0,
            va_g: [r * k0; N_NODES],
            va_quu: [r; N_NODES],
        };
        let mut rng = ChaCha8Rng::seed_from_u64(p.probing_seed);
        let probing = draw_probing(&mut rng, &p);
        // with learning off (the fixed initial law) nothing is solved for
        let ls = (p.critic_update == CriticUpdate::LeastSquares && !p.learning_off())
            .then(|| LsCritic::new(p.least_squares, theta_of(&init, &p_terminal)));
        Ok(Self {
            p_terminal,
            m,
            r,
            r_inv: Matrix3::from_diagonal(&Vector3::from_iterator(
                p.r_diag.iter().map(|v| 1.0 / v),
            )),
            gain0,
            w: init.clone(),
            checkpoint: init.clone(),
            g_at_horizon: init.va_g,
            init,
            checkpoint_trips: 0,
            t_k: 0.0,
            started: false,
            prev: None,
            interval: Interval {
                open: false,
                t0: 0.0,
                b0: SVector::zeros(),
                fx0: SVector::zeros(),
                iso0: [0.0; 3],
                feat0: Feature::zeros(),
                cost: 0.0,
                corr_g: [Gain::zeros(); N_NODES],
                corr_q: CriticWeights::zeros(),
            },
            learning_enabled: true,
            probing_enabled: true,
            probing_amplitude: p.probing_amplitude,
            rng,
            probing,
            excitation: ExcitationMonitor::new(p.excitation.window_s),
            supervisor: Supervisor::new(&p.safety, &p_terminal),
            diag: Diagnostics::default(),
            horizon_learned: false,
            last_e_c1: 0.0,
            fresh_horizon: false,
            excitation_node: 0,
            realised: None,
            horizon_in_hold: false,
            segment_started_horizon: false,
            ls,
            actor_info: ActorInformation::default(),
            params: p,
        })
    }

    pub fn params(&self) -> &LearningParams {
        &self.params
    }

    /// α_c = α_a = 0 (the fixed initial law) or learning switched off.
    fn learning_on(&self) -> bool {
        self.learning_enabled && !self.params.learning_off()
    }

    /// Back to the initial weights (the PD law); the next step starts a new
    /// horizon. Algorithm 1 never does this between waypoints (see
    /// [`QLearner::new_segment`]).
    pub fn reset_weights(&mut self) {
        self.w = self.init.clone();
        self.checkpoint = self.init.clone();
        self.excitation.reset();
        self.reset_least_squares();
        self.restart();
    }

    /// Forget the horizon and the last sample, keeping every weight: the
    /// next step starts a new horizon.
    pub fn restart(&mut self) {
        self.started = false;
        self.prev = None;
        self.interval.open = false;
    }

    /// Start a new horizon at `t` keeping the learned weights.
    pub fn new_horizon(&mut self, t: f64) {
        self.t_k = t;
        self.started = true;
        self.fresh_horizon = true;
        self.prev = None;
        self.interval.open = false;
        self.probing = draw_probing(&mut self.rng, &self.params);
        // convergence over the horizon that just ended
        let (mut dg, mut ng) = (0.0, 0.0);
        for j in 0..N_NODES {
            dg += (self.w.va_g[j] - self.g_at_horizon[j]).norm_squared();
            ng += self.w.va_g[j].norm_squared();
        }
        if self.horizon_learned {
            self.diag.advantage_change = (dg / ng.max(1e-12)).sqrt();
            self.diag.converged = self.diag.advantage_change < self.params.converged_change
                && self.actor_critic_gap() < self.params.converged_gap;
        }
        self.g_at_horizon = self.w.va_g;
        self.horizon_learned = false;
    }

    /// A new waypoint (Algorithm 1, l. 19–20): a new horizon at `t`; the
    /// weights carry over. When no trip happened since the last segment
    /// began, the weights are checkpointed (what a trip goes back to).
    pub fn new_segment(&mut self, t: f64) {
        if !self.supervisor.active() && self.supervisor.trips() == self.checkpoint_trips {
            self.checkpoint = self.w.clone();
        }
        self.checkpoint_trips = self.supervisor.trips();
        self.new_horizon(t);
        self.segment_started_horizon = true;
    }

    /// The input u that actually acted over the sample interval that ends
    /// at the next step (e.g. the specific force from the commanded thrust
    /// along the measured body axis, behind the inner loop's lag). The
    /// critic's integrals then use it instead of the commanded u held over
    /// the interval: the lag is an off-policy deviation u − û, which (15)
    /// with the correction accounts for exactly, not a model error. Used by
    /// the next step only.
    pub fn set_realised_input(&mut self, u: Vector3<f64>) {
        self.realised = u.iter().all(|v| v.is_finite()).then_some(u);
    }

    /// Enable or disable the weight updates (the policy still acts).
    pub fn set_learning_enabled(&mut self, on: bool) {
        self.learning_enabled = on;
    }

    /// Enable or disable the probing noise.
    pub fn set_probing_enabled(&mut self, on: bool) {
        self.probing_enabled = on;
    }

    /// The learned-weights file this learner flies from has flown
    /// `flights` flights: while fewer than `probing_early_flights`, probe
    /// at `probing_amplitude_early`.
    pub fn set_flights_flown(&mut self, flights: u32) {
        self.probing_amplitude = if flights < self.params.probing_early_flights {
            self.params.probing_amplitude_early
        } else {
            self.params.probing_amplitude
        };
    }

    /// The probing amplitude flown (m/s²).
    pub fn probing_amplitude(&self) -> f64 {
        self.probing_amplitude
    }

    /// The critic weights ½svec(Q̄_j) per node.
    pub fn critic_weights(&self) -> CriticWeights {
        if self.params.critic_form != CriticForm::ValueAdvantage {
            return self.w.wc;
        }
        let mut wc = CriticWeights::zeros();
        for j in 0..N_NODES {
            let col: Feature = svec(&self.node_qbar(j)) * 0.5;
            wc.set_column(j, &col);
        }
        wc
    }

    pub fn actor_weights(&self) -> &ActorWeights {
        &self.w.wa
    }

    /// The initial actor weights (the PD law).
    pub fn initial_actor_weights(&self) -> &ActorWeights {
        &self.init.wa
    }

    /// Replace the weights (warm start from a stored solution, analysis):
    /// every block of each Q̄_j, Q_uu included, is taken as given, and the
    /// actor as given. Refused, with nothing changed, when a Q_uu,j is not
    /// positive definite (the greedy gain −Q_uu⁻¹Q_ux would not exist) or a
    /// weight is not finite or beyond the weight bound. An actor outside the
    /// stabilising set is projected onto it. The checkpoint becomes these
    /// weights.
    pub fn set_weights(
        &mut self,
        wc: &CriticWeights,
        wa: &ActorWeights,
    ) -> Result<(), WeightsError> {
        let bound = self.params.weight_bound;
        let ok = |v: &f64| v.is_finite() && v.abs() <= bound;
        if !wc.iter().all(ok) || !wa.iter().all(|m| m.iter().all(ok)) {
            return Err(WeightsError::OutOfBounds);
        }
        let mut quu = [Matrix3::zeros(); N_NODES];
        for (j, q) in quu.iter_mut().enumerate() {
            let qbar: QBar = smat(&(wc.column(j) * 2.0).into_owned());
            *q = qbar.fixed_view::<3, 3>(6, 6).into_owned();
            if q.cholesky().is_none() {
                return Err(WeightsError::QuuNotPositiveDefinite { node: j });
            }
        }
        let mut w = self.w.clone();
        w.wc = *wc;
        w.wa = *wa;
        for wa_j in w.wa.iter_mut() {
            let mut k = wa_j.transpose();
            project_gain(&mut k, &self.params.safety);
            *wa_j = k.transpose();
        }
        w.va_quu = quu;
        // value–advantage coordinates of the same Q̄_j
        for (j, quu_j) in quu.iter().enumerate() {
            let q: QBar = smat(&(wc.column(j) * 2.0).into_owned());
            let g: Gain = q.fixed_view::<3, 6>(6, 0).into_owned();
            let k = w.wa[j].transpose();
            let qxx: Matrix6<f64> = q.fixed_view::<6, 6>(0, 0).into_owned();
            let s_mat = qxx + k.transpose() * g + g.transpose() * k + k.transpose() * quu_j * k;
            let col: SVector<f64, N_XFEAT> = svec(&s_mat) * 0.5;
            w.va_s.set_column(j, &col);
            w.va_g[j] = g;
        }
        self.w = w;
        self.checkpoint = self.w.clone();
        self.g_at_horizon = self.w.va_g;
        self.reset_least_squares();
        Ok(())
    }

    /// Q̄_j = [[S_j − K_jᵀG_j − G_jᵀK_j − K_jᵀQ_uu,jK_j, G_jᵀ], [G_j, Q_uu,j]]
    /// with the actor gain K_j = W_a,jᵀ: the critic matrix whose value along
    /// the actor is ½x̄ᵀS_jx̄ and whose greedy gain is −Q_uu,j⁻¹G_j.
    fn node_qbar(&self, j: usize) -> QBar {
        if self.params.critic_form != CriticForm::ValueAdvantage {
            return smat(&(self.w.wc.column(j) * 2.0).into_owned());
        }
        let s_mat: Matrix6<f64> = smat(&(self.w.va_s.column(j) * 2.0).into_owned());
        let g = self.w.va_g[j];
        let quu = self.w.va_quu[j];
        let k = self.w.wa[j].transpose();
        let qxx = s_mat - k.transpose() * g - g.transpose() * k - k.transpose() * quu * k;
        let mut q = QBar::zeros();
        q.fixed_view_mut::<6, 6>(0, 0).copy_from(&qxx);
        q.fixed_view_mut::<3, 6>(6, 0).copy_from(&g);
        q.fixed_view_mut::<6, 3>(0, 6).copy_from(&g.transpose());
        q.fixed_view_mut::<3, 3>(6, 6).copy_from(&quu);
        q
    }

    pub fn fallback(&self) -> bool {
        self.supervisor.active()
    }

    /// Fallback trips so far.
    pub fn trips(&self) -> u32 {
        self.supervisor.trips()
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
        let b = hat_basis(tau);
        let mut q = QBar::zeros();
        for j in 0..N_NODES {
            if b[j] != 0.0 {
                q += self.node_qbar(j) * b[j];
            }
        }
        q
    }

    /// The critic's greedy gain −Q̂_uu⁻¹Q̂_ux at τ (None if Q̂_uu is not
    /// positive definite).
    pub fn critic_gain(&self, tau: f64) -> Option<Gain> {
        critic_gain_of(&self.critic_matrix(tau))
    }

    /// The actor's gain Σ_j b_j(τ) Ŵ_a,jᵀ (the law that flies, unless in
    /// fallback or hold).
    pub fn actor_gain(&self, tau: f64) -> Gain {
        actor_gain_of(&self.w.wa, &hat_basis(tau))
    }

    /// Per node, the least-squares critic's value and advantage variance
    /// relative to their prior (None with the gradient critic).
    pub fn identification(&self) -> Option<[(f64, f64); N_NODES]> {
        let ls = self.ls.as_ref()?;
        Some(std::array::from_fn(|j| (ls.value_uncertainty(j), ls.advantage_uncertainty(j))))
    }

    /// ‖K̂ − K_greedy‖ / ‖K_greedy‖ over the nodes (Frobenius).
    pub fn actor_critic_gap(&self) -> f64 {
        let (mut num, mut den) = (0.0, 0.0);
        for j in 0..N_NODES {
            if let Some(g) = critic_gain_of(&self.node_qbar(j)) {
                num += (self.w.wa[j].transpose() - g).norm_squared();
                den += g.norm_squared();
            } else {
                return f64::INFINITY;
            }
        }
        (num / den.max(1e-12)).sqrt()
    }

    /// ‖Ŵ_a − Ŵ_a0‖ (Frobenius over the nodes).
    pub fn actor_drift(&self) -> f64 {
        self.w
            .wa
            .iter()
            .zip(self.init.wa.iter())
            .map(|(a, b)| (a - b).norm_squared())
            .sum::<f64>()
            .sqrt()
    }

    /// ‖Ŵ_c‖ (Frobenius, Q̄ coordinates) and ‖Ŵ_a‖.
    pub fn weight_norms(&self) -> (f64, f64) {
        let wc = self.critic_weights().norm();
        let wa = self.w.wa.iter().map(|m| m.norm_squared()).sum::<f64>().sqrt();
        (wc, wa)
    }

    /// The running diagnostics; the excitation levels (eigenvalues, not
    /// computed per update) are those of the node the last interval ended on.
    pub fn diagnostics(&self) -> Diagnostics {
        let j = self.excitation_node;
        Diagnostics {
            excitation_value: self.excitation.value_level(j),
            excitation_advantage: self.excitation.advantage_level(j),
            ..self.diag
        }
    }

    /// The weights a learned-weights file should keep: the learned ones, or
    /// the checkpoint while the fallback is active.
    pub fn weights_to_keep(&self) -> (CriticWeights, ActorWeights) {
        if self.supervisor.active() {
            let mut other = self.clone();
            other.w = self.checkpoint.clone();
            (other.critic_weights(), other.w.wa)
        } else {
            (self.critic_weights(), self.w.wa)
        }
    }

    fn probe(&self, tau: f64, t_rel: f64) -> Vector3<f64> {
        let a = self.probing_amplitude;
        let frac = self.params.probing_fraction;
        if !self.probing_enabled || a <= 0.0 || frac <= 0.0 || tau >= frac || tau < 0.0 {
            return Vector3::zeros();
        }
        // ramps in and out over a tenth of the window: u never jumps
        let ramp = 0.1 * frac;
        let w = (tau / ramp).min(1.0).min((frac - tau) / ramp).max(0.0);
        let mut env = a * w * (-t_rel / self.params.probing_decay_s).exp() / 3.0_f64.sqrt();
        let demand = self.params.probing_on_demand;
        if let (Some(ls), true) = (self.ls.as_ref(), demand > 0.0) {
            // on demand: less where the critic already identifies the node
            let j = dominant_node(&hat_basis(tau));
            let certainty = self.params.least_squares.actor_certainty;
            env *= (ls.advantage_uncertainty(j) / certainty).min(1.0).powf(demand);
        }
        let mut d = Vector3::zeros();
        for axis in 0..3 {
            let mut s = 0.0;
            for k in 0..3 {
                s += (std::f64::consts::TAU * self.probing.freq_hz[axis][k] * t_rel
                    + self.probing.phase[axis][k])
                    .sin();
            }
            d[axis] = env * s;
        }
        d
    }

    /// One update at time `t` with state error `xbar`. `gate` is what the
    /// caller allows; Δt gating is done here. `limit` maps the policy's u to
    /// the applied u (tilt/thrust limits).
    pub fn step(
        &mut self,
        t: f64,
        xbar: &XBar,
        gate: StepGate,
        limit: impl FnOnce(Vector3<f64>) -> Vector3<f64>,
    ) -> LearnStep {
        let horizon = self.params.horizon_s;
        let elapsed_ok = (t - self.t_k) < horizon; // false for NaN too
        if !self.started || !elapsed_ok || t < self.t_k {
            // first update, T elapsed (intermittent: restart from the current
            // state), or time went backwards
            self.new_horizon(if t.is_finite() { t } else { self.t_k });
        }
        let new_horizon = std::mem::take(&mut self.fresh_horizon);
        if new_horizon || self.prev.is_none() {
            self.supervisor.horizon_start(xbar);
        }
        if new_horizon {
            // a horizon that starts in hold carries no new information
            // (x̄ ≈ 0, no probing): it does not learn; one that a segment
            // started learns to its end, through the hold that follows
            self.horizon_in_hold = gate.hold && !self.segment_started_horizon;
            self.segment_started_horizon = false;
        }
        let tau = ((t - self.t_k) / horizon).clamp(0.0, 1.0);
        let tau = if tau.is_finite() { tau } else { 0.0 };
        let b = hat_basis(tau);
        // α_c = α_a = 0: the fixed initial law, nothing else runs; learning
        // switched off (set_learning_enabled) freezes the weights, the actor
        // and the supervisor still act
        let fixed_law = self.params.learning_off();
        let learning_on = self.learning_on();
        let fallback = !fixed_law && self.supervisor.active();
        // in hold (with the receding-horizon law) learning and probing pause
        let in_hold = gate.hold && self.params.receding_hold;
        let hold = in_hold && !fallback;

        // actor (14) at τ: the policy the critic evaluates
        let gain = actor_gain_of(&self.w.wa, &b);
        let u_hat = gain * xbar;
        // the law that flies: the PD law in fallback, the receding-horizon
        // law (the actor at τ = 0) in hold, else the actor at τ
        let u_fly = if fallback || fixed_law {
            self.gain0 * xbar
        } else if hold {
            self.w.wa[0].transpose() * xbar
        } else {
            u_hat
        };
        let probe = if learning_on && gate.probe && !in_hold && !fallback {
            self.probe(tau, t - self.t_k)
        } else {
            Vector3::zeros()
        };
        let mut u = limit(u_fly + probe);
        if !u.iter().all(|v| v.is_finite()) {
            u = Vector3::zeros();
        }

        let fx: SVector<f64, N_XFEAT> = quad_feature(xbar);
        let q_hat = self.q_value(&b, xbar, &fx, &u);
        let e_c2 = 0.5 * (xbar.transpose() * self.p_terminal * xbar)[0]
            - self.value_at_node(N_NODES - 1, xbar, &fx);

        let dt = self.prev.map_or(0.0, |p| t - p.t);
        let realised = self.realised.take();
        let learning = learning_on
            && gate.learn
            && !(in_hold && self.horizon_in_hold)
            && !fallback
            && !new_horizon
            && dt > 0.0
            && dt < self.params.max_dt_s;
        let mut learned = false;
        if learning && self.interval.open {
            if let Some(prev) = self.prev {
                let applied = realised.unwrap_or(prev.u);
                self.accumulate(&prev, &applied, dt, &b, xbar, &u_hat);
            }
            if t - self.interval.t0 >= self.params.irl_interval_s - 1e-9 {
                self.learn(t - self.interval.t0, &b, xbar, &u_hat, &gain);
                learned = true;
                self.horizon_learned = true;
            }
        }
        if !learning || learned || !self.interval.open {
            self.open_interval(t, &b, xbar, &u_hat, &u);
        }

        // e_a (18) with the (possibly updated) critic, for the status
        let e_a = match self.greedy_gain(&b) {
            Some(g) => actor_gain_of(&self.w.wa, &b) * xbar - g * xbar,
            None => Vector3::zeros(),
        };
        let e_a = if e_a.iter().all(|v| v.is_finite()) { e_a } else { Vector3::zeros() };
        if learning {
            let k = (dt / horizon).min(1.0);
            self.diag.e_a_rms = (self.diag.e_a_rms.powi(2)
                + k * (e_a.norm_squared() - self.diag.e_a_rms.powi(2)))
            .sqrt();
        }

        // the supervisor: trips go back to the checkpoint and fly the PD law
        if !fixed_law {
            match self.supervisor.check(t, xbar) {
                SupervisorEvent::Trip => self.on_trip(),
                SupervisorEvent::Rearm => self.restart_interval(),
                SupervisorEvent::None => {}
            }
        }

        self.prev = Some(Sample { t, b, xbar: *xbar, u, u_hat });
        LearnStep {
            u,
            probe,
            q_hat: finite_or_zero(q_hat),
            e_c1: finite_or_zero(self.last_e_c1),
            e_c2: finite_or_zero(e_c2),
            e_a,
            tau,
            learned,
            learning,
            new_horizon,
            fallback: self.supervisor.active() && !fixed_law,
            hold,
        }
    }

    fn on_trip(&mut self) {
        self.w = self.checkpoint.clone();
        self.reset_least_squares();
        self.restart_interval();
    }

    /// The least squares start over from the current weights (made
    /// isotropic, the terminal value P(T)) with the prior covariance.
    fn reset_least_squares(&mut self) {
        if let Some(ls) = self.ls.as_mut() {
            let theta = theta_of(&self.w, &self.p_terminal);
            ls.reset(theta);
            write_theta(&mut self.w, &theta);
        }
    }

    fn restart_interval(&mut self) {
        self.interval.open = false;
    }

    /// Q̂(x̄; u; τ) = Σ_j b_j Q̂_j: in value–advantage coordinates
    /// ½x̄ᵀS_jx̄ + d_jᵀ(G_j + Q_uu,jK_j)x̄ + ½d_jᵀQ_uu,jd_j, d_j = u − K_jx̄.
    fn q_value(
        &self,
        b: &SVector<f64, N_NODES>,
        xbar: &XBar,
        fx: &SVector<f64, N_XFEAT>,
        u: &Vector3<f64>,
    ) -> f64 {
        let mut q = 0.0;
        for j in 0..N_NODES {
            if b[j] == 0.0 {
                continue;
            }
            q += b[j]
                * if self.params.critic_form == CriticForm::ValueAdvantage {
                    let k = self.w.wa[j].transpose();
                    let d = u - k * xbar;
                    let quu = &self.w.va_quu[j];
                    self.value_at_node(j, xbar, fx)
                        + (d.transpose() * (self.w.va_g[j] + quu * k) * xbar)[0]
                        + 0.5 * (d.transpose() * quu * d)[0]
                } else {
                    let mut aug = AugState::zeros();
                    aug.fixed_rows_mut::<6>(0).copy_from(xbar);
                    aug.fixed_rows_mut::<3>(6).copy_from(u);
                    self.w.wc.column(j).dot(&quad_feature(&aug))
                };
        }
        q
    }

    /// Q̂_j(x̄; û_j(x̄)) = ½x̄ᵀS_jx̄, the critic's value along the actor at
    /// node j (`fx` = svec(x̄x̄ᵀ)).
    fn value_at_node(&self, j: usize, xbar: &XBar, fx: &SVector<f64, N_XFEAT>) -> f64 {
        if self.params.critic_form == CriticForm::ValueAdvantage {
            self.w.va_s.column(j).dot(fx)
        } else {
            let mut aug = AugState::zeros();
            aug.fixed_rows_mut::<6>(0).copy_from(xbar);
            let u = self.w.wa[j].transpose() * xbar;
            aug.fixed_rows_mut::<3>(6).copy_from(&u);
            self.w.wc.column(j).dot(&quad_feature(&aug))
        }
    }

    /// −Q̂_uu(τ)⁻¹Q̂_ux(τ).
    fn greedy_gain(&self, b: &SVector<f64, N_NODES>) -> Option<Gain> {
        if self.params.critic_form != CriticForm::ValueAdvantage {
            return critic_gain_of(&smat(&(self.w.wc * b * 2.0)));
        }
        let mut g = Gain::zeros();
        let mut quu = Matrix3::zeros();
        for j in 0..N_NODES {
            if b[j] != 0.0 {
                g += self.w.va_g[j] * b[j];
                quu += self.w.va_quu[j] * b[j];
            }
        }
        if quu == self.r {
            return Some(-(self.r_inv * g));
        }
        let c = quu.cholesky()?;
        Some(-c.solve(&g))
    }

    /// Begin an IRL interval at this sample.
    fn open_interval(
        &mut self,
        t: f64,
        b: &SVector<f64, N_NODES>,
        xbar: &XBar,
        u_hat: &Vector3<f64>,
        u: &Vector3<f64>,
    ) {
        let iv = &mut self.interval;
        iv.open = true;
        iv.t0 = t;
        iv.b0 = *b;
        iv.fx0 = quad_feature(xbar);
        iv.iso0 = ls_critic::value_feature(xbar);
        iv.cost = 0.0;
        iv.corr_g = [Gain::zeros(); N_NODES];
        if self.params.critic_form != CriticForm::ValueAdvantage {
            let mut aug = AugState::zeros();
            aug.fixed_rows_mut::<6>(0).copy_from(xbar);
            let uc = if self.params.critic_form == CriticForm::Paper { u } else { u_hat };
            aug.fixed_rows_mut::<3>(6).copy_from(uc);
            iv.feat0 = quad_feature(&aug);
            iv.corr_q.fill(0.0);
        }
    }

    /// The integrals of (16) over the sample interval [prev, now].
    fn accumulate(
        &mut self,
        prev: &Sample,
        applied: &Vector3<f64>,
        dt: f64,
        b: &SVector<f64, N_NODES>,
        xbar: &XBar,
        u_hat: &Vector3<f64>,
    ) {
        let form = self.params.critic_form;
        let x_cost = 0.5 * (quad(&prev.xbar, &self.m) + quad(xbar, &self.m));
        // the evaluated policy's cost (off-policy forms) or the applied u's
        // (held over the interval, the paper's literal (16))
        let u_cost = if form == CriticForm::Paper {
            quad3(applied, &self.r)
        } else {
            0.5 * (quad3(&prev.u_hat, &self.r) + quad3(u_hat, &self.r))
        };
        let iv = &mut self.interval;
        iv.cost += 0.5 * dt * (x_cost + u_cost);
        // − ∫ (u − û)ᵀ G(τ) x̄ dτ, trapezoidal (½Δt per end), the applied u
        // held over the interval
        let d_prev = applied - prev.u_hat;
        let d_now = applied - u_hat;
        match form {
            CriticForm::ValueAdvantage => {
                let c_prev = d_prev * prev.xbar.transpose() * (-0.5 * dt);
                let c_now = d_now * xbar.transpose() * (-0.5 * dt);
                for j in 0..N_NODES {
                    if prev.b[j] != 0.0 {
                        iv.corr_g[j] += c_prev * prev.b[j];
                    }
                    if b[j] != 0.0 {
                        iv.corr_g[j] += c_now * b[j];
                    }
                }
            }
            CriticForm::OffPolicy => {
                let c_prev = cross_feature(&prev.xbar, &d_prev);
                let c_now = cross_feature(xbar, &d_now);
                iv.corr_q -= (c_prev * prev.b.transpose() + c_now * b.transpose()) * (0.5 * dt);
            }
            CriticForm::Paper => {}
        }
    }

    /// The interval of length `dt` ends at this sample: (16), (17), (20),
    /// (18), (21), projection.
    fn learn(
        &mut self,
        dt: f64,
        b: &SVector<f64, N_NODES>,
        xbar: &XBar,
        u_hat: &Vector3<f64>,
        gain: &Gain,
    ) {
        // scalars of the parameters (a clone would allocate: learned_file)
        let (alpha_c, rate_form, power) = (
            self.params.alpha_c,
            self.params.ec1_rate_form,
            self.params.critic_normalisation_power,
        );
        let (exc, safety) = (self.params.excitation, self.params.safety);
        let s2 = self.params.critic_basis_scale.powi(2);
        let sg2 = self.params.advantage_basis_scale.powi(2);
        if self.params.critic_form == CriticForm::ValueAdvantage {
            let fx: SVector<f64, N_XFEAT> = quad_feature(xbar);
            // V̂(t) − V̂(t − Δt): σ_S = ν(t) svec(x̄x̄ᵀ) − ν(t − Δt) svec(x̄x̄ᵀ)(t − Δt)
            let mut sig_s = fx * b.transpose() - self.interval.fx0 * self.interval.b0.transpose();
            let mut sig_g = self.interval.corr_g;
            let mut e1 = self.w.va_s.dot(&sig_s) + self.interval.cost;
            for (g, sg) in self.w.va_g.iter().zip(sig_g.iter()) {
                e1 += g.dot(sg);
            }
            if rate_form {
                sig_s /= dt;
                for g in sig_g.iter_mut() {
                    *g /= dt;
                }
                e1 /= dt;
            }
            self.note_e_c1(e1, dt);
            self.excitation.observe(dt, &sig_s, &sig_g);
            self.excitation_node = dominant_node(b);
            if self.ls.is_some() {
                if alpha_c > 0.0 {
                    self.learn_least_squares(dt, b, xbar, &sig_g, rate_form);
                }
                return self.learn_actor(dt, b, xbar, gain);
            }
            let nsig =
                sig_s.norm_squared() + sg2 * sig_g.iter().map(|g| g.norm_squared()).sum::<f64>();
            let in_dead_zone = e1.abs() / (1.0 + s2 * nsig).sqrt() < safety.dead_zone;
            if in_dead_zone {
                self.diag.dead_zone_skips += 1;
            } else {
                let n1 = norm_pow(1.0 + s2 * nsig, power);
                let k1 = -alpha_c * s2 * dt * e1 / n1;
                let (mut value_step, mut advantage_step) = (false, false);
                for j in 0..N_NODES {
                    let touched = self.interval.b0[j] != 0.0 || b[j] != 0.0;
                    if !touched {
                        continue;
                    }
                    if self.excitation.value_exciting(j, exc.value_threshold) {
                        let mut col = self.w.va_s.column_mut(j);
                        col.axpy(k1, &sig_s.column(j), 1.0);
                        value_step = true;
                    }
                    if self.excitation.advantage_exciting(j, exc.advantage_threshold) {
                        self.w.va_g[j] += sig_g[j] * (k1 * sg2);
                        advantage_step = true;
                    }
                }
                self.diag.intervals += 1;
                self.diag.value_steps += value_step as u64;
                self.diag.advantage_steps += advantage_step as u64;
            }
            if self.params.terminal_error {
                // (17) at the horizon end: Q̂(x̄; û(x̄; T); T) = ½x̄ᵀS_J x̄ → ½x̄ᵀP(T)x̄
                let j = N_NODES - 1;
                let e2 = 0.5 * quad(xbar, &self.p_terminal) - self.w.va_s.column(j).dot(&fx);
                let nf = norm_pow(1.0 + s2 * fx.norm_squared(), power);
                let mut col = self.w.va_s.column_mut(j);
                col.axpy(alpha_c * s2 * dt * e2 / nf, &fx, 1.0);
            }
        } else {
            self.learn_q_coordinates(dt, b, xbar, u_hat);
        }
        self.learn_actor(dt, b, xbar, gain);
    }

    /// Leakage, then the actor (18), (21) and its projection onto the
    /// stabilising set; a weight out of bounds trips the fallback.
    fn learn_actor(&mut self, dt: f64, b: &SVector<f64, N_NODES>, xbar: &XBar, gain: &Gain) {
        let (alpha_a, safety) = (self.params.alpha_a, self.params.safety);
        if safety.leakage_per_s > 0.0 {
            let outside = if safety.leakage_radius > 0.0 {
                (self.actor_drift() / safety.leakage_radius - 1.0).clamp(0.0, 1.0)
            } else {
                1.0
            };
            self.leak(dt * safety.leakage_per_s * outside, b);
            if let Some(ls) = self.ls.as_ref() {
                // the least-squares critic does not drift (bounded
                // covariance, dead-zone): only its actor leaks
                let theta = ls.readout(self.params.least_squares.actor_certainty);
                write_theta(&mut self.w, &theta);
            }
        }

        // actor (18), (21), then the projection onto the stabilising set
        if let Some(greedy) = self.greedy_gain(b) {
            let e_a = gain * xbar - greedy * xbar;
            let na = 1.0 + xbar.norm_squared();
            let dxe = xbar * e_a.transpose() * (-alpha_a * dt / na);
            let lsp = self.params.least_squares;
            let whiten = self.ls.is_some() && lsp.actor_whitening > 0.0 && safety.isotropic;
            if whiten {
                self.actor_info.observe(xbar, b, dt / lsp.actor_whitening_s);
            }
            // the terminal node's advantage read from the input matrix
            let terminal = N_NODES - 1;
            let structural = b[terminal] != 0.0
                && self
                    .ls
                    .as_ref()
                    .is_some_and(|ls| ls.terminal_structure(lsp.actor_certainty).is_some());
            // equalised there only (an identified node keeps (21)'s rate)
            let equalise = if whiten && structural {
                self.actor_info.equalising_factors(lsp.actor_equalise_max)[terminal]
            } else {
                1.0
            };
            for j in 0..N_NODES {
                if b[j] == 0.0 {
                    continue;
                }
                // with least squares: only where the critic's advantage is
                // identified (certainty equivalence) or, at the terminal
                // node, read from the input matrix
                let own = self
                    .ls
                    .as_ref()
                    .is_none_or(|ls| ls.advantage_uncertainty(j) < lsp.actor_certainty);
                let from_structure = j == terminal && structural;
                if own || from_structure {
                    let step = if whiten {
                        let k = if from_structure { equalise } else { 1.0 };
                        self.actor_info.whiten(j, &dxe, lsp.actor_whitening) * k
                    } else {
                        dxe
                    };
                    self.w.wa[j] += step * b[j];
                    let mut k = self.w.wa[j].transpose();
                    project_gain(&mut k, &safety);
                    self.w.wa[j] = k.transpose();
                }
            }
        }
        if !self.weights_ok() {
            self.supervisor.trip(self.interval.t0 + dt);
            self.on_trip();
        }
    }

    /// Leakage: the weights of the nodes this interval touched move
    /// the fraction `k` of the way back to the initial law's. The actor
    /// stays in the stabilising set, which is convex and holds the initial
    /// law. The value–advantage form's Q_uu (R) does not learn or leak.
    fn leak(&mut self, k: f64, b: &SVector<f64, N_NODES>) {
        if k <= 0.0 {
            return;
        }
        let k = k.min(1.0);
        let (w, w0) = (&mut self.w, &self.init);
        for j in 0..N_NODES {
            if b[j] == 0.0 && self.interval.b0[j] == 0.0 {
                continue;
            }
            let kj = k * b[j].max(self.interval.b0[j]);
            w.va_g[j] += (w0.va_g[j] - w.va_g[j]) * kj;
            w.wa[j] += (w0.wa[j] - w.wa[j]) * kj;
            let mut s = w.va_s.column_mut(j);
            s.axpy(kj, &w0.va_s.column(j), 1.0 - kj);
            let mut c = w.wc.column_mut(j);
            c.axpy(kj, &w0.wc.column(j), 1.0 - kj);
        }
    }

    /// (16) by recursive least squares on the isotropic critic
    /// ([`super::ls_critic`]); (17) holds exactly (the terminal value is
    /// P(T)). The interval learns only while the value or advantage block
    /// of the node it ends on is exciting; in the dead-zone it brings its
    /// information but does not move the estimate. The
    /// critic the rest of the learner reads (Q̂, the greedy gain, the
    /// learned file) is the estimate at the nodes the data identify and
    /// the weights of the last reset elsewhere.
    fn learn_least_squares(
        &mut self,
        dt: f64,
        b: &SVector<f64, N_NODES>,
        xbar: &XBar,
        corr_g: &[Gain; N_NODES],
        rate_form: bool,
    ) {
        let (exc, dead_zone) = (self.params.excitation, self.params.safety.dead_zone);
        let s2 = self.params.critic_basis_scale.powi(2);
        let j_end = dominant_node(b);
        let value = self.excitation.value_exciting(j_end, exc.value_threshold);
        let advantage = self.excitation.advantage_exciting(j_end, exc.advantage_threshold);
        if !(value || advantage) {
            return;
        }
        let scale = if rate_form { 1.0 / dt } else { 1.0 };
        let (f1, f0) = (ls_critic::value_feature(xbar), self.interval.iso0);
        let mut phi = Theta::zeros();
        for j in 0..N_NODES {
            let k = j * PER_NODE;
            for c in 0..3 {
                phi[k + c] = (b[j] * f1[c] - self.interval.b0[j] * f0[c]) * scale;
            }
            let g = ls_critic::advantage_feature(&corr_g[j]);
            phi[k + 3] = g[0];
            phi[k + 4] = g[1];
        }
        let y = -self.interval.cost * scale;
        let weight = 1.0 / (1.0 + s2 * phi.norm_squared());
        let Some(ls) = self.ls.as_mut() else { return };
        let residual = ls.theta().dot(&phi) - y;
        // Within the dead-zone the data agree with θ: the measurement is
        // replaced by the estimate's own prediction, so θ stays (no drift)
        // and the information counts. Skipping the interval starved a
        // critic that already fits: each flight starts its covariance
        // afresh, and with a clean sensor no flight after the first (in
        // calm air not even the first) identified a node or learned.
        let in_dead_zone = residual.abs() * weight.sqrt() < dead_zone;
        let y = if in_dead_zone {
            self.diag.dead_zone_skips += 1;
            y + residual
        } else {
            y
        };
        let updated = if self.params.least_squares.instrument {
            // the value block's instrument: the interval's start alone
            let mut z = phi;
            let f0 = self.interval.iso0;
            for j in 0..N_NODES {
                for c in 0..3 {
                    z[j * PER_NODE + c] = -self.interval.b0[j] * f0[c] / INSTRUMENT_TIME_S;
                }
            }
            ls.update_iv(&phi, &z, y, weight, dt)
        } else {
            ls.update(&phi, y, weight, dt)
        };
        if updated {
            let theta = ls.readout(self.params.least_squares.actor_certainty);
            write_theta(&mut self.w, &theta);
        }
        if updated && !in_dead_zone {
            self.diag.intervals += 1;
            self.diag.value_steps += value as u64;
            self.diag.advantage_steps += advantage as u64;
        }
    }

    /// (16), (17), (20) on the 45 entries of ½svec(Q̄_j) per node (the
    /// comparison forms; no per-block excitation gate).
    fn learn_q_coordinates(
        &mut self,
        dt: f64,
        b: &SVector<f64, N_NODES>,
        xbar: &XBar,
        u_hat: &Vector3<f64>,
    ) {
        let (alpha_c, rate_form, power, dead_zone, terminal, hold_quu) = (
            self.params.alpha_c,
            self.params.ec1_rate_form,
            self.params.critic_normalisation_power,
            self.params.safety.dead_zone,
            self.params.terminal_error,
            self.params.hold_quu,
        );
        let s2 = self.params.critic_basis_scale.powi(2);
        let form = self.params.critic_form;
        let prev_u = self.prev.map_or(*u_hat, |p| p.u);
        let mut aug = AugState::zeros();
        aug.fixed_rows_mut::<6>(0).copy_from(xbar);
        aug.fixed_rows_mut::<3>(6).copy_from(if form == CriticForm::Paper {
            &prev_u
        } else {
            u_hat
        });
        let feat: Feature = quad_feature(&aug);
        let mut sigma: CriticWeights =
            feat * b.transpose() - self.interval.feat0 * self.interval.b0.transpose();
        if form == CriticForm::OffPolicy {
            sigma += self.interval.corr_q;
        }
        let mut e1 = self.w.wc.dot(&sigma) + self.interval.cost;
        if rate_form {
            sigma /= dt;
            e1 /= dt;
        }
        self.note_e_c1(e1, dt);
        let n1 = 1.0 + s2 * sigma.norm_squared();
        let mut dwc = CriticWeights::zeros();
        if e1.abs() / n1.sqrt() >= dead_zone {
            dwc = sigma * (-alpha_c * s2 * dt * e1 / norm_pow(n1, power));
            self.diag.intervals += 1;
        } else {
            self.diag.dead_zone_skips += 1;
        }
        if terminal {
            let j_last = N_NODES - 1;
            let mut aug_f = AugState::zeros();
            aug_f.fixed_rows_mut::<6>(0).copy_from(xbar);
            let u_f = self.w.wa[j_last].transpose() * xbar;
            aug_f.fixed_rows_mut::<3>(6).copy_from(&u_f);
            let feat_f: Feature = quad_feature(&aug_f);
            let e_c2 = 0.5 * quad(xbar, &self.p_terminal) - self.w.wc.column(j_last).dot(&feat_f);
            let nf = 1.0 + s2 * feat_f.norm_squared();
            let step = alpha_c * s2 * dt * e_c2 / norm_pow(nf, power);
            let mut col = dwc.column_mut(j_last);
            col.axpy(step, &feat_f, 1.0);
        }
        if hold_quu {
            dwc.fixed_rows_mut::<6>(QUU_START).fill(0.0);
        }
        self.w.wc += dwc;
    }

    fn note_e_c1(&mut self, e1: f64, dt: f64) {
        self.last_e_c1 = e1;
        let k = (dt / self.params.horizon_s).min(1.0);
        let ms = self.diag.e_c1_rms.powi(2);
        let v = ms + k * (e1 * e1 - ms);
        self.diag.e_c1_rms = if v.is_finite() { v.sqrt() } else { self.diag.e_c1_rms };
    }

    /// Every weight finite and within the bound (the actor is inside the
    /// stabilising set by construction: it is projected after every step).
    fn weights_ok(&self) -> bool {
        let bound = self.params.weight_bound;
        let ok = |w: &f64| w.is_finite() && w.abs() <= bound;
        let critic = if self.params.critic_form == CriticForm::ValueAdvantage {
            self.w.va_s.iter().all(ok) && self.w.va_g.iter().all(|m| m.iter().all(ok))
        } else {
            self.w.wc.iter().all(ok)
        };
        critic && self.w.wa.iter().all(|m| m.iter().all(ok))
    }
}

/// The least-squares weights θ of `w` (isotropic; the terminal node's value
/// is P(T), which (17) imposes).
fn theta_of(w: &Weights, p_terminal: &Matrix6<f64>) -> Theta {
    let mut theta = Theta::zeros();
    for j in 0..N_NODES {
        let node = ls_critic::node_theta(&w.va_s.column(j).into_owned(), &w.va_g[j]);
        for (c, v) in node.iter().enumerate() {
            theta[j * PER_NODE + c] = *v;
        }
    }
    let k = (N_NODES - 1) * PER_NODE;
    theta[k] = p_terminal[(0, 0)];
    theta[k + 1] = p_terminal[(0, 3)];
    theta[k + 2] = p_terminal[(3, 3)];
    theta
}

/// Write θ into the value–advantage weights of `w`.
fn write_theta(w: &mut Weights, theta: &Theta) {
    for j in 0..N_NODES {
        let t = &theta.as_slice()[j * PER_NODE..(j + 1) * PER_NODE];
        w.va_s.set_column(j, &ls_critic::value_weights(t[0], t[1], t[2]));
        w.va_g[j] = ls_critic::advantage_weights(t[3], t[4]);
    }
}

/// First svec index of the Q_uu block (rows/columns 6..9 of a 9 × 9).
const QUU_START: usize = 39;

fn dominant_node(b: &SVector<f64, N_NODES>) -> usize {
    b.imax()
}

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

fn draw_probing(rng: &mut ChaCha8Rng, p: &LearningParams) -> Probing {
    let mut freq_hz = [[0.0; 3]; 3];
    let mut phase = [[0.0; 3]; 3];
    let (lo, hi) = (p.probing_min_hz, p.probing_max_hz.max(p.probing_min_hz + 1e-9));
    for axis in 0..3 {
        for k in 0..3 {
            freq_hz[axis][k] = rng.random_range(lo..hi);
            phase[axis][k] = rng.random_range(0.0..std::f64::consts::TAU);
        }
    }
    Probing { freq_hz, phase }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::safety::gain_in_set;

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

    #[test]
    fn no_learning_flies_the_initial_law_without_probing() {
        let params = LearningParams {
            alpha_c: 0.0,
            alpha_a: 0.0,
            probing_amplitude: 2.0,
            probing_fraction: 1.0,
            ..LearningParams::default()
        };
        let mut l = QLearner::new(&params).unwrap();
        let x = XBar::from_column_slice(&[1.0, -0.5, 0.2, 0.1, 0.0, -0.3]);
        for i in 0..500 {
            let s = l.step(i as f64 * 0.008, &x, StepGate::SEGMENT, |u| u);
            assert_eq!(s.u, l.initial_gain() * x);
            assert!(!s.learning && !s.fallback && s.probe == Vector3::zeros());
        }
        assert_eq!(l.actor_weights(), l.initial_actor_weights());
    }

    /// `steps` learning steps of 8 ms at the fixed state `x`, unprobed.
    fn learn_at(l: &mut QLearner, x: &XBar, steps: usize) {
        for i in 0..steps {
            l.step(i as f64 * 0.008, x, StepGate { learn: true, probe: false, hold: false }, |u| u);
        }
    }

    #[test]
    fn the_actor_stays_in_the_stabilising_set() {
        // a large actor rate and a critic that wants a positive gain (the
        // gradient's actor, which moves at once; the least-squares one waits
        // for identified nodes and then steps through the same projection)
        let params = LearningParams {
            alpha_a: 50.0,
            critic_update: CriticUpdate::Gradient,
            ..LearningParams::default()
        };
        let mut l = QLearner::new(&params).unwrap();
        let mut wc = l.critic_weights();
        for j in 0..N_NODES {
            let mut q = l.critic_matrix(crate::control::bases::NODE_TAU[j]);
            // Q_ux = −R K₀: greedy gain +K₀, a positive feedback
            let g: Gain = q.fixed_view::<3, 6>(6, 0).into_owned();
            q.fixed_view_mut::<3, 6>(6, 0).copy_from(&(-g));
            q.fixed_view_mut::<6, 3>(0, 6).copy_from(&(-g.transpose()));
            let col: Feature = svec(&q) * 0.5;
            wc.set_column(j, &col);
        }
        let wa = *l.actor_weights();
        l.set_weights(&wc, &wa).unwrap();
        learn_at(&mut l, &XBar::from_column_slice(&[1.0, -0.5, 0.2, 0.1, 0.0, -0.3]), 2000);
        let s = params.safety;
        for j in 0..N_NODES {
            let k = l.actor_weights()[j].transpose();
            assert!(gain_in_set(&k, &s), "node {j}: {k}");
            for i in 0..3 {
                assert!(-k[(i, i)] >= s.kp_min && -k[(i, i + 3)] >= s.kd_min);
            }
        }
        assert!(l.actor_drift() > 0.5, "the actor did move");
    }

    /// A learner whose critic and actor agree on a softer law than the
    /// initial one (so the actor's own step is nil), with the critic's rate
    /// at 0: the leakage alone moves the weights, back toward the initial
    /// law, and without it nothing moves.
    fn drift_after_20_s(leakage_per_s: f64, leakage_radius: f64) -> (f64, f64) {
        let mut params = LearningParams { alpha_c: 0.0, ..LearningParams::default() };
        params.safety.leakage_per_s = leakage_per_s;
        params.safety.leakage_radius = leakage_radius;
        let mut l = QLearner::new(&params).unwrap();
        let r = Matrix3::from_diagonal(&Vector3::from_column_slice(&params.r_diag));
        let mut soft = Gain::zeros();
        for i in 0..3 {
            soft[(i, i)] = -1.0;
            soft[(i, i + 3)] = -2.0;
        }
        let mut wc = l.critic_weights();
        for j in 0..N_NODES {
            let mut q = l.critic_matrix(crate::control::bases::NODE_TAU[j]);
            // Q_ux = −R K: the greedy gain is the soft law
            let g: Gain = -(r * soft);
            q.fixed_view_mut::<3, 6>(6, 0).copy_from(&g);
            q.fixed_view_mut::<6, 3>(0, 6).copy_from(&g.transpose());
            wc.set_column(j, &(svec(&q) * 0.5));
        }
        l.set_weights(&wc, &[soft.transpose(); N_NODES]).unwrap();
        let before = l.actor_drift();
        learn_at(&mut l, &XBar::from_column_slice(&[0.4, -0.2, 0.1, 0.1, 0.0, -0.1]), 2500);
        (before, l.actor_drift())
    }

    /// A critic whose greedy gain is softer than the actor, and data that
    /// identify nothing (a fixed state, unprobed): the gradient's actor
    /// follows the critic, the least-squares actor waits until the data
    /// identify the node.
    #[test]
    fn the_least_squares_actor_waits_for_an_identified_critic() {
        let drift = |update: CriticUpdate| {
            let params = LearningParams { critic_update: update, ..LearningParams::default() };
            let mut l = QLearner::new(&params).unwrap();
            let r = Matrix3::from_diagonal(&Vector3::from_column_slice(&params.r_diag));
            let mut soft = Gain::zeros();
            for i in 0..3 {
                soft[(i, i)] = -1.0;
                soft[(i, i + 3)] = -2.0;
            }
            let mut wc = l.critic_weights();
            for j in 0..N_NODES {
                let mut q = l.critic_matrix(crate::control::bases::NODE_TAU[j]);
                let g: Gain = -(r * soft);
                q.fixed_view_mut::<3, 6>(6, 0).copy_from(&g);
                q.fixed_view_mut::<6, 3>(0, 6).copy_from(&g.transpose());
                wc.set_column(j, &(svec(&q) * 0.5));
            }
            let wa = *l.initial_actor_weights();
            l.set_weights(&wc, &wa).unwrap();
            learn_at(&mut l, &XBar::from_column_slice(&[0.4, -0.2, 0.1, 0.1, 0.0, -0.1]), 2000);
            l.actor_drift()
        };
        assert!(drift(CriticUpdate::Gradient) > 0.1, "the gradient's actor moves");
        assert_eq!(drift(CriticUpdate::LeastSquares), 0.0, "nothing identified, nothing moves");
    }

    /// Four 1 m steps on the double integrator (ë = u), one per horizon,
    /// flown and probed by `l`.
    fn fly_four_steps(l: &mut QLearner) {
        let step_to = XBar::from_column_slice(&[1.0, -0.6, 0.4, 0.0, 0.0, 0.0]);
        let mut x = step_to;
        let dt = 0.008;
        for i in 0..1500 {
            if i % 375 == 0 {
                l.new_segment(i as f64 * dt);
                x = step_to;
            }
            let u = l.step(i as f64 * dt, &x, StepGate::SEGMENT, |u| u).u;
            for a in 0..3 {
                x[a + 3] += u[a] * dt;
                x[a] += x[a + 3] * dt;
            }
        }
    }

    /// Within the dead-zone an interval still brings its information: with
    /// a dead-zone no residual leaves, flying probed steps on the double
    /// integrator leaves every weight where it was and identifies the
    /// τ = 0 node all the same. (Skipping such intervals, as the dead-zone
    /// once did, left the covariance at its prior: each flight starts it
    /// afresh, so a critic that already fitted its data never identified a
    /// node again.)
    #[test]
    fn the_dead_zone_keeps_the_information_and_moves_nothing() {
        let mut params = LearningParams::default();
        params.safety.dead_zone = 1.0e12;
        let mut l = QLearner::new(&params).unwrap();
        let (critic0, actor0) = (l.critic_weights(), *l.actor_weights());
        fly_four_steps(&mut l);
        let ls = l.ls.as_ref().expect("the least-squares critic");
        // (the prior is 1; skipping leaves it there)
        assert!(ls.advantage_uncertainty(0) < 0.6, "{}", ls.advantage_uncertainty(0));
        // (up to the round-off of reading the estimate out per node)
        let (critic, actor) = (l.critic_weights(), *l.actor_weights());
        assert!((critic - critic0).amax() < 1e-9, "{critic} vs {critic0}");
        for (now, then) in actor.iter().zip(&actor0) {
            assert!((now - then).amax() < 1e-9, "{now} vs {then}");
        }
    }

    /// Probing on demand scales the probe by the critic's uncertainty at
    /// the node that dominates τ (relative to the certainty asked): the same
    /// flight with and without it, the probe at τ = 0.05 of the next horizon.
    #[test]
    fn probing_on_demand_probes_an_identified_node_less() {
        let flown = |demand: f64| {
            let mut params = LearningParams { probing_on_demand: demand, ..Default::default() };
            params.least_squares.actor_certainty = 1.0;
            let mut l = QLearner::new(&params).unwrap();
            fly_four_steps(&mut l);
            let u0 = l.ls.as_ref().unwrap().advantage_uncertainty(0);
            (l.probe(0.05, 0.15), u0)
        };
        let ((always, _), (on_demand, u0)) = (flown(0.0), flown(1.0));
        assert!(u0 < 0.9 && always.norm() > 1e-3, "{u0} {always}");
        assert!(
            (on_demand - always * u0).norm() < 1e-9 * always.norm(),
            "{on_demand} {always} {u0}"
        );
    }

    #[test]
    fn leakage_pulls_drifted_weights_back_to_the_initial_law() {
        let (before, without) = drift_after_20_s(0.0, 0.0);
        assert!((without - before).abs() < 1e-6 * before, "{before} → {without}");
        // inside the radius: no leakage
        let (before, inside) = drift_after_20_s(0.2, 1.1 * before);
        assert!((inside - before).abs() < 1e-6 * before, "{before} → {inside}");
        // beyond twice the radius: the full rate
        let (before, beyond) = drift_after_20_s(0.2, 0.25 * before);
        assert!(beyond < 0.8 * before, "{before} → {beyond}");
        // the nodes are weighted by their hat functions: the one at τ = 1
        // gets a twentieth of the time, the one at τ = 0 a quarter
        let (before, with) = drift_after_20_s(0.2, 0.0);
        assert!(with < 0.8 * before, "{before} → {with}");
        assert!(with > 0.2 * before, "not faster than σ: {before} → {with}");
    }
}
