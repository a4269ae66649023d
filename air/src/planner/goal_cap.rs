//! The goal's cap on the inflation: no obstacle and no arena face is
//! inflated past the goal the planner plans to. Each is held to at most the
//! goal's own clearance from it (a micrometre short, so the goal stays
//! free) and never to less than the clearance floor.
//!
//! A goal checked with the initial margin under a low ceiling therefore
//! limits the kinodynamic margin kept from the ceiling alone, not from
//! every box on the way there (the map used to lower the one margin for
//! everything, and a vehicle that deviated more than the lowered margin
//! passed a box 4.6 cm off). The planner's store and the map apply the same
//! rule, so a leg the map checks is a leg the planner could plan.

use super::obstacles::escape_requirement;
use rrtqx_common::geometry::{Arena, Collider, Obstacle, Vec3};

/// The inflation to hold something to that the goal is `goal_clearance`
/// from: `inflation`, but not past the goal and never less than `floor`.
pub fn goal_capped_inflation(inflation: f64, goal_clearance: f64, floor: f64) -> f64 {
    inflation.min((goal_clearance - 1e-6).max(floor))
}

/// The most `obstacle` (planned as `collider`) is inflated by for a goal at
/// `goal_world`: its clearance from the goal, never below `floor`; no cap
/// for a moving obstacle, which does not stay where it would wall the goal
/// off. The map applies the same rule.
pub fn max_inflation_for_goal(
    obstacle: &Obstacle,
    collider: &Collider,
    goal_world: &Vec3,
    floor: f64,
) -> f64 {
    if obstacle.is_moving() {
        return f64::INFINITY;
    }
    goal_capped_inflation(f64::INFINITY, collider.point_distance(goal_world), floor)
}

/// Per arena face — axis, then low / high side — the most it is inflated
/// by: each face has its own clearance from the goal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FaceCaps {
    max_inflation: [[f64; 2]; 3],
}

impl FaceCaps {
    /// No goal: nothing is capped.
    pub const NONE: FaceCaps = FaceCaps { max_inflation: [[f64::INFINITY; 2]; 3] };

    /// The caps that a goal at `goal_world` sets.
    pub fn for_goal(arena: &Arena, goal_world: &Vec3, floor: f64) -> Self {
        let clearance = face_clearances(arena, goal_world);
        FaceCaps {
            max_inflation: clearance
                .map(|side| side.map(|c| goal_capped_inflation(f64::INFINITY, c, floor))),
        }
    }

    /// What `inflation` comes to at each face.
    pub fn inflations(&self, inflation: f64) -> [[f64; 2]; 3] {
        self.max_inflation.map(|side| side.map(|cap| inflation.min(cap)))
    }

    /// The box of points at least each face's `inflation` from it (empty
    /// along an axis where the low corner passes the high one).
    pub fn free_box(&self, arena: &Arena, inflation: f64) -> (Vec3, Vec3) {
        let m = self.inflations(inflation);
        (Vec3::from_fn(|i, _| arena.min[i] + m[i][0]), Vec3::from_fn(|i, _| arena.max[i] - m[i][1]))
    }

    /// What the robot's own edge from `from_world` must keep from each
    /// face: [`escape_requirement`] of its clearance from it, with the
    /// face's `inflation`.
    pub fn escape_requirements(
        &self,
        arena: &Arena,
        from_world: &Vec3,
        inflation: f64,
        floor: f64,
    ) -> [[f64; 2]; 3] {
        let (m, c) = (self.inflations(inflation), face_clearances(arena, from_world));
        std::array::from_fn(|i| {
            std::array::from_fn(|j| escape_requirement(c[i][j].max(0.0), m[i][j], floor))
        })
    }

    /// Is `p_world` at least each face's `inflation` from it?
    pub fn contains(&self, arena: &Arena, p_world: &Vec3, inflation: f64) -> bool {
        faces_clear(arena, p_world, &self.inflations(inflation))
    }
}

/// How far `p_world` is inside each face (negative outside).
pub fn face_clearances(arena: &Arena, p_world: &Vec3) -> [[f64; 2]; 3] {
    std::array::from_fn(|i| [p_world[i] - arena.min[i], arena.max[i] - p_world[i]])
}

/// Is `p_world` at least `required[axis][side]` from each face? (Rounded
/// as [`Arena::contains`], which it is with one requirement for all.)
pub fn faces_clear(arena: &Arena, p_world: &Vec3, required: &[[f64; 2]; 3]) -> bool {
    (0..3).all(|i| {
        p_world[i] >= arena.min[i] + required[i][0] && p_world[i] <= arena.max[i] - required[i][1]
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_face_is_capped_by_its_own_clearance_from_the_goal() {
        let arena = Arena { min: [0.0; 3], max: [10.0, 10.0, 3.0] };
        let caps = FaceCaps::for_goal(&arena, &Vec3::new(5.0, 5.0, 2.7), 0.25);
        assert!(caps.contains(&arena, &Vec3::new(5.0, 5.0, 2.7), 0.32), "the goal stays free");
        assert!(caps.contains(&arena, &Vec3::new(1.0, 1.0, 2.695), 0.32), "the ceiling: 0.30");
        assert!(!caps.contains(&arena, &Vec3::new(1.0, 1.0, 2.705), 0.32));
        assert!(!caps.contains(&arena, &Vec3::new(0.31, 1.0, 1.0), 0.32), "a wall: 0.32");
        assert!(caps.contains(&arena, &Vec3::new(0.33, 1.0, 0.33), 0.32));
        let (lo, hi) = caps.free_box(&arena, 0.32);
        assert!((lo - Vec3::repeat(0.32)).norm() < 1e-12);
        assert!((hi - Vec3::new(9.68, 9.68, 2.7 + 1e-6)).norm() < 1e-12, "{hi:?}");
        // A goal nearer a face than the floor: the floor holds.
        let low = FaceCaps::for_goal(&arena, &Vec3::new(5.0, 5.0, 0.1), 0.25);
        assert_eq!(low.inflations(0.32)[2][0], 0.25);
        assert_eq!(FaceCaps::NONE.inflations(0.32), [[0.32; 2]; 3]);
    }
}
