//! Scenario tests of the RRTˣ replanner: blocking the current path, walling
//! the goal off and reopening it, margin changes, robot motion, determinism,
//! construction errors, and the `rrtqx-air plan` command.

mod common;

use common::polyline::drop_spot;
use common::{brute_segment_free, check_invariants, check_path, ScenarioProblem};
use rrtqx_air::planner::{
    FocusOutcome, Iterations, PlanError, PlannerConfig, Rrtx, StepProgress, UntilNodes,
};
use rrtqx_common::geometry::{Arena, Obstacle, Shape, Vec3};

/// A 12 × 6 × 3 m hall split by a wall at x = 6 with a door in the middle.
fn hall() -> (Arena, Vec<Obstacle>) {
    let arena = Arena { min: [0.0, 0.0, 0.0], max: [12.0, 6.0, 3.0] };
    let wall = |id: &str, y0: f64, y1: f64| {
        Obstacle::new(
            id,
            Shape::Box { half_extents: [0.1, 0.5 * (y1 - y0), 1.5] },
            Vec3::new(6.0, 0.5 * (y0 + y1), 1.5),
        )
    };
    (arena, vec![wall("wall-s", 0.0, 2.2), wall("wall-n", 3.8, 6.0)])
}

/// A box that fills the hall's door.
fn door_plug() -> Obstacle {
    Obstacle::new("plug", Shape::Box { half_extents: [0.3, 1.0, 1.6] }, Vec3::new(6.0, 3.0, 1.5))
}

const START: [f64; 3] = [1.0, 1.0, 1.5];
const GOAL: [f64; 3] = [11.0, 5.0, 1.5];

fn planner(seed: u64) -> (Rrtx, Arena, Vec<Obstacle>) {
    let (arena, obstacles) = hall();
    let cfg = PlannerConfig { delta: 1.0, ..PlannerConfig::default() };
    let p = Rrtx::new(cfg, arena, &obstacles, 0.2, START.into(), GOAL.into(), seed).unwrap();
    (p, arena, obstacles)
}

fn grown(seed: u64, nodes: usize) -> (Rrtx, Arena, Vec<Obstacle>) {
    let (mut p, a, o) = planner(seed);
    p.step(UntilNodes { nodes, max_iterations: 50 * nodes });
    assert!(p.has_path(), "no path after {} nodes", p.node_count());
    (p, a, o)
}

#[test]
fn first_path_is_valid_and_invariants_hold() {
    let (mut p, arena, obs) = grown(1, 3000);
    p.settle();
    check_invariants(&p, &arena, &obs).unwrap();
    check_path(&p, 0.2, &arena, &obs, &GOAL.into()).unwrap();
    let cost = p.path().unwrap().cost;
    let straight = (Vec3::from(GOAL) - Vec3::from(START)).norm();
    assert!(cost >= straight - 1e-9 && cost < 1.3 * straight, "cost {cost}");
}

#[test]
fn blocking_the_path_reroutes_and_removing_restores_the_cost() {
    let (mut p, arena, mut obs) = grown(2, 3000);
    let before = p.path().unwrap();
    // A sphere on the middle of the path's longest segment.
    let w = &before.waypoints;
    let k = (0..w.len() - 1)
        .max_by(|&a, &b| (w[a + 1] - w[a]).norm().total_cmp(&(w[b + 1] - w[b]).norm()));
    let k = k.unwrap();
    let mid = 0.5 * (w[k] + w[k + 1]);
    let blocker = Obstacle::new("drop", Shape::Sphere { radius: 0.4 }, mid);
    p.add_obstacle(blocker.clone()).unwrap();
    obs.push(blocker);
    let after = p.path().expect("a detour exists");
    assert_ne!(after.waypoints, before.waypoints);
    check_path(&p, 0.2, &arena, &obs, &GOAL.into()).unwrap();
    assert!(after.cost >= before.cost - 1e-6);
    p.settle();
    check_invariants(&p, &arena, &obs).unwrap();

    assert!(p.remove_obstacle("drop"));
    obs.pop();
    let back = p.path().unwrap();
    check_path(&p, 0.2, &arena, &obs, &GOAL.into()).unwrap();
    assert!(back.cost <= before.cost * 1.01, "{} vs {}", back.cost, before.cost);
}

