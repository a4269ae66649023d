//! The navigator: the mode state machine of the seed's flight stack
//! (`Idle → Takeoff → Loiter ⇄ NavigateToPose → Loiter`, `Land` from any
//! airborne mode, `Idle` after touchdown) and Algorithm 1's waypoint
//! sequencing.
//!
//! Pure: every call takes the vehicle's view and the time; the navigator
//! answers with the reference the controller must track and the vehicle
//! commands to send. Planning is not done here: a goto is checked
//! ([`Navigator::check_goto`]), the caller plans, then hands the path over
//! ([`Navigator::begin_navigation`]); repaired paths arrive through
//! [`Navigator::on_path`].

mod geofence;
mod params;

pub use geofence::Geofence;
pub use params::NavParams;

use rrtqx_common::geometry::Vec3;
use rrtqx_common::msg::{Mode, RejectReason};

/// What the navigator needs to know of the vehicle at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VehicleView {
    pub t: f64,
    pub p_world: Vec3,
    pub v_world: Vec3,
    pub armed: bool,
    pub landed: bool,
}

/// A refused request: why, and a sentence for the operator.
#[derive(Clone, Debug, PartialEq)]
pub struct Rejection {
    pub reason: RejectReason,
    pub detail: String,
}

impl Rejection {
    pub fn new(reason: RejectReason, detail: impl Into<String>) -> Self {
        Rejection { reason, detail: detail.into() }
    }
}

/// A vehicle command the navigator wants sent.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NavCommand {
    Arm,
    Disarm,
}

/// The navigator's answer to a new vehicle state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NavOutput {
    /// The position to track; `None` in Idle (send nothing).
    pub reference: Option<Vec3>,
    /// The reference changed at this update (new waypoint: reset learning).
    pub reference_changed: bool,
    pub command: Option<NavCommand>,
    /// The vehicle settled at a waypoint but off the next edge's line for
    /// `waypoint_settle_s`, here: the flight core flies straight on to the
    /// next waypoint ([`Navigator::skip_waypoint`]) when that leg is free,
    /// or has the planner plan on from here.
    pub settled_off_line: Option<Vec3>,
}

#[derive(Clone, Debug, PartialEq)]
enum State {
    Idle,
    Takeoff { target: Vec3 },
    Loiter { hold: Vec3 },
    Navigate { goal: Vec3, path: Vec<Vec3>, index: usize, blocked_at: Option<Vec3> },
    Land { target: Vec3, touchdown_since: Option<f64> },
}

/// The mode state machine.
#[derive(Clone, Debug)]
pub struct Navigator {
    params: NavParams,
    state: State,
    /// Where the vehicle last took off from (takeoff altitude is above it).
    start: Option<Vec3>,
    reference: Option<Vec3>,
    reference_dirty: bool,
    last_arm_request: Option<f64>,
    /// When touchdown sent the disarm: a vehicle still armed `arm_retry_s`
    /// later refused it (touchdown judged a few cm up): in the air it is
    /// landed again, on the ground the disarm is sent again.
    disarmed_at: Option<f64>,
    pending_command: Option<NavCommand>,
    /// Since when (vehicle clock) the vehicle has been at the waypoint of
    /// this index but for the lateral tolerance, on the current path.
    off_line_since: Option<(usize, f64)>,
    event: String,
}

impl Navigator {
    pub fn new(params: NavParams) -> Navigator {
        Navigator {
            params,
            state: State::Idle,
            start: None,
            reference: None,
            reference_dirty: false,
            last_arm_request: None,
            disarmed_at: None,
            pending_command: None,
            off_line_since: None,
            event: String::new(),
        }
    }

    pub fn params(&self) -> &NavParams {
        &self.params
    }

    pub fn mode(&self) -> Mode {
        match self.state {
            State::Idle => Mode::Idle,
            State::Takeoff { .. } => Mode::Takeoff,
            State::Loiter { .. } => Mode::Loiter,
            State::Navigate { .. } => Mode::NavigateToPose,
            State::Land { .. } => Mode::Land,
        }
    }

    /// The goal being navigated to.
    pub fn goal(&self) -> Option<Vec3> {
        match &self.state {
            State::Navigate { goal, .. } => Some(*goal),
            _ => None,
        }
    }

    /// The waypoints being flown and the index of the current one.
    pub fn path(&self) -> Option<(&[Vec3], usize)> {
        match &self.state {
            State::Navigate { path, index, .. } => Some((path, *index)),
            _ => None,
        }
    }

