//! Shared helpers of the planner tests: an independent brute-force collision
//! checker (its own analytic box / sphere / cylinder distances, dense
//! sampling) and the invariant checks of RRTˣ's graph.
#![allow(dead_code)]

pub mod polyline;
pub mod reference;

use rrtqx_air::planner::Rrtx;
use rrtqx_common::geometry::{Arena, Obstacle, Shape, Vec3};

/// Analytic distance from `p` to the obstacle (0 inside), written here
/// independently of parry.
pub fn distance(o: &Obstacle, p: &Vec3) -> f64 {
    let c = Vec3::from(o.center);
    let q = p - c;
    match o.shape {
        Shape::Sphere { radius } => (q.norm() - radius).max(0.0),
        Shape::Box { half_extents } => {
            let d = Vec3::new(
                (q.x.abs() - half_extents[0]).max(0.0),
                (q.y.abs() - half_extents[1]).max(0.0),
                (q.z.abs() - half_extents[2]).max(0.0),
            );
            d.norm()
        }
        Shape::Cylinder { radius, half_height } => {
            let radial = ((q.x * q.x + q.y * q.y).sqrt() - radius).max(0.0);
            let axial = (q.z.abs() - half_height).max(0.0);
            (radial * radial + axial * axial).sqrt()
        }
    }
}

/// Is every sample of the segment (spacing ≤ 1 cm) at least `inflation`
/// (less a 1e-6 tolerance) from every obstacle and arena face?
pub fn brute_segment_free(
    arena: &Arena,
    obstacles: &[Obstacle],
    a: &Vec3,
    b: &Vec3,
    inflation: f64,
) -> bool {
    brute_clear(arena, obstacles, a, b, [[inflation; 2]; 3], |_| inflation)
}

/// Like [`brute_segment_free`] for a planner planning to `goal`: no arena
/// face and no obstacle that stays put is held to more than the goal's own
/// clearance from it (so the goal stays reachable), nor to less than
/// `floor`; a moving one is held to the full `inflation`.
pub fn brute_segment_free_to_goal(
    arena: &Arena,
    obstacles: &[Obstacle],
    (a, b): (&Vec3, &Vec3),
    goal: &Vec3,
    inflation: f64,
    floor: f64,
) -> bool {
    let capped = |goal_clearance: f64| inflation.min(goal_clearance.max(floor));
    let faces: [[f64; 2]; 3] =
        std::array::from_fn(|i| [capped(goal[i] - arena.min[i]), capped(arena.max[i] - goal[i])]);
    let obstacle_req =
        |o: &Obstacle| if o.is_moving() { inflation } else { capped(distance(o, goal)) };
    brute_clear(arena, obstacles, a, b, faces, obstacle_req)
}

/// The clearance floor beyond the vehicle radius that no planned edge may
/// break (the documented default of `planner.rrtx.min_clearance_m`), stated
/// here on its own rather than read from the planner.
pub const MIN_CLEARANCE_M: f64 = 0.05;

/// The safety rule for the robot's own edge from `a`, which may start inside
/// the margin (the vehicle deviated, or something moved towards it): it
/// never comes closer than `floor` to anything, and from a start already
/// closer than that, never closer than it starts (1e-5 m tolerance).
pub fn brute_robot_edge_safe(
    arena: &Arena,
    obstacles: &[Obstacle],
    a: &Vec3,
    b: &Vec3,
    floor: f64,
) -> bool {
    let least = |c: f64| c.min(floor) - 1e-5;
    let arena_req = least(arena.clearance(a));
    brute_clear(arena, obstacles, a, b, [[arena_req; 2]; 3], |o| least(distance(o, a)))
}

/// Dense sampling of the segment against per-face (axis, then low / high
/// side) and per-obstacle clearance requirements.
fn brute_clear(
    arena: &Arena,
    obstacles: &[Obstacle],
    a: &Vec3,
    b: &Vec3,
    face_req: [[f64; 2]; 3],
    obstacle_req: impl Fn(&Obstacle) -> f64,
) -> bool {
    let reqs: Vec<f64> = obstacles.iter().map(&obstacle_req).collect();
    let n = (((b - a).norm() / 0.01).ceil() as usize).max(1);
    (0..=n).all(|i| {
        let p = a + (b - a) * (i as f64 / n as f64);
        (0..3).all(|k| {
            p[k] - arena.min[k] >= face_req[k][0] - 1e-6
                && arena.max[k] - p[k] >= face_req[k][1] - 1e-6
        }) && obstacles.iter().zip(&reqs).all(|(o, r)| distance(o, &p) >= r - 1e-6)
    })
}

