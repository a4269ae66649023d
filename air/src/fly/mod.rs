//! `rrtqx-air` flying: the airborne process. Thin wiring of the pure cores
//! (flight core = navigator + tracker, obstacle map, RRTˣ in its own thread)
//! to the vehicle interface and Zenoh:
//!
//! - vehicle states → control thread → one tracker update → set-point (never
//!   waits on the planner: the core lock is held for one update only);
//! - `nav` queries → checks → planner thread (first path within the goal
//!   budget) → accepted / rejected with the reason;
//! - `map/edit`, `map/tracked`, measured path deviation → map → RRTˣ events;
//! - `status` at 10 Hz, `plan` on change, `tree` ≤ 2 Hz, `learning`
//!   diagnostics decimated, every weight on `learning/weights` ≤ 1 Hz,
//!   `map/state` on change and on query; liveliness `alive/air`.

mod planner_thread;
mod update_times;

use anyhow::{Context, Result};
use planner_thread::{PlannerMsg, PlannerSink};
use rrtqx_air::config::AirConfig;
use rrtqx_air::control::Tracker;
use rrtqx_air::flight::{FlightCore, RequestOutcome};
use rrtqx_air::mapping::{MapEvent, ObstacleMap};
use rrtqx_air::navigator::Navigator;
use rrtqx_air::planner::PlannedPath;
use rrtqx_air::vehicle::mavlink::MavlinkVehicle;
use rrtqx_air::vehicle::{sim::SimVehicle, VehicleEvent, VehicleInterface, VehicleSpec};
use rrtqx_common::geometry::Vec3;
use rrtqx_common::keys::Role;
use rrtqx_common::link::{Link, LinkArgs, Publisher, Qos};
use rrtqx_common::msg::{
    Health, LearningStatus, LearningWeights, MapEdit, MapQuery, MapSnapshot, NavReply, NavRequest,
    NavStatus, Plan, RejectReason, TrackedObstacles, TreeQuery, TreeUpdate, VehicleState,
};
use rrtqx_common::scenario::Scenario;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, Sender};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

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
    epoch: Instant,
}

impl PlannerSink for Telemetry {
    fn path_changed(&self, path: Option<&PlannedPath>, goal: Vec3, nodes: usize, replan_ms: f64) {
        lock(&self.core).on_path(path.map(|p| (p.waypoints.clone(), p.cost)));
        let plan = Plan {
            stamp_s: self.epoch.elapsed().as_secs_f64(),
            goal: goal.into(),
            waypoints: path
                .map_or_else(Vec::new, |p| p.waypoints.iter().map(|w| (*w).into()).collect()),
            cost: path.map(|p| p.cost),
            tree_nodes: nodes as u32,
            replan_ms,
        };
        tracing::info!(cost = ?plan.cost, replan_ms, nodes, "path changed");
        if let Err(e) = self.plan.put(&plan) {
            tracing::warn!(error = %e, "could not publish the plan");
        }
    }
    fn tree(&self, mut update: TreeUpdate) {
        update.stamp_s = self.epoch.elapsed().as_secs_f64();
        let _ = self.tree.put(&update);
    }
}

