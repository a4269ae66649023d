//! Rigid-body dynamics of the quadrotor: state, derivative, RK4 step and the
//! ground contact.
//!
//! Frames: world ENU (z up), body FLU (x forward, y left, z up); the thrust
//! acts along body +z. `p_world` is the body centre; the vehicle stands on
//! the ground with `p_world.z = ground_z` (the scenario's start `[0, 0, 0]`
//! is a vehicle on the floor), i.e. the body is vertically flat.
//!
//! Forces: gravity, thrust `T·z_B`, rotor drag `−c_r·√(T/mg)·R·diag(1,1,0)·Rᵀ·v_air`
//! (linear in the air-relative velocity in the rotor plane, growing with rotor
//! speed), isotropic linear drag `−c_l·v_air`; `v_air = v − wind`. Moments:
//! the motor torques, the thrust's moment about an offset centre of gravity
//! (zero by default) and the gyroscopic term `−ω × Jω`.

use crate::params::VehicleParams;
use nalgebra::{Quaternion, UnitQuaternion};
use rrtqx_common::geometry::Vec3;
use serde::Serialize;

/// Kinematic state of the body.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct RigidBodyState {
    pub p_world: Vec3,
    pub v_world: Vec3,
    pub q_world_from_body: UnitQuaternion<f64>,
    /// Body angular rate (rad/s), body frame.
    pub omega_body: Vec3,
}

impl RigidBodyState {
    /// At rest, level, heading east, at `p_world`.
    pub fn at_rest(p_world: Vec3) -> RigidBodyState {
        RigidBodyState {
            p_world,
            v_world: Vec3::zeros(),
            q_world_from_body: UnitQuaternion::identity(),
            omega_body: Vec3::zeros(),
        }
    }

    /// Heading (rad, from east towards north).
    pub fn yaw(&self) -> f64 {
        yaw_of(&self.q_world_from_body)
    }

    /// Body z axis in the world frame.
    pub fn body_z_world(&self) -> Vec3 {
        self.q_world_from_body * Vec3::z()
    }

    /// Stand on the ground at height `ground_z`: velocity and rates zeroed,
    /// roll and pitch levelled, heading kept (no bouncing, no tipping).
    pub fn rest_on_ground(&mut self, ground_z: f64) {
        self.p_world.z = ground_z;
        self.v_world = Vec3::zeros();
        self.omega_body = Vec3::zeros();
        self.q_world_from_body = level_with_yaw(self.yaw());
    }
}

/// Heading of an attitude (rad): the direction of the body x axis projected
/// onto the horizontal plane.
pub fn yaw_of(q_world_from_body: &UnitQuaternion<f64>) -> f64 {
    let x = q_world_from_body * Vec3::x();
    x.y.atan2(x.x)
}

/// A level attitude with heading `yaw`.
pub fn level_with_yaw(yaw: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vec3::z_axis(), yaw)
}

/// What the motors produce: collective thrust along body z and body torques.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyWrench {
    pub thrust_n: f64,
    pub torque_body: Vec3,
}

impl BodyWrench {
    pub fn zero() -> BodyWrench {
        BodyWrench { thrust_n: 0.0, torque_body: Vec3::zeros() }
    }
}

/// Time derivative of [`RigidBodyState`] (the quaternion's as a raw 4-vector).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StateDerivative {
    pub p_dot: Vec3,
    pub v_dot: Vec3,
    pub q_dot: Quaternion<f64>,
    pub omega_dot: Vec3,
}

/// Mass properties and drag of the body.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigidBodyModel {
    pub mass_kg: f64,
    pub gravity_mps2: f64,
    pub inertia_kgm2: Vec3,
    pub rotor_drag_nspm: f64,
    pub linear_drag_nspm: f64,
    /// Centre-of-gravity offset from the thrust centre (body frame, m).
    pub cog_offset_body_m: Vec3,
}

