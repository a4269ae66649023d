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
    /// ... and within this distance (m) of the next edge
    /// ([`NavParams::lateral_offset_m`]): the next edge is flown from where
    /// the vehicle is, and the margin is measured only past the waypoint
    /// tolerance, so an offset there would cut in unmeasured.
    pub waypoint_lateral_tolerance_m: f64,
    /// A waypoint reached but for the lateral tolerance for this long (s):
    /// the vehicle flies straight on to the next waypoint when that leg is
    /// free, or the planner plans on from where it is
    /// (`FlightCore::resolve_settled`; a vehicle whose position error stays
    /// larger than the lateral tolerance would otherwise hover at the
    /// waypoint for good).
    pub waypoint_settle_s: f64,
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
            waypoint_lateral_tolerance_m: 0.03,
            waypoint_settle_s: 3.0,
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

    /// How far `p_world` is off the line of the edge after `path[i]` (0 at
    /// the path's end): the offset the next edge is flown with. Reached
    /// 9 cm short of a 45° turn round a lab box, the vehicle flew the next
    /// edge 6.6 cm off it, towards the box, and came to 4.2 cm from it
    /// over MAVLink.
    pub fn lateral_offset_m(&self, path: &[Vec3], i: usize, p_world: &Vec3) -> f64 {
        let Some(next) = path.get(i + 1) else { return 0.0 };
        let rel = p_world - path[i];
        match (next - path[i]).try_normalize(1e-9) {
            Some(along) => (rel - along * rel.dot(&along)).norm(),
            None => rel.norm(),
        }
    }

    /// The speed `v_world` counts against the waypoint speed tolerance at
    /// `path[i]`: all of it, except at a path's start with an edge after
    /// it, where a velocity along that edge is the vehicle already flying
    /// it and only the rest counts (the part across the edge or back
    /// along it). A repaired path starts where the vehicle was when the
    /// planner repaired; one that arrives at speed and leads on the way
    /// the vehicle flies is flown on, while one that turns away is still
    /// reached and slowed at first, so the vehicle does not cut from its
    /// old heading across a corner. (Slowing at every start made a vehicle
    /// whose margin had just grown overshoot its start, inside the margin,
    /// and loop back to it: 4.9 cm from a lab box.)
    pub fn reach_speed_mps(&self, path: &[Vec3], i: usize, v_world: &Vec3) -> f64 {
        let edge = match (i, path.get(1)) {
            (0, Some(next)) => next - path[0],
            _ => return v_world.norm(),
        };
        let Some(along) = edge.try_normalize(1e-9) else { return v_world.norm() };
        (v_world - along * v_world.dot(&along).max(0.0)).norm()
    }

    /// Every value finite and positive; names the first that is not.
    pub fn validate(&self) -> Result<(), String> {
        let fields = [
            ("takeoff_altitude_m", self.takeoff_altitude_m),
            ("takeoff_tolerance_m", self.takeoff_tolerance_m),
            ("takeoff_speed_tolerance_mps", self.takeoff_speed_tolerance_mps),
            ("waypoint_tolerance_m", self.waypoint_tolerance_m),
            ("waypoint_speed_tolerance_mps", self.waypoint_speed_tolerance_mps),
            ("waypoint_lateral_tolerance_m", self.waypoint_lateral_tolerance_m),
            ("waypoint_settle_s", self.waypoint_settle_s),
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
