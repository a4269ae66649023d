//! The airborne stack's parameter file: one TOML document with every
//! parameter of the seed's stack. `rrtqx-air --print-config` prints the
//! defaults; an unknown key or an out-of-range value is an error naming it.

use crate::control::TrackerParams;
use crate::mapping::MapParams;
use crate::navigator::NavParams;
use crate::planner::PlannerConfig;
use crate::vehicle::VehicleParams;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Why a parameter file was refused.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{file}: {reason}")]
    Parse { file: String, reason: String },
    #[error("{file}: {reason}")]
    Invalid { file: String, reason: String },
}

/// Publication rates (Hz).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RateParams {
    pub status_hz: f64,
    /// Decimated tree snapshots (≤ 2 Hz by design).
    pub tree_hz: f64,
    /// Learning diagnostics (`learning`).
    pub learning_hz: f64,
    /// Every learned weight (`learning/weights`), at most 1 Hz.
    pub weights_hz: f64,
}

impl Default for RateParams {
    fn default() -> Self {
        RateParams { status_hz: 10.0, tree_hz: 2.0, learning_hz: 25.0, weights_hz: 1.0 }
    }
}

/// The planner thread: budgets around the pure RRTˣ.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlannerParams {
    /// A goto is rejected when no first path is found within this (ms).
    pub goal_budget_ms: f64,
    /// Work per planner-thread iteration between event checks (ms).
    pub step_budget_ms: f64,
    /// Stop growing past this many nodes (repairs still run).
    pub max_nodes: usize,
    /// At most this many edges in a tree snapshot.
    pub tree_snapshot_edges: usize,
    /// RNG seed of the tree (same seed + same events → same tree).
    pub seed: u64,
    /// A still-free path being flown is replaced only by one shorter by this
    /// fraction of what remains of it (no dithering between near-equal routes).
    pub switch_improvement: f64,
    /// In lockstep (`--lockstep`) the planner runs between vehicle states
    /// on counted work instead of wall-clock budgets, so a run decides the
    /// same on any machine: this many samples per vehicle state.
    pub lockstep_iterations_per_state: usize,
    /// In lockstep, a goto is rejected when no first path comes within this
    /// many samples (the wall-clock `goal_budget_ms` in real time).
    pub lockstep_goal_iterations: usize,
    /// In lockstep, samples spent improving a first path before it is
    /// answered (200 ms of growth in real time).
    pub lockstep_improve_iterations: usize,
    /// RRTˣ tuning.
    pub rrtx: PlannerConfig,
}

impl Default for PlannerParams {
    fn default() -> Self {
        PlannerParams {
            goal_budget_ms: 500.0,
            step_budget_ms: 5.0,
            max_nodes: 20_000,
            tree_snapshot_edges: 2_000,
            seed: 1,
            switch_improvement: 0.1,
            lockstep_iterations_per_state: 32,
            lockstep_goal_iterations: 60_000,
            lockstep_improve_iterations: 4_000,
            rrtx: PlannerConfig::default(),
        }
    }
}

/// Failsafe timeouts and levels.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FailsafeParams {
    /// No vehicle state for this long: stop commanding, report "vehicle lost" (s).
    pub vehicle_lost_s: f64,
    /// Pre-arm: the battery (`VehicleState::battery`, 0..1) must be at
    /// least this for a takeoff.
    pub takeoff_min_battery: f64,
    /// Airborne with the battery below this: land (where the vehicle is,
    /// or at the nearest free column), once per flight.
    pub land_battery: f64,
    /// The plausibility gate: the largest acceleration a state may imply
    /// (m/s²); a position farther than ‖v‖Δt + ½aΔt² + `state_slack_m`
    /// from the last state's is dropped.
    pub state_max_accel_mps2: f64,
    pub state_slack_m: f64,
}

impl Default for FailsafeParams {
    fn default() -> Self {
        FailsafeParams {
            vehicle_lost_s: 0.5,
            takeoff_min_battery: 0.3,
            land_battery: 0.2,
            state_max_accel_mps2: 40.0,
            state_slack_m: 0.1,
        }
    }
}

impl FailsafeParams {
    pub fn gate(&self) -> crate::vehicle::state_gate::GateParams {
        crate::vehicle::state_gate::GateParams {
            max_accel_mps2: self.state_max_accel_mps2,
            slack_m: self.state_slack_m,
            ..Default::default()
        }
    }

    pub fn validate(&self) -> Result<(), String> {
        let f = self.vehicle_lost_s;
        if !(f.is_finite() && f > 0.0) {
            return Err(format!("failsafe.vehicle_lost_s must be positive, got {f}"));
        }
        for (key, v) in
            [("takeoff_min_battery", self.takeoff_min_battery), ("land_battery", self.land_battery)]
        {
            if !(0.0..=1.0).contains(&v) {
                return Err(format!("failsafe.{key} must be in [0, 1], got {v}"));
            }
        }
        for (key, v) in [
            ("state_max_accel_mps2", self.state_max_accel_mps2),
            ("state_slack_m", self.state_slack_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("failsafe.{key} must be positive, got {v}"));
            }
        }
        if self.land_battery > self.takeoff_min_battery {
            return Err(format!(
                "failsafe.land_battery ({}) must not exceed failsafe.takeoff_min_battery ({}): a takeoff would land at once",
                self.land_battery, self.takeoff_min_battery
            ));
        }
        Ok(())
    }
}

