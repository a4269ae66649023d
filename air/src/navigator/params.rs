//! The navigator's tolerances and timings (the seed's values by default).

use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NavParams {
    /// Takeoff altitude above the start (m).
    pub takeoff_altitude_m: f64,
    /// Takeoff switches to Loiter within this distance (m) and speed (m/s).
    pub takeoff_tolerance_m: f64,
    pub takeoff_speed_tolerance_mps: f64,
    /// An intermediate waypoint counts as reached within this distance (m).
    pub waypoint_tolerance_m: f64,
    /// ... and below this speed (m/s): the seed's "reached x_r" (x_r has zero
    /// velocity). Each segment then starts near rest, so the tracker flies it
    /// nearly straight instead of cutting the corner towards an obstacle.
    pub waypoint_speed_tolerance_mps: f64,
    /// The goal counts as reached within this distance (m) and speed (m/s).
    pub goal_tolerance_m: f64,
    pub goal_speed_tolerance_mps: f64,
    /// Land aims this far below the ground so the vehicle settles on it (m).
    pub land_push_m: f64,
    /// Touchdown: below this height (m) and vertical speed (m/s) ...
    pub touchdown_height_m: f64,
    pub touchdown_speed_mps: f64,
    /// ... for this long (s), then disarm.
    pub touchdown_hold_s: f64,
    /// Repeat the arm command this often until armed (s).
    pub arm_retry_s: f64,
}

impl Default for NavParams {
    fn default() -> Self {
        NavParams {
            takeoff_altitude_m: 1.0,
            takeoff_tolerance_m: 0.1,
            takeoff_speed_tolerance_mps: 0.3,
            waypoint_tolerance_m: 0.1,
            waypoint_speed_tolerance_mps: 0.3,
            goal_tolerance_m: rrtqx_common::scenario::GOAL_TOLERANCE_M,
            goal_speed_tolerance_mps: 0.1,
            land_push_m: 0.3,
            touchdown_height_m: 0.05,
            touchdown_speed_mps: 0.1,
            touchdown_hold_s: 0.5,
            arm_retry_s: 0.5,
        }
    }
}

impl NavParams {
    /// Every value finite and positive; names the first that is not.
    pub fn validate(&self) -> Result<(), String> {
        let fields = [
            ("takeoff_altitude_m", self.takeoff_altitude_m),
            ("takeoff_tolerance_m", self.takeoff_tolerance_m),
            ("takeoff_speed_tolerance_mps", self.takeoff_speed_tolerance_mps),
            ("waypoint_tolerance_m", self.waypoint_tolerance_m),
            ("waypoint_speed_tolerance_mps", self.waypoint_speed_tolerance_mps),
            ("goal_tolerance_m", self.goal_tolerance_m),
            ("goal_speed_tolerance_mps", self.goal_speed_tolerance_mps),
            ("land_push_m", self.land_push_m),
            ("touchdown_height_m", self.touchdown_height_m),
            ("touchdown_speed_mps", self.touchdown_speed_mps),
            ("touchdown_hold_s", self.touchdown_hold_s),
            ("arm_retry_s", self.arm_retry_s),
        ];
        for (name, v) in fields {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("navigator.{name} must be positive, got {v}"));
            }
        }
        Ok(())
    }
}
