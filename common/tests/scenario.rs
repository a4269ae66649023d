//! The scenario contract: the shipped files load, and every kind of mistake
//! is reported with its file, field and reason.

use rrtqx_common::scenario::{Command, Scenario};
use std::path::{Path, PathBuf};

fn scenarios_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios")
}

const BASE: &str = r#"
name = "t"
[arena]
min = [0.0, 0.0, 0.0]
max = [10.0, 10.0, 3.0]
[vehicle]
radius = 0.2
start = [1.0, 1.0, 0.0]
[[obstacle]]
id = "b"
kind = "box"
center = [5.0, 5.0, 1.0]
half_extents = [0.5, 0.5, 1.0]
[[step]]
command = "takeoff"
altitude = 1.0
[[step]]
command = "goto"
position = [8.0, 8.0, 1.0]
"#;

fn parse(text: &str) -> Result<Scenario, String> {
    Scenario::parse(text, Path::new("mem.toml")).map_err(|e| e.to_string())
}

#[test]
fn every_shipped_scenario_loads() {
    let mut n = 0;
    for entry in std::fs::read_dir(scenarios_dir()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            Scenario::load(&path).unwrap_or_else(|e| panic!("{e}"));
            n += 1;
        }
    }
    assert!(n >= 1);
}

#[test]
fn the_lab_is_the_seeds_lab() {
    let s = Scenario::load(&scenarios_dir().join("lab-21-boxes.toml")).unwrap();
    assert_eq!(s.obstacles.len(), 21);
    assert_eq!(s.arena().max, [4.2672, 4.8768, 1.3]);
    assert_eq!(s.vehicle_radius(), 0.2);
    // The seed's far corner, (4.0, 4.6, 1.0), is 6.7 cm beyond the vehicle
    // radius from two walls: inside the clearance floor. Ours keeps 0.35 m
    // (radius + floor + the largest margin) from every face.
    assert_eq!(s.first_goal().unwrap(), rrtqx_common::geometry::Vec3::new(3.9, 4.5, 0.95));
    // Boxes are taller than the ceiling allows the vehicle to clear.
    let top =
        s.obstacles.iter().map(|o| o.center[2] + o.shape.half_extents()[2]).fold(0.0, f64::max);
    assert!(top + 2.0 * s.vehicle_radius() > s.arena().max[2]);
    assert!(matches!(s.steps[0].command, Command::Takeoff { altitude } if altitude == 1.0));
    assert!(matches!(s.steps.last().unwrap().command, Command::Land));
}

#[test]
fn base_is_valid() {
    let s = parse(BASE).unwrap();
    assert_eq!(s.steps.len(), 2);
}

fn assert_error(text: &str, field: &str, reason: &str) {
    let e = parse(text).unwrap_err();
    assert!(e.starts_with("mem.toml: "), "{e}");
    assert!(e.contains(field), "expected field '{field}' in: {e}");
    assert!(e.contains(reason), "expected '{reason}' in: {e}");
}

#[test]
fn unknown_kind() {
    assert_error(
        &BASE.replace("kind = \"box\"", "kind = \"torus\""),
        "obstacle[0].kind",
        "unknown kind 'torus'",
    );
}

#[test]
fn non_positive_size() {
    assert_error(
        &BASE.replace("[0.5, 0.5, 1.0]", "[0.5, 0.0, 1.0]"),
        "obstacle[0].half_extents",
        "positive",
    );
}

#[test]
fn obstacle_outside_the_arena() {
    assert_error(
        &BASE.replace("[5.0, 5.0, 1.0]", "[15.0, 5.0, 1.0]"),
        "obstacle[0].center",
        "outside the arena",
    );
}

#[test]
fn goal_outside_the_arena() {
    assert_error(
        &BASE.replace("[8.0, 8.0, 1.0]", "[8.0, 8.0, 5.0]"),
        "step[1].position",
        "outside the arena",
    );
}