#[test]
fn walling_off_the_goal_gives_no_path_and_reopening_brings_it_back() {
    let (mut p, arena, mut obs) = grown(3, 2000);
    let before = p.path().unwrap().cost;
    let plug = door_plug();
    p.add_obstacle(plug.clone()).unwrap();
    obs.push(plug);
    assert!(p.path().is_none());
    assert!(!p.has_path());
    // Growing while walled off keeps answering "no path".
    p.step(Iterations(500));
    assert!(p.path().is_none());
    p.settle();
    check_invariants(&p, &arena, &obs).unwrap();
    let nodes = p.node_count();

    assert!(p.remove_obstacle("plug"));
    obs.pop();
    let back = p.path().expect("path returns when the wall opens");
    assert!(p.node_count() >= nodes, "the tree was kept");
    check_path(&p, 0.2, &arena, &obs, &GOAL.into()).unwrap();
    assert!(back.cost <= before * 1.01, "{} vs {before}", back.cost);

    // Moving the plug back in and out works too.
    p.add_obstacle(Obstacle::new(
        "plug",
        Shape::Box { half_extents: [0.3, 1.0, 1.6] },
        Vec3::new(9.0, 1.0, 1.5),
    ))
    .unwrap();
    assert!(p.move_obstacle("plug", Vec3::new(6.0, 3.0, 1.5)));
    assert!(p.path().is_none());
    assert!(p.move_obstacle("plug", Vec3::new(9.0, 0.8, 1.5)));
    assert!(p.path().is_some());
}

/// With the goal walled off from the start there is no first path; the
/// seed trees that look for one are dropped and grown again at
/// `seed_max_nodes` (without the cap: 16 710 seed nodes after these 40 000
/// iterations, and growing).
#[test]
fn the_seed_trees_stay_bounded_when_there_is_no_way_through() {
    let (arena, mut obstacles) = hall();
    obstacles.push(Obstacle::new(
        "plug",
        Shape::Box { half_extents: [0.3, 1.0, 1.6] },
        Vec3::new(6.0, 3.0, 1.5),
    ));
    let cfg = PlannerConfig { delta: 1.0, seed_max_nodes: 2_000, ..PlannerConfig::default() };
    let mut p = Rrtx::new(cfg, arena, &obstacles, 0.2, START.into(), GOAL.into(), 1).unwrap();
    p.step(Iterations(40_000));
    assert!(p.path().is_none());
    assert!(p.seed_nodes() > 0, "the seed trees are growing");
    assert!(p.seed_nodes() <= 2 * 2_000, "{} seed nodes", p.seed_nodes());
}

/// `seek` finds a path with the seed trees alone: the RRTˣ tree gains only
/// the spliced branch, where `step` would grow it (a full tree that lost
/// its path uses this). Without seeding it does nothing.
#[test]
fn seek_finds_a_path_without_growing_the_tree() {
    let (mut p, arena, obs) = planner(7);
    let before = p.node_count();
    let rounds = p.seek(|q: &StepProgress| q.iterations >= 20_000);
    assert!(p.has_path(), "no path after {rounds} rounds");
    check_path(&p, 0.2, &arena, &obs, &GOAL.into()).unwrap();
    let spliced = p.node_count() - before;
    assert!(spliced > 0 && spliced < 60, "{spliced} nodes added in {rounds} rounds");
    assert_eq!(p.seed_nodes(), 0, "the seed trees are dropped on the path");

    let (arena, obstacles) = hall();
    let cfg = PlannerConfig { delta: 1.0, connect: false, ..PlannerConfig::default() };
    let mut p = Rrtx::new(cfg, arena, &obstacles, 0.2, START.into(), GOAL.into(), 7).unwrap();
    assert_eq!(p.seek(|q: &StepProgress| q.iterations >= 20_000), 0);
    assert!(!p.has_path());
}

#[test]
fn raising_the_margin_keeps_the_path_clear_of_the_grown_map() {
    let (mut p, arena, obs) = grown(4, 2000);
    p.set_margin(0.25).unwrap();
    // vehicle radius 0.2 + clearance floor 0.05 + margin 0.25
    assert!((p.inflation() - 0.5).abs() < 1e-12);
    check_path(&p, 0.2, &arena, &obs, &GOAL.into()).unwrap();
    p.settle();
    check_invariants(&p, &arena, &obs).unwrap();
    // Tree edges respect the grown inflation, arena faces included.
    for (a, b) in p.tree_edges() {
        assert!(brute_segment_free(&arena, &obs, &a, &b, 0.45));
    }
    p.set_margin(0.0).unwrap();
    p.settle();
    check_invariants(&p, &arena, &obs).unwrap();
    assert!(p.path().is_some());
}

