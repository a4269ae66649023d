//! ENU/FLU ↔ NED/FRD: the one conversion between rrtqx's frames and an
//! autopilot's.
//!
//! rrtqx's world is ENU (x east, y north, z up) with FLU bodies (x forward,
//! y left, z up). PX4 and ArduPilot speak a local NED frame (x north, y east,
//! z down) with FRD bodies (x forward, y right, z down). The arena need not
//! sit at the autopilot's local origin: [`ArenaInLocal`] places it with an
//! offset (in local NED) and a yaw (the arena's x axis, counter-clockwise
//! from local east, about up). Every conversion of a position, velocity,
//! attitude or body rate goes through this type, so there is exactly one
//! place where the frames meet.

use crate::geometry::Vec3;
use nalgebra::{Matrix3, Rotation3, UnitQuaternion};

/// Where the arena (rrtqx's ENU world) sits in the autopilot's local NED frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArenaInLocal {
    /// `local_enu_from_world`: the arena's yaw about up (ENU).
    enu_from_world: UnitQuaternion<f64>,
    /// The arena origin in local ENU (m).
    origin_enu: Vec3,
}

/// `ned_from_enu` (and its own inverse): (x, y, z) → (y, x, −z).
fn ned_from_enu() -> UnitQuaternion<f64> {
    let m = Matrix3::new(0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m))
}

/// `flu_from_frd` (and its own inverse): (x, y, z) → (x, −y, −z).
fn flu_from_frd() -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vec3::x_axis(), std::f64::consts::PI)
}

/// A body vector (rates, body velocity) from FRD to FLU, or back.
pub fn flu_from_frd_vec(v_frd: Vec3) -> Vec3 {
    Vec3::new(v_frd.x, -v_frd.y, -v_frd.z)
}

impl Default for ArenaInLocal {
    fn default() -> Self {
        ArenaInLocal::new(Vec3::zeros(), 0.0)
    }
}

impl ArenaInLocal {
    /// The arena origin at `origin_ned` (local NED, m), its x axis `yaw_rad`
    /// counter-clockwise from local east.
    pub fn new(origin_ned: Vec3, yaw_rad: f64) -> ArenaInLocal {
        ArenaInLocal {
            enu_from_world: UnitQuaternion::from_axis_angle(&Vec3::z_axis(), yaw_rad),
            origin_enu: ned_from_enu() * origin_ned,
        }
    }

    fn ned_from_world(&self) -> UnitQuaternion<f64> {
        ned_from_enu() * self.enu_from_world
    }

    pub fn p_ned_from_world(&self, p_world: Vec3) -> Vec3 {
        ned_from_enu() * (self.enu_from_world * p_world + self.origin_enu)
    }

    pub fn p_world_from_ned(&self, p_ned: Vec3) -> Vec3 {
        self.enu_from_world.inverse() * (ned_from_enu() * p_ned - self.origin_enu)
    }

    /// A free vector (velocity) in the world frame to local NED.
    pub fn v_ned_from_world(&self, v_world: Vec3) -> Vec3 {
        self.ned_from_world() * v_world
    }

    pub fn v_world_from_ned(&self, v_ned: Vec3) -> Vec3 {
        self.ned_from_world().inverse() * v_ned
    }

    /// `ned_from_frd` of a vehicle whose attitude is `world_from_body` (FLU).
    pub fn q_ned_from_frd(&self, q_world_from_body: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
        self.ned_from_world() * q_world_from_body * flu_from_frd()
    }

    /// `world_from_body` (FLU) of a vehicle whose attitude is `ned_from_frd`.
    pub fn q_world_from_body(&self, q_ned_from_frd: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
        self.ned_from_world().inverse() * q_ned_from_frd * flu_from_frd().inverse()
    }
}

/// `[w, x, y, z]` (MAVLink's order) of a unit quaternion.
pub fn wxyz(q: &UnitQuaternion<f64>) -> [f64; 4] {
    let q = q.quaternion();
    [q.w, q.i, q.j, q.k]
}

