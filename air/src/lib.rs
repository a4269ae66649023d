//! rrtqx-air: the airborne stack.
//!
//! - [`planner`]: the dynamic RRTˣ replanner (pure: budgets and time are
//!   arguments).
//! - [`control`]: the continuous-time Q-learning actor-critic and the
//!   Mellinger conversion (pure: state, reference and time are arguments).
//! - [`learned`]: the learned-weights file carried from flight to flight.

pub mod config;
pub mod control;
pub mod flight;
pub mod learned;
pub mod mapping;
pub mod navigator;
pub mod planner;
pub mod replan;
pub mod tracking_figures;
pub mod tree_view;
pub mod vehicle;
