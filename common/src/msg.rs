//! The message catalogue (../shared/DESIGN.md §3).
//!
//! Every payload on the wire is `[FORMAT_VERSION, type tag, postcard…]`. The
//! type tag makes a payload sent to the wrong key a typed error instead of a
//! silently misread value. [`decode`] never panics: garbled, truncated,
//! foreign or other-version bytes and non-finite numbers all come back as a
//! [`DecodeError`] naming what is wrong.
//!
//! Frames follow the house rule: world = ENU (x east, y north, z up),
//! quaternions are `[w, x, y, z]` of `world_from_body` with body = FLU.

use crate::geometry::{Arena, Obstacle, Shape};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

/// Bumped whenever any message's encoding changes.
pub const FORMAT_VERSION: u8 = 5;

/// Why a payload did not decode.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DecodeError {
    #[error("empty payload")]
    Empty,
    #[error("format version {got}, this build speaks {expected}")]
    Version { got: u8, expected: u8 },
    #[error("payload is a {got}, expected a {expected}")]
    WrongType { got: String, expected: &'static str },
    #[error("malformed {message}: {reason}")]
    Malformed { message: &'static str, reason: String },
    #[error("{message}: {extra} trailing bytes")]
    TrailingBytes { message: &'static str, extra: usize },
    #[error("{message}.{field} is not finite")]
    NonFinite { message: &'static str, field: &'static str },
    #[error("{message}.{field}: {reason}")]
    Invalid { message: &'static str, field: &'static str, reason: String },
}

impl DecodeError {
    /// A short name of the kind of error, for counting and log-once.
    pub fn kind(&self) -> &'static str {
        match self {
            DecodeError::Empty => "empty",
            DecodeError::Version { .. } => "version",
            DecodeError::WrongType { .. } => "wrong-type",
            DecodeError::Malformed { .. } => "malformed",
            DecodeError::TrailingBytes { .. } => "trailing",
            DecodeError::NonFinite { .. } => "non-finite",
            DecodeError::Invalid { .. } => "invalid",
        }
    }

    /// The `Message.field` the error names, when it names one.
    pub fn field(&self) -> Option<(&'static str, &'static str)> {
        match self {
            DecodeError::NonFinite { message, field }
            | DecodeError::Invalid { message, field, .. } => Some((message, field)),
            _ => None,
        }
    }
}

/// A message of the catalogue: a unique tag and validation of its fields.
pub trait Message: Serialize + DeserializeOwned {
    const TAG: u8;
    const NAME: &'static str;
    /// Checks that cannot be expressed in the type (finite numbers, ranges).
    fn validate(&self) -> Result<(), DecodeError> {
        Ok(())
    }
}

/// Encode `m` with the version byte and type tag.
pub fn encode<M: Message>(m: &M) -> Vec<u8> {
    let mut out = vec![FORMAT_VERSION, M::TAG];
    // postcard only fails on a full fixed buffer or unsupported serde
    // features (none used by the catalogue); the Vec flavour grows.
    postcard::to_io(m, &mut out).expect("catalogue messages always encode");
    out
}

/// Decode and validate a payload that must be an `M`.
pub fn decode<M: Message>(bytes: &[u8]) -> Result<M, DecodeError> {
    let (&version, rest) = bytes.split_first().ok_or(DecodeError::Empty)?;
    if version != FORMAT_VERSION {
        return Err(DecodeError::Version { got: version, expected: FORMAT_VERSION });
    }
    let (&tag, body) = rest
        .split_first()
        .ok_or(DecodeError::Malformed { message: M::NAME, reason: "no type tag".into() })?;
    if tag != M::TAG {
        return Err(DecodeError::WrongType { got: tag_name(tag), expected: M::NAME });
    }
    let (m, extra) = postcard::take_from_bytes::<M>(body)
        .map_err(|e| DecodeError::Malformed { message: M::NAME, reason: e.to_string() })?;
    if !extra.is_empty() {
        return Err(DecodeError::TrailingBytes { message: M::NAME, extra: extra.len() });
    }
    m.validate()?;
    Ok(m)
}

/// The vehicle-clock stamp of any stamped catalogue message (None for one
/// without a stamp, or bytes that do not decode): what sim time a payload
/// belongs to, whatever its key, e.g. to count a flight's traffic by the
/// vehicle's clock rather than by when it arrived.
pub fn stamp_of(bytes: &[u8]) -> Option<f64> {
    match *bytes.get(1)? {
        NavStatus::TAG => decode::<NavStatus>(bytes).ok().map(|m| m.stamp_s),
        TrackedObstacles::TAG => decode::<TrackedObstacles>(bytes).ok().map(|m| m.stamp_s),
        Release::TAG => decode::<Release>(bytes).ok().map(|m| m.stamp_s),
        MapSnapshot::TAG => decode::<MapSnapshot>(bytes).ok().map(|m| m.stamp_s),
        VehicleState::TAG => decode::<VehicleState>(bytes).ok().map(|m| m.stamp_s),
        AttitudeThrust::TAG => decode::<AttitudeThrust>(bytes).ok().map(|m| m.stamp_s),
        Plan::TAG => decode::<Plan>(bytes).ok().map(|m| m.stamp_s),
        TreeUpdate::TAG => decode::<TreeUpdate>(bytes).ok().map(|m| m.stamp_s),
        LearningStatus::TAG => decode::<LearningStatus>(bytes).ok().map(|m| m.stamp_s),
        LearningWeights::TAG => decode::<LearningWeights>(bytes).ok().map(|m| m.stamp_s),
        _ => None,
    }
}

fn tag_name(tag: u8) -> String {
    let name = match tag {
        NavRequest::TAG => NavRequest::NAME,
        NavReply::TAG => NavReply::NAME,
        MapEdit::TAG => MapEdit::NAME,
        TrackedObstacles::TAG => TrackedObstacles::NAME,
        MapSnapshot::TAG => MapSnapshot::NAME,
        VehicleState::TAG => VehicleState::NAME,
        AttitudeThrust::TAG => AttitudeThrust::NAME,
        VehicleCommand::TAG => VehicleCommand::NAME,
        NavStatus::TAG => NavStatus::NAME,
        Plan::TAG => Plan::NAME,
        TreeUpdate::TAG => TreeUpdate::NAME,
        TreeQuery::TAG => TreeQuery::NAME,
        LearningStatus::TAG => LearningStatus::NAME,
        LearningWeights::TAG => LearningWeights::NAME,
        MapQuery::TAG => MapQuery::NAME,
        Release::TAG => Release::NAME,
        _ => return format!("unknown type tag {tag}"),
    };
    name.to_string()
}

// ---------------------------------------------------------------- checks

struct Check(&'static str);

impl Check {
    fn finite(&self, field: &'static str, values: &[f64]) -> Result<(), DecodeError> {
        if values.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(DecodeError::NonFinite { message: self.0, field })
        }
    }
    fn invalid(&self, field: &'static str, reason: impl Into<String>) -> DecodeError {
        DecodeError::Invalid { message: self.0, field, reason: reason.into() }
    }
    fn obstacle(&self, field: &'static str, o: &Obstacle) -> Result<(), DecodeError> {
        self.finite(field, &o.center)?;
        self.finite(field, &o.velocity)?;
        let (size, n) = match o.shape {
            Shape::Box { half_extents } => (half_extents, 3),
            Shape::Sphere { radius } => ([radius, 0.0, 0.0], 1),
            Shape::Cylinder { radius, half_height } => ([radius, half_height, 0.0], 2),
        };
        self.finite(field, &size[..n])?;
        if !o.shape.is_valid() {
            return Err(self.invalid(field, format!("obstacle '{}' has a non-positive size", o.id)));
        }
        Ok(())
    }
    fn arena(&self, field: &'static str, a: &Arena) -> Result<(), DecodeError> {
        self.finite(field, &a.min)?;
        self.finite(field, &a.max)?;
        if (0..3).any(|i| a.max[i] <= a.min[i]) {
            return Err(self.invalid(field, "max must exceed min"));
        }
        Ok(())
    }
}

// ------------------------------------------------------------ navigation

/// An operator request to the navigator (`nav` queryable).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum NavRequest {
    /// Take off to `altitude` above the start (the configured default when None).
    Takeoff {
        altitude: Option<f64>,
    },
    Goto {
        position: [f64; 3],
    },
    Loiter,
    Land,
    Cancel,
    /// Stop the motors now, wherever the vehicle is (the operator's
    /// emergency stop: it falls if airborne).
    Kill,
}

