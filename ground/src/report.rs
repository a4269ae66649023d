//! `rrtqx-ground report DIR... [--json]`: the result.json files of one or
//! more result folders (a run's own folder, or a folder of runs, e.g. one
//! per shard) merged into one Markdown table, or one JSON array, on stdout.
//! `run` prints the same table at its end.

use crate::commands::EXIT_BAD_INPUT;
use serde_json::Value;
use std::path::{Path, PathBuf};

#[derive(clap::Args, Debug, Clone)]
pub struct ReportArgs {
    /// Result folders: DIR/result.json, or DIR/*/result.json.
    #[arg(required = true, value_name = "DIR")]
    pub dirs: Vec<PathBuf>,
    /// Print one JSON array instead of a Markdown table.
    #[arg(long)]
    pub json: bool,
}

/// Every result.json under `dir` (itself, or one level down), sorted by path.
fn results_in(dir: &Path) -> Result<Vec<Value>, String> {
    let read = |p: &Path| -> Result<Value, String> {
        let text = std::fs::read_to_string(p).map_err(|e| format!("{}: {e}", p.display()))?;
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", p.display()))
    };
    let own = dir.join("result.json");
    if own.is_file() {
        return Ok(vec![read(&own)?]);
    }
    let entries = std::fs::read_dir(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path().join("result.json")))
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    files.iter().map(|p| read(p)).collect()
}

pub fn run(args: &ReportArgs) -> i32 {
    let mut all = Vec::new();
    for dir in &args.dirs {
        match results_in(dir) {
            Ok(r) => all.extend(r),
            Err(e) => {
                eprintln!("rrtqx-ground report: {e}");
                return EXIT_BAD_INPUT;
            }
        }
    }
    if args.json {
        println!("{}", Value::Array(all));
    } else {
        print!("{}", markdown(&all));
    }
    0
}

fn cell(v: &Value, digits: usize) -> String {
    match v {
        Value::Null => "-".into(),
        Value::Number(n) if n.is_f64() => format!("{:.digits$}", n.as_f64().unwrap_or(f64::NAN)),
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// One row per result.
pub fn markdown(results: &[Value]) -> String {
    let mut out = String::from(
        "| scenario | seed | outcome | pass | sim s | collisions | min clearance m | path m | tracking RMS m | final error m | replans | max repair ms |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in results {
        let pass = if r["pass"] == true { "yes" } else { "**no**" };
        out.push_str(&format!(
            "| {} | {} | {} | {pass} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
            cell(&r["scenario"], 0),
            cell(&r["seed"], 0),
            cell(&r["outcome"], 0),
            cell(&r["sim_time_s"], 1),
            cell(&r["collisions"], 0),
            cell(&r["min_clearance_m"], 3),
            cell(&r["path_length_m"], 2),
            cell(&r["tracking_rms_m"], 3),
            cell(&r["final_error_m"], 3),
            cell(&r["replans"], 0),
            cell(&r["max_repair_ms"], 2),
        ));
    }
    out
}
