//! `rrtqx-sim`: the simulated quadrotor as a Zenoh peer.
//!
//! Thin wiring around [`rrtqx_sim::Simulator`]: it publishes the measured
//! `vehicle/state` at the scenario's state rate and the moving obstacles on
//! `map/tracked`, takes `vehicle/setpoint` and `vehicle/command`, and at exit
//! (end of `--duration`, SIGINT or SIGTERM) writes the collision judge's
//! summary. Two clocks: real time (sleep to each state period) and
//! `--lockstep` (advance one state period as soon as the set-point answering
//! the last state arrives, or after `--lockstep-timeout-ms`, counted).

use anyhow::{Context, Result};
use clap::Parser;
use nalgebra::Quaternion;
use rrtqx_common::keys::Role;
use rrtqx_common::link::{Link, LinkArgs, Qos};
use rrtqx_common::msg::{self, AttitudeThrust, TrackedObstacles, VehicleState};
use rrtqx_common::scenario::Scenario;
use rrtqx_sim::{Simulator, StateSample, VehicleCommand};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// Simulated quadrotor peer: rigid-body dynamics, PX4-like inner attitude
/// loop, thrust model with battery sag, wind, moving obstacles and a
/// collision judge, over Zenoh.
#[derive(Parser, Debug)]
#[command(name = "rrtqx-sim", version)]
struct Args {
    /// Scenario file (TOML): arena, obstacles, vehicle truth, disturbances.
    #[arg(long, value_name = "FILE")]
    scenario: PathBuf,
    /// Advance one state period per answered state (deterministic, as fast as
    /// the flight stack answers) instead of real time.
    #[arg(long)]
    lockstep: bool,
    /// In lockstep, how long to wait for a set-point before stepping anyway.
    #[arg(long, value_name = "MS", default_value_t = 100)]
    lockstep_timeout_ms: u64,
    /// Stop after this much simulated time (s); runs until SIGINT/SIGTERM otherwise.
    #[arg(long, value_name = "S")]
    duration: Option<f64>,
    /// Write the judge's summary (JSON) here at exit.
    #[arg(long, value_name = "FILE")]
    summary_json: Option<PathBuf>,
    /// Seed of every random process (gusts, sensor noise).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Publish tracked obstacles every N states.
    #[arg(long, value_name = "N", default_value_t = 4)]
    tracked_every: u64,
    #[command(flatten)]
    link: LinkArgs,
}

/// What the Zenoh callbacks hand to the stepping loop.
#[derive(Default)]
struct Inbox {
    setpoints: Vec<AttitudeThrust>,
    commands: Vec<VehicleCommand>,
    /// Operator map edits: in the simulated world they are real obstacles.
    edits: Vec<msg::MapEdit>,
    /// Highest state sequence number answered by a set-point.
    answered_seq: Option<u64>,
}

type Shared = Arc<(Mutex<Inbox>, Condvar)>;

fn main() {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| "info,zenoh=warn".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    let args = Args::parse();
    match run(args) {
        Ok(()) => {}
        Err(e) => {
            eprintln!("rrtqx-sim: {e:#}");
            std::process::exit(if e.is::<BadInput>() { 2 } else { 1 });
        }
    }
}

/// Input the user must fix (exit code 2).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
struct BadInput(String);

