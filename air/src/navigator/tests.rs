//! The mode machine alone: transitions, rejections that change nothing,
//! Algorithm 1's waypoint sequencing, blocked hold and resume, landing.

use super::*;

fn at(t: f64, p: Vec3, armed: bool, landed: bool) -> VehicleView {
    VehicleView { t, p_world: p, v_world: Vec3::zeros(), armed, landed }
}

fn airborne_at(p: Vec3) -> Navigator {
    let mut n = Navigator::new(NavParams::default());
    let ground = at(0.0, Vec3::new(p.x, p.y, 0.0), false, true);
    n.request_takeoff(Some(p.z), Some(&ground), 10.0).unwrap();
    n.on_state(&at(0.1, Vec3::new(p.x, p.y, 0.0), true, true));
    n.on_state(&at(2.0, p, true, false));
    assert_eq!(n.mode(), Mode::Loiter);
    n
}

#[test]
fn takeoff_arms_then_loiters_at_altitude() {
    let mut n = Navigator::new(NavParams::default());
    let ground = at(0.0, Vec3::new(1.0, 2.0, 0.0), false, true);
    n.request_takeoff(None, Some(&ground), 3.0).unwrap();
    assert_eq!(n.mode(), Mode::Takeoff);
    let out = n.on_state(&ground);
    assert_eq!(out.command, Some(NavCommand::Arm));
    assert_eq!(out.reference, Some(Vec3::new(1.0, 2.0, 1.0)));
    assert!(out.reference_changed);
    // Not re-sent before the retry period, re-sent after it.
    assert_eq!(n.on_state(&at(0.2, ground.p_world, false, true)).command, None);
    assert_eq!(n.on_state(&at(0.6, ground.p_world, false, true)).command, Some(NavCommand::Arm));
    // Climbing: still takeoff; within 0.1 m and slow: loiter there.
    n.on_state(&at(1.0, Vec3::new(1.0, 2.0, 0.5), true, false));
    assert_eq!(n.mode(), Mode::Takeoff);
    n.on_state(&at(2.0, Vec3::new(1.0, 2.05, 0.95), true, false));
    assert_eq!(n.mode(), Mode::Loiter);
}

#[test]
fn rejections_change_nothing() {
    let mut n = Navigator::new(NavParams::default());
    assert_eq!(n.check_goto_mode().unwrap_err().reason, RejectReason::WrongMode);
    assert_eq!(n.request_land(None).unwrap_err().reason, RejectReason::WrongMode);
    assert_eq!(n.request_loiter(None, "loiter").unwrap_err().reason, RejectReason::WrongMode);
    assert_eq!(
        n.request_takeoff(None, None, 3.0).unwrap_err().reason,
        RejectReason::VehicleNotReady
    );
    let ground = at(0.0, Vec3::zeros(), false, true);
    let e = n.request_takeoff(Some(5.0), Some(&ground), 3.0).unwrap_err();
    assert_eq!(e.reason, RejectReason::GoalOutsideArena);
    assert_eq!(n.mode(), Mode::Idle);
    assert_eq!(n.on_state(&ground).reference, None);

    let mut n = airborne_at(Vec3::new(0.0, 0.0, 1.0));
    let e = n.request_takeoff(None, Some(&ground), 3.0).unwrap_err();
    assert_eq!(e.reason, RejectReason::WrongMode);
    assert_eq!(n.mode(), Mode::Loiter);
}

