//! The navigator's tolerances and timings (the seed's values by default).

use rrtqx_common::geometry::Vec3;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NavParams {
    /// Takeoff altitude above the start (m).
    pub takeoff_altitude_m: f64,
    /// Takeoff switches to Loiter within this distance (m) and speed (m/s).
    pub takeoff_tolerance_m: f64,
    pub takeoff_speed_tolerance_mps: f64,
    /// An intermediate waypoint counts as reached within this distance (m),
    /// less where the path turns there ([`NavParams::reach_tolerance_m`]).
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

/// At a turn this sharp or sharper the tolerance is at its smallest.
const TIGHTEST_TURN_COS_HALF: f64 = 0.5;

impl NavParams {
    /// The distance within which `path[i]` counts as reached: the waypoint
    /// tolerance where the path goes on straight, shrinking with the turn θ
    /// it makes there as cos(θ/2), to half of it for turns of 120° and
    /// more. A vehicle that counts a waypoint as reached while still r
    /// short of it starts the next edge up to r off it; where the path
    /// turns back round an obstacle's corner that offset is towards the
    /// obstacle (a lab-crossing run, flown 7–8 cm off such an edge, came to
    /// 4.6 cm from the box). The path's start and end keep the plain
    /// tolerance (there is no turn to measure).
    pub fn reach_tolerance_m(&self, path: &[Vec3], i: usize) -> f64 {
        let tolerance = self.waypoint_tolerance_m;
        if i == 0 || i + 1 >= path.len() {
            return tolerance;
        }
        let (d_in, d_out) = (path[i] - path[i - 1], path[i + 1] - path[i]);
        let (n_in, n_out) = (d_in.norm(), d_out.norm());
        if n_in < 1e-9 || n_out < 1e-9 {
            return tolerance;
        }
        // cos(θ/2) = sqrt((1 + cos θ) / 2)
        let cos_turn = (d_in.dot(&d_out) / (n_in * n_out)).clamp(-1.0, 1.0);
        let cos_half = ((1.0 + cos_turn) / 2.0).sqrt();
        tolerance * cos_half.max(TIGHTEST_TURN_COS_HALF)
    }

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
