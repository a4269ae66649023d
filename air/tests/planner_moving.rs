//! A tracked obstacle sweeping through the robot's corridor in the lab: while
//! it blocks the way the answer may be "no path", but once it has passed the
//! robot a path must come back by itself (the tree is kept and repaired; no
//! new samples are needed), and every path given is clear of the obstacle.

mod common;

use common::{brute_segment_free, check_path, distance};
use rrtqx_air::planner::{PlannerConfig, Rrtx, UntilNodes};
use rrtqx_common::geometry::{Arena, Obstacle, Shape, Vec3};
use rrtqx_common::scenario::Scenario;
use std::path::Path;

#[test]
fn a_path_returns_once_a_crossing_sphere_has_passed_the_robot() {
    let lab = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/lab-21-boxes.toml");
    let lab = Scenario::load(&lab).expect("lab scenario");
    let (arena, radius) = (lab.arena(), lab.vehicle_radius());
    let robot = Vec3::new(2.0, 0.6, 1.0);
    let goal = Vec3::new(4.0, 4.6, 1.0);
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
        check_escaping_path(&rrtx, &arena, &obstacles, &goal);
        let passed = (y - robot.y) > 0.22 + rrtx.inflation() + 0.1;
        if passed {
            assert!(rrtx.has_path(), "no path with the sphere at y = {y:.2}, past the robot");
        }
    }
}

/// Every edge clear of the inflated map, except that the robot's own first
/// edge, when the robot is already inside the margin of an obstacle, must
/// keep 90 % of its current clearance from that one (the escape rule).
fn check_escaping_path(rrtx: &Rrtx, arena: &Arena, obstacles: &[Obstacle], goal: &Vec3) {
    let inflation = rrtx.inflation();
    let robot = rrtx.robot_world();
    let inside = obstacles.iter().any(|o| distance(o, &robot) < inflation);
    if !inside {
        check_path(rrtx, arena, obstacles, goal).unwrap();
        return;
    }
    let Some(path) = rrtx.path() else { return };
    let w = &path.waypoints;
    for s in w[1..].windows(2) {
        assert!(brute_segment_free(arena, obstacles, &s[0], &s[1], inflation), "edge {s:?}");
    }
    let unbounded = Arena { min: [-1e3; 3], max: [1e3; 3] };
    for o in obstacles {
        let c = distance(o, &robot);
        let req = if c < inflation { 0.9 * c } else { inflation };
        assert!(
            brute_segment_free(&unbounded, std::slice::from_ref(o), &w[0], &w[1], req - 1e-6),
            "the escape edge {:?} -> {:?} cuts into {}",
            w[0],
            w[1],
            o.id
        );
    }
}
