//! The collision judge: contacts of the vehicle's sphere (scenario radius,
//! centred on the body centre) with the TRUE obstacles (never inflated) and
//! with the arena boundary, as events (entering contact), with time and place.
//!
//! What counts, as a flight engineer reads it:
//! - an obstacle contact: sphere distance to the obstacle ≤ 0, airborne or not;
//! - a boundary violation: the sphere crossing a wall (x/y faces) or the
//!   ceiling — the arena is the geofence;
//! - the floor is the ground the vehicle takes off from and lands on (the
//!   body centre rests at z = 0, so the sphere always overlaps the floor near
//!   the ground): standing on it, taking off and landing are not violations.
//!   A touchdown faster than the hard-landing speed is a crash into the floor
//!   and counts as a boundary violation (face "floor").
//!
//! A contact is one event from the step it begins until the sphere is clear
//! again by 1 mm (hysteresis, so grazing a surface is not counted as many
//! events). The minimum clearance is tracked while airborne only: to the true
//! obstacles, and separately to the walls and ceiling.

use crate::obstacles::ObstacleField;
use rrtqx_common::geometry::{Arena, Vec3};
use serde::Serialize;

/// Touching: sphere-to-surface distance at most this (m).
pub const CONTACT_TOLERANCE_M: f64 = 1e-9;
/// A contact ends once the sphere is this clear (m).
pub const CONTACT_EXIT_M: f64 = 1e-3;

/// The arena faces the judge watches (the floor only for crashes).
pub const FACE_NAMES: [&str; 6] = ["x-min", "x-max", "y-min", "y-max", "ceiling", "floor"];

/// What was hit.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ContactKind {
    Obstacle,
    Boundary,
}

/// One contact event.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ContactEvent {
    /// Sim time the contact began (s).
    pub time_s: f64,
    /// Vehicle position then (body centre, world).
    pub p_world: [f64; 3],
    pub kind: ContactKind,
    /// The obstacle id, or "boundary".
    pub what: String,
    /// For a boundary violation, the face: x-min, x-max, y-min, y-max, ceiling, floor.
    pub face: Option<&'static str>,
    /// Vehicle speed then (m/s).
    pub speed_mps: f64,
}

/// Where the vehicle came closest to a true obstacle while airborne.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ClosestPass {
    /// Sim time (s).
    pub time_s: f64,
    /// Vehicle position then (body centre, world).
    pub p_world: [f64; 3],
    /// The obstacle's id.
    pub what: String,
    /// Vehicle speed then (m/s).
    pub speed_mps: f64,
}

/// Counts, events and clearances of one run.
#[derive(Clone, Debug)]
pub struct CollisionJudge {
    pub radius_m: f64,
    pub arena: Arena,
    pub hard_landing_mps: f64,
    in_obstacle: Vec<bool>,
    in_face: [bool; 5],
    contacts: Vec<ContactEvent>,
    collisions: u64,
    boundary_violations: u64,
    min_obstacle_clearance_m: f64,
    min_boundary_clearance_m: f64,
    /// The closest pass so far; its id's buffer is kept, so stepping does
    /// not allocate (`physics_no_alloc`).
    closest: ClosestPass,
    has_closest: bool,
}

impl CollisionJudge {
    pub fn new(radius_m: f64, arena: Arena, n_obstacles: usize, hard_landing_mps: f64) -> Self {
        CollisionJudge {
            radius_m,
            arena,
            hard_landing_mps,
            in_obstacle: vec![false; n_obstacles],
            in_face: [false; 5],
            contacts: Vec::new(),
            collisions: 0,
            boundary_violations: 0,
            min_obstacle_clearance_m: f64::INFINITY,
            min_boundary_clearance_m: f64::INFINITY,
            closest: ClosestPass {
                time_s: 0.0,
                p_world: [0.0; 3],
                what: String::with_capacity(64),
                speed_mps: 0.0,
            },
            has_closest: false,
        }
    }

    /// Clearance (m) of the sphere at `p_world` to each watched face
    /// (walls, ceiling), negative when crossing.
    pub fn face_clearances(&self, p_world: &Vec3) -> [f64; 5] {
        let (a, r) = (&self.arena, self.radius_m);
        [
            p_world.x - a.min[0] - r,
            a.max[0] - p_world.x - r,
            p_world.y - a.min[1] - r,
            a.max[1] - p_world.y - r,
            a.max[2] - p_world.z - r,
        ]
    }