#[test]
fn start_inside_an_obstacle() {
    assert_error(
        &BASE.replace("[1.0, 1.0, 0.0]", "[5.0, 5.0, 0.0]"),
        "vehicle.start",
        "inside obstacle 'b'",
    );
}

#[test]
fn unknown_step_command() {
    assert_error(
        &BASE.replace("command = \"takeoff\"", "command = \"barrel-roll\""),
        "step[0].command",
        "unknown step command",
    );
}

#[test]
fn missing_step_field() {
    assert_error(
        &BASE.replace("position = [8.0, 8.0, 1.0]", ""),
        "step[1].position",
        "needs position",
    );
}

#[test]
fn syntax_errors_name_the_line() {
    assert_error(&BASE.replace("radius = 0.2", "radius = "), "line", "");
}

#[test]
fn unknown_keys_are_errors_that_name_them() {
    for (table_line, key) in [
        ("name = \"t\"", "colour"),
        ("[arena]", "colour"),
        ("[vehicle]", "colour"),
        ("[[obstacle]]", "colour"),
        ("[[step]]", "colour"),
    ] {
        let text = BASE.replacen(table_line, &format!("{table_line}\n{key} = 1"), 1);
        let e = parse(&text).unwrap_err();
        assert!(e.contains("unknown field") && e.contains(key), "{table_line}: {e}");
        // and the line it is on, with its text
        let n = text.lines().position(|l| l == format!("{key} = 1")).unwrap() + 1;
        assert!(e.contains(&format!("line {n} ({key} = 1)")), "{table_line}: {e}");
    }
    let e = parse(&format!("{BASE}[expect]\noutcome = \"landed\"\nwithin_s = 5\nspeed = 1\n"))
        .unwrap_err();
    assert!(e.contains("speed"), "{e}");
    let e = parse(&format!("{BASE}[sim]\nstate_rate_hz = 125\ncolour = 1\n")).unwrap_err();
    assert!(e.contains("colour"), "{e}");
}

#[test]
fn expectations_take_a_list_of_outcomes_and_expected_refusals() {
    let s =
        parse(&format!("{BASE}[expect]\noutcome = [\"rejected\", \"blocked\"]\nwithin_s = 30\n"))
            .unwrap();
    let names: Vec<&str> = s.expect_outcomes.iter().map(|o| o.name()).collect();
    assert_eq!(names, ["rejected", "blocked"]);
    let refused = BASE.replacen(
        "position = [8.0, 8.0, 1.0]",
        "position = [8.0, 8.0, 1.0]\nexpect_rejected = \"no_path\"",
        1,
    );
    let s = parse(&refused).unwrap();
    assert_eq!(s.steps[1].expect_rejected.map(|r| r.snake()), Some("no_path"));
    let wrong = refused.replace("\"no_path\"", "\"nope\"");
    assert_error(&wrong, "step[1].expect_rejected", "unknown reason 'nope'");
    let e = parse(&format!("{BASE}[expect]\noutcome = \"flew\"\nwithin_s = 30\n")).unwrap_err();
    assert!(e.contains("expect.outcome") && e.contains("flew"), "{e}");
}

#[test]
fn names_are_folder_safe() {
    assert_error(&BASE.replace("name = \"t\"", "name = \"My Lab\""), "name", "lowercase");
}

#[test]
fn disturbances_must_be_numbers_that_make_sense() {
    let with_sim = |sim: &str| format!("{BASE}[sim]\n{sim}\n");
    let wind = BASE.replace("radius = 0.2", "radius = 0.2\nwind = [nan, 0.0, 0.0]");
    assert_error(&wind, "vehicle.wind", "must be finite");
    assert_error(&with_sim("position_noise_m = -0.01"), "sim.position_noise_m", "must be ≥ 0");
    assert_error(&with_sim("latency_ms = -5.0"), "sim.latency_ms", "must be ≥ 0");
    assert_error(&with_sim("gust_std = -1.0"), "sim.gust_std", "must be ≥ 0");
    assert_error(
        &with_sim("gust_std = 0.5\ngust_tau_s = 0.0"),
        "sim.gust_tau_s",
        "must be positive",
    );
    assert_error(&with_sim("battery_min_fraction = 7.0"), "sim.battery_min_fraction", "(0, 1]");
    assert!(parse(&with_sim("gust_std = 0.5\nbattery_min_fraction = 1.0")).is_ok());
}

