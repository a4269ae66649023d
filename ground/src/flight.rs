//! One scenario flown end to end: rrtqx-sim and rrtqx-air as children on
//! free loopback ports (their logs in the run's folder), the scenario's
//! script through them, the sim judge's summary, and the run's verdict and
//! `result.json` object. `demo` flies one and prints it; `run` flies many.

use crate::cpu_slot::CpuSlot;
use crate::procs::{free_ports, free_udp_port, Proc};
use crate::script::{self, Monitor, RunResult};
use anyhow::{Context, Result};
use rrtqx_common::keys::Role;
use rrtqx_common::link::{loopback, Link, LinkArgs, Publisher, Qos};
use rrtqx_common::msg::Release;
use rrtqx_common::scenario::Scenario;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// How the sim and air of a flight are linked.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum VehicleLink {
    /// Set-points and states over Zenoh (`--vehicle sim`).
    Zenoh,
    /// Air talks MAVLink to `rrtqx-sim --mavlink` as to PX4, over UDP on
    /// loopback; ground stays on Zenoh.
    Mavlink,
}

impl VehicleLink {
    pub fn name(self) -> &'static str {
        match self {
            VehicleLink::Zenoh => "zenoh",
            VehicleLink::Mavlink => "mavlink",
        }
    }
}

/// Everything a flight needs besides the scenario.
#[derive(Clone, Debug)]
pub struct FlightSetup {
    pub scenario_path: PathBuf,
    pub seed: u64,
    pub air_config: Option<PathBuf>,
    /// `--learned` for air (a run's own copy of the learned weights).
    pub learned: Option<PathBuf>,
    pub link: VehicleLink,
    pub lockstep: bool,
    /// Lockstep: sim and air on one CPU held for the flight ([`CpuSlot`]).
    pub pin: bool,
    /// The sim and air binaries.
    pub sim_bin: PathBuf,
    pub air_bin: PathBuf,
    /// Logs, the sim's summary, the recording and its figures go here.
    pub work_dir: PathBuf,
    /// Stream the recording to a live viewer too.
    pub viewer: Option<crate::record::live::Viewer>,
}

/// A flown scenario.
pub struct Flight {
    pub result: RunResult,
    /// The sim judge's summary.
    pub summary: Value,
    /// Repairs and traffic, as the ground saw them.
    pub link_figures: Value,
    pub learning: Option<rrtqx_common::msg::LearningStatus>,
    pub wall_s: f64,
    pub pass: bool,
    pub why: String,
}

/// Fly `scenario` once. Errors are the harness's (a child died, no vehicle
/// link); what the vehicle did is in the [`Flight`].
pub fn fly(scenario: &Scenario, setup: &FlightSetup, stop: &AtomicBool) -> Result<Flight> {
    let wall = Instant::now();
    let running = Running::start(setup, stop)?;
    let recording = crate::record::flight::FlightRecording::start(
        &running.link,
        &running.monitor,
        scenario,
        setup,
    );
    let result = running.script(scenario, setup, stop)?;
    let done = running.finish(setup)?;
    if let Some(r) = recording {
        r.finish(&result);
    }
    let link_figures = link_figures(&done.monitor, result.sim_time_s);
    let learning = done.monitor.observed.lock().unwrap_or_else(|p| p.into_inner()).learning.clone();
    let (pass, why) = verdict(scenario, &result, &done.summary);
    Ok(Flight {
        result,
        summary: done.summary,
        link_figures,
        learning,
        wall_s: wall.elapsed().as_secs_f64(),
        pass,
        why,
    })
}

/// rrtqx-sim and rrtqx-air running on free loopback ports, and ground's
/// session connected to both: one flight, or many in a row (`soak`).
pub struct Running {
    pub sim: Proc,
    pub air: Proc,
    pub link: Link,
    pub monitor: Monitor,
    /// The loopback TCP ports sim and air listen on.
    pub ports: [u16; 2],
    _alive: rrtqx_common::link::Alive,
    summary_path: PathBuf,
    /// The CPU sim and air run on, held until the flight is done.
    _cpu: Option<CpuSlot>,
}

/// What is left when the children are stopped.
pub struct Finished {
    pub summary: Value,
    pub monitor: Monitor,
}

/// A child could not listen on the port drawn for it: another process took
/// it between the draw and the child's bind (an outgoing connection's
/// ephemeral port, say). The flight is started again on new ports.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
struct PortTaken(String);