    /// Clearance (m) of the sphere at `p_world` to the nearest true obstacle
    /// (∞ without obstacles; −radius at most, when the centre is inside).
    pub fn obstacle_clearance(&self, p_world: &Vec3, field: &ObstacleField) -> f64 {
        field
            .colliders()
            .iter()
            .map(|c| c.point_distance(p_world) - self.radius_m)
            .fold(f64::INFINITY, f64::min)
    }

    /// Judge the vehicle at `p_world` at time `t_s`.
    pub fn observe(
        &mut self,
        t_s: f64,
        p_world: &Vec3,
        v_world: &Vec3,
        airborne: bool,
        field: &ObstacleField,
    ) {
        let (mut min_obs, mut nearest) = (f64::INFINITY, 0);
        for (i, c) in field.colliders().iter().enumerate() {
            let d = c.point_distance(p_world) - self.radius_m;
            if d < min_obs {
                (min_obs, nearest) = (d, i);
            }
            if d <= CONTACT_TOLERANCE_M {
                if !self.in_obstacle[i] {
                    self.in_obstacle[i] = true;
                    self.collisions += 1;
                    self.contacts.push(ContactEvent {
                        time_s: t_s,
                        p_world: (*p_world).into(),
                        kind: ContactKind::Obstacle,
                        what: field.obstacles()[i].id.clone(),
                        face: None,
                        speed_mps: v_world.norm(),
                    });
                }
            } else if d > CONTACT_EXIT_M {
                self.in_obstacle[i] = false;
            }
        }
        let faces = self.face_clearances(p_world);
        let mut min_bnd = f64::INFINITY;
        for (i, &d) in faces.iter().enumerate() {
            min_bnd = min_bnd.min(d);
            if d <= CONTACT_TOLERANCE_M {
                if !self.in_face[i] {
                    self.in_face[i] = true;
                    self.push_boundary(t_s, p_world, v_world, FACE_NAMES[i]);
                }
            } else if d > CONTACT_EXIT_M {
                self.in_face[i] = false;
            }
        }
        if airborne {
            if min_obs < self.min_obstacle_clearance_m {
                let c = &mut self.closest;
                (c.time_s, c.p_world, c.speed_mps) = (t_s, (*p_world).into(), v_world.norm());
                c.what.clear();
                c.what.push_str(&field.obstacles()[nearest].id);
                self.has_closest = true;
            }
            self.min_obstacle_clearance_m = self.min_obstacle_clearance_m.min(min_obs);
            self.min_boundary_clearance_m = self.min_boundary_clearance_m.min(min_bnd);
        }
    }

    /// A new obstacle was appended to the field (not in contact yet).
    pub fn obstacle_added(&mut self) {
        self.in_obstacle.push(false);
    }

    /// The obstacle at `index` was removed from the field.
    pub fn obstacle_removed(&mut self, index: usize) {
        if index < self.in_obstacle.len() {
            self.in_obstacle.remove(index);
        }
    }

    /// The vehicle touched the ground at `v_world` (before contact zeroed it):
    /// a crash if it came down faster than the hard-landing speed.
    pub fn touchdown(&mut self, t_s: f64, p_world: &Vec3, v_world: &Vec3) {
        if -v_world.z > self.hard_landing_mps {
            self.push_boundary(t_s, p_world, v_world, FACE_NAMES[5]);
        }
    }

    fn push_boundary(&mut self, t_s: f64, p_world: &Vec3, v_world: &Vec3, face: &'static str) {
        self.boundary_violations += 1;
        self.contacts.push(ContactEvent {
            time_s: t_s,
            p_world: (*p_world).into(),
            kind: ContactKind::Boundary,
            what: "boundary".to_string(),
            face: Some(face),
            speed_mps: v_world.norm(),
        });
    }

