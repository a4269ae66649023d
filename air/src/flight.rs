//! The flight core: navigator + tracker on every vehicle state, and the
//! navigator's side of every operator request — the part of Algorithm 1 that
//! runs at the state rate.
//!
//! Pure: states, requests, map and paths come in as arguments; set-points,
//! vehicle commands and replies go out as values. The process wires it to
//! the vehicle interface, the planner thread and Zenoh, and never lets it
//! wait on the planner: a goto is split into [`FlightCore::request`] (checks,
//! then "plan this") and [`FlightCore::commit_goto`] (the path arrived).
//!
//! The tracker is told what each reference is for (a segment, a hold, a
//! landing: [`TrackingMode`]) and keeps its learned weights across
//! waypoints and flights. With a learned-weights store attached
//! ([`FlightCore::attach_learned`], the one piece of I/O here, injected by
//! the process) the weights are loaded at start and saved when the vehicle
//! lands.

use crate::config::FailsafeParams;
use crate::control::{StateEstimate, Tracker, TrackerStatus, TrackingMode};
use crate::learned::{LearnedError, LearnedStore, LoadOutcome};
use crate::mapping::{MapEvent, ObstacleMap, PointProblem};
use crate::navigator::{Geofence, NavCommand, Navigator, Rejection, VehicleView};
use crate::tracking_figures::TrackingFigures;
use crate::vehicle::VehicleEvent;
use nalgebra::{Quaternion, UnitQuaternion};
use rrtqx_common::geometry::{point_segment_distance, Vec3};
use rrtqx_common::msg::{
    AttitudeThrust, Health, LearningStatus, LearningWeights, Mode, NavReply, NavRequest, NavStatus,
    RejectReason, VehicleCommand, VehicleState,
};

/// What one vehicle state produced.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Tick {
    pub setpoint: Option<AttitudeThrust>,
    pub command: Option<VehicleCommand>,
    /// The vehicle's position and the planned edge it is flying.
    pub flown_edge: Option<(Vec3, Vec3, Vec3)>,
    /// How far the vehicle is off that edge, once it is past the waypoint
    /// tolerance around the edge's start (within it the distance is how
    /// near the last waypoint counted as reached, not how well the edge is
    /// tracked): what the kinodynamic margin follows.
    pub deviation_m: Option<f64>,
    /// Navigation just ended (goal reached, cancel, land): the planner may
    /// drop its tree.
    pub navigation_ended: bool,
}

/// A request's first answer.
#[derive(Clone, Debug, PartialEq)]
pub enum RequestOutcome {
    Reply(NavReply),
    /// A goto passed every check but the path: plan from `start` to `goal`,
    /// then [`FlightCore::commit_goto`].
    Plan {
        start: Vec3,
        goal: Vec3,
    },
}

pub struct FlightCore {
    nav: Navigator,
    tracker: Tracker,
    latest: Option<(VehicleView, UnitQuaternion<f64>, u64)>,
    status: Option<TrackerStatus>,
    vehicle_lost: bool,
    was_navigating: bool,
    path_cost: Option<f64>,
    /// A land whose column was blocked: the spot being planned to ...
    landing_spot: Option<Vec3>,
    /// ... and, once the path came, the spot to land at on arrival.
    land_on_arrival: Option<Vec3>,
    /// Tracking cost and error since the last takeoff.
    figures: TrackingFigures,
    /// Where the learned weights are kept between flights.
    learned: Option<LearnedStore>,
    /// A new path's first leg was blocked: plan again from here.
    replan_from: Option<Vec3>,
    /// Where the vehicle settled off the next edge's line, to resolve.
    settled_off_line: Option<Vec3>,
    failsafe: FailsafeParams,
    /// The last state's battery (0..1).
    battery: Option<f64>,
    /// The operator asked for a kill: sent with the next state's answer.
    kill_pending: bool,
    /// The tracker flew since the learned weights were last saved: a
    /// landing saves them as one more flight, a repeated disarm (an
    /// autopilot slow to take it) does not count a flight again.
    flown_since_save: bool,
    /// The low-battery failsafe already acted in this flight.
    battery_acted: bool,
    /// No reference leaves it; how many were moved inside.
    fence: Option<Geofence>,
    fence_clamps: u64,
}

/// How far outside the arena a measured position may be for a takeoff.
const PRE_ARM_ARENA_TOLERANCE_M: f64 = 0.05;

fn reject(r: Rejection) -> NavReply {
    NavReply::Rejected { reason: r.reason, detail: r.detail }
}

impl FlightCore {
    pub fn new(nav: Navigator, tracker: Tracker) -> FlightCore {
        FlightCore {
            nav,
            tracker,
            latest: None,
            status: None,
            vehicle_lost: false,
            was_navigating: false,
            path_cost: None,
            landing_spot: None,
            land_on_arrival: None,
            figures: TrackingFigures::default(),
            learned: None,
            replan_from: None,
            settled_off_line: None,
            failsafe: FailsafeParams::default(),
            battery: None,
            kill_pending: false,
            flown_since_save: false,
            battery_acted: false,
            fence: None,
            fence_clamps: 0,
        }
    }

    /// Keep every reference inside `fence` from now on.
    pub fn set_geofence(&mut self, fence: Geofence) {
        self.fence = Some(fence);
    }

    /// References the geofence moved inside.
    pub fn geofence_clamps(&self) -> u64 {
        self.fence_clamps
    }

    /// Pre-arm levels, the low-battery failsafe (defaults otherwise).
    pub fn set_failsafe(&mut self, failsafe: FailsafeParams) {
        self.failsafe = failsafe;
    }

    /// Keep the learned weights in `store`: load them now (a missing file
    /// is created with the initial law; a refused one is an error and
    /// nothing changes), save them whenever the vehicle lands. With
    /// α_c = α_a = 0 the store is not used.
    pub fn attach_learned(&mut self, mut store: LearnedStore) -> Result<LoadOutcome, LearnedError> {
        let outcome = store.load_into(&mut self.tracker)?;
        if outcome != LoadOutcome::NotLearning {
            self.learned = Some(store);
        }
        Ok(outcome)
    }

    /// Save the learned weights now (also done at every landing).
    pub fn save_learned(&mut self) -> Option<Result<(), LearnedError>> {
        let store = self.learned.as_mut()?;
        let saved = store.save_from(&self.tracker);
        // The next flight of this process is the file's next one.
        self.tracker.learner_mut().set_flights_flown(store.flights());
        Some(saved)
    }

    pub fn tracker(&self) -> &Tracker {
        &self.tracker
    }

    /// The tracker, to change (analysis: a fixed law flown as a reference).
    pub fn tracker_mut(&mut self) -> &mut Tracker {
        &mut self.tracker
    }

    /// The tracker's last update (None when it is not flying).
    pub fn tracker_status(&self) -> Option<&TrackerStatus> {
        self.status.as_ref()
    }