/// A unit quaternion from MAVLink's `[w, x, y, z]`; `None` when it is not
/// finite or too far from unit norm to be an attitude.
pub fn from_wxyz(q: [f64; 4]) -> Option<UnitQuaternion<f64>> {
    let [w, x, y, z] = q;
    let raw = nalgebra::Quaternion::new(w, x, y, z);
    let n = raw.norm();
    (q.iter().all(|c| c.is_finite()) && (n - 1.0).abs() < 1e-2)
        .then(|| UnitQuaternion::from_quaternion(raw))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    fn close(a: Vec3, b: Vec3) -> bool {
        (a - b).norm() < 1e-9
    }

    #[test]
    fn positions_and_velocities_swap_axes_and_flip_up() {
        let f = ArenaInLocal::default();
        let p = Vec3::new(1.0, 2.0, 3.0);
        assert!(close(f.p_ned_from_world(p), Vec3::new(2.0, 1.0, -3.0)));
        assert!(close(f.p_world_from_ned(Vec3::new(2.0, 1.0, -3.0)), p));
        assert!(close(f.v_ned_from_world(Vec3::new(0.5, 0.0, -1.0)), Vec3::new(0.0, 0.5, 1.0)));
    }

    #[test]
    fn yaw_90_enu_faces_north_which_is_ned_yaw_0() {
        let f = ArenaInLocal::default();
        let facing_north = UnitQuaternion::from_euler_angles(0.0, 0.0, FRAC_PI_2);
        let (roll, pitch, yaw) = f.q_ned_from_frd(&facing_north).euler_angles();
        assert!(
            roll.abs() < 1e-9 && pitch.abs() < 1e-9 && yaw.abs() < 1e-9,
            "{roll} {pitch} {yaw}"
        );
        // Facing east (ENU yaw 0) is NED yaw +90°.
        let (_, _, yaw) = f.q_ned_from_frd(&UnitQuaternion::identity()).euler_angles();
        assert!((yaw - FRAC_PI_2).abs() < 1e-9, "{yaw}");
        // The body's forward axis is the same physical direction in both.
        let fwd_world = facing_north * Vec3::x();
        let fwd_ned = f.q_ned_from_frd(&facing_north) * Vec3::x();
        assert!(close(f.v_ned_from_world(fwd_world), fwd_ned));
    }

    #[test]
    fn nose_up_is_positive_frd_pitch() {
        let f = ArenaInLocal::default();
        // FLU: a negative rotation about body y (left) lifts the nose.
        let nose_up = UnitQuaternion::from_euler_angles(0.0, -0.2, 0.0);
        assert!((nose_up * Vec3::x()).z > 0.0);
        let (roll, pitch, _) = f.q_ned_from_frd(&nose_up).euler_angles();
        assert!(roll.abs() < 1e-9 && (pitch - 0.2).abs() < 1e-9, "{roll} {pitch}");
        // Body z (FRD down) points to NED +z for a level vehicle.
        let down = f.q_ned_from_frd(&UnitQuaternion::identity()) * Vec3::z();
        assert!(close(down, Vec3::z()));
    }

    #[test]
    fn full_quaternion_round_trip_with_an_offset_and_yawed_arena() {
        let f = ArenaInLocal::new(Vec3::new(3.0, -2.0, -0.5), 0.7);
        for (r, p, y) in [(0.3, -0.2, 1.1), (-1.0, 0.5, -2.9), (0.0, 0.0, 3.1)] {
            let q = UnitQuaternion::from_euler_angles(r, p, y);
            let back = f.q_world_from_body(&f.q_ned_from_frd(&q));
            assert!(back.angle_to(&q) < 1e-9);
            // A point on the body maps the same through either route.
            let p_world = Vec3::new(0.4, -1.3, 2.0);
            let arm_body = Vec3::new(0.1, 0.2, 0.3);
            let tip_world = p_world + q * arm_body;
            let tip_ned =
                f.p_ned_from_world(p_world) + f.q_ned_from_frd(&q) * flu_from_frd_vec(arm_body);
            assert!(close(f.p_ned_from_world(tip_world), tip_ned));
            assert!(close(f.p_world_from_ned(f.p_ned_from_world(p_world)), p_world));
        }
        // The arena origin is where it was put.
        assert!(close(f.p_ned_from_world(Vec3::zeros()), Vec3::new(3.0, -2.0, -0.5)));
    }

    #[test]
    fn wxyz_checks_the_norm() {
        assert!(from_wxyz([1.0, 0.0, 0.0, 0.0]).is_some());
        assert!(from_wxyz([0.5, 0.0, 0.0, 0.0]).is_none());
        assert!(from_wxyz([f64::NAN, 0.0, 0.0, 0.0]).is_none());
        let q = UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3);
        assert!(from_wxyz(wxyz(&q)).unwrap().angle_to(&q) < 1e-12);
    }
}
