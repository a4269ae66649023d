//! Informed sampling (Gammell, Srinivasa & Barfoot, IROS 2014): once a
//! robot → goal path of cost c_best is known, only points x with
//! |x − robot| + |x − goal| < c_best can lie on a shorter path. That set is a
//! prolate spheroid with the robot and the goal as foci; sampling it
//! uniformly spends the growth where it can still lower the cost.
//!
//! The tree is dynamic, so only a share of the samples
//! (`planner.rrtx.informed_fraction`) is informed: the rest stay uniform over
//! the arena and keep the tree covering the space a repair round a new
//! obstacle needs. c_best is the tree cost of the current path, so the
//! spheroid grows again when an obstacle makes the path longer, and no
//! informed sample is drawn while there is no path.

use super::rrtx::Rrtx;
use nalgebra::{Rotation3, Vector3};
use rand::RngExt;
use rand_distr::{Distribution, UnitBall};
use rrtqx_common::geometry::Vec3;

/// Rejection tries for a sample of the spheroid inside the arena (less its
/// inflation) before the caller falls back to a uniform sample.
const TRIES: usize = 16;

/// A unit-ball sample costs about 1.9 cube samples (π/6 of the cube is the
/// ball): sampling the box and keeping what falls in the spheroid is the
/// cheaper way when the box is less than this many spheroid volumes.
const BALL_COST: f64 = 1.9;

/// The informed set of a path of cost `c`: the prolate spheroid with foci
/// `a_world`, `b_world` and transverse diameter `c`.
#[derive(Clone, Copy, Debug)]
pub struct Spheroid {
    a_world: Vec3,
    b_world: Vec3,
    c: f64,
    center_world: Vec3,
    world_from_spheroid: Rotation3<f64>,
    /// Semi-axes: along the foci, then the two equal ones across.
    radii: Vec3,
}

impl Spheroid {
    /// `None` when `c` does not exceed the foci's distance (no shorter path
    /// exists) or is not finite.
    pub fn new(a_world: &Vec3, b_world: &Vec3, c: f64) -> Option<Spheroid> {
        let ab = b_world - a_world;
        let c_min = ab.norm();
        if !(c.is_finite() && c > c_min) {
            return None;
        }
        let r_minor = 0.5 * (c * c - c_min * c_min).sqrt();
        let world_from_spheroid = if c_min > 1e-12 {
            // rotation_between is None only for opposite vectors: a half turn.
            Rotation3::rotation_between(&Vector3::x(), &ab).unwrap_or_else(|| {
                Rotation3::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI)
            })
        } else {
            Rotation3::identity()
        };
        Some(Spheroid {
            a_world: *a_world,
            b_world: *b_world,
            c,
            center_world: 0.5 * (a_world + b_world),
            world_from_spheroid,
            radii: Vec3::new(0.5 * c, r_minor, r_minor),
        })
    }

    /// The point a unit-ball point `u` maps to: a uniform `u` gives a
    /// uniform point of the spheroid.
    pub fn point(&self, u: &Vec3) -> Vec3 {
        self.center_world + self.world_from_spheroid * self.radii.component_mul(u)
    }

    pub fn contains(&self, p_world: &Vec3) -> bool {
        (p_world - self.a_world).norm() + (p_world - self.b_world).norm() <= self.c
    }

    pub fn volume(&self) -> f64 {
        4.0 / 3.0 * std::f64::consts::PI * self.radii.product()
    }

    /// The world-axis bounding box (lo, hi).
    pub fn bounds(&self) -> (Vec3, Vec3) {
        let r = self.world_from_spheroid.matrix();
        let half = Vec3::from_fn(|i, _| {
            (0..3).map(|k| (r[(i, k)] * self.radii[k]).powi(2)).sum::<f64>().sqrt()
        });
        (self.center_world - half, self.center_world + half)
    }
}

