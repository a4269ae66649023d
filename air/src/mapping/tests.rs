//! The map alone: edits and their events, ownership, tracked motion,
//! margin growth from measured deviation, goal checks.

use super::*;
use crate::planner::PlannerConfig;
use rrtqx_common::geometry::Shape;

fn arena() -> Arena {
    Arena { min: [0.0; 3], max: [10.0, 10.0, 3.0] }
}

fn sphere(id: &str, c: [f64; 3], r: f64) -> Obstacle {
    Obstacle::new(id, Shape::Sphere { radius: r }, Vec3::from(c))
}

/// A tracked sphere of radius 0.3 m moving at `velocity`.
fn walker(c: [f64; 3], velocity: [f64; 3]) -> Obstacle {
    Obstacle { velocity, ..sphere("walker", c, 0.3) }
}

/// A tracked-obstacle message sensed at `stamp_s`.
fn tracked(stamp_s: f64, o: &Obstacle) -> TrackedObstacles {
    TrackedObstacles { stamp_s, obstacles: vec![o.clone()] }
}

fn map() -> ObstacleMap {
    let planner = PlannerConfig::default();
    ObstacleMap::new(
        MapParams::default(),
        arena(),
        0.2,
        &planner,
        &[sphere("s", [5.0, 5.0, 1.0], 1.0)],
    )
}

#[test]
fn goal_checks_use_the_inflated_map() {
    let m = map();
    let infl = m.inflation_m();
    // radius 0.2 + floor 0.05 + initial margin 0.05
    assert!((infl - 0.30).abs() < 1e-12);
    assert_eq!(
        m.check_point(&Vec3::new(5.0, 5.0 + 1.0 + infl - 0.01, 1.0)),
        Err(PointProblem::InObstacle("s".into()))
    );
    assert!(m.check_point(&Vec3::new(5.0, 5.0 + 1.0 + infl + 0.01, 1.0)).is_ok());
    assert_eq!(m.check_point(&Vec3::new(5.0, 5.0, 2.9)), Err(PointProblem::OutsideArena));
    assert_eq!(m.check_point(&Vec3::new(-1.0, 5.0, 1.0)), Err(PointProblem::OutsideArena));
}

#[test]
fn operator_edits_become_events_and_static_ones_are_protected() {
    let mut m = map();
    let drop = sphere("drop", [2.0, 2.0, 1.0], 0.5);
    assert_eq!(
        m.apply_edit(&MapEdit::Upsert(drop.clone()), 1.0).unwrap(),
        vec![MapEvent::Upsert(drop.clone())]
    );
    assert_eq!(
        m.apply_edit(&MapEdit::Remove { id: "drop".into() }, 2.0).unwrap(),
        vec![MapEvent::Remove("drop".into())]
    );
    assert!(m
        .apply_edit(&MapEdit::Remove { id: "drop".into() }, 2.0)
        .unwrap_err()
        .contains("no obstacle"));
    // A static obstacle can be moved by the operator (upsert) ...
    let moved = sphere("s", [6.0, 5.0, 1.0], 1.0);
    assert_eq!(
        m.apply_edit(&MapEdit::Upsert(moved.clone()), 3.0).unwrap(),
        vec![MapEvent::Upsert(moved)]
    );
    // ... but clear only removes the operator's own.
    m.apply_edit(&MapEdit::Upsert(drop), 4.0).unwrap();
    assert_eq!(m.apply_edit(&MapEdit::Clear, 5.0).unwrap(), vec![MapEvent::Remove("drop".into())]);
    assert_eq!(m.planner_obstacles().len(), 1);
    let outside = sphere("far", [20.0, 2.0, 1.0], 0.5);
    assert!(m.apply_edit(&MapEdit::Upsert(outside), 6.0).is_err());
}