impl Message for NavRequest {
    const TAG: u8 = 1;
    const NAME: &'static str = "NavRequest";
    fn validate(&self) -> Result<(), DecodeError> {
        let c = Check(Self::NAME);
        match self {
            NavRequest::Takeoff { altitude: Some(a) } => c.finite("altitude", &[*a]),
            NavRequest::Goto { position } => c.finite("position", position),
            _ => Ok(()),
        }
    }
}

/// Why a request was refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum RejectReason {
    WrongMode,
    GoalOutsideArena,
    GoalInObstacle,
    NoPath,
    VehicleNotReady,
    Malformed,
    /// Land: no reachable point has a free column below it.
    NoLandingSpot,
    /// Takeoff: a pre-arm check failed (the detail names it).
    PreArm,
}

impl RejectReason {
    const ALL: [RejectReason; 8] = [
        RejectReason::WrongMode,
        RejectReason::GoalOutsideArena,
        RejectReason::GoalInObstacle,
        RejectReason::NoPath,
        RejectReason::VehicleNotReady,
        RejectReason::Malformed,
        RejectReason::NoLandingSpot,
        RejectReason::PreArm,
    ];

    /// The name in result files and scenarios: `wrong_mode`, `no_path`, …
    pub fn snake(&self) -> &'static str {
        match self {
            RejectReason::WrongMode => "wrong_mode",
            RejectReason::GoalOutsideArena => "goal_outside_arena",
            RejectReason::GoalInObstacle => "goal_in_obstacle",
            RejectReason::NoPath => "no_path",
            RejectReason::VehicleNotReady => "vehicle_not_ready",
            RejectReason::Malformed => "malformed",
            RejectReason::NoLandingSpot => "no_landing_spot",
            RejectReason::PreArm => "pre_arm",
        }
    }

    pub fn from_snake(name: &str) -> Option<RejectReason> {
        Self::ALL.into_iter().find(|r| r.snake() == name)
    }

    pub fn snake_names() -> Vec<&'static str> {
        Self::ALL.iter().map(|r| r.snake()).collect()
    }

    pub fn as_str(&self) -> &'static str {
        match self {
            RejectReason::WrongMode => "wrong mode",
            RejectReason::GoalOutsideArena => "goal outside the arena",
            RejectReason::GoalInObstacle => "goal inside an inflated obstacle",
            RejectReason::NoPath => "no path within the budget",
            RejectReason::VehicleNotReady => "vehicle not ready",
            RejectReason::Malformed => "malformed request",
            RejectReason::NoLandingSpot => "no landing spot",
            RejectReason::PreArm => "pre-arm check failed",
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum NavReply {
    Accepted,
    Rejected { reason: RejectReason, detail: String },
}

impl Message for NavReply {
    const TAG: u8 = 2;
    const NAME: &'static str = "NavReply";
}

/// Navigator modes (DESIGN §2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Mode {
    Idle,
    Takeoff,
    Loiter,
    NavigateToPose,
    Land,
}