    pub fn navigator(&self) -> &Navigator {
        &self.nav
    }
    pub fn mode(&self) -> Mode {
        self.nav.mode()
    }
    pub fn vehicle_position(&self) -> Option<Vec3> {
        self.latest.as_ref().map(|(v, _, _)| v.p_world)
    }
    pub fn is_vehicle_lost(&self) -> bool {
        self.vehicle_lost
    }

    fn view(&self) -> Option<&VehicleView> {
        self.latest.as_ref().map(|(v, _, _)| v)
    }

    /// One navigator + tracker update.
    pub fn on_state(&mut self, s: &VehicleState) -> Tick {
        let [w, x, y, z] = s.q_world_from_body;
        let q = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
        let view = VehicleView {
            t: s.stamp_s,
            p_world: Vec3::from(s.p_world),
            v_world: Vec3::from(s.v_world),
            armed: s.armed,
            landed: s.landed,
        };
        if self.vehicle_lost {
            self.vehicle_lost = false;
        }
        if self.latest.is_none() && self.nav.adopt_airborne(&view, 0.0) {
            tracing::warn!(p_world = ?view.p_world, "the vehicle is armed in the air: holding");
        }
        self.latest = Some((view, q, s.seq));
        self.battery = Some(s.battery);
        let out = self.nav.on_state(&view);
        if out.settled_off_line.is_some() {
            self.settled_off_line = out.settled_off_line;
        }
        if self.land_on_arrival.is_some() {
            match self.nav.mode() {
                Mode::NavigateToPose => {}
                Mode::Loiter => {
                    self.land_on_arrival = None;
                    if self.nav.request_land(Some(&view)).is_ok() {
                        self.nav.note("landing spot reached: landing");
                    }
                }
                _ => self.land_on_arrival = None,
            }
        }
        let mut tick = Tick {
            command: out.command.map(|c| match c {
                NavCommand::Arm => VehicleCommand::Arm,
                NavCommand::Disarm => VehicleCommand::Disarm,
            }),
            ..Default::default()
        };
        if std::mem::take(&mut self.kill_pending) {
            tick.command = Some(VehicleCommand::Kill);
        }
        if out.command == Some(NavCommand::Disarm) && std::mem::take(&mut self.flown_since_save) {
            // landed: the weights go to the learned-weights file
            if let Some(Err(e)) = self.save_learned() {
                tracing::warn!(error = %e, "learned weights not saved");
                self.nav.note(format!("landed; {e}"));
            }
        }
        let navigating = self.nav.mode() == Mode::NavigateToPose;
        tick.navigation_ended = self.was_navigating && !navigating;
        self.was_navigating = navigating;
        if !navigating {
            self.path_cost = None;
        }
        let Some(mut reference) = out.reference else {
            self.status = None;
            self.figures.pause();
            return tick;
        };
        if let Some(inside) = self.fence.and_then(|f| f.clamp(&reference)) {
            if self.fence_clamps == 0 {
                tracing::warn!(
                    ?reference,
                    ?inside,
                    "a reference outside the geofence: moved inside"
                );
                self.nav.note("geofence: a reference outside the arena was moved inside");
            }
            self.fence_clamps += 1;
            reference = inside;
        }
        self.tracker.set_mode(match self.nav.mode() {
            Mode::Loiter => TrackingMode::Hold,
            Mode::NavigateToPose if self.nav.is_blocked() => TrackingMode::Hold,
            Mode::Land => TrackingMode::Land,
            _ => TrackingMode::Segment,
        });
        if out.reference_changed || self.tracker.reference().is_none() {
            self.tracker.set_reference(reference, s.stamp_s);
        }
        self.flown_since_save = true;
        let edge = self.nav.current_edge();
        self.tracker.set_line_from(edge.map(|(from, _)| from));
        let estimate =
            StateEstimate { p_world: view.p_world, v_world: view.v_world, q_world_from_body: q };
        self.tracker.set_armed(s.armed);
        let (cmd, status) = self.tracker.update(s.stamp_s, &estimate);
        let lp = &self.tracker.params().learning;
        let (m, r, max_dt) = (lp.m_diag, lp.r_diag, lp.max_dt_s);
        self.figures.add(s.stamp_s, &status.xbar, &status.u_world, &m, &r, max_dt);
        self.status = Some(status);
        let qd = cmd.q_des_world_from_body.quaternion();
        tick.setpoint = Some(AttitudeThrust {
            seq: s.seq,
            stamp_s: s.stamp_s,
            q_world_from_body: [qd.w, qd.i, qd.j, qd.k],
            thrust: cmd.thrust_normalised,
        });
        tick.flown_edge = edge.map(|(a, b)| (view.p_world, a, b));
        tick.deviation_m = edge.and_then(|edge| self.deviation_from_path(&view.p_world, edge));
        tick
    }

    /// How far `p_world` is off the path flown: past a waypoint, the
    /// polyline through it (the edge before and the edge flown), so an
    /// overshoot of the corner is measured as it grows — the edge alone,
    /// hidden within the reach tolerance of its start, let a 7 cm overshoot
    /// appear at once, after the margin could have grown for it. On the
    /// path's first edge, which starts where the vehicle was when the path
    /// was taken, none within the reach tolerance of that start.
    fn deviation_from_path(&self, p_world: &Vec3, (a, b): (Vec3, Vec3)) -> Option<f64> {
        let on_edge = point_segment_distance(p_world, &a, &b);
        let before = self.nav.path().and_then(|(path, i)| i.checked_sub(2).map(|k| path[k]));
        match before {
            Some(w) => Some(on_edge.min(point_segment_distance(p_world, &w, &a))),
            None => {
                let settle = self.nav.params().waypoint_tolerance_m;
                ((p_world - a).norm() > settle).then_some(on_edge)
            }
        }
    }

    /// The map learns the deviation `tick` measured (the kinodynamic margin
    /// follows it) and the tracker flies at the speed the map allows where
    /// the vehicle is. Returns the margin's event for the planner, if it
    /// grew.
    pub fn follow_deviation(&mut self, tick: &Tick, map: &mut ObstacleMap) -> Option<MapEvent> {
        let grown = tick.deviation_m.and_then(|d| map.observe_deviation(d));
        if let Some((p_world, _, _)) = tick.flown_edge {
            self.tracker.set_speed_scale(map.speed_scale_at(&p_world));
        }
        grown
    }

    /// No vehicle state for the failsafe timeout: stop commanding.
    pub fn vehicle_lost(&mut self) {
        if !self.vehicle_lost {
            self.vehicle_lost = true;
            self.nav.vehicle_lost();
            self.tracker.reset();
            self.was_navigating = false;
        }
    }

