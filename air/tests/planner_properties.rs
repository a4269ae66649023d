//! Property tests of the RRTˣ replanner over random sample / obstacle-event
//! sequences: after every operation (and `settle()`), the graph invariants
//! hold and the path is collision-free by an independent brute-force check.

mod common;

use common::{check_invariants, check_path};
use proptest::prelude::*;
use rrtqx_air::planner::{Iterations, PlannerConfig, Rrtx};
use rrtqx_common::geometry::{Arena, Obstacle, Shape, Vec3};

const ARENA: Arena = Arena { min: [0.0, 0.0, 0.0], max: [8.0, 6.0, 3.0] };

fn start() -> Vec3 {
    Vec3::new(0.5, 0.5, 1.5)
}
fn goal() -> Vec3 {
    Vec3::new(7.5, 5.5, 1.5)
}

#[derive(Clone, Debug)]
enum Op {
    Grow(usize),
    Add(Shape, [f64; 3]),
    Remove(usize),
    Move(usize, [f64; 3]),
    Margin(f64),
    Robot(f64),
}

fn shape() -> impl Strategy<Value = Shape> {
    prop_oneof![
        (0.2..1.2f64).prop_map(|radius| Shape::Sphere { radius }),
        (0.1..1.0f64, 0.1..1.0f64, 0.1..1.5f64)
            .prop_map(|(a, b, c)| Shape::Box { half_extents: [a, b, c] }),
        (0.2..0.8f64, 0.3..1.5f64)
            .prop_map(|(radius, half_height)| Shape::Cylinder { radius, half_height }),
    ]
}

fn center() -> impl Strategy<Value = [f64; 3]> {
    (1.5..6.5f64, 0.5..5.5f64, 0.3..2.7f64).prop_map(|(x, y, z)| [x, y, z])
}

fn op() -> impl Strategy<Value = Op> {
    prop_oneof![
        3 => (20..600usize).prop_map(Op::Grow),
        2 => (shape(), center()).prop_map(|(s, c)| Op::Add(s, c)),
        1 => (0..8usize).prop_map(Op::Remove),
        1 => (0..8usize, center()).prop_map(|(i, c)| Op::Move(i, c)),
        1 => (0.0..0.2f64).prop_map(Op::Margin),
        1 => (0.0..1.0f64).prop_map(Op::Robot),
    ]
}

fn obstacle_near_ends(o: &Obstacle, inflation: f64) -> bool {
    let c = o.collider();
    c.point_distance(&start()) < inflation + 0.3 || c.point_distance(&goal()) < inflation + 0.3
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 32, max_shrink_iters: 64, ..ProptestConfig::default() })]

    #[test]
    fn invariants_hold_over_event_sequences(
        seed in 0u64..1000,
        initial in proptest::collection::vec((shape(), center()), 0..5),
        ops in proptest::collection::vec(op(), 1..10),
    ) {
        let radius = 0.15;
        let mut obstacles: Vec<Obstacle> = initial
            .into_iter()
            .enumerate()
            .map(|(i, (s, c))| Obstacle::new(format!("o{i}"), s, Vec3::from(c)))
            .filter(|o| !obstacle_near_ends(o, radius + 0.2))
            .collect();
        let cfg = PlannerConfig { delta: 1.0, epsilon: 0.01, ..PlannerConfig::default() };
        let mut p = Rrtx::new(cfg, ARENA, &obstacles, radius, start(), goal(), seed).unwrap();
        let mut next = 100;
        for op in ops {
            match op {
                Op::Grow(n) => { p.step(Iterations(n)); }
                Op::Add(s, c) => {
                    let o = Obstacle::new(format!("o{next}"), s, Vec3::from(c));
                    next += 1;
                    if !obstacle_near_ends(&o, p.inflation() + 0.2) {
                        p.add_obstacle(o.clone()).unwrap();
                        obstacles.push(o);
                    }
                }
                Op::Remove(i) => {
                    if !obstacles.is_empty() {
                        let o = obstacles.remove(i % obstacles.len());
                        prop_assert!(p.remove_obstacle(&o.id));
                    }
                }
                Op::Move(i, c) => {
                    if !obstacles.is_empty() {
                        let k = i % obstacles.len();
                        let mut o = obstacles[k].clone();
                        o.center = c;
                        if !obstacle_near_ends(&o, p.inflation() + 0.2) {
                            prop_assert!(p.move_obstacle(&o.id, Vec3::from(c)));
                            obstacles[k] = o;
                        }
                    }
                }
                Op::Margin(m) => {
                    // Keep start and goal clear of the grown obstacles.
                    if obstacles.iter().all(|o| !obstacle_near_ends(o, radius + m + 0.2)) {
                        p.set_margin(m).unwrap();
                    }
                }
                Op::Robot(f) => {
                    if let Some(path) = p.path() {
                        // Fly a fraction of the first segment.
                        let w = &path.waypoints;
                        let q = w[0] + (w[1] - w[0]) * f;
                        p.update_robot(q);
                    }
                }
            }
            p.settle();
            let r = check_invariants(&p, &ARENA, &obstacles);
            prop_assert!(r.is_ok(), "{:?}", r);
            let r = check_path(&p, radius, &ARENA, &obstacles, &goal());
            prop_assert!(r.is_ok(), "{:?}", r);
        }
    }
}