impl Mode {
    pub fn as_str(&self) -> &'static str {
        match self {
            Mode::Idle => "idle",
            Mode::Takeoff => "takeoff",
            Mode::Loiter => "loiter",
            Mode::NavigateToPose => "navigate-to-pose",
            Mode::Land => "land",
        }
    }
}

/// Health flags carried in every status.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Health {
    /// Vehicle states are arriving.
    pub vehicle_link: bool,
    /// A ground station is alive (liveliness).
    pub ground_link: bool,
    /// The planner has no path to the goal: holding position.
    pub blocked: bool,
    /// The learning controller tripped to its initial law.
    pub learning_fallback: bool,
    /// No vehicle state for the failsafe timeout: not commanding.
    pub vehicle_lost: bool,
    pub armed: bool,
    /// Free text for the operator (last event).
    pub message: String,
}

/// Navigator status (`status`, 10 Hz).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NavStatus {
    pub stamp_s: f64,
    pub mode: Mode,
    pub position: [f64; 3],
    pub velocity: [f64; 3],
    pub goal: Option<[f64; 3]>,
    pub waypoint_index: u32,
    pub path_cost: Option<f64>,
    pub health: Health,
}

impl Message for NavStatus {
    const TAG: u8 = 9;
    const NAME: &'static str = "NavStatus";
    fn validate(&self) -> Result<(), DecodeError> {
        let c = Check(Self::NAME);
        c.finite("stamp_s", &[self.stamp_s])?;
        c.finite("position", &self.position)?;
        c.finite("velocity", &self.velocity)?;
        if let Some(g) = &self.goal {
            c.finite("goal", g)?;
        }
        c.finite("path_cost", self.path_cost.as_slice())
    }
}

