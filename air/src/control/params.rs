//! Tracker parameters with the seed's defaults, deserialisable from a config
//! (serde, `deny_unknown_fields`, missing fields take the defaults) and
//! validated by [`TrackerParams::validate`].
//!
//! `alpha_c = 0` with `alpha_a = 0` is a valid configuration whatever the
//! other keys: the fixed initial law (no probing, no learned file), with the
//! disturbance estimate still on — the baseline every comparison uses.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// A parameter that is out of its admissible range.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("invalid tracker parameter `{name}` = {value}: {reason}")]
pub struct ParamError {
    pub name: &'static str,
    pub value: f64,
    pub reason: &'static str,
}

fn check(name: &'static str, value: f64, ok: bool, reason: &'static str) -> Result<(), ParamError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(ParamError { name, value, reason })
    }
}

/// The reading of the IRL Bellman equation (15) the critic error (16) uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CriticForm {
    /// (16) as printed: U = [x̄; u] with the applied u and its cost. (15)
    /// holds for Q* only along u = u*, so with u ≠ u* this critic does not
    /// converge to the Q-function; kept for comparison.
    Paper,
    /// (15) at the actor's action (the u* of (15)): U = [x̄; û], the policy's
    /// cost ½ûᵀRû, and the off-policy correction −∫(u − û)ᵀQ̂_ux x̄ dτ for the
    /// applied u ≠ û (probing, limits). Q_π is an exact fixed point; the
    /// gradient runs on the 45 entries of ½svec(Q̄) per node, where the
    /// Q_ux direction is badly conditioned (slow).
    OffPolicy,
    /// The same error as `OffPolicy`, with the critic basis written in
    /// value–advantage coordinates per node: S_j (the value ½x̄ᵀS_jx̄ of the
    /// actor) and G_j = Q_ux,j, with Q_uu = R and
    /// Q_xx,j = S_j − K_jᵀG_j − G_jᵀK_j − K_jᵀRK_j (K_j the actor gain), so
    /// the value and the u–x block have decoupled regressors.
    ValueAdvantage,
}

/// How the value–advantage critic solves its Bellman residual.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CriticUpdate {
    /// The seed's normalised gradient (20) on every entry of S_j and G_j.
    /// It flew best with `irl_interval_s = 0` (every sample).
    Gradient,
    /// Recursive least squares on the isotropic critic
    /// ([`super::ls_critic`]), the default: requires
    /// `critic_form = "value_advantage"`, `safety.isotropic` and isotropic
    /// M, R, P(T) while learning is on.
    LeastSquares,
}

/// The least-squares critic ([`super::ls_critic`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LeastSquaresParams {
    /// Prior covariance of each weight (weight units²): how far the data
    /// may move the initial critic before it is trusted.
    pub p0: f64,
    /// Forgetting time constant (s of learning; 0 = none): the critic
    /// evaluates an actor that moves, so old intervals lose weight.
    pub forgetting_s: f64,
    /// Forgetting stops while the covariance's trace is above this.
    pub trace_max: f64,
    /// The actor at a node learns only while the critic's advantage block
    /// there has a variance below this fraction of its prior (or, with
    /// `input_structure`, at the terminal node while B̂ is identified): it
    /// follows the greedy gain only where the data identify it (certainty
    /// equivalence). 1 or more: always. 0.3 by default (0.1 until the
    /// τ = ½ node was probed: with it, that node's estimate is followed
    /// once its variance is below 0.3 of its prior, which it reaches in
    /// most flights; BENCHMARKS.md).
    pub actor_certainty: f64,
    /// Recursive instrumental variables instead of least squares on the
    /// Bellman residual: the value block's instrument is the interval's
    /// start (−b_j(τ₀) f(x̄₀) per 1 s), which what happens inside the
    /// interval does not touch; the advantage block is its own instrument.
    /// Least squares on the residual is biased when the interval's end is
    /// noisy (gusts, sensor noise): in flight its greedy gain drifts soft
    /// once the actor follows it (five flights of steps: plain least
    /// squares, whose actor follows it, ends at a gain error of 0.64 with
    /// the whitened actor, more than the PD law's 0.65; BENCHMARKS.md). On
    /// by default since 2026-12-24.
    pub instrument: bool,
    /// The actor's step (21) preconditioned per node by the inverse of its
    /// regressor's information, (R_j/λ_max + I/w)⁻¹(1 + 1/w) with
    /// w = `actor_whitening`: the direction the transients barely excite
    /// (k_d against k_p: e_v ≈ −1.1 e_p) moves up to 1 + w times as fast as
    /// (21), the dominant one as fast. 0 = (21) as written; 10 by default
    /// since 2026-12-24 (without it k_d at τ = 0 stays near 2.8 against
    /// the Riccati gain's 1.79).
    pub actor_whitening: f64,
    /// Time constant of that information R_j (s of learning).
    pub actor_whitening_s: f64,
    /// Correlation length in τ of the advantage weights' prior: the prior
    /// covariance of a weight at nodes τ_i and τ_j is p0·exp(−|τ_i − τ_j|/ℓ)
    /// (0 = independent nodes). The flight's data identify the early nodes
    /// only (x̄ is centimetres late in a horizon); with the correlation
    /// what they learn carries to the late ones, and what little the late
    /// intervals say corrects it. 8 by default (BENCHMARKS.md).
    pub node_correlation_tau: f64,
    /// The terminal node's advantage, which no data identify (late in a
    /// horizon x̄ is centimetres), is read as G = B̂ᵀP(T): (15)'s Q-function
    /// has Q_ux(τ) = BᵀS(τ) with the one input matrix B of ẋ = f(x) + Bu,
    /// and S(T) = P(T). B̂ (one (β_p, β_v) for every axis) is fitted to the
    /// non-terminal nodes whose value and advantage are both identified
    /// (ARCHITECTURE.md). The greedy gain at τ = 1 is then R⁻¹B̂ᵀP(T) (in
    /// the (k_p, k_d) sense) instead of the initial law's. On by default.
    pub input_structure: bool,
    /// With the whitened actor and `input_structure`, the step at the
    /// terminal node while its advantage is read from B̂ is scaled up by the
    /// best-informed node's regressor scale λ_max(R) over its own, at most
    /// this much: late in a horizon x̄ is centimetres and (21)'s step,
    /// ∝ |x̄|²/(1 + |x̄|²), a thousandth of an early node's, so the
    /// terminal actor never moved towards R⁻¹B̂ᵀP(T). 1 = off; 100 by
    /// default (the steps: both targets on 9 of 9 seeds, 7 off; the lab 16
    /// of 21, 17 off; BENCHMARKS.md). Equalising every node instead (the
    /// lab 18 of 21) made the CI flight's Q̂ rise from one quarter of a
    /// horizon to the next.
    pub actor_equalise_max: f64,
}