#[test]
fn algorithm_1_sequences_waypoints_and_loiters_at_the_goal() {
    let mut n = airborne_at(Vec3::new(0.0, 0.0, 1.0));
    n.check_goto_mode().unwrap();
    let path = vec![Vec3::new(0.0, 0.0, 1.0), Vec3::new(1.0, 0.0, 1.0), Vec3::new(1.0, 1.0, 1.0)];
    n.begin_navigation(path[2], path.clone());
    assert_eq!(n.mode(), Mode::NavigateToPose);
    // At the first waypoint already: the reference moves on at once.
    let out = n.on_state(&at(3.0, Vec3::new(0.0, 0.0, 1.0), true, false));
    assert_eq!(out.reference, Some(path[1]));
    assert_eq!(n.current_edge(), Some((path[0], path[1])));
    // Halfway: unchanged.
    let out = n.on_state(&at(4.0, Vec3::new(0.5, 0.0, 1.0), true, false));
    assert_eq!(out.reference, Some(path[1]));
    assert!(!out.reference_changed);
    // 5 cm short of a 90° turn: within its 7 cm, but 5 cm off the next
    // edge.
    let out = n.on_state(&at(4.5, Vec3::new(0.95, 0.02, 1.0), true, false));
    assert_eq!(out.reference, Some(path[1]));
    // Reached waypoint 1 (within 0.1 m, 2 cm off the next edge): on to the
    // goal.
    let out = n.on_state(&at(5.0, Vec3::new(0.98, 0.02, 1.0), true, false));
    assert_eq!(out.reference, Some(path[2]));
    assert!(out.reference_changed);
    // At the goal but too fast: keep navigating.
    let mut fast = at(6.0, Vec3::new(1.0, 0.97, 1.0), true, false);
    fast.v_world = Vec3::new(0.0, 0.3, 0.0);
    n.on_state(&fast);
    assert_eq!(n.mode(), Mode::NavigateToPose);
    n.on_state(&at(7.0, Vec3::new(1.0, 0.97, 1.0), true, false));
    assert_eq!(n.mode(), Mode::Loiter);
    assert_eq!(
        n.on_state(&at(7.1, Vec3::new(1.0, 0.97, 1.0), true, false)).reference,
        Some(path[2])
    );
}