// --------------------------------------------------------------- mapping

/// An operator edit of the obstacle map (`map/edit`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum MapEdit {
    /// Add, or replace the obstacle with the same id.
    Upsert(Obstacle),
    Remove {
        id: String,
    },
    Clear,
    /// Replace every operator obstacle with these.
    Snapshot(Vec<Obstacle>),
}

impl Message for MapEdit {
    const TAG: u8 = 3;
    const NAME: &'static str = "MapEdit";
    fn validate(&self) -> Result<(), DecodeError> {
        let c = Check(Self::NAME);
        match self {
            MapEdit::Upsert(o) => c.obstacle("obstacle", o),
            MapEdit::Snapshot(all) => all.iter().try_for_each(|o| c.obstacle("obstacles", o)),
            _ => Ok(()),
        }
    }
}

/// Obstacles seen by a tracking system (`map/tracked`, the mocap stand-in).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrackedObstacles {
    pub stamp_s: f64,
    pub obstacles: Vec<Obstacle>,
}

impl Message for TrackedObstacles {
    const TAG: u8 = 4;
    const NAME: &'static str = "TrackedObstacles";
    fn validate(&self) -> Result<(), DecodeError> {
        let c = Check(Self::NAME);
        c.finite("stamp_s", &[self.stamp_s])?;
        self.obstacles.iter().try_for_each(|o| c.obstacle("obstacles", o))
    }
}

/// Ground paces a deterministic run (`pace`): air, started with `--paced`,
/// holds its answer to the vehicle state of a status it publishes until
/// ground releases that status — so what ground does about a status lands
/// between the same two vehicle states whatever the machine's speed. A
/// release older than the held status asks air to publish it again.
///
/// Which statuses are held is the release's to say ([`Release::holds`]),
/// and air and ground both ask it, so ground acts on exactly the statuses
/// air held: the first one stamped at or after `hold_from_s`, or the first
/// whose [`PaceKey`] differs from the released one's. `None` holds every
/// status (and a paced air holds every status until its first release).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Release {
    /// The `stamp_s` of the status ground is done with.
    pub stamp_s: f64,
    /// Hold the next status stamped at or after this (vehicle clock).
    pub hold_from_s: Option<f64>,
}

/// The discrete part of a status a paced script acts on: everything it
/// reads besides the clock and the position.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PaceKey {
    pub mode: Mode,
    pub has_goal: bool,
    pub blocked: bool,
    pub vehicle_lost: bool,
    pub armed: bool,
}

impl NavStatus {
    pub fn pace_key(&self) -> PaceKey {
        PaceKey {
            mode: self.mode,
            has_goal: self.goal.is_some(),
            blocked: self.health.blocked,
            vehicle_lost: self.health.vehicle_lost,
            armed: self.health.armed,
        }
    }
}

impl Release {
    /// After this release of a status with key `released`, is `next` held?
    pub fn holds(&self, released: &PaceKey, next: &NavStatus) -> bool {
        self.hold_from_s.is_none_or(|t| next.stamp_s >= t) || next.pace_key() != *released
    }
}

