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
    /// a narrow corridor a larger one would wall the goal off
    /// ([`ObstacleMap::margin_limit_m`]). Past it the vehicle is slowed
    /// instead ([`ObstacleMap::speed_scale_at`]). Whatever is nearer the
    /// goal than the inflation keeps only the goal's clearance from it
    /// (`planner/goal_cap.rs`), and the vehicle is slowed near it.
    ///
    /// [`ObstacleMap::speed_scale_at`]: super::ObstacleMap::speed_scale_at
    /// [`ObstacleMap::margin_limit_m`]: super::ObstacleMap::margin_limit_m
    pub max_margin_m: f64,
    /// Near what the goal caps below the deviation plus the headroom (an
    /// arena face or an obstacle the goal is close to), the vehicle is
    /// slowed as past the margin's limit: from the floor + that capped
    /// margin + the deviation and headroom + this lead (m) away, room to
    /// brake before it could deviate into it.
    pub slow_zone_m: f64,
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
            slow_zone_m: 0.25,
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
            ("slow_zone_m", self.slow_zone_m),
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
