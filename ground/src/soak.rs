//! `rrtqx-ground soak`: one scenario's script flown again and again against
//! the same long-lived rrtqx-sim and rrtqx-air, in lockstep — each flight
//! takes off from where the last one landed. It reports failures, the
//! resident memory of air and sim after the tenth flight (or the first,
//! when fewer) and after the last, and checks that no child outlives it.
//! After a failed flight it resets the vehicle (land, then settle) so one
//! failure is not the cause of the next. Each flight's end and air's last
//! learning telemetry go to `flights.jsonl` in its folder.

use crate::commands::{EXIT_BAD_INPUT, EXIT_REFUSED};
use crate::flight::{quantile, FlightSetup, Running, VehicleLink};
use crate::procs::{
    air_bin_checked, create_out_dir, exit_code_for, port_free, scenario_file, sibling,
};
use crate::script::RunResult;
use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use rrtqx_common::scenario::{Command, Scenario, Step};
use serde_json::json;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

#[derive(clap::Args, Debug, Clone)]
pub struct SoakArgs {
    /// A scenario whose script starts and ends on the ground where it took
    /// off (takeoff … land).
    #[arg(default_value = "scenarios/soak-shuttle.toml")]
    pub scenario: PathBuf,
    /// How many times the script is flown.
    #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u32).range(1..))]
    pub flights: u32,
    /// Largest growth of air's and sim's resident memory allowed from the
    /// tenth flight (the first, with fewer) to the last, in percent.
    #[arg(long, default_value_t = 5.0)]
    pub max_rss_growth_pct: f64,
    /// Sets the sim's disturbances and air's planner and probing seeds.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Air configuration (TOML), as for `run`.
    #[arg(long, value_name = "FILE")]
    pub air_config: Option<PathBuf>,
    /// Logs and the sim's summary go here (a temporary folder otherwise).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// One JSON object on stdout instead of the summary.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub pin: crate::cpu_slot::PinArgs,
}

pub fn run(args: &SoakArgs) -> i32 {
    let args = &SoakArgs { scenario: scenario_file(&args.scenario), ..args.clone() };
    let scenario = match Scenario::load(&args.scenario) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("rrtqx-ground soak: {e}");
            return EXIT_BAD_INPUT;
        }
    };
    if !(args.max_rss_growth_pct.is_finite() && args.max_rss_growth_pct >= 0.0) {
        eprintln!(
            "rrtqx-ground soak: --max-rss-growth-pct must be a percentage, got {}",
            args.max_rss_growth_pct
        );
        return EXIT_BAD_INPUT;
    }
    match soak(&scenario, args) {
        Ok(true) => 0,
        Ok(false) => EXIT_REFUSED,
        Err(e) => {
            eprintln!("rrtqx-ground soak: {e:#}");
            exit_code_for(&e)
        }
    }
}

/// Resident memory of a process (kB), from /proc.
fn rss_kb(pid: Option<u32>) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{}/status", pid?)).ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

fn alive(pid: u32) -> bool {
    Path::new(&format!("/proc/{pid}")).exists()
        && !std::fs::read_to_string(format!("/proc/{pid}/stat"))
            .is_ok_and(|s| s.rsplit(')').next().is_some_and(|r| r.trim_start().starts_with('Z')))
}

fn growth_pct(first: u64, last: u64) -> f64 {
    100.0 * (last as f64 - first as f64) / first.max(1) as f64
}

/// How far the vehicle settles after the reset's land (sim seconds): a land
/// refused because air is already landing completes in it.
const RESET_SETTLE_S: f64 = 15.0;

/// The script that brings the vehicle back to rest after a failed flight:
/// land (refused when air is idle or already landing), then settle, with
/// the script's default time limit rather than the flight's `[expect]`.
fn reset_of(scenario: &Scenario) -> Scenario {
    let step = |command| Step { at_s: None, command, expect_rejected: None };
    let mut reset = Scenario {
        steps: vec![step(Command::Land), step(Command::Wait { seconds: RESET_SETTLE_S })],
        expect_outcomes: Vec::new(),
        expect_table: None,
        ..scenario.clone()
    };
    reset.file.expect = None;
    reset
}

