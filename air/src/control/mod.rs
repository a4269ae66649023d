//! Q-learning tracker and Mellinger conversion (seed-paper.md (7)–(24)).
//!
//! Pure code: state, reference and time are arguments; no threads, clocks or
//! I/O; fixed-size nalgebra types, no heap allocation per update.
//!
//! - [`svec`]: svec / smat and the symmetric Kronecker product.
//! - [`bases`]: the time-varying hat bases ν(t), μ(t) over the horizon.
//! - [`params`]: parameters with the seed's defaults (serde + validation).
//! - [`qlearning`]: the actor-critic (13)–(21) with the active terminal error.
//! - [`mellinger`]: (22)–(24), force → attitude + collective thrust.
//! - [`thrust`]: collective thrust → normalised throttle with an online
//!   hover-throttle estimate.
//! - [`tracker`]: the per-update pipeline and its status.

pub mod bases;
pub mod mellinger;
pub mod params;
pub mod qlearning;
pub mod svec;
pub mod thrust;
pub mod tracker;

pub use mellinger::{mellinger, MellingerOutput};
pub use params::{LearningParams, LimitParams, ParamError, ThrustParams, TrackerParams};
pub use qlearning::{LearnStep, QLearner, XBar};
pub use thrust::ThrustMap;
pub use tracker::{
    limit_force, AttitudeThrustCmd, Reference, StateEstimate, Tracker, TrackerStatus,
};
