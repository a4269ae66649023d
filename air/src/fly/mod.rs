//! `rrtqx-air` flying: the airborne process. Thin wiring of the pure cores
//! (flight core = navigator + tracker, obstacle map, RRTˣ) to the vehicle
//! interface and Zenoh:
//!
//! - vehicle states, map edits, tracked obstacles, vehicle events → one
//!   queue → the control thread ([`control`]): one tracker update per state
//!   → set-point, and everything periodic on the vehicle's clock;
//! - `nav` queries → checks → planner (first path within the goal budget)
//!   → accepted / rejected with the reason;
//! - the planner ([`planner_work`]) runs in its own thread in real time, and
//!   in the control thread between states in lockstep (`--lockstep`);
//! - `status` at 10 Hz, `plan` on change, `tree` ≤ 2 Hz, `learning`
//!   diagnostics decimated, every weight on `learning/weights` ≤ 1 Hz,
//!   `map/state` on change and on query, all stamped with the vehicle's
//!   clock; liveliness `alive/air`; with `--paced`, ground releases each
//!   status on `pace`.

mod control;
mod planner_thread;
mod planner_work;
mod sensing_gate;
mod update_times;
mod vehicle_clock;

use anyhow::{Context, Result};
use control::{Control, Input, Periods, PlannerDriver, Publishers};
use planner_work::{empty_tree, Pacing, PathChange, PlannerMsg, PlannerSink, PlannerWork};
use rrtqx_air::config::AirConfig;
use rrtqx_air::control::Tracker;
use rrtqx_air::flight::{FlightCore, RequestOutcome};
use rrtqx_air::mapping::ObstacleMap;
use rrtqx_air::navigator::{Geofence, Navigator};
use rrtqx_air::vehicle::mavlink::{MavlinkVehicle, TimerClock};
use rrtqx_air::vehicle::state_gate::StateGate;
use rrtqx_air::vehicle::{sim::SimVehicle, VehicleInterface, VehicleSpec};
use rrtqx_common::keys::Role;
use rrtqx_common::link::{Link, LinkArgs, Publisher, Qos};
use rrtqx_common::msg::{
    MapEdit, MapQuery, MapSnapshot, NavReply, NavRequest, Plan, RejectReason, Release,
    TrackedObstacles, TreeQuery, TreeUpdate, VehicleState,
};
use rrtqx_common::scenario::Scenario;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Sender};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use vehicle_clock::VehicleClock;

/// Flags of the flight process.
#[derive(clap::Args, Debug, Clone)]
pub struct FlyArgs {
    /// Map: a scenario file (air reads only [arena], [vehicle].radius and
    /// [[obstacle]]; the sim-only truth is ignored).
    #[arg(long, value_name = "FILE", conflicts_with = "map")]
    pub scenario: Option<PathBuf>,
    /// Map file (same TOML as a scenario).
    #[arg(long, value_name = "FILE")]
    pub map: Option<PathBuf>,
    /// Parameter file (TOML); `--print-config` shows every key and default.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Vehicle interface: `sim` (rrtqx-sim over Zenoh) or `mavlink:ADDRESS`
    /// with a mavlink crate address, e.g. mavlink:udpin:127.0.0.1:14540 (PX4
    /// SITL), mavlink:tcpout:127.0.0.1:5760 (ArduPilot SITL),
    /// mavlink:serial:/dev/ttyTHS1:921600. Overrides `vehicle.interface`.
    #[arg(long, value_name = "sim|mavlink:ADDRESS")]
    pub vehicle: Option<VehicleSpec>,
    /// Seed of the planner and of the learning's probing noise (overrides
    /// `planner.seed` and `control.probing_seed`).
    #[arg(long, value_name = "N")]
    pub seed: Option<u64>,
    /// Lockstep with a simulator (`rrtqx-sim --lockstep`): the planner runs
    /// between vehicle states on counted samples instead of wall-clock
    /// budgets, so what the flight decides does not depend on the machine.
    #[arg(long)]
    pub lockstep: bool,
    /// With --lockstep: hold the answer to every status's state until
    /// ground releases that status on `pace` (`rrtqx-ground run`), so
    /// ground's steps land between the same two states on every run.
    #[arg(long, requires = "lockstep")]
    pub paced: bool,
    /// File of the learned tracker weights (JSON): loaded at start (created
    /// with the initial law if missing), saved at every landing. Overrides
    /// `control.learning.learned_file`; unused while learning is off.
    #[arg(long, value_name = "FILE")]
    pub learned: Option<PathBuf>,
    #[command(flatten)]
    pub link: LinkArgs,
}

