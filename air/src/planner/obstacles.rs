//! The obstacle map as the planner sees it: obstacles by id, their exact
//! parry colliders, and a parry [`Bvh`] over their bounding boxes as the
//! broad phase. A segment or point is free when it keeps `inflation` (vehicle
//! radius + kinodynamic margin) from every obstacle and from every arena face.
//!
//! The BVH holds the obstacles' own AABBs; queries loosen the query box by
//! the inflation, so changing the margin never rebuilds it. A moving
//! obstacle is planned against as the volume it sweeps over the planner's
//! horizon at its measured velocity.
//!
//! With a goal set ([`ObstacleStore::set_goal`]) no obstacle and no arena
//! face is inflated past the goal (`goal_cap.rs`).

use super::goal_cap::{faces_clear, max_inflation_for_goal, FaceCaps};
use parry3d_f64::bounding_volume::Aabb;
use parry3d_f64::math::Vector;
use parry3d_f64::partitioning::{Bvh, BvhBuildStrategy};
use rrtqx_common::geometry::{Arena, Collider, Obstacle, Vec3};
use std::collections::HashMap;

/// One obstacle in the store.
#[derive(Clone)]
pub struct Entry {
    pub obstacle: Obstacle,
    /// Exact, and swept when the obstacle moves.
    pub collider: Collider,
    /// The bounding box of the (swept) volume.
    pub lo_world: Vec3,
    pub hi_world: Vec3,
    /// A sphere around the (swept) volume.
    pub bounding_center_world: Vec3,
    pub bounding_radius: f64,
    /// The most this obstacle is inflated by: the goal's clearance from it
    /// (∞ without a goal; see [`max_inflation_for_goal`]).
    pub max_inflation: f64,
}

impl Entry {
    fn new(obstacle: Obstacle, sweep_horizon_s: f64) -> Self {
        let collider = obstacle.swept_collider(sweep_horizon_s);
        let (c, s) = (obstacle.center_world(), collider.sweep_world);
        let h = obstacle.shape.half_extents();
        Entry {
            lo_world: (c - h).inf(&(c + s - h)),
            hi_world: (c + h).sup(&(c + s + h)),
            bounding_center_world: c + 0.5 * s,
            bounding_radius: obstacle.shape.bounding_radius() + 0.5 * s.norm(),
            collider,
            obstacle,
            max_inflation: f64::INFINITY,
        }
    }

    /// What `inflation` comes to for this obstacle.
    pub fn inflation(&self, inflation: f64) -> f64 {
        inflation.min(self.max_inflation)
    }

    fn aabb(&self) -> Aabb {
        to_aabb(&self.lo_world, &self.hi_world)
    }
}

fn v(p: &Vec3) -> Vector {
    Vector::new(p.x, p.y, p.z)
}

fn to_aabb(min_world: &Vec3, max_world: &Vec3) -> Aabb {
    Aabb::new(v(min_world), v(max_world))
}

/// Obstacles, broad phase and exact clearance tests.
pub struct ObstacleStore {
    arena: Arena,
    sweep_horizon_s: f64,
    /// The goal and the clearance floor the inflation is capped by.
    goal: Option<(Vec3, f64)>,
    /// The most each arena face is inflated by.
    faces: FaceCaps,
    slots: Vec<Option<Entry>>,
    free_slots: Vec<u32>,
    by_id: HashMap<String, u32>,
    bvh: Bvh,
}

impl ObstacleStore {
    /// An empty store; moving obstacles are swept over `sweep_horizon_s`.
    pub fn new(arena: Arena, sweep_horizon_s: f64) -> Self {
        ObstacleStore {
            arena,
            sweep_horizon_s,
            goal: None,
            faces: FaceCaps::NONE,
            slots: Vec::new(),
            free_slots: Vec::new(),
            by_id: HashMap::new(),
            bvh: Bvh::new(),
        }
    }

    /// Build from a list at once (binned BVH build).
    pub fn with_obstacles(arena: Arena, sweep_horizon_s: f64, obstacles: &[Obstacle]) -> Self {
        let mut s = Self::new(arena, sweep_horizon_s);
        for o in obstacles {
            s.by_id.insert(o.id.clone(), s.slots.len() as u32);
            s.slots.push(Some(Entry::new(o.clone(), sweep_horizon_s)));
        }
        let leaves: Vec<Aabb> = s.slots.iter().flatten().map(Entry::aabb).collect();
        s.bvh = Bvh::from_leaves(BvhBuildStrategy::Binned, &leaves);
        s
    }

