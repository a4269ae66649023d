//! The vehicle interface: the only way the rest of `air` talks to the
//! aircraft. One trait, backends chosen by flag or config; nothing else in
//! `air` knows which one runs.
//!
//! - [`sim`]: the simulated vehicle over Zenoh (`vehicle/state`,
//!   `vehicle/setpoint`, `vehicle/command`).
//! - [`mavlink`]: PX4 or ArduPilot (or `rrtqx-sim --mavlink`) over MAVLink.
//! - [`state_gate`]: the plausibility check every state passes before the
//!   controller (whichever backend it came from).
//!
//! Frames: everything here is ENU/FLU; a backend that speaks NED/FRD (PX4
//! over MAVLink) converts inside itself, in exactly one place
//! (`rrtqx_common::ned`, called only by the MAVLink agent).

pub mod mavlink;
pub mod sim;
pub mod state_gate;

use rrtqx_common::mavlink_link::MavAddress;
use rrtqx_common::msg::{AttitudeThrust, VehicleCommand, VehicleState};
use serde::{Deserialize, Serialize};
use std::str::FromStr;

#[derive(Debug, thiserror::Error)]
pub enum VehicleError {
    #[error("vehicle link: {0}")]
    Link(String),
}

/// Commands out; states and events come in through the callbacks given to
/// the backend.
pub trait VehicleInterface: Send + Sync {
    fn send_setpoint(&self, setpoint: &AttitudeThrust) -> Result<(), VehicleError>;
    fn send_command(&self, command: VehicleCommand) -> Result<(), VehicleError>;
    /// Lockstep: answer `state` when there is nothing to command (on the
    /// ground, idle), so a lockstep simulator steps on; never a set-point
    /// the vehicle would fly.
    fn answer_idle(&self, state: &VehicleState) -> Result<(), VehicleError>;
    /// Backend name for status and logs.
    fn name(&self) -> &'static str;
    /// A line of link figures for the log at exit.
    fn figures(&self) -> String {
        String::new()
    }
}

/// What an autopilot tells the navigator beyond its states.
#[derive(Clone, Debug, PartialEq)]
pub enum VehicleEvent {
    /// The autopilot refused (or never acknowledged) a command: `action`
    /// ("OFFBOARD mode", "arm", …) with its result ("MAV_RESULT_DENIED", …).
    Refused { action: String, result: String },
    /// The autopilot left offboard control on its own (failsafe, pilot).
    LeftOffboard { mode: String },
    /// The autopilot stopped talking.
    Lost { detail: String },
}

/// Which backend, from `--vehicle` or `vehicle.interface`: `sim` or
/// `mavlink:ADDRESS`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum VehicleSpec {
    /// The simulated vehicle (`rrtqx-sim`) over Zenoh.
    Sim,
    /// An autopilot over MAVLink at a mavlink crate address.
    Mavlink(MavAddress),
}

impl FromStr for VehicleSpec {
    type Err = String;
    fn from_str(s: &str) -> Result<VehicleSpec, String> {
        match s {
            "sim" => Ok(VehicleSpec::Sim),
            "mavlink" => Err("'mavlink' needs an address: mavlink:udpin:127.0.0.1:14540, \
                mavlink:tcpout:127.0.0.1:5760 or mavlink:serial:/dev/ttyTHS1:921600"
                .into()),
            _ => match s.strip_prefix("mavlink:") {
                Some(address) => {
                    address.parse().map(VehicleSpec::Mavlink).map_err(|e| e.to_string())
                }
                None => Err(format!("'{s}': the vehicle is 'sim' or 'mavlink:ADDRESS'")),
            },
        }
    }
}

impl std::fmt::Display for VehicleSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            VehicleSpec::Sim => write!(f, "sim"),
            VehicleSpec::Mavlink(a) => write!(f, "mavlink:{a}"),
        }
    }
}

/// `[vehicle]` of the parameter file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VehicleParams {
    /// "sim" or "mavlink:ADDRESS"; `--vehicle` overrides it.
    pub interface: String,
    pub mavlink: mavlink::MavlinkParams,
}

impl Default for VehicleParams {
    fn default() -> Self {
        VehicleParams { interface: "sim".into(), mavlink: mavlink::MavlinkParams::default() }
    }
}

impl VehicleParams {
    pub fn validate(&self) -> Result<(), String> {
        self.interface.parse::<VehicleSpec>().map_err(|e| format!("vehicle.interface: {e}"))?;
        self.mavlink.validate()
    }
}

/// A callback for every vehicle state.
pub type StateSink = Box<dyn Fn(VehicleState) + Send + Sync>;
/// A callback for every vehicle event.
pub type EventSink = Box<dyn Fn(VehicleEvent) + Send + Sync>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse_or_say_why() {
        assert_eq!("sim".parse::<VehicleSpec>(), Ok(VehicleSpec::Sim));
        let m = "mavlink:udpin:127.0.0.1:14540".parse::<VehicleSpec>().unwrap();
        assert_eq!(m.to_string(), "mavlink:udpin:127.0.0.1:14540");
        assert!("mavlink:serial:/dev/ttyTHS1:921600".parse::<VehicleSpec>().is_ok());
        assert!("mavlink".parse::<VehicleSpec>().unwrap_err().contains("needs an address"));
        assert!("mavlink:udp:1".parse::<VehicleSpec>().unwrap_err().contains("scheme"));
        assert!("px4".parse::<VehicleSpec>().is_err());
    }
}
