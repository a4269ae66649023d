//! `rrtqx-ground demo [SCENARIO]`: sim + air as child processes on free
//! loopback ports, the scenario's script flown through them, a summary, and
//! every child stopped cleanly — also on Ctrl-C. Exit 0 when the scenario's
//! `[expect]` holds, 1 when it does not, 2 on bad input.

use crate::commands::{EXIT_BAD_INPUT, EXIT_REFUSED};
use crate::procs::{free_port, free_udp_port, sibling, Proc};
use crate::script::{self, Monitor};
use anyhow::{Context, Result};
use rrtqx_common::keys::Role;
use rrtqx_common::link::{loopback, Link, LinkArgs};
use rrtqx_common::scenario::{Outcome, Scenario};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// How the sim and air of a demo are linked.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum VehicleLink {
    /// Set-points and states over Zenoh (`--vehicle sim`).
    Zenoh,
    /// Air talks MAVLink to `rrtqx-sim --mavlink` as to PX4, over UDP on
    /// loopback; ground stays on Zenoh.
    Mavlink,
}

/// The demo's options.
#[derive(clap::Args, Debug, Clone)]
pub struct DemoArgs {
    /// Seed of the simulated disturbances.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print the summary as one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Air parameter file passed to rrtqx-air.
    #[arg(long, value_name = "FILE")]
    pub air_config: Option<PathBuf>,
    /// The link between air and the simulated vehicle.
    #[arg(long, value_enum, default_value = "zenoh")]
    pub link: VehicleLink,
    /// Run the sim in lockstep (as fast as air answers, deterministic)
    /// instead of real time.
    #[arg(long)]
    pub lockstep: bool,
}

pub fn run(scenario_path: &Path, options: &DemoArgs) -> i32 {
    let scenario = match Scenario::load(scenario_path) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("rrtqx-ground demo: {e}");
            return EXIT_BAD_INPUT;
        }
    };
    match fly(&scenario, scenario_path, options) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("rrtqx-ground demo: {e:#}");
            EXIT_REFUSED
        }
    }
}