    pub fn arena(&self) -> &Arena {
        &self.arena
    }

    /// Cap every inflation at the goal's clearance (never below `floor`):
    /// see the module doc.
    pub fn set_goal(&mut self, goal_world: Vec3, floor: f64) {
        self.goal = Some((goal_world, floor));
        self.faces = FaceCaps::for_goal(&self.arena, &goal_world, floor);
        for e in self.slots.iter_mut().flatten() {
            e.max_inflation = max_inflation(&self.goal, e);
        }
    }

    /// The box of points at least `inflation` (capped per face) from the
    /// arena faces: where samples are drawn.
    pub fn free_box(&self, inflation: f64) -> (Vec3, Vec3) {
        self.faces.free_box(&self.arena, inflation)
    }

    pub fn len(&self) -> usize {
        self.by_id.len()
    }

    pub fn is_empty(&self) -> bool {
        self.by_id.is_empty()
    }

    pub fn get(&self, id: &str) -> Option<&Entry> {
        self.by_id.get(id).and_then(|&s| self.slots[s as usize].as_ref())
    }

    pub fn iter(&self) -> impl Iterator<Item = &Entry> {
        self.slots.iter().flatten()
    }

    /// Insert (the id must be new); returns its slot.
    pub fn insert(&mut self, obstacle: Obstacle) -> u32 {
        let mut entry = Entry::new(obstacle, self.sweep_horizon_s);
        entry.max_inflation = max_inflation(&self.goal, &entry);
        let aabb = entry.aabb();
        let slot = match self.free_slots.pop() {
            Some(s) => {
                self.slots[s as usize] = Some(entry);
                s
            }
            None => {
                self.slots.push(Some(entry));
                (self.slots.len() - 1) as u32
            }
        };
        if let Some(e) = &self.slots[slot as usize] {
            self.by_id.insert(e.obstacle.id.clone(), slot);
        }
        self.bvh.insert(aabb, slot);
        slot
    }

    /// Remove by id; returns the removed entry.
    pub fn remove(&mut self, id: &str) -> Option<Entry> {
        let slot = self.by_id.remove(id)?;
        self.bvh.remove(slot);
        self.free_slots.push(slot);
        self.slots[slot as usize].take()
    }

    /// Is `p_world` inside the arena shrunk by `inflation` (capped at the
    /// goal's clearance)?
    pub fn in_arena(&self, p_world: &Vec3, inflation: f64) -> bool {
        self.faces.contains(&self.arena, p_world, inflation)
    }

    /// The first obstacle within `inflation` of `p_world`, if any.
    pub fn point_hit(&self, p_world: &Vec3, inflation: f64) -> Option<&Entry> {
        let r = Vec3::repeat(inflation);
        let q = to_aabb(&(p_world - r), &(p_world + r));
        let slots = &self.slots;
        let hit = self.bvh.intersect_aabb(&q).find_map(|s| {
            let e = slots[s as usize].as_ref()?;
            (e.collider.point_distance(p_world) < e.inflation(inflation)).then_some(e)
        });
        hit
    }

    /// Is the point clear of the arena faces and every inflated obstacle?
    pub fn point_free(&self, p_world: &Vec3, inflation: f64) -> bool {
        self.in_arena(p_world, inflation) && self.point_hit(p_world, inflation).is_none()
    }

    /// Is the segment clear of every inflated obstacle and (both endpoints in
    /// the shrunk arena, which is convex) of the arena faces?
    pub fn segment_free(&self, a_world: &Vec3, b_world: &Vec3, inflation: f64) -> bool {
        self.segment_free_with_slack(a_world, b_world, inflation, 0.0)
    }

    /// Is the segment `slack` clearer than [`Self::segment_free`] asks,
    /// from everything (the slack on top of each capped inflation)?
    pub fn segment_free_with_slack(
        &self,
        a_world: &Vec3,
        b_world: &Vec3,
        inflation: f64,
        slack: f64,
    ) -> bool {
        let faces = self.faces.inflations(inflation).map(|side| side.map(|m| m + slack));
        self.segment_clear(a_world, b_world, inflation + slack, &faces, |e| {
            e.inflation(inflation) + slack
        })
    }

