//! Runs a scenario's script against a live vehicle: steps in order (each
//! when the previous completes), `at_s` steps at their sim time, and the
//! run's outcome, flight time and flown path length.
//!
//! Completion rules (DESIGN.md §5): takeoff when Loiter is entered, goto when
//! the goal is reached (or rejected), land at touchdown (Idle), a map step
//! at once, wait after its sim-time seconds.
//!
//! Paced (lockstep runs, air started with `--paced`): the script looks at
//! every status air publishes, which air holds — the vehicle's clock stands
//! still — until the script has acted on it and released it on `pace`. So
//! each step lands between the same two vehicle states on any machine.
//! Unpaced, it polls the latest status every 20 ms of wall time.

use crate::commands::ask;
use crate::traffic::Traffic;
use rrtqx_common::geometry::{Obstacle, Vec3};
use rrtqx_common::link::{Link, LinkError, Publisher, Qos, Subscription};
use rrtqx_common::msg::{
    LearningStatus, MapEdit, Mode, NavReply, NavRequest, NavStatus, Plan, RejectReason, Release,
    VehicleState,
};
use rrtqx_common::scenario::{Command, Scenario, Step};
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// What the vehicle and the navigator last said, and the flown distance.
#[derive(Default)]
pub struct Observed {
    pub status: Option<NavStatus>,
    pub state: Option<VehicleState>,
    pub path_length_m: f64,
    pub max_speed_mps: f64,
    /// `replan_ms` of every plan after the first of each goal: repairs in
    /// flight, as air measured them on the vehicle's clock.
    pub repairs_ms: Vec<f64>,
    /// The planner's compute for each of those repairs (µs, wall clock).
    pub repairs_compute_us: Vec<f64>,
    /// This vehicle's traffic, by the vehicle's clock.
    pub traffic: Traffic,
    /// The last learning telemetry (tracking figures, update times).
    pub learning: Option<LearningStatus>,
}

pub struct Monitor {
    pub observed: Arc<Mutex<Observed>>,
    /// Rung (under `observed`'s lock) on every status: a paced script wakes
    /// on it instead of polling.
    status_bell: Arc<Condvar>,
    _subs: [Subscription; 5],
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl Monitor {
    pub fn new(link: &Link) -> Result<Monitor, LinkError> {
        let observed = Arc::new(Mutex::new(Observed::default()));
        let status_bell = Arc::new(Condvar::new());
        let (o, bell) = (observed.clone(), status_bell.clone());
        let status = link.subscribe::<NavStatus, _>(&link.keys().status(), move |s| {
            lock(&o).status = Some(s);
            bell.notify_all();
        })?;
        let o = observed.clone();
        let state = link.subscribe::<VehicleState, _>(&link.keys().vehicle_state(), move |s| {
            let mut o = lock(&o);
            if let Some(prev) = &o.state {
                if s.armed && !s.landed {
                    let d = (Vec3::from(s.p_world) - Vec3::from(prev.p_world)).norm();
                    o.path_length_m += d;
                }
            }
            o.max_speed_mps = o.max_speed_mps.max(Vec3::from(s.v_world).norm());
            o.state = Some(s);
        })?;
        let o = observed.clone();
        let last_goal = Mutex::new(None::<[f64; 3]>);
        let plan = link.subscribe::<Plan, _>(&link.keys().plan(), move |p| {
            let mut goal = lock(&last_goal);
            if *goal == Some(p.goal) {
                let mut o = lock(&o);
                o.repairs_ms.push(p.replan_ms);
                o.repairs_compute_us.push(p.compute_us);
            }
            *goal = Some(p.goal);
        })?;
        let o = observed.clone();
        let traffic = link.subscribe_raw(&link.keys().all(), move |key, payload| {
            let stamp_s = rrtqx_common::msg::stamp_of(payload);
            lock(&o).traffic.on_payload(key, payload, stamp_s);
        })?;
        let o = observed.clone();
        let learning = link.subscribe::<LearningStatus, _>(&link.keys().learning(), move |l| {
            lock(&o).learning = Some(l);
        })?;
        Ok(Monitor { observed, status_bell, _subs: [status, state, plan, traffic, learning] })
    }
    pub fn sim_time(&self) -> Option<f64> {
        lock(&self.observed).state.as_ref().map(|s| s.stamp_s)
    }
    pub fn status(&self) -> Option<NavStatus> {
        lock(&self.observed).status.clone()
    }
    /// The latest status when it is stamped after `after_s` (any status
    /// when `None`), waiting for one at most `timeout`.
    fn status_after(&self, after_s: Option<f64>, timeout: Duration) -> Option<NavStatus> {
        let newer =
            |o: &Observed| o.status.clone().filter(|s| after_s.is_none_or(|r| s.stamp_s > r));
        let o = lock(&self.observed);
        if let Some(s) = newer(&o) {
            return Some(s);
        }
        let (o, _) = self.status_bell.wait_timeout(o, timeout).unwrap_or_else(|p| p.into_inner());
        newer(&o)
    }
    /// A script starts at its first status, stamped `t0_s`: count traffic
    /// stamped after it (what start-up took, on a busy machine or a quiet
    /// one, does not count), and the flown path and top speed from zero (a
    /// soak flies many scripts on one monitor).
    pub fn start_script(&self, t0_s: f64) {
        let mut o = lock(&self.observed);
        o.traffic.restart(t0_s);
        o.path_length_m = 0.0;
        o.max_speed_mps = 0.0;
    }
}

/// How a run ended.
#[derive(Clone, Debug, PartialEq)]
pub struct RunResult {
    /// reached | rejected | blocked | landed | timeout | aborted | lost
    pub outcome: String,
    pub sim_time_s: f64,
    pub flight_time_s: Option<f64>,
    pub path_length_m: f64,
    /// Distance to the goal when the last goto counted as reached.
    pub goal_error_m: Option<f64>,
    /// Refused steps: (index in the scenario's [[step]] list, reason).
    pub rejections: Vec<(usize, RejectReason)>,
    /// Steps that went against the script: refused without
    /// `expect_rejected` (or with another reason), or expected to be
    /// refused and accepted.
    pub unexpected: Vec<String>,
    pub events: Vec<String>,
}

/// A step with its index in the scenario's [[step]] list.
type NumberedStep<'a> = (usize, &'a Step);