    /// An event from the autopilot. A refusal during takeoff rejects the
    /// takeoff with the autopilot's result; the autopilot leaving offboard
    /// stops the mission (we stop commanding). Returns true when the
    /// vehicle is lost.
    pub fn on_vehicle_event(&mut self, event: &VehicleEvent) -> bool {
        let why = match event {
            VehicleEvent::Lost { detail } => {
                self.vehicle_lost();
                self.nav.stand_down(format!("vehicle lost: {detail}; stopped commanding"));
                return true;
            }
            VehicleEvent::Refused { action, result } if self.nav.mode() == Mode::Takeoff => {
                format!("takeoff rejected by the autopilot: {action}: {result}")
            }
            VehicleEvent::Refused { action, result } => {
                if !self.nav.is_airborne_mode() || self.nav.mode() == Mode::Land {
                    // After touchdown (a refused disarm): nothing to stop.
                    self.nav.note(format!("the autopilot refused {action}: {result}"));
                    return false;
                }
                format!("the autopilot refused {action}: {result}; stopped commanding")
            }
            VehicleEvent::LeftOffboard { mode } => {
                format!("the autopilot left offboard control ({mode}): stopped commanding")
            }
        };
        self.nav.stand_down(why);
        self.tracker.reset();
        self.was_navigating = false;
        false
    }

    /// Handle an operator request as far as the navigator can.
    pub fn request(&mut self, req: &NavRequest, map: &ObstacleMap) -> RequestOutcome {
        self.landing_spot = None;
        self.land_on_arrival = None;
        let view = self.view().copied();
        let result = match req {
            NavRequest::Takeoff { altitude } => {
                if self.nav.mode() == Mode::Idle {
                    self.figures = TrackingFigures::default();
                }
                if self.vehicle_lost {
                    Err(Rejection::new(RejectReason::VehicleNotReady, "vehicle lost"))
                } else {
                    // Out of idle the navigator says why not (wrong mode).
                    let checked = match self.nav.mode() {
                        Mode::Idle => self.pre_arm(view.as_ref(), map),
                        _ => Ok(()),
                    };
                    checked.and_then(|()| {
                        self.nav.request_takeoff(
                            *altitude,
                            view.as_ref(),
                            // The fixed clearance, not the kinodynamic
                            // margin a past flight grew: that would refuse
                            // the default takeoff in a low room.
                            map.arena().max[2] - (map.inflation_m() - map.margin_m()),
                        )
                    })
                }
            }
            NavRequest::Kill => self.kill(),
            NavRequest::Loiter => self.nav.request_loiter(view.as_ref(), "loiter"),
            NavRequest::Cancel => self.nav.request_loiter(view.as_ref(), "cancel"),
            NavRequest::Land => return self.request_land(map),
            NavRequest::Goto { position } => {
                let goal = Vec3::from(*position);
                return match self.check_goto(&goal, map) {
                    Ok(start) => RequestOutcome::Plan { start, goal },
                    Err(r) => RequestOutcome::Reply(reject(r)),
                };
            }
        };
        RequestOutcome::Reply(match result {
            Ok(()) => NavReply::Accepted,
            Err(r) => reject(r),
        })
    }

    /// The checks before a takeoff arms the motors; each refusal names its
    /// check. Fresh state: one received and the vehicle not lost (no state
    /// for `failsafe.vehicle_lost_s`).
    fn pre_arm(&self, view: Option<&VehicleView>, map: &ObstacleMap) -> Result<(), Rejection> {
        let fail = |check: &str, why: String| {
            Err(Rejection::new(RejectReason::PreArm, format!("pre-arm check '{check}': {why}")))
        };
        let Some(v) = view else {
            return fail("vehicle state", "no vehicle state received".into());
        };
        let battery = self.battery.unwrap_or(0.0);
        if battery < self.failsafe.takeoff_min_battery {
            return fail(
                "battery",
                format!(
                    "{battery:.2} is below failsafe.takeoff_min_battery {:.2}",
                    self.failsafe.takeoff_min_battery
                ),
            );
        }
        if v.armed && !v.landed {
            // Armed in the air while idle: a refused disarm (the navigator
            // lands again) or a pilot's flight; not ours to take off.
            return fail("on the ground", "the vehicle is armed and in the air".into());
        }
        let p = v.p_world;
        // On the floor is inside: a measured position a few cm below it
        // (noise, a soft floor) too.
        if !map.arena().contains(&p, -PRE_ARM_ARENA_TOLERANCE_M) {
            return fail(
                "arena",
                format!("the vehicle at ({:.2}, {:.2}, {:.2}) is outside the arena", p.x, p.y, p.z),
            );
        }
        if let Some(id) = map.inflated_obstacle_at(&p) {
            return fail(
                "obstacle",
                format!(
                    "the vehicle at ({:.2}, {:.2}, {:.2}) is inside '{id}' inflated by {:.2} m",
                    p.x,
                    p.y,
                    p.z,
                    map.inflation_m()
                ),
            );
        }
        Ok(())
    }

    /// The operator's emergency stop: forget the mission, stop commanding,
    /// and send a kill with the answer to the next state.
    fn kill(&mut self) -> Result<(), Rejection> {
        if self.vehicle_lost {
            return Err(Rejection::new(
                RejectReason::VehicleNotReady,
                "vehicle lost: no link to send the kill on (use the RC kill switch)",
            ));
        }
        self.kill_pending = true;
        self.nav.stand_down("killed by the operator: motors stopped");
        self.tracker.reset();
        self.was_navigating = false;
        Ok(())
    }

    /// The low-battery failsafe, once per flight: airborne (not landing)
    /// with the battery below `failsafe.land_battery`, land — here when the
    /// column below is free, else (like an operator's land) plan to the
    /// nearest free column: the outcome says which.
    pub fn battery_failsafe(&mut self, map: &ObstacleMap) -> Option<RequestOutcome> {
        let battery = self.battery?;
        let flying = matches!(self.nav.mode(), Mode::Takeoff | Mode::Loiter | Mode::NavigateToPose);
        if !flying {
            if self.nav.mode() == Mode::Idle {
                self.battery_acted = false;
            }
            return None;
        }
        if self.battery_acted || battery >= self.failsafe.land_battery {
            return None;
        }
        self.battery_acted = true;
        let outcome = self.request_land(map);
        let why = format!(
            "battery {battery:.3} below failsafe.land_battery {:.3}",
            self.failsafe.land_battery
        );
        match &outcome {
            RequestOutcome::Reply(NavReply::Accepted) => self.nav.note(format!("{why}: landing")),
            RequestOutcome::Plan { goal, .. } => self.nav.note(format!(
                "{why}: flying to the free column at ({:.2}, {:.2}, {:.2}) to land",
                goal.x, goal.y, goal.z
            )),
            RequestOutcome::Reply(NavReply::Rejected { detail, .. }) => {
                self.nav.note(format!("{why}; cannot land: {detail}"))
            }
        }
        Some(outcome)
    }