/// A goal 0.30 m under the hall's ceiling, exactly radius 0.2, floor 0.05
/// and the initial 5 cm: with the margin grown to 10 cm the goal stays
/// reachable (nothing is inflated past it) and the ceiling keeps 0.30 m,
/// while the walls and the arena's sides keep the full 0.35 m: the way
/// from START round the south wall's end to the goal behind it hugs that
/// end at the inflation.
#[test]
fn a_grown_margin_keeps_a_goal_under_the_ceiling_and_the_full_margin_elsewhere() {
    let (arena, obs) = hall();
    let goal = Vec3::new(11.0, 1.0, 2.7);
    let cfg = PlannerConfig { delta: 1.0, ..PlannerConfig::default() };
    let mut p = Rrtx::new(cfg, arena, &obs, 0.2, START.into(), goal, 3).unwrap();
    p.set_margin(0.10).unwrap();
    p.step(UntilNodes { nodes: 2000, max_iterations: 100_000 });
    assert!(p.has_path(), "the goal walled off by the grown margin");
    check_path(&p, 0.2, &arena, &obs, &goal).unwrap();
    p.settle();
    check_invariants(&p, &arena, &obs).unwrap();
    // The walls and the sides at 0.35 m (the ceiling lifted out of reach,
    // check_path held it to the goal's 0.30 m).
    let no_ceiling = Arena { max: [12.0, 6.0, 10.0], ..arena };
    let w = p.path().unwrap().waypoints;
    for s in w[1..].windows(2) {
        assert!(brute_segment_free(&no_ceiling, &obs, &s[0], &s[1], 0.35), "{s:?}");
    }
}

#[test]
fn the_robot_follows_the_path_and_finds_a_new_target_when_cut_off() {
    let (mut p, arena, mut obs) = grown(5, 2500);
    // Fly along the path for a while.
    for _ in 0..40 {
        let path = p.path().unwrap();
        let w = &path.waypoints;
        let dir = w[1] - w[0];
        let step = dir * (0.15 / dir.norm()).min(1.0);
        p.update_robot(w[0] + step);
        p.step(Iterations(20));
        check_path(&p, 0.2, &arena, &obs, &GOAL.into()).unwrap();
    }
    // Block the robot's current edge right in front of it.
    let path = p.path().unwrap();
    let w = &path.waypoints;
    let d = (w[1] - w[0]).normalize();
    let c = w[0] + d * 0.8;
    let rock = Obstacle::new("rock", Shape::Sphere { radius: 0.3 }, c);
    p.add_obstacle(rock.clone()).unwrap();
    obs.push(rock);
    let _ = p.step(Iterations(200));
    check_path(&p, 0.2, &arena, &obs, &GOAL.into()).unwrap();
    assert!(p.path().is_some(), "a way around the rock");
    p.settle();
    check_invariants(&p, &arena, &obs).unwrap();
}

#[test]
fn same_seed_same_tree() {
    let run = |seed| {
        let (mut p, _, _) = planner(seed);
        p.step(Iterations(1500));
        p.add_obstacle(Obstacle::new("s", Shape::Sphere { radius: 0.5 }, Vec3::new(8.0, 3.0, 1.5)))
            .unwrap();
        p.step(Iterations(300));
        p.remove_obstacle("s");
        let edges: Vec<_> = p.tree_edges().collect();
        (p.node_count(), edges, p.path().map(|q| q.cost))
    };
    assert_eq!(run(7), run(7));
    assert_ne!(run(7).1, run(8).1);
}

