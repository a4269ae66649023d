//! Runs a scenario's script against a live vehicle: steps in order (each
//! when the previous completes), `at_s` steps at their sim time, and the
//! run's outcome, flight time and flown path length.
//!
//! Completion rules (DESIGN.md §5): takeoff when Loiter is entered, goto when
//! the goal is reached (or rejected), land at touchdown (Idle), a map step
//! at once, wait after its sim-time seconds.
//!
//! Paced (lockstep runs, air started with `--paced`): the script looks at
//! the statuses air holds — the vehicle's clock stands still — until the
//! script has acted on one and released it on `pace`. So each step lands
//! between the same two vehicle states on any machine. Each release says
//! which status to hold next: the first whose discrete part (mode, goal,
//! flags) changes, or the first at the script's next deadline on the
//! vehicle's clock — every status only while a step needs each one (a goal
//! reached but not yet within tolerance, the step after a finished one).
//! Unpaced, it polls the latest status every 20 ms of wall time.

use crate::commands::ask;
use crate::flown_path::FlownPath;
use crate::traffic::Traffic;
use rrtqx_common::geometry::{Obstacle, Vec3};
use rrtqx_common::link::{Link, LinkError, Publisher, Qos, Subscription};
use rrtqx_common::msg::{
    LearningStatus, MapEdit, Mode, NavReply, NavRequest, NavStatus, PaceKey, Plan, RejectReason,
    Release, VehicleState,
};
use rrtqx_common::scenario::{Command, Outcome, Scenario, Step};
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// What the vehicle and the navigator last said, and the flown distance.
#[derive(Default)]
pub struct Observed {
    pub status: Option<NavStatus>,
    pub state: Option<VehicleState>,
    pub path: FlownPath,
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
            let step_m = match &o.state {
                Some(prev) if s.armed && !s.landed => {
                    (Vec3::from(s.p_world) - Vec3::from(prev.p_world)).norm()
                }
                _ => 0.0,
            };
            o.path.push(s.stamp_s, step_m);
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
    /// The latest status when `wanted` takes it, waiting for one at most
    /// `timeout`.
    fn status_where(
        &self,
        wanted: impl Fn(&NavStatus) -> bool,
        timeout: Duration,
    ) -> Option<NavStatus> {
        let take = |o: &Observed| o.status.clone().filter(&wanted);
        let o = lock(&self.observed);
        if let Some(s) = take(&o) {
            return Some(s);
        }
        let (o, _) = self.status_bell.wait_timeout(o, timeout).unwrap_or_else(|p| p.into_inner());
        take(&o)
    }
    /// Wait, at most `timeout`, for a vehicle state stamped `t_s` or later:
    /// the states come from the vehicle, the statuses from air, so when a
    /// status stamped `t_s` is read the states before it may still be on
    /// their way, and the flown path read then would depend on the
    /// machine's pace.
    fn await_state_stamped(&self, t_s: f64, timeout: Duration) {
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            if lock(&self.observed).state.as_ref().is_some_and(|s| s.stamp_s >= t_s) {
                return;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    /// A script starts at its first status, stamped `t0_s`: count traffic
    /// stamped after it (what start-up took, on a busy machine or a quiet
    /// one, does not count), the flown path from it (`FlownPath`, read up
    /// to the script's last status) and the top speed from zero (a soak
    /// flies many scripts on one monitor).
    pub fn start_script(&self, t0_s: f64) {
        let mut o = lock(&self.observed);
        o.traffic.restart(t0_s);
        o.path.keep_from(t0_s);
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
    /// The statuses air holds until released.
    Held { release: Publisher<Release>, released: Option<(Release, PaceKey)> },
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
                // The status air holds, by the rule both ask: statuses it
                // does not hold go by unread. Woken by the status itself:
                // the vehicle's clock stands still until we release it, so
                // every µs here is the run's.
                let held = |s: &NavStatus| {
                    released
                        .as_ref()
                        .is_none_or(|(r, key)| s.stamp_s > r.stamp_s && r.holds(key, s))
                };
                if let Some(s) = monitor.status_where(held, Duration::from_millis(20)) {
                    return Some(s);
                }
            },
        }
    }

    /// Done with `status`: let the vehicle's clock go on, to the next
    /// status stamped at or after `hold_from_s` or whose discrete part
    /// changes (`None`: the next status).
    fn done(&mut self, status: Option<&NavStatus>, hold_from_s: Option<f64>) {
        if let (Pace::Held { release, released }, Some(s)) = (self, status) {
            let r = Release { stamp_s: s.stamp_s, hold_from_s };
            if let Err(e) = release.put(&r) {
                tracing::warn!(error = %e, "could not release the held status");
            }
            *released = Some((r, s.pace_key()));
        }
    }
}

/// What the script looks at next, for a paced release.
struct Look<'a> {
    timed: &'a [NumberedStep<'a>],
    timed_done: &'a [bool],
    t0: f64,
    judge: Judge,
}

