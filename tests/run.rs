//! `rrtqx-ground run` end to end: two scenarios flown in lockstep two at a
//! time, their result.json files (the contract of ARCHITECTURE.md), a step
//! refused as its scenario expects, a shard, and `report` merging them.

mod support;

use std::time::Duration;
use support::{bin, ground_cmd_at, ground_with_late_peers, repo_path, said, text};

const KEYS: [&str; 20] = [
    "scenario",
    "seed",
    "outcome",
    "expected",
    "pass",
    "sim_time_s",
    "wall_s",
    "collisions",
    "boundary_violations",
    "min_clearance_m",
    "path_length_m",
    "tracking_rms_m",
    "tracking_cost",
    "final_error_m",
    "replans",
    "max_repair_ms",
    "controller_update_us_p50",
    "controller_update_us_p99",
    "link_bytes_per_s",
    "rejections",
];

fn ground<S: AsRef<str>>(args: &[S]) -> (Option<i32>, serde_json::Value, String) {
    ground_at(&bin("rrtqx-ground"), args)
}

fn ground_at<S: AsRef<str>>(
    exe: &std::path::Path,
    args: &[S],
) -> (Option<i32>, serde_json::Value, String) {
    let args: Vec<String> = args.iter().map(|s| s.as_ref().to_string()).collect();
    let o = ground_cmd_at(exe, &args, Duration::from_secs(300));
    let out = text(&o.stdout);
    let v = serde_json::from_str(out.trim()).unwrap_or(serde_json::Value::Null);
    (o.status.code(), v, said(&o))
}

