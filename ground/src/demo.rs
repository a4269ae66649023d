//! `rrtqx-ground demo [SCENARIO]`: one scenario flown end to end (see
//! [`crate::flight`]), a summary (with where its Rerun recording and figures
//! are), and every child stopped cleanly — also on Ctrl-C. Exit 0 when the
//! scenario's `[expect]` holds, 1 when it does not, 2 on bad input.

use crate::commands::{EXIT_BAD_INPUT, EXIT_REFUSED};
use crate::flight::{self, FlightSetup, VehicleLink};
use crate::procs::{air_bin_checked, create_out_dir, exit_code_for, scenario_file, sibling};
use anyhow::{Context, Result};
use rrtqx_common::scenario::Scenario;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// The demo's options.
#[derive(clap::Args, Debug, Clone)]
pub struct DemoArgs {
    /// Seed of the simulated disturbances.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print the summary as one JSON object (the `result.json` of `run`,
    /// with the demo's extra keys).
    #[arg(long)]
    pub json: bool,
    /// Air parameter file passed to rrtqx-air.
    #[arg(long, value_name = "FILE")]
    pub air_config: Option<PathBuf>,
    /// The link between air and the simulated vehicle.
    #[arg(long, value_enum, default_value = "zenoh")]
    pub link: VehicleLink,
    /// Run the sim in lockstep (as fast as air answers) instead of real time.
    #[arg(long)]
    pub lockstep: bool,
    /// Folder for the flight's logs, Rerun recording and figures (made if
    /// missing). Without it, a new folder in the system's temp folder,
    /// kept after the flight; the summary says where.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub view: crate::record::live::ViewArgs,
    #[command(flatten)]
    pub pin: crate::cpu_slot::PinArgs,
}

pub fn run(scenario_path: &Path, options: &DemoArgs) -> i32 {
    let scenario_path = &scenario_file(scenario_path);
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
            exit_code_for(&e)
        }
    }
}

fn fly(scenario: &Scenario, path: &Path, options: &DemoArgs) -> Result<i32> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst))
        .context("installing the Ctrl-C handler")?;
    let setup = FlightSetup {
        scenario_path: path.to_path_buf(),
        seed: options.seed,
        air_config: options.air_config.clone(),
        learned: None,
        link: options.link,
        lockstep: options.lockstep,
        pin: !options.pin.no_pin,
        sim_bin: sibling("rrtqx-sim")?,
        air_bin: air_bin_checked(options.air_config.as_deref())?,
        work_dir: options.out.clone().unwrap_or_else(|| {
            std::env::temp_dir().join(format!("rrtqx-demo-{}-{}", std::process::id(), options.seed))
        }),
        viewer: options.view.viewer(),
    };
    // made after every other check, so a refused demo leaves nothing
    create_out_dir(&setup.work_dir)?;
    if !options.json {
        eprintln!(
            "flying {} ({}) over {}{}",
            scenario.name(),
            path.display(),
            options.link.name(),
            if options.lockstep { ", lockstep" } else { "" }
        );
    }
    let f = flight::fly(scenario, &setup, &stop)?;
    let work = setup.work_dir.display().to_string();
    if options.json {
        let mut report = flight::result_json(scenario, options.seed, &f);
        let s = &f.summary;
        let extra = serde_json::json!({
            "flight_time_s": f.result.flight_time_s,
            "goal_error_m": f.result.goal_error_m,
            "setpoints_received": s["setpoints_received"],
            "setpoints_rejected": s["setpoints_rejected"],
            "offboard_loss_events": s["offboard_loss_events"],
            "vehicle_link": options.link.name(),
            "mavlink": s["mavlink"],
            "link": f.link_figures,
            "logs": work,
            "recording": recording(&setup.work_dir),
        });
        if let (Some(r), Some(x)) = (report.as_object_mut(), extra.as_object()) {
            r.extend(x.clone());
        }
        println!("{report}");
    } else {
        print_summary(scenario, &f, &work, recording(&setup.work_dir));
    }
    Ok(if f.pass { 0 } else { EXIT_REFUSED })
}

/// The flight's recording, when it was written.
fn recording(work: &Path) -> Option<String> {
    let path = work.join(crate::record::flight::RECORDING_FILE);
    path.exists().then(|| path.display().to_string())
}

fn print_summary(scenario: &Scenario, f: &flight::Flight, work: &str, recording: Option<String>) {
    let (r, s) = (&f.result, &f.summary);
    for e in &r.events {
        eprintln!("  {e}");
    }
    let opt = |v: Option<f64>, unit: &str, digits: usize| {
        v.map_or("-".into(), |v| format!("{v:.digits$} {unit}"))
    };
    println!("scenario       {}", scenario.name());
    println!("outcome        {}", r.outcome);
    println!("flight time    {}", opt(r.flight_time_s, "s", 1));
    println!("path length    {:.2} m", r.path_length_m);
    println!("goal error     {}", opt(r.goal_error_m, "m", 3));
    println!("min clearance  {}", opt(s["min_clearance_m"].as_f64(), "m", 3));
    println!("collisions     {} (boundary {})", s["collisions"], s["boundary_violations"]);
    let l = f.learning.as_ref();
    println!(
        "tracking       RMS {} of p - p_r, cost {}",
        opt(l.map(|l| l.tracking_rms_m), "m", 3),
        opt(l.map(|l| l.tracking_cost), "", 1)
    );
    println!(
        "set-points     {} received, {} rejected",
        s["setpoints_received"], s["setpoints_rejected"]
    );
    println!(
        "repairs        {} in flight (p50 {} ms, max {} ms)",
        f.link_figures["repairs"],
        f.link_figures["repair_ms_p50"].as_f64().map_or("-".into(), |v| format!("{v:.2}")),
        f.link_figures["repair_ms_max"].as_f64().map_or("-".into(), |v| format!("{v:.2}"))
    );
    for u in &r.unexpected {
        println!("unexpected     {u}");
    }
    println!("{}           {}", if f.pass { "PASS" } else { "FAIL" }, f.why);
    println!(
        "link           {:.0} B/s on rrtqx/uav1/**",
        f.link_figures["bytes_per_s"].as_f64().unwrap_or(0.0)
    );
    println!("logs           {work}");
    match recording {
        Some(r) => println!("recording      {r} (open it with: rerun {r})"),
        None => println!("recording      - (none was written)"),
    }
}
