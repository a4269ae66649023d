//! The soak (issue 12), short: `rrtqx-ground soak --flights 5` against one
//! long-lived sim and air in lockstep — every flight lands where it took
//! off, nothing touched, no child left behind. The 200-flight soak and its
//! memory figures are in RELIABILITY.md.

use crate::support::*;
use std::time::Duration;

#[test]
fn five_flights_in_a_row_against_the_same_processes_all_land_and_nothing_leaks() {
    let out = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("soak-{}", std::process::id()));
    let o = ground_cmd(
        &[
            "soak".into(),
            repo_path("scenarios/soak-shuttle.toml").display().to_string(),
            "--flights".into(),
            "5".into(),
            "--json".into(),
            "--out".into(),
            out.display().to_string(),
        ],
        Duration::from_secs(240),
    );
    let v: serde_json::Value = serde_json::from_str(text(&o.stdout).trim())
        .unwrap_or_else(|e| panic!("soak JSON: {e}: {}", said(&o)));
    assert_eq!(o.status.code(), Some(0), "{v}");
    assert_eq!(v["pass"], true, "{v}");
    assert_eq!(v["flights"], 5, "{v}");
    assert_eq!(v["failures"], 0, "{v}");
    assert_eq!(v["collisions"], 0, "{v}");
    assert_eq!(v["boundary_violations"], 0, "{v}");
    assert_eq!(v["leaked_pids"], serde_json::json!([]), "{v}");
    for p in ["air", "sim"] {
        let first = v["rss_kb"][p]["first"].as_u64().unwrap_or(0);
        let last = v["rss_kb"][p]["last"].as_u64().unwrap_or(0);
        assert!(first > 1000 && last > 1000, "{p}'s memory not read: {v}");
    }
    // Each flight is a whole takeoff-to-landing script: five of them take
    // five times its sim time.
    assert!(v["sim_time_s"].as_f64().unwrap() > 5.0 * 10.0, "{v}");
    let _ = std::fs::remove_dir_all(&out);
}
