//! The control thread: every input of the flight core in one queue, taken in
//! arrival order — vehicle states, map edits, tracked obstacles, vehicle
//! events, and (in lockstep) the planner's messages and ground's releases.
//!
//! Each vehicle state is answered with one tracker update, and everything
//! periodic (status, learning diagnostics, robot updates to the planner,
//! expiry of tracked obstacles) runs on the vehicle's clock, not air's. In
//! lockstep the planner's work also runs here, between two states, on
//! counted samples; with `--paced` the answer to every status's state is
//! held until ground releases that status. Together this makes a lockstep
//! run decide the same on any machine (ARCHITECTURE.md, "Deterministic
//! runs").

use super::planner_work::{PathReply, PlannerMsg, PlannerSink, PlannerWork};
use super::sensing_gate::SensingGate;
use super::update_times::UpdateTimes;
use super::vehicle_clock::VehicleClock;
use rrtqx_air::flight::{FlightCore, RequestOutcome};
use rrtqx_air::mapping::{GoalLimit, MapEvent, ObstacleMap};
use rrtqx_air::vehicle::state_gate::{StateGate, Verdict};
use rrtqx_air::vehicle::{VehicleEvent, VehicleInterface};
use rrtqx_common::geometry::Vec3;
use rrtqx_common::link::Publisher;
use rrtqx_common::msg::{
    AttitudeThrust, Health, LearningStatus, LearningWeights, MapEdit, MapSnapshot, NavReply,
    NavStatus, PaceKey, Release, TrackedObstacles, VehicleState,
};
use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, Sender, TryRecvError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// One input of the control thread.
pub enum Input {
    State(VehicleState),
    Edit(MapEdit),
    Tracked(TrackedObstacles),
    Vehicle(VehicleEvent),
    /// Lockstep: a message for the planner, which runs on this thread.
    Planner(PlannerMsg),
    /// Ground is done with a held status (`--paced`).
    Release(Release),
    /// A new vehicle stream (a restarted simulator's `alive/sim` token).
    NewStream,
    /// Lockstep over MAVLink: the stamp of the sim's own view of a step,
    /// put on Zenoh after that step's tracked obstacles ([`SensingGate`]).
    Judged(f64),
}

/// Where planner messages go: its own thread (real time), or the control
/// thread's work between states (lockstep).
pub enum PlannerDriver<S: PlannerSink> {
    Thread(Sender<PlannerMsg>),
    Inline(Box<PlannerWork<S>>),
}

impl<S: PlannerSink> PlannerDriver<S> {
    fn send(&mut self, msg: PlannerMsg, now_s: f64) {
        match self {
            PlannerDriver::Thread(tx) => {
                let _ = tx.send(msg);
            }
            PlannerDriver::Inline(work) => {
                work.handle(msg, now_s);
            }
        }
    }
}

/// Periods on the vehicle's clock (s).
pub struct Periods {
    pub status_s: f64,
    pub learning_s: f64,
    pub weights_s: f64,
    pub robot_s: f64,
    pub expire_s: f64,
    /// Wall time without a state before the vehicle counts as lost.
    pub lost_after: Duration,
}

pub struct Publishers {
    pub status: Publisher<NavStatus>,
    pub map_state: Publisher<MapSnapshot>,
    pub learning: Publisher<LearningStatus>,
    pub weights: Publisher<LearningWeights>,
}

/// `--paced`: how long a held status waits for ground before air stops
/// pacing (ground gone or stuck), on the wall clock.
const HOLD_GIVE_UP: Duration = Duration::from_secs(30);

/// Lockstep over MAVLink: how long a state waits for its step's judge view
/// before the streams are paired again (a lost message), on the wall clock.
const JUDGE_VIEW_GIVE_UP: Duration = Duration::from_secs(5);
/// ... and for the first, while air's Zenoh link to the sim may still be
/// connecting (the sim repeats its first step meanwhile).
const FIRST_JUDGE_VIEW_GIVE_UP: Duration = Duration::from_secs(30);

