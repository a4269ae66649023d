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
    assert_eq!(m.speed_scale(), 1.0);
    // Up to the maximum the margin covers it, and the speed is kept ...
    assert_eq!(m.observe_deviation(max - headroom), Some(MapEvent::SetMargin(max)));
    assert_eq!(m.speed_scale(), 1.0);
    // ... past it the margin stays and the vehicle flies slower, in
    // proportion to the deviation plus the headroom.
    assert_eq!(m.observe_deviation(1.25 * max - headroom), None);
    assert!((m.margin_m() - max).abs() < 1e-12);
    assert!((m.speed_scale() - 0.8).abs() < 1e-12, "{}", m.speed_scale());
    assert_eq!(m.observe_deviation(100.0), None);
    assert_eq!(m.speed_scale(), MapParams::default().min_speed_scale);
    assert_eq!(m.observe_deviation(f64::NAN), None);
    assert!((m.max_deviation_m() - 100.0).abs() < 1e-12);
}

/// Seen flying the lab: a goal 0.30 m under the ceiling, accepted with the
/// 5 cm margin, was walled off for good when the margin grew to 6 cm on the
/// way there (the tree at its node cap, "blocked" to the end). The margin
/// now stops where the goal would leave the free space, and the vehicle
/// flies slower instead; the next goal, with room, lets it follow the
/// deviation again, and a later goal under the ceiling is still accepted.
#[test]
fn the_margin_never_walls_the_goal_off() {
    let mut m = map();
    let (initial, max) = (MapParams::default().initial_margin_m, MapParams::default().max_margin_m);
    let under_ceiling = Vec3::new(1.0, 1.0, 3.0 - 0.30);
    assert!(m.check_goal(&under_ceiling).is_ok());
    m.set_goal(Some(under_ceiling));
    assert!((m.margin_limit_m() - initial).abs() < 1e-5, "{}", m.margin_limit_m());
    // A 6 cm deviation on the way: no growth, the goal stays free, and
    // the vehicle slows in proportion to the deviation plus the headroom.
    let headroom = MapParams::default().margin_headroom_m;
    assert_eq!(m.observe_deviation(0.06), None);
    assert!(m.check_point(&under_ceiling).is_ok());
    let slowed = m.margin_limit_m() / (0.06 + headroom);
    assert!((m.speed_scale() - slowed).abs() < 1e-9, "{}", m.speed_scale());
    // A goal with room: the margin covers the deviation at once.
    let open = Vec3::new(1.0, 1.0, 1.5);
    m.set_goal(Some(open));
    assert!((m.margin_m() - 0.07).abs() < 1e-12, "{}", m.margin_m());
    assert!(m.check_point(&under_ceiling).is_err(), "7 cm walls the first goal off");
    // ... which is accepted again, the margin lowered for the flight there.
    assert!(m.check_goal(&under_ceiling).is_ok());
    m.set_goal(Some(under_ceiling));
    assert!(m.check_point(&under_ceiling).is_ok());
    // Obstacles limit it as the arena faces do; tracked ones do not.
    let beside = Vec3::new(5.0, 5.0 + 1.0 + 0.32, 1.0);
    m.set_goal(Some(beside));
    assert!((m.margin_limit_m() - 0.07).abs() < 1e-5, "{}", m.margin_limit_m());
    m.on_tracked(&tracked(0.0, &walker([1.0, 1.0, 1.5], [0.1, 0.0, 0.0])), 0.0);
    m.set_goal(Some(open));
    assert!((m.margin_limit_m() - max).abs() < 1e-12);
    // An operator's obstacle placed beside the goal limits it as well.
    let crate_edit = MapEdit::Upsert(sphere("crate", [1.0, 1.0 + 0.5 + 0.32, 1.5], 0.5));
    m.apply_edit(&crate_edit, 0.0).unwrap();
    assert!((m.margin_limit_m() - 0.07).abs() < 1e-5, "{}", m.margin_limit_m());
    m.apply_edit(&MapEdit::Remove { id: "crate".into() }, 0.0).unwrap();
    assert!((m.margin_limit_m() - max).abs() < 1e-12);
    // A goal nearer than the initial margin allows is refused.
    assert!(m.check_goal(&Vec3::new(1.0, 1.0, 3.0 - 0.29)).is_err());
    // The planner lost its path when the margin grew: back to the margin
    // that had one, for that goal only, and slower.
    assert!(!m.limit_margin(&under_ceiling, 0.05), "not the goal");
    assert!((m.margin_m() - 0.07).abs() < 1e-12);
    assert!(m.limit_margin(&open, 0.05));
    assert!((m.margin_m() - 0.05).abs() < 1e-12 && m.speed_scale() < 1.0);
    // A goto refused puts back the goal and that limit together.
    let before = m.set_goal(Some(Vec3::new(2.0, 2.0, 1.5)));
    assert!((m.margin_m() - 0.07).abs() < 1e-12, "a new goal starts over");
    m.restore_goal(before);
    assert!((m.margin_m() - 0.05).abs() < 1e-12 && m.speed_scale() < 1.0);
}

#[test]
fn point_segment_distance_is_exact() {
    let (a, b) = (Vec3::zeros(), Vec3::new(2.0, 0.0, 0.0));
    assert!((point_segment_distance(&Vec3::new(1.0, 1.0, 0.0), &a, &b) - 1.0).abs() < 1e-12);
    assert!((point_segment_distance(&Vec3::new(3.0, 0.0, 0.0), &a, &b) - 1.0).abs() < 1e-12);
    assert!((point_segment_distance(&Vec3::new(-1.0, 0.0, 0.0), &a, &a) - 1.0).abs() < 1e-12);
}
