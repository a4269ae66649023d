//! Mellinger conversion (seed (22)–(24)): a mass-normalised force f_des (world,
//! m/s², gravity included) and a yaw set-point → desired attitude q_des and
//! collective mass-normalised thrust c = f_desᵀ z_B with the CURRENT body z.
//!
//! Degenerate cases never produce NaN: if ‖f_des‖ → 0 (or it is not finite)
//! z_B,des is the current body z axis (e_z if that is not finite either); if
//! z_B,des ∥ x_C the construction switches to y_C = [−sin ψ, cos ψ, 0]
//! (x_B,des = y_C × z_B,des normalised, y_B,des = z_B,des × x_B,des).

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

const EPS: f64 = 1e-6;

/// Output of [`mellinger`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MellingerOutput {
    pub q_des_world_from_body: UnitQuaternion<f64>,
    /// Collective mass-normalised thrust c = f_desᵀ z_B (m/s², may be ≤ 0).
    pub c: f64,
    pub z_b_des_world: Vector3<f64>,
}

/// (22)–(24).
pub fn mellinger(
    f_des_world: &Vector3<f64>,
    yaw_rad: f64,
    q_world_from_body: &UnitQuaternion<f64>,
) -> MellingerOutput {
    let z_b_world = {
        let z = q_world_from_body * Vector3::z();
        if z.iter().all(|v| v.is_finite()) && z.norm() > 0.5 {
            z.normalize()
        } else {
            Vector3::z()
        }
    };
    let f_ok = f_des_world.iter().all(|v| v.is_finite());
    let f = if f_ok { *f_des_world } else { Vector3::zeros() };
    let norm = f.norm();
    let z_des = if norm > EPS { f / norm } else { z_b_world };
    let yaw = if yaw_rad.is_finite() { yaw_rad } else { 0.0 };
    let (s, c) = yaw.sin_cos();
    let x_c = Vector3::new(c, s, 0.0);
    let cross = z_des.cross(&x_c);
    let (x_des, y_des) = if cross.norm() > EPS {
        let y = cross.normalize();
        (y.cross(&z_des), y)
    } else {
        let y_c = Vector3::new(-s, c, 0.0);
        let x = y_c.cross(&z_des).normalize();
        (x, z_des.cross(&x))
    };
    let r = Matrix3::from_columns(&[x_des, y_des, z_des]);
    let q_des = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let c_thrust = f.dot(&z_b_world);
    MellingerOutput { q_des_world_from_body: q_des, c: c_thrust, z_b_des_world: z_des }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hover_is_level_with_yaw() {
        let q = UnitQuaternion::identity();
        let out = mellinger(&Vector3::new(0.0, 0.0, 9.81), 0.3, &q);
        assert!((out.c - 9.81).abs() < 1e-12);
        let (r, p, y) = out.q_des_world_from_body.euler_angles();
        assert!(r.abs() < 1e-12 && p.abs() < 1e-12 && (y - 0.3).abs() < 1e-12);
    }

    #[test]
    fn z_axis_follows_force_and_thrust_uses_current_axis() {
        let f = Vector3::new(1.0, -2.0, 9.0);
        let tilted = UnitQuaternion::from_euler_angles(0.2, 0.0, 0.0);
        let out = mellinger(&f, 0.0, &tilted);
        let z = out.q_des_world_from_body * Vector3::z();
        assert!((z - f.normalize()).norm() < 1e-12);
        assert!((out.c - f.dot(&(tilted * Vector3::z()))).abs() < 1e-12);
        // x_B,des lies in the plane of x_C and z_B,des
        let x = out.q_des_world_from_body * Vector3::x();
        assert!(x.dot(&z.cross(&Vector3::x())).abs() < 1e-9);
    }

    #[test]
    fn degenerate_cases_are_finite() {
        let q = UnitQuaternion::identity();
        for f in [
            Vector3::zeros(),
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(-3.0, 0.0, 0.0),
            Vector3::new(f64::NAN, 0.0, 1.0),
            Vector3::new(f64::INFINITY, 0.0, 1.0),
        ] {
            let out = mellinger(&f, 0.0, &q);
            assert!(out.q_des_world_from_body.coords.iter().all(|v| v.is_finite()));
            assert!(out.c.is_finite());
        }
        let out = mellinger(&Vector3::new(1.0, 0.0, 0.0), 0.0, &q);
        assert!((out.q_des_world_from_body * Vector3::z() - Vector3::x()).norm() < 1e-12);
    }
}
