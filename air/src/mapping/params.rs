//! Mapping parameters: the kinodynamic margin and tracked-obstacle handling
//! (the sweep of moving obstacles is the planner's: `planner.rrtx.sweep_horizon_s`).

use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MapParams {
    /// Kinodynamic margin on top of the vehicle radius and the clearance
    /// floor before any deviation is measured (m). The vehicle deviates
    /// from its first edges before the margin can follow (7 cm in the lab,
    /// where a path cut tight around a box by the first path then came to
    /// 4.1–4.7 cm with 3 cm here); 5 cm is the most the lab's 1 m takeoff
    /// under its 1.3 m ceiling allows.
    pub initial_margin_m: f64,
    /// The margin follows the largest measured deviation up to this (m): in
    /// a narrow corridor a larger one would wall the goal off. It stops
    /// lower where a larger one would put the goal itself inside the
    /// inflated map ([`ObstacleMap::margin_limit_m`]). Past it the vehicle
    /// is slowed instead ([`ObstacleMap::speed_scale`]).
    ///
    /// [`ObstacleMap::speed_scale`]: super::ObstacleMap::speed_scale
    /// [`ObstacleMap::margin_limit_m`]: super::ObstacleMap::margin_limit_m
    pub max_margin_m: f64,
    /// The slow-down never goes below this fraction of the configured speed.
    pub min_speed_scale: f64,
    /// The margin covers the largest measured deviation plus this (m), and
    /// the slow-down aims at the deviation plus this: the margin grows
    /// before the vehicle reaches it, not after, and a slowed vehicle keeps
    /// some room under the margin's limit (limit × headroom / (deviation +
    /// headroom), taking the deviation as proportional to the speed).
    /// (With 0, 7 of 204 MAVLink flights of lab-crossing and
    /// lab-crossing-return came within 4.1–4.7 cm of an obstacle; the two
    /// whose judge named it passed a box after a 5.6–5.9 cm deviation, the
    /// margin at 5 cm.)
    pub margin_headroom_m: f64,
    /// The margin's granularity (m): a deviation within the headroom of the
    /// margin raises it to the next multiple of this, so the planner hears
    /// of it at most once per step.
    pub margin_step_m: f64,
    /// A tracked obstacle is re-sent when it moved more than this (m).
    pub move_threshold_m: f64,
    /// A tracked obstacle not seen for this long is dropped (s).
    pub tracked_timeout_s: f64,
}

impl Default for MapParams {
    fn default() -> Self {
        MapParams {
            initial_margin_m: 0.05,
            max_margin_m: 0.1,
            min_speed_scale: 0.3,
            margin_headroom_m: 0.01,
            margin_step_m: 0.01,
            move_threshold_m: 0.05,
            tracked_timeout_s: 2.0,
        }
    }
}

impl MapParams {
    pub fn validate(&self) -> Result<(), String> {
        let non_negative = [
            ("initial_margin_m", self.initial_margin_m),
            ("max_margin_m", self.max_margin_m),
            ("margin_headroom_m", self.margin_headroom_m),
            ("margin_step_m", self.margin_step_m),
            ("move_threshold_m", self.move_threshold_m),
        ];
        for (name, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("mapping.{name} must be non-negative, got {v}"));
            }
        }
        if self.max_margin_m < self.initial_margin_m {
            return Err("mapping.max_margin_m must be at least mapping.initial_margin_m".into());
        }
        if !(self.min_speed_scale > 0.0 && self.min_speed_scale <= 1.0) {
            return Err(format!(
                "mapping.min_speed_scale must be in (0, 1], got {}",
                self.min_speed_scale
            ));
        }
        if !(self.tracked_timeout_s.is_finite() && self.tracked_timeout_s > 0.0) {
            return Err(format!(
                "mapping.tracked_timeout_s must be positive, got {}",
                self.tracked_timeout_s
            ));
        }
        Ok(())
    }
}