    /// Is leaving `from_world` — which may already be inside the inflated
    /// map — along the segment to `to_world` free? Each obstacle (and the
    /// arena) is held to [`escape_requirement`] of the clearance
    /// `from_world` has from it: the full `inflation` when it has that,
    /// never into the lower half of the margin above `floor` when it is in
    /// the upper half, and never closer than now when it is already in the
    /// lower half or inside the floor.
    pub fn escape_free(
        &self,
        from_world: &Vec3,
        to_world: &Vec3,
        inflation: f64,
        floor: f64,
    ) -> bool {
        let faces = self.faces.escape_requirements(&self.arena, from_world, inflation, floor);
        self.segment_clear(from_world, to_world, inflation, &faces, |e| {
            escape_requirement(e.collider.point_distance(from_world), e.inflation(inflation), floor)
        })
    }

    /// The segment keeps `faces[axis][side]` from each arena face and
    /// `req(e)` (at most `inflation`, which bounds the broad phase) from
    /// each obstacle.
    fn segment_clear(
        &self,
        a_world: &Vec3,
        b_world: &Vec3,
        inflation: f64,
        faces: &[[f64; 2]; 3],
        req: impl Fn(&Entry) -> f64,
    ) -> bool {
        let arena = &self.arena;
        if !(faces_clear(arena, a_world, faces) && faces_clear(arena, b_world, faces)) {
            return false;
        }
        let r = Vec3::repeat(inflation);
        let q = to_aabb(&(a_world.inf(b_world) - r), &(a_world.sup(b_world) + r));
        let slots = &self.slots;
        let blocked = self.bvh.intersect_aabb(&q).any(|s| {
            slots[s as usize].as_ref().is_some_and(|e| segment_hits(e, a_world, b_world, req(e)))
        });
        !blocked
    }
}

/// The clearance the robot's own edge must keep from something it is now
/// `clearance` from: a vehicle that deviated into the kinodynamic margin
/// (or that an obstacle moved towards) may fly out of it.
///
/// - `clearance ≥ inflation`: the full inflation, as every other edge
///   (the caller passes it capped for the goal);
/// - in the upper half of the margin, `floor + ½(inflation − floor) ≤
///   clearance < inflation`: 90 % of the present clearance, but never
///   into the lower half;
/// - in the lower half, and inside the floor (only a deviation or a moving
///   obstacle gets it there): never closer than now, less a micrometre.
///   The distance to a convex obstacle along a segment is convex, so such
///   an edge leads away. An edge that kept only the floor, or half way
///   down to it, is flown below it by the deviation that put the vehicle
///   there: with the floor, the real-time lab flight came to 4.975 cm
///   after its margin grew; with half way, to 4.3 cm after backing out of
///   a box's corner.
///
/// The requirement is continuous and monotone below `inflation`.
pub fn escape_requirement(clearance: f64, inflation: f64, floor: f64) -> f64 {
    if clearance >= inflation {
        inflation
    } else {
        let lower_half = floor + 0.5 * (inflation - floor).max(0.0);
        (0.9 * clearance).max(clearance.min(lower_half)) - 1e-6
    }
    .max(0.0)
}

/// The cap on an obstacle's inflation that `goal` (and its floor) sets: none
/// for one that moves (it moves on; see [`max_inflation_for_goal`]).
fn max_inflation(goal: &Option<(Vec3, f64)>, e: &Entry) -> f64 {
    goal.map_or(f64::INFINITY, |(g, floor)| {
        max_inflation_for_goal(&e.obstacle, &e.collider, &g, floor)
    })
}

/// Does the segment pass within `inflation` of this obstacle (exact; the
/// caller caps the inflation for the goal, [`Entry::inflation`])?
pub fn segment_hits(e: &Entry, a_world: &Vec3, b_world: &Vec3, inflation: f64) -> bool {
    // Cheap reject on the AABB loosened by the inflation.
    let lo = e.lo_world - Vec3::repeat(inflation);
    let hi = e.hi_world + Vec3::repeat(inflation);
    for i in 0..3 {
        if a_world[i].max(b_world[i]) < lo[i] || a_world[i].min(b_world[i]) > hi[i] {
            return false;
        }
    }
    e.collider.segment_within(a_world, b_world, inflation)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rrtqx_common::geometry::Shape;

    #[test]
    fn segment_and_point_checks_respect_inflation() {
        let arena = Arena { min: [0.0; 3], max: [10.0; 3] };
        let mut s = ObstacleStore::new(arena, 0.5);
        s.insert(Obstacle::new("s", Shape::Sphere { radius: 1.0 }, Vec3::new(5.0, 5.0, 5.0)));
        let a = Vec3::new(1.0, 6.4, 5.0);
        let b = Vec3::new(9.0, 6.4, 5.0);
        assert!(s.segment_free(&a, &b, 0.3));
        assert!(!s.segment_free(&a, &b, 0.5));
        assert!(!s.point_free(&Vec3::new(5.0, 6.2, 5.0), 0.3));
        assert!(!s.point_free(&Vec3::new(0.1, 1.0, 1.0), 0.3));
        s.remove("s");
        assert!(s.segment_free(&a, &b, 0.5));
        assert!(s.is_empty());
    }
}