impl Message for Release {
    const TAG: u8 = 16;
    const NAME: &'static str = "Release";
    fn validate(&self) -> Result<(), DecodeError> {
        let c = Check(Self::NAME);
        c.finite("stamp_s", &[self.stamp_s])?;
        c.finite("hold_from_s", self.hold_from_s.as_slice())
    }
}

/// A question for the `map/state` queryable.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MapQuery;

impl Message for MapQuery {
    const TAG: u8 = 13;
    const NAME: &'static str = "MapQuery";
}

/// The map as air holds it (`map/state`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MapSnapshot {
    pub stamp_s: f64,
    pub arena: Arena,
    pub vehicle_radius_m: f64,
    /// Radius + kinodynamic margin the planner inflates obstacles by.
    pub inflation_m: f64,
    pub obstacles: Vec<Obstacle>,
    pub tracked: Vec<Obstacle>,
}

impl Message for MapSnapshot {
    const TAG: u8 = 5;
    const NAME: &'static str = "MapSnapshot";
    fn validate(&self) -> Result<(), DecodeError> {
        let c = Check(Self::NAME);
        c.finite("stamp_s", &[self.stamp_s])?;
        c.finite("vehicle_radius_m", &[self.vehicle_radius_m])?;
        c.finite("inflation_m", &[self.inflation_m])?;
        c.arena("arena", &self.arena)?;
        self.obstacles.iter().try_for_each(|o| c.obstacle("obstacles", o))?;
        self.tracked.iter().try_for_each(|o| c.obstacle("tracked", o))
    }
}

// --------------------------------------------------------------- vehicle

/// The vehicle's state estimate (`vehicle/state`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VehicleState {
    /// Increments by one per state; set-points echo it (lockstep, latency).
    pub seq: u64,
    /// Vehicle clock (s).
    pub stamp_s: f64,
    pub p_world: [f64; 3],
    pub v_world: [f64; 3],
    /// `[w, x, y, z]` of world_from_body (ENU from FLU).
    pub q_world_from_body: [f64; 4],
    /// Body rates (rad/s, FLU).
    pub omega_body: [f64; 3],
    pub armed: bool,
    pub landed: bool,
    /// No valid set-point for the offboard timeout: failsafe descent.
    pub offboard_loss: bool,
    /// Fraction of full thrust the battery can still give, 0..1.
    pub battery: f64,
}

impl Message for VehicleState {
    const TAG: u8 = 6;
    const NAME: &'static str = "VehicleState";
    fn validate(&self) -> Result<(), DecodeError> {
        let c = Check(Self::NAME);
        c.finite("stamp_s", &[self.stamp_s])?;
        c.finite("p_world", &self.p_world)?;
        c.finite("v_world", &self.v_world)?;
        c.finite("q_world_from_body", &self.q_world_from_body)?;
        c.finite("omega_body", &self.omega_body)?;
        c.finite("battery", &[self.battery])?;
        let n = self.q_world_from_body.iter().map(|x| x * x).sum::<f64>().sqrt();
        if (n - 1.0).abs() > 1e-3 {
            return Err(c.invalid("q_world_from_body", format!("norm {n} is not 1")));
        }
        Ok(())
    }
}

/// Attitude + collective thrust set-point (`vehicle/setpoint`).
///
/// Validation here covers finiteness only: the vehicle itself must judge the
/// quaternion norm and thrust range (and count what it rejects), so those
/// checks stay with the receiver.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AttitudeThrust {
    /// Sequence number of the state this answers.
    pub seq: u64,
    pub stamp_s: f64,
    /// `[w, x, y, z]` of the desired world_from_body.
    pub q_world_from_body: [f64; 4],
    /// Normalised collective thrust, 0..1.
    pub thrust: f64,
}

impl Message for AttitudeThrust {
    const TAG: u8 = 7;
    const NAME: &'static str = "AttitudeThrust";
}

