//! `rrtqx-air plan SCENARIO [--seed N] [--budget-ms B] [--json]`: plan from
//! the start (lifted to the takeoff altitude when the script takes off first)
//! to the first goto for B ms, then apply every map-add / map-remove /
//! map-move step in order (ignoring `at_s`), timing each repair.
//!
//! Exit codes: 0 path found at the end, 3 no path, 2 bad input.

use anyhow::{bail, Context, Result};
use rrtqx_air::planner::{PlannedPath, PlannerConfig, Rrtx};
use rrtqx_common::geometry::Vec3;
use rrtqx_common::scenario::{Command, Scenario};
use serde_json::{json, Value};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

#[derive(clap::Args, Debug)]
pub struct PlanArgs {
    /// Scenario file (scenarios/*.toml).
    pub scenario: PathBuf,
    /// RNG seed of the planner.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Planning budget for the first goal, and for finding a path again after
    /// an event that left none (ms).
    #[arg(long, default_value_t = 200.0)]
    pub budget_ms: f64,
    /// Print exactly one JSON object instead of a summary.
    #[arg(long)]
    pub json: bool,
    /// Override the saturation distance δ (m; default: a tenth of the arena's
    /// largest extent, clamped to [0.5, 4]).
    #[arg(long)]
    pub delta: Option<f64>,
    /// Override the probability of sampling the robot's position.
    #[arg(long)]
    pub goal_bias: Option<f64>,
    /// Grow the goal-rooted RRTˣ tree alone before the first path, without
    /// the RRT-Connect seed trees (`planner.rrtx.connect = false`).
    #[arg(long)]
    pub no_connect: bool,
    /// Override the share of samples drawn from the current path's informed
    /// set once a path is known (`planner.rrtx.informed_fraction`; 0 turns
    /// informed sampling off).
    #[arg(long)]
    pub informed: Option<f64>,
}

struct EventResult {
    step: usize,
    kind: &'static str,
    repair_ms: f64,
    path: Option<PlannedPath>,
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn points(path: &Option<PlannedPath>) -> Value {
    match path {
        Some(p) => json!(p.waypoints.iter().map(|w| [w.x, w.y, w.z]).collect::<Vec<_>>()),
        None => json!([]),
    }
}

/// Grow until a path is known or `budget` has passed; returns the time spent.
fn grow_until_path(planner: &mut Rrtx, budget: Duration) -> Duration {
    let t0 = Instant::now();
    planner.step(|p: &rrtqx_air::planner::StepProgress| p.has_path || t0.elapsed() >= budget);
    t0.elapsed()
}

pub fn run(args: &PlanArgs) -> Result<ExitCode> {
    if !(args.budget_ms.is_finite() && args.budget_ms >= 0.0) {
        bail!("--budget-ms must be a non-negative number of milliseconds, got {}", args.budget_ms);
    }
    let scenario = Scenario::load(&args.scenario).context("cannot load the scenario")?;
    let goal = scenario
        .first_goal()
        .with_context(|| format!("{}: step: the script has no goto", args.scenario.display()))?;
    let mut start = scenario.start();
    if let Some(Command::Takeoff { altitude }) = scenario.steps.first().map(|s| &s.command) {
        start.z = scenario.arena().min[2].max(start.z) + altitude;
    }
    let arena = scenario.arena();
    let mut config = PlannerConfig::for_arena(&arena);
    config.delta = args.delta.unwrap_or(config.delta);
    config.goal_bias = args.goal_bias.unwrap_or(config.goal_bias);
    config.connect = !args.no_connect;
    config.informed_fraction = args.informed.unwrap_or(config.informed_fraction);
    let mut planner = Rrtx::new(
        config,
        arena,
        &scenario.obstacles,
        scenario.vehicle_radius(),
        start,
        goal,
        args.seed,
    )
    .with_context(|| format!("{}: cannot plan this problem", args.scenario.display()))?;

    let budget = Duration::from_secs_f64(args.budget_ms / 1e3);
    let t0 = Instant::now();
    let first_elapsed = grow_until_path(&mut planner, budget);
    let first_path = planner.path();
    let first_path_ms = first_path.as_ref().map(|_| ms(first_elapsed));
    planner.step(|_: &rrtqx_air::planner::StepProgress| t0.elapsed() >= budget);
    let path = planner.path();

    let mut events = Vec::new();
    for (i, step) in scenario.steps.iter().enumerate() {
        let t = Instant::now();
        match &step.command {
            Command::MapAdd { obstacle } => planner
                .add_obstacle(obstacle.clone())
                .with_context(|| format!("step[{i}]: map-add '{}'", obstacle.id))?,
            Command::MapRemove { id } => {
                if !planner.remove_obstacle(id) {
                    bail!("step[{i}].id: map-remove of unknown obstacle '{id}'");
                }
            }
            Command::MapMove { id, center } => {
                if !planner.move_obstacle(id, *center) {
                    bail!("step[{i}].id: map-move of unknown obstacle '{id}'");
                }
            }
            _ => continue,
        }
        if !planner.has_path() {
            grow_until_path(&mut planner, budget);
        }
        let repair_ms = ms(t.elapsed());
        events.push(EventResult {
            step: i,
            kind: step.command.name(),
            repair_ms,
            path: planner.path(),
        });
    }
    let final_path = events.last().map_or(path.clone(), |e| e.path.clone());

    if args.json {
        let out = json!({
            "scenario": scenario.name(),
            "seed": args.seed,
            "nodes": planner.node_count(),
            "first_path_ms": first_path_ms,
            "first_cost": first_path.as_ref().map(|p| p.cost),
            "cost": path.as_ref().map(|p| p.cost),
            "path": points(&path),
            "events": events.iter().map(|e| json!({
                "step": e.step,
                "kind": e.kind,
                "repair_ms": e.repair_ms,
                "cost": e.path.as_ref().map(|p| p.cost),
                "path": points(&e.path),
            })).collect::<Vec<_>>(),
        });
        println!("{out}");
    } else {
        print_summary(&scenario, &planner, first_path_ms, &first_path, &path, &events, start);
    }
    Ok(if final_path.is_some() { ExitCode::SUCCESS } else { ExitCode::from(3) })
}

fn print_summary(
    scenario: &Scenario,
    planner: &Rrtx,
    first_path_ms: Option<f64>,
    first_path: &Option<PlannedPath>,
    path: &Option<PlannedPath>,
    events: &[EventResult],
    start: Vec3,
) {
    let cost = |p: &Option<PlannedPath>| {
        p.as_ref().map_or("no path".to_string(), |p| {
            format!("{:.3} m ({} waypoints)", p.cost, p.waypoints.len())
        })
    };
    println!(
        "{}: start {:?}, {} obstacles",
        scenario.name(),
        start.as_slice(),
        scenario.obstacles.len()
    );
    match first_path_ms {
        Some(t) => println!("  first path  {t:8.3} ms   {}", cost(first_path)),
        None => println!("  first path  none within the budget"),
    }
    println!("  after budget           {}   {} nodes", cost(path), planner.node_count());
    for e in events {
        println!(
            "  step {:2} {:10} repair {:8.3} ms   {}",
            e.step,
            e.kind,
            e.repair_ms,
            cost(&e.path)
        );
    }
}