/// Check the whole path of a planner for a vehicle of `radius` with the
/// brute-force checker: the robot's edge by [`brute_robot_edge_safe`], every
/// other edge clear of the planner's inflated map (nothing held to more
/// than the goal's own clearance from it) and never closer than
/// `radius` + [`MIN_CLEARANCE_M`].
pub fn check_path(
    planner: &Rrtx,
    radius: f64,
    arena: &Arena,
    obstacles: &[Obstacle],
    goal: &Vec3,
) -> Result<(), String> {
    let Some(path) = planner.path() else { return Ok(()) };
    let w = &path.waypoints;
    if w.len() < 2 {
        return Err(format!("path with {} waypoints", w.len()));
    }
    if (w[0] - planner.robot_world()).norm() > 1e-9 {
        return Err("path does not start at the robot".into());
    }
    if (w[w.len() - 1] - goal).norm() > 1e-9 {
        return Err("path does not end at the goal".into());
    }
    let floor = radius + MIN_CLEARANCE_M;
    if !brute_robot_edge_safe(arena, obstacles, &w[0], &w[1], floor) {
        return Err(format!("robot edge {:?} -> {:?} breaks the clearance floor", w[0], w[1]));
    }
    let inflation = planner.inflation().max(floor);
    for s in w[1..].windows(2) {
        if !brute_segment_free_to_goal(arena, obstacles, (&s[0], &s[1]), goal, inflation, floor) {
            return Err(format!("segment {:?} -> {:?} collides", s[0], s[1]));
        }
    }
    let len: f64 = w.windows(2).map(|s| (s[1] - s[0]).norm()).sum();
    if (len - path.cost).abs() > 1e-6 {
        return Err(format!("cost {} but length {len}", path.cost));
    }
    Ok(())
}

/// RRTˣ's invariants after `settle()`: parents form a tree rooted at the goal
/// (each child in its parent's child set, no cycles); lmc(v) is the minimum
/// over valid out-neighbours u of d(v,u) + lmc(u) within ε and is realised by
/// the parent; g = lmc within ε outside the queue; finite edge costs are
/// Euclidean lengths; tree edges are collision-free by brute force.
pub fn check_invariants(
    planner: &Rrtx,
    arena: &Arena,
    obstacles: &[Obstacle],
) -> Result<(), String> {
    let n = planner.node_count() as u32;
    let eps = planner.config().epsilon;
    let tol = 1e-9;
    let goal = planner.goal_node();
    let root = planner.node(goal);
    if root.parent.is_some() || root.lmc != 0.0 {
        return Err("goal is not a root with cost 0".into());
    }
    for v in 0..n {
        let nv = planner.node(v);
        for &c in nv.children {
            if planner.node(c).parent != Some(v) {
                return Err(format!(
                    "{c} in children of {v} but its parent is {:?}",
                    planner.node(c).parent
                ));
            }
        }
        if let Some(p) = nv.parent {
            if !planner.node(p).children.contains(&v) {
                return Err(format!("{v} not in the children of its parent {p}"));
            }
        }
        // No cycles: the parent chain reaches the root or ends.
        let (mut u, mut steps) = (v, 0);
        while let Some(p) = planner.node(u).parent {
            u = p;
            steps += 1;
            if steps > n {
                return Err(format!("cycle through {v}"));
            }
        }
        if nv.parent.is_some() && u != goal {
            return Err(format!("{v}'s chain ends at {u}, not the goal"));
        }
        if v == goal {
            continue;
        }
        // lmc = min over valid out-neighbours of d + lmc (within ε).
        let mut best = f64::INFINITY;
        for (u, d) in planner.out_neighbours(v) {
            if d.is_finite() {
                let geo = (planner.node(u).p_world - nv.p_world).norm();
                if (geo - d).abs() > 1e-9 {
                    return Err(format!("edge {v}-{u} cost {d} but length {geo}"));
                }
                best = best.min(d + planner.node(u).lmc);
            }
        }
        if nv.lmc.is_finite() {
            if !(nv.lmc >= best - tol && nv.lmc <= best + eps + tol) {
                return Err(format!("lmc({v}) = {} but min over N+ = {best}", nv.lmc));
            }
            let Some(p) = nv.parent else {
                return Err(format!("{v} has finite lmc and no parent"));
            };
            let d = planner
                .out_neighbours(v)
                .find(|&(u, _)| u == p)
                .map(|(_, d)| d)
                .ok_or_else(|| format!("parent {p} of {v} is not an out-neighbour"))?;
            let via = d + planner.node(p).lmc;
            if !(nv.lmc >= via - tol && nv.lmc <= via + eps + tol) {
                return Err(format!("lmc({v}) = {} but via parent {p}: {via}", nv.lmc));
            }
            let (a, b) = (nv.p_world, planner.node(p).p_world);
            let goal_world = planner.node(goal).p_world;
            let (inflation, floor) = (planner.inflation(), planner.floor());
            if !brute_segment_free_to_goal(
                arena,
                obstacles,
                (&a, &b),
                &goal_world,
                inflation,
                floor,
            ) {
                return Err(format!("tree edge {v}->{p} collides"));
            }
        } else if best.is_finite() {
            return Err(format!("lmc({v}) = inf but a neighbour offers {best}"));
        } else if nv.parent.is_some() {
            return Err(format!("{v} has infinite lmc but a parent"));
        }
        if !planner.in_queue(v)
            && (nv.g - nv.lmc).abs() > eps + tol
            && !(nv.g.is_infinite() && nv.lmc.is_infinite())
        {
            return Err(format!("{v} outside the queue with g {} lmc {}", nv.g, nv.lmc));
        }
    }
    Ok(())
}