/// Arm / disarm / kill (`vehicle/command`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum VehicleCommand {
    Arm,
    Disarm,
    Kill,
}

impl Message for VehicleCommand {
    const TAG: u8 = 8;
    const NAME: &'static str = "VehicleCommand";
}

// ------------------------------------------------------------- telemetry

/// A new or repaired path (`plan`, on change).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    pub stamp_s: f64,
    pub goal: [f64; 3],
    /// Empty when there is no path.
    pub waypoints: Vec<[f64; 3]>,
    pub cost: Option<f64>,
    pub tree_nodes: u32,
    /// From the map event to this path, on the vehicle's clock (in lockstep
    /// the world waits for the planner, so a repair settled between two
    /// states takes 0 ms here).
    pub replan_ms: f64,
    /// The planner's own compute for this path, on air's wall clock.
    pub compute_us: f64,
}

impl Message for Plan {
    const TAG: u8 = 10;
    const NAME: &'static str = "Plan";
    fn validate(&self) -> Result<(), DecodeError> {
        let c = Check(Self::NAME);
        c.finite("stamp_s", &[self.stamp_s])?;
        c.finite("replan_ms", &[self.replan_ms])?;
        c.finite("compute_us", &[self.compute_us])?;
        c.finite("goal", &self.goal)?;
        c.finite("cost", self.cost.as_slice())?;
        self.waypoints.iter().try_for_each(|w| c.finite("waypoints", w))
    }
}

/// The RRTˣ tree for the viewer (`tree`, ≤ 2 Hz): a stable decimated
/// selection of its edges, keyed by child node id, as deltas since the last
/// message. `full` replaces everything before it (a new goal, or the reply
/// of the `tree` queryable). f32 keeps it small.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TreeUpdate {
    pub stamp_s: f64,
    pub nodes: u32,
    pub full: bool,
    /// Edges added or changed: (child node id, [child, parent] positions).
    pub upserts: Vec<(u32, [[f32; 3]; 2])>,
    /// Child node ids whose edge is gone.
    pub removed: Vec<u32>,
}

impl Message for TreeUpdate {
    const TAG: u8 = 11;
    const NAME: &'static str = "TreeUpdate";
    fn validate(&self) -> Result<(), DecodeError> {
        let c = Check(Self::NAME);
        c.finite("stamp_s", &[self.stamp_s])?;
        let finite =
            |(_, edge): &(u32, [[f32; 3]; 2])| edge.iter().flatten().all(|v| v.is_finite());
        if !self.upserts.iter().all(finite) {
            return Err(DecodeError::NonFinite { message: Self::NAME, field: "upserts" });
        }
        Ok(())
    }
}

/// A question for the `tree` queryable: the whole tree now.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TreeQuery;

impl Message for TreeQuery {
    const TAG: u8 = 15;
    const NAME: &'static str = "TreeQuery";
}

/// The learning controller's internals (`learning`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LearningStatus {
    pub stamp_s: f64,
    pub q_hat: f64,
    pub x_bar: [f64; 6],
    pub u: [f64; 3],
    /// The reference p_r being tracked (the current waypoint).
    pub p_ref: [f64; 3],
    /// ‖Ŵ_c‖ and ‖Ŵ_a‖ (Frobenius, every time-basis node).
    pub critic_norm: f64,
    pub actor_norm: f64,
    pub e_c1: f64,
    pub e_c2: f64,
    pub e_a: [f64; 3],
    pub fallback: bool,
    /// Realised ∫(x̄ᵀMx̄ + uᵀRu) dt since takeoff (the tracker's M, R).
    pub tracking_cost: f64,
    /// RMS of |p − p_r| since takeoff (m).
    pub tracking_rms_m: f64,
    /// Tracked time since takeoff (s).
    pub tracked_s: f64,
    /// Navigator + tracker update time over the last states (µs).
    pub update_us_p50: f64,
    pub update_us_p99: f64,
    /// Running RMS (time constant T) of e_c1 and of ‖e_a‖.
    pub e_c1_rms: f64,
    pub e_a_rms: f64,
    /// ‖K̂ − K_greedy‖ / ‖K_greedy‖ over the basis nodes: how far the actor
    /// is from the critic's policy improvement (−1 if the critic has none).
    pub actor_critic_gap: f64,
    /// Excitation (λ_min of the running regressor Gram) of the value and
    /// advantage blocks at the current basis node.
    pub excitation_value: f64,
    pub excitation_advantage: f64,
    /// ‖Ŵ_a − Ŵ_a0‖: how far the actor has learned from the initial law.
    pub actor_drift: f64,
    /// The actor–critic gap and the change of Q̂_ux over the last horizon
    /// are both small.
    pub converged: bool,
    /// Learning ran at this update (every gate open).
    pub learning_active: bool,
    /// The receding-horizon hold law flew.
    pub hold: bool,
    /// Fallback trips since air started.
    pub fallback_trips: u32,
    /// The horizontal disturbance estimate d̂ (m/s², world).
    pub disturbance: [f64; 3],
    /// The probing in u at this update (m/s², world).
    pub probe: [f64; 3],
}

