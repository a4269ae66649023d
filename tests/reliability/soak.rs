//! The soak (issue 12), short: `rrtqx-ground soak --flights 5` against one
//! long-lived sim and air in lockstep — every flight lands where it took
//! off, nothing touched, no child left behind. The 200-flight soak and its
//! memory figures are in RELIABILITY.md, and an ignored test runs it
//! (`cargo test --test reliability -- --ignored the_full_soak`, about five
//! minutes). And a flight that fails is followed by a reset, so the next
//! one starts from the ground.

use crate::support::*;
use std::time::Duration;

/// `rrtqx-ground soak SCENARIO --flights N --json --out OUT`, its JSON.
fn soak(scenario: &std::path::Path, flights: u32, out: &std::path::Path) -> serde_json::Value {
    // About 2.5 s a flight on this machine; a minute to spare for set-up.
    let limit = Duration::from_secs(60 + 5 * u64::from(flights));
    let o = ground_cmd(
        &[
            "soak".into(),
            scenario.display().to_string(),
            "--flights".into(),
            flights.to_string(),
            "--json".into(),
            "--out".into(),
            out.display().to_string(),
        ],
        limit,
    );
    let v: serde_json::Value = serde_json::from_str(text(&o.stdout).trim())
        .unwrap_or_else(|e| panic!("soak JSON: {e}: {}", said(&o)));
    let pass = v["pass"] == true;
    assert_eq!(o.status.code(), Some(if pass { 0 } else { 1 }), "{v}");
    v
}

/// A soak of `flights` that passed whole: every flight landed, nothing
/// touched or leaked, memory read after flight `mark` and after the last.
/// Returns air's and sim's (first, last) resident memory in kB.
fn passed_clean(v: &serde_json::Value, flights: u32, mark: u32) -> [(f64, f64); 2] {
    assert_eq!(v["pass"], true, "{v}");
    assert_eq!(v["flights"], flights, "{v}");
    assert_eq!(v["failures"], 0, "{v}");
    assert_eq!(v["collisions"], 0, "{v}");
    assert_eq!(v["boundary_violations"], 0, "{v}");
    assert_eq!(v["leaked_pids"], serde_json::json!([]), "{v}");
    assert_eq!(v["leaked_ports"], serde_json::json!([]), "{v}");
    ["air", "sim"].map(|p| {
        assert_eq!(v["rss_kb"][p]["after_flight"], mark, "{v}");
        let kb = |k: &str| v["rss_kb"][p][k].as_f64().unwrap_or(0.0);
        let (first, last) = (kb("first"), kb("last"));
        assert!(first > 1000.0 && last > 1000.0, "{p}'s memory not read: {v}");
        eprintln!("{p}: {first} kB after flight {mark}, {last} kB after flight {flights}");
        (first, last)
    })
}

fn out_dir(what: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("soak-{what}-{}", std::process::id()))
}

#[test]
fn five_flights_in_a_row_against_the_same_processes_all_land_and_nothing_leaks() {
    let out = out_dir("five");
    let v = soak(&repo_path("scenarios/soak-shuttle.toml"), 5, &out);
    // Memory from the first flight to the fifth, within the soak's 5 %
    // (its pass): read after different flights, not the fifth twice.
    passed_clean(&v, 5, 1);
    // Each flight is a whole takeoff-to-landing script: five of them take
    // five times its sim time.
    assert!(v["sim_time_s"].as_f64().unwrap() > 5.0 * 10.0, "{v}");
    // One line per flight in flights.jsonl, each with that flight's own
    // path (the shuttle's ~10 m, not the sum of every flight so far) and
    // air's learning telemetry.
    let log = std::fs::read_to_string(out.join("flights.jsonl")).expect("flights.jsonl");
    let lines: Vec<serde_json::Value> =
        log.lines().map(|l| serde_json::from_str(l).expect("a JSON line")).collect();
    assert_eq!(lines.len(), 5, "{log}");
    for (i, f) in lines.iter().enumerate() {
        assert_eq!(f["flight"], i + 1, "{f}");
        assert_eq!(f["outcome"], "landed", "{f}");
        let path = f["path_length_m"].as_f64().unwrap_or(0.0);
        assert!((5.0..20.0).contains(&path), "flight {}: {path} m flown", i + 1);
        assert!(f["learning"]["tracked_s"].as_f64().unwrap_or(0.0) > 5.0, "{f}");
    }
    let _ = std::fs::remove_dir_all(&out);
}

/// Issue 12's soak as written: 200 flights, memory of air and sim within
/// 5 % from flight 10 to flight 200 (the soak's own pass), 0 failures,
/// nothing leaked.
#[test]
#[ignore = "the full soak (200 flights, about five minutes): RELIABILITY.md"]
fn the_full_soak() {
    let out = out_dir("full");
    let v = soak(&repo_path("scenarios/soak-shuttle.toml"), 200, &out);
    for (p, (first, last)) in ["air", "sim"].iter().zip(passed_clean(&v, 200, 10)) {
        assert!(last <= 1.05 * first, "{p}'s memory grew: {v}");
    }
    let _ = std::fs::remove_dir_all(&out);
}

/// The shuttle with too little time (6 s, with the script's 5 s of grace
/// 11 s, of a ~17 s flight; 12 s left 17 s, which a learned flight of
/// 16.95 s beat): every flight times out in the air. Without the reset the next takeoff would find air
/// still flying and be refused (wrong_mode), and so on down the soak.
#[test]
fn after_a_failed_flight_the_soak_resets_the_vehicle_so_the_next_starts_clean() {
    let out = out_dir("reset");
    std::fs::create_dir_all(&out).expect("the out folder");
    let shuttle = std::fs::read_to_string(repo_path("scenarios/soak-shuttle.toml"))
        .expect("the soak scenario");
    assert!(shuttle.contains("within_s = 60"), "the shuttle's time limit moved");
    let short = out.join("soak-short.toml");
    std::fs::write(&short, shuttle.replace("within_s = 60", "within_s = 6"))
        .expect("the short scenario");
    let v = soak(&short, 3, &out.join("logs"));
    assert_eq!(v["pass"], false, "{v}");
    assert_eq!(v["failures"], 3, "{v}");
    for f in v["failed"].as_array().expect("failed flights") {
        assert_eq!(f["outcome"], "timeout", "a failure cascaded: {v}");
        assert_eq!(f["unexpected"], serde_json::json!([]), "a step was refused: {v}");
        let reset = f["reset"].as_str().unwrap_or("");
        // Landed, or refused as air was already landing, then settled.
        assert!(["landed", "rejected"].contains(&reset), "{v}");
    }
    assert_eq!(v["collisions"], 0, "{v}");
    assert_eq!(v["leaked_pids"], serde_json::json!([]), "{v}");
    assert_eq!(v["leaked_ports"], serde_json::json!([]), "{v}");
    let _ = std::fs::remove_dir_all(&out);
}