/// One line of `flights.jsonl` in the soak's folder: how the flight ended,
/// how long it took, and air's last learning telemetry (weight norms,
/// drift from the initial law, fallback trips, tracking error), to see what
/// changes in a long-lived air when flights start to slow.
fn log_flight(log: &mut impl Write, flight: u32, result: &RunResult, running: &Running) {
    let learning =
        running.monitor.observed.lock().unwrap_or_else(|p| p.into_inner()).learning.clone();
    let line = json!({
        "flight": flight,
        "outcome": result.outcome,
        "sim_time_s": result.sim_time_s,
        "path_length_m": result.path_length_m,
        "learning": learning,
    });
    if let Err(e) = writeln!(log, "{line}") {
        tracing::warn!(error = %e, "could not log the flight");
    }
}

fn soak(scenario: &Scenario, args: &SoakArgs) -> Result<bool> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst))
        .context("installing the Ctrl-C handler")?;
    let work_dir = args.out.clone().unwrap_or_else(|| {
        std::env::temp_dir().join(format!("rrtqx-soak-{}-{}", std::process::id(), args.seed))
    });
    let setup = FlightSetup {
        scenario_path: args.scenario.clone(),
        seed: args.seed,
        air_config: args.air_config.clone(),
        learned: None,
        link: VehicleLink::Zenoh,
        lockstep: true,
        pin: !args.pin.no_pin,
        sim_bin: sibling("rrtqx-sim")?,
        air_bin: air_bin_checked(args.air_config.as_deref())?,
        work_dir: work_dir.clone(),
        viewer: None,
    };
    create_out_dir(&work_dir)?;
    let wall = Instant::now();
    let running = Running::start(&setup, &stop)?;
    let pids = [running.air.pid(), running.sim.pid()];
    let ports = running.ports;
    let bar =
        if args.json { ProgressBar::hidden() } else { ProgressBar::new(u64::from(args.flights)) };
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} flights  {msg}  [{elapsed}]")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    // Memory is compared from the tenth flight (past the warm-up) or, in a
    // soak of ten or fewer, from the first: never from the last, which
    // would compare the last flight with itself.
    let mark = if args.flights > 10 { 10 } else { 1 };
    let mut at_mark = [None, None];
    // RSS (kB) of air and sim every tenth of the soak: does it level off?
    // And the median flight's sim time over that tenth: do flights slow?
    let every = (args.flights / 10).max(1);
    let mut trace = Vec::new();
    let mut failed = Vec::new();
    let mut sim_time_s = 0.0;
    let mut flown = 0;
    let mut tenth_s = Vec::new();
    let reset = reset_of(scenario);
    let log_path = work_dir.join("flights.jsonl");
    let mut flights_log = std::fs::File::create(&log_path)
        .with_context(|| format!("creating {}", log_path.display()))?;
    for flight in 1..=args.flights {
        if stop.load(Ordering::SeqCst) {
            break;
        }
        let result = running.script(scenario, &setup, &stop)?;
        log_flight(&mut flights_log, flight, &result, &running);
        flown = flight;
        sim_time_s += result.sim_time_s;
        tenth_s.push(result.sim_time_s);
        if result.outcome != "landed" || !result.unexpected.is_empty() {
            // Whatever air was doing (still flying after a timeout, landing),
            // the next flight starts disarmed on the ground.
            let reset = running.script(&reset, &setup, &stop)?;
            sim_time_s += reset.sim_time_s;
            failed.push(json!({
                "flight": flight,
                "outcome": result.outcome,
                "unexpected": result.unexpected,
                "reset": reset.outcome,
            }));
        }
        if flight == mark {
            at_mark = pids.map(rss_kb);
        }
        if flight % every == 0 {
            let [air, sim] = pids.map(rss_kb);
            let median_flight_s = quantile(&mut tenth_s, 0.5);
            tenth_s.clear();
            trace.push(json!({
                "flight": flight,
                "air": air,
                "sim": sim,
                "median_flight_s": median_flight_s,
            }));
        }
        bar.set_message(format!("{} failed", failed.len()));
        bar.inc(1);
    }
    bar.finish_and_clear();
    let at_end = pids.map(rss_kb);
    let finished = running.finish(&setup)?;
    let leaked: Vec<u32> = pids.iter().flatten().copied().filter(|&p| alive(p)).collect();
    let leaked_ports: Vec<u16> = ports.into_iter().filter(|&p| !port_free(p)).collect();
    let hits = ["collisions", "boundary_violations"]
        .map(|k| finished.summary[k].as_u64().unwrap_or(u64::MAX));
    let growth: Vec<Option<f64>> =
        (0..2).map(|i| Some(growth_pct(at_mark[i]?, at_end[i]?))).collect();
    let memory_flat = growth.iter().all(|g| g.is_some_and(|g| g <= args.max_rss_growth_pct));
    let pass = flown == args.flights
        && failed.is_empty()
        && hits == [0, 0]
        && leaked.is_empty()
        && leaked_ports.is_empty()
        && memory_flat;
    let report = json!({
        "scenario": scenario.name(),
        "flights": flown,
        "asked": args.flights,
        "failures": failed.len(),
        "failed": failed,
        "collisions": hits[0],
        "boundary_violations": hits[1],
        "rss_kb": {
            "air": { "after_flight": mark, "first": at_mark[0], "last": at_end[0] },
            "sim": { "after_flight": mark, "first": at_mark[1], "last": at_end[1] },
        },
        "rss_growth_pct": { "air": growth[0], "sim": growth[1] },
        "rss_trace_kb": trace,
        "max_rss_growth_pct": args.max_rss_growth_pct,
        "leaked_pids": leaked,
        "leaked_ports": leaked_ports,
        "sim_time_s": sim_time_s,
        "wall_s": wall.elapsed().as_secs_f64(),
        "logs": work_dir.display().to_string(),
        "pass": pass,
    });
    if args.json {
        println!("{report}");
    } else {
        let pct = |g: Option<f64>| g.map_or("?".into(), |g| format!("{g:+.1} %"));
        println!(
            "{} flights of {} ({} failed), {:.0} s simulated in {:.0} s; collisions {}, boundary violations {}",
            flown,
            scenario.name(),
            failed.len(),
            sim_time_s,
            wall.elapsed().as_secs_f64(),
            hits[0],
            hits[1]
        );
        println!(
            "memory from flight {mark} to {flown}: air {} , sim {} (at most {} %); leaked processes: {}, ports still listened on: {}",
            pct(growth[0]),
            pct(growth[1]),
            args.max_rss_growth_pct,
            leaked.len(),
            leaked_ports.len()
        );
        println!("{}  (logs in {})", if pass { "PASS" } else { "FAIL" }, work_dir.display());
    }
    Ok(pass)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_reset_lands_then_settles_with_no_map_edits() {
        let scenario = Scenario::load(Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../scenarios/soak-shuttle.toml"
        )))
        .expect("the soak scenario loads");
        let reset = reset_of(&scenario);
        let commands: Vec<&Command> = reset.steps.iter().map(|s| &s.command).collect();
        assert_eq!(commands, [&Command::Land, &Command::Wait { seconds: RESET_SETTLE_S }]);
        assert!(reset.steps.iter().all(|s| s.at_s.is_none() && s.expect_rejected.is_none()));
        assert_eq!(reset.obstacles, scenario.obstacles);
        assert!(reset.file.expect.is_none(), "the flight's within_s would cut the reset short");
    }
}
