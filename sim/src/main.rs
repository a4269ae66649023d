//! `rrtqx-sim`: the simulated quadrotor as a Zenoh peer.
//!
//! Thin wiring around [`rrtqx_sim::Simulator`]: it publishes the measured
//! `vehicle/state` at the scenario's state rate and the moving obstacles on
//! `map/tracked`, takes `vehicle/setpoint` and `vehicle/command`, and at exit
//! (end of `--duration`, SIGINT or SIGTERM) writes the collision judge's
//! summary. Two clocks: real time (sleep to each state period) and
//! `--lockstep` (advance one state period as soon as the answer to the last
//! state arrives, and never without one: a run then decides the same on any
//! machine; after `--lockstep-resend-ms` without an answer the same state
//! goes out again, counted).
//!
//! With `--mavlink ADDRESS` the vehicle is a PX4 autopilot on that MAVLink
//! link ([`rrtqx_sim::px4`]): states, commands and set-points go over
//! MAVLink; Zenoh still carries the states as the judge sees them (for
//! ground), the moving obstacles, the operator's map edits and the
//! liveliness token. In lockstep a set-point answers the
//! state whose ODOMETRY `time_usec` it echoes in `time_boot_ms`.

use anyhow::{Context, Result};
use clap::Parser;
use nalgebra::Quaternion;
use rrtqx_common::keys::Role;
use rrtqx_common::link::{Link, LinkArgs, Qos, QUIET_DUPLICATE_LINKS};
use rrtqx_common::mavlink_link::{
    common::MavMessage, AddressKind, MavAddress, MavCounters, MavLink,
};
use rrtqx_common::msg::{self, AttitudeThrust, TrackedObstacles, VehicleState};
use rrtqx_common::scenario::Scenario;
use rrtqx_sim::mavlink_gate::MavlinkGate;
use rrtqx_sim::px4::{Px4Autopilot, Sending};
use rrtqx_sim::{Simulator, VehicleCommand};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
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
    /// In lockstep, send the same state again after this long without an
    /// answer (a lost message); the clock never steps without one.
    #[arg(long, value_name = "MS", default_value_t = 2000)]
    lockstep_resend_ms: u64,
    /// In lockstep, step anyway after this long without an answer (counted;
    /// for link-loss tests, where the vehicle's own failsafe must run).
    /// Unset: never, so a run decides the same on any machine.
    #[arg(long, value_name = "MS")]
    lockstep_timeout_ms: Option<u64>,
    /// Stop after this much simulated time (s); runs until SIGINT/SIGTERM otherwise.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    duration: Option<f64>,
    /// Write the judge's summary (JSON) here at exit.
    #[arg(long, value_name = "FILE")]
    summary_json: Option<PathBuf>,
    /// Seed of every random process (gusts, sensor noise).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Publish tracked obstacles every N states (at least 1).
    #[arg(long, value_name = "N", default_value_t = 4, value_parser = clap::value_parser!(u64).range(1..))]
    tracked_every: u64,
    /// Be a PX4 autopilot on this MAVLink link (a mavlink crate address,
    /// e.g. udpout:127.0.0.1:14540 as PX4 SITL does) instead of taking
    /// set-points over Zenoh.
    #[arg(long, value_name = "ADDRESS")]
    mavlink: Option<MavAddress>,
    /// Our MAVLink system id as an autopilot.
    #[arg(long, value_name = "ID", default_value_t = 1)]
    mavlink_system_id: u8,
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
    /// MAVLink messages from the flight stack, in order.
    mavlink: Vec<MavMessage>,
    /// Highest state token answered by a set-point: the sequence number
    /// over Zenoh, the ODOMETRY time in ms over MAVLink.
    answered_seq: Option<u64>,
}

impl Inbox {
    fn answered(&mut self, token: u64) {
        self.answered_seq = Some(self.answered_seq.map_or(token, |s| s.max(token)));
    }
}

type Shared = Arc<(Mutex<Inbox>, Condvar)>;