/// The state with a raw (not yet normalised) quaternion, for RK4 stages.
#[derive(Clone, Copy)]
struct Raw {
    p: Vec3,
    v: Vec3,
    q: Quaternion<f64>,
    w: Vec3,
}

impl Raw {
    fn add(&self, d: &StateDerivative, h: f64) -> Raw {
        Raw {
            p: self.p + d.p_dot * h,
            v: self.v + d.v_dot * h,
            q: self.q + d.q_dot * h,
            w: self.w + d.omega_dot * h,
        }
    }
}

impl RigidBodyModel {
    pub fn from_params(p: &VehicleParams) -> RigidBodyModel {
        RigidBodyModel {
            mass_kg: p.mass_kg,
            gravity_mps2: p.gravity_mps2,
            inertia_kgm2: p.inertia_kgm2,
            rotor_drag_nspm: p.rotor_drag_nspm,
            linear_drag_nspm: p.linear_drag_nspm,
            cog_offset_body_m: p.cog_offset_body_m,
        }
    }

    /// Total force on the body (N, world frame).
    pub fn force_world(
        &self,
        q_world_from_body: &UnitQuaternion<f64>,
        v_world: &Vec3,
        wrench: &BodyWrench,
        wind_world: &Vec3,
    ) -> Vec3 {
        self.force_raw(q_world_from_body, v_world, wrench, wind_world)
    }

    fn force_raw(
        &self,
        q: &UnitQuaternion<f64>,
        v_world: &Vec3,
        wrench: &BodyWrench,
        wind_world: &Vec3,
    ) -> Vec3 {
        let thrust = wrench.thrust_n.max(0.0);
        let z_b = q * Vec3::z();
        let v_air = v_world - wind_world;
        let mut f = z_b * thrust - Vec3::z() * (self.mass_kg * self.gravity_mps2);
        if self.linear_drag_nspm != 0.0 {
            f -= v_air * self.linear_drag_nspm;
        }
        if self.rotor_drag_nspm != 0.0 && thrust > 0.0 {
            let speed = (thrust / (self.mass_kg * self.gravity_mps2)).sqrt();
            // In-plane part of the air-relative velocity (body x–y).
            let v_plane = v_air - z_b * z_b.dot(&v_air);
            f -= v_plane * (self.rotor_drag_nspm * speed);
        }
        f
    }

    fn derivative_raw(&self, s: &Raw, wrench: &BodyWrench, wind_world: &Vec3) -> StateDerivative {
        let q = UnitQuaternion::new_normalize(s.q);
        let f = self.force_raw(&q, &s.v, wrench, wind_world);
        let j = &self.inertia_kgm2;
        let jw = j.component_mul(&s.w);
        let cog = &self.cog_offset_body_m;
        // r × (0, 0, T): the thrust's moment about an offset centre of gravity.
        let cog_torque = Vec3::new(cog.y, -cog.x, 0.0) * wrench.thrust_n.max(0.0);
        let omega_dot = (wrench.torque_body + cog_torque - s.w.cross(&jw)).component_div(j);
        let q_dot = s.q * Quaternion::new(0.0, s.w.x, s.w.y, s.w.z) * 0.5;
        StateDerivative { p_dot: s.v, v_dot: f / self.mass_kg, q_dot, omega_dot }
    }

    /// The state's time derivative under `wrench` and `wind_world`.
    pub fn derivative(
        &self,
        s: &RigidBodyState,
        wrench: &BodyWrench,
        wind_world: &Vec3,
    ) -> StateDerivative {
        let raw = Raw {
            p: s.p_world,
            v: s.v_world,
            q: *s.q_world_from_body.quaternion(),
            w: s.omega_body,
        };
        self.derivative_raw(&raw, wrench, wind_world)
    }

