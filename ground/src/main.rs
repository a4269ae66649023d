//! `rrtqx-ground`: the operator's side of rrtqx — goal dispatch, map
//! editing, status, `view` (a vehicle's telemetry in the Rerun viewer),
//! `demo` (one scenario flown end to end with the simulated vehicle and the
//! airborne stack as child processes on loopback), `run` (scenarios × seeds
//! in lockstep, N at a time, a result.json each) and `report` (result
//! folders merged into one table); `demo` and `run` record every flight
//! (`record`).
//!
//! Exit codes: 0 done, 1 the vehicle refused (reason printed) or an
//! expectation failed, 2 bad input, 4 no vehicle reachable, 130 a `run`
//! interrupted.

mod air_config;
mod commands;
mod cpu_slot;
mod demo;
mod flight;
mod flown_path;
mod keys;
mod procs;
mod record;
mod report;
mod run;
mod script;
mod soak;
mod traffic;
mod view;

use clap::{Parser, Subcommand};
use rrtqx_common::link::QUIET_DUPLICATE_LINKS;
use std::path::PathBuf;

/// Operator CLI for the rrtqx flight stack.
#[derive(Parser, Debug)]
#[command(
    name = "rrtqx-ground",
    version,
    after_help = "Exit codes: 0 done; 1 the vehicle refused (the reason is printed) or an \
                  expectation failed; 2 bad input (a flag, a scenario or configuration file), \
                  found before anything flies; 4 no vehicle reachable; 130 interrupted (Ctrl-C; \
                  a run keeps the results written so far)."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Take off to ALT metres above the start (the air's configured default otherwise).
    Takeoff {
        #[arg(long, value_name = "M", allow_negative_numbers = true)]
        alt: Option<f64>,
        #[command(flatten)]
        common: commands::Common,
    },
    /// Navigate to (X, Y, Z) in the ENU world frame, metres.
    Goto {
        #[arg(allow_negative_numbers = true)]
        x: f64,
        #[arg(allow_negative_numbers = true)]
        y: f64,
        #[arg(allow_negative_numbers = true)]
        z: f64,
        #[command(flatten)]
        common: commands::Common,
    },
    /// Hold where the vehicle is.
    Loiter {
        #[command(flatten)]
        common: commands::Common,
    },
    /// Descend, touch down and disarm.
    Land {
        #[command(flatten)]
        common: commands::Common,
    },
    /// Emergency stop: the motors stop at once, wherever the vehicle is (an
    /// airborne vehicle falls). Sent only with --confirm.
    Kill {
        /// Yes, stop the motors now.
        #[arg(long)]
        confirm: bool,
        #[command(flatten)]
        common: commands::Common,
    },
    /// Cancel the current navigation (the vehicle loiters).
    Cancel {
        #[command(flatten)]
        common: commands::Common,
    },
    /// Print the navigator's status once.
    Status {
        /// One JSON object.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        common: commands::Common,
    },
    /// Print the status as it changes, until Ctrl-C.
    Watch {
        /// One JSON object per line.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        common: commands::Common,
    },
    /// Show a vehicle's telemetry in a live Rerun viewer (and/or record it
    /// to a .rrd file) until Ctrl-C.
    View(view::ViewArgs),
    /// Edit or list the obstacle map.
    Map {
        #[command(subcommand)]
        action: commands::MapAction,
    },
    /// Fly scenarios × seeds in lockstep, N at a time: a result.json per run
    /// in DIR/<name>-s<seed>/, a progress bar, a summary table; exit 1 when
    /// an expectation fails, 2 on a bad scenario before anything flies.
    Run(run::RunArgs),
    /// Fly one scenario's script again and again against the same sim and
    /// air in lockstep (each flight from where the last one landed): failures,
    /// memory growth, leaked processes and ports; exit 1 when any.
    Soak(soak::SoakArgs),
    /// Certificates and Zenoh configurations for the secure profile.
    Keys {
        #[command(subcommand)]
        action: keys::KeysAction,
    },
    /// Merge result folders into one Markdown table (or JSON) on stdout.
    Report(report::ReportArgs),
    /// Fly a scenario end to end: starts rrtqx-sim and rrtqx-air on free
    /// loopback ports, runs its script, prints a summary, stops every child.
    Demo {
        /// Scenario file.
        #[arg(default_value = "scenarios/lab-21-boxes.toml")]
        scenario: PathBuf,
        #[command(flatten)]
        options: demo::DemoArgs,
    },
}

fn main() {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                // re_chunk warns (in debug builds) of out-of-order rows,
                // which a recording has on purpose: the script's events
                // are logged at their sim times after the flight.
                .unwrap_or_else(|_| {
                    format!("warn,zenoh=error,re_chunk=error,{QUIET_DUPLICATE_LINKS}").into()
                }),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    let code = match cli.command {
        Command::Takeoff { alt, common } => {
            commands::nav(&common, rrtqx_common::msg::NavRequest::Takeoff { altitude: alt })
        }
        Command::Goto { x, y, z, common } => {
            commands::nav(&common, rrtqx_common::msg::NavRequest::Goto { position: [x, y, z] })
        }
        Command::Loiter { common } => commands::nav(&common, rrtqx_common::msg::NavRequest::Loiter),
        Command::Land { common } => commands::nav(&common, rrtqx_common::msg::NavRequest::Land),
        Command::Cancel { common } => commands::nav(&common, rrtqx_common::msg::NavRequest::Cancel),
        Command::Kill { confirm: false, .. } => {
            eprintln!(
                "rrtqx-ground kill stops the motors now; an airborne vehicle falls. Give --confirm to send it."
            );
            commands::EXIT_BAD_INPUT
        }
        Command::Kill { confirm: true, common } => {
            commands::nav(&common, rrtqx_common::msg::NavRequest::Kill)
        }
        Command::Status { json, common } => commands::status(&common, json),
        Command::Watch { json, common } => commands::watch(&common, json),
        Command::Map { action } => commands::map(action),
        Command::View(args) => view::run(&args),
        Command::Demo { scenario, options } => demo::run(&scenario, &options),
        Command::Run(args) => run::run(&args),
        Command::Report(args) => report::run(&args),
        Command::Keys { action } => keys::run(&action),
        Command::Soak(args) => soak::run(&args),
    };
    std::process::exit(code);
}