enum Progress {
    Start,
    Waiting { since_sim: f64 },
}

/// How the script meets air's statuses.
enum Pace {
    /// The latest status, every 20 ms of wall time.
    Poll,
    /// Every status, held by air until released.
    Held { release: Publisher<Release>, released: Option<f64> },
}

impl Pace {
    /// The next status to act on, or `None` when `stop` is raised or the
    /// wall-clock `limit` passes first. (Ground's set-up makes sure air's
    /// first held status was heard.)
    fn next(&mut self, monitor: &Monitor, stop: &AtomicBool, limit: Instant) -> Option<NavStatus> {
        match self {
            Pace::Poll => {
                std::thread::sleep(Duration::from_millis(20));
                monitor.status()
            }
            Pace::Held { released, .. } => loop {
                if stop.load(Ordering::SeqCst) || Instant::now() > limit {
                    return None;
                }
                // Woken by the status itself: the vehicle's clock stands
                // still until we release it, so every µs here is the run's.
                if let Some(s) = monitor.status_after(*released, Duration::from_millis(20)) {
                    return Some(s);
                }
            },
        }
    }

    /// Done with `status`: let the vehicle's clock go on.
    fn done(&mut self, status: Option<&NavStatus>) {
        if let (Pace::Held { release, released }, Some(s)) = (self, status) {
            *released = Some(s.stamp_s);
            if let Err(e) = release.put(&Release { stamp_s: s.stamp_s }) {
                tracing::warn!(error = %e, "could not release the held status");
            }
        }
    }
}

/// How the script judges its steps.
#[derive(Debug, Clone, Copy)]
pub struct Judge {
    /// The script ends after this much sim time (plus a margin).
    pub within_s: f64,
    /// A goto is done only with the vehicle this close to its goal (air's
    /// navigator tolerance).
    pub goal_tolerance_m: f64,
}

