//! The near-optimal reference costs of `tests/data/reference_costs.toml`
//! (issue 11), shared by the planner cost test and the planner bench.

use std::path::Path;

fn scene_table(scene: &str) -> toml::Table {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/reference_costs.toml");
    let text = std::fs::read_to_string(&path).expect("reference costs");
    let mut table: toml::Table = toml::from_str(&text).expect("reference costs parse");
    match table.remove(scene) {
        Some(toml::Value::Table(t)) => t,
        _ => panic!("no reference for {scene}"),
    }
}

/// The reference cost (m) of a scene's first goto.
pub fn reference_cost(scene: &str) -> f64 {
    scene_table(scene)["cost_m"].as_float().expect("cost_m")
}

/// The reference cost (m) of the first goto on the map as it is after each
/// map step: (step index, cost; infinite where no path exists).
#[allow(dead_code)] // the bench reads the first goto's only
pub fn changed_map_costs(scene: &str) -> Vec<(usize, f64)> {
    let t = scene_table(scene);
    let events = t["after_step"].as_array().expect("after_step");
    events
        .iter()
        .map(|e| {
            let step = e["step"].as_integer().expect("step") as usize;
            (step, e["cost_m"].as_float().expect("cost_m"))
        })
        .collect()
}