/// Input the user must fix (exit code 2).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct BadInput(pub String);

type Shared<T> = Arc<Mutex<T>>;

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

struct Telemetry {
    plan: Publisher<Plan>,
    tree: Publisher<TreeUpdate>,
    core: Shared<FlightCore>,
    map: Shared<ObstacleMap>,
}

impl Telemetry {
    fn publish_plan(&self, c: PathChange<'_>) {
        let plan = Plan {
            stamp_s: c.now_s,
            goal: c.goal.into(),
            waypoints: c
                .path
                .map_or_else(Vec::new, |p| p.waypoints.iter().map(|w| (*w).into()).collect()),
            cost: c.path.map(|p| p.cost),
            tree_nodes: c.nodes as u32,
            replan_ms: c.replan_ms,
            compute_us: c.compute_us,
        };
        tracing::info!(cost = ?plan.cost, replan_ms = c.replan_ms, compute_us = c.compute_us, nodes = c.nodes, "path changed");
        if let Err(e) = self.plan.put(&plan) {
            tracing::warn!(error = %e, "could not publish the plan");
        }
    }
}

impl PlannerSink for Telemetry {
    fn path_changed(&self, c: PathChange<'_>) {
        {
            let map = lock(&self.map);
            lock(&self.core).on_path(c.path.map(|p| (p.waypoints.clone(), p.cost)), &map);
        }
        self.publish_plan(c);
    }
    fn first_path(&self, c: PathChange<'_>) {
        self.publish_plan(c);
    }
    fn tree(&self, update: TreeUpdate) {
        let _ = self.tree.put(&update);
    }
}

/// The parameters a flight with `args` uses: `--config`'s file over the
/// defaults, then `--seed`.
pub fn effective_config(args: &FlyArgs) -> Result<AirConfig, BadInput> {
    let mut config = match &args.config {
        Some(path) => AirConfig::load(path).map_err(|e| BadInput(e.to_string()))?,
        None => AirConfig::default(),
    };
    if let Some(seed) = args.seed {
        config.planner.seed = seed;
        config.control.learning.probing_seed = seed;
    }
    Ok(config)
}

/// A scenario or map named on the command line loads: `--print-config`
/// checks it as a flight would, without flying.
pub fn check_map_args(args: &FlyArgs) -> Result<(), BadInput> {
    match args.scenario.as_ref().or(args.map.as_ref()) {
        Some(path) => Scenario::load(path).map(|_| ()).map_err(|e| BadInput(e.to_string())),
        None => Ok(()),
    }
}

