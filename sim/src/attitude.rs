//! The autopilot's inner loop, after PX4's multicopter attitude and rate
//! controllers: quaternion attitude error → body-rate set-point (P gain,
//! reduced-attitude priority with a yaw weight, rate limits) → rate
//! controller (PID on body rates, derivative on the measurement, clamped
//! integrator) → body torques (inertia-scaled, gyroscopic feed-forward,
//! saturated at the mixer's limits).

use nalgebra::{Quaternion, UnitQuaternion};
use rrtqx_common::geometry::Vec3;

/// Inner-loop gains. Attitude P and rate limits are PX4's defaults
/// (`MC_ROLL_P` 6.5, `MC_YAW_P` 2.8, `MC_YAW_WEIGHT` 0.4, `MC_*RATE_MAX`
/// 220/220/200 °/s); the rate gains are in angular-acceleration units
/// (rad/s² per rad/s), so they do not depend on the inertia; their I/P
/// ratios are PX4's (`MC_ROLLRATE_I/P` = 0.2/0.15, `MC_YAWRATE_I/P` =
/// 0.1/0.2) and the integrator clamp ≈ PX4's `MC_RR_INT_LIM` 0.3 of the
/// mixer's authority.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AttitudeGains {
    /// Attitude error (rad) → rate set-point (rad/s), per body axis.
    pub attitude_p: Vec3,
    /// Share of the yaw error in the attitude error, in [0, 1].
    pub yaw_weight: f64,
    /// Largest body-rate set-point (rad/s), per body axis.
    pub rate_max: Vec3,
    /// Rate error (rad/s) → angular acceleration (rad/s²).
    pub rate_p: Vec3,
    /// Integral gain (rad/s² per rad).
    pub rate_i: Vec3,
    /// Derivative gain on the measured angular acceleration (s).
    pub rate_d: Vec3,
    /// Integrator clamp (rad/s²).
    pub rate_i_max: Vec3,
}

impl Default for AttitudeGains {
    fn default() -> Self {
        let deg = std::f64::consts::PI / 180.0;
        AttitudeGains {
            attitude_p: Vec3::new(6.5, 6.5, 2.8),
            yaw_weight: 0.4,
            rate_max: Vec3::new(220.0 * deg, 220.0 * deg, 200.0 * deg),
            rate_p: Vec3::new(20.0, 20.0, 10.0),
            rate_i: Vec3::new(27.0, 27.0, 5.0),
            rate_d: Vec3::new(0.01, 0.01, 0.0),
            rate_i_max: Vec3::new(40.0, 40.0, 10.0),
        }
    }
}

/// The attitude + rate controller with its integrator state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AttitudeController {
    pub gains: AttitudeGains,
    /// Rate integrator (rad/s²).
    pub integral: Vec3,
    prev_omega: Option<Vec3>,
}

impl AttitudeController {
    pub fn new(gains: AttitudeGains) -> AttitudeController {
        AttitudeController { gains, integral: Vec3::zeros(), prev_omega: None }
    }

    /// Forget the integrator and the derivative history (landed, disarmed).
    pub fn reset(&mut self) {
        self.integral = Vec3::zeros();
        self.prev_omega = None;
    }

    /// Body-rate set-point (rad/s) that turns `q` towards `q_des`, PX4's way:
    /// the thrust axis first (reduced attitude), then the yaw scaled by the
    /// yaw weight; P gain per axis; clamped to the rate limits.
    pub fn rate_setpoint(
        &self,
        q_world_from_body: &UnitQuaternion<f64>,
        q_des_world_from_body: &UnitQuaternion<f64>,
    ) -> Vec3 {
        let g = &self.gains;
        let q = q_world_from_body;
        let qd = q_des_world_from_body;
        let e_z = q * Vec3::z();
        let e_z_d = qd * Vec3::z();
        // Shortest rotation of the current thrust axis onto the desired one.
        let qd_red = match UnitQuaternion::rotation_between(&e_z, &e_z_d) {
            Some(r) if r.angle() < std::f64::consts::PI - 1e-3 => r * q,
            _ => *qd,
        };
        let yaw_w = g.yaw_weight.clamp(0.0, 1.0);
        let mut q_mix = (qd_red.inverse() * qd).into_inner();
        if q_mix.w < 0.0 {
            q_mix = -q_mix;
        }
        let w = q_mix.w.clamp(-1.0, 1.0);
        let z = q_mix.k.clamp(-1.0, 1.0);
        let yaw_part =
            Quaternion::new((yaw_w * w.acos()).cos(), 0.0, 0.0, (yaw_w * z.asin()).sin());
        let qd_mixed = qd_red * UnitQuaternion::new_normalize(yaw_part);
        let mut qe = (q.inverse() * qd_mixed).into_inner();
        if qe.w < 0.0 {
            qe = -qe;
        }
        let eq = qe.imag() * 2.0;
        let mut p = g.attitude_p;
        if yaw_w > 1e-4 {
            p.z /= yaw_w;
        }
        let rate = eq.component_mul(&p);
        Vec3::from_fn(|i, _| rate[i].clamp(-g.rate_max[i], g.rate_max[i]))
    }

