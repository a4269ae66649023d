//! Parameters of the MAVLink backend (`[vehicle.mavlink]`).

use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MavlinkParams {
    /// Our own MAVLink system id (a companion usually shares the autopilot's).
    pub system_id: u8,
    /// Our component id (191: MAV_COMP_ID_ONBOARD_COMPUTER).
    pub component_id: u8,
    /// The autopilot's system id; 0 takes the first autopilot heard.
    pub target_system: u8,
    /// The autopilot's component id (1: MAV_COMP_ID_AUTOPILOT1).
    pub target_component: u8,
    /// ODOMETRY rate requested with MAV_CMD_SET_MESSAGE_INTERVAL (Hz).
    pub state_rate_hz: f64,
    /// No ODOMETRY for this long: use LOCAL_POSITION_NED + ATTITUDE_QUATERNION (s).
    pub odometry_timeout_s: f64,
    /// No HEARTBEAT from the autopilot for this long: vehicle lost (s). The
    /// heartbeat comes at 1 Hz, so this is longer than `failsafe.vehicle_lost_s`,
    /// which still bounds the loss of state.
    pub heartbeat_lost_s: f64,
    /// Wait this long for a COMMAND_ACK before retrying (s).
    pub ack_timeout_s: f64,
    /// Send a command at most this many times.
    pub command_tries: u32,
    /// Stream set-points for this long (vehicle clock) before asking for
    /// offboard control, which PX4 refuses without a second of them (s).
    pub stream_before_offboard_s: f64,
    /// The arena origin in the autopilot's local NED frame (m).
    pub arena_origin_ned: [f64; 3],
    /// The arena's x axis, counter-clockwise from local east (degrees).
    pub arena_yaw_deg: f64,
}

impl Default for MavlinkParams {
    fn default() -> Self {
        MavlinkParams {
            system_id: 1,
            component_id: 191,
            target_system: 0,
            target_component: 1,
            state_rate_hz: 125.0,
            odometry_timeout_s: 1.0,
            heartbeat_lost_s: 3.0,
            ack_timeout_s: 1.0,
            command_tries: 3,
            stream_before_offboard_s: 1.2,
            arena_origin_ned: [0.0; 3],
            arena_yaw_deg: 0.0,
        }
    }
}

impl MavlinkParams {
    /// The first out-of-range value, named.
    pub fn validate(&self) -> Result<(), String> {
        for (name, v) in [
            ("state_rate_hz", self.state_rate_hz),
            ("odometry_timeout_s", self.odometry_timeout_s),
            ("heartbeat_lost_s", self.heartbeat_lost_s),
            ("ack_timeout_s", self.ack_timeout_s),
            ("stream_before_offboard_s", self.stream_before_offboard_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("vehicle.mavlink.{name} must be positive, got {v}"));
            }
        }
        if self.command_tries == 0 {
            return Err("vehicle.mavlink.command_tries must be at least 1".into());
        }
        if self.system_id == 0 {
            return Err("vehicle.mavlink.system_id must be in 1..=255".into());
        }
        if !self.arena_origin_ned.iter().chain([&self.arena_yaw_deg]).all(|v| v.is_finite()) {
            return Err("vehicle.mavlink.arena_origin_ned and arena_yaw_deg must be finite".into());
        }
        Ok(())
    }
}
