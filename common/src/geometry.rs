//! Geometry shared by planner, sim and ground: the arena (flight volume),
//! obstacle shapes in the ENU world frame, and exact clearance queries.
//!
//! Shapes are plain data (serde) so they travel in messages and scenario
//! files; the exact distance queries go through `parry3d-f64` so that the
//! planner's inflated-obstacle checks and the sim's collision judge agree on
//! one geometry. Vertical cylinders are parry cylinders (axis y) rotated so
//! their axis is world z.

use nalgebra::Vector3;
use parry3d_f64::math::{Pose, Rotation, Vector};
use parry3d_f64::query;
use parry3d_f64::shape::{Ball, Cuboid, Cylinder, Segment, SharedShape, Triangle};
use serde::{Deserialize, Serialize};

/// A position or vector in the ENU world frame, metres.
pub type Vec3 = Vector3<f64>;

/// The flight volume (geofence): an axis-aligned box in the world frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Arena {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

impl Arena {
    pub fn min_world(&self) -> Vec3 {
        Vec3::from(self.min)
    }
    pub fn max_world(&self) -> Vec3 {
        Vec3::from(self.max)
    }
    /// Is `p_world` inside the arena, at least `margin` from every face?
    pub fn contains(&self, p_world: &Vec3, margin: f64) -> bool {
        (0..3).all(|i| p_world[i] >= self.min[i] + margin && p_world[i] <= self.max[i] - margin)
    }
    /// Distance from `p_world` to the nearest arena face (negative outside).
    pub fn clearance(&self, p_world: &Vec3) -> f64 {
        (0..3)
            .map(|i| (p_world[i] - self.min[i]).min(self.max[i] - p_world[i]))
            .fold(f64::INFINITY, f64::min)
    }
    pub fn volume(&self) -> f64 {
        (0..3).map(|i| (self.max[i] - self.min[i]).max(0.0)).product()
    }
}

/// Distance from `p` to the segment `a`–`b`.
pub fn point_segment_distance(p: &Vec3, a: &Vec3, b: &Vec3) -> f64 {
    let ab = b - a;
    let len2 = ab.norm_squared();
    let s = if len2 > 0.0 { ((p - a).dot(&ab) / len2).clamp(0.0, 1.0) } else { 0.0 };
    (p - (a + ab * s)).norm()
}

/// Distance between the segments a–b and c–d (parry's closed form).
pub fn segment_segment_distance(a: &Vec3, b: &Vec3, c: &Vec3, d: &Vec3) -> f64 {
    let (first, second) = (Segment::new(vector(a), vector(b)), Segment::new(vector(c), vector(d)));
    let (on_first, on_second) =
        query::closest_points::closest_points_segment_segment_with_locations_nD(
            (&first.a, &first.b),
            (&second.a, &second.b),
        );
    (first.point_at(&on_first) - second.point_at(&on_second)).length()
}

/// An obstacle shape, centred on its obstacle's `center`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Shape {
    /// Axis-aligned box.
    Box {
        half_extents: [f64; 3],
    },
    Sphere {
        radius: f64,
    },
    /// Cylinder with a vertical (world z) axis.
    Cylinder {
        radius: f64,
        half_height: f64,
    },
}