pub fn run(args: FlyArgs) -> Result<()> {
    let config = effective_config(&args)?;
    let map_path = args
        .scenario
        .clone()
        .or(args.map.clone())
        .ok_or_else(|| BadInput("a map is needed: --scenario FILE or --map FILE".into()))?;
    let scenario = Scenario::load(&map_path).map_err(|e| BadInput(e.to_string()))?;
    let map = Arc::new(Mutex::new(ObstacleMap::new(
        config.mapping.clone(),
        scenario.arena(),
        scenario.vehicle_radius(),
        &config.planner.rrtx,
        &scenario.obstacles,
    )));
    let learned_path = rrtqx_air::learned::resolve_path(
        args.learned.as_deref(),
        &config.control.learning.learned_file,
        args.config.as_deref(),
    );
    let tracker = Tracker::new(config.control).map_err(|e| BadInput(format!("control: {e}")))?;
    let mut flight_core = FlightCore::new(Navigator::new(config.navigator.clone()), tracker);
    flight_core.set_failsafe(config.failsafe.clone());
    flight_core.set_geofence(Geofence::new(&scenario.arena(), scenario.vehicle_radius()));
    if let Some(path) = learned_path {
        let outcome = flight_core
            .attach_learned(rrtqx_air::learned::LearnedStore::new(&path))
            .map_err(|e| BadInput(e.to_string()))?;
        tracing::info!(file = %path.display(), ?outcome, "learned weights");
    }
    let core = Arc::new(Mutex::new(flight_core));

    // Lockstep: no message may be dropped (what a run reports must not
    // depend on a queue).
    let link_args = LinkArgs {
        lossless: args.link.lossless || args.lockstep,
        lockstep: args.lockstep,
        ..args.link.clone()
    };
    let link = match Link::open(&link_args) {
        Ok(link) => link,
        Err(e) if e.is_bad_input() => return Err(BadInput(e.to_string()).into()),
        Err(e) => return Err(anyhow::Error::new(e).context("opening the Zenoh session")),
    };
    let keys = link.keys().clone();
    let _alive = link.declare_alive(Role::Air)?;
    let clock = VehicleClock::default();
    let ground_alive = Arc::new(AtomicBool::new(false));
    let flag = ground_alive.clone();
    let _ground_watch = link.watch_alive(Role::Ground, move |alive| {
        flag.store(alive, Ordering::SeqCst);
        tracing::info!(alive, "ground liveliness");
    })?;

    // Every input of the control thread, in arrival order.
    let (input_tx, input_rx) = mpsc::channel::<Input>();

    // The planner: its own thread in real time, the control thread's work
    // between states in lockstep.
    let telemetry = Telemetry {
        plan: link.publisher(&keys.plan(), Qos::Status)?,
        tree: link.publisher(&keys.tree(), Qos::Telemetry)?,
        core: core.clone(),
        map: map.clone(),
    };
    let pacing = if args.lockstep { Pacing::Counted } else { Pacing::Wall };
    let work = PlannerWork::new(
        config.planner.clone(),
        pacing,
        config.rates.tree_hz,
        map.clone(),
        telemetry,
    );
    let (planner, planner_thread, to_planner): (_, _, Sender<PlannerMsg>) = if args.lockstep {
        // Planner messages from the services go through the control queue.
        let (tx, rx) = mpsc::channel::<PlannerMsg>();
        let forward = input_tx.clone();
        let relay = std::thread::Builder::new().name("planner-relay".into()).spawn(move || {
            for m in rx {
                if forward.send(Input::Planner(m)).is_err() {
                    return;
                }
            }
        })?;
        (PlannerDriver::Inline(Box::new(work)), relay, tx)
    } else {
        let (tx, rx) = mpsc::channel::<PlannerMsg>();
        let step = Duration::from_secs_f64(config.planner.step_budget_ms / 1000.0);
        let c = clock.clone();
        let thread = std::thread::Builder::new()
            .name("planner".into())
            .spawn(move || planner_thread::run(work, step, c, rx))?;
        (PlannerDriver::Thread(tx.clone()), thread, tx)
    };

    // Map inputs.
    let map_state_pub: Publisher<MapSnapshot> = link.publisher(&keys.map_state(), Qos::Command)?;
    let _edit_sub = {
        let tx = input_tx.clone();
        link.subscribe::<MapEdit, _>(&keys.map_edit(), move |edit| {
            let _ = tx.send(Input::Edit(edit));
        })?
    };
    let _tracked_sub = {
        let tx = input_tx.clone();
        link.subscribe::<TrackedObstacles, _>(&keys.map_tracked(), move |tracked| {
            let _ = tx.send(Input::Tracked(tracked));
        })?
    };
    let _pace_sub = {
        let tx = input_tx.clone();
        link.subscribe::<Release, _>(&keys.pace(), move |r| {
            let _ = tx.send(Input::Release(r));
        })?
    };
    let _map_service = {
        let (m1, m2, c1, c2) = (map.clone(), map.clone(), clock.clone(), clock.clone());
        link.serve::<MapQuery, MapSnapshot, _, _>(
            &keys.map_state(),
            move |_| lock(&m1).snapshot(c1.now_s()),
            move |_| lock(&m2).snapshot(c2.now_s()),
        )?
    };

    // A viewer asks for the whole tree (it then follows the deltas).
    let _tree_service = {
        let tx = Mutex::new(to_planner.clone());
        let (c1, c2) = (clock.clone(), clock.clone());
        link.serve::<TreeQuery, TreeUpdate, _, _>(
            &keys.tree(),
            move |_| {
                let (reply_tx, reply_rx) = mpsc::sync_channel(1);
                if lock(&tx).send(PlannerMsg::TreeRequest { reply: reply_tx }).is_err() {
                    return empty_tree(c1.now_s());
                }
                reply_rx
                    .recv_timeout(Duration::from_secs(1))
                    .unwrap_or_else(|_| empty_tree(c1.now_s()))
            },
            move |_| empty_tree(c2.now_s()),
        )?
    };

    // Operator requests.
    let goal_wait = Duration::from_secs_f64(config.planner.goal_budget_ms / 1000.0 + 2.0);
    let goal_wait = if args.lockstep { goal_wait.max(Duration::from_secs(30)) } else { goal_wait };
    let _nav_service = {
        let (core, map, tx) = (core.clone(), map.clone(), Mutex::new(to_planner.clone()));
        link.serve::<NavRequest, NavReply, _, _>(
            &keys.nav(),
            move |req| {
                let outcome = {
                    let m = lock(&map);
                    lock(&core).request(&req, &m)
                };
                let reply = match outcome {
                    RequestOutcome::Reply(r) => r,
                    RequestOutcome::Plan { start, goal } => {
                        // The tree to it is built with the map's margin and
                        // this goal's caps (nothing inflated past it).
                        let goal_before = {
                            let mut m = lock(&map);
                            let before = m.set_goal(Some(goal));
                            tracing::info!(
                                margin_m = m.margin_m(),
                                limit_m = m.margin_limit_m(),
                                "kinodynamic margin for the goal"
                            );
                            before
                        };
                        let (reply_tx, reply_rx) = mpsc::sync_channel(1);
                        let sent =
                            lock(&tx).send(PlannerMsg::NewGoal { start, goal, reply: reply_tx });
                        let path = match sent {
                            Ok(()) => reply_rx
                                .recv_timeout(goal_wait)
                                .unwrap_or_else(|_| Err("the planner did not answer".into())),
                            Err(_) => Err("the planner thread is gone".into()),
                        };
                        let planned = path.is_ok();
                        let reply = lock(&core).commit_goto(goal, path);
                        if reply != NavReply::Accepted {
                            lock(&map).restore_goal(goal_before);
                            if planned {
                                // The planner holds the refused goal's tree
                                // (and its caps): drop it.
                                let _ = lock(&tx).send(PlannerMsg::Stop);
                            }
                        }
                        reply
                    }
                };
                tracing::info!(?req, ?reply, "nav request");
                reply
            },
            |e| NavReply::Rejected { reason: RejectReason::Malformed, detail: e.to_string() },
        )?
    };
    drop(to_planner);

    // Vehicle interface → control thread.
    let spec = match &args.vehicle {
        Some(spec) => spec.clone(),
        None => config.vehicle.interface.parse().map_err(BadInput)?,
    };
    let state_tx = input_tx.clone();
    // A simulator that comes back after it was gone (a restart) begins a
    // new stream of states. Its first token is no restart: it may arrive
    // after its first states (a sim that started late), and resetting then
    // would fly the first state twice, differently from run to run.
    let _new_stream_watch = {
        let tx = Mutex::new(input_tx.clone());
        let gone = AtomicBool::new(false);
        link.watch_alive(Role::Sim, move |alive| {
            if !alive {
                gone.store(true, Ordering::SeqCst);
            } else if gone.swap(false, Ordering::SeqCst) {
                let _ = lock(&tx).send(Input::NewStream);
            }
        })?
    };
    let mut _sim_watch = None;
    let mut _judged_sub = None;
    let vehicle: Box<dyn VehicleInterface> = match &spec {
        VehicleSpec::Sim => Box::new(SimVehicle::open(
            &link,
            Box::new(move |s| {
                let _ = state_tx.send(Input::State(s));
            }),
        )?),
        VehicleSpec::Mavlink(address) => {
            // A real autopilot's states are republished on Zenoh, so ground
            // sees the same `vehicle/state` as with the sim; a simulated
            // autopilot (an `alive/sim` token) publishes its own, and so
            // does a lockstep one always: whether its token had reached us
            // by a state depended on the machine's pace, and the states we
            // republished then were counted as traffic (up to 6 % of
            // unreachable-goal's bytes, under load with late peers).
            let republish: Publisher<VehicleState> =
                link.publisher(&keys.vehicle_state(), Qos::Control)?;
            let sim_alive = Arc::new(AtomicBool::new(args.lockstep));
            let flag = sim_alive.clone();
            if !args.lockstep {
                _sim_watch = Some(link.watch_alive(Role::Sim, move |alive| {
                    flag.store(alive, Ordering::SeqCst);
                })?);
            }
            if args.lockstep {
                // The sim's own view of each step follows that step's
                // tracked obstacles on Zenoh (`SensingGate`).
                let tx = input_tx.clone();
                _judged_sub =
                    Some(link.subscribe::<VehicleState, _>(&keys.vehicle_state(), move |s| {
                        let _ = tx.send(Input::Judged(s.stamp_s));
                    })?);
            }
            let event_tx = Mutex::new(input_tx.clone());
            Box::new(
                MavlinkVehicle::open(
                    address,
                    config.vehicle.mavlink.clone(),
                    if args.lockstep { TimerClock::Vehicle } else { TimerClock::Wall },
                    Box::new(move |s| {
                        if !sim_alive.load(Ordering::SeqCst) {
                            let _ = republish.put(&s);
                        }
                        let _ = state_tx.send(Input::State(s));
                    }),
                    Box::new(move |e| {
                        let _ = lock(&event_tx).send(Input::Vehicle(e));
                    }),
                )
                .with_context(|| format!("opening the vehicle interface {spec}"))?,
            )
        }
    };
    drop(input_tx);
    let publishers = Publishers {
        status: link.publisher(&keys.status(), Qos::Status)?,
        map_state: map_state_pub,
        learning: link.publisher(&keys.learning(), Qos::Telemetry)?,
        weights: link.publisher(&keys.learning_weights(), Qos::Telemetry)?,
    };
    let lost = Duration::from_secs_f64(config.failsafe.vehicle_lost_s);
    let periods = Periods {
        status_s: 1.0 / config.rates.status_hz,
        learning_s: 1.0 / config.rates.learning_hz,
        weights_s: 1.0 / config.rates.weights_hz,
        robot_s: 0.04,
        expire_s: 0.2,
        // A lockstep sim waits for us; only a dead one goes quiet this long.
        lost_after: if args.lockstep { lost.max(Duration::from_secs(10)) } else { lost },
    };

    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst))
        .context("installing the signal handler")?;

    tracing::info!(
        vehicle = keys.vehicle_id(),
        backend = vehicle.name(),
        map = %map_path.display(),
        lockstep = args.lockstep,
        paced = args.paced,
        "rrtqx-air running"
    );
    let mut control = Control::new(
        core,
        map.clone(),
        planner,
        vehicle,
        clock,
        publishers,
        periods,
        ground_alive,
        args.paced,
    );
    control.gate = StateGate::new(config.failsafe.gate());
    if args.lockstep && matches!(spec, VehicleSpec::Mavlink(_)) {
        control.sensing = Some(sensing_gate::SensingGate::default());
    }
    control.run(&input_rx, &stop);
    let max_deviation_m = map.lock().map(|m| m.max_deviation_m()).unwrap_or(f64::NAN);
    let wall = control.wall;
    tracing::info!(
        figures = control.vehicle.figures(),
        max_deviation_m,
        states = wall.states,
        to_answer_s = wall.to_answer_s,
        after_answer_s = wall.after_answer_s,
        held_s = wall.held_s,
        holds = wall.holds,
        longest_hold_s = wall.longest_hold_s,
        tracked_age_max_s = control.tracked_age_max_s,
        judge_view_waits = control.sensing.as_ref().map(|g| g.waits),
        judge_view_gave_up = control.sensing.as_ref().map(|g| g.gave_up),
        decode_errors = link.decode_stats().total(),
        decode_errors_by_reason = ?link.decode_stats().by_reason(),
        implausible_states = ?control.gate.rejected(),
        reanchored = control.gate.reanchored(),
        geofence_clamps = lock(&control.core).geofence_clamps(),
        "rrtqx-air stopping"
    );
    // Every sender to the planner goes before joining its thread.
    drop((_nav_service, _tree_service, _edit_sub, _tracked_sub, _pace_sub));
    drop(control);
    let _ = planner_thread.join();
    link.close().context("closing the Zenoh session")?;
    Ok(())
}