#[test]
fn tracked_obstacles_move_sweep_and_expire() {
    let mut m = map();
    let mut o = walker([1.0, 5.0, 1.0], [0.4, 0.0, 0.0]);
    let ev = m.on_tracked(&tracked(0.1, &o), 0.1);
    assert_eq!(ev, vec![MapEvent::Upsert(o.clone())], "handed over as measured");
    // Goals are checked against the volume it sweeps over the planner's
    // horizon (0.4 m/s × 0.5 s ahead of it), not behind it.
    let infl = m.inflation_m();
    let ahead = Vec3::new(1.0 + 0.2 + 0.3 + infl - 0.01, 5.0, 1.0);
    let behind = Vec3::new(1.0 - 0.3 - infl - 0.01, 5.0, 1.0);
    assert_eq!(m.check_point(&ahead), Err(PointProblem::InObstacle("walker".into())));
    assert!(m.check_point(&behind).is_ok());
    // Small motion: no event; past the threshold: one.
    o.center = [1.03, 5.0, 1.0];
    assert!(m.on_tracked(&tracked(0.2, &o), 0.2).is_empty());
    o.center = [1.1, 5.0, 1.0];
    assert_eq!(m.on_tracked(&tracked(0.3, &o), 0.3).len(), 1);
    // The operator cannot remove it; silence removes it.
    assert!(m.apply_edit(&MapEdit::Remove { id: "walker".into() }, 0.4).is_err());
    assert!(m.expire_tracked(1.0).is_empty());
    assert_eq!(m.expire_tracked(2.5), vec![MapEvent::Remove("walker".into())]);
}

#[test]
fn a_late_tracked_message_is_planned_where_the_obstacle_is_now() {
    let mut m = map();
    let o = walker([1.0, 2.0, 1.0], [1.0, 0.0, 0.0]);
    let planned = |ev: Vec<MapEvent>| match &ev[..] {
        [MapEvent::Upsert(p)] => p.clone(),
        _ => panic!("{ev:?}"),
    };
    // Sensed at 0.5 s, applied at 0.75 s: it has come 0.25 m further.
    let now = planned(m.on_tracked(&tracked(0.5, &o), 0.75));
    assert!((now.center_world() - Vec3::new(1.25, 2.0, 1.0)).norm() < 1e-12);
    assert_eq!(now.velocity, o.velocity);
    // A point the stale snapshot's sweep would leave free is in its way.
    let (infl, horizon) = (m.inflation_m(), PlannerConfig::default().sweep_horizon_s);
    let just_beyond_stale_sweep = Vec3::new(1.0 + horizon + 0.3 + infl + 0.1, 2.0, 1.0);
    assert_eq!(
        m.check_point(&just_beyond_stale_sweep),
        Err(PointProblem::InObstacle("walker".into()))
    );
    // One from the future (a clock step) is taken as it is, not moved back.
    assert_eq!(planned(m.on_tracked(&tracked(2.0, &o), 1.0)).center, o.center);
    // One from another clock, 1000 s behind, is carried the tracked
    // timeout at most, not 1 km.
    let timeout = MapParams::default().tracked_timeout_s;
    let far = planned(m.on_tracked(&tracked(0.0, &o), 1000.0));
    assert!((far.center[0] - (1.0 + timeout)).abs() < 1e-9, "{far:?}");
}

#[test]
fn margin_follows_measured_deviation_then_the_vehicle_slows() {
    let mut m = map();
    let p = MapParams::default();
    let (max, headroom) = (p.max_margin_m, p.margin_headroom_m);
    assert_eq!(m.observe_deviation(0.03), None, "within the initial margin");
    assert_eq!(m.observe_deviation(0.05 - headroom), None, "the headroom under the margin");
    // Into the headroom: the margin grows ahead of the deviation.
    assert_eq!(m.observe_deviation(0.0401), Some(MapEvent::SetMargin(0.06)));
    assert_eq!(m.observe_deviation(0.055), Some(MapEvent::SetMargin(0.07)));
    assert!((m.inflation_m() - 0.32).abs() < 1e-12);
    assert_eq!(m.observe_deviation(0.06), None, "covered: no event");
    assert_eq!(m.speed_scale_at(&Vec3::new(2.0, 2.0, 1.5)), 1.0);
    // Up to the maximum the margin covers it, and the speed is kept ...
    assert_eq!(m.observe_deviation(max - headroom), Some(MapEvent::SetMargin(max)));
    assert_eq!(m.speed_scale_at(&Vec3::new(2.0, 2.0, 1.5)), 1.0);
    // ... past it the margin stays and the vehicle flies slower, in
    // proportion to the deviation plus the headroom.
    assert_eq!(m.observe_deviation(1.25 * max - headroom), None);
    assert!((m.margin_m() - max).abs() < 1e-12);
    assert!(
        (m.speed_scale_at(&Vec3::new(2.0, 2.0, 1.5)) - 0.8).abs() < 1e-12,
        "{}",
        m.speed_scale_at(&Vec3::new(2.0, 2.0, 1.5))
    );
    assert_eq!(m.observe_deviation(100.0), None);
    assert_eq!(m.speed_scale_at(&Vec3::new(2.0, 2.0, 1.5)), MapParams::default().min_speed_scale);
    assert_eq!(m.observe_deviation(f64::NAN), None);
    assert!((m.max_deviation_m() - 100.0).abs() < 1e-12);
}