impl Default for LeastSquaresParams {
    fn default() -> Self {
        Self {
            p0: 1.0e3,
            forgetting_s: 20.0,
            trace_max: 2.5e4,
            actor_certainty: 0.3,
            instrument: true,
            actor_whitening: 10.0,
            actor_whitening_s: 5.0,
            node_correlation_tau: 8.0,
            input_structure: true,
            actor_equalise_max: 100.0,
        }
    }
}

/// The excitation monitor: exponentially forgotten Gram matrices of the
/// critic's regressors, per basis node and axis; a block learns only while
/// the smallest eigenvalue of its Gram is above the threshold.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExcitationParams {
    /// Forgetting time constant of the Gram matrices (s).
    pub window_s: f64,
    /// λ_min threshold of the value block's Gram ((m²/s)²).
    pub value_threshold: f64,
    /// λ_min threshold of the advantage block's Gram ((m/s² · m)²).
    pub advantage_threshold: f64,
}

impl Default for ExcitationParams {
    fn default() -> Self {
        Self { window_s: 1.0, value_threshold: 1e-6, advantage_threshold: 1e-8 }
    }
}

/// Safe adaptation (Ioannou & Sun): the set the actor is projected onto, the
/// critic's dead-zone and the fallback supervisor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyParams {
    /// Per axis, u_i = −k_p (p_i − p_r,i) − k_d (v_i − v_r,i) + cross terms:
    /// k_p ∈ [kp_min, kp_max], k_d ∈ [kd_min, kd_max], k_d ≥ max_lag_s · k_p
    /// (the double integrator behind a first-order lag shorter than
    /// max_lag_s is then stable, Routh), |cross term| ≤ cross_gain_max.
    pub kp_min: f64,
    pub kp_max: f64,
    pub kd_min: f64,
    pub kd_max: f64,
    pub max_lag_s: f64,
    pub cross_gain_max: f64,
    /// Restrict the set to isotropic gains [k_p I, k_d I] (no cross terms),
    /// so a step is flown along its line (see `control::safety`).
    pub isotropic: bool,
    /// The critic does not learn while its normalised Bellman residual
    /// |e_c1| / √(1 + σᵀσ) is below this (dead-zone against drift from noise,
    /// attitude lag and thrust error).
    pub dead_zone: f64,
    /// Switching σ-modification (leakage): while learning, every learned
    /// weight also moves toward the initial law's, Ẇ = (20)/(21) −
    /// σ_s (Ŵ − Ŵ₀), with σ_s = 0 while the actor's drift ‖Ŵ_a − Ŵ_a0‖ is
    /// within `leakage_radius` and rising linearly to `leakage_per_s` (1/s)
    /// at twice the radius. Inside the ball learning is unbiased; outside
    /// it the weights cannot wander off (parameter drift). Radius 0: plain
    /// σ-modification; rate 0 (the default): off, see ARCHITECTURE.md.
    pub leakage_per_s: f64,
    pub leakage_radius: f64,
    /// Fallback: V = ½x̄ᵀP(T)x̄ above `trip_growth` × max(V at the start of
    /// the horizon, V of a `trip_floor_m` position error) trips it.
    pub trip_growth: f64,
    pub trip_floor_m: f64,
    /// The fallback (PD law, learning off, weights back to the last
    /// segment flown without a trip) lasts at least this long (s) and until
    /// the error is below the floor again; waypoints do not re-arm it.
    pub rearm_s: f64,
    /// The trip that makes this many ends learning until air restarts.
    pub max_trips: u32,
}