pub struct Control<S: PlannerSink> {
    pub core: Arc<Mutex<FlightCore>>,
    pub map: Arc<Mutex<ObstacleMap>>,
    pub planner: PlannerDriver<S>,
    pub vehicle: Box<dyn VehicleInterface>,
    pub clock: VehicleClock,
    pub publishers: Publishers,
    pub periods: Periods,
    pub vehicle_link: Arc<AtomicBool>,
    pub ground_alive: Arc<AtomicBool>,
    /// Hold statuses until ground releases them.
    pub paced: bool,
    /// Ground's last release and the key of the status it released: which
    /// status is held next (`None`: every one).
    last_release: Option<(Release, PaceKey)>,
    /// Bumped by every map change; `map/state` goes out when it moved.
    map_version: u64,
    published_map_version: u64,
    last_setpoint: Option<AttitudeThrust>,
    last_state_wall: Instant,
    quiet_status: Instant,
    last: Last,
    epoch: Instant,
    pending_tracked: Vec<TrackedObstacles>,
    deferred: VecDeque<VehicleState>,
    /// The last state's stamp (lockstep: a re-sent state is answered again).
    last_stamp: Option<f64>,
    /// Every state passes it before the flight core.
    pub gate: StateGate,
    /// The low-battery failsafe's landing spot while the planner plans to
    /// it, the planner's answer to come, and what limited the margin before
    /// (put back when the spot is refused).
    failsafe_goal: Option<(Vec3, Receiver<PathReply>, GoalLimit)>,
    pub update_times: UpdateTimes,
    /// Where the wall time of the states went.
    pub wall: WallSplit,
    /// The oldest tracked-obstacle message applied (vehicle-clock s from its
    /// sensing to the state it was applied at; the map carries it forward).
    pub tracked_age_max_s: f64,
    /// Lockstep over MAVLink: each state waits for its step's tracked
    /// obstacles (`None`: the states and the obstacles share one link).
    pub sensing: Option<SensingGate>,
}

/// Where the control thread's wall time went, summed over the states:
/// up to the answer, after it (planner work in lockstep, telemetry), held
/// for ground's release (`--paced`), and the rest waiting for a state.
#[derive(Clone, Copy, Debug, Default)]
pub struct WallSplit {
    pub states: u64,
    pub to_answer_s: f64,
    pub after_answer_s: f64,
    pub held_s: f64,
    /// Statuses held (`--paced`).
    pub holds: u64,
    /// The longest hold (s).
    pub longest_hold_s: f64,
}

/// When each periodic action last ran (vehicle clock).
struct Last {
    status: f64,
    status_wall_s: f64,
    learning: f64,
    weights: f64,
    robot: f64,
    expire: f64,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// Has `period` passed since `last` (and then restart it at `now`)?
fn due(last: &mut f64, now: f64, period: f64) -> bool {
    if now - *last >= period - 1e-9 {
        *last = now;
        true
    } else {
        false
    }
}

impl<S: PlannerSink> Control<S> {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        core: Arc<Mutex<FlightCore>>,
        map: Arc<Mutex<ObstacleMap>>,
        planner: PlannerDriver<S>,
        vehicle: Box<dyn VehicleInterface>,
        clock: VehicleClock,
        publishers: Publishers,
        periods: Periods,
        ground_alive: Arc<AtomicBool>,
        paced: bool,
    ) -> Self {
        let never = f64::NEG_INFINITY;
        Control {
            core,
            map,
            planner,
            vehicle,
            clock,
            publishers,
            periods,
            vehicle_link: Arc::new(AtomicBool::new(false)),
            ground_alive,
            paced,
            last_release: None,
            map_version: 1,
            published_map_version: 0,
            last_setpoint: None,
            last_state_wall: Instant::now(),
            quiet_status: Instant::now(),
            last: Last {
                status: never,
                status_wall_s: never,
                learning: never,
                weights: never,
                robot: never,
                expire: never,
            },
            pending_tracked: Vec::new(),
            deferred: VecDeque::new(),
            failsafe_goal: None,
            last_stamp: None,
            gate: StateGate::default(),
            update_times: UpdateTimes::new(),
            wall: WallSplit::default(),
            tracked_age_max_s: 0.0,
            sensing: None,
            epoch: Instant::now(),
        }
    }

    /// Run until `stop` or until every input sender is gone.
    pub fn run(&mut self, rx: &Receiver<Input>, stop: &AtomicBool) {
        while !stop.load(Ordering::SeqCst) {
            let input = match self.deferred.pop_front() {
                Some(s) => Input::State(s),
                None => match rx.recv_timeout(Duration::from_millis(100)) {
                    Ok(i) => i,
                    Err(RecvTimeoutError::Timeout) => {
                        self.on_quiet();
                        continue;
                    }
                    Err(RecvTimeoutError::Disconnected) => return,
                },
            };
            match input {
                Input::State(s) => self.on_state(s, rx, stop),
                other => self.on_input(other),
            }
            if self.last_state_wall.elapsed() >= self.periods.lost_after {
                self.on_quiet();
            }
        }
    }

    fn lockstep(&self) -> bool {
        matches!(self.planner, PlannerDriver::Inline(_))
    }