impl Message for LearningStatus {
    const TAG: u8 = 12;
    const NAME: &'static str = "LearningStatus";
    fn validate(&self) -> Result<(), DecodeError> {
        let c = Check(Self::NAME);
        let scalars = [
            ("stamp_s", self.stamp_s),
            ("q_hat", self.q_hat),
            ("critic_norm", self.critic_norm),
            ("actor_norm", self.actor_norm),
            ("e_c1", self.e_c1),
            ("e_c2", self.e_c2),
            ("tracking_cost", self.tracking_cost),
            ("tracking_rms_m", self.tracking_rms_m),
            ("tracked_s", self.tracked_s),
            ("update_us_p50", self.update_us_p50),
            ("update_us_p99", self.update_us_p99),
            ("e_c1_rms", self.e_c1_rms),
            ("e_a_rms", self.e_a_rms),
            ("actor_critic_gap", self.actor_critic_gap),
            ("excitation_value", self.excitation_value),
            ("excitation_advantage", self.excitation_advantage),
            ("actor_drift", self.actor_drift),
        ];
        scalars.iter().try_for_each(|(field, v)| c.finite(field, &[*v]))?;
        c.finite("x_bar", &self.x_bar)?;
        c.finite("u", &self.u)?;
        c.finite("p_ref", &self.p_ref)?;
        c.finite("e_a", &self.e_a)?;
        c.finite("disturbance", &self.disturbance)?;
        c.finite("probe", &self.probe)
    }
}

/// Every learned weight (`learning/weights`, at most 1 Hz): the diagnostics
/// of [`LearningStatus`] are what flies at the telemetry rate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LearningWeights {
    pub stamp_s: f64,
    /// Critic weights: 45 per time-basis function, basis by basis.
    pub w_c: Vec<f64>,
    /// Actor weights: a 6×3 matrix (row-major) per time-basis function.
    pub w_a: Vec<f64>,
}

impl Message for LearningWeights {
    const TAG: u8 = 14;
    const NAME: &'static str = "LearningWeights";
    fn validate(&self) -> Result<(), DecodeError> {
        let c = Check(Self::NAME);
        c.finite("stamp_s", &[self.stamp_s])?;
        c.finite("w_c", &self.w_c)?;
        c.finite("w_a", &self.w_a)
    }
}

/// Shapes travel inside obstacles; keep the type reachable from here.
pub type ObstacleShape = Shape;

#[cfg(test)]
mod tests {
    use super::*;

    fn state() -> VehicleState {
        VehicleState {
            seq: 7,
            stamp_s: 1.5,
            p_world: [1.0, 2.0, 3.0],
            v_world: [0.1, 0.2, 0.3],
            q_world_from_body: [1.0, 0.0, 0.0, 0.0],
            omega_body: [0.0; 3],
            armed: true,
            landed: false,
            offboard_loss: false,
            battery: 1.0,
        }
    }

    #[test]
    fn round_trip() {
        let s = state();
        assert_eq!(decode::<VehicleState>(&encode(&s)).unwrap(), s);
        let r = NavRequest::Goto { position: [1.0, 2.0, 1.0] };
        assert_eq!(decode::<NavRequest>(&encode(&r)).unwrap(), r);
    }

