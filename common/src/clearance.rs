//! "Does the segment a–b pass within `r` of the shape?" — the question every
//! collision check of the planner asks, answered exactly and fast.
//!
//! [`Collider::segment_distance`] answers through parry's GJK, which costs a
//! few hundred nanoseconds per call and dominated the planner's profile. Most
//! segments are far from the shape or plainly through it, so closed-form
//! bounds settle them first:
//!
//! - sphere: the closest point of the segment to the centre (exact, no GJK);
//! - box: the segment misses the box grown by `r` on every axis → clear; it
//!   crosses the box grown by `r` along one axis only → within `r`;
//! - vertical cylinder: with the segment clipped to a height band, the
//!   horizontal distance of its clipped part from the axis decides the same
//!   two ways (grown radially within the height, or in height within the
//!   radius).
//!
//! Only segments that reach the rounded edges and corners fall through to
//! GJK. Both bounds are sound: "clear" is never said of a segment within
//! `r`, and "within" never of one at `r` or beyond.

use crate::geometry::{point_segment_distance, Collider, Shape, Vec3};

impl Collider {
    /// Is the segment `a_world`–`b_world` closer than `r` to the shape? The
    /// same answer as `segment_distance(a, b) < r`.
    pub fn segment_within(&self, a_world: &Vec3, b_world: &Vec3, r: f64) -> bool {
        if self.is_swept() {
            return self.segment_distance(a_world, b_world) < r;
        }
        let a = a_world - self.center_world;
        let b = b_world - self.center_world;
        let decided = match self.kind {
            Shape::Sphere { radius } => Some(origin_segment_distance(&a, &b) < radius + r),
            Shape::Box { half_extents } => box_bounds(&a, &b, &Vec3::from(half_extents), r),
            Shape::Cylinder { radius, half_height } => {
                cylinder_bounds(&a, &b, radius, half_height, r)
            }
        };
        decided.unwrap_or_else(|| self.segment_distance(a_world, b_world) < r)
    }
}

/// Distance from the origin to the segment a–b.
fn origin_segment_distance(a: &Vec3, b: &Vec3) -> f64 {
    point_segment_distance(&Vec3::zeros(), a, b)
}

/// The parameter interval of the segment a + t (b − a), t ∈ [0, 1], inside
/// the axis-aligned box |x_i| ≤ h_i (slab method); `None` when it misses.
fn clip_to_box(a: &Vec3, b: &Vec3, h: &Vec3) -> Option<(f64, f64)> {
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for i in 0..3 {
        let d = b[i] - a[i];
        if d == 0.0 {
            if a[i].abs() > h[i] {
                return None;
            }
            continue;
        }
        let (u, v) = ((-h[i] - a[i]) / d, (h[i] - a[i]) / d);
        t0 = t0.max(u.min(v));
        t1 = t1.min(u.max(v));
        if t0 > t1 {
            return None;
        }
    }
    Some((t0, t1))
}

/// Does the segment cross the open box |x_i| < h_i? (A positive-length
/// overlap of the closed box, or a point strictly inside.)
fn crosses_open_box(a: &Vec3, b: &Vec3, h: &Vec3) -> bool {
    match clip_to_box(a, b, h) {
        None => false,
        Some((t0, t1)) => {
            let m = a + (b - a) * (0.5 * (t0 + t1));
            (0..3).all(|i| m[i].abs() < h[i])
        }
    }
}

/// Box of half extents `h` at the origin: `Some(false)` when the segment
/// misses the box grown by `r`, `Some(true)` when it crosses the box grown
/// by `r` along a single axis, `None` otherwise (edges and corners).
fn box_bounds(a: &Vec3, b: &Vec3, h: &Vec3, r: f64) -> Option<bool> {
    if clip_to_box(a, b, &h.add_scalar(r)).is_none() {
        return Some(false);
    }
    for i in 0..3 {
        let mut grown = *h;
        grown[i] += r;
        if crosses_open_box(a, b, &grown) {
            return Some(true);
        }
    }
    None
}

/// The segment clipped to the height band |z| ≤ `band` (its end points),
/// or `None` when it stays outside the band.
fn clip_to_band(a: &Vec3, b: &Vec3, band: f64) -> Option<(Vec3, Vec3)> {
    let h = Vec3::new(f64::INFINITY, f64::INFINITY, band);
    let (t0, t1) = clip_to_box(a, b, &h)?;
    let ab = b - a;
    Some((a + ab * t0, a + ab * t1))
}

/// Horizontal distance from the z axis to the segment p–q.
fn axis_distance(p: &Vec3, q: &Vec3) -> f64 {
    origin_segment_distance(&Vec3::new(p.x, p.y, 0.0), &Vec3::new(q.x, q.y, 0.0))
}

