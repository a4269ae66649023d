//! Benchmarks of the RRTˣ replanner on the three scenes (lab-21-boxes,
//! forest-200, maze-3-level):
//! - `first_path/<scene>`: construction + growth until a first path exists
//!   (a new seed each iteration);
//! - `grow_20k/<scene>`: growth from scratch to 20 000 nodes (throughput in
//!   nodes/s);
//! - `repair/<scene>/<n>`: repair (+ path extraction) after a sphere is dropped
//!   on the middle of the current path of an n-node tree (untimed between
//!   iterations: the sphere is removed again and the tree settled);
//! - printed, not criterion: the first-path median over 41 seeds, the
//!   median repair time over 51 drops, the cost after 200 ms over 21 seeds
//!   relative to the scene's near-optimal reference
//!   (`tests/data/reference_costs.toml`), and memory per node
//!   (`Rrtx::memory_bytes() / node_count()`: capacities of the node store,
//!   neighbour and child sets, queue and scratch, plus a kd-tree estimate).

#[path = "../tests/common/reference.rs"]
mod reference;

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use reference::reference_cost;
use rrtqx_air::planner::{PlannerConfig, Rrtx, StepProgress, UntilNodes};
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

fn scenes() -> Vec<Scene> {
    vec![scene("lab-21-boxes", 0.25), scene("forest-200", 1.0), scene("maze-3-level", 0.6)]
}

fn planner(s: &Scene, seed: u64) -> Rrtx {
    let arena = s.scenario.arena();
    Rrtx::new(
        PlannerConfig::for_arena(&arena),
        arena,
        &s.scenario.obstacles,
        s.scenario.vehicle_radius(),
        s.start,
        s.goal,
        seed,
    )
    .expect("valid problem")
}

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

/// The point halfway along the current path.
fn path_middle(p: &Rrtx) -> Vec3 {
    let path = p.path().expect("a path");
    let w = &path.waypoints;
    let mut left = 0.5 * path.cost;
    for s in w.windows(2) {
        let l = (s[1] - s[0]).norm();
        if left <= l {
            return s[0] + (s[1] - s[0]) * (left / l);
        }
        left -= l;
    }
    w[w.len() - 1]
}

/// Drop a sphere on the middle of the path, repair, read the path; returns
/// the repair time. Untimed around it: the tree is settled first (every
/// node consistent, so each drop starts from the same kind of tree and its
/// time is its own repair, not work left queued by the previous removal),
/// and the sphere is removed again afterwards.
fn drop_and_repair(p: &mut Rrtx, radius: f64) -> Duration {
    p.settle();
    let c = path_middle(p);
    let o = Obstacle::new("drop", Shape::Sphere { radius }, c);
    let t = Instant::now();
    p.add_obstacle(o).expect("valid obstacle");
    black_box(p.path());
    let dt = t.elapsed();
    p.remove_obstacle("drop");
    dt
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
            g.bench_function(format!("{}/{n}", s.name), |b| {
                b.iter_custom(|iters| {
                    (0..iters).map(|_| drop_and_repair(&mut p, s.drop_radius)).sum()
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
        for n in [5_000usize, 20_000] {
            let mut p = grown(&s, 3, n);
            let mut t: Vec<f64> = (0..51)
                .map(|_| drop_and_repair(&mut p, s.drop_radius).as_secs_f64() * 1e3)
                .collect();
            t.sort_by(f64::total_cmp);
            println!(
                "{:14} repair at {:6} nodes: median {:.3} ms, p90 {:.3} ms, max {:.3} ms; memory {:.0} B/node",
                s.name,
                p.node_count(),
                t[25],
                t[45],
                t[50],
                p.memory_bytes() as f64 / p.node_count() as f64
            );
        }
        // Cost after 200 ms over 21 seeds against the scene's near-optimal
        // reference (tests/data/reference_costs.toml), not a later best of
        // the same run.
        let reference = reference_cost(s.name);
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