impl Default for SafetyParams {
    fn default() -> Self {
        Self {
            kp_min: 0.05,
            kp_max: 6.0,
            kd_min: 0.3,
            kd_max: 6.0,
            max_lag_s: 0.3,
            cross_gain_max: 0.5,
            isotropic: true,
            dead_zone: 0.5,
            leakage_per_s: 0.0,
            leakage_radius: 3.0,
            trip_growth: 2.0,
            trip_floor_m: 0.25,
            rearm_s: 10.0,
            max_trips: 3,
        }
    }
}

/// The actor-critic (seed §2, §4.2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LearningParams {
    /// Critic convergence rate α_c (20). With the least-squares critic
    /// (`critic_update`) the rate is the covariance's, and α_c only
    /// switches the critic on (> 0) or off (0).
    pub alpha_c: f64,
    /// Actor convergence rate α_a (21) (the step is normalised by 1 + x̄ᵀx̄).
    /// The seed's 0.5 is 3.0 here: on the rigid body, five flights of 1 m
    /// steps reach 0.90 × the PD law's cost with 0.5 and per-axis gains;
    /// with the isotropic set (`safety.isotropic`) 0.78–0.85 × with 3.0
    /// (the five-flight test of tests/control_flights.rs, BENCHMARKS.md).
    pub alpha_a: f64,
    /// Finite horizon T, seconds.
    pub horizon_s: f64,
    /// diag P(T) over x̄ = [p − p_r; v − v_r].
    pub p_terminal_diag: [f64; 6],
    /// diag R.
    pub r_diag: [f64; 3],
    /// diag M.
    pub m_diag: [f64; 6],
    /// Initial (and fallback) PD law: u = −kp (p − p_r) − kd (v − v_r).
    pub kp_init: f64,
    pub kd_init: f64,
    /// Integrate (20) with the Bellman residual as a rate, σ/Δt and e_c1/Δt
    /// (the continuous-time residual dQ̂/dt + ½(x̄ᵀMx̄ + uᵀRu)), instead of
    /// the literal one-sample difference. The literal form makes the e_c1
    /// step O(Δt³) per sample: at 125 Hz the critic then hardly learns.
    pub ec1_rate_form: bool,
    /// Which reading of (15)/(16) the critic learns, see [`CriticForm`].
    pub critic_form: CriticForm,
    /// How the critic solves (16), see [`CriticUpdate`].
    pub critic_update: CriticUpdate,
    pub least_squares: LeastSquaresParams,
    /// Amplitude s of the critic bases, ν(t) = s b(τ) ⊗ I₄₅ (free in the
    /// paper). With the normalised law (20) the step along σ is
    /// α_c s²|σ|²/(1 + s²|σ|²)^p; weights and status are reported in Q̄
    /// units (½svec(Q̄) per node) whatever s. 3 in flight: the value block
    /// then converges within a few segments (1 learned 0.84 × the PD law's
    /// cost in five flights, 3 learned 0.81 ×).
    pub critic_basis_scale: f64,
    /// Relative amplitude of the advantage (G = Q_ux) bases against the value
    /// bases in `ValueAdvantage` form (a diagonal basis scaling, i.e. a
    /// preconditioner of (20) between the two decoupled blocks). 1 in
    /// flight: a larger one makes G follow the noise of the value block's
    /// residual (2: 0.88 × the PD law's cost after five flights, 1: 0.81 ×).
    pub advantage_basis_scale: f64,
    /// Exponent of the normaliser in (20): 2 as printed, σ/(1 + σᵀσ)²; 1 is
    /// the classic normalised LMS, σ/(1 + σᵀσ) (default: with 2 the critic
    /// converges too slowly to reach the optimum in the checked horizons,
    /// see tests/control_optimum.rs).
    pub critic_normalisation_power: u8,
    /// Hold the Q_uu block of the critic at R, as (8) states exactly and
    /// model-free (R is the designer's).
    pub hold_quu: bool,
    /// Apply the terminal error e_c2 (17) (the reference code multiplied it by 0).
    pub terminal_error: bool,
    /// Probing-noise amplitude (m/s², per axis; 0 = off), for persistence of
    /// excitation (the RRT-Q^X recipe): a sum of three sinusoids with seeded
    /// random phases and frequencies in [probing_min_hz, probing_max_hz],
    /// re-drawn each horizon, decaying as e^(−(t − t_k)/probing_decay_s) and
    /// windowed to the first `probing_fraction` of each horizon. Only while
    /// learning (α_c or α_a > 0), on a segment (not in hold or land), above
    /// `min_altitude_m`, and only while the law flies the waypoint's own
    /// error (not along a long edge's look-ahead, where nothing learns).
    /// 0.3 m/s² by default: with the isotropic gains it costs clearance,
    /// not contacts (BENCHMARKS.md has every shipped scenario's).
    pub probing_amplitude: f64,
    /// The probing amplitude (m/s²) of a learner whose learned-weights file
    /// (`learned_file`, `--learned`) has flown fewer than
    /// `probing_early_flights` flights: exploration pays when later flights
    /// inherit what it identifies, so a new file's first flights probe
    /// harder. Without a file every flight probes at `probing_amplitude`.
    pub probing_amplitude_early: f64,
    /// How many of a learned file's flights probe at
    /// `probing_amplitude_early`: 0 (none) by default. With 3 at 0.5 the
    /// lab's fifth chained flight met both learning targets on 15 of 21
    /// seeds (11 without) and the steps in wind on 8 of 9 (7), but the CI
    /// flight's Fig. 6 check failed in one segment, Q̂'s second quarter
    /// above its first; at 0.4 the lab met them on 10 of 21
    /// (BENCHMARKS.md).
    pub probing_early_flights: u32,
    /// Fraction of each horizon during which probing is applied: 0.6, so
    /// that it reaches into the τ = ½ node's support (τ ∈ (0, ¾)).
    pub probing_fraction: f64,
    /// Decay time of the probing (s): 6 by default, so that a third of the
    /// horizon in the probing still has 0.23 m/s² where the τ = ½ node
    /// learns (with 1.5 s, the default until 2026-12-24, 0.11 m/s² moved
    /// the settled vehicle by millimetres and the node was never
    /// identified).
    pub probing_decay_s: f64,
    pub probing_min_hz: f64,
    pub probing_max_hz: f64,
    /// Seed of the probing noise.
    pub probing_seed: u64,
    /// Probing on demand (least-squares critic): the probing at τ is scaled
    /// by (u_j / `least_squares.actor_certainty`)^p, capped at 1, with u_j
    /// the critic's advantage variance (relative to its prior) at the node
    /// that dominates τ and p this exponent: a node the data already
    /// identify is probed less, one they do not is probed in full.
    /// 0 = probe regardless.
    pub probing_on_demand: f64,
    /// The IRL interval Δt of (15)–(16) (s): the Bellman residual is taken
    /// over this many seconds of samples (integrals by the trapezoid per
    /// sample), and (20)–(21) step once per interval. 0 = every sample, as
    /// Algorithm 1 (l. 9) has it. A longer interval divides the weight of
    /// the measurement noise in σ by its length. With the least-squares
    /// critic (the default) 0.08 s since 2026-12-24 (with the instrument
    /// and the whitened actor, five flights of steps on seed 7 end at a
    /// gain error of 0.53 with 0.04 s, 0.29 with 0.08 s; with plain least
    /// squares 0.04 s flew best, 0.74–0.77 × the PD law's cost, against
    /// 0.79–0.81 × with every sample). The gradient
    /// learned less with it (0.04 s: 0.91 ×, 0.016 s: 0.88 ×, every
    /// sample: 0.81 ×): set 0 with `critic_update = "gradient"`.
    pub irl_interval_s: f64,
    /// Learning runs only above this altitude (m, world z).
    pub min_altitude_m: f64,
    /// Learning runs only for 0 < Δt < this (s).
    pub max_dt_s: f64,
    /// A critic weight with |w| above this trips the fallback to the initial law.
    pub weight_bound: f64,
    pub excitation: ExcitationParams,
    pub safety: SafetyParams,
    /// The hold problem: with the seed's diagonal P(T) the optimal gain near
    /// τ = 1 has no position feedback. In hold (loiter, blocked) the law is
    /// the receding-horizon one, the actor's gain at τ = 0 (the first gain of
    /// a horizon that starts now), and probing stops. The horizon a segment
    /// started still learns to its end (off-policy: the receding law is a
    /// deviation u − û like any other); a horizon that starts in hold does
    /// not (x̄ ≈ 0 carries nothing but noise).
    pub receding_hold: bool,
    /// The actor–critic gap ‖K̂ − K_greedy‖/‖K_greedy‖ (over the nodes)
    /// and the relative change of G over the last horizon below which the
    /// learner reports itself converged.
    pub converged_gap: f64,
    pub converged_change: f64,
    /// Learned-weights file ("" = none): loaded at start (a missing file is
    /// created with the initial law), saved when the vehicle lands. A
    /// relative path is taken from the config file's folder. Ignored with
    /// α_c = α_a = 0.
    pub learned_file: String,
}