impl Shape {
    /// The scenario-file name of this kind.
    pub fn kind(&self) -> &'static str {
        match self {
            Shape::Box { .. } => "box",
            Shape::Sphere { .. } => "sphere",
            Shape::Cylinder { .. } => "cylinder",
        }
    }

    /// Half extents of the axis-aligned bounding box.
    pub fn half_extents(&self) -> Vec3 {
        match *self {
            Shape::Box { half_extents } => Vec3::from(half_extents),
            Shape::Sphere { radius } => Vec3::repeat(radius),
            Shape::Cylinder { radius, half_height } => Vec3::new(radius, radius, half_height),
        }
    }

    /// Radius of the smallest sphere about the centre that holds the shape.
    pub fn bounding_radius(&self) -> f64 {
        match *self {
            Shape::Sphere { radius } => radius,
            Shape::Box { .. } | Shape::Cylinder { .. } => self.half_extents().norm(),
        }
    }

    /// Every dimension finite and strictly positive.
    pub fn is_valid(&self) -> bool {
        let ok = |x: f64| x.is_finite() && x > 0.0;
        match *self {
            Shape::Box { half_extents } => half_extents.iter().all(|&x| ok(x)),
            Shape::Sphere { radius } => ok(radius),
            Shape::Cylinder { radius, half_height } => ok(radius) && ok(half_height),
        }
    }

    /// Volume of the shape (m³).
    pub fn volume(&self) -> f64 {
        match *self {
            Shape::Box { half_extents } => 8.0 * half_extents.iter().product::<f64>(),
            Shape::Sphere { radius } => 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3),
            Shape::Cylinder { radius, half_height } => {
                std::f64::consts::PI * radius * radius * 2.0 * half_height
            }
        }
    }

    /// The parry shape and its pose when centred at `center_world`.
    pub fn to_parry(&self, center_world: &Vec3) -> (SharedShape, Pose) {
        let t = Vector::new(center_world.x, center_world.y, center_world.z);
        match *self {
            Shape::Box { half_extents } => (
                SharedShape::new(Cuboid::new(Vector::from_array(half_extents))),
                Pose::from_translation(t),
            ),
            Shape::Sphere { radius } => {
                (SharedShape::new(Ball::new(radius)), Pose::from_translation(t))
            }
            Shape::Cylinder { radius, half_height } => (
                SharedShape::new(Cylinder::new(half_height, radius)),
                // parry's cylinder axis is local y; turn it onto world z.
                Pose::from_parts(t, Rotation::from_rotation_x(std::f64::consts::FRAC_PI_2)),
            ),
        }
    }
}

/// An obstacle in the world frame. `velocity_world` is non-zero for a tracked
/// (moving) obstacle.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Obstacle {
    pub id: String,
    pub shape: Shape,
    pub center: [f64; 3],
    pub velocity: [f64; 3],
}

impl Obstacle {
    pub fn new(id: impl Into<String>, shape: Shape, center_world: Vec3) -> Self {
        Obstacle { id: id.into(), shape, center: center_world.into(), velocity: [0.0; 3] }
    }
    pub fn center_world(&self) -> Vec3 {
        Vec3::from(self.center)
    }
    pub fn velocity_world(&self) -> Vec3 {
        Vec3::from(self.velocity)
    }
    pub fn is_moving(&self) -> bool {
        self.velocity.iter().any(|v| *v != 0.0)
    }
    /// The obstacle `dt_s` later, moved at its velocity.
    pub fn advanced_by(&self, dt_s: f64) -> Obstacle {
        let center_world = self.center_world() + self.velocity_world() * dt_s;
        Obstacle { center: center_world.into(), ..self.clone() }
    }
    /// An exact collider for clearance queries.
    pub fn collider(&self) -> Collider {
        Collider::new(&self.shape, &self.center_world())
    }
    /// A collider for the volume the obstacle sweeps over the next
    /// `horizon_s` at its velocity (its own volume when it is still).
    pub fn swept_collider(&self, horizon_s: f64) -> Collider {
        self.collider().swept(self.velocity_world() * horizon_s)
    }
}

/// A parry shape at its world pose, for exact distance queries, with the
/// plain shape it came from (for the closed-form filters of
/// [`segment_within`](Collider::segment_within)).
///
/// With a non-zero `sweep_world` the collider is the volume the shape
/// sweeps when its centre moves from `center_world` by `sweep_world` (the
/// Minkowski sum of the shape and that segment), still exact: a point's
/// distance to it is the distance of the segment `p − sweep … p` to the
/// shape, and a segment's is that of the parallelogram it sweeps backwards
/// (two triangles). A swept sphere is a capsule, answered in closed form
/// (segment–segment distance less the radius).
#[derive(Clone, Debug)]
pub struct Collider {
    pub shape: SharedShape,
    pub world_from_shape: Pose,
    pub kind: Shape,
    pub center_world: Vec3,
    pub sweep_world: Vec3,
}

fn vector(p: &Vec3) -> Vector {
    Vector::new(p.x, p.y, p.z)
}

impl Collider {
    pub fn new(shape: &Shape, center_world: &Vec3) -> Self {
        let (parry_shape, world_from_shape) = shape.to_parry(center_world);
        Collider {
            shape: parry_shape,
            world_from_shape,
            kind: *shape,
            center_world: *center_world,
            sweep_world: Vec3::zeros(),
        }
    }