fn run(args: Args) -> Result<()> {
    let scenario = Scenario::load(&args.scenario).map_err(|e| BadInput(e.to_string()))?;
    if let Some(d) = args.duration {
        if !(d.is_finite() && d > 0.0) {
            return Err(BadInput(format!("--duration must be positive, got {d}")).into());
        }
    }
    let mut sim = Simulator::from_scenario(&scenario, args.seed);
    let link = Link::open(&args.link).context("opening the Zenoh session")?;
    let keys = link.keys().clone();
    let _alive = link.declare_alive(Role::Sim)?;
    let state_pub = link.publisher::<VehicleState>(&keys.vehicle_state(), Qos::Control)?;
    let tracked_pub = link.publisher::<TrackedObstacles>(&keys.map_tracked(), Qos::Status)?;

    let shared: Shared = Arc::new((Mutex::new(Inbox::default()), Condvar::new()));
    let inbox = shared.clone();
    let _sp_sub = link.subscribe::<AttitudeThrust, _>(&keys.vehicle_setpoint(), move |sp| {
        let (lock, cv) = &*inbox;
        let mut ib = lock.lock().unwrap_or_else(|p| p.into_inner());
        ib.answered_seq = Some(ib.answered_seq.map_or(sp.seq, |s| s.max(sp.seq)));
        ib.setpoints.push(sp);
        cv.notify_all();
    })?;
    let inbox = shared.clone();
    let _cmd_sub = link.subscribe::<msg::VehicleCommand, _>(&keys.vehicle_command(), move |c| {
        let cmd = match c {
            msg::VehicleCommand::Arm => VehicleCommand::Arm,
            msg::VehicleCommand::Disarm => VehicleCommand::Disarm,
            msg::VehicleCommand::Kill => VehicleCommand::Kill,
        };
        let (lock, cv) = &*inbox;
        lock.lock().unwrap_or_else(|p| p.into_inner()).commands.push(cmd);
        cv.notify_all();
    })?;

    let inbox = shared.clone();
    let _edit_sub = link.subscribe::<msg::MapEdit, _>(&keys.map_edit(), move |e| {
        lock(&inbox.0).edits.push(e);
    })?;

    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst))
        .context("installing the SIGINT/SIGTERM handler")?;

    let period = sim.state_period_s();
    let timeout = Duration::from_millis(args.lockstep_timeout_ms);
    tracing::info!(
        scenario = scenario.name(),
        vehicle = keys.vehicle_id(),
        lockstep = args.lockstep,
        rate_hz = 1.0 / period,
        "rrtqx-sim running"
    );
    let wall_start = Instant::now();
    let mut seq: u64 = 0;
    let mut lockstep_timeouts: u64 = 0;
    let mut sample = sim.measured_state();
    let mut started = false;
    loop {
        if stop.load(Ordering::SeqCst) {
            break;
        }
        if args.duration.is_some_and(|d| sim.time_s() >= d - 1e-9) {
            break;
        }
        // Publish the state for `seq`, then let the flight stack answer it.
        if let Err(e) = state_pub.put(&to_msg(seq, &sample)) {
            tracing::warn!(error = %e, "could not publish the vehicle state");
        }
        if args.tracked_every > 0 && seq.is_multiple_of(args.tracked_every) {
            let obstacles = sim.tracked_obstacles();
            if !obstacles.is_empty() {
                let m = TrackedObstacles { stamp_s: sim.time_s(), obstacles };
                if let Err(e) = tracked_pub.put(&m) {
                    tracing::warn!(error = %e, "could not publish tracked obstacles");
                }
            }
        }
        if args.lockstep {
            // The clock does not start until the flight stack first answers:
            // until then the same state is published again every 100 ms.
            let wait = if started { timeout } else { timeout.min(Duration::from_millis(100)) };
            let answered = wait_for_answer(&shared, seq, wait, &stop);
            if !answered && !started {
                continue;
            }
            started = true;
            if !answered {
                lockstep_timeouts += 1;
            }
        } else if !args.lockstep {
            let due = wall_start + Duration::from_secs_f64((seq + 1) as f64 * period);
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
        }
        apply_inbox(&shared, &mut sim);
        sim.advance(period);
        sample = sim.measured_state();
        seq += 1;
    }

    let summary = sim.summary();
    let json = serde_json::to_string(&summary)?;
    let wall = wall_start.elapsed().as_secs_f64();
    tracing::info!(
        sim_time_s = summary.sim_time_s,
        wall_s = wall,
        speed = summary.sim_time_s / wall.max(1e-9),
        lockstep_timeouts,
        decode_errors = link.decode_stats().total(),
        "rrtqx-sim stopping"
    );
    for c in sim.contacts() {
        tracing::warn!(contact = ?c, "contact recorded by the judge");
    }
    if let Some(path) = &args.summary_json {
        std::fs::write(path, format!("{json}\n"))
            .with_context(|| format!("writing the summary to {}", path.display()))?;
    }
    println!("{json}");
    drop((_sp_sub, _cmd_sub, _edit_sub));
    link.close().context("closing the Zenoh session")?;
    Ok(())
}

/// Wait until a set-point answers state `seq` (true) or the timeout (false).
fn wait_for_answer(shared: &Shared, seq: u64, timeout: Duration, stop: &AtomicBool) -> bool {
    let (lock, cv) = &**shared;
    let deadline = Instant::now() + timeout;
    let mut ib = lock.lock().unwrap_or_else(|p| p.into_inner());
    loop {
        if ib.answered_seq.is_some_and(|s| s >= seq) {
            return true;
        }
        let now = Instant::now();
        if now >= deadline || stop.load(Ordering::SeqCst) {
            return false;
        }
        ib = cv.wait_timeout(ib, deadline - now).unwrap_or_else(|p| p.into_inner()).0;
    }
}

/// Hand everything received since the last step to the simulator, in order.
fn apply_inbox(shared: &Shared, sim: &mut Simulator) {
    let (setpoints, commands, edits) = {
        let mut ib = lock(&shared.0);
        (
            std::mem::take(&mut ib.setpoints),
            std::mem::take(&mut ib.commands),
            std::mem::take(&mut ib.edits),
        )
    };
    for edit in edits {
        apply_edit(sim, edit);
    }
    for cmd in commands {
        match sim.command(cmd) {
            Ok(()) => tracing::info!(?cmd, t = sim.time_s(), "vehicle command"),
            Err(e) => tracing::warn!(?cmd, error = %e, "vehicle command refused"),
        }
    }
    for sp in setpoints {
        let [w, x, y, z] = sp.q_world_from_body;
        if let Err(e) = sim.apply_setpoint(Quaternion::new(w, x, y, z), sp.thrust) {
            tracing::debug!(error = %e, seq = sp.seq, "set-point rejected");
        }
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// An operator's map edit changes the simulated world's truth (a box
/// dropped in the simulation is really there for the judge).
fn apply_edit(sim: &mut Simulator, edit: msg::MapEdit) {
    tracing::info!(?edit, t = sim.time_s(), "world edit");
    match edit {
        msg::MapEdit::Upsert(o) => sim.upsert_obstacle(o),
        msg::MapEdit::Remove { id } => {
            sim.remove_obstacle(&id);
        }
        msg::MapEdit::Clear | msg::MapEdit::Snapshot(_) => {
            tracing::warn!("clear/snapshot edits are not applied to the simulated world");
        }
    }
}

fn to_msg(seq: u64, s: &StateSample) -> VehicleState {
    let q = s.q_world_from_body.quaternion();
    VehicleState {
        seq,
        stamp_s: s.stamp_s,
        p_world: s.p_world.into(),
        v_world: s.v_world.into(),
        q_world_from_body: [q.w, q.i, q.j, q.k],
        omega_body: s.omega_body.into(),
        armed: s.armed,
        landed: s.landed,
        offboard_loss: s.offboard_loss,
        battery: s.battery_fraction,
    }
}
