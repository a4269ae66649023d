//! The vehicle interface: the only way the rest of `air` talks to the
//! aircraft. One trait, backends chosen by flag or config; nothing else in
//! `air` knows which one runs.
//!
//! - [`sim`]: the simulated vehicle over Zenoh (`vehicle/state`,
//!   `vehicle/setpoint`, `vehicle/command`).
//!
//! Frames: everything here is ENU/FLU; a backend that speaks NED/FRD (PX4
//! over MAVLink) converts inside itself, in exactly one place.

pub mod sim;

use rrtqx_common::msg::{AttitudeThrust, VehicleCommand, VehicleState};

#[derive(Debug, thiserror::Error)]
pub enum VehicleError {
    #[error("vehicle link: {0}")]
    Link(String),
}

/// Commands out; states come in through the callback given to the backend.
pub trait VehicleInterface: Send + Sync {
    fn send_setpoint(&self, setpoint: &AttitudeThrust) -> Result<(), VehicleError>;
    fn send_command(&self, command: VehicleCommand) -> Result<(), VehicleError>;
    /// Backend name for status and logs.
    fn name(&self) -> &'static str;
}

/// The backends this build has.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Backend {
    /// The simulated vehicle (`rrtqx-sim`) over Zenoh.
    Sim,
}

/// A callback for every vehicle state.
pub type StateSink = Box<dyn Fn(VehicleState) + Send + Sync>;