/// Vertical cylinder (radius `rc`, half height `hh`) at the origin: the same
/// three answers as [`box_bounds`].
fn cylinder_bounds(a: &Vec3, b: &Vec3, rc: f64, hh: f64, r: f64) -> Option<bool> {
    // Outside the band |z| ≤ hh + r every point is at least r away.
    let Some((p, q)) = clip_to_band(a, b, hh + r) else {
        return Some(false);
    };
    let d_tall = axis_distance(&p, &q);
    if d_tall >= rc + r {
        return Some(false);
    }
    // Within the cylinder's own height, radial distance < rc + r is a hit.
    if let Some((p, q)) = clip_to_band(a, b, hh) {
        if axis_distance(&p, &q) < rc + r {
            return Some(true);
        }
    }
    // Over the cap: inside the radius and strictly below hh + r in height.
    if d_tall < rc {
        let (p, q) = clip_to_band(a, b, hh + 0.999_999 * r)?;
        if axis_distance(&p, &q) < rc {
            return Some(true);
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn shape() -> impl Strategy<Value = Shape> {
        prop_oneof![
            (0.1..2.0f64).prop_map(|radius| Shape::Sphere { radius }),
            (0.05..2.0f64, 0.05..2.0f64, 0.05..2.0f64)
                .prop_map(|(a, b, c)| Shape::Box { half_extents: [a, b, c] }),
            (0.1..2.0f64, 0.1..3.0f64)
                .prop_map(|(radius, half_height)| Shape::Cylinder { radius, half_height }),
        ]
    }

    fn point() -> impl Strategy<Value = Vec3> {
        (-4.0..4.0f64, -4.0..4.0f64, -4.0..4.0f64).prop_map(|(x, y, z)| Vec3::new(x, y, z))
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 20_000, ..ProptestConfig::default() })]

        /// The filtered answer equals parry's GJK distance test, except where
        /// the distance is within GJK's own tolerance of r.
        #[test]
        fn agrees_with_gjk(shape in shape(), a in point(), b in point(), r in 0.0..1.0f64) {
            let c = Collider::new(&shape, &Vec3::new(0.3, -0.2, 0.1));
            let d = c.segment_distance(&a, &b);
            if (d - r).abs() > 1e-7 {
                prop_assert_eq!(c.segment_within(&a, &b, r), d < r, "d = {}, r = {}", d, r);
            }
        }

        /// Degenerate segments (a point) and axis-parallel segments, close to
        /// the shape (over caps, along faces, past edges).
        #[test]
        fn agrees_on_points_and_axis_segments(
            shape in shape(),
            a in (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64),
            axis in 0..3usize,
            len in -3.0..3.0f64,
            r in 0.0..1.0f64,
        ) {
            // Scale the start to the shape's grown bounding box.
            let h = shape.half_extents().add_scalar(r);
            let a = Vec3::new(a.0 * 1.2 * h.x, a.1 * 1.2 * h.y, a.2 * 1.2 * h.z);
            let c = Collider::new(&shape, &Vec3::zeros());
            let mut b = a;
            b[axis] += len;
            for (p, q) in [(a, a), (a, b)] {
                let d = c.segment_distance(&p, &q);
                if (d - r).abs() > 1e-7 {
                    prop_assert_eq!(c.segment_within(&p, &q, r), d < r, "d = {}, r = {}", d, r);
                }
            }
        }
    }

    #[test]
    fn decides_the_plain_cases_without_gjk() {
        let h = Vec3::new(1.0, 1.0, 1.0);
        // Far away, straight through, and past a corner.
        let far = box_bounds(&Vec3::new(5.0, 0.0, 0.0), &Vec3::new(5.0, 3.0, 0.0), &h, 0.2);
        assert_eq!(far, Some(false));
        let through = box_bounds(&Vec3::new(-5.0, 0.0, 0.0), &Vec3::new(5.0, 0.0, 0.0), &h, 0.2);
        assert_eq!(through, Some(true));
        let corner = box_bounds(&Vec3::new(1.1, 1.1, -5.0), &Vec3::new(1.1, 1.1, 5.0), &h, 0.2);
        assert_eq!(corner, None);
        assert_eq!(
            cylinder_bounds(&Vec3::new(-5.0, 0.5, 0.0), &Vec3::new(5.0, 0.5, 0.0), 0.4, 1.0, 0.2),
            Some(true)
        );
        assert_eq!(
            cylinder_bounds(&Vec3::new(-5.0, 0.7, 0.0), &Vec3::new(5.0, 0.7, 0.0), 0.4, 1.0, 0.2),
            Some(false)
        );
        assert_eq!(
            cylinder_bounds(&Vec3::new(0.0, 0.0, 1.1), &Vec3::new(0.0, 0.1, 1.1), 0.4, 1.0, 0.2),
            Some(true)
        );
    }
}
