//! `rrtqx-ground report DIR... [--json]`: the result.json files of one or
//! more result folders (a run's own folder, or a folder of runs, e.g. one
//! per shard) merged into one Markdown table, or one JSON array, on stdout.
//! `run` prints the same table at its end.

use crate::commands::EXIT_BAD_INPUT;
use serde_json::Value;
use std::path::{Path, PathBuf};

#[derive(clap::Args, Debug, Clone)]
pub struct ReportArgs {
    /// Result folders: DIR/result.json, or DIR/*/result.json (a folder with
    /// neither is an error; a result found twice counts once).
    #[arg(required = true, value_name = "DIR")]
    pub dirs: Vec<PathBuf>,
    /// Print one JSON array instead of a Markdown table.
    #[arg(long)]
    pub json: bool,
}

/// Every result.json under `dir` (itself, or one level down), sorted by
/// path; a folder with none is an error (a mistyped folder, or one a level
/// too high).
fn result_files(dir: &Path) -> Result<Vec<PathBuf>, String> {
    let own = dir.join("result.json");
    if own.is_file() {
        return Ok(vec![own]);
    }
    let entries = std::fs::read_dir(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path().join("result.json")))
        .filter(|p| p.is_file())
        .collect();
    if files.is_empty() {
        return Err(format!("{}: no result.json in it or its folders", dir.display()));
    }
    files.sort();
    Ok(files)
}

/// A result.json: an object naming its scenario and seed.
fn read_result(p: &Path) -> Result<Value, String> {
    let text = std::fs::read_to_string(p).map_err(|e| format!("{}: {e}", p.display()))?;
    let v: Value = serde_json::from_str(&text).map_err(|e| format!("{}: {e}", p.display()))?;
    if !(v["scenario"].is_string() && v["seed"].is_u64()) {
        return Err(format!("{}: not a run's result (no scenario and seed)", p.display()));
    }
    Ok(v)
}

pub fn run(args: &ReportArgs) -> i32 {
    let all = match run_collect(args) {
        Ok(all) => all,
        Err(e) => {
            eprintln!("rrtqx-ground report: {e}");
            return EXIT_BAD_INPUT;
        }
    };
    if args.json {
        println!("{}", Value::Array(all));
    } else {
        print!("{}", markdown(&all));
    }
    0
}

/// Every result of the folders, each file once.
fn run_collect(args: &ReportArgs) -> Result<Vec<Value>, String> {
    let mut files: Vec<PathBuf> = Vec::new();
    let mut seen: Vec<PathBuf> = Vec::new();
    for dir in &args.dirs {
        // The same folder twice (or a run's folder and its parent) counts once.
        for f in result_files(dir)? {
            let key = f.canonicalize().unwrap_or_else(|_| f.clone());
            if !seen.contains(&key) {
                seen.push(key);
                files.push(f);
            }
        }
    }
    files.iter().map(|f| read_result(f)).collect()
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

#[cfg(test)]
mod tests {
    use super::*;

    fn folder(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("rrtqx-report-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_folder_without_results_or_with_a_foreign_json_is_an_error() {
        let empty = folder("empty");
        assert!(result_files(&empty).unwrap_err().contains("no result.json"));
        let run = empty.join("lab-s1");
        std::fs::create_dir_all(&run).unwrap();
        std::fs::write(run.join("result.json"), "[1, 2, 3]").unwrap();
        let files = result_files(&empty).unwrap();
        assert!(read_result(&files[0]).unwrap_err().contains("not a run's result"));
        std::fs::write(run.join("result.json"), r#"{"scenario": "lab", "seed": 1}"#).unwrap();
        assert_eq!(read_result(&files[0]).unwrap()["seed"], 1);
        let _ = std::fs::remove_dir_all(&empty);
    }

    #[test]
    fn the_same_folder_twice_is_reported_once() {
        let d = folder("twice");
        let run = d.join("lab-s1");
        std::fs::create_dir_all(&run).unwrap();
        std::fs::write(run.join("result.json"), r#"{"scenario": "lab", "seed": 1}"#).unwrap();
        let args = ReportArgs { dirs: vec![d.clone(), d.clone(), run], json: true };
        assert_eq!(run_collect(&args).map(|v| v.len()), Ok(1));
        let _ = std::fs::remove_dir_all(&d);
    }
}