impl Default for LearningParams {
    fn default() -> Self {
        Self {
            alpha_c: 10.0,
            alpha_a: 3.0,
            horizon_s: 3.0,
            p_terminal_diag: [100.0, 100.0, 100.0, 10.0, 10.0, 10.0],
            r_diag: [20.0, 20.0, 20.0],
            m_diag: [10.0, 10.0, 10.0, 30.0, 30.0, 30.0],
            kp_init: 2.07,
            kd_init: 3.0,
            ec1_rate_form: true,
            critic_form: CriticForm::ValueAdvantage,
            critic_update: CriticUpdate::LeastSquares,
            least_squares: LeastSquaresParams::default(),
            hold_quu: true,
            critic_basis_scale: 3.0,
            critic_normalisation_power: 1,
            advantage_basis_scale: 1.0,
            terminal_error: true,
            probing_amplitude: 0.3,
            probing_amplitude_early: 0.5,
            probing_early_flights: 0,
            probing_fraction: 0.6,
            probing_decay_s: 6.0,
            probing_min_hz: 0.5,
            probing_max_hz: 2.0,
            probing_seed: 0x5eed,
            probing_on_demand: 0.0,
            irl_interval_s: 0.08,
            min_altitude_m: 0.6,
            max_dt_s: 0.1,
            weight_bound: 1.0e5,
            excitation: ExcitationParams::default(),
            safety: SafetyParams::default(),
            receding_hold: true,
            converged_gap: 0.05,
            converged_change: 0.02,
            learned_file: String::new(),
        }
    }
}