/// Start attempts when a drawn port is taken.
const PORT_ATTEMPTS: usize = 3;

impl Running {
    pub fn start(setup: &FlightSetup, stop: &AtomicBool) -> Result<Running> {
        let mut attempt = 1;
        loop {
            match Running::start_once(setup, stop) {
                Err(e) if e.is::<PortTaken>() && attempt < PORT_ATTEMPTS => {
                    tracing::warn!(attempt, "{e:#}; starting again on new ports");
                    attempt += 1;
                }
                other => return other,
            }
        }
    }

    fn start_once(setup: &FlightSetup, stop: &AtomicBool) -> Result<Running> {
        let work = &setup.work_dir;
        std::fs::create_dir_all(work).with_context(|| format!("creating {}", work.display()))?;
        let [sim_port, air_port] = free_ports()?;
        let summary_path = work.join("sim-summary.json");
        // A folder flown in before (`demo --out`, `run --out`): nothing of
        // that flight may pass for this one's.
        for stale in [
            summary_path.as_path(),
            &work.join(crate::record::flight::RECORDING_FILE),
            &work.join(crate::record::flight::POSITION_PNG),
            &work.join(crate::record::flight::Q_HAT_PNG),
            &work.join("result.json"),
            &work.join("events.txt"),
        ] {
            let _ = std::fs::remove_file(stale);
        }
        let scenario_arg = setup.scenario_path.display().to_string();
        let vid = "uav1";
        let mut sim_args: Vec<String> = vec!["--scenario".into(), scenario_arg.clone()];
        sim_args.extend(["--seed".into(), setup.seed.to_string()]);
        sim_args.extend(["--summary-json".into(), summary_path.display().to_string()]);
        sim_args.extend(["--listen".into(), loopback(sim_port), "--vehicle-id".into(), vid.into()]);
        let mut air_args: Vec<String> = vec!["--scenario".into(), scenario_arg];
        air_args.extend([
            "--listen".into(),
            loopback(air_port),
            "--connect".into(),
            loopback(sim_port),
        ]);
        air_args.extend([
            "--vehicle-id".into(),
            vid.into(),
            "--seed".into(),
            setup.seed.to_string(),
        ]);
        if let Some(c) = &setup.air_config {
            air_args.extend(["--config".into(), c.display().to_string()]);
        }
        if let Some(l) = &setup.learned {
            air_args.extend(["--learned".into(), l.display().to_string()]);
        }
        if setup.link == VehicleLink::Mavlink {
            let mav = format!("127.0.0.1:{}", free_udp_port()?);
            sim_args.extend(["--mavlink".into(), format!("udpout:{mav}")]);
            air_args.extend(["--vehicle".into(), format!("mavlink:udpin:{mav}")]);
        }
        if setup.lockstep {
            // Deterministic: the sim steps only on air's answers, air plans on
            // counted samples and holds each status until the script is done.
            sim_args.push("--lockstep".into());
            air_args.extend(["--lockstep".into(), "--paced".into()]);
        }
        let cpu = (setup.lockstep && setup.pin).then(CpuSlot::acquire).flatten();
        let (sim_log, air_log) = (work.join("sim.log"), work.join("air.log"));
        let mut sim = Proc::spawn("rrtqx-sim", &setup.sim_bin, &sim_args, &sim_log, cpu.as_ref())?;
        let mut air = Proc::spawn("rrtqx-air", &setup.air_bin, &air_args, &air_log, cpu.as_ref())?;

        let link = Link::open(&LinkArgs {
            connect: vec![loopback(air_port), loopback(sim_port)],
            vehicle_id: vid.into(),
            lossless: setup.lockstep,
            lockstep: setup.lockstep,
            ..Default::default()
        })
        .context("opening the ground's Zenoh session")?;
        let alive = link.declare_alive(Role::Ground)?;
        let monitor = Monitor::new(&link)?;

        // Paced, air holds its first status for us; if it went out before this
        // session heard it, an older release asks for it again.
        let ask_again: Publisher<Release> = link.publisher(&link.keys().pace(), Qos::Command)?;
        let ready = Instant::now();
        // At once (air's first status may have gone out before we subscribed),
        // then again while no status comes.
        let mut asked: Option<Instant> = None;
        loop {
            if stop.load(Ordering::SeqCst) {
                anyhow::bail!("interrupted");
            }
            // Both peers, not only air's status: a connection to the sim that
            // failed at open (it was not listening yet) is retried (up to 1 s
            // later), and in lockstep the flight would run meanwhile with its
            // states unseen here (its path length and traffic short).
            if monitor.status().is_some_and(|s| s.health.vehicle_link)
                && link.connected_peers() >= 2
            {
                break;
            }
            for (p, log) in [(&mut sim, &sim_log), (&mut air, &air_log)] {
                if let Some(status) = p.exited() {
                    let why =
                        format!("{} exited early ({status}); logs in {}", p.name, work.display());
                    let said = std::fs::read_to_string(log).unwrap_or_default();
                    if said.contains("Address already in use") {
                        return Err(PortTaken(why).into());
                    }
                    anyhow::bail!("{why}");
                }
            }
            if setup.lockstep && asked.is_none_or(|t| t.elapsed() > Duration::from_millis(250)) {
                asked = Some(Instant::now());
                let _ = ask_again.put(&Release { stamp_s: -1.0, hold_from_s: None });
            }
            if ready.elapsed() > Duration::from_secs(30) {
                anyhow::bail!(
                    "no flight within 30 s: air's vehicle link {}, connected to {} of 2 peers (sim, air); logs in {}",
                    if monitor.status().is_some_and(|s| s.health.vehicle_link) { "up" } else { "not reported" },
                    link.connected_peers(),
                    work.display()
                );
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        let ports = [sim_port, air_port];
        Ok(Running { sim, air, link, monitor, ports, _alive: alive, summary_path, _cpu: cpu })
    }

    /// Run the scenario's script once, from where the vehicle is.
    pub fn script(
        &self,
        scenario: &Scenario,
        setup: &FlightSetup,
        stop: &AtomicBool,
    ) -> Result<RunResult> {
        let within_s = scenario.file.expect.as_ref().map_or(120.0, |e| e.within_s);
        let goal_tolerance_m = crate::air_config::AirConfigKeys::read(setup.air_config.as_deref())
            .map_err(|e| anyhow::anyhow!("the air config: {e}"))?
            .goal_tolerance_m;
        let judge = script::Judge { within_s, goal_tolerance_m };
        Ok(script::run(&self.link, &self.monitor, scenario, judge, setup.lockstep, stop))
    }

    /// Stop air and sim and read the sim judge's summary.
    pub fn finish(mut self, setup: &FlightSetup) -> Result<Finished> {
        if setup.lockstep {
            // Air now holds its last status, so nothing new goes out; let what
            // it sent before (on lower priorities than the status) arrive, so
            // the figures read below are the same on every run.
            std::thread::sleep(Duration::from_millis(300));
        }
        self.air.stop(Duration::from_secs(5));
        self.sim.stop(Duration::from_secs(5));
        let summary: Value = std::fs::read_to_string(&self.summary_path)
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .with_context(|| {
                format!("the sim wrote no summary; logs in {}", setup.work_dir.display())
            })?;
        let Running { link, monitor, .. } = self;
        let finished = Finished { summary, monitor };
        let _ = link.close();
        Ok(finished)
    }
}

/// The `q` quantile (0 = least, 1 = most; nearest rank) of `values`,
/// which it sorts; None when empty.
pub fn quantile(values: &mut [f64], q: f64) -> Option<f64> {
    values.sort_by(f64::total_cmp);
    let last = values.len().checked_sub(1)?;
    Some(values[(last as f64 * q).round() as usize])
}

fn count(summary: &Value, key: &str) -> u64 {
    summary[key].as_u64().unwrap_or(u64::MAX)
}

/// Does the run show what its scenario expects? And what was checked.
pub fn verdict(scenario: &Scenario, result: &RunResult, summary: &Value) -> (bool, String) {
    let hits = count(summary, "collisions").saturating_add(count(summary, "boundary_violations"));
    let script_ok = result.unexpected.is_empty();
    match &scenario.file.expect {
        None => {
            let ended =
                !matches!(result.outcome.as_str(), "aborted" | "error" | "timeout" | "lost");
            (ended && script_ok, "no [expect]: the script ran to its end as written".to_string())
        }
        Some(e) => {
            let outcome_ok = scenario.expect_outcomes.iter().any(|o| o.name() == result.outcome);
            let time_ok = result.sim_time_s <= e.within_s;
            let hits_ok = hits <= u64::from(e.max_collisions);
            let names: Vec<&str> = scenario.expect_outcomes.iter().map(|o| o.name()).collect();
            (
                outcome_ok && time_ok && hits_ok && script_ok,
                format!(
                    "expect outcome {} within {} s with at most {} collisions, every step as scripted",
                    names.join(" or "),
                    e.within_s,
                    e.max_collisions
                ),
            )
        }
    }
}

/// Repairs in flight (air's `replan_ms` of every path after a goal's
/// first) and the traffic on this vehicle's keys per second of sim time.
fn link_figures(monitor: &Monitor, sim_time_s: f64) -> Value {
    let o = monitor.observed.lock().unwrap_or_else(|p| p.into_inner());
    let mut repairs = o.repairs_ms.clone();
    let repair_count = repairs.len();
    let compute_max = o.repairs_compute_us.iter().copied().reduce(f64::max);
    let mut pick = |q: f64| quantile(&mut repairs, q);
    let seconds = sim_time_s.max(1e-9);
    let total = o.traffic.total();
    let per_key: serde_json::Map<String, Value> = o
        .traffic
        .by_key()
        .iter()
        .map(|(k, b)| (k.clone(), json!((*b as f64 / seconds).round())))
        .collect();
    json!({
        "repairs": repair_count,
        "repair_ms_p50": pick(0.5),
        "repair_ms_max": pick(1.0),
        "repair_compute_us_max": compute_max,
        "bytes_per_s": (total as f64 / seconds).round(),
        "bytes_per_s_by_key": per_key,
    })
}

/// The scenario's `[expect]` table as written, as `result.json` carries it.
fn expected_json(scenario: &Scenario) -> Value {
    scenario.expect_table.clone().unwrap_or(Value::Null)
}

/// The `result.json` object of a run that did not fly (`outcome` error or
/// aborted): every contract key, the figures null, and why in `error`.
pub fn unflown_result_json(scenario: &Scenario, seed: u64, outcome: &str, error: &str) -> Value {
    json!({
        "scenario": scenario.name(),
        "seed": seed,
        "outcome": outcome,
        "expected": expected_json(scenario),
        "pass": false,
        "sim_time_s": null,
        "wall_s": null,
        "collisions": null,
        "boundary_violations": null,
        "min_clearance_m": null,
        "path_length_m": null,
        "tracking_rms_m": null,
        "tracking_cost": null,
        "final_error_m": null,
        "replans": null,
        "max_repair_ms": null,
        "max_repair_compute_us": null,
        "controller_update_us_p50": null,
        "controller_update_us_p99": null,
        "link_bytes_per_s": null,
        "rejections": [],
        "error": error,
    })
}

/// The `result.json` object of a flight (the contract of ARCHITECTURE.md).
pub fn result_json(scenario: &Scenario, seed: u64, flight: &Flight) -> Value {
    let r = &flight.result;
    let s = &flight.summary;
    let flew = r.flight_time_s.is_some();
    let learning = flight.learning.as_ref();
    json!({
        "scenario": scenario.name(),
        "seed": seed,
        "outcome": r.outcome,
        "expected": expected_json(scenario),
        "pass": flight.pass,
        "sim_time_s": r.sim_time_s,
        "wall_s": flight.wall_s,
        "collisions": s["collisions"],
        "boundary_violations": s["boundary_violations"],
        "min_clearance_m": if flew { s["min_clearance_m"].clone() } else { Value::Null },
        "path_length_m": r.path_length_m,
        "tracking_rms_m": learning.map(|l| l.tracking_rms_m),
        "tracking_cost": learning.map(|l| l.tracking_cost),
        "final_error_m": r.goal_error_m,
        "replans": flight.link_figures["repairs"],
        "max_repair_ms": flight.link_figures["repair_ms_max"],
        "max_repair_compute_us": flight.link_figures["repair_compute_us_max"],
        "controller_update_us_p50": learning.map(|l| l.update_us_p50),
        "controller_update_us_p99": learning.map(|l| l.update_us_p99),
        "link_bytes_per_s": flight.link_figures["bytes_per_s"],
        "rejections": r.rejections.iter().map(|(step, reason)| json!({ "step": step, "reason": reason.snake() })).collect::<Vec<_>>(),
    })
}

/// The script's events, what went against it, and the verdict, as text
/// (`events.txt` in a run's folder).
pub fn events_text(flight: &Flight) -> String {
    let r = &flight.result;
    let mut out = String::new();
    for e in &r.events {
        out.push_str(e);
        out.push('\n');
    }
    for u in &r.unexpected {
        out.push_str(&format!("unexpected: {u}\n"));
    }
    let verdict = if flight.pass { "PASS" } else { "FAIL" };
    out.push_str(&format!("outcome {}: {verdict} ({})\n", r.outcome, flight.why));
    out
}

/// Where a flight's files go: DIR/<name>-s<seed>.
pub fn run_dir(out: &Path, scenario: &Scenario, seed: u64) -> PathBuf {
    out.join(format!("{}-s{seed}", scenario.name()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stand-in for a child: a shell script that says `said` on stderr,
    /// counts its starts in `starts`, and exits 1.
    fn failing_child(dir: &Path, said: &str) -> PathBuf {
        use std::os::unix::fs::PermissionsExt;
        let script = dir.join("child.sh");
        let starts = dir.join("starts");
        let text =
            format!("#!/bin/sh\necho x >> '{}'\necho '{said}' >&2\nexit 1\n", starts.display());
        std::fs::write(&script, text).unwrap();
        std::fs::set_permissions(&script, std::fs::Permissions::from_mode(0o755)).unwrap();
        script
    }

    fn setup_with(dir: &Path, child: PathBuf) -> FlightSetup {
        FlightSetup {
            scenario_path: Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/lab-tour.toml"),
            seed: 1,
            air_config: None,
            learned: None,
            link: VehicleLink::Zenoh,
            lockstep: true,
            pin: false,
            sim_bin: child.clone(),
            air_bin: child,
            work_dir: dir.join("work"),
            viewer: None,
        }
    }

    #[test]
    fn a_child_whose_port_was_taken_is_started_again_on_new_ports_and_no_other_failure_is() {
        let dir = std::env::temp_dir().join(format!("rrtqx-port-taken-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let starts =
            || std::fs::read_to_string(dir.join("starts")).unwrap_or_default().lines().count();
        let stop = AtomicBool::new(false);
        let taken =
            failing_child(&dir, "Can not create a new TCP listener: Address already in use");
        let e = Running::start(&setup_with(&dir, taken), &stop).err().expect("never listens");
        assert!(e.is::<PortTaken>(), "{e:#}");
        // sim and air each start once per attempt (air may not get to it
        // before the sim's exit is seen).
        let n = starts();
        assert!((PORT_ATTEMPTS..=2 * PORT_ATTEMPTS).contains(&n), "{n} starts");
        std::fs::remove_file(dir.join("starts")).unwrap();
        let broken = failing_child(&dir, "rrtqx-sim: a broken scenario");
        let e = Running::start(&setup_with(&dir, broken), &stop).err().expect("never flies");
        assert!(!e.is::<PortTaken>() && format!("{e:#}").contains("exited early"), "{e:#}");
        assert!(starts() <= 2, "not started again: {} starts", starts());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_run_that_did_not_fly_writes_every_key_of_a_flown_one() {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/lab-tour.toml");
        let scenario = Scenario::load(&path).expect("the shipped lab tour");
        let flown = Flight {
            result: crate::script::failed("no flight".into()),
            summary: json!({}),
            link_figures: json!({}),
            learning: None,
            wall_s: 1.0,
            pass: false,
            why: String::new(),
        };
        let flown = result_json(&scenario, 3, &flown);
        let unflown = unflown_result_json(&scenario, 3, "error", "sim exited early");
        for key in flown.as_object().expect("an object").keys() {
            assert!(unflown.get(key).is_some(), "an unflown result lacks {key}: {unflown}");
        }
        assert_eq!(unflown["expected"], flown["expected"]);
        assert_eq!(unflown["rejections"], json!([]));
        assert_eq!(unflown["error"], "sim exited early");
    }

    #[test]
    fn quantiles_by_nearest_rank() {
        let mut v = [30.0, 22.0, 25.0, 40.0, 21.0];
        assert_eq!(quantile(&mut v, 0.5), Some(25.0));
        assert_eq!(quantile(&mut v, 0.0), Some(21.0));
        assert_eq!(quantile(&mut v, 1.0), Some(40.0));
        assert_eq!(quantile(&mut [], 0.5), None);
    }
}