impl Look<'_> {
    /// The vehicle-clock time from which the script needs the next status,
    /// or `None` for the very next one, when at `step` (in `progress`) after
    /// acting on `status`. Only time-outs, `at_s` steps, waits and a goto's
    /// distance to its goal depend on more than a status's [`PaceKey`],
    /// whose changes are held anyway.
    fn hold_from_s(
        &self,
        step: Option<&NumberedStep>,
        progress: &Progress,
        status: Option<&NavStatus>,
    ) -> Option<f64> {
        let Progress::Waiting { since_sim } = progress else { return None };
        let (_, step) = step?;
        let waiting_out = match step.command {
            // In loiter with no goal, only the distance is left to check.
            Command::Goto { .. } => {
                let key = status?.pace_key();
                if key.mode == Mode::Loiter && !key.has_goal {
                    return None;
                }
                f64::INFINITY
            }
            Command::Wait { seconds } => since_sim + seconds,
            // Done when the mode (and, landing, the arming) changes.
            Command::Takeoff { .. } | Command::Land => f64::INFINITY,
            // Done at the next status.
            _ => return None,
        };
        let timed = self
            .timed
            .iter()
            .zip(self.timed_done)
            .filter(|(_, done)| !**done)
            .map(|((_, s), _)| self.t0 + s.at_s.unwrap_or(0.0));
        let timeout = self.t0 + self.judge.within_s + 5.0;
        // A hair early: a status just before a deadline (rounding in the
        // script's `now - t0`) is looked at once more, never skipped.
        Some(timed.fold(timeout.min(waiting_out), f64::min) - 1e-6)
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
    let mut verdicts = Verdicts::default();
    // A step expected refused may be accepted when the scenario also
    // expects "blocked" (refused, or accepted and then blocked: either
    // says the goal cannot be reached).
    let may_block = scenario.expect_outcomes.contains(&Outcome::Blocked);
    let mut timed_done = vec![false; timed.len()];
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
            let look = Look { timed: &timed, timed_done: &timed_done, t0, judge };
            pace.done(
                status.as_ref(),
                look.hold_from_s(ordered.get(index), &progress, status.as_ref()),
            );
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
                verdicts.events.push(format!(
                    "{elapsed:7.2} s  {} (at {:.1} s)",
                    step.command.name(),
                    step.at_s.unwrap_or(0.0)
                ));
                let reply = fire(link, &edits, &mut known, &step.command);
                // Judged as an ordered step is; the script goes on.
                if let Fired::Failed(e) = verdicts.judge(elapsed, timed[i], reply, may_block) {
                    verdicts.unexpected.push(format!("step {} failed: {e}", timed[i].0));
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
                verdicts.events.push(format!("{elapsed:7.2} s  {}", describe(command)));
                let reply = fire(link, &edits, &mut known, command);
                match verdicts.judge(elapsed, (step_index, step), reply, may_block) {
                    Fired::Refused => {
                        outcome = Some("rejected".into());
                        index += 1;
                        continue;
                    }
                    Fired::Accepted => {
                        if matches!(command, Command::Takeoff { .. }) {
                            flight_start.get_or_insert(now);
                        }
                        progress = Progress::Waiting { since_sim: now };
                    }
                    Fired::Failed(_) => {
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
                    verdicts.events.push(format!("{elapsed:7.2} s  {} done", command.name()));
                    index += 1;
                    progress = Progress::Start;
                }
            }
        }
    }
    let end = clock(status.as_ref()).unwrap_or(t0);
    monitor.await_state_stamped(end, Duration::from_millis(500));
    let o = lock(&monitor.observed);
    RunResult {
        // A script of steps that all completed, none a goto or a land.
        outcome: outcome.unwrap_or_else(|| "reached".into()),
        sim_time_s: end - t0,
        flight_time_s: flight_start.map(|s| flight_end.unwrap_or(end) - s),
        path_length_m: o.path.between(t0, end),
        goal_error_m,
        rejections: verdicts.rejections,
        unexpected: verdicts.unexpected,
        events: verdicts.events,
    }
}

/// What a fired step's reply means for the script.
enum Fired {
    Refused,
    Accepted,
    Failed(String),
}

/// The run's record of its steps: the events, the refusals, and what went
/// against the script.
#[derive(Default)]
struct Verdicts {
    events: Vec<String>,
    rejections: Vec<(usize, RejectReason)>,
    unexpected: Vec<String>,
}

