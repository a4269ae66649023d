//! Q-learning tracker and Mellinger conversion (seed-paper.md (7)–(24)).
//!
//! Pure code: state, reference and time are arguments; no threads, clocks or
//! I/O; fixed-size nalgebra types, no heap allocation per update.
//!
//! - [`svec`]: svec / smat and the symmetric Kronecker product.
//! - [`bases`]: the time-varying hat bases ν(t), μ(t) over the horizon.
//! - [`params`]: parameters with the seed's defaults (serde + validation).
//! - [`qlearning`]: the actor-critic (13)–(21) with the active terminal error,
//!   learning in flight (weights kept across waypoints).
//! - [`ls_critic`]: the critic by recursive least squares (the default;
//!   `critic_update = "gradient"` is the seed's (20)).
//! - [`actor_whitening`]: the actor's step preconditioned by its regressor's
//!   information (`least_squares.actor_whitening`, 10 by default).
//! - [`excitation`]: the excitation monitor (λ_min of running regressor Grams).
//! - [`safety`]: projection onto stabilising gains, the fallback supervisor.
//! - [`guidance`]: the position error the law flies on (look-ahead on the
//!   edge, capped).
//! - [`disturbance`]: the horizontal disturbance estimate (extended-state
//!   observer).
//! - [`mellinger`]: (22)–(24), force → attitude + collective thrust.
//! - [`thrust`]: collective thrust → normalised throttle with an online
//!   hover-throttle estimate.
//! - [`tracker`]: the per-update pipeline and its status.

pub mod actor_whitening;
pub mod bases;
pub mod disturbance;
pub mod excitation;
pub mod guidance;
pub mod ls_critic;
pub mod mellinger;
pub mod params;
pub mod qlearning;
pub mod safety;
pub mod svec;
pub mod thrust;
pub mod tracker;

pub use mellinger::{mellinger, MellingerOutput};
pub use params::{
    DisturbanceParams, ExcitationParams, LearningParams, LimitParams, ParamError, SafetyParams,
    ThrustParams, TrackerParams,
};
pub use qlearning::{Diagnostics, LearnStep, QLearner, StepGate, XBar};
pub use thrust::ThrustMap;
pub use tracker::{
    limit_force, AttitudeThrustCmd, Reference, StateEstimate, Tracker, TrackerStatus, TrackingMode,
};
