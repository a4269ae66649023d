//! The true obstacles of the scenario and their motion: static ones stay;
//! tracked (moving) ones move at constant velocity and bounce off the arena
//! walls (specular reflection of the centre, which stays in the arena). The
//! exact parry colliders are built once and only re-posed as they move, so
//! stepping allocates nothing.

use parry3d_f64::math::Vector;
use rrtqx_common::geometry::{Arena, Collider, Obstacle};

/// Every true obstacle with its exact collider.
#[derive(Clone)]
pub struct ObstacleField {
    pub arena: Arena,
    obstacles: Vec<Obstacle>,
    colliders: Vec<Collider>,
}

impl ObstacleField {
    pub fn new(arena: Arena, obstacles: Vec<Obstacle>) -> ObstacleField {
        let colliders = obstacles.iter().map(Obstacle::collider).collect();
        ObstacleField { arena, obstacles, colliders }
    }

    /// Move the tracked obstacles by `dt_s`.
    pub fn step(&mut self, dt_s: f64) {
        for (o, c) in self.obstacles.iter_mut().zip(self.colliders.iter_mut()) {
            if !o.is_moving() {
                continue;
            }
            for i in 0..3 {
                let (lo, hi) = (self.arena.min[i], self.arena.max[i]);
                let mut x = o.center[i] + o.velocity[i] * dt_s;
                if x > hi {
                    x = 2.0 * hi - x;
                    o.velocity[i] = -o.velocity[i].abs();
                } else if x < lo {
                    x = 2.0 * lo - x;
                    o.velocity[i] = o.velocity[i].abs();
                }
                o.center[i] = x.clamp(lo, hi);
            }
            c.world_from_shape.translation = Vector::new(o.center[0], o.center[1], o.center[2]);
        }
    }

    /// Add `obstacle`, or replace the one with its id (shape, pose and
    /// velocity). Returns its index and whether it is new.
    pub fn upsert(&mut self, obstacle: Obstacle) -> (usize, bool) {
        let collider = obstacle.collider();
        match self.obstacles.iter().position(|o| o.id == obstacle.id) {
            Some(i) => {
                self.obstacles[i] = obstacle;
                self.colliders[i] = collider;
                (i, false)
            }
            None => {
                self.obstacles.push(obstacle);
                self.colliders.push(collider);
                (self.obstacles.len() - 1, true)
            }
        }
    }

    /// Remove the obstacle `id`; its former index, if it existed.
    pub fn remove(&mut self, id: &str) -> Option<usize> {
        let i = self.obstacles.iter().position(|o| o.id == id)?;
        self.obstacles.remove(i);
        self.colliders.remove(i);
        Some(i)
    }

    /// All obstacles, current poses.
    pub fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }

    /// Exact colliders, index-aligned with [`obstacles`](Self::obstacles).
    pub fn colliders(&self) -> &[Collider] {
        &self.colliders
    }

    /// The moving ones, current pose and velocity (the mocap's view).
    pub fn tracked(&self) -> Vec<Obstacle> {
        self.obstacles.iter().filter(|o| o.is_moving()).cloned().collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rrtqx_common::geometry::{Shape, Vec3};

    #[test]
    fn moving_obstacle_reflects_and_static_stays() {
        let arena = Arena { min: [0.0; 3], max: [4.0, 4.0, 2.0] };
        let mut m = Obstacle::new("m", Shape::Sphere { radius: 0.2 }, Vec3::new(3.5, 1.0, 1.0));
        m.velocity = [1.0, 0.0, 0.0];
        let s = Obstacle::new("s", Shape::Sphere { radius: 0.2 }, Vec3::new(1.0, 1.0, 1.0));
        let mut f = ObstacleField::new(arena, vec![m, s]);
        for _ in 0..1000 {
            f.step(0.001);
        }
        // 1 s at 1 m/s: 0.5 m to the wall at x = 4, 0.5 m back.
        let o = &f.obstacles()[0];
        assert!((o.center[0] - 3.5).abs() < 1e-9, "{:?}", o.center);
        assert_eq!(o.velocity[0], -1.0);
        assert_eq!(f.obstacles()[1].center, [1.0, 1.0, 1.0]);
        assert_eq!(f.tracked().len(), 1);
        // The collider moved with it.
        f.step(0.5);
        let d = f.colliders()[0].point_distance(&Vec3::new(3.0, 1.0, 1.0));
        assert_eq!(d, 0.0);
        let d = f.colliders()[0].point_distance(&Vec3::new(3.5, 1.0, 1.0));
        assert!((d - 0.3).abs() < 1e-9);
    }
}