fn main() {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| format!("info,zenoh=warn,{QUIET_DUPLICATE_LINKS}").into()),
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
    if let Some(path) = &args.summary_json {
        check_writable(path)?;
    }
    let mut sim = Simulator::from_scenario(&scenario, args.seed);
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
    let _alive = link.declare_alive(Role::Sim)?;
    let state_pub = link.publisher::<VehicleState>(&keys.vehicle_state(), Qos::Control)?;
    let tracked_pub = link.publisher::<TrackedObstacles>(&keys.map_tracked(), Qos::Control)?;

    let shared: Shared = Arc::new((Mutex::new(Inbox::default()), Condvar::new()));
    let stop = Arc::new(AtomicBool::new(false));
    let mavlink_ignored = Arc::new(AtomicU64::new(0));
    let mut px4 = args.mavlink.as_ref().map(|_| Px4Autopilot::new(sim.state_period_s()));
    let mavlink = match &args.mavlink {
        Some(address) => {
            Some(open_mavlink(address, args.mavlink_system_id, &shared, &stop, &mavlink_ignored)?)
        }
        None => None,
    };
    let mut zenoh_control = Vec::new();
    if mavlink.is_none() {
        let inbox = shared.clone();
        zenoh_control.push(link.subscribe::<AttitudeThrust, _>(
            &keys.vehicle_setpoint(),
            move |sp| {
                let (lock, cv) = &*inbox;
                let mut ib = lock.lock().unwrap_or_else(|p| p.into_inner());
                ib.answered(sp.seq);
                ib.setpoints.push(sp);
                cv.notify_all();
            },
        )?);
        let inbox = shared.clone();
        zenoh_control.push(link.subscribe::<msg::VehicleCommand, _>(
            &keys.vehicle_command(),
            move |c| {
                let cmd = match c {
                    msg::VehicleCommand::Arm => VehicleCommand::Arm,
                    msg::VehicleCommand::Disarm => VehicleCommand::Disarm,
                    msg::VehicleCommand::Kill => VehicleCommand::Kill,
                };
                let (lock, cv) = &*inbox;
                lock.lock().unwrap_or_else(|p| p.into_inner()).commands.push(cmd);
                cv.notify_all();
            },
        )?);
    }

    let inbox = shared.clone();
    let _edit_sub = link.subscribe::<msg::MapEdit, _>(&keys.map_edit(), move |e| {
        lock(&inbox.0).edits.push(e);
    })?;

    let (flag, waiting) = (stop.clone(), shared.clone());
    ctrlc::set_handler(move || {
        flag.store(true, Ordering::SeqCst);
        // Wake a lockstep wait for an answer at once (it can be seconds).
        let _held = lock(&waiting.0);
        waiting.1.notify_all();
    })
    .context("installing the SIGINT/SIGTERM handler")?;

    let period = sim.state_period_s();
    let resend_after = Duration::from_millis(args.lockstep_resend_ms);
    tracing::info!(
        scenario = scenario.name(),
        vehicle = keys.vehicle_id(),
        lockstep = args.lockstep,
        rate_hz = 1.0 / period,
        "rrtqx-sim running"
    );
    let wall_start = Instant::now();
    let mut seq: u64 = 0;
    let mut lockstep_resends: u64 = 0;
    let mut lockstep_timeouts: u64 = 0;
    // Wall time spent waiting for the flight stack's answers (lockstep).
    let mut lockstep_wait = Duration::ZERO;
    let mut sample = sim.measured_state();
    let mut started = false;
    let mut clock_started: Option<Instant> = None;
    // The wall instant and sim time of the last answered state.
    let mut last_answered: Option<(Instant, f64)> = None;
    let mut seq_published = None;
    // When the state now going out was first sent (lockstep re-sends).
    let mut first_sent = Instant::now();
    loop {
        if stop.load(Ordering::SeqCst) {
            break;
        }
        if args.duration.is_some_and(|d| sim.time_s() >= d - 1e-9) {
            break;
        }
        // Tracked obstacles first, on the state's own priority: in order,
        // they reach air before the state they were sensed with.
        let again = seq_published == Some(seq);
        // In lockstep, sensing starts with the clock (the first answer).
        let sensing = started || !args.lockstep;
        if sensing && !again && args.tracked_every > 0 && seq.is_multiple_of(args.tracked_every) {
            let obstacles = sim.tracked_obstacles();
            if !obstacles.is_empty() {
                let m = TrackedObstacles { stamp_s: sim.time_s(), obstacles };
                if let Err(e) = tracked_pub.put(&m) {
                    tracing::warn!(error = %e, "could not publish tracked obstacles");
                }
            }
        }
        // Then the state for `seq`: on Zenoh always (the judge's view that
        // ground watches, also when air flies us over MAVLink), and over
        // MAVLink for the flight stack to answer.
        if let Err(e) = state_pub.put(&sample.to_msg(seq)) {
            tracing::warn!(error = %e, "could not publish the vehicle state");
        }
        let token = match (&mavlink, &mut px4) {
            (Some(mav), Some(px4)) => {
                let t = sim.time_s();
                let send = if again {
                    Sending::Again { hello: !started || first_sent.elapsed() >= HELLO_AFTER }
                } else {
                    first_sent = Instant::now();
                    Sending::New
                };
                for m in px4.outgoing(t, &sample, send) {
                    if let Err(e) = mav.send(&m) {
                        tracing::warn!(error = %e, "could not send on the MAVLink link");
                    }
                }
                (t * 1e3).round() as u64
            }
            _ => seq,
        };
        seq_published = Some(seq);
        if args.lockstep {
            // The clock does not start until the flight stack first answers:
            // until then the same state goes out again every 100 ms; after
            // that, again only when an answer seems lost.
            let step_anyway = args.lockstep_timeout_ms.map(Duration::from_millis);
            let wait = match (started, step_anyway) {
                (false, _) => Duration::from_millis(100),
                (true, Some(t)) => t.min(resend_after),
                (true, None) => resend_after,
            };
            let asked = Instant::now();
            let answered = wait_for_answer(&shared, token, wait, &stop);
            if started {
                lockstep_wait += asked.elapsed();
            }
            if !answered {
                if !started || stop.load(Ordering::SeqCst) {
                    continue;
                }
                if step_anyway.is_some() {
                    lockstep_timeouts += 1;
                } else {
                    lockstep_resends += 1;
                    tracing::warn!(
                        seq,
                        t = sim.time_s(),
                        "no answer in lockstep: state sent again"
                    );
                    continue;
                }
            }
            started = true;
            let now = Instant::now();
            clock_started.get_or_insert(now);
            last_answered = Some((now, sim.time_s()));
        } else {
            let due = wall_start + Duration::from_secs_f64((seq + 1) as f64 * period);
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
        }
        apply_inbox(&shared, &mut sim, px4.as_mut().zip(mavlink.as_deref()));
        sim.advance(period);
        sample = sim.measured_state();
        seq += 1;
    }

    let summary = sim.summary();
    let mut json = serde_json::to_value(&summary)?;
    json["lockstep_resends"] = lockstep_resends.into();
    json["lockstep_timeouts"] = lockstep_timeouts.into();
    json["lockstep_wait_s"] = lockstep_wait.as_secs_f64().into();
    // Where the least clearance was: for reading a near miss.
    json["closest_pass"] = serde_json::to_value(sim.judge().closest_pass())?;
    // Sim seconds per wall second from the first answered state to the
    // last (lockstep only): the flight, not the wait for the stop.
    json["lockstep_speed"] = clock_started
        .zip(last_answered)
        .map(|(t0, (t1, sim_t))| sim_t / (t1 - t0).as_secs_f64().max(1e-9))
        .into();
    if let (Some(px4), Some(mav)) = (&px4, &mavlink) {
        let c = &mav.counters;
        json["mavlink"] = serde_json::json!({
            "autopilot": px4.counters,
            "frames_in": MavCounters::get(&c.frames),
            "bytes_in": MavCounters::get(&c.bytes_in),
            "bytes_out": MavCounters::get(&c.bytes_out),
            "garbage": MavCounters::get(&c.garbage),
            "mavlink1_frames": MavCounters::get(&c.mavlink1_frames),
            "not_addressed_to_us": mavlink_ignored.load(Ordering::Relaxed),
        });
    }
    let json = serde_json::to_string(&json)?;
    let wall = wall_start.elapsed().as_secs_f64();
    tracing::info!(
        sim_time_s = summary.sim_time_s,
        wall_s = wall,
        speed = summary.sim_time_s / wall.max(1e-9),
        lockstep_resends,
        lockstep_timeouts,
        decode_errors = link.decode_stats().total(),
        decode_errors_by_reason = ?link.decode_stats().by_reason(),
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
    stop.store(true, Ordering::SeqCst);
    drop((zenoh_control, _edit_sub));
    link.close().context("closing the Zenoh session")?;
    Ok(())
}