#[test]
fn bad_problems_are_errors_not_panics() {
    let (arena, obs) = hall();
    let cfg = PlannerConfig::default();
    let outside =
        Rrtx::new(cfg.clone(), arena, &obs, 0.2, START.into(), [13.0, 1.0, 1.0].into(), 0);
    assert!(matches!(outside, Err(PlanError::OutsideArena { what: "goal", .. })));
    let in_wall = Rrtx::new(cfg.clone(), arena, &obs, 0.2, [6.0, 1.0, 1.0].into(), GOAL.into(), 0);
    assert!(matches!(in_wall, Err(PlanError::InObstacle { what: "start", .. })));
    let near_floor =
        Rrtx::new(cfg.clone(), arena, &obs, 0.2, [1.0, 1.0, 0.1].into(), GOAL.into(), 0);
    assert!(matches!(near_floor, Err(PlanError::OutsideArena { .. })));
    let bad = PlannerConfig { delta: -1.0, ..cfg };
    assert!(matches!(
        Rrtx::new(bad, arena, &obs, 0.2, START.into(), GOAL.into(), 0),
        Err(PlanError::Config(_))
    ));
    let (mut p, _, _) = planner(0);
    assert!(!p.remove_obstacle("nope"));
    assert!(!p.move_obstacle("nope", Vec3::zeros()));
    assert!(p.set_margin(f64::NAN).is_err());
    assert!(p.is_free(&Vec3::new(3.0, 3.0, 1.5)));
    assert!(!p.is_free(&Vec3::new(6.0, 1.0, 1.5)));
}

