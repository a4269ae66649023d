//! What the flight stack sends the autopilot: attitude + thrust set-points
//! (validated: a non-finite or non-unit quaternion, or a thrust outside
//! [0, 1], is refused) and the arm / disarm / kill commands.

use nalgebra::{Quaternion, UnitQuaternion};
use serde::{Deserialize, Serialize};

/// Largest accepted deviation of a set-point quaternion's norm from 1.
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;

/// Commands of `vehicle/command`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum VehicleCommand {
    Arm,
    Disarm,
    Kill,
}

/// Why a set-point was refused (the previous valid one stays in force).
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum SetpointRejected {
    #[error("set-point quaternion has a non-finite component")]
    NonFiniteQuaternion,
    #[error("set-point quaternion norm {norm} is not 1 (tolerance 1e-3)")]
    NonUnitQuaternion { norm: f64 },
    #[error("set-point thrust is not finite")]
    NonFiniteThrust,
    #[error("set-point thrust {thrust} is outside [0, 1]")]
    ThrustOutOfRange { thrust: f64 },
}

/// Why a command was refused (nothing changed).
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum CommandRejected {
    #[error("disarm refused: the vehicle is airborne (use kill to stop the motors in the air)")]
    Airborne,
}

/// A valid attitude + thrust set-point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Setpoint {
    pub q_des_world_from_body: UnitQuaternion<f64>,
    /// Normalised collective thrust in [0, 1].
    pub thrust: f64,
}

impl Setpoint {
    /// Check a raw set-point.
    pub fn validate(q_des: Quaternion<f64>, thrust: f64) -> Result<Setpoint, SetpointRejected> {
        if !q_des.coords.iter().all(|c| c.is_finite()) {
            return Err(SetpointRejected::NonFiniteQuaternion);
        }
        let norm = q_des.norm();
        if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
            return Err(SetpointRejected::NonUnitQuaternion { norm });
        }
        if !thrust.is_finite() {
            return Err(SetpointRejected::NonFiniteThrust);
        }
        if !(0.0..=1.0).contains(&thrust) {
            return Err(SetpointRejected::ThrustOutOfRange { thrust });
        }
        Ok(Setpoint { q_des_world_from_body: UnitQuaternion::new_normalize(q_des), thrust })
    }
}