    pub fn contacts(&self) -> &[ContactEvent] {
        &self.contacts
    }
    /// Obstacle contact events.
    pub fn collisions(&self) -> u64 {
        self.collisions
    }
    /// Wall / ceiling crossings and floor crashes.
    pub fn boundary_violations(&self) -> u64 {
        self.boundary_violations
    }
    /// Least airborne clearance to a true obstacle (∞ if none / never airborne).
    pub fn min_obstacle_clearance_m(&self) -> f64 {
        self.min_obstacle_clearance_m
    }

    /// Where the least airborne obstacle clearance was measured.
    pub fn closest_pass(&self) -> Option<&ClosestPass> {
        self.has_closest.then_some(&self.closest)
    }
    /// Least airborne clearance to a wall or the ceiling (∞ if never airborne).
    pub fn min_boundary_clearance_m(&self) -> f64 {
        self.min_boundary_clearance_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rrtqx_common::geometry::{Obstacle, Shape};

    fn setup() -> (CollisionJudge, ObstacleField) {
        let arena = Arena { min: [0.0; 3], max: [4.0, 4.0, 2.0] };
        let b = Obstacle::new(
            "box",
            Shape::Box { half_extents: [0.5, 0.5, 0.5] },
            Vec3::new(2.0, 2.0, 0.5),
        );
        (CollisionJudge::new(0.2, arena, 1, 1.5), ObstacleField::new(arena, vec![b]))
    }

    #[test]
    fn contact_is_one_event_until_clear() {
        let (mut j, f) = setup();
        let v = Vec3::zeros();
        // Approach the box's +x face (x = 2.5) from 1 m away, go 5 cm in, back out.
        let mut t = 0.0;
        for k in 0..=200 {
            let x = 3.5 - k as f64 * 0.00525;
            j.observe(t, &Vec3::new(x, 2.0, 0.5), &v, true, &f);
            t += 0.001;
        }
        for k in 0..=200 {
            let x = 2.45 + k as f64 * 0.005;
            j.observe(t, &Vec3::new(x, 2.0, 0.5), &v, true, &f);
            t += 0.001;
        }
        assert_eq!(j.collisions(), 1);
        assert_eq!(j.contacts()[0].what, "box");
        assert!((j.contacts()[0].p_world[0] - 2.7).abs() < 0.006);
        assert!((j.min_obstacle_clearance_m() + 0.2).abs() < 0.01);
        // Where the centre first went inside the face (clearance −radius
        // from there on), just before the turn at t = 0.2 s.
        let closest = j.closest_pass().expect("airborne near the box");
        assert_eq!(closest.what, "box");
        assert!((2.49..=2.5).contains(&closest.p_world[0]), "{closest:?}");
        assert!((0.18..=0.2).contains(&closest.time_s), "{closest:?}");
        // A second approach is a second event.
        j.observe(t, &Vec3::new(2.6, 2.0, 0.5), &v, true, &f);
        assert_eq!(j.collisions(), 2);
    }

    #[test]
    fn wall_and_ceiling_are_boundary_violations_floor_is_not() {
        let (mut j, f) = setup();
        let v = Vec3::zeros();
        j.observe(0.0, &Vec3::new(0.5, 0.5, 0.0), &v, false, &f); // on the floor
        assert_eq!(j.boundary_violations(), 0);
        j.observe(0.1, &Vec3::new(0.5, 0.5, 0.1), &v, true, &f); // taking off
        assert_eq!(j.boundary_violations(), 0);
        j.observe(0.2, &Vec3::new(0.19, 0.5, 1.0), &v, true, &f);
        j.observe(0.3, &Vec3::new(0.5, 0.5, 1.85), &v, true, &f);
        assert_eq!(j.boundary_violations(), 2);
        let faces: Vec<_> = j.contacts().iter().map(|c| c.face.unwrap_or("")).collect();
        assert_eq!(faces, ["x-min", "ceiling"]);
        j.touchdown(0.4, &Vec3::new(0.5, 0.5, 0.0), &Vec3::new(0.0, 0.0, -0.5));
        assert_eq!(j.boundary_violations(), 2, "gentle landing");
        j.touchdown(0.5, &Vec3::new(0.5, 0.5, 0.0), &Vec3::new(0.0, 0.0, -3.0));
        assert_eq!(j.boundary_violations(), 3, "crash");
    }
}