/// Run the script until it ends, the judge's `within_s` of sim time passes
/// (plus a margin), or `stop` is raised. `paced`: air holds every status
/// for us.
pub fn run(
    link: &Link,
    monitor: &Monitor,
    scenario: &Scenario,
    judge: Judge,
    paced: bool,
    stop: &AtomicBool,
) -> RunResult {
    let edits: Publisher<MapEdit> = match link.publisher(&link.keys().map_edit(), Qos::Command) {
        Ok(p) => p,
        Err(e) => return failed(format!("map edit publisher: {e}")),
    };
    let mut pace = if paced {
        // Same priority as the map edits: an edit always reaches air
        // before the release that follows it.
        match link.publisher(&link.keys().pace(), Qos::Command) {
            Ok(release) => Pace::Held { release, released: None },
            Err(e) => return failed(format!("pace publisher: {e}")),
        }
    } else {
        Pace::Poll
    };
    let mut known: BTreeMap<String, Obstacle> =
        scenario.obstacles.iter().map(|o| (o.id.clone(), o.clone())).collect();
    let (timed, ordered): (Vec<NumberedStep>, Vec<NumberedStep>) =
        scenario.steps.iter().enumerate().partition(|(_, s)| s.at_s.is_some());
    let mut rejections = Vec::new();
    let mut unexpected = Vec::new();
    let mut timed_done = vec![false; timed.len()];
    let mut events = Vec::new();
    let mut outcome: Option<String> = None;
    let mut flight_start: Option<f64> = None;
    let mut flight_end: Option<f64> = None;
    let wall_limit = Instant::now() + Duration::from_secs_f64(judge.within_s * 3.0 + 30.0);
    let mut status = pace.next(monitor, stop, wall_limit);
    // Paced, the vehicle's clock is the status's; unpaced, the last state's.
    let clock = |status: Option<&NavStatus>| {
        if paced {
            status.map(|s| s.stamp_s)
        } else {
            monitor.sim_time()
        }
    };
    let t0 = clock(status.as_ref()).unwrap_or(0.0);
    monitor.start_script(t0);
    let mut index = 0;
    let mut progress = Progress::Start;
    let mut blocked_since: Option<f64> = None;
    let mut goal_error_m: Option<f64> = None;
    let mut first = true;
    loop {
        if !first {
            pace.done(status.as_ref());
            status = pace.next(monitor, stop, wall_limit).or(status.take());
        }
        first = false;
        if stop.load(Ordering::SeqCst) {
            outcome = Some("aborted".into());
            break;
        }
        let now = clock(status.as_ref()).unwrap_or(t0);
        let elapsed = now - t0;
        if elapsed > judge.within_s + 5.0 || Instant::now() > wall_limit {
            if outcome.is_none() || index < ordered.len() {
                outcome = Some(if blocked_since.is_some() { "blocked" } else { "timeout" }.into());
            }
            break;
        }
        if status.as_ref().is_some_and(|s| s.health.vehicle_lost) {
            outcome = Some("lost".into());
            break;
        }
        blocked_since = match (status.as_ref().is_some_and(|s| s.health.blocked), blocked_since) {
            (true, None) => Some(now),
            (true, b) => b,
            (false, _) => None,
        };
        for (i, (_, step)) in timed.iter().enumerate() {
            if !timed_done[i] && elapsed >= step.at_s.unwrap_or(0.0) {
                timed_done[i] = true;
                events.push(format!(
                    "{elapsed:7.2} s  {} (at {:.1} s)",
                    step.command.name(),
                    step.at_s.unwrap_or(0.0)
                ));
                if let Err(e) = fire(link, &edits, &mut known, &step.command) {
                    events.push(format!("{elapsed:7.2} s  {} failed: {e}", step.command.name()));
                }
            }
        }
        if index >= ordered.len() {
            break;
        }
        let (step_index, step) = ordered[index];
        let command = &step.command;
        match progress {
            Progress::Start => {
                events.push(format!("{elapsed:7.2} s  {}", describe(command)));
                match fire(link, &edits, &mut known, command) {
                    Ok(Some(NavReply::Rejected { reason, detail })) => {
                        events.push(format!(
                            "{elapsed:7.2} s  rejected: {}: {detail}",
                            reason.as_str()
                        ));
                        rejections.push((step_index, reason));
                        if step.expect_rejected != Some(reason) {
                            unexpected.push(format!(
                                "step {step_index} ({}) was refused: {}",
                                command.name(),
                                reason.snake()
                            ));
                        }
                        outcome = Some("rejected".into());
                        index += 1;
                        continue;
                    }
                    Ok(_) if step.expect_rejected.is_some() => {
                        unexpected.push(format!(
                            "step {step_index} ({}) was accepted, expected refused as {}",
                            command.name(),
                            step.expect_rejected.map_or("", |r| r.snake())
                        ));
                        progress = Progress::Waiting { since_sim: now };
                    }
                    Ok(_) => {
                        if matches!(command, Command::Takeoff { .. }) {
                            flight_start.get_or_insert(now);
                        }
                        progress = Progress::Waiting { since_sim: now };
                    }
                    Err(e) => {
                        events.push(format!("{elapsed:7.2} s  failed: {e}"));
                        outcome = Some("error".into());
                        break;
                    }
                }
            }
            Progress::Waiting { since_sim } => {
                let mode = status.as_ref().map(|s| s.mode);
                let done = match command {
                    Command::Takeoff { .. } => mode == Some(Mode::Loiter),
                    Command::Goto { position } => {
                        let at_goal = status.as_ref().is_some_and(|s| {
                            (Vec3::from(s.position) - position).norm() <= judge.goal_tolerance_m
                                && s.goal.is_none()
                        });
                        mode == Some(Mode::Loiter) && at_goal
                    }
                    // Landed means disarmed on the ground: a disarm the
                    // vehicle refuses sends air back to land.
                    Command::Land => {
                        mode == Some(Mode::Idle) && status.as_ref().is_some_and(|s| !s.health.armed)
                    }
                    Command::Wait { seconds } => now - since_sim >= *seconds,
                    _ => true,
                };
                if done {
                    match command {
                        Command::Goto { position } => {
                            outcome = Some("reached".into());
                            goal_error_m =
                                status.as_ref().map(|s| (Vec3::from(s.position) - position).norm());
                        }
                        Command::Land => {
                            outcome = Some("landed".into());
                            flight_end = Some(now);
                        }
                        _ => {}
                    }
                    events.push(format!("{elapsed:7.2} s  {} done", command.name()));
                    index += 1;
                    progress = Progress::Start;
                }
            }
        }
    }
    let end = clock(status.as_ref()).unwrap_or(t0);
    let o = lock(&monitor.observed);
    RunResult {
        outcome: outcome.unwrap_or_else(|| "done".into()),
        sim_time_s: end - t0,
        flight_time_s: flight_start.map(|s| flight_end.unwrap_or(end) - s),
        path_length_m: o.path_length_m,
        goal_error_m,
        rejections,
        unexpected,
        events,
    }
}