    /// The planned edge being flown: previous waypoint (or the vehicle's
    /// position when the path was taken) to the current one.
    pub fn current_edge(&self) -> Option<(Vec3, Vec3)> {
        match &self.state {
            State::Navigate { path, index, blocked_at: None, .. } if *index > 0 => {
                Some((path[index - 1], path[*index]))
            }
            _ => None,
        }
    }

    /// Holding position because the planner has no path.
    pub fn is_blocked(&self) -> bool {
        matches!(self.state, State::Navigate { blocked_at: Some(_), .. })
    }

    pub fn is_airborne_mode(&self) -> bool {
        !matches!(self.state, State::Idle)
    }

    /// The ground's height: where the vehicle took off from (0 before).
    pub fn ground_z(&self) -> f64 {
        self.start.map_or(0.0, |s| s.z)
    }

    /// The last thing that happened, for the operator.
    pub fn last_event(&self) -> &str {
        &self.event
    }

    fn set_reference(&mut self, r: Vec3) {
        if self.reference != Some(r) {
            self.reference = Some(r);
            self.reference_dirty = true;
        }
    }

    fn enter_loiter(&mut self, hold: Vec3, why: &str) {
        self.state = State::Loiter { hold };
        self.set_reference(hold);
        self.event = why.to_string();
    }

    /// Take off to `altitude` (the configured one when `None`) above the
    /// vehicle's position.
    pub fn request_takeoff(
        &mut self,
        altitude: Option<f64>,
        vehicle: Option<&VehicleView>,
        ceiling_z: f64,
    ) -> Result<(), Rejection> {
        if !matches!(self.state, State::Idle) {
            return Err(Rejection::new(
                RejectReason::WrongMode,
                format!("takeoff needs idle, the navigator is in {}", self.mode().as_str()),
            ));
        }
        let v = vehicle.ok_or_else(|| {
            Rejection::new(RejectReason::VehicleNotReady, "no vehicle state received")
        })?;
        if !v.landed {
            return Err(Rejection::new(
                RejectReason::VehicleNotReady,
                "the vehicle is not on the ground",
            ));
        }
        let alt = altitude.unwrap_or(self.params.takeoff_altitude_m);
        if !(alt.is_finite() && alt > 0.0) {
            return Err(Rejection::new(
                RejectReason::Malformed,
                format!("takeoff altitude {alt} m"),
            ));
        }
        let target = v.p_world + Vec3::new(0.0, 0.0, alt);
        // A takeoff to exactly the ceiling is allowed (rounding aside).
        if target.z > ceiling_z + 1e-9 {
            return Err(Rejection::new(
                RejectReason::GoalOutsideArena,
                format!(
                    "takeoff to z = {:.2} m is above the arena ceiling {ceiling_z:.2} m",
                    target.z
                ),
            ));
        }
        self.start = Some(v.p_world);
        self.disarmed_at = None;
        self.state = State::Takeoff { target };
        self.set_reference(target);
        self.last_arm_request = None;
        self.event = format!("takeoff to {alt:.2} m");
        Ok(())
    }

    /// Can a goto be accepted in this mode? (Arena and obstacle checks are
    /// the map's; the path is the planner's.)
    pub fn check_goto_mode(&self) -> Result<(), Rejection> {
        match self.state {
            State::Loiter { .. } | State::Navigate { .. } => Ok(()),
            _ => Err(Rejection::new(
                RejectReason::WrongMode,
                format!(
                    "goto needs loiter or navigate-to-pose, the navigator is in {}",
                    self.mode().as_str()
                ),
            )),
        }
    }

    /// Start Algorithm 1 on `path` (robot → goal waypoints).
    pub fn begin_navigation(&mut self, goal: Vec3, path: Vec<Vec3>) {
        self.event = format!("navigating to ({:.2}, {:.2}, {:.2})", goal.x, goal.y, goal.z);
        self.state = State::Navigate { goal, path, index: 0, blocked_at: None };
        self.off_line_since = None;
        self.advance_to_current_waypoint();
    }

