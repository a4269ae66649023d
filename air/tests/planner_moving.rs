//! A tracked obstacle sweeping through the robot's corridor in the lab: while
//! it blocks the way the answer may be "no path", but once it has passed the
//! robot a path must come back by itself (the tree is kept and repaired; no
//! new samples are needed), and every path given is clear of the obstacle.

mod common;

use common::check_path;
use rrtqx_air::planner::{PlannerConfig, Rrtx, UntilNodes};
use rrtqx_common::geometry::{Obstacle, Shape, Vec3};
use rrtqx_common::scenario::Scenario;
use std::path::Path;

#[test]
fn a_path_returns_once_a_crossing_sphere_has_passed_the_robot() {
    let lab = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/lab-21-boxes.toml");
    let lab = Scenario::load(&lab).expect("lab scenario");
    let (arena, radius) = (lab.arena(), lab.vehicle_radius());
    // Robot and goal keep the inflation (0.2 + floor 0.05 + margin 0.06)
    // from the 1.3 m ceiling and the arena's north and east faces.
    let robot = Vec3::new(2.0, 0.6, 0.95);
    let goal = Vec3::new(3.9, 4.5, 0.95);
    let mut rrtx =
        Rrtx::new(PlannerConfig::default(), arena, &lab.obstacles, radius, robot, goal, 7).unwrap();
    rrtx.set_margin(0.06).unwrap();
    rrtx.step(UntilNodes { nodes: 20_000, max_iterations: 1_000_000 });
    assert!(rrtx.has_path());
    let sphere = |y: f64| Obstacle {
        id: "crosser".into(),
        shape: Shape::Sphere { radius: 0.22 },
        center: [2.1, y, 1.0],
        velocity: [0.0, 0.2, 0.0],
    };
    let mut obstacles = lab.obstacles.clone();
    obstacles.push(sphere(-0.3));
    rrtx.add_obstacle(sphere(-0.3)).unwrap();
    let mut y = -0.3;
    while y < 2.0 {
        y += 0.05;
        assert!(rrtx.move_obstacle("crosser", Vec3::new(2.1, y, 1.0)));
        rrtx.update_robot(robot);
        *obstacles.last_mut().unwrap() = sphere(y);
        check_path(&rrtx, radius, &arena, &obstacles, &goal).unwrap();
        let passed = (y - robot.y) > 0.22 + rrtx.inflation() + 0.1;
        if passed {
            assert!(rrtx.has_path(), "no path with the sphere at y = {y:.2}, past the robot");
        }
    }
}

/// The lab's tree from the robot's corridor to the far corner, grown to
/// `nodes` with the default configuration: (planner, robot, the cap on
/// injected samples).
fn full_lab_tree(seed: u64, nodes: usize) -> (Rrtx, Vec3, usize) {
    let lab = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/lab-21-boxes.toml");
    let lab = Scenario::load(&lab).expect("lab scenario");
    let (arena, radius) = (lab.arena(), lab.vehicle_radius());
    let (robot, goal) = (Vec3::new(2.0, 0.6, 0.95), Vec3::new(3.9, 4.5, 0.95));
    let cfg = PlannerConfig::default();
    let cap = rrtqx_air::planner::MAX_PENDING_EVENTS * cfg.inject_samples;
    let mut rrtx = Rrtx::new(cfg, arena, &lab.obstacles, radius, robot, goal, seed).unwrap();
    rrtx.step(UntilNodes { nodes, max_iterations: 1_000_000 });
    (rrtx, robot, cap)
}

/// A tracked obstacle moving all the time once the tree is full (no growth
/// uses the injected samples): what is queued for the freed regions stays
/// bounded, and the tree keeps a valid path.
#[test]
fn injected_samples_stay_bounded_past_max_nodes() {
    let (mut rrtx, _, cap) = full_lab_tree(3, 5_000);
    let ball = |x: f64| Obstacle {
        id: "walker".into(),
        shape: Shape::Sphere { radius: 0.1 },
        center: [x, 4.4, 0.5],
        velocity: [0.1, 0.0, 0.0],
    };
    rrtx.add_obstacle(ball(0.0)).unwrap();
    let mut most = 0;
    for i in 1..400 {
        rrtx.add_obstacle(ball(0.01 * i as f64)).unwrap();
        most = most.max(rrtx.pending_samples());
    }
    assert!(most >= cap / 2, "the moves did inject samples: {most}");
    assert!(most <= cap, "{most} pending samples, cap {cap}");
    rrtx.settle();
    assert!(rrtx.has_path());
}

/// Ten minutes of a tracked sphere crossing the lab's corridors back and
/// forth at 1 m/s, re-sent every 5 cm (12 000 events, as air's tracker sends
/// them), against a tree at its node cap, repaired and read after every
/// event as the flight process does: memory after ten minutes is within 5 %
/// of memory after one, the injected samples stay bounded, and the nodes
/// the sphere covers are out of the kd-tree.
#[test]
fn ten_minutes_of_a_moving_obstacle_leave_memory_flat() {
    let max_nodes = 4_000;
    let (mut rrtx, robot, cap) = full_lab_tree(5, max_nodes);
    // Bouncing between the arena's south and north faces, at the boxes'
    // height, through all three corridors.
    let (speed, step, events_per_minute) = (1.0, 0.05, 1_200);
    let (y_lo, y_hi) = (0.0, 4.4);
    let sphere = |k: usize| {
        let span = y_hi - y_lo;
        let s = (step * k as f64) % (2.0 * span);
        let (y, vy) = if s < span { (y_lo + s, speed) } else { (y_hi - (s - span), -speed) };
        Obstacle {
            id: "walker".into(),
            shape: Shape::Sphere { radius: 0.15 },
            center: [1.5, y, 0.6],
            velocity: [0.0, vy, 0.0],
        }
    };
    let mut after_one_minute = 0;
    for k in 0..10 * events_per_minute {
        rrtx.add_obstacle(sphere(k)).unwrap();
        rrtx.settle();
        let _ = rrtx.path();
        rrtx.update_robot(robot);
        assert!(rrtx.pending_samples() <= cap);
        assert_eq!(rrtx.live_nodes() + rrtx.dead_nodes(), rrtx.node_count());
        if k + 1 == events_per_minute {
            after_one_minute = rrtx.memory_bytes();
        }
    }
    assert_eq!(rrtx.node_count(), max_nodes, "no growth past the cap");
    assert!(rrtx.dead_nodes() > 0, "the sphere covers nodes wherever it is");
    let after_ten = rrtx.memory_bytes();
    assert!(
        (after_ten as f64) <= 1.05 * after_one_minute as f64,
        "memory {after_one_minute} B after 1 min, {after_ten} B after 10"
    );
    assert!(rrtx.remove_obstacle("walker"));
    rrtx.settle();
    assert_eq!(rrtx.dead_nodes(), 0);
    assert!(rrtx.has_path());
}