    fn now_s(&self) -> f64 {
        self.clock.now_s()
    }

    /// Everything but a state.
    fn on_input(&mut self, input: Input) {
        let now_s = self.now_s();
        match input {
            Input::State(_) => unreachable!("states are taken by on_state"),
            Input::Edit(edit) => {
                let result = lock(&self.map).apply_edit(&edit, now_s);
                match result {
                    Ok(events) => {
                        tracing::info!(?edit, "map edit");
                        self.send_events(events);
                    }
                    Err(why) => tracing::warn!(%why, "map edit refused"),
                }
            }
            Input::Tracked(t) => self.pending_tracked.push(t),
            Input::Vehicle(event) => {
                tracing::warn!(?event, "vehicle event");
                if lock(&self.core).on_vehicle_event(&event) {
                    self.vehicle_link.store(false, Ordering::SeqCst);
                }
                self.planner.send(PlannerMsg::Stop, now_s);
            }
            Input::Planner(msg) => self.planner.send(msg, now_s),
            Input::Release(_) => {} // not holding: a late or repeated release
            Input::NewStream => {
                tracing::info!("a new vehicle stream: the plausibility gate starts over");
                self.gate.reset();
                self.last_stamp = None;
                if let Some(g) = &mut self.sensing {
                    g.reset();
                }
            }
            Input::Judged(stamp_s) => {
                if let Some(g) = &mut self.sensing {
                    g.on_judged(stamp_s);
                }
            }
        }
    }

    fn send_events(&mut self, events: Vec<MapEvent>) {
        if events.is_empty() {
            return;
        }
        self.map_version += 1;
        let now_s = self.now_s();
        for ev in events {
            self.planner.send(PlannerMsg::Event(ev), now_s);
        }
    }

    /// No state for a while: the vehicle may be lost; status keeps going.
    fn on_quiet(&mut self) {
        if self.last_state_wall.elapsed() < self.periods.lost_after {
            return;
        }
        if self.vehicle_link.swap(false, Ordering::SeqCst) {
            tracing::warn!(
                "vehicle lost: no state for {:?}, stopped commanding",
                self.periods.lost_after
            );
            lock(&self.core).vehicle_lost();
            self.planner.send(PlannerMsg::Stop, self.now_s());
        }
        // No vehicle: say so at the status rate, on the wall clock.
        if self.quiet_status.elapsed().as_secs_f64() >= self.periods.status_s {
            self.quiet_status = Instant::now();
            self.publish_status(self.now_s());
        }
    }

