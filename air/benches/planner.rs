//! Benchmarks of the RRTˣ replanner on the three scenes (lab-21-boxes,
//! forest-200, maze-3-level):
//! - `first_path/<scene>`: construction + growth until a first path exists
//!   (a new seed each iteration);
//! - `grow_20k/<scene>`: growth from scratch to 20 000 nodes (throughput in
//!   nodes/s);
//! - `repair/<scene>/<n>`: a map event handled as the flight process does
//!   it (the event, settling the whole queue, reading the path the navigator
//!   would fly) after a sphere is dropped on or beside the current path of
//!   an n-node tree, cycling over 51 distinct spots (untimed between
//!   iterations: the sphere is removed again and the tree settled);
//! - printed, not criterion: the first-path median over 41 seeds; repair
//!   quantiles over the 51 drops and over the re-sends of a tracked sphere
//!   crossing the path, with the time of each phase and the repaired cost
//!   against the unchanged map's reference; the cost after 200 ms over 21
//!   seeds relative to the scene's near-optimal reference
//!   (`tests/data/reference_costs.toml`); memory per node
//!   (`Rrtx::memory_bytes() / node_count()`: capacities of the node store,
//!   neighbour and child sets, queue and scratch, plus a kd-tree estimate).
//!
//! `RRTQX_BENCH_SCENE=NAME` keeps one scene. `RRTQX_BENCH_GAMMA_FACTOR=F` sets the planner's `gamma_factor` (the
//! shrinking ball's multiplier on the paper's γ bound, default 1.1), and
//! `RRTQX_BENCH_FOCUS_EXPANSIONS=N` its `focus_expansions` (the focused
//! repair's budget, 0 = the paper's repair alone), `RRTQX_BENCH_FOCUS_WEIGHT=W`
//! its `focus_weight` (the search's heuristic weight, 1 = plain A*) and
//! `RRTQX_BENCH_FOCUS_FLOOD_AFTER=N` its `focus_flood_after` (0 = no flood).

#[path = "../tests/common/polyline.rs"]
mod polyline;
#[path = "../tests/common/reference.rs"]
mod reference;

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use polyline::{across, along};
use reference::reference_cost;
use rrtqx_air::planner::{
    FocusOutcome, FocusReport, PlannerConfig, Rrtx, StepProgress, UntilNodes,
};
use rrtqx_common::geometry::{Obstacle, Shape, Vec3};
use rrtqx_common::scenario::{Command, Scenario};
use std::hint::black_box;
use std::path::Path;
use std::time::{Duration, Instant};

struct Scene {
    name: &'static str,
    scenario: Scenario,
    start: Vec3,
    goal: Vec3,
    drop_radius: f64,
}

fn scene(name: &'static str, drop_radius: f64) -> Scene {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios").join(format!("{name}.toml"));
    let scenario = Scenario::load(&path).expect("scenario loads");
    let mut start = scenario.start();
    if let Some(Command::Takeoff { altitude }) = scenario.steps.first().map(|s| &s.command) {
        start.z += altitude;
    }
    let goal = scenario.first_goal().expect("a goto");
    Scene { name, scenario, start, goal, drop_radius }
}

/// The three scenes, or only the one `RRTQX_BENCH_SCENE` names.
fn scenes() -> Vec<Scene> {
    let only = std::env::var("RRTQX_BENCH_SCENE").ok();
    [("lab-21-boxes", 0.25), ("forest-200", 1.0), ("maze-3-level", 0.6)]
        .into_iter()
        .filter(|(name, _)| only.as_deref().is_none_or(|o| o == *name))
        .map(|(name, radius)| scene(name, radius))
        .collect()
}