    /// Land where the vehicle is when the column below it is free; else
    /// fly (with the planner) to the nearest point whose column is free and
    /// land there; with no such point, reject.
    fn request_land(&mut self, map: &ObstacleMap) -> RequestOutcome {
        self.landing_spot = None;
        self.land_on_arrival = None;
        let view = self.view().copied();
        let ground = self.nav.ground_z();
        let relocating = matches!(self.nav.mode(), Mode::Loiter | Mode::NavigateToPose);
        if let Some(p) =
            view.map(|v| v.p_world).filter(|p| relocating && !map.column_free(p, ground, 0.0))
        {
            let spare = self.nav.params().goal_tolerance_m;
            return match map.nearest_landing_spot(&p, ground, spare) {
                Some(spot) => {
                    self.landing_spot = Some(spot);
                    RequestOutcome::Plan { start: p, goal: spot }
                }
                None => RequestOutcome::Reply(reject(Rejection::new(
                    RejectReason::NoLandingSpot,
                    format!(
                        "the column below ({:.2}, {:.2}, {:.2}) is blocked and no free point has a free column to the ground",
                        p.x, p.y, p.z
                    ),
                ))),
            };
        }
        RequestOutcome::Reply(match self.nav.request_land(view.as_ref()) {
            Ok(()) => NavReply::Accepted,
            Err(r) => reject(r),
        })
    }

    fn check_goto(&self, goal: &Vec3, map: &ObstacleMap) -> Result<Vec3, Rejection> {
        self.nav.check_goto_mode()?;
        let start = self.vehicle_position().ok_or_else(|| {
            Rejection::new(RejectReason::VehicleNotReady, "no vehicle state received")
        })?;
        match map.check_goal(goal) {
            Ok(()) => Ok(start),
            Err(PointProblem::OutsideArena) => Err(Rejection::new(
                RejectReason::GoalOutsideArena,
                format!(
                    "goal ({:.2}, {:.2}, {:.2}) is outside the arena (with {:.2} m clearance)",
                    goal.x,
                    goal.y,
                    goal.z,
                    map.goal_inflation_m()
                ),
            )),
            Err(PointProblem::InObstacle(id)) => Err(Rejection::new(
                RejectReason::GoalInObstacle,
                format!(
                    "goal ({:.2}, {:.2}, {:.2}) is inside inflated obstacle '{id}'",
                    goal.x, goal.y, goal.z
                ),
            )),
        }
    }

    /// The planner answered a goto: start navigating, unless the mode changed
    /// while it planned.
    pub fn commit_goto(&mut self, goal: Vec3, path: Result<(Vec<Vec3>, f64), String>) -> NavReply {
        if let Err(r) = self.nav.check_goto_mode() {
            return reject(r);
        }
        let landing = self.landing_spot.take() == Some(goal);
        match path {
            Ok((waypoints, cost)) => {
                self.nav.begin_navigation(goal, waypoints);
                self.path_cost = Some(cost);
                if landing {
                    self.land_on_arrival = Some(goal);
                    self.nav.note(format!(
                        "land: the column below is blocked; flying to ({:.2}, {:.2}, {:.2}) to land",
                        goal.x, goal.y, goal.z
                    ));
                }
                NavReply::Accepted
            }
            Err(why) if landing => reject(Rejection::new(
                RejectReason::NoLandingSpot,
                format!(
                    "the nearest free column, at ({:.2}, {:.2}, {:.2}), cannot be reached: {why}",
                    goal.x, goal.y, goal.z
                ),
            )),
            Err(why) => reject(Rejection::new(RejectReason::NoPath, why)),
        }
    }

    /// A repaired path (or none) from the planner thread. The path starts
    /// where the planner last knew the vehicle to be; the leg from where it
    /// is now to that start — or, when the start is within the waypoint
    /// tolerance (the vehicle is there), to the next waypoint — is checked
    /// against `map` (the planner's rule for the robot's own edge). When
    /// that leg is blocked the vehicle holds and
    /// [`take_replan_from`](Self::take_replan_from) says where the planner
    /// must plan from.
    ///
    /// Checking the leg to a start within the tolerance would pin the
    /// vehicle: inside an approaching obstacle's inflation, the few
    /// millimetres back to where it was a state ago lead closer to the
    /// obstacle, so every repair, planned from here, would be refused and
    /// the vehicle would hold in the obstacle's way. Checking past the
    /// next waypoint would pin it too: the planner routes the robot's edge
    /// round a corner that the straight leg cuts.
    pub fn on_path(&mut self, path: Option<(Vec<Vec3>, f64)>, map: &ObstacleMap) {
        if self.nav.mode() != Mode::NavigateToPose {
            return;
        }
        let p = self.vehicle_position().unwrap_or_default();
        let tolerance = self.nav.params().waypoint_tolerance_m;
        let first_leg_end = path.as_ref().and_then(|(w, _)| match w.as_slice() {
            [w0, w1, ..] if (w0 - p).norm() < tolerance => Some(*w1),
            [w0, ..] => Some(*w0),
            [] => None,
        });
        let leg_blocked = first_leg_end.is_some_and(|w| !map.escape_free(&p, &w));
        if leg_blocked {
            self.replan_from = Some(p);
            self.path_cost = None;
            self.nav.on_path(None, p);
            self.nav.note(format!(
                "the leg to the new path is blocked: holding at ({:.2}, {:.2}, {:.2}), replanning from here",
                p.x, p.y, p.z
            ));
            return;
        }
        self.path_cost = path.as_ref().map(|(_, c)| *c);
        self.nav.on_path(path.map(|(w, _)| w), p);
    }

    /// The vehicle settled at a waypoint off the next edge's line
    /// ([`crate::navigator::NavOutput::settled_off_line`]): fly straight on to the next
    /// waypoint when that leg is free by the planner's rule for the robot's
    /// own edge, or have the planner plan on from here (at a turn round a
    /// box's corner the leg may cut its inflation, and a repair from here
    /// may keep the corner: the period then comes round again).
    pub fn resolve_settled(&mut self, map: &ObstacleMap) {
        let Some(p) = self.settled_off_line.take() else { return };
        let next = self.nav.path().and_then(|(path, i)| path.get(i + 1).copied());
        let Some(next) = next else { return };
        if map.escape_free(&p, &next) {
            self.nav.skip_waypoint();
            self.nav.note("settled at a waypoint off the next edge's line: flying straight on");
        } else {
            self.replan_from = Some(p);
            self.nav.note(format!(
                "settled at a waypoint off the next edge's line, the leg on blocked: replanning from ({:.2}, {:.2}, {:.2})",
                p.x, p.y, p.z
            ));
        }
    }

    /// Where the planner must plan from, once, after a new path's first leg
    /// was found blocked.
    pub fn take_replan_from(&mut self) -> Option<Vec3> {
        self.replan_from.take()
    }

    /// The status the operator sees.
    pub fn status(&self, t: f64, mut health: Health) -> NavStatus {
        let (p, v, armed) = self
            .view()
            .map_or(([0.0; 3], [0.0; 3], false), |v| (v.p_world.into(), v.v_world.into(), v.armed));
        health.blocked = self.nav.is_blocked();
        health.vehicle_lost = self.vehicle_lost;
        health.learning_fallback = self.status.is_some_and(|s| s.fallback);
        health.armed = armed;
        if health.message.is_empty() {
            health.message = self.nav.last_event().to_string();
        }
        NavStatus {
            stamp_s: t,
            mode: self.nav.mode(),
            position: p,
            velocity: v,
            goal: self.nav.goal().map(Into::into),
            waypoint_index: self.nav.path().map_or(0, |(_, i)| i as u32),
            path_cost: self.path_cost,
            health,
        }
    }