/// Every parameter of the airborne stack.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AirConfig {
    pub rates: RateParams,
    pub navigator: NavParams,
    pub control: TrackerParams,
    pub planner: PlannerParams,
    pub mapping: MapParams,
    pub failsafe: FailsafeParams,
    pub vehicle: VehicleParams,
}

impl AirConfig {
    pub fn load(path: &Path) -> Result<AirConfig, ConfigError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|e| ConfigError::Parse { file: file.clone(), reason: e.to_string() })?;
        Self::parse(&text, &file)
    }

    pub fn parse(text: &str, file: &str) -> Result<AirConfig, ConfigError> {
        let config: AirConfig = toml::from_str(text)
            .map_err(|e| ConfigError::Parse { file: file.to_string(), reason: e.to_string() })?;
        config
            .validate()
            .map_err(|reason| ConfigError::Invalid { file: file.to_string(), reason })?;
        Ok(config)
    }

    /// The defaults as a TOML document.
    pub fn defaults_toml() -> String {
        AirConfig::default().to_toml()
    }

    /// Every parameter, as a file `parse` reads back.
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("an air config serialises")
    }

    /// The first out-of-range value, named.
    pub fn validate(&self) -> Result<(), String> {
        let r = &self.rates;
        for (name, v, max) in [
            ("rates.status_hz", r.status_hz, 100.0),
            ("rates.tree_hz", r.tree_hz, 2.0),
            ("rates.learning_hz", r.learning_hz, 1000.0),
            ("rates.weights_hz", r.weights_hz, 1.0),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= max) {
                return Err(format!("{name} must be in (0, {max}], got {v}"));
            }
        }
        self.navigator.validate()?;
        self.control.validate().map_err(|e| format!("control: {e}"))?;
        let p = &self.planner;
        for (name, v) in [
            ("planner.goal_budget_ms", p.goal_budget_ms),
            ("planner.step_budget_ms", p.step_budget_ms),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} must be positive, got {v}"));
            }
        }
        if !(0.0..1.0).contains(&p.switch_improvement) {
            return Err(format!(
                "planner.switch_improvement must be in [0, 1), got {}",
                p.switch_improvement
            ));
        }
        if p.lockstep_iterations_per_state == 0 || p.lockstep_goal_iterations == 0 {
            return Err(
                "planner.lockstep_iterations_per_state and planner.lockstep_goal_iterations must be positive"
                    .into(),
            );
        }
        if p.max_nodes < 2 {
            return Err(format!("planner.max_nodes must be at least 2, got {}", p.max_nodes));
        }
        p.rrtx.validate().map_err(|e| format!("planner.rrtx: {e}"))?;
        self.mapping.validate()?;
        self.failsafe.validate()?;
        self.vehicle.validate()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn printed_defaults_parse_back() {
        let text = AirConfig::defaults_toml();
        assert_eq!(AirConfig::parse(&text, "defaults").unwrap(), AirConfig::default());
        assert!(text.contains("alpha_c"), "{text}");
    }

    #[test]
    fn unknown_key_is_named() {
        let e = AirConfig::parse("[navigator]\ntakeoff_altitude = 2.0\n", "f.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("f.toml") && e.contains("takeoff_altitude"), "{e}");
    }

    #[test]
    fn out_of_range_is_named() {
        let e = AirConfig::parse("[navigator]\ntakeoff_altitude_m = -1.0\n", "f.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("navigator.takeoff_altitude_m"), "{e}");
        let e = AirConfig::parse("[rates]\ntree_hz = 5.0\n", "f.toml").unwrap_err().to_string();
        assert!(e.contains("rates.tree_hz"), "{e}");
        let e =
            AirConfig::parse("[planner.rrtx]\ndelta = -1.0\n", "f.toml").unwrap_err().to_string();
        assert!(e.contains("planner.rrtx"), "{e}");
    }

    #[test]
    fn the_vehicle_interface_is_checked() {
        let c = AirConfig::parse(
            "[vehicle]\ninterface = \"mavlink:udpin:127.0.0.1:14540\"\n",
            "f.toml",
        )
        .unwrap();
        assert!(c.vehicle.interface.starts_with("mavlink:"));
        let e = AirConfig::parse("[vehicle]\ninterface = \"mavlink\"\n", "f.toml").unwrap_err();
        assert!(e.to_string().contains("vehicle.interface"), "{e}");
        assert!(AirConfig::defaults_toml().contains("interface = \"sim\""));
    }

    #[test]
    fn partial_files_keep_the_other_defaults() {
        let c = AirConfig::parse("[control.learning]\nalpha_c = 5.0\n", "f.toml").unwrap();
        assert_eq!(c.control.learning.alpha_c, 5.0);
        assert_eq!(c.control.learning.alpha_a, AirConfig::default().control.learning.alpha_a);
    }
}
