//! rrtqx-common: what every rrtqx process shares.
//!
//! - [`geometry`]: the arena and obstacle shapes in the ENU world frame, with
//!   exact clearance queries (parry3d-f64).
//! - [`clearance`]: the fast "does this segment pass within r of the
//!   shape?" test that collision checking uses, exact, with parry's GJK
//!   only where the closed-form bounds cannot decide.
//! - [`scenario`]: the scenario file contract (`scenarios/*.toml`) and its
//!   validation.
//! - [`msg`]: the message catalogue, postcard behind a format-version byte.
//! - [`keys`]: the key-expression catalogue, parameterised by vehicle id.
//! - [`access`]: the secure profile's access-control list (who may publish,
//!   ask and declare what), as Zenoh's own configuration.
//! - [`link`]: opening a Zenoh session from flags, and typed publishers and
//!   subscribers that encode and decode through [`msg`].
//! - [`map_edit`]: whether an operator's map edit may be applied, the one
//!   rule of air's map, the simulated world and the operator's CLI.
//! - [`link_faults`]: a lossy link for tests (drop, duplicate, delay,
//!   reorder what a session receives).
//! - [`mavlink_link`]: a MAVLink 2 endpoint (dialect `common`) from a mavlink
//!   crate address, with counted garbage and a caller-chosen UDP peer.
//! - [`ned`]: the one ENU/FLU ↔ NED/FRD conversion, with the arena placed in
//!   an autopilot's local frame.
//! - [`px4`]: PX4's flight modes in `HEARTBEAT.custom_mode`.

pub mod access;
pub mod clearance;
pub mod geometry;
pub mod keys;
pub mod link;
pub mod link_faults;
pub mod map_edit;
pub mod mavlink_link;
pub mod msg;
pub mod ned;
pub mod px4;
pub mod scenario;