impl Rrtx {
    /// A uniform sample of the current path's informed set inside the arena
    /// less the inflation: drawn in the spheroid and kept when inside the
    /// arena, or drawn in the box where the two overlap and kept when inside
    /// the spheroid, whichever wastes less (a long path in a flat room makes
    /// a spheroid much larger than the room). `None` without a path, when
    /// the path is already the straight line, or after [`TRIES`] misses.
    pub(crate) fn informed_sample(&mut self) -> Option<Vec3> {
        let goal_world = self.graph.get(self.goal).p_world;
        let spheroid = Spheroid::new(&self.robot_world, &goal_world, self.cost()?)?;
        let (free_lo, free_hi) = self.obstacles.free_box(self.inflation());
        let (s_lo, s_hi) = spheroid.bounds();
        let lo = s_lo.sup(&free_lo);
        let hi = s_hi.inf(&free_hi);
        if (0..3).any(|i| hi[i] <= lo[i]) {
            return None;
        }
        let in_box = |p: &Vec3| (0..3).all(|i| p[i] >= lo[i] && p[i] <= hi[i]);
        if (hi - lo).product() < BALL_COST * spheroid.volume() {
            for _ in 0..TRIES {
                let p = Vec3::from_fn(|i, _| self.rng.random_range(lo[i]..hi[i]));
                if spheroid.contains(&p) {
                    return Some(p);
                }
            }
        } else {
            for _ in 0..TRIES {
                let u: [f64; 3] = UnitBall.sample(&mut self.rng);
                let p = spheroid.point(&Vec3::from(u));
                if in_box(&p) {
                    return Some(p);
                }
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn spheroid_points_lie_in_the_informed_set_and_fill_it() {
        let a = Vec3::new(1.0, -2.0, 0.5);
        let b = Vec3::new(4.0, 2.0, 1.5);
        let c_min = (b - a).norm();
        let s = Spheroid::new(&a, &b, 1.3 * c_min).unwrap();
        let (lo, hi) = s.bounds();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let n = 20_000;
        let (mut near_focus, mut mean, mut reach) = (0, Vec3::zeros(), Vec3::zeros());
        for _ in 0..n {
            let u: [f64; 3] = UnitBall.sample(&mut rng);
            let p = s.point(&Vec3::from(u));
            assert!(s.contains(&(p + 1e-9 * (s.center_world - p))), "{p:?} outside");
            assert!((0..3).all(|i| p[i] >= lo[i] - 1e-9 && p[i] <= hi[i] + 1e-9));
            near_focus += usize::from((p - a).norm() < 0.25 * c_min);
            mean += p / n as f64;
            reach = reach.sup(&(p - s.center_world).abs());
        }
        // Uniform over the spheroid: centred between the foci, reaching the
        // foci's ends (not only the middle), and the box is tight.
        assert!((mean - s.center_world).norm() < 0.03 * c_min, "mean {mean:?}");
        assert!(near_focus > n / 100, "{near_focus} samples near the robot");
        let half = 0.5 * (hi - lo);
        assert!((0..3).all(|i| reach[i] > 0.95 * half[i]), "{reach:?} vs {half:?}");
        assert!(
            (s.volume()
                - 4.0 / 3.0 * std::f64::consts::PI * 0.5 * 1.3 * c_min * s.radii.y * s.radii.z)
                .abs()
                < 1e-9
        );
    }

    #[test]
    fn no_informed_set_without_room_for_a_shorter_path() {
        let a = Vec3::zeros();
        let b = Vec3::new(0.0, 0.0, 3.0);
        assert!(Spheroid::new(&a, &b, 3.0).is_none());
        assert!(Spheroid::new(&a, &b, f64::INFINITY).is_none());
        // Foci along −x: the half-turn branch still maps into the set.
        let s = Spheroid::new(&Vec3::new(2.0, 0.0, 0.0), &a, 2.5).unwrap();
        assert!(s.contains(&(s.point(&(0.999 * Vec3::x())))));
    }
}