    /// The learning controller's last update and its diagnostics, for
    /// telemetry (not per update: the gap and the norms read every node).
    pub fn learning_status(&self) -> Option<LearningStatus> {
        let s = self.status?;
        let p_ref = self.tracker.reference().map_or([0.0; 3], |r| r.p_world.into());
        let learner = self.tracker.learner();
        let (critic_norm, actor_norm) = learner.weight_norms();
        let d = learner.diagnostics();
        let finite = |v: f64| if v.is_finite() { v } else { -1.0 };
        Some(LearningStatus {
            stamp_s: s.t,
            q_hat: s.q_hat,
            x_bar: s.xbar.into(),
            u: s.u_world.into(),
            p_ref,
            critic_norm,
            actor_norm,
            e_c1: s.e_c1,
            e_c2: s.e_c2,
            e_a: s.e_a.into(),
            fallback: s.fallback,
            tracking_cost: self.figures.cost,
            tracking_rms_m: self.figures.position_rms_m(),
            tracked_s: self.figures.tracked_s,
            update_us_p50: 0.0,
            update_us_p99: 0.0,
            e_c1_rms: d.e_c1_rms,
            e_a_rms: d.e_a_rms,
            actor_critic_gap: finite(learner.actor_critic_gap()),
            excitation_value: d.excitation_value,
            excitation_advantage: d.excitation_advantage,
            actor_drift: learner.actor_drift(),
            converged: d.converged,
            learning_active: s.learning,
            hold: s.hold,
            fallback_trips: learner.trips(),
            disturbance: s.disturbance_world.into(),
            probe: s.probe_world.into(),
        })
    }