    #[test]
    fn the_stamp_of_a_payload_is_read_by_its_type_tag() {
        assert_eq!(stamp_of(&encode(&state())), Some(1.5));
        assert_eq!(stamp_of(&encode(&Release { stamp_s: 2.25, hold_from_s: None })), Some(2.25));
        let unstamped = encode(&NavRequest::Goto { position: [1.0, 2.0, 1.0] });
        assert_eq!(stamp_of(&unstamped), None);
        let mut bytes = encode(&state());
        bytes.truncate(bytes.len() - 1);
        assert_eq!(stamp_of(&bytes), None, "a payload that does not decode has no stamp");
        assert_eq!(stamp_of(&[]), None);
    }

    fn status(stamp_s: f64, mode: Mode) -> NavStatus {
        NavStatus {
            stamp_s,
            mode,
            position: [0.0; 3],
            velocity: [0.0; 3],
            goal: None,
            waypoint_index: 0,
            path_cost: None,
            health: Health::default(),
        }
    }

    #[test]
    fn a_release_holds_the_status_at_its_time_or_at_a_change() {
        let released = status(1.0, Mode::NavigateToPose);
        let key = released.pace_key();
        let every = Release { stamp_s: 1.0, hold_from_s: None };
        assert!(every.holds(&key, &status(1.1, Mode::NavigateToPose)));
        let at_5 = Release { stamp_s: 1.0, hold_from_s: Some(5.0) };
        assert!(!at_5.holds(&key, &status(1.1, Mode::NavigateToPose)));
        assert!(!at_5.holds(&key, &status(4.9, Mode::NavigateToPose)));
        assert!(at_5.holds(&key, &status(5.0, Mode::NavigateToPose)));
        assert!(at_5.holds(&key, &status(1.1, Mode::Loiter)), "a mode change is held at once");
        let mut moved = status(1.1, Mode::NavigateToPose);
        moved.position = [3.0, 0.0, 1.0];
        moved.health.message = "replanned".into();
        assert!(!at_5.holds(&key, &moved), "position and text are not the script's to wait on");
        let mut flagged = moved.clone();
        flagged.health.blocked = true;
        assert!(at_5.holds(&key, &flagged));
        let mut disarmed = status(1.1, Mode::NavigateToPose);
        disarmed.health.armed = !released.health.armed;
        assert!(at_5.holds(&key, &disarmed));
        let mut with_goal = status(1.1, Mode::NavigateToPose);
        with_goal.goal = Some([1.0, 2.0, 3.0]);
        assert!(at_5.holds(&key, &with_goal));
    }

    #[test]
    fn rejects_other_version_and_type() {
        let mut bytes = encode(&state());
        assert!(matches!(
            decode::<AttitudeThrust>(&bytes),
            Err(DecodeError::WrongType { expected: "AttitudeThrust", .. })
        ));
        bytes[0] = FORMAT_VERSION + 1;
        assert!(matches!(decode::<VehicleState>(&bytes), Err(DecodeError::Version { .. })));
        assert_eq!(decode::<VehicleState>(&[]), Err(DecodeError::Empty));
    }

    #[test]
    fn names_the_non_finite_field() {
        let mut s = state();
        s.v_world[1] = f64::NAN;
        let e = decode::<VehicleState>(&encode(&s)).unwrap_err();
        assert_eq!(e, DecodeError::NonFinite { message: "VehicleState", field: "v_world" });
        let g = NavRequest::Goto { position: [0.0, f64::INFINITY, 0.0] };
        assert!(decode::<NavRequest>(&encode(&g)).unwrap_err().to_string().contains("position"));
    }

    #[test]
    fn rejects_trailing_bytes() {
        let mut bytes = encode(&VehicleCommand::Arm);
        bytes.push(0);
        assert!(matches!(
            decode::<VehicleCommand>(&bytes),
            Err(DecodeError::TrailingBytes { extra: 1, .. })
        ));
    }
}