#[cfg(test)]
mod goal_cap_tests {
    use super::*;
    use rrtqx_common::geometry::Shape;

    fn ball(id: &str, center: [f64; 3]) -> Obstacle {
        Obstacle::new(id, Shape::Sphere { radius: 0.5 }, Vec3::from(center))
    }

    /// A goal 0.30 m under a 3 m ceiling, floor 0.25, inflation 0.32: the
    /// ceiling is held to 0.30 everywhere, a ball far from the goal to the
    /// full 0.32, one 0.28 from the goal to 0.28, one 0.20 from it (the
    /// goal is then not free at all) to the floor.
    #[test]
    fn a_goal_caps_the_inflation_of_what_is_near_it_only() {
        let arena = Arena { min: [0.0; 3], max: [10.0, 10.0, 3.0] };
        let goal = Vec3::new(5.0, 5.0, 2.7);
        let (floor, inflation) = (0.25, 0.32);
        let mut s = ObstacleStore::with_obstacles(arena, 0.5, &[ball("far", [2.0, 2.0, 1.5])]);
        s.set_goal(goal, floor);
        assert!(s.point_free(&goal, inflation), "the goal stays free");
        assert!(s.in_arena(&Vec3::new(1.0, 1.0, 2.695), inflation), "the ceiling is held to 0.30");
        assert!(!s.in_arena(&Vec3::new(1.0, 1.0, 2.705), inflation));
        assert!(!s.in_arena(&Vec3::new(0.31, 1.0, 1.0), inflation), "a wall keeps 0.32");
        assert!(!s.point_free(&Vec3::new(2.0, 2.0, 1.5 + 0.5 + 0.31), inflation), "far: 0.32");
        // Inserted after the goal was set: capped as well.
        s.insert(ball("near", [5.0, 5.0 - 0.5 - 0.28, 2.7]));
        let by_near = |d: f64| Vec3::new(5.0, 5.0 - 0.28 + d, 2.7);
        assert!(s.point_free(&goal, inflation));
        // The string pull's slack goes on top of the cap, not under it.
        let low = Vec3::new(0.0, 0.0, -0.1);
        let across = |d: f64| (by_near(d) + low - Vec3::x(), by_near(d) + low + Vec3::x());
        let (a, b) = across(0.29); // 0.296 from it (0.1 lower)
        assert!(s.segment_free(&a, &b, inflation));
        assert!(!s.segment_free_with_slack(&a, &b, inflation, 0.02), "0.28 + 0.02 asked");
        let (a, b) = across(0.305); // 0.311
        assert!(s.segment_free_with_slack(&a, &b, inflation, 0.02));
        let under = |z: f64| (Vec3::new(2.0, 8.0, z), Vec3::new(3.0, 8.0, z));
        let (a, b) = under(3.0 - 0.31);
        assert!(
            s.segment_free(&a, &b, inflation)
                && !s.segment_free_with_slack(&a, &b, inflation, 0.02)
        );
        assert!(s.point_hit(&by_near(0.279), inflation).is_some());
        assert!(s.point_hit(&by_near(0.2805), inflation).is_none(), "near: 0.28");
        s.insert(ball("touching", [5.0 + 0.5 + 0.2, 5.0, 2.7]));
        assert!(!s.point_free(&goal, inflation), "never below the floor");
        // Beside "touching": 0.24 from it breaks the floor, 0.26 keeps it
        // (uncapped, 0.32 would be asked).
        let (lo, hi) = (|x: f64| Vec3::new(x, 5.0, 2.0), |x: f64| Vec3::new(x, 5.0, 2.6));
        assert!(!s.segment_free(&lo(6.44), &hi(6.44), inflation));
        assert!(s.segment_free(&lo(6.46), &hi(6.46), inflation));
        let far = s.get("far").unwrap();
        let (a, b) = (Vec3::new(2.0, 3.0, 2.31), Vec3::new(2.0, 2.0, 2.31));
        assert!(segment_hits(far, &a, &b, far.inflation(inflation)), "far keeps 0.32");
    }
}