fn plan(args: &[&str]) -> (i32, String, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_rrtqx-air"))
        .arg("plan")
        .args(args)
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn plan_command_prints_one_json_object_with_the_contract_keys() {
    let (code, out, err) =
        plan(&["scenarios/maze-3-level.toml", "--seed", "3", "--budget-ms", "300", "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    let mut keys: Vec<_> = v.as_object().unwrap().keys().cloned().collect();
    keys.sort();
    assert_eq!(
        keys,
        ["cost", "events", "first_cost", "first_path_ms", "nodes", "path", "scenario", "seed"]
    );
    assert_eq!(v["scenario"], "maze-3-level");
    assert_eq!(v["seed"], 3);
    let events = v["events"].as_array().unwrap();
    assert_eq!(events.len(), 3);
    assert_eq!(events[0]["kind"], "map-add");
    assert!(events[0]["cost"].is_null(), "the plug walls the only hole off");
    assert_eq!(events[0]["path"].as_array().unwrap().len(), 0);
    assert!(events[1]["cost"].is_number());
    for e in events {
        let mut k: Vec<_> = e.as_object().unwrap().keys().cloned().collect();
        k.sort();
        assert_eq!(k, ["cost", "kind", "path", "repair_ms", "step"]);
    }
}

#[test]
fn plan_command_reports_bad_input_with_exit_code_2() {
    let (code, _, err) = plan(&["scenarios/does-not-exist.toml"]);
    assert_eq!(code, 2);
    assert!(err.contains("does-not-exist.toml"), "{err}");
    let dir = std::env::temp_dir().join("rrtqx-plan-bad.toml");
    std::fs::write(&dir, "name = \"x\"\n[arena]\nmin = [0,0,0]\nmax = [1,1,-1]\n[vehicle]\nradius = 0.1\nstart = [0,0,0]\n").unwrap();
    let (code, _, err) = plan(&[dir.to_str().unwrap()]);
    assert_eq!(code, 2);
    assert!(err.contains("arena.max[2]"), "{err}");
}

/// Iterations to the first path over seeds 0..12 on a scenario's first goto
/// (from the takeoff altitude), sorted, each path checked by brute force.
/// Iterations, not time: deterministic.
fn first_path_iterations(scenario: &str, connect: bool, cap: usize) -> Vec<usize> {
    let problem = ScenarioProblem::load(scenario);
    let config = PlannerConfig { connect, ..PlannerConfig::for_arena(&problem.arena) };
    let mut iterations: Vec<usize> = (0..12)
        .map(|seed| {
            let mut p = problem.planner(config.clone(), seed);
            // The budget ends the step early only when a path exists
            // mid-growth (`step` looks for a robot target once more at its
            // end anyway).
            let report = p.step(|q: &StepProgress| q.has_path || q.iterations >= cap);
            if p.has_path() {
                problem.check(&p).unwrap();
                report.iterations
            } else {
                usize::MAX
            }
        })
        .collect();
    iterations.sort_unstable();
    iterations
}

/// The lab's winding corridor. Grown from the goal alone, seeds 0–11 took
/// 670–2 205 iterations (median 1 178) with the robot targeting and the
/// clearance floor; with the RRT-Connect seeding from the robot, 230–1 011
/// (median 778), and 253–1 118 (median 604) since goal-bias samples wait for
/// the first path; those iterations are plain-tree steps, not RRTˣ
/// insertions (0.4 ms median over 21 seeds, BENCHMARKS.md).
#[test]
fn the_lab_first_path_comes_within_a_few_hundred_iterations() {
    let with = first_path_iterations("lab-21-boxes.toml", true, 3_000);
    eprintln!("lab first-path iterations {with:?}");
    assert!(with[11] < 1_500, "{with:?}");
    assert!(with[6] <= 900, "median {}: {with:?}", with[6]);
}

/// The 3-level maze: floors with one hole each at opposite corners. Grown
/// from the goal alone the tree waits for uniform samples to find the
/// holes: 10 881–22 901 iterations (median 17 736) over seeds 0–11; two
/// trees marching greedily toward each other, 4 019–14 363 (median 9 010),
/// and 5 307–11 247 (median 8 249) with no goal-bias RRTˣ insertions while
/// they grow.
#[test]
fn the_maze_first_path_comes_from_the_seed_trees_meeting() {
    let with = first_path_iterations("maze-3-level.toml", true, 40_000);
    eprintln!("maze first-path iterations {with:?}");
    assert!(with[11] < 16_000, "{with:?}");
    assert!(with[6] <= 11_000, "median {}: {with:?}", with[6]);
}

#[test]
fn a_drop_on_the_robots_branch_is_repaired_by_a_focused_search_no_longer_than_the_paper_repair() {
    // The same tree twice (the focus does not touch growth), one repairing
    // as the paper does.
    let (mut focused, arena, mut obs) = grown(4, 3000);
    let cfg = PlannerConfig { focus_expansions: 0, ..focused.config().clone() };
    let mut paper = Rrtx::new(cfg, arena, &obs, 0.2, START.into(), GOAL.into(), 4).unwrap();
    paper.step(UntilNodes { nodes: 3000, max_iterations: 150_000 });
    focused.settle();
    paper.settle();
    assert_eq!(focused.cost(), paper.cost(), "the same tree");
    // On the tree path's middle node, so the robot's branch is cut.
    let tree = focused.tree_path().unwrap();
    let spot = tree[tree.len() / 2];
    let blocker = Obstacle::new("drop", Shape::Sphere { radius: 0.3 }, spot);
    focused.add_obstacle(blocker.clone()).unwrap();
    paper.add_obstacle(blocker.clone()).unwrap();
    obs.push(blocker);
    let search = focused.last_focus().expect("the robot's branch was cut");
    assert_eq!(search.outcome, FocusOutcome::Found, "the robot's path came from the search");
    assert!(search.expansions < 3000 / 4, "{} expansions", search.expansions);
    assert_eq!(paper.last_focus(), None);
    // Read before anything settles the orphans behind it: valid, and within
    // the weighted search's bound of the paper's full repair.
    check_path(&focused, 0.2, &arena, &obs, &GOAL.into()).unwrap();
    let w = focused.config().focus_weight;
    let (f, q) = (focused.cost().unwrap(), paper.cost().unwrap());
    assert!(f <= w * q + 1e-9 && f >= q - 0.05, "focused {f} against {q}");
    // Settling the rest restores the invariants and never lengthens the
    // path: at most what the paper's repair has (shorter where the search
    // took edges CullNeighbors dropped from N+, focus.rs).
    focused.settle();
    check_invariants(&focused, &arena, &obs).unwrap();
    let settled = focused.cost().unwrap();
    assert!(settled <= f + 1e-9 && settled <= q + 1e-9, "{settled} after settling ({f}, {q})");
}

#[test]
fn a_plug_in_the_door_is_proved_pathless_by_the_focused_search_and_the_repair_agrees() {
    let (mut p, arena, mut obs) = grown(3, 2000);
    p.settle();
    let plug = door_plug();
    p.add_obstacle(plug.clone()).unwrap();
    obs.push(plug);
    let search = p.last_focus().expect("the robot's branch was cut");
    assert_eq!(search.outcome, FocusOutcome::NoPath, "{search:?}");
    assert!(!p.has_path() && p.path().is_none());
    p.settle();
    assert!(!p.has_path());
    check_invariants(&p, &arena, &obs).unwrap();
}

#[test]
fn on_the_labs_drops_the_focused_repair_answers_as_the_paper_repair_or_better() {
    // The lab's winding corridor: most drops on its path seal the robot
    // off (the search must prove it), the others force detours. The same
    // tree twice, one repairing as the paper does; 51 drops spread along
    // the path and beside it, each removed again before the next. (After
    // the first drops the focused tree may keep the shorter parents it
    // found, so later drops compare the two planners on the same events.)
    let lab = ScenarioProblem::load("lab-21-boxes.toml");
    let radius = lab.scenario.vehicle_radius();
    let cfg = PlannerConfig::for_arena(&lab.arena);
    let mut focused = lab.planner(cfg.clone(), 3);
    let mut paper = lab.planner(PlannerConfig { focus_expansions: 0, ..cfg.clone() }, 3);
    // And plain A* (w = 1), to show what the weight saves.
    let mut plain = lab.planner(PlannerConfig { focus_weight: 1.0, ..cfg.clone() }, 3);
    for p in [&mut focused, &mut paper, &mut plain] {
        p.step(UntilNodes { nodes: 5000, max_iterations: 500_000 });
        p.settle();
    }
    assert_eq!(focused.cost(), paper.cost(), "the same tree");
    let path = focused.path().expect("a path");
    let mut obstacles = lab.scenario.obstacles.clone();
    let w = cfg.focus_weight;
    let (mut found, mut proved, mut shorter, mut longer) = (0, 0, 0, 0);
    let (mut expanded, mut expanded_plain) = (0, 0);
    for i in 0..51 {
        let spot = drop_spot(&path.waypoints, path.cost, 0.25, i, 51);
        let drop = Obstacle::new("drop", Shape::Sphere { radius: 0.25 }, spot);
        obstacles.push(drop.clone());
        focused.add_obstacle(drop.clone()).unwrap();
        paper.add_obstacle(drop.clone()).unwrap();
        plain.add_obstacle(drop).unwrap();
        // Read before anything settles: valid by the brute-force checker.
        check_path(&focused, radius, &lab.arena, &obstacles, &lab.goal)
            .unwrap_or_else(|e| panic!("drop {i}: {e}"));
        let search = focused.last_focus().unwrap_or_else(|| panic!("drop {i}: no search"));
        let (f, q) = (focused.cost(), paper.cost());
        let plain_search =
            plain.last_focus().unwrap_or_else(|| panic!("drop {i}: no plain search"));
        match search.outcome {
            FocusOutcome::Found => {
                found += 1;
                if plain_search.outcome == FocusOutcome::Found {
                    expanded += search.expansions;
                    expanded_plain += plain_search.expansions;
                }
            }
            FocusOutcome::NoPath => {
                proved += 1;
                assert_eq!(f, None, "drop {i}: proved pathless, but a path is read");
                assert_eq!(q, None, "drop {i}: proved pathless, but the paper's repair has a path");
            }
            other => panic!("drop {i}: {other:?}"),
        }
        if let Some(q) = q {
            let f = f.unwrap_or_else(|| panic!("drop {i}: no path, the paper's repair has {q}"));
            assert!(f <= w * q + 1e-9, "drop {i}: focused {f} against the paper's {q}");
            longer += usize::from(f > q + 1e-3);
        }
        focused.settle();
        let settled = focused.cost();
        assert_eq!(settled.is_some(), f.is_some(), "drop {i}: settling changed the answer");
        if let (Some(s), Some(f), Some(q)) = (settled, f, q) {
            // Settled, the focused tree is the paper's repair or better
            // (it keeps edges CullNeighbors dropped from N+).
            assert!(s <= f + 1e-9 && s <= q + 1e-9, "drop {i}: settled {s} ({f}, {q})");
            shorter += usize::from(s < q - 1e-3);
        }
        obstacles.pop();
        assert!(focused.remove_obstacle("drop") && paper.remove_obstacle("drop"));
        assert!(plain.remove_obstacle("drop"));
        for p in [&mut focused, &mut paper, &mut plain] {
            p.settle();
        }
    }
    check_invariants(&focused, &lab.arena, &obstacles).unwrap();
    // Both answers occur; and searching every neighbour entry (culled from
    // N+ or not) finds shorter paths than the paper's repair, whose
    // propagation CullNeighbors has thinned.
    assert!(found >= 5 && proved >= 5, "{found} found, {proved} proved pathless");
    assert!(shorter >= 1, "{shorter} shorter than the paper's once settled");
    eprintln!(
        "{found} found ({longer} longer than the paper's before settling), {proved} proved; \
         {expanded} expansions on the found drops, {expanded_plain} with w = 1"
    );
    // The weight is what makes a detour's search cheap (focus.rs).
    assert!(
        2 * expanded < expanded_plain,
        "{expanded} expansions against {expanded_plain} at w = 1"
    );
}

#[test]
fn the_flood_proves_the_sealed_drops_and_changes_no_answer() {
    // The lab's drops twice on the same tree: the focused search with the
    // flood early (after 100 expansions, so it runs at 5 000 nodes) and
    // without it. Every answer and path must be the same; the sealed
    // drops are proved by the flood.
    let lab = ScenarioProblem::load("lab-21-boxes.toml");
    let cfg = PlannerConfig::for_arena(&lab.arena);
    let mut flood = lab.planner(PlannerConfig { focus_flood_after: 100, ..cfg.clone() }, 3);
    let mut astar = lab.planner(PlannerConfig { focus_flood_after: 0, ..cfg }, 3);
    for p in [&mut flood, &mut astar] {
        p.step(UntilNodes { nodes: 5000, max_iterations: 500_000 });
        p.settle();
    }
    assert_eq!(flood.cost(), astar.cost(), "the same tree");
    let path = flood.path().expect("a path");
    let (mut by_flood, mut resumed) = (0, 0);
    for i in 0..51 {
        let spot = drop_spot(&path.waypoints, path.cost, 0.25, i, 51);
        let drop = Obstacle::new("drop", Shape::Sphere { radius: 0.25 }, spot);
        flood.add_obstacle(drop.clone()).unwrap();
        astar.add_obstacle(drop).unwrap();
        let (f, a) = (flood.last_focus().unwrap(), astar.last_focus().unwrap());
        assert_eq!(f.outcome, a.outcome, "drop {i}: {f:?} against {a:?}");
        assert_eq!(flood.cost(), astar.cost(), "drop {i}: {f:?} against {a:?}");
        assert_eq!(a.flooded, 0, "drop {i}: flooded with the flood off");
        match f.outcome {
            FocusOutcome::NoPath if f.flooded > 0 => {
                by_flood += 1;
                // The A* stopped at the switch (any more expansions are the
                // other targets'), the flood visited the rest of the side.
                assert!(f.expansions < a.expansions, "drop {i}: {f:?} against {a:?}");
            }
            FocusOutcome::Found if f.flooded > 0 => resumed += 1,
            _ => {}
        }
        for p in [&mut flood, &mut astar] {
            p.settle();
            assert!(p.remove_obstacle("drop"));
            p.settle();
        }
    }
    eprintln!("{by_flood} drops proved by the flood, {resumed} found after it");
    // Both ways out of the flood occur: a proof, and a path the A* then
    // finds from where it stopped (the same path, checked above).
    assert!(by_flood >= 5, "{by_flood} drops proved by the flood");
    assert!(resumed >= 1, "{resumed} drops found after a flood");
}

#[test]
fn a_drop_off_the_robots_branch_leaves_its_path_and_defers_the_repair() {
    let (mut p, arena, mut obs) = grown(5, 3000);
    p.settle();
    let before = p.cost().unwrap();
    let tree: Vec<Vec3> = p.tree_path().unwrap();
    // In the far half of the hall's first room, away from the path.
    let spot = (1..20)
        .map(|k| Vec3::new(0.5 + 0.25 * f64::from(k), 5.2, 1.5))
        .find(|c| tree.iter().all(|w| (w - c).norm() > 1.5))
        .expect("a spot away from the path");
    let drop = Obstacle::new("drop", Shape::Sphere { radius: 0.3 }, spot);
    p.add_obstacle(drop.clone()).unwrap();
    obs.push(drop);
    let report = p.last_focus().expect("an addition");
    assert_eq!(report.outcome, FocusOutcome::Uncut, "{report:?}");
    assert_eq!(p.cost(), Some(before), "the robot's path stands");
    check_path(&p, 0.2, &arena, &obs, &GOAL.into()).unwrap();
    p.settle();
    check_invariants(&p, &arena, &obs).unwrap();
    assert!((p.cost().unwrap() - before).abs() <= 1e-9, "settled: {:?}", p.cost());
}