    /// A new or repaired path (`None`: the planner has no path).
    pub fn on_path(&mut self, path: Option<Vec<Vec3>>, p_world: Vec3) {
        let State::Navigate { goal, .. } = self.state else { return };
        match path {
            Some(path) if !path.is_empty() => {
                let was_blocked = self.is_blocked();
                // path[0] is where the vehicle was when the planner repaired:
                // it is reached (0.1 m, 0.3 m/s across the new route's first
                // edge, `NavParams::reach_speed_mps`) before the new route is
                // flown, so a repair arriving at speed never makes the
                // vehicle cut from its old heading across a corner.
                self.state = State::Navigate { goal, path, index: 0, blocked_at: None };
                self.off_line_since = None;
                self.advance_to_current_waypoint();
                if was_blocked {
                    self.event = "path found again: resuming".into();
                }
            }
            _ => {
                if !self.is_blocked() {
                    self.event = "blocked: no path to the goal, holding position".into();
                    self.state = State::Navigate {
                        goal,
                        path: Vec::new(),
                        index: 0,
                        blocked_at: Some(p_world),
                    };
                    self.set_reference(p_world);
                }
            }
        }
    }

    /// Count the current waypoint as reached and fly to the next one (the
    /// vehicle settled there, off the next edge's line; the flight core
    /// checked the leg from where it is).
    pub fn skip_waypoint(&mut self) {
        if let State::Navigate { path, index, blocked_at: None, .. } = &mut self.state {
            if *index + 1 < path.len() {
                *index += 1;
                self.off_line_since = None;
                self.advance_to_current_waypoint();
            }
        }
    }

    fn advance_to_current_waypoint(&mut self) {
        if let State::Navigate { path, index, blocked_at: None, .. } = &self.state {
            if let Some(w) = path.get(*index).copied() {
                self.set_reference(w);
            }
        }
    }

    /// Hold where the vehicle is (from takeoff or navigate-to-pose).
    pub fn request_loiter(
        &mut self,
        vehicle: Option<&VehicleView>,
        why: &str,
    ) -> Result<(), Rejection> {
        match self.state {
            State::Takeoff { .. } | State::Loiter { .. } | State::Navigate { .. } => {
                let p = vehicle.map(|v| v.p_world).or(self.reference).ok_or_else(|| {
                    Rejection::new(RejectReason::VehicleNotReady, "no vehicle state received")
                })?;
                self.enter_loiter(p, why);
                Ok(())
            }
            _ => Err(Rejection::new(
                RejectReason::WrongMode,
                format!(
                    "{why} needs an airborne mode, the navigator is in {}",
                    self.mode().as_str()
                ),
            )),
        }
    }

    /// Descend where the vehicle is, touch down, disarm, go idle.
    pub fn request_land(&mut self, vehicle: Option<&VehicleView>) -> Result<(), Rejection> {
        if matches!(self.state, State::Idle | State::Land { .. }) {
            return Err(Rejection::new(
                RejectReason::WrongMode,
                format!(
                    "land needs an airborne mode, the navigator is in {}",
                    self.mode().as_str()
                ),
            ));
        }
        let p = vehicle.map(|v| v.p_world).or(self.reference).ok_or_else(|| {
            Rejection::new(RejectReason::VehicleNotReady, "no vehicle state received")
        })?;
        self.descend_at(p);
        self.event = "landing".into();
        Ok(())
    }

    /// Land mode: down to below the ground under `p`.
    fn descend_at(&mut self, p: Vec3) {
        let ground = self.start.map_or(0.0, |s| s.z);
        let target = Vec3::new(p.x, p.y, ground - self.params.land_push_m);
        self.state = State::Land { target, touchdown_since: None };
        self.set_reference(target);
    }

    /// The first state shows the vehicle armed in the air (this process
    /// restarted mid-flight): hold where it is, as if it had taken off from
    /// the ground below (`ground_z`), rather than waiting in idle for a
    /// takeoff it cannot do. Only from idle with no flight of our own.
    pub fn adopt_airborne(&mut self, v: &VehicleView, ground_z: f64) -> bool {
        if !matches!(self.state, State::Idle) || self.start.is_some() || !v.armed || v.landed {
            return false;
        }
        self.start = Some(Vec3::new(v.p_world.x, v.p_world.y, ground_z));
        self.enter_loiter(v.p_world, "found the vehicle armed in the air: holding");
        true
    }

    /// The vehicle was lost: forget the mission (the controller stops).
    pub fn vehicle_lost(&mut self) {
        if self.is_airborne_mode() {
            self.event = "vehicle lost: stopped commanding".into();
        }
        self.disarmed_at = None;
        self.state = State::Idle;
        self.reference = None;
    }