    /// One classical RK4 step of `h` seconds with the wrench and wind held
    /// over the step; the quaternion is renormalised at the end. Ground
    /// contact is the caller's (see [`RigidBodyState::rest_on_ground`]).
    pub fn rk4_step(
        &self,
        s: &RigidBodyState,
        wrench: &BodyWrench,
        wind_world: &Vec3,
        h: f64,
    ) -> RigidBodyState {
        let x = Raw {
            p: s.p_world,
            v: s.v_world,
            q: *s.q_world_from_body.quaternion(),
            w: s.omega_body,
        };
        let k1 = self.derivative_raw(&x, wrench, wind_world);
        let k2 = self.derivative_raw(&x.add(&k1, 0.5 * h), wrench, wind_world);
        let k3 = self.derivative_raw(&x.add(&k2, 0.5 * h), wrench, wind_world);
        let k4 = self.derivative_raw(&x.add(&k3, h), wrench, wind_world);
        let w = h / 6.0;
        let comb = |a: Vec3, b: Vec3, c: Vec3, d: Vec3| (a + (b + c) * 2.0 + d) * w;
        let q = x.q + (k1.q_dot + (k2.q_dot + k3.q_dot) * 2.0 + k4.q_dot) * w;
        RigidBodyState {
            p_world: x.p + comb(k1.p_dot, k2.p_dot, k3.p_dot, k4.p_dot),
            v_world: x.v + comb(k1.v_dot, k2.v_dot, k3.v_dot, k4.v_dot),
            q_world_from_body: UnitQuaternion::new_normalize(q),
            omega_body: x.w + comb(k1.omega_dot, k2.omega_dot, k3.omega_dot, k4.omega_dot),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> RigidBodyModel {
        RigidBodyModel::from_params(&VehicleParams::for_mass(0.73, 0.2))
    }

    #[test]
    fn torque_free_spin_keeps_the_quaternion_unit_and_rate_constant() {
        let m = model();
        let mut s = RigidBodyState::at_rest(Vec3::new(0.0, 0.0, 5.0));
        s.omega_body = Vec3::new(0.0, 0.0, 3.0);
        let wrench = BodyWrench { thrust_n: m.mass_kg * m.gravity_mps2, ..BodyWrench::zero() };
        for _ in 0..10_000 {
            s = m.rk4_step(&s, &wrench, &Vec3::zeros(), 0.001);
        }
        assert!((s.q_world_from_body.quaternion().norm() - 1.0).abs() < 1e-12);
        assert!((s.omega_body.z - 3.0).abs() < 1e-12);
        // 30 rad of yaw.
        let expect = 30.0f64.rem_euclid(std::f64::consts::TAU);
        let got = s.yaw().rem_euclid(std::f64::consts::TAU);
        assert!((got - expect).abs() < 1e-6, "{got} vs {expect}");
    }

    #[test]
    fn drag_opposes_air_relative_velocity() {
        let m = model();
        let q = UnitQuaternion::identity();
        let wrench = BodyWrench { thrust_n: m.mass_kg * m.gravity_mps2, ..BodyWrench::zero() };
        let f = m.force_world(&q, &Vec3::zeros(), &wrench, &Vec3::new(1.0, 0.0, 0.0));
        assert!(f.x > 0.0, "wind pushes downwind: {f}");
        let expect = m.rotor_drag_nspm + m.linear_drag_nspm;
        assert!((f.x - expect).abs() < 1e-12);
        assert!(f.z.abs() < 1e-12);
    }

    #[test]
    fn rest_on_ground_levels_and_keeps_heading() {
        let mut s = RigidBodyState::at_rest(Vec3::new(1.0, 2.0, -0.01));
        s.q_world_from_body = UnitQuaternion::from_euler_angles(0.2, -0.1, 1.0);
        s.v_world = Vec3::new(1.0, 1.0, -2.0);
        let yaw = s.yaw();
        s.rest_on_ground(0.0);
        assert_eq!(s.p_world.z, 0.0);
        assert_eq!(s.v_world, Vec3::zeros());
        assert!((s.yaw() - yaw).abs() < 1e-12);
        assert!((s.body_z_world() - Vec3::z()).norm() < 1e-12);
    }
}