    /// The volume this collider sweeps moving by `sweep_world`.
    pub fn swept(self, sweep_world: Vec3) -> Self {
        Collider { sweep_world, ..self }
    }

    pub fn is_swept(&self) -> bool {
        self.sweep_world != Vec3::zeros()
    }

    /// A swept sphere is a capsule: its axis from the centre along the
    /// sweep, and its radius.
    fn capsule(&self) -> Option<(Vec3, Vec3, f64)> {
        match self.kind {
            Shape::Sphere { radius } if self.is_swept() => {
                Some((self.center_world, self.center_world + self.sweep_world, radius))
            }
            _ => None,
        }
    }

    /// Distance from `p_world` to the shape's surface (0 inside).
    pub fn point_distance(&self, p_world: &Vec3) -> f64 {
        if let Some((c, d, radius)) = self.capsule() {
            return (point_segment_distance(p_world, &c, &d) - radius).max(0.0);
        }
        if self.is_swept() {
            return self.shape_segment_distance(&(p_world - self.sweep_world), p_world);
        }
        self.shape.distance_to_point(&self.world_from_shape, vector(p_world), true)
    }

    /// Exact distance between the segment `a_world`–`b_world` and the shape
    /// (0 when they touch or overlap).
    pub fn segment_distance(&self, a_world: &Vec3, b_world: &Vec3) -> f64 {
        if !self.is_swept() {
            return self.shape_segment_distance(a_world, b_world);
        }
        if let Some((c, d, radius)) = self.capsule() {
            return (segment_segment_distance(a_world, b_world, &c, &d) - radius).max(0.0);
        }
        self.parallelogram_distance(a_world, b_world)
    }

    /// Any swept shape's distance to a segment: that of the parallelogram
    /// the segment sweeps backwards (two triangles, parry's GJK).
    fn parallelogram_distance(&self, a_world: &Vec3, b_world: &Vec3) -> f64 {
        let s = self.sweep_world;
        let (a, b, b_back, a_back) = (a_world, b_world, b_world - s, a_world - s);
        let first = Triangle::new(vector(a), vector(b), vector(&b_back));
        let second = Triangle::new(vector(a), vector(&b_back), vector(&a_back));
        self.distance_to(&first).min(self.distance_to(&second))
    }

    /// The unswept shape's distance to a segment.
    fn shape_segment_distance(&self, a_world: &Vec3, b_world: &Vec3) -> f64 {
        self.distance_to(&Segment::new(vector(a_world), vector(b_world)))
    }