/// Force limits applied to f_des = u + g e_z (mass-normalised, m/s²).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LimitParams {
    /// Largest tilt of f_des from the vertical, degrees.
    pub max_tilt_deg: f64,
    /// Smallest vertical component of f_des (> 0 keeps z_B,des defined).
    pub min_accel_z: f64,
    /// Largest ‖f_des‖.
    pub max_accel: f64,
    /// Largest position error the law sees (m): a farther waypoint is flown
    /// to as if it were this far, which bounds the speed (about
    /// k_p / k_d × this) and keeps long steps on their line.
    pub max_position_error_m: f64,
}

impl Default for LimitParams {
    fn default() -> Self {
        Self { max_tilt_deg: 35.0, min_accel_z: 2.0, max_accel: 18.0, max_position_error_m: 1.5 }
    }
}

/// Mapping of the collective mass-normalised thrust c to a normalised
/// throttle in [0, 1] with an online hover-throttle estimate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ThrustParams {
    /// Initial hover throttle (the throttle that gives c = g).
    pub hover_throttle_init: f64,
    /// Bounds of the hover-throttle estimate.
    pub hover_throttle_min: f64,
    pub hover_throttle_max: f64,
    /// Throttle output bounds.
    pub throttle_min: f64,
    pub throttle_max: f64,
    /// Time constant of the vertical-acceleration low-pass filter, s.
    pub accel_filter_s: f64,
    /// Time constant of the hover-throttle estimator, s (0 = no estimation).
    pub estimator_s: f64,
    /// The estimator runs only above this altitude (m) and with Δt < max_dt.
    pub min_altitude_m: f64,
    /// Below that altitude, with a climb commanded and no climb, the
    /// estimate ramps up at this rate (1/s) until lift-off.
    pub ground_ramp_per_s: f64,
}

impl Default for ThrustParams {
    fn default() -> Self {
        Self {
            hover_throttle_init: 0.5,
            hover_throttle_min: 0.1,
            hover_throttle_max: 0.9,
            throttle_min: 0.02,
            throttle_max: 1.0,
            accel_filter_s: 0.1,
            estimator_s: 1.0,
            min_altitude_m: 0.1,
            ground_ramp_per_s: 0.1,
        }
    }
}

/// The horizontal disturbance estimate (wind, drag, any unmodelled force):
/// an extended-state observer on the measured velocity, the horizontal twin
/// of the hover-throttle estimate; its output is subtracted from the
/// learner's u.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DisturbanceParams {
    pub enabled: bool,
    /// Observer bandwidth ω_o (rad/s): both observer poles at −ω_o.
    pub bandwidth_rad_s: f64,
    /// Bound of the estimate's norm (m/s²).
    pub max_accel: f64,
    /// The observer runs only above this altitude (m): on the ground the
    /// contact force is not a disturbance.
    pub min_altitude_m: f64,
    /// The bandwidth follows the measured velocity noise σ̂ (the Kalman
    /// scaling ω ∝ R^(-1/4), R ∝ σ̂²): ω_o = bandwidth_rad_s ·
    /// (reference_noise_mps / σ̂)^½, within [min_bandwidth_rad_s,
    /// max_bandwidth_rad_s]. Off: ω_o = bandwidth_rad_s always.
    pub noise_adaptive: bool,
    /// The velocity noise (m/s, one sample's std) at which ω_o is
    /// bandwidth_rad_s.
    pub reference_noise_mps: f64,
    pub min_bandwidth_rad_s: f64,
    pub max_bandwidth_rad_s: f64,
    /// Time constant of the noise estimate (s).
    pub noise_time_s: f64,
}

impl Default for DisturbanceParams {
    fn default() -> Self {
        Self {
            enabled: true,
            bandwidth_rad_s: 4.0,
            max_accel: 5.0,
            min_altitude_m: 0.1,
            noise_adaptive: true,
            reference_noise_mps: 0.01,
            min_bandwidth_rad_s: 2.0,
            max_bandwidth_rad_s: 8.0,
            noise_time_s: 1.0,
        }
    }
}

/// All tracker parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackerParams {
    pub learning: LearningParams,
    pub limits: LimitParams,
    pub thrust: ThrustParams,
    pub disturbance: DisturbanceParams,
    /// Constant yaw set-point ψ_des, radians (ENU, from x east).
    pub yaw_rad: f64,
    /// Gravity, m/s².
    pub gravity: f64,
}

impl Default for TrackerParams {
    fn default() -> Self {
        Self {
            learning: LearningParams::default(),
            limits: LimitParams::default(),
            thrust: ThrustParams::default(),
            disturbance: DisturbanceParams::default(),
            yaw_rad: 0.0,
            gravity: 9.81,
        }
    }
}