/// Seen flying the lab: a goal 0.30 m under the ceiling, accepted with the
/// 5 cm margin, was walled off for good when the margin grew to 6 cm on the
/// way there (the tree at its node cap, "blocked" to the end). Then the
/// margin stopped where the goal would leave the free space, for the whole
/// leg, and a vehicle that deviated more passed a box 4.6 cm off. Now the
/// goal caps only what is near it: the ceiling keeps the goal's 0.30 m,
/// every box the grown margin, and the vehicle slows near the ceiling only.
#[test]
fn nothing_is_inflated_past_the_goal_and_the_vehicle_slows_near_what_the_goal_caps() {
    let mut m = map();
    let p = MapParams::default();
    let (floor, max, headroom) = (m.floor_m(), p.max_margin_m, p.margin_headroom_m);
    let under_ceiling = Vec3::new(1.0, 1.0, 3.0 - 0.30);
    assert!(m.check_goal(&under_ceiling).is_ok());
    m.set_goal(Some(under_ceiling));
    assert!((m.margin_limit_m() - max).abs() < 1e-12, "the goal no longer limits it");
    // A 6 cm deviation on the way: the margin covers it, the goal stays
    // free, the ceiling keeps 0.30 m and the walls and the sphere 0.32.
    assert_eq!(m.observe_deviation(0.06), Some(MapEvent::SetMargin(0.07)));
    assert!((m.inflation_m() - 0.32).abs() < 1e-12);
    assert!(m.check_point(&under_ceiling).is_ok());
    assert!(m.check_point(&Vec3::new(8.0, 8.0, 2.695)).is_ok(), "the ceiling: 0.30");
    assert!(m.check_point(&Vec3::new(0.31, 8.0, 1.5)).is_err(), "a wall: 0.32");
    assert!(m.check_point(&Vec3::new(5.0, 5.0 - 1.0 - 0.31, 1.0)).is_err(), "the sphere: 0.32");
    // Near the ceiling the vehicle slows to the 5 cm it keeps there over
    // the deviation and the headroom; low in the room it flies at speed.
    let slowed = 0.05 / (0.06 + headroom);
    let near_ceiling = 3.0 - (floor + 0.05 + 0.06 + headroom + p.slow_zone_m) + 0.01;
    let at = m.speed_scale_at(&Vec3::new(8.0, 8.0, near_ceiling));
    assert!((at - slowed).abs() < 1e-4, "{at} {slowed}");
    assert_eq!(m.speed_scale_at(&Vec3::new(8.0, 8.0, near_ceiling - 0.02)), 1.0);
    assert_eq!(m.speed_scale_at(&Vec3::new(8.0, 8.0, 1.0)), 1.0);
    // A goal with room: the ceiling gets the full margin again ...
    let open = Vec3::new(1.0, 1.0, 1.5);
    m.set_goal(Some(open));
    assert!((m.margin_m() - 0.07).abs() < 1e-12, "{}", m.margin_m());
    assert!(m.check_point(&under_ceiling).is_err(), "7 cm walls the first goal off");
    // ... and the first goal is accepted again, the ceiling capped for it.
    assert!(m.check_goal(&under_ceiling).is_ok());
    m.set_goal(Some(under_ceiling));
    assert!(m.check_point(&under_ceiling).is_ok());
    // Obstacles are capped as the arena faces are: a goal 0.32 from the
    // sphere, the margin grown to 9 cm (0.34): the sphere keeps 0.32.
    let beside = Vec3::new(5.0, 5.0 + 1.0 + 0.32, 1.0);
    m.set_goal(Some(beside));
    assert_eq!(m.observe_deviation(0.08), Some(MapEvent::SetMargin(0.09)));
    assert!(m.check_point(&beside).is_ok());
    assert!(m.check_point(&Vec3::new(5.0, 5.0 - 1.0 - 0.325, 1.0)).is_ok(), "the sphere: 0.32");
    assert!(m.check_point(&Vec3::new(0.33, 8.0, 1.5)).is_err(), "a wall: 0.34");
    let by_sphere = Vec3::new(5.0, 5.0 - 1.0 - 0.35, 1.0);
    assert!((m.speed_scale_at(&by_sphere) - 0.07 / (0.08 + headroom)).abs() < 1e-4);
    assert_eq!(m.speed_scale_at(&Vec3::new(9.0, 9.0, 1.5)), 1.0);
    // A moving obstacle is never capped: it moves on.
    let near_goal = [5.0, 5.0 + 1.0 + 0.32 + 0.62, 1.0];
    m.on_tracked(&tracked(0.0, &walker(near_goal, [0.1, 0.0, 0.0])), 0.0);
    assert_eq!(m.check_point(&beside), Err(PointProblem::InObstacle("walker".into())));
    // An operator's obstacle placed beside the goal is capped as well.
    let crate_edit = MapEdit::Upsert(sphere("crate", [5.0 + 0.5 + 0.33, 6.32, 1.0], 0.5));
    m.apply_edit(&crate_edit, 0.0).unwrap();
    // 0.335 m from it: clear of its 0.33 m cap, inside the 0.34 uncapped.
    assert_eq!(m.check_point(&Vec3::new(5.0 + 0.5 + 0.33 + 0.5 + 0.335, 6.32, 1.0)), Ok(()));
    // A goal nearer than the initial margin allows is refused.
    assert!(m.check_goal(&Vec3::new(1.0, 1.0, 3.0 - 0.29)).is_err());
    // The planner lost its path when the margin grew: back to the margin
    // that had one, for that goal only, and slower everywhere.
    assert!(!m.limit_margin(&under_ceiling, 0.05), "not the goal");
    assert!((m.margin_m() - 0.09).abs() < 1e-12);
    assert!(m.limit_margin(&beside, 0.05));
    let anywhere = Vec3::new(9.0, 9.0, 1.5);
    assert!((m.margin_m() - 0.05).abs() < 1e-12 && m.speed_scale_at(&anywhere) < 1.0);
    // A goto refused puts back the goal and that limit together.
    let before = m.set_goal(Some(Vec3::new(2.0, 2.0, 1.5)));
    assert!((m.margin_m() - 0.09).abs() < 1e-12, "a new goal starts over");
    m.restore_goal(before);
    assert!((m.margin_m() - 0.05).abs() < 1e-12 && m.speed_scale_at(&anywhere) < 1.0);
}