/// The flight's planner config for the arena, with `gamma_factor` from
/// `RRTQX_BENCH_GAMMA_FACTOR` (the neighbour ball's trade-off between
/// repair time and cost) and `focus_expansions` from
/// `RRTQX_BENCH_FOCUS_EXPANSIONS`, `focus_weight` from
/// `RRTQX_BENCH_FOCUS_WEIGHT` and `focus_flood_after` from
/// `RRTQX_BENCH_FOCUS_FLOOD_AFTER` when they are set (BENCHMARKS.md).
fn config(arena: &rrtqx_common::geometry::Arena) -> PlannerConfig {
    let mut c = PlannerConfig::for_arena(arena);
    if let Ok(g) = std::env::var("RRTQX_BENCH_GAMMA_FACTOR") {
        c.gamma_factor = g.parse().expect("RRTQX_BENCH_GAMMA_FACTOR is a number");
    }
    if let Ok(n) = std::env::var("RRTQX_BENCH_FOCUS_EXPANSIONS") {
        c.focus_expansions = n.parse().expect("RRTQX_BENCH_FOCUS_EXPANSIONS is a count");
    }
    if let Ok(w) = std::env::var("RRTQX_BENCH_FOCUS_WEIGHT") {
        c.focus_weight = w.parse().expect("RRTQX_BENCH_FOCUS_WEIGHT is a number");
    }
    if let Ok(n) = std::env::var("RRTQX_BENCH_FOCUS_FLOOD_AFTER") {
        c.focus_flood_after = n.parse().expect("RRTQX_BENCH_FOCUS_FLOOD_AFTER is a count");
    }
    c
}

fn planner(s: &Scene, seed: u64) -> Rrtx {
    let arena = s.scenario.arena();
    Rrtx::new(
        config(&arena),
        arena,
        &s.scenario.obstacles,
        s.scenario.vehicle_radius(),
        s.start,
        s.goal,
        seed,
    )
    .expect("valid problem")
}

/// Distinct drop spots per repair figure.
const DROPS: usize = 51;

fn until_path(p: &StepProgress) -> bool {
    p.has_path || p.iterations >= 2_000_000
}

/// Construction + growth until a first path exists; its cost.
fn first_path(s: &Scene, seed: u64) -> Option<f64> {
    let mut p = planner(s, seed);
    p.step(until_path);
    black_box(p.cost())
}

fn grown(s: &Scene, seed: u64, nodes: usize) -> Rrtx {
    let mut p = planner(s, seed);
    p.step(UntilNodes { nodes, max_iterations: 100 * nodes });
    p.step(until_path);
    p
}

/// Drop number `i` of `n` on or beside the current path
/// ([`polyline::drop_spot`]).
fn drop_spot(p: &Rrtx, radius: f64, i: usize, n: usize) -> Vec3 {
    let path = p.path().expect("a path");
    polyline::drop_spot(&path.waypoints, path.cost, radius, i, n)
}

/// One map event timed as the flight process handles it: the event and
/// the read of the path the navigator would fly (`PlannerWork::work` hands
/// a repaired path over first), then, timed apart, the settling of what
/// the repair left queued (`Rrtx::settle`, which the flight process runs
/// after the hand-over, before growth).
#[derive(Clone, Copy, Default)]
struct Repair {
    event: Duration,
    read: Duration,
    settle: Duration,
    /// Cost of the path read (INFINITY when none).
    cost: f64,
    /// The focused search, when one ran.
    focus: Option<FocusReport>,
}

impl Repair {
    /// From the event until the path is read.
    fn total(&self) -> Duration {
        self.event + self.read
    }
}

fn timed_repair(p: &mut Rrtx, event: impl FnOnce(&mut Rrtx)) -> Repair {
    let t0 = Instant::now();
    event(p);
    let t1 = Instant::now();
    let cost = black_box(p.path()).map_or(f64::INFINITY, |q| q.cost);
    let t2 = Instant::now();
    p.settle();
    let t3 = Instant::now();
    let focus = p.last_focus();
    Repair { event: t1 - t0, read: t2 - t1, settle: t3 - t2, cost, focus }
}

/// Drop a sphere at `spot`, timed ([`timed_repair`]); untimed, it is
/// removed again and the tree settled, so each drop starts from a settled
/// tree with the same map.
fn drop_and_repair(p: &mut Rrtx, radius: f64, spot: Vec3) -> Repair {
    p.settle();
    let o = Obstacle::new("drop", Shape::Sphere { radius }, spot);
    let r = timed_repair(p, |p| p.add_obstacle(o).expect("valid obstacle"));
    p.remove_obstacle("drop");
    p.settle();
    r
}