impl LearningParams {
    pub fn validate(&self) -> Result<(), ParamError> {
        check("alpha_c", self.alpha_c, self.alpha_c >= 0.0, "must be ≥ 0")?;
        check("alpha_a", self.alpha_a, self.alpha_a >= 0.0, "must be ≥ 0")?;
        check("horizon_s", self.horizon_s, self.horizon_s > 0.0, "must be > 0")?;
        for &p in &self.p_terminal_diag {
            check("p_terminal_diag", p, p > 0.0, "P(T) must be positive definite")?;
        }
        for &r in &self.r_diag {
            check("r_diag", r, r > 0.0, "R must be positive definite")?;
        }
        for &m in &self.m_diag {
            check("m_diag", m, m >= 0.0, "M must be positive semi-definite")?;
        }
        check(
            "critic_basis_scale",
            self.critic_basis_scale,
            self.critic_basis_scale > 0.0,
            "must be > 0",
        )?;
        check(
            "critic_normalisation_power",
            self.critic_normalisation_power as f64,
            matches!(self.critic_normalisation_power, 1 | 2),
            "must be 1 or 2",
        )?;
        check(
            "advantage_basis_scale",
            self.advantage_basis_scale,
            self.advantage_basis_scale > 0.0,
            "must be > 0",
        )?;
        check("kp_init", self.kp_init, self.kp_init > 0.0, "the initial law must stabilise")?;
        check("kd_init", self.kd_init, self.kd_init > 0.0, "the initial law must stabilise")?;
        check(
            "probing_amplitude",
            self.probing_amplitude,
            self.probing_amplitude >= 0.0,
            "must be ≥ 0",
        )?;
        check(
            "probing_amplitude_early",
            self.probing_amplitude_early,
            self.probing_amplitude_early >= 0.0,
            "must be ≥ 0",
        )?;
        check(
            "probing_fraction",
            self.probing_fraction,
            (0.0..=1.0).contains(&self.probing_fraction),
            "must be in [0, 1]",
        )?;
        check("min_altitude_m", self.min_altitude_m, true, "must be finite")?;
        check("max_dt_s", self.max_dt_s, self.max_dt_s > 0.0, "must be > 0")?;
        check("weight_bound", self.weight_bound, self.weight_bound > 0.0, "must be > 0")?;
        check("probing_decay_s", self.probing_decay_s, self.probing_decay_s > 0.0, "must be > 0")?;
        check(
            "probing_min_hz",
            self.probing_min_hz,
            self.probing_min_hz > 0.0 && self.probing_min_hz <= self.probing_max_hz,
            "must be in (0, probing_max_hz]",
        )?;
        check("probing_max_hz", self.probing_max_hz, true, "must be finite")?;
        check(
            "probing_on_demand",
            self.probing_on_demand,
            self.probing_on_demand >= 0.0,
            "must be >= 0",
        )?;
        check(
            "irl_interval_s",
            self.irl_interval_s,
            self.irl_interval_s >= 0.0 && self.irl_interval_s < self.max_dt_s.min(self.horizon_s),
            "must be in [0, min(max_dt_s, horizon_s))",
        )?;
        if self.critic_update == CriticUpdate::LeastSquares && !self.learning_off() {
            // the least-squares critic is isotropic: each key that is not
            // is named (with learning off nothing is solved for)
            const NEEDS: &str = "must be isotropic (equal on every axis) with \
                                 critic_update = least_squares (the default); \
                                 critic_update = gradient learns per-axis weights";
            let iso = |d: &[f64]| d.iter().all(|v| *v == d[0]);
            check("m_diag", self.m_diag[0], iso(&self.m_diag[..3]), NEEDS)?;
            check("m_diag", self.m_diag[3], iso(&self.m_diag[3..]), NEEDS)?;
            check(
                "p_terminal_diag",
                self.p_terminal_diag[0],
                iso(&self.p_terminal_diag[..3]),
                NEEDS,
            )?;
            check(
                "p_terminal_diag",
                self.p_terminal_diag[3],
                iso(&self.p_terminal_diag[3..]),
                NEEDS,
            )?;
            check("r_diag", self.r_diag[0], iso(&self.r_diag), NEEDS)?;
            check(
                "safety.isotropic",
                0.0,
                self.safety.isotropic,
                "must be true (1) with critic_update = least_squares (the default), \
                 or set critic_update = gradient",
            )?;
            check(
                "critic_form",
                0.0,
                self.critic_form == CriticForm::ValueAdvantage,
                "must be value_advantage with critic_update = least_squares (the \
                 default), or set critic_update = gradient",
            )?;
            let l = &self.least_squares;
            check("least_squares.p0", l.p0, l.p0 > 0.0, "must be > 0")?;
            check(
                "least_squares.forgetting_s",
                l.forgetting_s,
                l.forgetting_s >= 0.0,
                "must be ≥ 0",
            )?;
            check("least_squares.trace_max", l.trace_max, l.trace_max > 0.0, "must be > 0")?;
            check(
                "least_squares.actor_certainty",
                l.actor_certainty,
                l.actor_certainty > 0.0,
                "must be > 0",
            )?;
            check(
                "least_squares.actor_whitening",
                l.actor_whitening,
                l.actor_whitening >= 0.0,
                "must be ≥ 0",
            )?;
            check(
                "least_squares.node_correlation_tau",
                l.node_correlation_tau,
                (0.0..=super::ls_critic::MAX_NODE_CORRELATION_TAU)
                    .contains(&l.node_correlation_tau),
                "must be in [0, 1000]",
            )?;
            check(
                "least_squares.actor_equalise_max",
                l.actor_equalise_max,
                l.actor_equalise_max >= 1.0 && l.actor_equalise_max.is_finite(),
                "must be ≥ 1 and finite",
            )?;
            check(
                "least_squares.actor_whitening_s",
                l.actor_whitening_s,
                l.actor_whitening_s > 0.0,
                "must be > 0",
            )?;
        }
        let e = &self.excitation;
        check("excitation.window_s", e.window_s, e.window_s > 0.0, "must be > 0")?;
        check(
            "excitation.value_threshold",
            e.value_threshold,
            e.value_threshold >= 0.0,
            "must be ≥ 0",
        )?;
        check(
            "excitation.advantage_threshold",
            e.advantage_threshold,
            e.advantage_threshold >= 0.0,
            "must be ≥ 0",
        )?;
        let s = &self.safety;
        check("safety.kp_min", s.kp_min, s.kp_min >= 0.0, "must be ≥ 0")?;
        check("safety.kp_max", s.kp_max, s.kp_max > s.kp_min, "must exceed kp_min")?;
        check("safety.kd_min", s.kd_min, s.kd_min > 0.0, "must be > 0")?;
        check("safety.kd_max", s.kd_max, s.kd_max > s.kd_min, "must exceed kd_min")?;
        check("safety.max_lag_s", s.max_lag_s, s.max_lag_s >= 0.0, "must be ≥ 0")?;
        check("safety.cross_gain_max", s.cross_gain_max, s.cross_gain_max >= 0.0, "must be ≥ 0")?;
        check("safety.dead_zone", s.dead_zone, s.dead_zone >= 0.0, "must be ≥ 0")?;
        check("safety.leakage_per_s", s.leakage_per_s, s.leakage_per_s >= 0.0, "must be ≥ 0")?;
        check("safety.leakage_radius", s.leakage_radius, s.leakage_radius >= 0.0, "must be ≥ 0")?;
        check("safety.trip_growth", s.trip_growth, s.trip_growth > 1.0, "must be > 1")?;
        check("safety.trip_floor_m", s.trip_floor_m, s.trip_floor_m > 0.0, "must be > 0")?;
        check("safety.rearm_s", s.rearm_s, s.rearm_s >= 0.0, "must be ≥ 0")?;
        let inside = (s.kp_min..=s.kp_max).contains(&self.kp_init)
            && (s.kd_min..=s.kd_max).contains(&self.kd_init)
            && self.kd_init >= s.max_lag_s * self.kp_init;
        check(
            "kp_init",
            self.kp_init,
            inside,
            "the initial law must lie in the stabilising set (safety.kp_*, kd_*, max_lag_s)",
        )?;
        check("converged_gap", self.converged_gap, self.converged_gap > 0.0, "must be > 0")?;
        check(
            "converged_change",
            self.converged_change,
            self.converged_change > 0.0,
            "must be > 0",
        )?;
        Ok(())
    }

