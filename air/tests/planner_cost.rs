//! Path cost against the near-optimal references of
//! `tests/data/reference_costs.toml` (issue 11): the path read after a fixed
//! number of iterations past the first path, on the lab, forest and maze;
//! the path repaired after each map step against the changed map's own
//! reference; and what informed sampling buys at equal iterations. Iterations, not time:
//! deterministic; `rrtqx-air plan --json` gives the 200 ms figures
//! (BENCHMARKS.md).

mod common;

use common::reference::{changed_map_costs, reference_cost};
use common::ScenarioProblem;
use rrtqx_air::planner::{PlannerConfig, Rrtx, StepProgress};

/// A planner grown to its first path and `extra` more iterations, its path
/// checked by brute force.
fn grown(problem: &ScenarioProblem, config: &PlannerConfig, seed: u64, extra: usize) -> Rrtx {
    let mut p = problem.planner(config.clone(), seed);
    p.step(|q: &StepProgress| q.has_path || q.iterations >= 60_000);
    assert!(p.has_path(), "seed {seed}: no path");
    p.step(|q: &StepProgress| q.iterations >= extra);
    problem.check(&p).unwrap();
    p
}

/// Path costs over seeds 0..seeds after the first path and `extra` more
/// iterations, sorted.
fn costs(scene: &str, seeds: u64, extra: usize, informed_fraction: f64) -> Vec<f64> {
    let problem = ScenarioProblem::load(&format!("{scene}.toml"));
    let config = PlannerConfig { informed_fraction, ..PlannerConfig::for_arena(&problem.arena) };
    let mut out: Vec<f64> =
        (0..seeds).map(|seed| grown(&problem, &config, seed, extra).path().unwrap().cost).collect();
    out.sort_by(f64::total_cmp);
    out
}

fn median(v: &[f64]) -> f64 {
    v[v.len() / 2]
}

/// 40 000 iterations past the first path and the median of 21 seeds is
/// within 3 % of the reference on each scene (lab 1.026, forest 1.013, maze
/// 1.011 when written). With the returned path shortcut between tree
/// vertices only (one pass, no string pulling) the lab's median was 1.042
/// (1.029–1.074) and the test failed: the corners the tree's vertices leave
/// are what is cut.
#[test]
fn costs_come_within_three_percent_of_the_reference() {
    for scene in ["lab-21-boxes", "forest-200", "maze-3-level"] {
        let reference = reference_cost(scene);
        let c = costs(scene, 21, 40_000, PlannerConfig::default().informed_fraction);
        let ratios: Vec<f64> = c.iter().map(|c| c / reference).collect();
        eprintln!("{scene}: cost / reference {ratios:.4?}");
        assert!(c[0] >= reference * 0.995, "{scene}: {} below the reference {reference}", c[0]);
        assert!(median(&c) <= 1.03 * reference, "{scene}: {ratios:.4?}");
    }
}

/// Each map step of the lab's box drop, the forest and the maze repaired
/// (no growth after it, as `rrtqx-air plan` does) on trees 20 000 iterations
/// past their first path: over 21 seeds the median repaired cost is within
/// 5 % of the changed map's own reference, a fresh long run on that map
/// (`after_step` in the references), and where that map has no way through
/// no seed claims one.
#[test]
fn repaired_paths_come_within_five_percent_of_the_changed_maps_reference() {
    for scene in ["lab-box-drop", "forest-200", "maze-3-level"] {
        let problem = ScenarioProblem::load(&format!("{scene}.toml"));
        let config = PlannerConfig::for_arena(&problem.arena);
        let runs: Vec<Vec<(usize, Option<f64>)>> = (0..21)
            .map(|seed| problem.apply_map_steps(&mut grown(&problem, &config, seed, 20_000)))
            .collect();
        for (k, (step, reference)) in changed_map_costs(scene).into_iter().enumerate() {
            let mut c: Vec<f64> = runs
                .iter()
                .map(|r| {
                    assert_eq!(r[k].0, step, "{scene}: the references' steps");
                    r[k].1.unwrap_or(f64::INFINITY)
                })
                .collect();
            c.sort_by(f64::total_cmp);
            if reference.is_infinite() {
                assert!(c[0].is_infinite(), "{scene} step {step}: a path through a closed map");
                continue;
            }
            let ratios: Vec<f64> = c.iter().map(|c| c / reference).collect();
            eprintln!("{scene} after step {step}: cost / changed reference {ratios:.4?}");
            assert!(c[0] >= reference * 0.995, "{scene} step {step}: below {reference}");
            assert!(median(&c) <= 1.05 * reference, "{scene} step {step}: {ratios:.4?}");
        }
    }
}

/// In the forest the path is nearly straight, so the informed set is a thin
/// spheroid round it: at equal iterations its samples lower the cost. With
/// the sampler returning nothing the two are equal.
#[test]
fn informed_samples_lower_the_forest_cost_at_equal_iterations() {
    let uniform = costs("forest-200", 7, 40_000, 0.0);
    let informed = costs("forest-200", 7, 40_000, 0.5);
    eprintln!("forest: uniform {uniform:.3?}, informed {informed:.3?}");
    assert!(median(&informed) < median(&uniform) - 0.1, "{informed:?} vs {uniform:?}");
}