/// A map step the vehicle's map would refuse is an error of the file (the
/// rule of `rrtqx_common::map_edit`), at the point of the script it is in.
#[test]
fn map_steps_must_be_edits_the_map_accepts() {
    let step = |lines: &str| format!("{BASE}[[step]]\n{lines}\n");
    assert_error(
        &step("command = \"map-remove\"\nid = \"nosuch\""),
        "step[2]",
        "no obstacle 'nosuch'",
    );
    assert_error(
        &step("command = \"map-move\"\nid = \"nosuch\"\ncenter = [1.0, 1.0, 1.0]"),
        "step[2].id",
        "no obstacle 'nosuch' to move",
    );
    assert_error(
        &step("command = \"map-move\"\nid = \"b\"\ncenter = [50.0, 5.0, 1.0]"),
        "step[2]",
        "outside the arena",
    );
    // removed, then removed again
    let twice = step(
        "command = \"map-remove\"\nid = \"b\"\n[[step]]\ncommand = \"map-remove\"\nid = \"b\"",
    );
    assert_error(&twice, "step[3]", "no obstacle 'b'");
    // an obstacle added by the script can be moved and removed
    let added = step(
        "command = \"map-add\"\nobstacle = { id = \"d\", kind = \"sphere\", center = [3.0, 3.0, 1.0], radius = 0.3 }\n\
         [[step]]\ncommand = \"map-move\"\nid = \"d\"\ncenter = [4.0, 4.0, 1.0]\n\
         [[step]]\ncommand = \"map-remove\"\nid = \"d\"",
    );
    assert!(parse(&added).is_ok(), "{:?}", parse(&added).err());
}

#[test]
fn an_outcome_that_is_not_a_name_says_what_is_expected() {
    let e = parse(&format!("{BASE}[expect]\noutcome = 3\nwithin_s = 5\n")).unwrap_err();
    assert!(e.contains("an outcome name, e.g. \"landed\", or a list of them"), "{e}");
}

/// Timed steps run at their own times, not in file order, and an obstacle
/// a step adds is the operator's even when it moves.
#[test]
fn map_steps_by_their_times_and_moving_obstacles_a_step_adds() {
    let step = |lines: &str| format!("{BASE}[[step]]\n{lines}\n");
    let out_of_file_order = step(
        "at_s = 15.0\ncommand = \"map-remove\"\nid = \"gate\"\n\
         [[step]]\nat_s = 8.0\ncommand = \"map-add\"\n\
         obstacle = { id = \"gate\", kind = \"sphere\", center = [3.0, 3.0, 1.0], radius = 0.3 }",
    );
    assert!(parse(&out_of_file_order).is_ok(), "{:?}", parse(&out_of_file_order).err());
    let timed_unknown = step("at_s = 5.0\ncommand = \"map-remove\"\nid = \"nosuch\"");
    assert_error(&timed_unknown, "step[2]", "no obstacle 'nosuch'");
    let moving = step(
        "command = \"map-add\"\nobstacle = { id = \"d\", kind = \"sphere\", center = [3.0, 3.0, 1.0], radius = 0.3, velocity = [0.0, 1.0, 0.0] }\n\
         [[step]]\ncommand = \"map-move\"\nid = \"d\"\ncenter = [4.0, 4.0, 1.0]\n\
         [[step]]\ncommand = \"map-remove\"\nid = \"d\"",
    );
    assert!(parse(&moving).is_ok(), "{:?}", parse(&moving).err());
    assert!(parse(&format!("{BASE}[sim]\ngust_std = 0.0\ngust_tau_s = 0.0\n")).is_ok());
}
