//! The geofence: the last check between the navigator and the tracker. The
//! planner keeps its tree the inflation away from every arena face and
//! goals outside are refused, so a reference outside the fence means
//! something upstream went wrong (a hold where a restarted air found the
//! vehicle blown out of the arena, say). It is moved to the nearest point
//! inside, and counted, so no set-point ever aims out of the arena.

use rrtqx_common::geometry::{Arena, Vec3};

/// The box a reference must lie in: the arena less the vehicle radius on
/// the walls and ceiling. Not the floor: it holds the vehicle up, and a
/// land aims a little below it on purpose (`land_push_m`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Geofence {
    min: Vec3,
    max: Vec3,
}

impl Geofence {
    pub fn new(arena: &Arena, radius_m: f64) -> Geofence {
        let mut min = Vec3::from(arena.min);
        let mut max = Vec3::from(arena.max);
        for i in 0..3 {
            min[i] += radius_m;
            max[i] -= radius_m;
            if min[i] > max[i] {
                let mid = 0.5 * (min[i] + max[i]);
                (min[i], max[i]) = (mid, mid);
            }
        }
        min.z = f64::NEG_INFINITY;
        Geofence { min, max }
    }

    /// `None` when `p_world` is inside; else the nearest point inside.
    pub fn clamp(&self, p_world: &Vec3) -> Option<Vec3> {
        let inside = p_world.zip_zip_map(&self.min, &self.max, |p, lo, hi| p.clamp(lo, hi));
        (inside != *p_world).then_some(inside)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inside_passes_and_outside_moves_to_the_nearest_point_inside() {
        let fence = Geofence::new(&Arena { min: [0.0, 0.0, 0.0], max: [4.0, 3.0, 2.0] }, 0.2);
        assert_eq!(fence.clamp(&Vec3::new(1.0, 1.0, 1.0)), None);
        // A land aims below the floor; the walls and ceiling less the radius.
        assert_eq!(fence.clamp(&Vec3::new(1.0, 1.0, -0.3)), None);
        assert_eq!(fence.clamp(&Vec3::new(5.0, -1.0, 2.5)), Some(Vec3::new(3.8, 0.2, 1.8)));
        assert_eq!(fence.clamp(&Vec3::new(0.1, 1.0, -0.3)), Some(Vec3::new(0.2, 1.0, -0.3)));
    }

    #[test]
    fn an_arena_narrower_than_the_vehicle_fences_to_its_middle() {
        let fence = Geofence::new(&Arena { min: [0.0, 0.0, 0.0], max: [0.3, 3.0, 2.0] }, 0.2);
        assert_eq!(fence.clamp(&Vec3::new(0.0, 1.0, 1.0)), Some(Vec3::new(0.15, 1.0, 1.0)));
    }
}