#[test]
fn the_reach_tolerance_shrinks_with_the_turn_a_waypoint_makes() {
    let p = NavParams::default();
    let w = |x: f64, y: f64| Vec3::new(x, y, 1.0);
    let tol = |path: &[Vec3], i| p.reach_tolerance_m(path, i);
    let straight = [w(0.0, 0.0), w(1.0, 0.0), w(2.0, 0.0)];
    assert_eq!(tol(&straight, 1), 0.1);
    let square = [w(0.0, 0.0), w(1.0, 0.0), w(1.0, 1.0)];
    assert!((tol(&square, 1) - 0.1 * std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-12);
    let hairpin = [w(0.0, 0.0), w(1.0, 0.0), w(0.1, 0.1)];
    assert_eq!(tol(&hairpin, 1), 0.05, "at its tightest");
    assert_eq!((tol(&hairpin, 0), tol(&hairpin, 2)), (0.1, 0.1), "the ends: no turn");
}

#[test]
fn a_waypoint_the_path_turns_back_at_is_reached_closer() {
    let mut n = airborne_at(Vec3::new(0.0, 0.0, 1.0));
    let path = vec![Vec3::new(0.0, 0.0, 1.0), Vec3::new(1.0, 0.0, 1.0), Vec3::new(0.1, 0.3, 1.0)];
    n.begin_navigation(path[2], path.clone());
    n.on_state(&at(3.0, path[0], true, false));
    // 8 cm short of the turn, slow: within the plain 0.1 m, but the next
    // edge would start 8 cm off it, on the side it turns back towards.
    let out = n.on_state(&at(4.0, Vec3::new(0.92, 0.0, 1.0), true, false));
    assert_eq!(out.reference, Some(path[1]));
    let out = n.on_state(&at(5.0, Vec3::new(0.96, 0.0, 1.0), true, false));
    assert_eq!(out.reference, Some(path[2]));
}

#[test]
fn a_repaired_path_leading_on_the_way_the_vehicle_flies_is_flown_on() {
    let w = |x: f64, y: f64| Vec3::new(x, y, 1.0);
    let goal = w(3.0, 0.0);
    let repaired = |next: Vec3, v_world: Vec3| {
        let mut n = airborne_at(w(0.0, 0.0));
        n.begin_navigation(goal, vec![w(0.0, 0.0), goal]);
        n.on_path(Some(vec![w(1.0, 0.0), next, goal]), w(1.0, 0.0));
        let mut moving = at(3.0, w(1.02, 0.0), true, false);
        moving.v_world = v_world;
        n.on_state(&moving).reference
    };
    let fast = Vec3::new(0.5, 0.0, 0.0);
    // On at 0.5 m/s, 17° off the new edge: 0.14 m/s across it.
    assert_eq!(repaired(w(2.0, 0.3), fast), Some(w(2.0, 0.3)), "flown on");
    // The new edge turns 90° away: 0.5 m/s across it, slow down first.
    assert_eq!(repaired(w(1.0, 1.0), fast), Some(w(1.0, 0.0)), "reached and slowed at");
    // The new edge leads back: all 0.5 m/s count.
    assert_eq!(repaired(w(0.0, 0.3), fast), Some(w(1.0, 0.0)), "reached and slowed at");
    // Slow: reached whatever the edge.
    assert_eq!(repaired(w(1.0, 1.0), 0.2 * fast), Some(w(1.0, 1.0)));
    // An intermediate waypoint keeps the plain rule: 0.5 m/s along the
    // next edge is too fast there.
    let p = NavParams::default();
    let path = [w(0.0, 0.0), w(1.0, 0.0), w(2.0, 0.0)];
    assert_eq!(p.reach_speed_mps(&path, 1, &fast), 0.5);
    assert!(p.reach_speed_mps(&path, 0, &fast) < 1e-12);
}

#[test]
fn a_waypoint_is_reached_only_near_the_next_edge() {
    let mut n = airborne_at(Vec3::new(0.0, 0.0, 1.0));
    // A 45° turn at (1, 0): the turn's tolerance is 9.2 cm.
    let path = vec![Vec3::new(0.0, 0.0, 1.0), Vec3::new(1.0, 0.0, 1.0), Vec3::new(2.0, 1.0, 1.0)];
    n.begin_navigation(path[2], path.clone());
    n.on_state(&at(3.0, path[0], true, false));
    // 9 cm short, slow: the next edge would start 6.4 cm off it.
    let out = n.on_state(&at(4.0, Vec3::new(0.91, 0.0, 1.0), true, false));
    assert_eq!(out.reference, Some(path[1]), "6.4 cm off the next edge");
    // 4 cm short: 2.8 cm off it.
    let out = n.on_state(&at(5.0, Vec3::new(0.96, 0.0, 1.0), true, false));
    assert_eq!(out.reference, Some(path[2]));
    let p = NavParams::default();
    let off = p.lateral_offset_m(&path, 1, &Vec3::new(0.91, 0.0, 1.0));
    assert!((off - 0.09 / 2f64.sqrt()).abs() < 1e-12);
    let straight = [path[0], path[1], Vec3::new(2.0, 0.0, 1.0)];
    assert!(p.lateral_offset_m(&straight, 1, &Vec3::new(0.91, 0.0, 1.0)) < 1e-12, "on the line");
    assert_eq!(p.lateral_offset_m(&path, 2, &Vec3::new(0.0, 0.0, 1.0)), 0.0, "the end");
}

#[test]
fn a_vehicle_settled_off_the_next_edges_line_is_said_once_per_period() {
    let mut n = airborne_at(Vec3::new(0.0, 0.0, 1.0));
    // A 90° turn at (1, 0): the turn's tolerance is 7.1 cm.
    let path = vec![Vec3::new(0.0, 0.0, 1.0), Vec3::new(1.0, 0.0, 1.0), Vec3::new(1.0, 1.0, 1.0)];
    n.begin_navigation(path[2], path.clone());
    n.on_state(&at(3.0, path[0], true, false));
    // Held 5 cm short, slow (a position error the tracker cannot remove):
    // 5 cm off the next edge's line.
    let short = Vec3::new(0.95, 0.0, 1.0);
    let settle = NavParams::default().waypoint_settle_s;
    let out = n.on_state(&at(4.0, short, true, false));
    assert_eq!((out.reference, out.settled_off_line), (Some(path[1]), None));
    let out = n.on_state(&at(4.0 + settle - 0.01, short, true, false));
    assert_eq!(out.settled_off_line, None, "not yet");
    let out = n.on_state(&at(4.0 + settle, short, true, false));
    assert_eq!(out.settled_off_line, Some(short), "settled, off the line, here");
    assert_eq!(out.reference, Some(path[1]), "holding there meanwhile");
    let out = n.on_state(&at(4.1 + settle, short, true, false));
    assert_eq!(out.settled_off_line, None, "said once per period");
    // The flight core found the leg on free: straight to the next waypoint.
    n.skip_waypoint();
    let out = n.on_state(&at(4.2 + settle, short, true, false));
    assert_eq!((out.reference, out.settled_off_line), (Some(path[2]), None));
    n.skip_waypoint();
    assert_eq!(n.path().map(|(_, i)| i), Some(2), "never past the goal");
    // Passing through a waypoint's tolerance off the line, not slow, or
    // leaving it before the period is up asks nothing.
    let mut n = airborne_at(Vec3::new(0.0, 0.0, 1.0));
    n.begin_navigation(path[2], path.clone());
    n.on_state(&at(3.0, short, true, false));
    n.on_state(&at(3.0 + settle / 2.0, Vec3::new(0.8, 0.0, 1.0), true, false));
    let out = n.on_state(&at(3.0 + settle, short, true, false));
    assert_eq!(out.settled_off_line, None, "the period starts again");
}

#[test]
fn blocked_holds_position_and_resumes_with_a_new_path() {
    let mut n = airborne_at(Vec3::new(0.0, 0.0, 1.0));
    let goal = Vec3::new(2.0, 0.0, 1.0);
    n.begin_navigation(goal, vec![Vec3::new(0.0, 0.0, 1.0), goal]);
    n.on_state(&at(3.0, Vec3::new(0.5, 0.0, 1.0), true, false));
    let here = Vec3::new(0.6, 0.0, 1.0);
    n.on_path(None, here);
    assert!(n.is_blocked());
    assert_eq!(n.mode(), Mode::NavigateToPose);
    assert_eq!(n.on_state(&at(3.1, here, true, false)).reference, Some(here));
    assert_eq!(n.goal(), Some(goal));
    // A path appears: resume by itself.
    let detour = vec![here, Vec3::new(1.0, 1.0, 1.0), goal];
    n.on_path(Some(detour.clone()), here);
    assert!(!n.is_blocked());
    assert_eq!(n.on_state(&at(3.2, here, true, false)).reference, Some(detour[1]));
}

#[test]
fn land_touches_down_disarms_and_idles() {
    let mut n = airborne_at(Vec3::new(1.0, 1.0, 1.0));
    n.request_land(Some(&at(3.0, Vec3::new(1.1, 1.0, 1.0), true, false))).unwrap();
    assert_eq!(n.mode(), Mode::Land);
    let out = n.on_state(&at(3.1, Vec3::new(1.1, 1.0, 0.9), true, false));
    let r = out.reference.unwrap();
    assert!(r.z < 0.0 && (r.x - 1.1).abs() < 1e-12);
    n.on_state(&at(5.0, Vec3::new(1.1, 1.0, 0.0), true, true));
    assert_eq!(n.mode(), Mode::Land);
    let out = n.on_state(&at(5.6, Vec3::new(1.1, 1.0, 0.0), true, true));
    assert_eq!(out.command, Some(NavCommand::Disarm));
    assert_eq!(n.mode(), Mode::Idle);
    assert_eq!(out.reference, None);
}

/// Seen in a 600-flight soak: the touchdown heuristic (low and slow for
/// the hold) fired a few cm above the floor, the vehicle refused the
/// disarm as airborne, and air sat idle with it armed in the air.
#[test]
fn a_refused_disarm_in_the_air_lands_again() {
    let mut n = airborne_at(Vec3::new(1.0, 1.0, 1.0));
    n.request_land(Some(&at(3.0, Vec3::new(1.0, 1.0, 1.0), true, false))).unwrap();
    let hover = Vec3::new(1.0, 1.0, 0.04);
    n.on_state(&at(5.0, hover, true, false));
    let out = n.on_state(&at(5.6, hover, true, false));
    assert_eq!(out.command, Some(NavCommand::Disarm));
    assert_eq!(n.mode(), Mode::Idle);
    // Still armed in the air: at first the disarm may be on its way ...
    assert_eq!(n.on_state(&at(5.9, hover, true, false)).reference, None);
    assert_eq!(n.mode(), Mode::Idle);
    // ... then it was refused: down again, below the floor.
    let out = n.on_state(&at(6.2, hover, true, false));
    assert_eq!(n.mode(), Mode::Land);
    assert!(out.reference.is_some_and(|r| r.z < 0.0), "{out:?}");
    assert!(n.last_event().contains("disarm was refused"), "{}", n.last_event());
    // Touching down this time, the disarm is taken.
    n.on_state(&at(6.5, Vec3::new(1.0, 1.0, 0.0), true, true));
    let out = n.on_state(&at(7.1, Vec3::new(1.0, 1.0, 0.0), true, true));
    assert_eq!(out.command, Some(NavCommand::Disarm));
    n.on_state(&at(7.2, Vec3::new(1.0, 1.0, 0.0), false, true));
    n.on_state(&at(9.0, Vec3::new(1.0, 1.0, 0.0), false, true));
    assert_eq!(n.mode(), Mode::Idle);
    // Refused in the air, then settled on the floor armed: disarm again,
    // every arm_retry_s, until it is taken.
    let mut n = airborne_at(Vec3::new(1.0, 1.0, 1.0));
    n.request_land(Some(&at(3.0, Vec3::new(1.0, 1.0, 1.0), true, false))).unwrap();
    n.on_state(&at(5.0, hover, true, false));
    assert_eq!(n.on_state(&at(5.6, hover, true, false)).command, Some(NavCommand::Disarm));
    let floor = Vec3::new(1.0, 1.0, 0.0);
    assert_eq!(n.on_state(&at(5.8, floor, true, true)).command, None);
    assert_eq!(n.on_state(&at(6.1, floor, true, true)).command, Some(NavCommand::Disarm));
    assert_eq!(n.on_state(&at(6.3, floor, true, true)).command, None);
    assert_eq!(n.on_state(&at(6.6, floor, true, true)).command, Some(NavCommand::Disarm));
    n.on_state(&at(6.7, floor, false, true));
    assert_eq!(n.on_state(&at(8.0, floor, false, true)).command, None);
    assert_eq!(n.mode(), Mode::Idle);
    // A disarm that is taken leaves it idle.
    let mut n = airborne_at(Vec3::new(1.0, 1.0, 1.0));
    n.request_land(Some(&at(3.0, Vec3::new(1.0, 1.0, 1.0), true, false))).unwrap();
    n.on_state(&at(5.0, Vec3::new(1.0, 1.0, 0.0), true, true));
    n.on_state(&at(5.6, Vec3::new(1.0, 1.0, 0.0), true, true));
    n.on_state(&at(5.7, Vec3::new(1.0, 1.0, 0.0), false, true));
    n.on_state(&at(9.0, Vec3::new(1.0, 1.0, 0.0), false, true));
    assert_eq!(n.mode(), Mode::Idle);
}

#[test]
fn cancel_and_new_goal_while_navigating() {
    let mut n = airborne_at(Vec3::new(0.0, 0.0, 1.0));
    let goal = Vec3::new(2.0, 0.0, 1.0);
    n.begin_navigation(goal, vec![Vec3::new(0.0, 0.0, 1.0), goal]);
    n.check_goto_mode().unwrap();
    let other = Vec3::new(0.0, 2.0, 1.0);
    n.begin_navigation(other, vec![Vec3::new(0.0, 0.0, 1.0), other]);
    assert_eq!(n.goal(), Some(other));
    let here = Vec3::new(0.0, 0.4, 1.0);
    n.request_loiter(Some(&at(4.0, here, true, false)), "cancel").unwrap();
    assert_eq!(n.mode(), Mode::Loiter);
    assert_eq!(n.on_state(&at(4.1, here, true, false)).reference, Some(here));
}