    /// Body torques (N·m) that drive `omega_body` to `rate_sp` over the next
    /// `dt_s`, clamped to `torque_max`.
    pub fn rate_control(
        &mut self,
        rate_sp: &Vec3,
        omega_body: &Vec3,
        inertia_kgm2: &Vec3,
        torque_max: &Vec3,
        dt_s: f64,
    ) -> Vec3 {
        let g = self.gains;
        let err = rate_sp - omega_body;
        let omega_dot = match self.prev_omega {
            Some(prev) if dt_s > 0.0 => (omega_body - prev) / dt_s,
            _ => Vec3::zeros(),
        };
        self.prev_omega = Some(*omega_body);
        let alpha =
            g.rate_p.component_mul(&err) + self.integral - g.rate_d.component_mul(&omega_dot);
        let gyro = omega_body.cross(&inertia_kgm2.component_mul(omega_body));
        let torque = inertia_kgm2.component_mul(&alpha) + gyro;
        let torque = Vec3::from_fn(|i, _| torque[i].clamp(-torque_max[i], torque_max[i]));
        for i in 0..3 {
            self.integral[i] = (self.integral[i] + g.rate_i[i] * err[i] * dt_s)
                .clamp(-g.rate_i_max[i], g.rate_i_max[i]);
        }
        torque
    }

    /// Both loops: torques that turn attitude `q` towards `q_des`.
    pub fn update(
        &mut self,
        q_world_from_body: &UnitQuaternion<f64>,
        omega_body: &Vec3,
        q_des_world_from_body: &UnitQuaternion<f64>,
        inertia_kgm2: &Vec3,
        torque_max: &Vec3,
        dt_s: f64,
    ) -> Vec3 {
        let rate_sp = self.rate_setpoint(q_world_from_body, q_des_world_from_body);
        self.rate_control(&rate_sp, omega_body, inertia_kgm2, torque_max, dt_s)
    }
}

/// Angle (rad) of the rotation between two attitudes.
pub fn attitude_error_angle(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    a.angle_to(b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_error_gives_zero_rate() {
        let c = AttitudeController::new(AttitudeGains::default());
        let q = UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3);
        assert!(c.rate_setpoint(&q, &q).norm() < 1e-12);
    }

    #[test]
    fn small_roll_error_gives_p_times_error_about_x() {
        let c = AttitudeController::new(AttitudeGains::default());
        let q = UnitQuaternion::identity();
        let qd = UnitQuaternion::from_euler_angles(0.1, 0.0, 0.0);
        let r = c.rate_setpoint(&q, &qd);
        // 2·sin(θ/2) ≈ θ for the quaternion error.
        assert!((r.x - 6.5 * 2.0 * (0.05f64).sin()).abs() < 1e-9, "{r}");
        assert!(r.y.abs() < 1e-12 && r.z.abs() < 1e-12);
    }

    #[test]
    fn yaw_error_is_driven_at_the_yaw_gain() {
        let c = AttitudeController::new(AttitudeGains::default());
        let q = UnitQuaternion::identity();
        let qd = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.2);
        let r = c.rate_setpoint(&q, &qd);
        // Yaw weight 0.4 and gain 2.8 / 0.4: the net small-angle gain is 2.8.
        assert!((r.z - 2.8 * 0.2).abs() < 0.01, "{r}");
    }

    #[test]
    fn rates_are_limited() {
        let c = AttitudeController::new(AttitudeGains::default());
        let q = UnitQuaternion::identity();
        let qd = UnitQuaternion::from_euler_angles(2.5, 0.0, 0.0);
        let r = c.rate_setpoint(&q, &qd);
        assert!((r.x - c.gains.rate_max.x).abs() < 1e-12, "{r}");
    }
}