fn failed(why: String) -> RunResult {
    RunResult {
        outcome: "error".into(),
        sim_time_s: 0.0,
        flight_time_s: None,
        path_length_m: 0.0,
        goal_error_m: None,
        rejections: Vec::new(),
        unexpected: Vec::new(),
        events: vec![why],
    }
}

fn describe(c: &Command) -> String {
    match c {
        Command::Takeoff { altitude } => format!("takeoff to {altitude:.2} m"),
        Command::Goto { position: p } => format!("goto ({:.2}, {:.2}, {:.2})", p.x, p.y, p.z),
        Command::MapAdd { obstacle } => {
            format!("map-add {} ({})", obstacle.id, obstacle.shape.kind())
        }
        Command::MapRemove { id } => format!("map-remove {id}"),
        Command::MapMove { id, center: c } => {
            format!("map-move {id} to ({:.2}, {:.2}, {:.2})", c.x, c.y, c.z)
        }
        Command::Wait { seconds } => format!("wait {seconds:.1} s"),
        other => other.name().to_string(),
    }
}

/// Send one command: nav requests get their reply, map edits none.
fn fire(
    link: &Link,
    edits: &Publisher<MapEdit>,
    known: &mut BTreeMap<String, Obstacle>,
    command: &Command,
) -> Result<Option<NavReply>, String> {
    let timeout = Duration::from_secs(5);
    let nav = |req: NavRequest| ask(link, &req, timeout).map(Some).map_err(|e| e.to_string());
    match command {
        Command::Takeoff { altitude } => nav(NavRequest::Takeoff { altitude: Some(*altitude) }),
        Command::Goto { position } => nav(NavRequest::Goto { position: (*position).into() }),
        Command::Loiter => nav(NavRequest::Loiter),
        Command::Land => nav(NavRequest::Land),
        Command::Wait { .. } => Ok(None),
        Command::MapAdd { obstacle } => {
            known.insert(obstacle.id.clone(), obstacle.clone());
            edits.put(&MapEdit::Upsert(obstacle.clone())).map(|_| None).map_err(|e| e.to_string())
        }
        Command::MapRemove { id } => {
            known.remove(id);
            edits.put(&MapEdit::Remove { id: id.clone() }).map(|_| None).map_err(|e| e.to_string())
        }
        Command::MapMove { id, center } => {
            let o = known.get_mut(id).ok_or_else(|| format!("no obstacle '{id}' to move"))?;
            o.center = (*center).into();
            edits.put(&MapEdit::Upsert(o.clone())).map(|_| None).map_err(|e| e.to_string())
        }
    }
}