#[cfg(test)]
mod escape_tests {
    use super::*;
    use rrtqx_common::geometry::Shape;

    /// A unit sphere at the origin, inflation 0.35 (radius 0.2, floor 0.05,
    /// margin 0.1), floor 0.25; the robot starts `c` from its surface on the
    /// -y side and flies past it to +x, the segment's closest approach being
    /// `pass` from the surface.
    fn escape(c: f64, pass: f64) -> bool {
        let arena = Arena { min: [-10.0; 3], max: [10.0; 3] };
        let mut s = ObstacleStore::new(arena, 0.5);
        s.insert(Obstacle::new("s", Shape::Sphere { radius: 1.0 }, Vec3::zeros()));
        // From (0, -(1 + c)), a line at distance 1 + pass from the centre.
        let from = Vec3::new(0.0, -(1.0 + c), 0.0);
        let r0 = 1.0 + c;
        let rp = 1.0 + pass;
        // The line's foot F is rp from the centre at the angle θ from the
        // start's direction; the segment runs to F and as far again.
        let theta = (rp / r0).acos();
        let dir = Vec3::new(theta.cos(), theta.sin(), 0.0);
        let to = from + dir * (2.0 * (r0 * r0 - rp * rp).sqrt());
        s.escape_free(&from, &to, 0.35, 0.25)
    }

    #[test]
    fn the_robot_edge_never_cuts_into_the_lower_half_of_the_margin() {
        // Outside the inflation: the full inflation.
        assert!(escape(0.5, 0.36));
        assert!(!escape(0.5, 0.34));
        // In the upper half of the margin (0.3 to 0.35) at 0.34: 90 %,
        // 0.306.
        assert!(escape(0.34, 0.307));
        assert!(!escape(0.34, 0.305));
        // At 0.32, 90 % would be 0.288: the lower half starts at 0.3.
        assert!(escape(0.32, 0.301));
        assert!(!escape(0.32, 0.295), "into the lower half of the margin");
        // In the lower half (0.25 to 0.3): never closer than now.
        assert!(!escape(0.28, 0.265), "half way down to the floor is flown below it");
        assert!(escape(0.28, 0.28 - 1e-7));
        // Already inside the floor (deviated): never closer than now.
        assert!(!escape(0.2, 0.19));
        assert!(escape(0.2, 0.2 - 1e-7));
    }

    #[test]
    fn the_requirement_is_continuous_and_bounded() {
        let (inflation, floor) = (0.35, 0.25);
        let mut last = 0.0;
        for i in 0..=400 {
            let c = i as f64 * 0.001;
            let r = escape_requirement(c, inflation, floor);
            assert!(r <= c.max(0.0) + 1e-12 || c >= inflation, "{c}: {r}");
            assert!(r >= c.min(floor) - 1e-6, "{c}: {r} below the floor");
            assert!(r >= c.min(0.3) - 1e-6 || c >= inflation, "{c}: {r} into the lower half");
            assert!(r >= last - 1e-6, "{c}: {r} not monotone");
            last = r;
        }
    }
}

#[cfg(test)]
mod bvh_tests {
    use super::*;
    use rrtqx_common::geometry::Shape;

    #[test]
    fn bvh_finds_every_obstacle_after_remove_and_reinsert() {
        let arena = Arena { min: [0.0; 3], max: [8.0, 6.0, 3.0] };
        let s0 = Obstacle::new("o0", Shape::Sphere { radius: 1.16 }, Vec3::new(6.1, 4.8, 1.0));
        let s1 = Obstacle::new("o1", Shape::Sphere { radius: 0.2 }, Vec3::new(1.5, 0.5, 0.3));
        let mut s = ObstacleStore::with_obstacles(arena, 0.5, &[s0.clone(), s1]);
        s.remove("o0");
        let mut m = s0.clone();
        m.center = [1.5, 2.07, 0.3];
        s.insert(m);
        s.insert(Obstacle::new("o2", Shape::Sphere { radius: 0.2 }, Vec3::new(1.5, 0.5, 0.3)));
        for (p, id) in [((1.5, 2.07, 0.5), "o0"), ((1.5, 0.5, 0.35), "o1")] {
            let p = Vec3::new(p.0, p.1, p.2);
            assert!(s.point_hit(&p, 0.1).is_some(), "{id} not found");
        }
    }
}