    /// Record something the operator should see, changing nothing else.
    pub fn note(&mut self, what: impl Into<String>) {
        self.event = what.into();
    }

    /// The autopilot refused a command or took control back: forget the
    /// mission, stop commanding, and say why.
    pub fn stand_down(&mut self, why: impl Into<String>) {
        self.event = why.into();
        self.disarmed_at = None;
        self.state = State::Idle;
        self.reference = None;
    }

    /// Step the mode machine on a new vehicle state.
    pub fn on_state(&mut self, v: &VehicleView) -> NavOutput {
        let p = &self.params;
        let speed = v.v_world.norm();
        let mut settled_off_line = None;
        match &mut self.state {
            State::Idle => match self.disarmed_at {
                Some(_) if !v.armed => self.disarmed_at = None,
                // On the ground now (it settled after the refusal): again.
                Some(at) if v.landed && v.t - at >= p.arm_retry_s => {
                    self.disarmed_at = Some(v.t);
                    self.pending_command = Some(NavCommand::Disarm);
                }
                Some(at) if v.t - at >= p.arm_retry_s => {
                    self.disarmed_at = None;
                    self.descend_at(v.p_world);
                    self.event =
                        "the disarm was refused, the vehicle is still in the air: landing again"
                            .into();
                }
                _ => {}
            },
            State::Takeoff { target } => {
                let target = *target;
                if !v.armed {
                    let due = self.last_arm_request.is_none_or(|t| v.t - t >= p.arm_retry_s);
                    if due {
                        self.last_arm_request = Some(v.t);
                        self.pending_command = Some(NavCommand::Arm);
                    }
                } else if (v.p_world - target).norm() < p.takeoff_tolerance_m
                    && speed < p.takeoff_speed_tolerance_mps
                {
                    self.enter_loiter(target, "takeoff complete: loiter");
                }
            }
            State::Loiter { .. } => {}
            State::Navigate { goal, path, index, blocked_at } => {
                if blocked_at.is_none() && !path.is_empty() {
                    let goal = *goal;
                    let last = path.len() - 1;
                    // Skip every waypoint already reached (Algorithm 1, l. 18-20).
                    let at_waypoint = |i: usize| {
                        (v.p_world - path[i]).norm() < p.reach_tolerance_m(path, i)
                            && p.reach_speed_mps(path, i, &v.v_world)
                                < p.waypoint_speed_tolerance_mps
                    };
                    while *index < last
                        && at_waypoint(*index)
                        && p.lateral_offset_m(path, *index, &v.p_world)
                            <= p.waypoint_lateral_tolerance_m
                    {
                        *index += 1;
                    }
                    // There but off the next edge's line: for long, said in
                    // `settled_off_line` (once per period) for the flight
                    // core to resolve.
                    self.off_line_since = match self.off_line_since {
                        _ if *index == last || !at_waypoint(*index) => None,
                        Some((i, since)) if i == *index => {
                            if v.t - since >= p.waypoint_settle_s {
                                settled_off_line = Some(v.p_world);
                                Some((i, v.t))
                            } else {
                                Some((i, since))
                            }
                        }
                        _ => Some((*index, v.t)),
                    };
                    let w = path[*index];
                    if *index == last
                        && (v.p_world - goal).norm() < p.goal_tolerance_m
                        && speed < p.goal_speed_tolerance_mps
                    {
                        self.enter_loiter(goal, "goal reached: loiter");
                    } else {
                        self.set_reference(w);
                    }
                }
            }
            State::Land { touchdown_since, .. } => {
                let down = v.landed
                    || (v.p_world.z - self.start.map_or(0.0, |s| s.z) < p.touchdown_height_m
                        && v.v_world.z.abs() < p.touchdown_speed_mps);
                if down {
                    let since = *touchdown_since.get_or_insert(v.t);
                    if v.t - since >= p.touchdown_hold_s || (v.landed && !v.armed) {
                        self.state = State::Idle;
                        self.reference = None;
                        self.disarmed_at = Some(v.t);
                        self.pending_command = Some(NavCommand::Disarm);
                        self.event = "landed: disarmed, idle".into();
                    }
                } else {
                    *touchdown_since = None;
                }
            }
        }
        NavOutput {
            reference: self.reference,
            reference_changed: std::mem::take(&mut self.reference_dirty),
            command: self.pending_command.take(),
            settled_off_line,
        }
    }
}

#[cfg(test)]
mod tests;