/// A tracked sphere crossing the path at its middle at 1 m/s, from 2 m to
/// one side to 2 m to the other, re-sent every 5 cm of motion as air's
/// tracker does (with its velocity: planned against as a swept volume);
/// every re-send timed ([`timed_repair`]). Removed again afterwards.
fn crossing(p: &mut Rrtx, radius: f64) -> Vec<Repair> {
    p.settle();
    let path = p.path().expect("a path");
    let (mid, dir) = along(&path.waypoints, 0.5 * path.cost);
    let side = across(&dir);
    let (speed, step) = (1.0, 0.05);
    let steps = (4.0 / step) as usize;
    let out = (0..=steps)
        .map(|k| {
            let mut o = Obstacle::new(
                "crossing",
                Shape::Sphere { radius },
                mid + side * (2.0 - step * k as f64),
            );
            o.velocity = (-side * speed).into();
            timed_repair(p, |p| p.add_obstacle(o).expect("valid obstacle"))
        })
        .collect();
    p.remove_obstacle("crossing");
    p.settle();
    out
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// Median, p95 and max of `x` (sorted in place).
fn quantiles(x: &mut [f64]) -> (f64, f64, f64) {
    x.sort_by(f64::total_cmp);
    let at = |q: f64| x[((x.len() - 1) as f64 * q).round() as usize];
    (at(0.5), at(0.95), x[x.len() - 1])
}

/// One printed line: total time quantiles, the median of each phase, and
/// the repaired cost against the unchanged map's reference (an obstacle
/// only lengthens the optimum, so this ratio bounds the one against the
/// changed map's optimum from above).
fn print_repairs(label: &str, repairs: &[Repair], reference: f64) {
    let mut total: Vec<f64> = repairs.iter().map(|r| ms(r.total())).collect();
    let (p50, p95, max) = quantiles(&mut total);
    let phase = |f: fn(&Repair) -> Duration| {
        let mut x: Vec<f64> = repairs.iter().map(|r| ms(f(r))).collect();
        quantiles(&mut x).0
    };
    let (event, read, settle) = (phase(|r| r.event), phase(|r| r.read), phase(|r| r.settle));
    // A drop that closes the only passage leaves no path: counted, and left
    // out of the ratio.
    let mut ratio: Vec<f64> =
        repairs.iter().map(|r| r.cost / reference).filter(|r| r.is_finite()).collect();
    let blocked = repairs.len() - ratio.len();
    let uncut = repairs
        .iter()
        .filter(|r| r.focus.is_some_and(|f| f.outcome == FocusOutcome::Uncut))
        .count();
    let searched = repairs.iter().filter(|r| r.focus.is_some()).count() - uncut;
    let mut expansions: Vec<f64> = repairs
        .iter()
        .filter_map(|r| r.focus.filter(|f| f.outcome == FocusOutcome::Found))
        .map(|f| f.expansions as f64)
        .collect();
    let focused = expansions.len();
    let proved = repairs
        .iter()
        .filter(|r| r.focus.is_some_and(|f| f.outcome == FocusOutcome::NoPath))
        .count();
    let expansions = if expansions.is_empty() { f64::NAN } else { quantiles(&mut expansions).0 };
    // The total's median by how the search ended: a path found, or proved
    // not to exist (which visits the robot's whole side whatever the
    // heuristic).
    let median_of = |outcome: FocusOutcome| {
        let mut x: Vec<f64> = repairs
            .iter()
            .filter(|r| r.focus.is_some_and(|f| f.outcome == outcome))
            .map(|r| ms(r.total()))
            .collect();
        if x.is_empty() {
            f64::NAN
        } else {
            quantiles(&mut x).0
        }
    };
    let (found_ms, proved_ms) = (median_of(FocusOutcome::Found), median_of(FocusOutcome::NoPath));
    let (r50, rmax) = if ratio.is_empty() {
        (f64::NAN, f64::NAN)
    } else {
        let (r50, _, rmax) = quantiles(&mut ratio);
        (r50, rmax)
    };
    println!(
        "  {label:34} n={:3}: median {p50:.3} ms, p95 {p95:.3} ms, max {max:.3} ms \
         (event {event:.3} + read {read:.3}; then settle {settle:.3}); focused {focused} of {searched} searched, \
         {proved} proved no path, {uncut} uncut \
         (median {expansions:.0} expansions; median {found_ms:.3} ms found, {proved_ms:.3} ms proved); \
         no path after {blocked}; \
         cost / unchanged reference: median {r50:.4}, max {rmax:.4}",
        repairs.len()
    );
}

fn bench_first_path(c: &mut Criterion) {
    let mut g = c.benchmark_group("first_path");
    g.sample_size(50).measurement_time(Duration::from_secs(4));
    for s in scenes() {
        let mut seed = 0u64;
        g.bench_function(s.name, |b| {
            b.iter_batched(
                || {
                    seed += 1;
                    seed
                },
                |seed| first_path(&s, seed),
                BatchSize::SmallInput,
            )
        });
    }
    g.finish();
}

fn bench_grow(c: &mut Criterion) {
    let mut g = c.benchmark_group("grow_20k");
    g.sample_size(10).measurement_time(Duration::from_secs(8));
    g.throughput(Throughput::Elements(20_000));
    for s in scenes() {
        g.bench_function(s.name, |b| {
            b.iter(|| {
                let mut p = planner(&s, 1);
                p.step(UntilNodes { nodes: 20_000, max_iterations: 2_000_000 });
                black_box(p.node_count())
            })
        });
    }
    g.finish();
}

fn bench_repair(c: &mut Criterion) {
    let mut g = c.benchmark_group("repair");
    g.sample_size(30).measurement_time(Duration::from_secs(3));
    for s in scenes() {
        for n in [5_000usize, 20_000] {
            let mut p = grown(&s, 2, n);
            let spots: Vec<Vec3> =
                (0..DROPS).map(|i| drop_spot(&p, s.drop_radius, i, DROPS)).collect();
            let mut next = spots.iter().cycle();
            g.bench_function(format!("{}/{n}", s.name), |b| {
                b.iter_custom(|iters| {
                    (0..iters)
                        .map(|_| {
                            let spot = *next.next().expect("cycles");
                            drop_and_repair(&mut p, s.drop_radius, spot).total()
                        })
                        .sum()
                })
            });
        }
    }
    g.finish();
}

/// Printed figures: median repair, cost after 200 ms vs the reference,
/// memory per node.
fn report(_c: &mut Criterion) {
    println!("\n== printed planner figures ==");
    for s in scenes() {
        // First path over 41 seeds: the distribution is heavy-tailed where
        // corridors are narrow, so its median says more than a mean.
        let mut t: Vec<f64> = (100..141u64)
            .map(|seed| {
                let t0 = Instant::now();
                first_path(&s, seed);
                t0.elapsed().as_secs_f64() * 1e3
            })
            .collect();
        t.sort_by(f64::total_cmp);
        println!(
            "{:14} first path over 41 seeds: median {:.3} ms, p90 {:.3} ms, max {:.3} ms",
            s.name, t[20], t[36], t[40]
        );
        let reference = reference_cost(s.name);
        for n in [5_000usize, 20_000] {
            let mut p = grown(&s, 3, n);
            let spots: Vec<Vec3> =
                (0..DROPS).map(|i| drop_spot(&p, s.drop_radius, i, DROPS)).collect();
            let drops: Vec<Repair> =
                spots.iter().map(|&c| drop_and_repair(&mut p, s.drop_radius, c)).collect();
            println!(
                "{:14} at {:6} nodes (memory {:.0} B/node, path / reference {:.4}):",
                s.name,
                p.node_count(),
                p.memory_bytes() as f64 / p.node_count() as f64,
                p.path().map_or(f64::INFINITY, |q| q.cost) / reference
            );
            print_repairs(&format!("{DROPS} drops along and beside the path"), &drops, reference);
            let moves = crossing(&mut p, s.drop_radius);
            print_repairs("tracked sphere crossing, 1 m/s", &moves, reference);
        }
        // Cost after 200 ms over 21 seeds against the scene's near-optimal
        // reference (tests/data/reference_costs.toml), not a later best of
        // the same run.
        let mut ratios: Vec<f64> = (200..221u64)
            .map(|seed| {
                let mut p = planner(&s, seed);
                let t0 = Instant::now();
                let short = Duration::from_millis(200);
                p.step(|_: &StepProgress| t0.elapsed() >= short);
                p.path().map_or(f64::INFINITY, |q| q.cost / reference)
            })
            .collect();
        ratios.sort_by(f64::total_cmp);
        println!(
            "{:14} cost after 200 ms over 21 seeds / reference {reference:.3} m: median {:.4}, max {:.4}",
            s.name, ratios[10], ratios[20]
        );
    }
}

criterion_group! {
    name = benches;
    // No plots: criterion's plotters backend needs system fonts, and
    // panicked without them on this VM (FontUnavailable).
    config = Criterion::default().without_plots();
    targets = bench_first_path, bench_grow, bench_repair, report
}
criterion_main!(benches);