    fn on_state(&mut self, s: VehicleState, rx: &Receiver<Input>, stop: &AtomicBool) {
        if self.lockstep() && self.last_stamp.is_some_and(|t| s.stamp_s <= t) {
            // The same state again (a lockstep sim re-sends when an answer
            // seems lost, or repeats its first state until answered):
            // answer it again, learn nothing twice.
            return self.answer_again(&s);
        }
        if self.sensing.as_mut().is_some_and(|g| g.on_state(s.stamp_s)) {
            self.wait_for_judge_view(s.stamp_s, rx, stop);
        }
        match self.gate.check(&s) {
            Verdict::Accept => {}
            // A duplicate (a lossy link): flown on once already.
            Verdict::Again => return,
            Verdict::Reject(why) => {
                let n =
                    self.gate.rejected().iter().find(|(f, _)| *f == why.field()).map_or(0, |r| r.1);
                if n.is_power_of_two() {
                    tracing::warn!(
                        field = why.field(),
                        count = n,
                        "implausible vehicle state dropped: {why}"
                    );
                }
                return;
            }
        }
        self.last_stamp = Some(s.stamp_s);
        self.clock.set(s.stamp_s);
        self.last_state_wall = Instant::now();
        let entered = self.last_state_wall;
        self.vehicle_link.store(true, Ordering::SeqCst);
        let now_s = s.stamp_s;
        // Tracked obstacles sensed before this state (by their stamp, so
        // the order of two Zenoh keys cannot change what a run decides).
        let (ready, later): (Vec<_>, Vec<_>) =
            std::mem::take(&mut self.pending_tracked).into_iter().partition(|t| t.stamp_s < now_s);
        self.pending_tracked = later;
        for t in ready {
            self.tracked_age_max_s = self.tracked_age_max_s.max(now_s - t.stamp_s);
            let events = lock(&self.map).on_tracked(&t, now_s);
            self.send_events(events);
        }

        let started = Instant::now();
        let tick = lock(&self.core).on_state(&s);
        self.update_times.push(started.elapsed().as_secs_f64() * 1e6);
        self.last_setpoint = tick.setpoint.clone();
        // Lockstep: status on the vehicle's clock (ground paces by it). Real
        // time: on the wall clock, so a vehicle whose clock stands still (a
        // lockstep sim not yet started) is still reported.
        let status_due = if self.lockstep() {
            due(&mut self.last.status, now_s, self.periods.status_s)
        } else {
            let wall_s = self.epoch.elapsed().as_secs_f64();
            due(&mut self.last.status_wall_s, wall_s, self.periods.status_s)
        };
        // Paced, a status's state is answered after the status went out:
        // held, if ground's last release asks for this status.
        let may_hold = self.paced && status_due;
        let mut answered = None;
        if !may_hold {
            self.answer(&tick, &s);
            answered = Some(Instant::now());
        }

        // Lock order everywhere: the map, then the core.
        let (grown, replan_from, battery, goal_before) = {
            let mut map = lock(&self.map);
            let mut core = lock(&self.core);
            let mut grown = core.follow_deviation(&tick, &mut map);
            let battery = core.battery_failsafe(&map);
            let mut goal_before = GoalLimit::default();
            if let Some(RequestOutcome::Plan { goal, .. }) = &battery {
                // The landing spot's tree is built with the map's margin and
                // the spot's caps; a growth under the old goal's limit is void.
                goal_before = map.set_goal(Some(*goal));
                grown = None;
            }
            core.resolve_settled(&map);
            (grown, core.take_replan_from(), battery, goal_before)
        };
        if let Some(p) = replan_from {
            self.planner.send(PlannerMsg::ReplanFrom(p), now_s);
        }
        if let Some(outcome) = battery {
            tracing::warn!(?outcome, "low battery: landing");
            if let RequestOutcome::Plan { start, goal } = outcome {
                let (reply, rx) = std::sync::mpsc::sync_channel(1);
                self.planner.send(PlannerMsg::NewGoal { start, goal, reply }, now_s);
                self.failsafe_goal = Some((goal, rx, goal_before));
            }
        }
        self.poll_failsafe_goal(now_s);
        if let Some(ev) = grown {
            tracing::info!(?ev, "kinodynamic margin grew");
            self.send_events(vec![ev]);
        }
        if let Some((p, _, _)) = tick.flown_edge {
            if due(&mut self.last.robot, now_s, self.periods.robot_s) {
                self.planner.send(PlannerMsg::Robot(p), now_s);
            }
        }
        if tick.navigation_ended {
            self.planner.send(PlannerMsg::Stop, now_s);
        }
        if due(&mut self.last.expire, now_s, self.periods.expire_s) {
            let events = lock(&self.map).expire_tracked(now_s);
            self.send_events(events);
        }
        if let PlannerDriver::Inline(work) = &mut self.planner {
            work.work(now_s, Instant::now());
        }
        if due(&mut self.last.learning, now_s, self.periods.learning_s) {
            let learning = lock(&self.core).learning_status();
            if let Some(mut l) = learning {
                (l.update_us_p50, l.update_us_p99) = self.update_times.percentiles();
                let _ = self.publishers.learning.put(&l);
            }
        }
        if due(&mut self.last.weights, now_s, self.periods.weights_s) {
            let weights = lock(&self.core).learning_weights();
            if let Some(w) = weights {
                let _ = self.publishers.weights.put(&w);
            }
        }
        let status = status_due.then(|| self.publish_status(now_s));
        let end = Instant::now();
        if may_hold {
            let held = status.filter(|st| {
                self.last_release.as_ref().is_none_or(|(release, key)| release.holds(key, st))
            });
            if let Some(held) = held {
                self.hold(&held, rx, stop);
                let held_s = end.elapsed().as_secs_f64();
                self.wall.held_s += held_s;
                self.wall.holds += 1;
                self.wall.longest_hold_s = self.wall.longest_hold_s.max(held_s);
            }
            self.answer(&tick, &s);
        }
        let answered = answered.unwrap_or(end);
        self.wall.states += 1;
        self.wall.to_answer_s += (answered - entered).as_secs_f64();
        self.wall.after_answer_s += (end - answered).as_secs_f64();
    }

    /// The command first, then the set-point that answers the state: a
    /// lockstep sim steps on the set-point and must already hold the
    /// command (same priority, in order).
    fn answer(&mut self, tick: &rrtqx_air::flight::Tick, state: &VehicleState) {
        if let Some(cmd) = tick.command {
            tracing::info!(?cmd, "vehicle command");
            if let Err(e) = self.vehicle.send_command(cmd) {
                tracing::warn!(error = %e, "vehicle command not sent");
            }
        }
        let sent = match &tick.setpoint {
            Some(sp) => self.vehicle.send_setpoint(sp),
            // A lockstep simulator waits for an answer to every state.
            None if self.lockstep() => self.vehicle.answer_idle(state),
            None => Ok(()),
        };
        if let Err(e) = sent {
            tracing::warn!(error = %e, "set-point not sent");
        }
    }