/// A scenario's first goto as a planning problem, from the start lifted to
/// the takeoff altitude as `rrtqx-air plan` does.
pub struct ScenarioProblem {
    pub scenario: rrtqx_common::scenario::Scenario,
    pub arena: Arena,
    pub start: Vec3,
    pub goal: Vec3,
}

impl ScenarioProblem {
    /// `scenarios/<file>`.
    pub fn load(file: &str) -> ScenarioProblem {
        use rrtqx_common::scenario::{Command, Scenario};
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios").join(file);
        let scenario = Scenario::load(&path).expect("scenario");
        let arena = scenario.arena();
        let mut start = scenario.start();
        if let Some(Command::Takeoff { altitude }) = scenario.steps.first().map(|s| &s.command) {
            start.z = arena.min[2].max(start.z) + altitude;
        }
        let goal = scenario.first_goal().expect("a goto");
        ScenarioProblem { scenario, arena, start, goal }
    }

    pub fn planner(&self, config: rrtqx_air::planner::PlannerConfig, seed: u64) -> Rrtx {
        let sc = &self.scenario;
        Rrtx::new(
            config,
            self.arena,
            &sc.obstacles,
            sc.vehicle_radius(),
            self.start,
            self.goal,
            seed,
        )
        .expect("a valid problem")
    }

    /// Apply the scenario's map steps in order, as `rrtqx-air plan` does (a
    /// repair each, no growth after it), checking each repaired path by
    /// brute force against the map as it then is: (step index, repaired cost
    /// or `None`) per map step.
    pub fn apply_map_steps(&self, p: &mut Rrtx) -> Vec<(usize, Option<f64>)> {
        use rrtqx_common::scenario::Command;
        let sc = &self.scenario;
        let mut map = sc.obstacles.clone();
        let mut out = Vec::new();
        for (i, step) in sc.steps.iter().enumerate() {
            match &step.command {
                Command::MapAdd { obstacle } => {
                    map.retain(|o| o.id != obstacle.id);
                    map.push(obstacle.clone());
                    p.add_obstacle(obstacle.clone()).expect("a valid obstacle");
                }
                Command::MapRemove { id } => {
                    map.retain(|o| &o.id != id);
                    assert!(p.remove_obstacle(id), "step {i}: unknown {id}");
                }
                Command::MapMove { id, center } => {
                    let o = map.iter_mut().find(|o| &o.id == id).expect("a known obstacle");
                    o.center = (*center).into();
                    assert!(p.move_obstacle(id, *center), "step {i}: unknown {id}");
                }
                _ => continue,
            }
            if p.has_path() {
                check_path(p, sc.vehicle_radius(), &self.arena, &map, &self.goal)
                    .unwrap_or_else(|e| panic!("step {i}: {e}"));
            }
            out.push((i, p.path().map(|q| q.cost)));
        }
        out
    }

    /// Is the planner's path valid, by brute force?
    pub fn check(&self, p: &Rrtx) -> Result<(), String> {
        let sc = &self.scenario;
        check_path(p, sc.vehicle_radius(), &self.arena, &sc.obstacles, &self.goal)
    }
}