    /// α_c = α_a = 0: the fixed initial law.
    pub fn learning_off(&self) -> bool {
        self.alpha_c == 0.0 && self.alpha_a == 0.0
    }
}

impl TrackerParams {
    pub fn validate(&self) -> Result<(), ParamError> {
        self.learning.validate()?;
        let l = &self.limits;
        check(
            "max_tilt_deg",
            l.max_tilt_deg,
            l.max_tilt_deg > 0.0 && l.max_tilt_deg < 89.0,
            "must be in (0, 89)",
        )?;
        check(
            "min_accel_z",
            l.min_accel_z,
            l.min_accel_z > 0.0 && l.min_accel_z < self.gravity,
            "must be in (0, g)",
        )?;
        check("max_accel", l.max_accel, l.max_accel > self.gravity, "must exceed g")?;
        check(
            "max_position_error_m",
            l.max_position_error_m,
            l.max_position_error_m > 0.0,
            "must be positive",
        )?;
        let t = &self.thrust;
        check(
            "hover_throttle_min",
            t.hover_throttle_min,
            t.hover_throttle_min > 0.0 && t.hover_throttle_min <= t.hover_throttle_max,
            "must be in (0, hover_throttle_max]",
        )?;
        check(
            "hover_throttle_max",
            t.hover_throttle_max,
            t.hover_throttle_max <= 1.0,
            "must be ≤ 1",
        )?;
        check(
            "hover_throttle_init",
            t.hover_throttle_init,
            (t.hover_throttle_min..=t.hover_throttle_max).contains(&t.hover_throttle_init),
            "must be within the hover-throttle bounds",
        )?;
        check(
            "throttle_min",
            t.throttle_min,
            t.throttle_min >= 0.0 && t.throttle_min < t.throttle_max,
            "must be in [0, throttle_max)",
        )?;
        check("throttle_max", t.throttle_max, t.throttle_max <= 1.0, "must be ≤ 1")?;
        check("accel_filter_s", t.accel_filter_s, t.accel_filter_s > 0.0, "must be > 0")?;
        check("estimator_s", t.estimator_s, t.estimator_s >= 0.0, "must be ≥ 0")?;
        check("min_altitude_m", t.min_altitude_m, true, "must be finite")?;
        check("ground_ramp_per_s", t.ground_ramp_per_s, t.ground_ramp_per_s >= 0.0, "must be ≥ 0")?;
        let d = &self.disturbance;
        check(
            "disturbance.bandwidth_rad_s",
            d.bandwidth_rad_s,
            d.bandwidth_rad_s > 0.0,
            "must be > 0",
        )?;
        check("disturbance.max_accel", d.max_accel, d.max_accel >= 0.0, "must be ≥ 0")?;
        check(
            "disturbance.reference_noise_mps",
            d.reference_noise_mps,
            d.reference_noise_mps > 0.0,
            "must be > 0",
        )?;
        check(
            "disturbance.min_bandwidth_rad_s",
            d.min_bandwidth_rad_s,
            d.min_bandwidth_rad_s > 0.0 && d.min_bandwidth_rad_s <= d.max_bandwidth_rad_s,
            "must be in (0, max_bandwidth_rad_s]",
        )?;
        check("disturbance.max_bandwidth_rad_s", d.max_bandwidth_rad_s, true, "must be finite")?;
        check("disturbance.noise_time_s", d.noise_time_s, d.noise_time_s > 0.0, "must be > 0")?;
        check("disturbance.min_altitude_m", d.min_altitude_m, true, "must be finite")?;
        check("yaw_rad", self.yaw_rad, true, "must be finite")?;
        check("gravity", self.gravity, self.gravity > 0.0, "must be > 0")?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_seed_and_valid() {
        let p = TrackerParams::default();
        p.validate().unwrap();
        assert_eq!(p.learning.alpha_c, 10.0);
        // the seed's 0.5 learns too slowly in flight (tests/control_flights.rs)
        assert_eq!(p.learning.alpha_a, 3.0);
        assert_eq!(p.learning.horizon_s, 3.0);
        assert_eq!(p.learning.p_terminal_diag, [100.0, 100.0, 100.0, 10.0, 10.0, 10.0]);
        assert_eq!(p.learning.r_diag, [20.0; 3]);
        assert_eq!(p.learning.m_diag, [10.0, 10.0, 10.0, 30.0, 30.0, 30.0]);
    }

    #[test]
    fn deserialise_partial_and_reject_unknown() {
        let p: TrackerParams =
            serde_json::from_str(r#"{"learning":{"alpha_c":5.0},"yaw_rad":0.5}"#).unwrap();
        assert_eq!(p.learning.alpha_c, 5.0);
        assert_eq!(p.learning.alpha_a, LearningParams::default().alpha_a);
        assert_eq!(p.yaw_rad, 0.5);
        assert!(serde_json::from_str::<TrackerParams>(r#"{"learning":{"alpha_x":5.0}}"#).is_err());
        assert!(serde_json::from_str::<TrackerParams>(r#"{"bogus":1}"#).is_err());
    }

    #[test]
    fn validation_rejects_bad_values() {
        let mut p = TrackerParams::default();
        p.learning.r_diag[1] = 0.0;
        assert_eq!(p.validate().unwrap_err().name, "r_diag");
        let mut p = TrackerParams::default();
        p.learning.horizon_s = f64::NAN;
        assert!(p.validate().is_err());
        let mut p = TrackerParams::default();
        p.limits.max_tilt_deg = 95.0;
        assert!(p.validate().is_err());
        let mut p = TrackerParams::default();
        p.learning.safety.kd_max = 2.0;
        assert_eq!(p.validate().unwrap_err().name, "kp_init", "the PD law outside the set");
    }

    #[test]
    fn the_least_squares_critic_names_the_key_that_is_not_isotropic() {
        let mut p = TrackerParams::default();
        p.learning.critic_update = CriticUpdate::LeastSquares;
        p.validate().unwrap();
        let mut q = p.clone();
        q.learning.r_diag[2] = 30.0;
        assert_eq!(q.validate().unwrap_err().name, "r_diag");
        let mut q = p.clone();
        q.learning.safety.isotropic = false;
        assert_eq!(q.validate().unwrap_err().name, "safety.isotropic");
        let mut q = p.clone();
        q.learning.critic_form = CriticForm::OffPolicy;
        assert_eq!(q.validate().unwrap_err().name, "critic_form");
    }

    #[test]
    fn no_learning_is_valid_whatever_the_other_keys() {
        let mut p = TrackerParams::default();
        p.learning.alpha_c = 0.0;
        p.learning.alpha_a = 0.0;
        p.learning.probing_amplitude = 2.0;
        // per-axis weights, which the least-squares critic (the default)
        // refuses while it learns
        p.learning.r_diag = [20.0, 25.0, 30.0];
        p.learning.learned_file = "weights.json".into();
        p.validate().unwrap();
        assert!(p.learning.learning_off());
    }
}