fn fly(scenario: &Scenario, path: &Path, options: &DemoArgs) -> Result<i32> {
    let (seed, json) = (options.seed, options.json);
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst))
        .context("installing the Ctrl-C handler")?;

    let sim_bin = sibling("rrtqx-sim")?;
    let air_bin = sibling("rrtqx-air")?;
    let (sim_port, air_port) = (free_port()?, free_port()?);
    let work = std::env::temp_dir().join(format!("rrtqx-demo-{}-{sim_port}", std::process::id()));
    std::fs::create_dir_all(&work).with_context(|| format!("creating {}", work.display()))?;
    let summary_path = work.join("sim-summary.json");
    let scenario_arg = path.display().to_string();

    let mut sim_args = vec![
        "--scenario".to_string(),
        scenario_arg.clone(),
        "--seed".into(),
        seed.to_string(),
        "--summary-json".into(),
        summary_path.display().to_string(),
        "--listen".into(),
        loopback(sim_port),
    ];
    let mut air_args = vec![
        "--scenario".to_string(),
        scenario_arg,
        "--listen".into(),
        loopback(air_port),
        "--connect".into(),
        loopback(sim_port),
    ];
    if let Some(c) = &options.air_config {
        air_args.extend(["--config".into(), c.display().to_string()]);
    }
    if options.link == VehicleLink::Mavlink {
        let mav = format!("127.0.0.1:{}", free_udp_port()?);
        sim_args.extend(["--mavlink".into(), format!("udpout:{mav}")]);
        air_args.extend(["--vehicle".into(), format!("mavlink:udpin:{mav}")]);
    }
    if options.lockstep {
        sim_args.push("--lockstep".into());
    }
    let vid = "uav1";
    sim_args.extend(["--vehicle-id".into(), vid.into()]);
    air_args.extend(["--vehicle-id".into(), vid.into()]);
    let mut sim = Proc::spawn("rrtqx-sim", &sim_bin, &sim_args, Some(&work.join("sim.log")))?;
    let mut air = Proc::spawn("rrtqx-air", &air_bin, &air_args, Some(&work.join("air.log")))?;

    let link = Link::open(&LinkArgs {
        connect: vec![loopback(air_port), loopback(sim_port)],
        vehicle_id: vid.into(),
        ..Default::default()
    })
    .context("opening the ground's Zenoh session")?;
    let _alive = link.declare_alive(Role::Ground)?;
    let monitor = Monitor::new(&link)?;

    let ready = Instant::now();
    loop {
        if stop.load(Ordering::SeqCst) {
            anyhow::bail!("interrupted");
        }
        if monitor.status().is_some_and(|s| s.health.vehicle_link) {
            break;
        }
        for p in [&mut sim, &mut air] {
            if let Some(status) = p.exited() {
                anyhow::bail!("{} exited early ({status}); logs in {}", p.name, work.display());
            }
        }
        if ready.elapsed() > Duration::from_secs(30) {
            anyhow::bail!(
                "air did not report a vehicle link within 30 s; logs in {}",
                work.display()
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let within_s = scenario.file.expect.as_ref().map_or(120.0, |e| e.within_s);
    if !json {
        eprintln!(
            "flying {} ({}): sim on {}, air on {}",
            scenario.name(),
            path.display(),
            loopback(sim_port),
            loopback(air_port)
        );
    }
    let result = script::run(&link, &monitor, scenario, within_s, &stop);
    if !json {
        for e in &result.events {
            eprintln!("  {e}");
        }
    }
    air.stop(Duration::from_secs(5));
    sim.stop(Duration::from_secs(5));
    let summary: serde_json::Value = std::fs::read_to_string(&summary_path)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .context("the sim wrote no summary")?;
    let collisions = summary["collisions"].as_u64().unwrap_or(u64::MAX);
    let boundary = summary["boundary_violations"].as_u64().unwrap_or(u64::MAX);

    let (pass, why) = match &scenario.file.expect {
        None => {
            (result.outcome != "aborted" && result.outcome != "error", "no [expect]".to_string())
        }
        Some(e) => {
            let outcome_ok =
                scenario.expect_outcome.is_some_and(|o| outcome_name(o) == result.outcome);
            let time_ok = result.sim_time_s <= e.within_s;
            let hits_ok = collisions + boundary <= e.max_collisions as u64;
            (
                outcome_ok && time_ok && hits_ok,
                format!(
                    "expect outcome {} within {} s with at most {} collisions",
                    e.outcome, e.within_s, e.max_collisions
                ),
            )
        }
    };
    let link_figures = link_figures(&monitor, result.sim_time_s);
    let report = serde_json::json!({
        "scenario": scenario.name(),
        "outcome": result.outcome,
        "pass": pass,
        "sim_time_s": result.sim_time_s,
        "flight_time_s": result.flight_time_s,
        "path_length_m": result.path_length_m,
        "goal_error_m": result.goal_error_m,
        "min_clearance_m": summary["min_clearance_m"],
        "collisions": collisions,
        "boundary_violations": boundary,
        "setpoints_received": summary["setpoints_received"],
        "setpoints_rejected": summary["setpoints_rejected"],
        "offboard_loss_events": summary["offboard_loss_events"],
        "vehicle_link": if options.link == VehicleLink::Mavlink { "mavlink" } else { "zenoh" },
        "mavlink": summary["mavlink"],
        "link": link_figures,
        "logs": work.display().to_string(),
    });
    if json {
        println!("{report}");
    } else {
        println!("scenario       {}", scenario.name());
        println!("outcome        {}", result.outcome);
        println!(
            "flight time    {}",
            result.flight_time_s.map_or("-".into(), |t| format!("{t:.1} s"))
        );
        println!("path length    {:.2} m", result.path_length_m);
        if let Some(e) = result.goal_error_m {
            println!("goal error     {e:.3} m");
        }
        println!("min clearance  {:.3} m", summary["min_clearance_m"].as_f64().unwrap_or(f64::NAN));
        println!("collisions     {collisions} (boundary {boundary})");
        println!(
            "set-points     {} received, {} rejected",
            summary["setpoints_received"], summary["setpoints_rejected"]
        );
        println!("{}            {why}", if pass { "PASS" } else { "FAIL" });
        println!(
            "repairs        {} in flight (p50 {} ms)",
            link_figures["repairs"],
            link_figures["repair_ms_p50"].as_f64().map_or("-".into(), |v| format!("{v:.2}"))
        );
        println!(
            "link           {:.0} B/s on rrtqx/{vid}/**",
            link_figures["bytes_per_s"].as_f64().unwrap_or(0.0)
        );
        println!("logs           {}", work.display());
    }
    drop(monitor);
    let _ = link.close();
    Ok(if pass { 0 } else { EXIT_REFUSED })
}

/// Repairs in flight (air's `replan_ms` of every path after a goal's first)
/// and the traffic on this vehicle's keys over the run, for BENCHMARKS.md.
fn link_figures(monitor: &Monitor, sim_time_s: f64) -> serde_json::Value {
    let o = monitor.observed.lock().unwrap_or_else(|p| p.into_inner());
    let mut repairs = o.repairs_ms.clone();
    repairs.sort_by(f64::total_cmp);
    let pick = |q: f64| {
        (!repairs.is_empty()).then(|| repairs[((repairs.len() - 1) as f64 * q).round() as usize])
    };
    let seconds = sim_time_s.max(1e-9);
    let total: u64 = o.bytes_by_key.values().sum();
    let per_key: serde_json::Map<String, serde_json::Value> = o
        .bytes_by_key
        .iter()
        .map(|(k, b)| (k.clone(), serde_json::json!((*b as f64 / seconds).round())))
        .collect();
    serde_json::json!({
        "repairs": repairs.len(),
        "repair_ms_p50": pick(0.5),
        "repair_ms_max": pick(1.0),
        "bytes_per_s": (total as f64 / seconds).round(),
        "bytes_per_s_by_key": per_key,
    })
}

fn outcome_name(o: Outcome) -> &'static str {
    match o {
        Outcome::Reached => "reached",
        Outcome::Rejected => "rejected",
        Outcome::Blocked => "blocked",
        Outcome::Landed => "landed",
    }
}