    /// Every learned weight, for the (at most 1 Hz) weights telemetry.
    pub fn learning_weights(&self) -> Option<LearningWeights> {
        let s = self.status?;
        let learner = self.tracker.learner();
        Some(LearningWeights {
            stamp_s: s.t,
            w_c: learner.critic_weights().iter().copied().collect(),
            w_a: learner
                .actor_weights()
                .iter()
                .flat_map(|m| m.transpose().iter().copied().collect::<Vec<_>>())
                .collect(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::TrackerParams;
    use crate::mapping::MapParams;
    use crate::navigator::NavParams;
    use rrtqx_common::geometry::{Arena, Obstacle, Shape};

    fn core_and_map() -> (FlightCore, ObstacleMap) {
        core_and_map_with(&[])
    }

    fn core_and_map_with(obstacles: &[Obstacle]) -> (FlightCore, ObstacleMap) {
        let tracker = Tracker::new(TrackerParams::default()).unwrap();
        let core = FlightCore::new(Navigator::new(NavParams::default()), tracker);
        let arena = Arena { min: [-1.0, -1.0, 0.0], max: [5.0, 5.0, 4.0] };
        (core, ObstacleMap::new(MapParams::default(), arena, 0.2, &Default::default(), obstacles))
    }

    /// A floor slab at height `z` over x in [-1, 2 half_x - 1], every y.
    fn floor(half_x: f64, z: f64) -> Obstacle {
        let shape = Shape::Box { half_extents: [half_x, 3.0, 0.1] };
        Obstacle::new("floor", shape, Vec3::new(half_x - 1.0, 2.0, z))
    }

    fn at(seq: u64, p: [f64; 3]) -> VehicleState {
        VehicleState { p_world: p, landed: false, ..state(seq, 1.0, true) }
    }

    /// Take off to 3 m above (0, 0, 0): above the floor, in loiter.
    fn loiter_above_the_floor(core: &mut FlightCore, map: &ObstacleMap) {
        core.on_state(&state(0, 0.0, false));
        let takeoff = NavRequest::Takeoff { altitude: Some(3.0) };
        assert_eq!(core.request(&takeoff, map), RequestOutcome::Reply(NavReply::Accepted));
        core.on_state(&at(1, [0.0, 0.0, 3.0]));
        assert_eq!(core.mode(), Mode::Loiter);
    }

    /// A landing saves the learned weights as one flight, however many
    /// times the disarm must be repeated (an autopilot slow to take it; a
    /// MAVLink lab run counted two flights per landing).
    #[test]
    fn a_landing_counts_one_flight_when_the_disarm_is_repeated() {
        let (mut core, map) = core_and_map();
        let path =
            std::env::temp_dir().join(format!("rrtqx-one-flight-{}.json", std::process::id()));
        let _ = std::fs::remove_file(&path);
        let store = LearnedStore::new(&path);
        assert_eq!(core.attach_learned(store).unwrap(), LoadOutcome::Created);
        loiter_above_the_floor(&mut core, &map);
        assert_eq!(
            core.request(&NavRequest::Land, &map),
            RequestOutcome::Reply(NavReply::Accepted)
        );
        let mut disarms = 0;
        for seq in 2..2_000 {
            // on the floor, still armed: the disarm is not taken
            let tick = core.on_state(&state(seq, 0.0, true));
            disarms += usize::from(tick.command == Some(VehicleCommand::Disarm));
        }
        assert!(disarms >= 2, "{disarms} disarms");
        let flights = LearnedStore::new(&path).read().unwrap().unwrap().flights;
        let _ = std::fs::remove_file(&path);
        assert_eq!(flights, 1);
    }

    #[test]
    fn a_new_path_whose_first_leg_is_blocked_is_not_flown_the_planner_replans_from_here() {
        // A sphere between where the vehicle is and where the planner last
        // knew it to be (the new path's start).
        let sphere = Obstacle::new("s", Shape::Sphere { radius: 0.3 }, Vec3::new(1.0, 0.0, 3.0));
        let (mut core, map) = core_and_map_with(&[sphere]);
        loiter_above_the_floor(&mut core, &map);
        let goal = Vec3::new(3.0, 3.0, 3.0);
        let first = vec![Vec3::new(0.0, 0.0, 3.0), goal];
        assert_eq!(core.commit_goto(goal, Ok((first, 4.2))), NavReply::Accepted);
        assert_eq!(core.take_replan_from(), None);
        // The vehicle is at x = 0; a repaired path from x = 2 (beyond the
        // sphere) arrives.
        let repaired = vec![Vec3::new(2.0, 0.0, 3.0), goal];
        core.on_path(Some((repaired.clone(), 4.0)), &map);
        assert!(core.navigator().is_blocked(), "the vehicle holds");
        assert_eq!(core.take_replan_from(), Some(Vec3::new(0.0, 0.0, 3.0)));
        assert_eq!(core.take_replan_from(), None, "asked once");
        // From where it is, a path that goes round is flown.
        let round = vec![Vec3::new(0.0, 0.0, 3.0), Vec3::new(0.0, 1.5, 3.0), goal];
        core.on_path(Some((round.clone(), 4.5)), &map);
        assert!(!core.navigator().is_blocked());
        assert_eq!(core.navigator().path().map(|(p, _)| p.to_vec()), Some(round));
        assert_eq!(core.take_replan_from(), None);
    }

    /// Flies a turn at (1, 0, 3) held 5 cm short of it, past the settle
    /// period; returns where the planner was asked to plan from.
    fn settle_short_of_a_turn(core: &mut FlightCore, map: &ObstacleMap) -> Vec<Vec3> {
        loiter_above_the_floor(core, map);
        let goal = Vec3::new(1.0, 1.0, 3.0);
        let turn = vec![Vec3::new(0.0, 0.0, 3.0), Vec3::new(1.0, 0.0, 3.0), goal];
        assert_eq!(core.commit_goto(goal, Ok((turn, 2.0))), NavReply::Accepted);
        let states = (core.navigator().params().waypoint_settle_s / 0.008).ceil() as u64 + 2;
        core.on_state(&at(2, [0.0, 0.0, 3.0]));
        let mut asked = Vec::new();
        for seq in 3..3 + states {
            core.on_state(&at(seq, [0.95, 0.0, 3.0]));
            core.resolve_settled(map);
            asked.extend(core.take_replan_from());
        }
        asked
    }

    #[test]
    fn a_vehicle_settled_off_the_next_edges_line_flies_straight_on_when_that_leg_is_free() {
        let (mut core, map) = core_and_map_with(&[]);
        assert_eq!(settle_short_of_a_turn(&mut core, &map), Vec::<Vec3>::new());
        assert_eq!(core.navigator().path().map(|(_, i)| i), Some(2), "on to the goal");
    }

    #[test]
    fn a_vehicle_settled_off_the_next_edges_line_has_the_planner_plan_on_when_that_leg_cuts_in() {
        // A sphere on the straight leg from 5 cm short of the corner to the
        // next waypoint (one that appeared there: the path given is not
        // this test's concern).
        let sphere = Obstacle::new("s", Shape::Sphere { radius: 0.05 }, Vec3::new(0.975, 0.5, 3.0));
        let (mut core, map) = core_and_map_with(&[sphere]);
        assert_eq!(settle_short_of_a_turn(&mut core, &map), vec![Vec3::new(0.95, 0.0, 3.0)]);
        assert_eq!(core.navigator().path().map(|(_, i)| i), Some(1), "still at the corner");
    }

    #[test]
    fn a_vehicle_inside_an_obstacles_inflation_is_not_pinned_by_the_millimetres_back_to_the_path_start(
    ) {
        // A sphere 0.22 m above the vehicle's centre (inside the 0.3 m
        // inflation, even its 0.25 m floor): the repair, planned from where
        // the vehicle was a state ago (2 mm higher, so closer to it), leads
        // away below it.
        let sphere = Obstacle::new("s", Shape::Sphere { radius: 0.1 }, Vec3::new(0.0, 0.0, 3.32));
        let (mut core, map) = core_and_map_with(&[sphere]);
        loiter_above_the_floor(&mut core, &map);
        let goal = Vec3::new(3.0, 0.0, 2.5);
        let away = vec![Vec3::new(0.0, 0.0, 3.002), Vec3::new(1.0, 0.0, 2.6), goal];
        assert!(!map.escape_free(&Vec3::new(0.0, 0.0, 3.0), &away[0]), "the start is closer");
        assert!(map.escape_free(&Vec3::new(0.0, 0.0, 3.0), &away[1]), "the leg flown leads away");
        assert_eq!(core.commit_goto(goal, Ok((away.clone(), 3.5))), NavReply::Accepted);
        core.on_path(Some((away.clone(), 3.5)), &map);
        assert!(!core.navigator().is_blocked(), "the vehicle flies out");
        assert_eq!(core.take_replan_from(), None);
        assert_eq!(core.navigator().path().map(|(p, _)| p.to_vec()), Some(away));
        // A start beyond the tolerance is still a leg of its own.
        let far = vec![Vec3::new(0.0, 0.0, 3.2), Vec3::new(1.0, 0.0, 2.6), goal];
        core.on_path(Some((far, 3.5)), &map);
        assert!(core.navigator().is_blocked(), "the leg up to the sphere is refused");
    }

    /// Within one air process (`soak`), each landing's save makes the next
    /// flight the file's next one: the early flights' harder probing ends
    /// after `probing_early_flights` saves, without a reload.
    #[test]
    fn each_save_counts_a_flight_for_the_early_probing() {
        let mut params = TrackerParams::default();
        params.learning.probing_early_flights = 2;
        let l = params.learning.clone();
        let tracker = Tracker::new(params).unwrap();
        let mut core = FlightCore::new(Navigator::new(NavParams::default()), tracker);
        let dir = std::env::temp_dir().join(format!("rrtqx-flight-early-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let store = LearnedStore::new(dir.join("w.json"));
        assert_eq!(core.attach_learned(store).unwrap(), LoadOutcome::Created);
        let amplitude = |core: &FlightCore| core.tracker().learner().probing_amplitude();
        assert_eq!(amplitude(&core), l.probing_amplitude_early, "a new file");
        core.save_learned().unwrap().unwrap();
        assert_eq!(amplitude(&core), l.probing_amplitude_early, "one flight flown");
        core.save_learned().unwrap().unwrap();
        assert_eq!(amplitude(&core), l.probing_amplitude, "two flights flown");
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// The margin follows how far the vehicle is off the path it flies (the
    /// polyline through the last waypoint), not how near that waypoint
    /// counted as reached; a deviation past the largest margin slows the
    /// tracker.
    #[test]
    fn the_deviation_is_measured_off_the_path_through_the_waypoint_and_slows_past_the_margin() {
        let (mut core, mut map) = core_and_map();
        loiter_above_the_floor(&mut core, &map);
        let (w0, w1, goal) =
            (Vec3::new(0.0, 0.0, 3.0), Vec3::new(2.0, 0.0, 3.0), Vec3::new(2.0, 2.0, 3.0));
        assert_eq!(core.commit_goto(goal, Ok((vec![w0, w1, goal], 4.0))), NavReply::Accepted);
        let deviation = |core: &mut FlightCore, seq: u64, p: [f64; 3]| core.on_state(&at(seq, p));
        // At the path's start: the edge w0 → w1, the vehicle on its start.
        assert_eq!(deviation(&mut core, 2, w0.into()).deviation_m, None);
        let t = deviation(&mut core, 3, [1.0, 0.07, 3.0]);
        assert!((t.deviation_m.unwrap() - 0.07).abs() < 1e-12, "{t:?}");
        // The margin covers it and the headroom.
        assert_eq!(core.follow_deviation(&t, &mut map), Some(MapEvent::SetMargin(0.08)));
        // w1 reached 0.025 m short of it (within the 7 cm its 90° turn
        // allows and 3 cm of the next edge): the next edge starts at w1,
        // and the 0.025 m are the reach tolerance, not a deviation: the
        // vehicle is on the path, the polyline through w1.
        let t = deviation(&mut core, 4, [1.975, 0.0, 3.0]);
        assert_eq!(core.navigator().path().map(|(_, i)| i), Some(2));
        assert_eq!(t.deviation_m, Some(0.0));
        // Overshooting the corner, still within the reach tolerance of the
        // next edge's start: measured as it grows, off both edges.
        let t = deviation(&mut core, 5, [2.06, -0.05, 3.0]);
        let overshoot = (0.06f64.powi(2) + 0.05f64.powi(2)).sqrt();
        assert!((t.deviation_m.unwrap() - overshoot).abs() < 1e-12, "{t:?}");
        // Far off the edge: the margin stops at its maximum and the vehicle
        // slows in proportion.
        let t = deviation(&mut core, 6, [2.2, 1.0, 3.0]);
        assert!((t.deviation_m.unwrap() - 0.2).abs() < 1e-12, "{t:?}");
        let max = MapParams::default().max_margin_m;
        assert_eq!(core.follow_deviation(&t, &mut map), Some(MapEvent::SetMargin(max)));
        let headroom = MapParams::default().margin_headroom_m;
        assert!((core.tracker().speed_scale() - max / (0.2 + headroom)).abs() < 1e-12);
    }

    #[test]
    fn land_with_a_blocked_column_flies_to_the_nearest_free_one_first() {
        // A floor at 2 m over x in [-1, 3]: open beyond x = 3 and below it.
        let (mut core, map) = core_and_map_with(&[floor(2.0, 2.0)]);
        loiter_above_the_floor(&mut core, &map);
        let RequestOutcome::Plan { start, goal } = core.request(&NavRequest::Land, &map) else {
            panic!("land above a floor must relocate first")
        };
        assert_eq!(start, Vec3::new(0.0, 0.0, 3.0));
        assert!(map.column_free(&goal, 0.0, 0.1) && map.check_point(&goal).is_ok(), "{goal:?}");
        assert!(!map.column_free(&start, 0.0, 0.0));
        // The nearest: under the floor, or past its edge, not farther.
        let past_the_edge = Vec3::new(3.0 + 0.2 + 0.1, 0.0, 3.0);
        assert!((goal - start).norm() <= (past_the_edge - start).norm() + 0.5, "{goal:?}");
        assert_eq!(core.commit_goto(goal, Ok((vec![goal], 4.0))), NavReply::Accepted);
        assert_eq!(core.mode(), Mode::NavigateToPose);
        core.on_state(&at(2, goal.into()));
        core.on_state(&at(3, goal.into()));
        assert_eq!(
            core.mode(),
            Mode::Land,
            "{}",
            core.status(0.0, Health::default()).health.message
        );
    }

    #[test]
    fn land_with_no_free_column_anywhere_is_rejected_and_a_free_one_lands_at_once() {
        // A raised floor over the whole arena, too low to fly under: no
        // column reaches the ground (the start, 0.4 m below it, is clear).
        let (mut core, map) = core_and_map_with(&[floor(3.5, 0.5)]);
        loiter_above_the_floor(&mut core, &map);
        match core.request(&NavRequest::Land, &map) {
            RequestOutcome::Reply(NavReply::Rejected { reason, .. }) => {
                assert_eq!(reason, RejectReason::NoLandingSpot)
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(core.mode(), Mode::Loiter, "nothing changed");
        let (mut core, map) = core_and_map();
        loiter_above_the_floor(&mut core, &map);
        assert_eq!(
            core.request(&NavRequest::Land, &map),
            RequestOutcome::Reply(NavReply::Accepted)
        );
        assert_eq!(core.mode(), Mode::Land);
    }

    fn state(seq: u64, z: f64, armed: bool) -> VehicleState {
        VehicleState {
            seq,
            stamp_s: seq as f64 * 0.008,
            p_world: [0.0, 0.0, z],
            v_world: [0.0; 3],
            q_world_from_body: [1.0, 0.0, 0.0, 0.0],
            omega_body: [0.0; 3],
            armed,
            landed: z <= 0.0,
            offboard_loss: false,
            battery: 1.0,
        }
    }

    #[test]
    fn an_autopilot_refusal_rejects_the_takeoff_with_its_result() {
        let (mut core, map) = core_and_map();
        core.on_state(&state(0, 0.0, false));
        let takeoff = NavRequest::Takeoff { altitude: None };
        assert_eq!(core.request(&takeoff, &map), RequestOutcome::Reply(NavReply::Accepted));
        assert_eq!(core.on_state(&state(1, 0.0, false)).command, Some(VehicleCommand::Arm));
        let refused = VehicleEvent::Refused {
            action: "OFFBOARD mode".into(),
            result: "MAV_RESULT_DENIED".into(),
        };
        assert!(!core.on_vehicle_event(&refused));
        assert_eq!(core.mode(), Mode::Idle);
        let status = core.status(0.0, Health::default());
        assert_eq!(
            status.health.message,
            "takeoff rejected by the autopilot: OFFBOARD mode: MAV_RESULT_DENIED"
        );
        // Nothing more is commanded.
        let tick = core.on_state(&state(2, 0.0, false));
        assert!(tick.setpoint.is_none() && tick.command.is_none());
    }

    #[test]
    fn the_autopilot_leaving_offboard_stops_the_mission() {
        let (mut core, map) = core_and_map();
        core.on_state(&state(0, 0.0, false));
        core.request(&NavRequest::Takeoff { altitude: None }, &map);
        assert!(core.on_state(&state(1, 0.5, true)).setpoint.is_some());
        core.on_vehicle_event(&VehicleEvent::LeftOffboard { mode: "AUTO.LAND".into() });
        assert_eq!(core.mode(), Mode::Idle);
        assert!(core.status(0.0, Health::default()).health.message.contains("AUTO.LAND"));
        assert!(core.on_state(&state(2, 0.5, true)).setpoint.is_none());
        // A lost autopilot is a lost vehicle.
        assert!(core.on_vehicle_event(&VehicleEvent::Lost { detail: "no HEARTBEAT".into() }));
        assert!(core.is_vehicle_lost());
    }

    fn rejected_check(outcome: RequestOutcome) -> String {
        match outcome {
            RequestOutcome::Reply(NavReply::Rejected { reason: RejectReason::PreArm, detail }) => {
                detail
            }
            other => panic!("not a pre-arm refusal: {other:?}"),
        }
    }

    /// Under a 1.3 m ceiling (the lab's) the default 1 m takeoff stays
    /// allowed after a flight grew the kinodynamic margin to its cap; the
    /// fixed clearance (radius 0.2 + floor 0.05) still bounds it.
    #[test]
    fn a_grown_margin_does_not_refuse_the_takeoff_under_a_low_ceiling() {
        let tracker = Tracker::new(TrackerParams::default()).unwrap();
        let mut core = FlightCore::new(Navigator::new(NavParams::default()), tracker);
        let arena = Arena { min: [-1.0, -1.0, 0.0], max: [5.0, 5.0, 1.3] };
        let mut map = ObstacleMap::new(MapParams::default(), arena, 0.2, &Default::default(), &[]);
        assert!(map.observe_deviation(1.0).is_some());
        assert!(1.3 - map.inflation_m() < 1.0, "the margin did not grow enough to matter");
        core.on_state(&state(0, 0.0, false));
        let too_high = NavRequest::Takeoff { altitude: Some(1.1) };
        assert!(matches!(
            core.request(&too_high, &map),
            RequestOutcome::Reply(NavReply::Rejected {
                reason: RejectReason::GoalOutsideArena,
                ..
            })
        ));
        let takeoff = NavRequest::Takeoff { altitude: None };
        assert_eq!(core.request(&takeoff, &map), RequestOutcome::Reply(NavReply::Accepted));
    }

    #[test]
    fn each_pre_arm_check_refuses_a_takeoff_by_name_and_changes_nothing() {
        let takeoff = NavRequest::Takeoff { altitude: None };
        let (mut core, map) = core_and_map();
        assert!(rejected_check(core.request(&takeoff, &map)).contains("'vehicle state'"));
        core.on_state(&VehicleState { battery: 0.25, ..state(0, 0.0, false) });
        let detail = rejected_check(core.request(&takeoff, &map));
        assert!(detail.contains("'battery'") && detail.contains("0.25"), "{detail}");
        core.on_state(&VehicleState { p_world: [6.0, 0.0, 0.0], ..state(1, 0.0, false) });
        assert!(rejected_check(core.request(&takeoff, &map)).contains("'arena'"));
        assert_eq!(core.mode(), Mode::Idle);
        core.on_state(&at(2, [0.0, 0.0, 0.3]));
        assert!(rejected_check(core.request(&takeoff, &map)).contains("'on the ground'"));
        assert_eq!(core.mode(), Mode::Idle);
        // On the floor at the start is inside the arena.
        core.on_state(&state(3, 0.0, false));
        assert_eq!(core.request(&takeoff, &map), RequestOutcome::Reply(NavReply::Accepted));

        let crate_ = Obstacle::new(
            "crate",
            Shape::Box { half_extents: [0.1; 3] },
            Vec3::new(0.25, 0.0, 0.1),
        );
        let (mut core, map) = core_and_map_with(&[crate_]);
        core.on_state(&state(0, 0.0, false));
        let detail = rejected_check(core.request(&takeoff, &map));
        assert!(detail.contains("'obstacle'") && detail.contains("crate"), "{detail}");
        assert_eq!(core.mode(), Mode::Idle);
    }

    #[test]
    fn a_kill_stops_commanding_and_sends_the_kill_with_the_next_answer() {
        let (mut core, map) = core_and_map();
        loiter_above_the_floor(&mut core, &map);
        assert_eq!(
            core.request(&NavRequest::Kill, &map),
            RequestOutcome::Reply(NavReply::Accepted)
        );
        assert_eq!(core.mode(), Mode::Idle);
        let tick = core.on_state(&at(2, [0.0, 0.0, 3.0]));
        assert_eq!(tick.command, Some(VehicleCommand::Kill));
        assert!(tick.setpoint.is_none(), "no set-point after a kill");
        let tick = core.on_state(&at(3, [0.0, 0.0, 2.9]));
        assert!(tick.command.is_none() && tick.setpoint.is_none(), "sent once");
        // With the vehicle lost there is no link to send it on: said so.
        core.vehicle_lost();
        match core.request(&NavRequest::Kill, &map) {
            RequestOutcome::Reply(NavReply::Rejected { reason, detail }) => {
                assert_eq!(reason, RejectReason::VehicleNotReady);
                assert!(detail.contains("RC kill switch"), "{detail}");
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_low_battery_lands_once_per_flight() {
        let (mut core, map) = core_and_map();
        core.set_failsafe(FailsafeParams { land_battery: 0.25, ..FailsafeParams::default() });
        loiter_above_the_floor(&mut core, &map);
        assert_eq!(core.battery_failsafe(&map), None, "full battery");
        core.on_state(&VehicleState { battery: 0.24, ..at(2, [0.0, 0.0, 3.0]) });
        assert_eq!(core.battery_failsafe(&map), Some(RequestOutcome::Reply(NavReply::Accepted)));
        assert_eq!(core.mode(), Mode::Land);
        let message = core.status(0.0, Health::default()).health.message;
        assert!(message.contains("battery 0.240 below failsafe.land_battery 0.250"), "{message}");
        // Once: landing, and the battery lower still, it does nothing more.
        core.on_state(&VehicleState { battery: 0.2, ..at(3, [0.0, 0.0, 2.9]) });
        assert_eq!(core.battery_failsafe(&map), None);
        assert_eq!(core.mode(), Mode::Land);
    }

    #[test]
    fn a_restarted_air_that_finds_the_vehicle_flying_holds_where_it_is() {
        let (mut core, map) = core_and_map();
        let tick = core.on_state(&at(500, [1.0, 2.0, 1.5]));
        assert_eq!(core.mode(), Mode::Loiter);
        assert!(tick.setpoint.is_some() && tick.command.is_none(), "holds, no arm or takeoff");
        assert_eq!(core.tracker().reference().map(|r| r.p_world), Some(Vec3::new(1.0, 2.0, 1.5)));
        // A takeoff makes no sense now; a land comes down to the floor.
        let takeoff = NavRequest::Takeoff { altitude: None };
        assert!(matches!(
            core.request(&takeoff, &map),
            RequestOutcome::Reply(NavReply::Rejected { .. })
        ));
        assert_eq!(
            core.request(&NavRequest::Land, &map),
            RequestOutcome::Reply(NavReply::Accepted)
        );
        // On the ground, armed or not, the first state changes nothing.
        let (mut core, _) = core_and_map();
        core.on_state(&state(0, 0.0, true));
        assert_eq!(core.mode(), Mode::Idle);
    }

    #[test]
    fn no_reference_leaves_the_geofence() {
        // Found flying outside the arena (blown out): the hold aims inside.
        let (mut core, map) = core_and_map();
        core.set_geofence(Geofence::new(&map.arena(), 0.2));
        let tick = core.on_state(&at(500, [5.5, 2.0, 4.5]));
        assert_eq!(core.mode(), Mode::Loiter);
        assert!(tick.setpoint.is_some());
        let aim = core.tracker().reference().map(|r| r.p_world);
        assert_eq!(aim, Some(Vec3::new(4.8, 2.0, 3.8)));
        assert!(core.geofence_clamps() >= 1);
        assert!(
            core.navigator().last_event().contains("geofence"),
            "{}",
            core.navigator().last_event()
        );
        // Without the fence the hold would aim where the vehicle is.
        let (mut unfenced, _) = core_and_map();
        unfenced.on_state(&at(500, [5.5, 2.0, 4.5]));
        let aim = unfenced.tracker().reference().map(|r| r.p_world);
        assert_eq!(aim, Some(Vec3::new(5.5, 2.0, 4.5)));
        assert_eq!(unfenced.geofence_clamps(), 0);
    }
}