/// A tracked obstacle that stands still is capped like a static one, and
/// its cap follows it when it is re-sent; one that moves is never capped.
#[test]
fn a_tracked_obstacle_is_capped_while_it_stands_still_and_the_cap_follows_it() {
    let mut m = map();
    let goal = Vec3::new(8.0, 8.0, 1.5);
    m.set_goal(Some(goal));
    assert_eq!(m.observe_deviation(0.08), Some(MapEvent::SetMargin(0.09)));
    let parked = |x: f64| Obstacle { velocity: [0.0; 3], ..walker([x, 8.0, 1.5], [0.0; 3]) };
    // 0.33 m from the goal: held to 0.33, not the 0.34 inflation.
    m.on_tracked(&tracked(0.0, &parked(8.0 - 0.3 - 0.33)), 0.0);
    let beyond = |x: f64, d: f64| Vec3::new(x - 0.3 - d, 8.0, 1.5);
    assert!(m.check_point(&goal).is_ok());
    assert!(m.check_point(&beyond(8.0 - 0.3 - 0.33, 0.335)).is_ok());
    // Re-sent 0.5 m further off: the cap is gone with the goal's nearness.
    m.on_tracked(&tracked(0.1, &parked(7.37 - 0.5)), 0.1);
    assert!(m.check_point(&beyond(7.37 - 0.5, 0.335)).is_err());
    // Moving, it is held to the full inflation wherever it is.
    let moving = walker([8.0 - 0.3 - 0.33, 8.0, 1.5], [0.0, 0.01, 0.0]);
    m.on_tracked(&tracked(0.2, &moving), 0.2);
    assert!(m.check_point(&goal).is_err(), "the goal inside the moving one's 0.34");
}

#[test]
fn point_segment_distance_is_exact() {
    let (a, b) = (Vec3::zeros(), Vec3::new(2.0, 0.0, 0.0));
    assert!((point_segment_distance(&Vec3::new(1.0, 1.0, 0.0), &a, &b) - 1.0).abs() < 1e-12);
    assert!((point_segment_distance(&Vec3::new(3.0, 0.0, 0.0), &a, &b) - 1.0).abs() < 1e-12);
    assert!((point_segment_distance(&Vec3::new(-1.0, 0.0, 0.0), &a, &a) - 1.0).abs() < 1e-12);
}