/// The summary is written at exit: a path it cannot be written to is
/// refused at start, before anything flies. A file made only to see is
/// removed at once (made with O_EXCL, so never one that was there, nor a
/// symbolic link); one that was there is opened, not changed.
fn check_writable(path: &std::path::Path) -> Result<(), BadInput> {
    let refused = |e: std::io::Error| {
        BadInput(format!("--summary-json {}: cannot be written: {e}", path.display()))
    };
    match std::fs::OpenOptions::new().write(true).create_new(true).open(path) {
        Ok(_) => std::fs::remove_file(path).map_err(refused),
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
            std::fs::OpenOptions::new().append(true).open(path).map(|_| ()).map_err(refused)
        }
        Err(e) => Err(refused(e)),
    }
}

/// A lockstep state unanswered this long goes out again with a HEARTBEAT: a
/// restarted flight stack must find the autopilot before it can answer.
const HELLO_AFTER: Duration = Duration::from_secs(5);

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
fn apply_inbox(shared: &Shared, sim: &mut Simulator, px4: Option<(&mut Px4Autopilot, &MavLink)>) {
    let (setpoints, commands, edits, mavlink) = {
        let mut ib = lock(&shared.0);
        (
            std::mem::take(&mut ib.setpoints),
            std::mem::take(&mut ib.commands),
            std::mem::take(&mut ib.edits),
            std::mem::take(&mut ib.mavlink),
        )
    };
    if let Some((px4, link)) = px4 {
        for m in &mavlink {
            for reply in px4.on_message(m, sim.time_s(), sim) {
                tracing::info!(?reply, t = sim.time_s(), "MAVLink command answered");
                if let Err(e) = link.send(&reply) {
                    tracing::warn!(error = %e, "could not send on the MAVLink link");
                }
            }
        }
    }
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

/// An operator's map edit, applied to the simulated world unless refused
/// (`Simulator::apply_map_edit`).
fn apply_edit(sim: &mut Simulator, edit: msg::MapEdit) {
    match sim.apply_map_edit(&edit) {
        Ok(()) => tracing::info!(?edit, t = sim.time_s(), "world edit"),
        Err(why) => tracing::warn!(?edit, t = sim.time_s(), %why, "world edit refused"),
    }
}

/// Open the MAVLink link and start its reader: every message goes to the
/// inbox in order, and a set-point's `time_boot_ms` answers a state.
fn open_mavlink(
    address: &MavAddress,
    system_id: u8,
    shared: &Shared,
    stop: &Arc<AtomicBool>,
    ignored: &Arc<AtomicU64>,
) -> Result<Arc<MavLink>> {
    let link = Arc::new(
        MavLink::open(address, system_id, 1)
            .with_context(|| format!("opening the MAVLink link {address}"))?,
    );
    let listening = address.kind == AddressKind::UdpIn;
    let (reader, shared, stop, ignored) =
        (link.clone(), shared.clone(), stop.clone(), ignored.clone());
    let mut gate = MavlinkGate::new(system_id);
    std::thread::Builder::new().name("mavlink-rx".into()).spawn(move || {
        while !stop.load(Ordering::Relaxed) {
            let Some(r) = reader.recv() else { continue };
            if listening && reader.peer().is_none() {
                if let Some(from) = r.from {
                    reader.set_peer(from);
                }
            }
            if !gate.admit(r.header.system_id, &r.message) {
                ignored.store(gate.ignored, Ordering::Relaxed);
                continue;
            }
            let (lock, cv) = &*shared;
            let mut ib = lock.lock().unwrap_or_else(|p| p.into_inner());
            match &r.message {
                MavMessage::SET_ATTITUDE_TARGET(sp) => ib.answered(u64::from(sp.time_boot_ms)),
                // A flight stack with nothing to command answers a lockstep
                // state with a TIMESYNC request carrying its time (ns).
                MavMessage::TIMESYNC(ts) if ts.tc1 == 0 && ts.ts1 >= 0 => {
                    ib.answered((ts.ts1 / 1_000_000) as u64)
                }
                _ => {}
            }
            ib.mavlink.push(r.message);
            cv.notify_all();
        }
    })?;
    tracing::info!(%address, "MAVLink autopilot link open");
    Ok(link)
}
