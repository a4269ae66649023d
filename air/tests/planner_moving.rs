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

/// A tracked obstacle moving all the time once the tree is full (no growth
/// uses the injected samples): what is queued for the freed regions stays
/// bounded, and the tree keeps a valid path.
#[test]
fn injected_samples_stay_bounded_past_max_nodes() {
    let lab = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/lab-21-boxes.toml");
    let lab = Scenario::load(&lab).expect("lab scenario");
    let (arena, radius) = (lab.arena(), lab.vehicle_radius());
    let (robot, goal) = (Vec3::new(2.0, 0.6, 0.95), Vec3::new(3.9, 4.5, 0.95));
    let cfg = PlannerConfig::default();
    let cap = rrtqx_air::planner::MAX_PENDING_EVENTS * cfg.inject_samples;
    let mut rrtx = Rrtx::new(cfg, arena, &lab.obstacles, radius, robot, goal, 3).unwrap();
    rrtx.step(UntilNodes { nodes: 5_000, max_iterations: 1_000_000 });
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
