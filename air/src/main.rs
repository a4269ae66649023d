//! `rrtqx-air`: the airborne process.
//!
//! - `rrtqx-air --scenario FILE [link flags]` (no subcommand) runs the flight
//!   process: navigator, RRTˣ planner thread, Q-learning controller loop and
//!   the vehicle interface, over Zenoh.
//! - `rrtqx-air --print-config [--config FILE]` prints every parameter: the
//!   defaults, or FILE's values over them once FILE is checked (exit 2 and
//!   the key at fault when it is not; ground checks `--air-config` so).
//! - `rrtqx-air plan SCENARIO` plans offline on a scenario's map with the
//!   RRTˣ replanner and reports first-path time, costs and per-event repairs.

mod access_refusals;
mod fly;
mod plan_cmd;

use access_refusals::AccessRefusals;
use clap::{Parser, Subcommand};
use rrtqx_common::link::QUIET_DUPLICATE_LINKS;
use std::process::ExitCode;
use tracing_subscriber::layer::SubscriberExt;
use tracing_subscriber::util::SubscriberInitExt;
use tracing_subscriber::Layer;

/// rrtqx airborne stack: navigator, dynamic RRTˣ replanner, continuous-time
/// Q-learning tracker, Mellinger conversion, vehicle interface.
#[derive(Parser, Debug)]
#[command(name = "rrtqx-air", version, args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Cmd>,
    /// Print every parameter of the stack (TOML: the defaults, or --config's
    /// values over them after checking the file) and exit; exit 2 naming the
    /// key when --config is bad.
    #[arg(long)]
    print_config: bool,
    #[command(flatten)]
    fly: fly::FlyArgs,
}

#[derive(Subcommand, Debug)]
enum Cmd {
    /// Plan offline on a scenario's map: first path, cost, tree size and the
    /// repair time of every map step.
    Plan(plan_cmd::PlanArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match &cli.command {
        Some(Cmd::Plan(args)) => match plan_cmd::run(args) {
            Ok(code) => code,
            Err(e) => {
                eprintln!("rrtqx-air: {e:#}");
                ExitCode::from(2)
            }
        },
        None if cli.print_config => match fly::effective_config(&cli.fly)
            .and_then(|c| fly::check_map_args(&cli.fly).map(|()| c))
        {
            Ok(config) => {
                print!("{}", config.to_toml());
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("rrtqx-air: {e:#}");
                ExitCode::from(2)
            }
        },
        None => {
            let logs = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| {
                format!("info,zenoh=warn,kiddo=error,{QUIET_DUPLICATE_LINKS}").into()
            });
            let refusals = AccessRefusals::default();
            tracing_subscriber::registry()
                .with(
                    tracing_subscriber::fmt::layer().with_writer(std::io::stderr).with_filter(logs),
                )
                .with(refusals.clone().with_filter(AccessRefusals::filter()))
                .init();
            let flown = fly::run(cli.fly);
            if refusals.count() > 0 {
                eprintln!("rrtqx-air: access control refused {} attempts in all", refusals.count());
            }
            match flown {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => {
                    eprintln!("rrtqx-air: {e:#}");
                    ExitCode::from(if e.is::<fly::BadInput>() { 2 } else { 1 })
                }
            }
        }
    }
}
