//! The Rerun entity paths of a recording (the table in ARCHITECTURE.md) and
//! the plain conversions from rrtqx geometry to Rerun archetypes.
//!
//! Everything here is a pure function of its inputs: no stream, no clock.
//! Rerun's own math types (glam 0.30) are never used; positions go over as
//! `[f32; 3]` arrays.

use rerun::components::FillMode;
use rerun::datatypes::Rgba32;
use rerun::{Boxes3D, Color, Cylinders3D, Ellipsoids3D, EntityPath, EntityPathPart};
use rrtqx_common::geometry::{Obstacle, Shape};

/// The world frame: ENU, Z up (view coordinates, static).
pub const WORLD: &str = "world";
/// The arena (flight volume) as a box outline, static.
pub const ARENA: &str = "world/arena";
/// Parent of the true obstacles, `world/obstacles/<id>`.
pub const OBSTACLES: &str = "world/obstacles";
/// Parent of the obstacles the planner plans against, inflated by the
/// vehicle radius and the kinodynamic margin: `world/obstacles_inflated/<id>`.
pub const OBSTACLES_INFLATED: &str = "world/obstacles_inflated";
/// The decimated RRTˣ tree, one two-point strip per edge.
pub const TREE: &str = "world/tree";
/// The current path.
pub const PATH: &str = "world/path";
/// The current path's waypoints, the active one marked.
pub const WAYPOINTS: &str = "world/waypoints";
/// The vehicle's pose (`world_from_body`).
pub const VEHICLE: &str = "world/vehicle";
/// The body-frame model under the vehicle's transform (static).
pub const VEHICLE_BODY: &str = "world/vehicle/body";
pub const VEHICLE_ARMS: &str = "world/vehicle/arms";
/// The flown track, in the world frame.
pub const TRAIL: &str = "world/trail";
/// The tracker's reference p_r.
pub const SETPOINT: &str = "world/setpoint";
/// Position per axis (the seed's Fig. 5), `plots/position/{x,y,z}`.
pub const PLOT_POSITION: [&str; 3] = ["plots/position/x", "plots/position/y", "plots/position/z"];
/// The reference p_r per axis, `plots/setpoint/{x,y,z}`.
pub const PLOT_SETPOINT: [&str; 3] = ["plots/setpoint/x", "plots/setpoint/y", "plots/setpoint/z"];
/// Q̂ (the seed's Fig. 6).
pub const PLOT_Q_HAT: &str = "plots/q_hat";
pub const PLOT_CRITIC_NORM: &str = "plots/critic_norm";
pub const PLOT_ACTOR_NORM: &str = "plots/actor_norm";
/// |p − p_r|.
pub const PLOT_TRACKING_ERROR: &str = "plots/tracking_error";
/// Planner time of each new path (a goal's first path and every repair).
pub const PLOT_REPAIR_MS: &str = "plots/repair_ms";
/// Mode changes, requests, repairs, failsafes, health flags.
pub const EVENTS: &str = "events";
/// The sim-time timeline every temporal entity is logged on (seconds of
/// the vehicle clock, each message's `stamp_s`).
pub const TIMELINE: &str = "sim_time";

/// Every fixed entity path a flight's recording holds; besides these,
/// `world/obstacles/<id>` and `world/obstacles_inflated/<id>` per obstacle.
/// (The contract the tests check; tests/record.rs has its own copy.)
#[cfg(test)]
pub const FIXED: [&str; 22] = [
    WORLD,
    ARENA,
    TREE,
    PATH,
    WAYPOINTS,
    VEHICLE,
    VEHICLE_BODY,
    VEHICLE_ARMS,
    TRAIL,
    SETPOINT,
    PLOT_POSITION[0],
    PLOT_POSITION[1],
    PLOT_POSITION[2],
    PLOT_SETPOINT[0],
    PLOT_SETPOINT[1],
    PLOT_SETPOINT[2],
    PLOT_Q_HAT,
    PLOT_CRITIC_NORM,
    PLOT_ACTOR_NORM,
    PLOT_TRACKING_ERROR,
    PLOT_REPAIR_MS,
    EVENTS,
];

/// `parent/<id>`, with the id as one path part whatever characters it has.
pub fn obstacle_path(parent: &str, id: &str) -> EntityPath {
    let mut parts: Vec<EntityPathPart> = EntityPath::from(parent).iter().cloned().collect();
    parts.push(EntityPathPart::new(id));
    EntityPath::new(parts)
}

pub fn f32x3(v: [f64; 3]) -> [f32; 3] {
    [v[0] as f32, v[1] as f32, v[2] as f32]
}

/// The colours of the two obstacle layers.
pub const TRUE_COLOR: Color = Color(Rgba32::from_rgb(140, 140, 150));
pub const TRACKED_COLOR: Color = Color(Rgba32::from_rgb(200, 90, 200));
pub const INFLATED_COLOR: Color = Color(Rgba32::from_unmultiplied_rgba(255, 150, 40, 160));