    fn answer_again(&mut self, s: &VehicleState) {
        let _ = match &self.last_setpoint {
            Some(sp) => self.vehicle.send_setpoint(sp),
            None => self.vehicle.answer_idle(s),
        };
    }

    /// The path to the failsafe's landing spot, once the planner answered.
    fn poll_failsafe_goal(&mut self, now_s: f64) {
        let Some((goal, rx, goal_before)) = &self.failsafe_goal else { return };
        let path = match rx.try_recv() {
            Ok(path) => path,
            Err(TryRecvError::Empty) => return,
            Err(TryRecvError::Disconnected) => Err("the planner is gone".into()),
        };
        let planned = path.is_ok();
        let reply = lock(&self.core).commit_goto(*goal, path);
        if reply != NavReply::Accepted {
            lock(&self.map).restore_goal(*goal_before);
            if planned {
                // The planner holds the refused goal's tree: drop it.
                self.planner.send(PlannerMsg::Stop, now_s);
            }
        }
        tracing::info!(?reply, "low battery: path to the landing spot");
        self.failsafe_goal = None;
    }

    fn publish_status(&mut self, now_s: f64) -> NavStatus {
        let health = Health {
            vehicle_link: self.vehicle_link.load(Ordering::SeqCst),
            ground_link: self.ground_alive.load(Ordering::SeqCst),
            ..Default::default()
        };
        let status = lock(&self.core).status(now_s, health);
        let _ = self.publishers.status.put(&status);
        if self.map_version != self.published_map_version {
            self.published_map_version = self.map_version;
            let snapshot = lock(&self.map).snapshot(now_s);
            let _ = self.publishers.map_state.put(&snapshot);
        }
        status
    }

    /// Lockstep over MAVLink: take the other inputs until the judge view of
    /// the state stamped `stamp_s` is in, so its tracked obstacles are too.
    fn wait_for_judge_view(&mut self, stamp_s: f64, rx: &Receiver<Input>, stop: &AtomicBool) {
        let began = Instant::now();
        while self.sensing.as_ref().is_some_and(SensingGate::behind) {
            if stop.load(Ordering::SeqCst) {
                return;
            }
            let patience = if self.sensing.as_ref().is_some_and(SensingGate::has_views) {
                JUDGE_VIEW_GIVE_UP
            } else {
                FIRST_JUDGE_VIEW_GIVE_UP
            };
            if began.elapsed() > patience {
                let for_good = self.sensing.as_mut().is_some_and(SensingGate::give_up);
                tracing::warn!(
                    for_good,
                    "the simulator's view of this step did not come in {patience:?}: \
                     flown without waiting for its tracked obstacles"
                );
                return;
            }
            match rx.recv_timeout(Duration::from_millis(100)) {
                // A re-send of this state is answered once, below.
                Ok(Input::State(s)) if s.stamp_s > stamp_s => self.deferred.push_back(s),
                Ok(Input::State(_)) => {}
                Ok(other) => self.on_input(other),
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => return,
            }
        }
        if let Some(g) = &mut self.sensing {
            g.in_step();
        }
    }

    /// `--paced`: take ground's requests until it releases the `held`
    /// status. A release of an older status asks for this one again (ground
    /// started after it went out).
    fn hold(&mut self, held: &NavStatus, rx: &Receiver<Input>, stop: &AtomicBool) {
        let now_s = held.stamp_s;
        // The key of the status ground last heard: said again, it is
        // computed afresh.
        let mut held_key = held.pace_key();
        let began = Instant::now();
        while !stop.load(Ordering::SeqCst) {
            if began.elapsed() > HOLD_GIVE_UP {
                tracing::warn!("no release from ground for {HOLD_GIVE_UP:?}: no longer paced");
                self.paced = false;
                return;
            }
            match rx.recv_timeout(Duration::from_millis(100)) {
                Ok(Input::Release(r)) if r.stamp_s >= now_s => {
                    self.last_release = Some((r, held_key));
                    return;
                }
                Ok(Input::Release(_)) => held_key = self.publish_status(now_s).pace_key(),
                Ok(Input::State(s)) => {
                    if s.stamp_s > now_s {
                        self.deferred.push_back(s);
                    }
                }
                Ok(other) => self.on_input(other),
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => return,
            }
        }
    }
}