pub fn run(args: FlyArgs) -> Result<()> {
    let config = match &args.config {
        Some(path) => AirConfig::load(path).map_err(|e| BadInput(e.to_string()))?,
        None => AirConfig::default(),
    };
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
        &scenario.obstacles,
    )));
    let tracker = Tracker::new(config.control).map_err(|e| BadInput(format!("control: {e}")))?;
    let core =
        Arc::new(Mutex::new(FlightCore::new(Navigator::new(config.navigator.clone()), tracker)));

    let link = Link::open(&args.link).context("opening the Zenoh session")?;
    let keys = link.keys().clone();
    let _alive = link.declare_alive(Role::Air)?;
    let epoch = Instant::now();
    let ground_alive = Arc::new(AtomicBool::new(false));
    let flag = ground_alive.clone();
    let _ground_watch = link.watch_alive(Role::Ground, move |alive| {
        flag.store(alive, Ordering::SeqCst);
        tracing::info!(alive, "ground liveliness");
    })?;

    // Planner thread.
    let (planner_tx, planner_rx) = mpsc::channel::<PlannerMsg>();
    let telemetry = Telemetry {
        plan: link.publisher(&keys.plan(), Qos::Status)?,
        tree: link.publisher(&keys.tree(), Qos::Telemetry)?,
        core: core.clone(),
        epoch,
    };
    let planner_params = config.planner.clone();
    let planner_map = map.clone();
    let tree_hz = config.rates.tree_hz;
    let planner = std::thread::Builder::new().name("planner".into()).spawn(move || {
        planner_thread::run(planner_params, tree_hz, planner_map, planner_rx, telemetry)
    })?;

    // Map inputs.
    let map_version = Arc::new(AtomicU64::new(1));
    let map_state_pub: Publisher<MapSnapshot> = link.publisher(&keys.map_state(), Qos::Command)?;
    let _edit_sub = {
        let (map, tx, version) = (map.clone(), planner_tx.clone(), map_version.clone());
        link.subscribe::<MapEdit, _>(&keys.map_edit(), move |edit| {
            let result = lock(&map).apply_edit(&edit, epoch.elapsed().as_secs_f64());
            match result {
                Ok(events) => {
                    tracing::info!(?edit, "map edit");
                    send_events(&tx, events);
                    version.fetch_add(1, Ordering::SeqCst);
                }
                Err(why) => tracing::warn!(%why, "map edit refused"),
            }
        })?
    };
    let _tracked_sub = {
        let (map, tx, version) = (map.clone(), planner_tx.clone(), map_version.clone());
        link.subscribe::<TrackedObstacles, _>(&keys.map_tracked(), move |tracked| {
            let events = lock(&map).on_tracked(&tracked, epoch.elapsed().as_secs_f64());
            if !events.is_empty() {
                send_events(&tx, events);
                version.fetch_add(1, Ordering::SeqCst);
            }
        })?
    };
    let _map_service = {
        let (m1, m2) = (map.clone(), map.clone());
        link.serve::<MapQuery, MapSnapshot, _, _>(
            &keys.map_state(),
            move |_| lock(&m1).snapshot(epoch.elapsed().as_secs_f64()),
            move |_| lock(&m2).snapshot(epoch.elapsed().as_secs_f64()),
        )?
    };

    // A viewer asks for the whole tree (it then follows the deltas).
    let _tree_service = {
        let tx = Mutex::new(planner_tx.clone());
        let empty = || TreeUpdate {
            stamp_s: 0.0,
            nodes: 0,
            full: true,
            upserts: Vec::new(),
            removed: Vec::new(),
        };
        link.serve::<TreeQuery, TreeUpdate, _, _>(
            &keys.tree(),
            move |_| {
                let (reply_tx, reply_rx) = mpsc::sync_channel(1);
                if lock(&tx).send(PlannerMsg::TreeRequest { reply: reply_tx }).is_err() {
                    return empty();
                }
                let mut whole =
                    reply_rx.recv_timeout(Duration::from_secs(1)).unwrap_or_else(|_| empty());
                whole.stamp_s = epoch.elapsed().as_secs_f64();
                whole
            },
            move |_| empty(),
        )?
    };

    // Operator requests.
    let goal_wait = Duration::from_secs_f64(config.planner.goal_budget_ms / 1000.0 + 2.0);
    let _nav_service = {
        let (core, map, tx) = (core.clone(), map.clone(), Mutex::new(planner_tx.clone()));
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
                        let (reply_tx, reply_rx) = mpsc::sync_channel(1);
                        let sent =
                            lock(&tx).send(PlannerMsg::NewGoal { start, goal, reply: reply_tx });
                        let path = match sent {
                            Ok(()) => reply_rx
                                .recv_timeout(goal_wait)
                                .unwrap_or_else(|_| Err("the planner did not answer".into())),
                            Err(_) => Err("the planner thread is gone".into()),
                        };
                        lock(&core).commit_goto(goal, path)
                    }
                };
                tracing::info!(?req, ?reply, "nav request");
                reply
            },
            |e| NavReply::Rejected { reason: RejectReason::Malformed, detail: e.to_string() },
        )?
    };

    // Vehicle interface → control thread.
    let spec = match &args.vehicle {
        Some(spec) => spec.clone(),
        None => config.vehicle.interface.parse().map_err(BadInput)?,
    };
    let (state_tx, state_rx) = mpsc::sync_channel::<VehicleState>(4);
    let (event_tx, event_rx) = mpsc::channel::<VehicleEvent>();
    let vehicle: Box<dyn VehicleInterface> = match &spec {
        VehicleSpec::Sim => Box::new(SimVehicle::open(
            &link,
            Box::new(move |s| {
                let _ = state_tx.try_send(s);
            }),
        )?),
        VehicleSpec::Mavlink(address) => {
            // A real autopilot's states are republished on Zenoh, so ground
            // sees the same `vehicle/state` as with the sim.
            let republish: Publisher<VehicleState> =
                link.publisher(&keys.vehicle_state(), Qos::Control)?;
            let event_tx = Mutex::new(event_tx);
            Box::new(
                MavlinkVehicle::open(
                    address,
                    config.vehicle.mavlink.clone(),
                    Box::new(move |s| {
                        let _ = republish.put(&s);
                        let _ = state_tx.try_send(s);
                    }),
                    Box::new(move |e| {
                        let _ = lock(&event_tx).send(e);
                    }),
                )
                .with_context(|| format!("opening the vehicle interface {spec}"))?,
            )
        }
    };
    let learning_pub: Publisher<LearningStatus> =
        link.publisher(&keys.learning(), Qos::Telemetry)?;
    let weights_pub: Publisher<LearningWeights> =
        link.publisher(&keys.learning_weights(), Qos::Telemetry)?;
    let vehicle_link = Arc::new(AtomicBool::new(false));

    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst))
        .context("installing the signal handler")?;

    // Status thread.
    let status_pub: Publisher<NavStatus> = link.publisher(&keys.status(), Qos::Status)?;
    let status_thread = {
        let (core, map, stop, ground, vlink) =
            (core.clone(), map.clone(), stop.clone(), ground_alive.clone(), vehicle_link.clone());
        let period = Duration::from_secs_f64(1.0 / config.rates.status_hz);
        let version = map_version.clone();
        std::thread::Builder::new().name("status".into()).spawn(move || {
            let mut published_version = 0;
            while !stop.load(Ordering::SeqCst) {
                let t = epoch.elapsed().as_secs_f64();
                let health = Health {
                    vehicle_link: vlink.load(Ordering::SeqCst),
                    ground_link: ground.load(Ordering::SeqCst),
                    ..Default::default()
                };
                let status = lock(&core).status(t, health);
                let _ = status_pub.put(&status);
                let v = version.load(Ordering::SeqCst);
                if v != published_version {
                    published_version = v;
                    let _ = map_state_pub.put(&lock(&map).snapshot(t));
                }
                std::thread::sleep(period);
            }
        })?
    };

    tracing::info!(vehicle = keys.vehicle_id(), backend = vehicle.name(), map = %map_path.display(), "rrtqx-air running");
    let lost_after = Duration::from_secs_f64(config.failsafe.vehicle_lost_s);
    let learning_every = Duration::from_secs_f64(1.0 / config.rates.learning_hz);
    let weights_every = Duration::from_secs_f64(1.0 / config.rates.weights_hz);
    let mut last_learning = Instant::now();
    let mut last_weights = Instant::now();
    let mut last_robot = Instant::now();
    let mut last_expire = Instant::now();
    let mut update_times = update_times::UpdateTimes::new();
    while !stop.load(Ordering::SeqCst) {
        for event in event_rx.try_iter() {
            tracing::warn!(?event, "vehicle event");
            if lock(&core).on_vehicle_event(&event) {
                vehicle_link.store(false, Ordering::SeqCst);
            }
            let _ = planner_tx.send(PlannerMsg::Stop);
        }
        match state_rx.recv_timeout(lost_after) {
            Ok(state) => {
                vehicle_link.store(true, Ordering::SeqCst);
                let started = Instant::now();
                let tick = lock(&core).on_state(&state);
                update_times.push(started.elapsed().as_secs_f64() * 1e6);
                if let Some(sp) = &tick.setpoint {
                    if let Err(e) = vehicle.send_setpoint(sp) {
                        tracing::warn!(error = %e, "set-point not sent");
                    }
                }
                if let Some(cmd) = tick.command {
                    tracing::info!(?cmd, "vehicle command");
                    if let Err(e) = vehicle.send_command(cmd) {
                        tracing::warn!(error = %e, "vehicle command not sent");
                    }
                }
                if let Some((p, a, b)) = tick.flown_edge {
                    if let Some(ev) = lock(&map).observe_deviation(&p, &a, &b) {
                        tracing::info!(?ev, "kinodynamic margin grew");
                        send_events(&planner_tx, vec![ev]);
                        map_version.fetch_add(1, Ordering::SeqCst);
                    }
                    if last_robot.elapsed() >= Duration::from_millis(40) {
                        last_robot = Instant::now();
                        let _ = planner_tx.send(PlannerMsg::Robot(p));
                    }
                }
                if tick.navigation_ended {
                    let _ = planner_tx.send(PlannerMsg::Stop);
                }
                if last_learning.elapsed() >= learning_every {
                    last_learning = Instant::now();
                    if let Some(mut l) = lock(&core).learning_status() {
                        (l.update_us_p50, l.update_us_p99) = update_times.percentiles();
                        let _ = learning_pub.put(&l);
                    }
                }
                if last_weights.elapsed() >= weights_every {
                    last_weights = Instant::now();
                    if let Some(w) = lock(&core).learning_weights() {
                        let _ = weights_pub.put(&w);
                    }
                }
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {
                if vehicle_link.swap(false, Ordering::SeqCst) {
                    tracing::warn!("vehicle lost: no state for {lost_after:?}, stopped commanding");
                    lock(&core).vehicle_lost();
                    let _ = planner_tx.send(PlannerMsg::Stop);
                }
            }
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
        if last_expire.elapsed() >= Duration::from_millis(200) {
            last_expire = Instant::now();
            let events = lock(&map).expire_tracked(epoch.elapsed().as_secs_f64());
            if !events.is_empty() {
                send_events(&planner_tx, events);
                map_version.fetch_add(1, Ordering::SeqCst);
            }
        }
    }
    tracing::info!(figures = vehicle.figures(), "rrtqx-air stopping");
    // Every sender to the planner thread goes before joining it.
    drop(planner_tx);
    drop((_nav_service, _tree_service, _edit_sub, _tracked_sub));
    let _ = status_thread.join();
    let _ = planner.join();
    link.close().context("closing the Zenoh session")?;
    Ok(())
}

fn send_events(tx: &Sender<PlannerMsg>, events: Vec<MapEvent>) {
    for ev in events {
        let _ = tx.send(PlannerMsg::Event(ev));
    }
}