    fn distance_to(&self, other: &dyn parry3d_f64::shape::Shape) -> f64 {
        // Every shape here is convex with a support map, so the default
        // dispatcher always answers; keep the conservative answer otherwise.
        query::distance(&Pose::IDENTITY, other, &self.world_from_shape, self.shape.as_ref())
            .map_or(0.0, |d| d.distance)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::strategy::Strategy;

    #[test]
    fn box_point_distance_is_exact() {
        let c =
            Collider::new(&Shape::Box { half_extents: [0.5, 1.0, 2.0] }, &Vec3::new(1.0, 0.0, 0.0));
        assert!((c.point_distance(&Vec3::new(3.0, 0.0, 0.0)) - 1.5).abs() < 1e-9);
        assert_eq!(c.point_distance(&Vec3::new(1.0, 0.5, 0.0)), 0.0);
    }

    #[test]
    fn cylinder_axis_is_vertical() {
        let c = Collider::new(
            &Shape::Cylinder { radius: 0.5, half_height: 2.0 },
            &Vec3::new(0.0, 0.0, 2.0),
        );
        // 1.5 m above the centre is still inside (half height 2).
        assert_eq!(c.point_distance(&Vec3::new(0.0, 0.0, 3.5)), 0.0);
        // 1 m to the side is 0.5 outside the radius.
        assert!((c.point_distance(&Vec3::new(1.0, 0.0, 2.0)) - 0.5).abs() < 1e-6);
        assert!((c.point_distance(&Vec3::new(0.0, 0.0, 5.0)) - 1.0).abs() < 1e-6);
    }

    #[test]
    fn segment_distance_passes_beside_a_sphere() {
        let c = Collider::new(&Shape::Sphere { radius: 1.0 }, &Vec3::zeros());
        let d = c.segment_distance(&Vec3::new(-5.0, 2.0, 0.0), &Vec3::new(5.0, 2.0, 0.0));
        assert!((d - 1.0).abs() < 1e-6, "{d}");
        let hit = c.segment_distance(&Vec3::new(-5.0, 0.5, 0.0), &Vec3::new(5.0, 0.5, 0.0));
        assert_eq!(hit, 0.0);
    }

    fn v3() -> impl Strategy<Value = Vec3> {
        proptest::array::uniform3(-3.0..3.0f64).prop_map(Vec3::from)
    }

    proptest::proptest! {
        /// The swept sphere's closed form (a capsule) against the general
        /// swept query (the parallelogram the segment sweeps backwards, two
        /// triangles, by parry's GJK), for points and segments.
        #[test]
        fn a_swept_sphere_s_closed_form_is_the_general_answer(
            centre in v3(), sweep in v3(), radius in 0.05..1.0f64, a in v3(), b in v3(),
        ) {
            let c = Collider::new(&Shape::Sphere { radius }, &centre).swept(sweep);
            let general = c.parallelogram_distance(&a, &b);
            proptest::prop_assert!((c.segment_distance(&a, &b) - general).abs() < 1e-6);
            let point = c.shape_segment_distance(&(a - sweep), &a);
            proptest::prop_assert!((c.point_distance(&a) - point).abs() < 1e-6);
        }
    }

    #[test]
    fn a_swept_sphere_is_a_capsule() {
        // A unit sphere at the origin moving 2 m along +x: the capsule from
        // (0,0,0) to (2,0,0) of radius 1.
        let c = Collider::new(&Shape::Sphere { radius: 1.0 }, &Vec3::zeros())
            .swept(Vec3::new(2.0, 0.0, 0.0));
        assert!((c.point_distance(&Vec3::new(1.0, 3.0, 0.0)) - 2.0).abs() < 1e-6);
        assert!((c.point_distance(&Vec3::new(4.0, 0.0, 0.0)) - 1.0).abs() < 1e-6);
        assert!((c.point_distance(&Vec3::new(-2.0, 0.0, 0.0)) - 1.0).abs() < 1e-6);
        assert_eq!(c.point_distance(&Vec3::new(1.5, 0.5, 0.0)), 0.0);
        // A segment across the swept part, clear of the sphere where it is.
        let (a, b) = (Vec3::new(1.5, -3.0, 0.0), Vec3::new(1.5, 3.0, 0.0));
        assert_eq!(c.segment_distance(&a, &b), 0.0);
        let still = Collider::new(&Shape::Sphere { radius: 1.0 }, &Vec3::zeros());
        assert!((still.segment_distance(&a, &b) - 0.5).abs() < 1e-6);
        // Beside the capsule, parallel to it.
        let d = c.segment_distance(&Vec3::new(-1.0, 1.5, 0.0), &Vec3::new(3.0, 1.5, 0.0));
        assert!((d - 0.5).abs() < 1e-6, "{d}");
        // A box sweeps its convex hull: the corner gap stays out.
        let b = Collider::new(&Shape::Box { half_extents: [0.5; 3] }, &Vec3::zeros())
            .swept(Vec3::new(2.0, 2.0, 0.0));
        assert_eq!(b.point_distance(&Vec3::new(1.0, 1.0, 0.0)), 0.0);
        // (2, -0.5) is 1.5 / sqrt 2 from the hull's edge (0.5, -0.5)-(2.5, 1.5).
        let d = b.point_distance(&Vec3::new(2.0, -0.5, 0.0));
        assert!((d - 1.5 / 2f64.sqrt()).abs() < 1e-6, "{d}");
    }

    #[test]
    fn arena_clearance_and_contains() {
        let a = Arena { min: [0.0; 3], max: [4.0, 4.0, 2.0] };
        assert!(a.contains(&Vec3::new(1.0, 1.0, 1.0), 0.5));
        assert!(!a.contains(&Vec3::new(1.0, 1.0, 1.8), 0.5));
        assert!((a.clearance(&Vec3::new(1.0, 3.5, 1.0)) - 0.5).abs() < 1e-12);
    }
}
