//! rrtqx-sim: the simulated quadrotor, as a pure library.
//!
//! [`Simulator`] is the whole vehicle (rigid body, PX4-like inner loop, X
//! mixer, rotors with lag, battery, wind, tracked obstacles, collision judge,
//! failsafes and the measured state); its pieces are public so tests can
//! drive them alone: [`params`], [`rigid_body`], [`attitude`], [`mixer`],
//! [`commands`], [`thrust`], [`wind`], [`obstacles`], [`judge`]. No I/O, no clocks, no
//! threads: time advances only through [`Simulator::advance`], randomness
//! only from the seed. [`px4`] makes it a PX4 autopilot at the end of a
//! MAVLink link. The `rrtqx-sim` binary wires it to Zenoh (and MAVLink).
//!
//! Conventions: world ENU (z up), body FLU (x forward, y left, z up), the
//! thrust along body +z; attitudes are `q_world_from_body`; `p_world` is the
//! body centre, and the vehicle stands on the ground with `p_world.z = 0`
//! (the scenario's start `[0, 0, 0]`); SI units throughout.

pub mod attitude;
pub mod commands;
pub mod judge;
pub mod mavlink_gate;
pub mod mixer;
pub mod obstacles;
pub mod params;
pub mod px4;
pub mod rigid_body;
pub mod simulator;
pub mod thrust;
pub mod wind;

pub use judge::{ContactEvent, ContactKind};
pub use params::SimParams;
pub use rigid_body::{BodyWrench, RigidBodyState};
pub use simulator::{
    CommandRejected, Setpoint, SetpointRejected, Simulator, StateSample, Summary, VehicleCommand,
};
