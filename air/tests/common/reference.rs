//! The near-optimal reference costs of `tests/data/reference_costs.toml`
//! (issue 11), shared by the planner cost test and the planner bench.

use std::path::Path;

/// The reference cost (m) of a scene's first goto.
pub fn reference_cost(scene: &str) -> f64 {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/reference_costs.toml");
    let text = std::fs::read_to_string(&path).expect("reference costs");
    let table: toml::Table = toml::from_str(&text).expect("reference costs parse");
    table[scene]["cost_m"].as_float().expect("cost_m")
}