#[test]
fn run_flies_scenarios_in_lockstep_and_writes_their_results() {
    let out = std::env::temp_dir().join(format!("rrtqx-run-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let lab = repo_path("scenarios/lab-21-boxes.toml").display().to_string();
    let refused = repo_path("scenarios/goal-in-obstacle.toml").display().to_string();
    let o = out.display().to_string();
    let args: Vec<String> = ["run", &lab, &refused, "--jobs", "2", "--json", "--out", &o]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let (code, v, all) = ground(&args);
    let results = v.as_array().unwrap_or_else(|| panic!("stdout is not one JSON array: {all}"));
    assert_eq!(code, Some(0), "{all}");
    assert_eq!(results.len(), 2, "{v}");
    assert_eq!(results[0]["scenario"], "lab-21-boxes", "in the order given");
    assert_eq!(results[1]["scenario"], "goal-in-obstacle");
    for r in results {
        for k in KEYS {
            assert!(r.get(k).is_some(), "result lacks {k}: {r}");
        }
        assert_eq!(r["pass"], true, "{r}");
        assert_eq!(r["outcome"], "landed", "{r}");
        assert_eq!(r["collisions"], 0, "{r}");
        assert!(r["tracking_cost"].as_f64().unwrap() > 0.0, "{r}");
        assert!(r["controller_update_us_p50"].as_f64().unwrap() > 0.0, "{r}");
        // The telemetry diet: at most 50 kB/s per vehicle, the viewer fed.
        let rate = r["link_bytes_per_s"].as_f64().unwrap();
        assert!(rate > 1000.0 && rate <= 50_000.0, "link_bytes_per_s {rate}: {r}");
    }
    // `expected` is the `[expect]` table as the file writes it (an integer
    // `within_s` stays an integer).
    let lab_table: toml::Table = std::fs::read_to_string(&lab).unwrap().parse().unwrap();
    assert_eq!(results[0]["expected"], serde_json::to_value(&lab_table["expect"]).unwrap());
    assert_eq!(results[0]["expected"]["within_s"], 120, "{}", results[0]["expected"]);
    assert_eq!(
        results[1]["rejections"],
        serde_json::json!([{"step": 1, "reason": "goal_in_obstacle"}])
    );
    for dir in ["lab-21-boxes-s1", "goal-in-obstacle-s1"] {
        let file = out.join(dir).join("result.json");
        let on_disk: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&file).expect("result.json")).unwrap();
        assert!(results.contains(&on_disk), "{} differs from stdout", file.display());
        assert!(out.join(dir).join("air.log").exists() && out.join(dir).join("sim.log").exists());
    }
    // report merges the folders back into the same results.
    let (code, merged, all) = ground(&["report".into(), o.clone(), "--json".into()]);
    assert_eq!(code, Some(0), "{all}");
    assert_eq!(merged.as_array().map(|a| a.len()), Some(2), "{merged}");

    // Shard 2 of 2 takes the second run only; a failed expectation exits 1.
    let strict = out.join("strict.toml");
    let text = std::fs::read_to_string(repo_path("scenarios/goal-in-obstacle.toml")).unwrap();
    let unexpected = text.replace("expect_rejected = \"goal_in_obstacle\"\n", "");
    std::fs::write(&strict, unexpected.replace("name = \"goal-in-obstacle\"", "name = \"strict\""))
        .unwrap();
    let shard_out = out.join("shard");
    let args: Vec<String> = [
        "run",
        &lab,
        &strict.display().to_string(),
        "--shard",
        "2/2",
        "--json",
        "--out",
        &shard_out.display().to_string(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let (code, v, all) = ground(&args);
    let results = v.as_array().unwrap_or_else(|| panic!("{all}"));
    assert_eq!(results.len(), 1, "{v}");
    assert_eq!(results[0]["scenario"], "strict");
    assert_eq!(results[0]["pass"], false, "a refusal the scenario did not expect fails it: {v}");
    assert_eq!(code, Some(1), "{all}");

    // report merges shard folders: one Markdown table over both, or one
    // JSON array.
    let shard = shard_out.display().to_string();
    let (code, merged, all) = ground(&["report".into(), o.clone(), shard.clone(), "--json".into()]);
    assert_eq!(code, Some(0), "{all}");
    assert_eq!(merged.as_array().map(|a| a.len()), Some(3), "{merged}");
    let table = support::ground_cmd(&["report".into(), o.clone(), shard], Duration::from_secs(60));
    let table = support::text(&table.stdout);
    assert!(table.lines().next().is_some_and(|l| l.starts_with("| scenario")), "{table}");
    for name in ["lab-21-boxes", "goal-in-obstacle", "strict"] {
        assert!(
            table.lines().any(|l| l.starts_with(&format!("| {name} "))),
            "{name} missing: {table}"
        );
    }
    let _ = std::fs::remove_dir_all(&out);
}

/// A result without what may differ between machines: the wall clock and
/// the `_us` timings.
fn decided(mut r: serde_json::Value) -> serde_json::Value {
    if let Some(o) = r.as_object_mut() {
        o.retain(|k, _| k != "wall_s" && !k.ends_with("_us") && !k.contains("_us_"));
    }
    r
}

#[test]
fn a_run_decides_the_same_under_jobs_1_and_jobs_2() {
    decides_the_same_under_jobs_1_and_jobs_2("zenoh");
}

#[test]
fn a_mavlink_run_decides_the_same_under_jobs_1_and_jobs_2() {
    // Over MAVLink the states come by UDP and the tracked sphere by Zenoh,
    // and the arm-and-offboard sequence ran on air's wall clock: lab-crossing
    // and the static lab decided differently on each of 4 seeds, run after
    // run, until the agent's timers ran on the vehicle's clock and each
    // state waited for its step's tracked obstacles (`SensingGate`).
    decides_the_same_under_jobs_1_and_jobs_2("mavlink");
}

fn decides_the_same_under_jobs_1_and_jobs_2(link: &str) {
    // A crate dropped on the path (a repair in flight) and a tracked sphere
    // crossing (sensed obstacles on their own key): what each flight
    // decides must not depend on how many run at once, nor on a peer that
    // starts late (the jobs-2 run's sim listens 1.2 s late, its air 0.4 s:
    // with Zenoh's 1 s / 2 s retries and ground not waiting to be connected
    // to the sim, the drop's path length read 9.2 m of 15.0, the states
    // flown before the connection unseen; the quicker retry alone makes the
    // gap rare, not impossible, and the wait closes it). That sim also
    // re-sends a state after 40 ms without an answer, which a loaded CI
    // machine made happen once in 2 s: traffic counted by arrival then
    // read 42 161 B/s against 42 158.
    let out = std::env::temp_dir().join(format!("rrtqx-det-{link}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    // And a refused goto (the run ends on the refusal, and its flown path
    // once counted the states that had reached ground by then: seed 1 read
    // 0.92234 m in one sweep, 0.92307 m in the next).
    let scenarios = [
        "scenarios/lab-box-drop.toml",
        "scenarios/lab-crossing.toml",
        "scenarios/unreachable-goal.toml",
    ]
    .map(|s| repo_path(s).display().to_string());
    let late = ground_with_late_peers();
    let mut runs = Vec::new();
    for jobs in ["1", "2"] {
        let dir = out.join(format!("jobs{jobs}")).display().to_string();
        let mut args: Vec<String> = vec!["run".into()];
        args.extend(scenarios.iter().cloned());
        args.extend(["--jobs", jobs, "--link", link, "--json", "--out", &dir].map(String::from));
        let exe = if jobs == "2" { late.clone() } else { bin("rrtqx-ground") };
        let (code, v, all) = ground_at(&exe, &args);
        assert_eq!(code, Some(0), "{link}, --jobs {jobs}: {all}");
        let results = v.as_array().unwrap_or_else(|| panic!("{all}")).clone();
        assert_eq!(results.len(), 3, "{v}");
        runs.push(results.into_iter().map(decided).collect::<Vec<_>>());
    }
    for (one, two) in runs[0].iter().zip(&runs[1]) {
        let differ: Vec<String> = one
            .as_object()
            .unwrap()
            .iter()
            .filter(|(k, v)| two.get(k.as_str()) != Some(v))
            .map(|(k, v)| format!("{k}: {v} vs {}", two[k.as_str()]))
            .collect();
        assert!(
            differ.is_empty(),
            "{} decided differently over {link}: {differ:?}",
            one["scenario"]
        );
    }
    let drop = runs[0].iter().find(|r| r["scenario"] == "lab-box-drop").expect("lab-box-drop ran");
    assert!(drop["replans"].as_u64().unwrap() >= 1, "no repair in flight: {drop}");
    let _ = std::fs::remove_dir_all(&out);
    if let Some(dir) = late.parent() {
        let _ = std::fs::remove_dir_all(dir);
    }
}

/// Flies `seeds` seeds of a scenario and asserts each lands with no contact
/// and at least 5 cm from everything.
fn flights_keep_five_cm(scenario: &str, seeds: u32) {
    let name = scenario.trim_start_matches("scenarios/").trim_end_matches(".toml");
    let out = std::env::temp_dir().join(format!("rrtqx-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let scenario = repo_path(scenario).display().to_string();
    let (o, n) = (out.display().to_string(), seeds.to_string());
    let (code, v, all) =
        ground(&["run", &scenario, "--seeds", &n, "--jobs", "2", "--json", "--out", &o]);
    let results = v.as_array().unwrap_or_else(|| panic!("stdout is not one JSON array: {all}"));
    assert_eq!(results.len(), seeds as usize, "{v}");
    for r in results {
        assert_eq!(r["outcome"], "landed", "{r}");
        assert_eq!(r["collisions"], 0, "{r}");
        let clearance = r["min_clearance_m"].as_f64().unwrap();
        assert!(clearance >= 0.05, "{name} seed {}: {clearance:.3} m", r["seed"]);
    }
    assert_eq!(code, Some(0), "{all}");
    let _ = std::fs::remove_dir_all(&out);
}

/// Issue 11: a tracked sphere crossing the corridor at 1 m/s is planned
/// against as the volume it sweeps over the next 1 s. Over 10 seeds every
/// flight lands with no contact and keeps 5 cm from everything (planned
/// against its snapshot instead, seed 8 hit it twice, −0.13 m).
#[test]
fn a_sphere_crossing_the_corridor_at_1_mps_is_avoided_over_ten_seeds() {
    flights_keep_five_cm("scenarios/corridor-crossing.toml", 10);
}

/// The lab's sphere crosses at 0.1 m/s and is re-sent every 5 cm, so every
/// 0.5 s: a sweep horizon of 0.5 s left its far end unguarded just before
/// each send, and seed 2's path, pulled tight round it, came to 3.6 cm.
#[test]
fn the_lab_crossing_keeps_five_cm_with_the_sweep_outlasting_the_sends() {
    flights_keep_five_cm("scenarios/lab-crossing.toml", 3);
}

/// The returned path is string-pulled round the lab's boxes; a vehicle cuts
/// the inside of each corner, so a cut corner keeps 2 cm beyond the
/// inflation (`planner.rrtx.pull_slack_m`). With 1 cm, seed 1 of the tour
/// came to 4.4 cm (it deviated 6.7 cm before its margin grew from 5 cm).
#[test]
fn the_lab_tour_keeps_five_cm_round_pulled_corners() {
    flights_keep_five_cm("scenarios/lab-tour.toml", 2);
}

fn flights_in(file: &std::path::Path) -> u64 {
    let text = std::fs::read_to_string(file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
    let v: serde_json::Value = serde_json::from_str(&text).expect("learned file is JSON");
    v["flights"].as_u64().unwrap_or_else(|| panic!("no flights in {v}"))
}

/// Issue 9's warm start through `run --air-config`: a single run reads and
/// writes the config's `control.learning.learned_file` (relative to the
/// config), so runs in a row chain it; several runs each fly from their own
/// copy in their folder and leave it alone.
#[test]
fn run_chains_the_learned_weights_of_its_air_config() {
    let out = std::env::temp_dir().join(format!("rrtqx-run-learned-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    std::fs::create_dir_all(&out).unwrap();
    let config = out.join("air.toml");
    std::fs::write(&config, "[control.learning]\nlearned_file = \"weights.json\"\n").unwrap();
    let weights = out.join("weights.json");
    let scenario = repo_path("scenarios/goal-in-obstacle.toml").display().to_string();
    let run = |seeds: &str, dir: &str| {
        let args: Vec<String> = [
            "run",
            &scenario,
            "--seeds",
            seeds,
            "--jobs",
            "2",
            "--json",
            "--air-config",
            &config.display().to_string(),
            "--out",
            &out.join(dir).display().to_string(),
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        let (code, v, all) = ground(&args);
        assert_eq!(code, Some(0), "{all}");
        assert!(v.as_array().is_some_and(|a| a.iter().all(|r| r["pass"] == true)), "{v}");
    };
    run("1", "first");
    assert_eq!(flights_in(&weights), 1, "created, then saved at the landing");
    run("1", "second");
    assert_eq!(flights_in(&weights), 2, "the second run starts from the first's");
    run("2", "several");
    assert_eq!(flights_in(&weights), 2, "several runs leave the configured file alone");
    for seed in [1, 2] {
        let copy = out.join(format!("several/goal-in-obstacle-s{seed}/learned.json"));
        assert_eq!(flights_in(&copy), 3, "each run flew from its own copy");
    }
    let _ = std::fs::remove_dir_all(&out);
}

/// Processes whose stdout or stderr is a file in `dir`: the sim and air of
/// a run log there.
fn processes_logging_into(dir: &std::path::Path) -> Vec<u32> {
    let Ok(entries) = std::fs::read_dir("/proc") else { return Vec::new() };
    entries
        .flatten()
        .filter_map(|e| e.file_name().to_str()?.parse::<u32>().ok())
        .filter(|pid| {
            [1, 2].iter().any(|fd| {
                std::fs::read_link(format!("/proc/{pid}/fd/{fd}")).is_ok_and(|p| p.starts_with(dir))
            })
        })
        .collect()
}

#[test]
fn ctrl_c_stops_every_child_and_keeps_the_results_written_so_far() {
    let out = std::env::temp_dir().join(format!("rrtqx-run-int-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let lab = repo_path("scenarios/lab-21-boxes.toml");
    let forest = repo_path("scenarios/forest-200.toml");
    let spawned = std::process::Command::new(bin("rrtqx-ground"))
        .arg("run")
        .args([&lab, &forest])
        .args(["--jobs", "1", "--out"])
        .arg(&out)
        .env("RRTQX_NO_BUILD", "1")
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("spawn rrtqx-ground run");
    // Killed if the test fails before it stops.
    let mut guard = support::ChildGuard { child: Some(spawned), name: "rrtqx-ground".into() };
    let ground = guard.child.as_mut().expect("the child");
    let first = out.join("lab-21-boxes-s1").join("result.json");
    let forest_dir = out.join("forest-200-s1");
    let flying = support::wait_until(Duration::from_secs(180), || {
        first.exists() && processes_logging_into(&forest_dir).len() >= 2
    });
    assert!(flying, "the lab run did not end, or the forest's sim and air did not start");
    // SAFETY: plain kill(2) on our own child's pid.
    unsafe { libc::kill(ground.id() as i32, libc::SIGINT) };
    let status = support::wait_bounded(ground, Duration::from_secs(30));
    let left = processes_logging_into(&forest_dir);
    for pid in &left {
        // SAFETY: kill(2) on a leaked child of this test's run.
        unsafe { libc::kill(*pid as i32, libc::SIGKILL) };
    }
    drop(guard);
    assert_eq!(status.and_then(|s| s.code()), Some(130), "exit status after Ctrl-C");
    assert!(left.is_empty(), "children left running after Ctrl-C: {left:?}");
    let lab: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&first).expect("the lab's result")).unwrap();
    assert_eq!(lab["pass"], true, "the finished run's result is kept: {lab}");
    if let Ok(text) = std::fs::read_to_string(forest_dir.join("result.json")) {
        let forest: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(forest["outcome"], "aborted", "{forest}");
    }
    let _ = std::fs::remove_dir_all(&out);
}
