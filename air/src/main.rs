//! `rrtqx-air`: the airborne process.
//!
//! - `rrtqx-air --scenario FILE [link flags]` (no subcommand) runs the flight
//!   process: navigator, RRTˣ planner thread, Q-learning controller loop and
//!   the vehicle interface, over Zenoh.
//! - `rrtqx-air --print-config` prints every parameter with its default.
//! - `rrtqx-air plan SCENARIO` plans offline on a scenario's map with the
//!   RRTˣ replanner and reports first-path time, costs and per-event repairs.

mod fly;
mod plan_cmd;

use clap::{Parser, Subcommand};
use rrtqx_common::link::QUIET_DUPLICATE_LINKS;
use std::process::ExitCode;

/// rrtqx airborne stack: navigator, dynamic RRTˣ replanner, continuous-time
/// Q-learning tracker, Mellinger conversion, vehicle interface.
#[derive(Parser, Debug)]
#[command(name = "rrtqx-air", version, args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Cmd>,
    /// Print every parameter of the stack (TOML, with the defaults) and exit.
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
        None if cli.print_config => {
            print!("{}", rrtqx_air::config::AirConfig::defaults_toml());
            ExitCode::SUCCESS
        }
        None => {
            tracing_subscriber::fmt()
                .with_env_filter(
                    tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| {
                        format!("info,zenoh=warn,kiddo=error,{QUIET_DUPLICATE_LINKS}").into()
                    }),
                )
                .with_writer(std::io::stderr)
                .init();
            match fly::run(cli.fly) {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => {
                    eprintln!("rrtqx-air: {e:#}");
                    ExitCode::from(if e.is::<fly::BadInput>() { 2 } else { 1 })
                }
            }
        }
    }
}