/// One obstacle as a Rerun shape: a box, a sphere (an ellipsoid with equal
/// half sizes) or a vertical cylinder, grown by `grow` metres on every side.
pub enum ObstacleShape {
    Box(Boxes3D),
    Sphere(Ellipsoids3D),
    Cylinder(Cylinders3D),
}

/// `o` as a Rerun shape grown by `grow` (0 for the true shape; the
/// planner's inflation for the inflated one — for a box that is its
/// bounding box, slightly more than the rounded Minkowski sum).
pub fn obstacle_shape(o: &Obstacle, grow: f64, color: Color, solid: bool) -> ObstacleShape {
    let center = f32x3(o.center);
    let g = grow.max(0.0);
    let fill = if solid { FillMode::Solid } else { FillMode::MajorWireframe };
    match o.shape {
        Shape::Box { half_extents: h } => ObstacleShape::Box(
            Boxes3D::from_centers_and_half_sizes([center], [f32x3([h[0] + g, h[1] + g, h[2] + g])])
                .with_colors([color])
                .with_fill_mode(fill),
        ),
        Shape::Sphere { radius } => ObstacleShape::Sphere(
            Ellipsoids3D::from_centers_and_radii([center], [(radius + g) as f32])
                .with_colors([color])
                .with_fill_mode(fill),
        ),
        Shape::Cylinder { radius, half_height } => ObstacleShape::Cylinder(
            // Cylinders3D's axis is local +Z: the world's vertical.
            Cylinders3D::from_lengths_and_radii(
                [(2.0 * (half_height + g)) as f32],
                [(radius + g) as f32],
            )
            .with_centers([center])
            .with_colors([color])
            .with_fill_mode(fill),
        ),
    }
}

/// The arena's outline.
pub fn arena_box(min: [f64; 3], max: [f64; 3]) -> Boxes3D {
    let center = [(min[0] + max[0]) / 2.0, (min[1] + max[1]) / 2.0, (min[2] + max[2]) / 2.0];
    let half = [(max[0] - min[0]) / 2.0, (max[1] - min[1]) / 2.0, (max[2] - min[2]) / 2.0];
    Boxes3D::from_centers_and_half_sizes([f32x3(center)], [f32x3(half)])
        .with_colors([Color::from_rgb(90, 160, 255)])
        .with_fill_mode(FillMode::MajorWireframe)
}

/// The body-frame model (FLU): a flat box for the frame and four arms in X
/// configuration reaching `radius`, the front pair red.
pub fn vehicle_model(radius: f64) -> (Boxes3D, rerun::LineStrips3D) {
    let r = radius.max(0.05) as f32;
    let body = Boxes3D::from_half_sizes([[0.25 * r, 0.25 * r, 0.06 * r]])
        .with_colors([Color::from_rgb(40, 40, 40)])
        .with_fill_mode(FillMode::Solid);
    let a = r * std::f32::consts::FRAC_1_SQRT_2;
    let arms = rerun::LineStrips3D::new([
        [[0.0, 0.0, 0.0], [a, a, 0.0]],
        [[0.0, 0.0, 0.0], [a, -a, 0.0]],
        [[0.0, 0.0, 0.0], [-a, a, 0.0]],
        [[0.0, 0.0, 0.0], [-a, -a, 0.0]],
    ])
    .with_colors([
        Color::from_rgb(230, 40, 40),
        Color::from_rgb(230, 40, 40),
        Color::from_rgb(60, 60, 60),
        Color::from_rgb(60, 60, 60),
    ])
    .with_radii([0.01]);
    (body, arms)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rrtqx_common::geometry::Vec3;

    #[test]
    fn an_obstacle_id_is_one_path_part() {
        let p = obstacle_path(OBSTACLES, "box 01/a");
        assert_eq!(p.len(), 3);
        assert!(p.to_string().starts_with("/world/obstacles/"), "{p}");
        assert_eq!(obstacle_path(OBSTACLES, "box-01").to_string(), "/world/obstacles/box-01");
    }

    #[test]
    fn every_kind_has_its_shape() {
        let kinds = [
            (Shape::Box { half_extents: [0.1, 0.2, 0.3] }, "box"),
            (Shape::Sphere { radius: 0.5 }, "sphere"),
            (Shape::Cylinder { radius: 0.3, half_height: 1.0 }, "cylinder"),
        ];
        for (shape, kind) in kinds {
            let o = Obstacle::new("o", shape, Vec3::new(1.0, 2.0, 3.0));
            let got = match obstacle_shape(&o, 0.25, INFLATED_COLOR, false) {
                ObstacleShape::Box(_) => "box",
                ObstacleShape::Sphere(_) => "sphere",
                ObstacleShape::Cylinder(_) => "cylinder",
            };
            assert_eq!(got, kind);
        }
    }
}