impl Verdicts {
    /// Record the `reply` to `step`, fired at `elapsed`: a refusal counts,
    /// and is against the script unless the step expected that reason; an
    /// acceptance is against it when the step expected a refusal, unless
    /// `may_block` (the scenario expects a block as well).
    fn judge(
        &mut self,
        elapsed: f64,
        (step_index, step): NumberedStep,
        reply: Result<Option<NavReply>, String>,
        may_block: bool,
    ) -> Fired {
        let name = step.command.name();
        match reply {
            Ok(Some(NavReply::Rejected { reason, detail })) => {
                self.events
                    .push(format!("{elapsed:7.2} s  rejected: {}: {detail}", reason.as_str()));
                self.rejections.push((step_index, reason));
                if step.expect_rejected != Some(reason) {
                    self.unexpected.push(format!(
                        "step {step_index} ({name}) was refused: {}",
                        reason.snake()
                    ));
                }
                Fired::Refused
            }
            Ok(_) => {
                if let (Some(expected), false) = (step.expect_rejected, may_block) {
                    self.unexpected.push(format!(
                        "step {step_index} ({name}) was accepted, expected refused as {}",
                        expected.snake()
                    ));
                }
                Fired::Accepted
            }
            Err(e) => {
                self.events.push(format!("{elapsed:7.2} s  {name} failed: {e}"));
                Fired::Failed(e)
            }
        }
    }
}

pub fn failed(why: String) -> RunResult {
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

#[cfg(test)]
mod tests {
    use super::*;
    use rrtqx_common::msg::Health;

    fn status(mode: Mode, goal: Option<[f64; 3]>) -> NavStatus {
        NavStatus {
            stamp_s: 12.0,
            mode,
            position: [0.0; 3],
            velocity: [0.0; 3],
            goal,
            waypoint_index: 0,
            path_cost: None,
            health: Health::default(),
        }
    }

    fn step(at_s: Option<f64>, command: Command) -> Step {
        Step { at_s, command, expect_rejected: None }
    }

    #[test]
    fn a_reply_is_judged_against_the_step_it_answers() {
        let refused =
            || Ok(Some(NavReply::Rejected { reason: RejectReason::NoPath, detail: "cage".into() }));
        let accepted = || Ok(Some(NavReply::Accepted));
        let plain = step(Some(4.0), Command::Goto { position: Vec3::new(1.0, 1.0, 1.0) });
        let expects = Step { expect_rejected: Some(RejectReason::NoPath), ..plain.clone() };
        let mut v = Verdicts::default();
        assert!(matches!(v.judge(4.0, (2, &plain), refused(), false), Fired::Refused));
        assert_eq!((v.rejections.len(), v.unexpected.len()), (1, 1), "a refusal nobody expected");
        let mut v = Verdicts::default();
        v.judge(4.0, (2, &expects), refused(), false);
        assert_eq!((v.rejections.len(), v.unexpected.len()), (1, 0), "the refusal it expected");
        v.judge(4.0, (2, &expects), accepted(), false);
        assert_eq!(v.unexpected.len(), 1, "accepted, though a refusal was expected");
        v.judge(4.0, (2, &expects), accepted(), true);
        assert_eq!(v.unexpected.len(), 1, "accepted and the scenario expects a block as well");
        assert!(matches!(v.judge(4.0, (2, &plain), Err("gone".into()), false), Fired::Failed(_)));
        assert!(v.events.last().is_some_and(|e| e.contains("failed: gone")));
    }

    const JUDGE: Judge = Judge { within_s: 60.0, goal_tolerance_m: 0.1 };

    #[test]
    fn a_paced_script_asks_for_the_statuses_its_steps_need() {
        let drop = step(Some(30.0), Command::Wait { seconds: 0.0 });
        let timed = [(4, &drop)];
        let look = Look { timed: &timed, timed_done: &[false], t0: 2.0, judge: JUDGE };
        let waiting = Progress::Waiting { since_sim: 10.0 };
        let goto = step(None, Command::Goto { position: Vec3::new(1.0, 2.0, 1.0) });
        let flying = status(Mode::NavigateToPose, Some([1.0, 2.0, 1.0]));
        let arrived = status(Mode::Loiter, None);
        let at =
            |s: &Step, p: &Progress, st: &NavStatus| look.hold_from_s(Some(&(1, s)), p, Some(st));

        // The next status after a step is done (the next step starts on it).
        assert_eq!(at(&goto, &Progress::Start, &flying), None);
        // Flying to a goal: a mode change, or the timed step at 2 + 30 s.
        assert_eq!(at(&goto, &waiting, &flying), Some(32.0 - 1e-6));
        // At the goal in loiter: every status, until within tolerance.
        assert_eq!(at(&goto, &waiting, &arrived), None);
        // A wait ends at its time, if that comes before the timed step.
        let wait = step(None, Command::Wait { seconds: 5.0 });
        assert_eq!(at(&wait, &waiting, &flying), Some(15.0 - 1e-6));
        // A map edit is done at the next status.
        let edit = step(None, Command::MapRemove { id: "box".into() });
        assert_eq!(at(&edit, &waiting, &flying), None);
        // Takeoff and land wait for the mode; else the time-out at 2 + 65 s.
        let all_done = Look { timed_done: &[true], ..look };
        let land = step(None, Command::Land);
        let landing = status(Mode::Land, None);
        assert_eq!(
            all_done.hold_from_s(Some(&(1, &land)), &waiting, Some(&landing)),
            Some(67.0 - 1e-6)
        );
    }
}
