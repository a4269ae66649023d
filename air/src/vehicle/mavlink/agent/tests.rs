use super::*;
use mavlink::dialects::common::{MavEstimatorType, COMMAND_ACK_DATA};

const PX4_SYS: u32 = 1;

fn header(system_id: u32) -> MavHeader {
    MavHeader { system_id, component_id: 1, sequence: 0 }
}

fn heartbeat(firmware: MavAutopilot, armed: bool, custom_mode: u32) -> MavMessage {
    let mut base_mode = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
    if armed {
        base_mode |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode,
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: firmware,
        base_mode,
        system_status: MavState::MAV_STATE_STANDBY,
        mavlink_version: 3,
    })
}

fn odometry(t_us: u64, child: MavFrame, v: [f32; 3], q: [f32; 4]) -> MavMessage {
    MavMessage::ODOMETRY(ODOMETRY_DATA {
        time_usec: t_us,
        x: 2.0,
        y: 1.0,
        z: -3.0,
        q,
        vx: v[0],
        vy: v[1],
        vz: v[2],
        rollspeed: 0.1,
        pitchspeed: 0.2,
        yawspeed: 0.3,
        frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
        child_frame_id: child,
        estimator_type: MavEstimatorType::MAV_ESTIMATOR_TYPE_VIO,
        ..Default::default()
    })
}

fn close(a: [f64; 3], b: [f64; 3]) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-9)
}

fn ack(command: MavCmd, result: MavResult) -> MavMessage {
    MavMessage::COMMAND_ACK(COMMAND_ACK_DATA { command, result, ..Default::default() })
}

fn px4_agent() -> Agent {
    let mut a = Agent::new(MavlinkParams::default());
    let got =
        a.on_message(&header(PX4_SYS), &heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4, false, 0), 0.0);
    assert!(got.new_peer);
    a
}

/// A PX4 agent asked to arm, with a second and a half of set-points
/// streamed: it has just sent its OFFBOARD request.
fn offboard_requested_px4_agent() -> Agent {
    let mut a = px4_agent();
    a.command(VehicleCommand::Arm, 0.0);
    stream(&mut a, 0.0, 1.5);
    a.poll(0.1);
    a
}

fn setpoint(stamp_s: f64) -> AttitudeThrust {
    AttitudeThrust { seq: 0, stamp_s, q_world_from_body: [1.0, 0.0, 0.0, 0.0], thrust: 0.5 }
}

/// Stream set-points on the vehicle clock from `t0` for `seconds`.
fn stream(a: &mut Agent, t0: f64, seconds: f64) {
    let n = (seconds / 0.008).round() as usize;
    for i in 0..=n {
        a.setpoint(&setpoint(t0 + i as f64 * 0.008));
    }
}

fn commands(out: &[MavMessage]) -> Vec<(MavCmd, f32, f32)> {
    out.iter()
        .filter_map(|m| match m {
            MavMessage::COMMAND_LONG(c) => Some((c.command, c.param1, c.param2)),
            _ => None,
        })
        .collect()
}

#[test]
fn the_first_autopilot_heartbeat_picks_the_peer_and_others_are_ignored() {
    let mut a = px4_agent();
    assert_eq!(a.firmware(), Some(Firmware::Px4));
    // It asked for ODOMETRY at the state rate, and the rest.
    let asked = commands(&a.take_outbox());
    assert!(asked.contains(&(
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        ODOMETRY_DATA::ID as f32,
        8000.0
    )));
    let o = odometry(1_000, MavFrame::MAV_FRAME_LOCAL_NED, [0.0; 3], [1.0, 0.0, 0.0, 0.0]);
    assert!(a.on_message(&header(42), &o, 0.1).state.is_none());
    assert!(a
        .on_message(&header(42), &heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4, true, 0), 0.1)
        .state
        .is_none());
    assert_eq!(a.counters.other_systems, 2);
    assert!(a.on_message(&header(PX4_SYS), &o, 0.1).state.is_some());
    // A GCS heartbeat first does not make a peer.
    let mut b = Agent::new(MavlinkParams::default());
    let gcs = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        ..Default::default()
    });
    assert!(!b.on_message(&header(255), &gcs, 0.0).new_peer);
}

#[test]
fn odometry_becomes_an_enu_state() {
    let mut a = px4_agent();
    // Level, facing north (NED yaw 0): ENU yaw 90°.
    let s = a
        .on_message(
            &header(PX4_SYS),
            &odometry(
                2_500_000,
                MavFrame::MAV_FRAME_LOCAL_NED,
                [1.0, 0.0, 0.5],
                [1.0, 0.0, 0.0, 0.0],
            ),
            0.0,
        )
        .state
        .unwrap();
    assert_eq!(s.stamp_s, 2.5);
    assert!(close(s.p_world, [1.0, 2.0, 3.0]) && close(s.v_world, [0.0, 1.0, -0.5]), "{s:?}");
    let q = from_wxyz(s.q_world_from_body).unwrap();
    let (_, _, yaw) = q.euler_angles();
    assert!((yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-6, "{yaw}");
    assert!((s.omega_body[0] - 0.1).abs() < 1e-6 && (s.omega_body[1] + 0.2).abs() < 1e-6);
    assert!(s.landed && !s.armed, "unknown landed state: landed while disarmed");
    // Older PX4: body-frame velocity. Facing east (NED yaw 90°), forward 1 m/s is east.
    let h = std::f32::consts::FRAC_1_SQRT_2;
    let s = a
        .on_message(
            &header(PX4_SYS),
            &odometry(2_508_000, MavFrame::MAV_FRAME_BODY_FRD, [1.0, 0.0, 0.0], [h, 0.0, 0.0, h]),
            0.0,
        )
        .state
        .unwrap();
    assert!((s.v_world[0] - 1.0).abs() < 1e-6 && s.v_world[1].abs() < 1e-6, "{:?}", s.v_world);
    assert_eq!(s.seq, 1);
}

#[test]
fn without_odometry_local_position_and_attitude_are_used() {
    let mut a = px4_agent();
    let att =
        MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA { q1: 1.0, ..Default::default() });
    let lpn = MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
        time_boot_ms: 1500,
        x: 2.0,
        y: 1.0,
        z: -3.0,
        ..Default::default()
    });
    assert!(a.on_message(&header(PX4_SYS), &lpn, 0.1).state.is_none(), "no attitude yet");
    a.on_message(&header(PX4_SYS), &att, 0.1);
    let s = a.on_message(&header(PX4_SYS), &lpn, 0.1).state.unwrap();
    assert!(s.stamp_s == 1.5 && close(s.p_world, [1.0, 2.0, 3.0]), "{s:?}");
    // Once ODOMETRY flows, the pair is not used.
    a.on_message(
        &header(PX4_SYS),
        &odometry(1, MavFrame::MAV_FRAME_LOCAL_NED, [0.0; 3], [1.0, 0.0, 0.0, 0.0]),
        0.2,
    );
    assert!(a.on_message(&header(PX4_SYS), &lpn, 0.3).state.is_none());
    // And after a second without it they are, and the pair is requested.
    a.take_outbox();
    a.on_message(&header(PX4_SYS), &heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4, false, 0), 6.0);
    a.poll(6.0);
    let asked = commands(&a.take_outbox());
    assert!(asked.iter().any(|c| c.1 == LOCAL_POSITION_NED_DATA::ID as f32), "{asked:?}");
    assert!(a.on_message(&header(PX4_SYS), &lpn, 6.0).state.is_some());
}

#[test]
fn arming_streams_then_asks_offboard_then_arms() {
    let mut a = px4_agent();
    a.take_outbox();
    a.command(VehicleCommand::Arm, 0.0);
    stream(&mut a, 10.0, 0.5);
    a.poll(0.1);
    assert!(commands(&a.take_outbox()).is_empty(), "too short a stream for PX4");
    stream(&mut a, 10.6, 1.0);
    a.poll(0.2);
    let out = commands(&a.take_outbox());
    assert_eq!(out, vec![(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 6.0)]);
    a.on_message(
        &header(PX4_SYS),
        &ack(MavCmd::MAV_CMD_DO_SET_MODE, MavResult::MAV_RESULT_ACCEPTED),
        0.25,
    );
    assert_eq!(commands(&a.take_outbox()), vec![(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0)]);
    a.on_message(
        &header(PX4_SYS),
        &ack(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, MavResult::MAV_RESULT_ACCEPTED),
        0.3,
    );
    assert!(a.in_control());
    // Armed in offboard; then PX4 lands on its own: reported once.
    a.on_message(
        &header(PX4_SYS),
        &heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4, true, px4::OFFBOARD),
        1.0,
    );
    assert!(a.take_events().is_empty());
    let landing = px4::custom_mode(px4::main::AUTO, px4::auto::LAND);
    a.on_message(&header(PX4_SYS), &heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4, true, landing), 2.0);
    assert_eq!(a.take_events(), vec![Event::LeftOffboard { mode: "AUTO.LAND".into() }]);
    let s = a
        .on_message(
            &header(PX4_SYS),
            &odometry(1, MavFrame::MAV_FRAME_LOCAL_NED, [0.0; 3], [1.0, 0.0, 0.0, 0.0]),
            2.0,
        )
        .state
        .unwrap();
    assert!(s.offboard_loss);
    a.on_message(&header(PX4_SYS), &heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4, true, landing), 3.0);
    assert!(a.take_events().is_empty());
}

#[test]
fn a_refusal_is_named_and_an_unanswered_command_gives_up() {
    let mut a = offboard_requested_px4_agent();
    a.on_message(
        &header(PX4_SYS),
        &ack(MavCmd::MAV_CMD_DO_SET_MODE, MavResult::MAV_RESULT_DENIED),
        0.2,
    );
    assert_eq!(
        a.take_events(),
        vec![Event::Refused { action: "OFFBOARD mode".into(), result: "MAV_RESULT_DENIED".into() }]
    );
    assert!(!a.in_control());
    // Asked again: no answer at all → 3 tries, then a refusal.
    a.take_outbox();
    a.command(VehicleCommand::Arm, 1.0);
    let px4_heartbeat = heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4, false, 0);
    for now in [1.0, 2.05, 3.1, 4.15] {
        a.on_message(&header(PX4_SYS), &px4_heartbeat, now);
        a.poll(now);
    }
    let tries = commands(&a.take_outbox())
        .into_iter()
        .filter(|c| c.0 == MavCmd::MAV_CMD_DO_SET_MODE)
        .count();
    assert_eq!(tries, 3);
    assert_eq!(
        a.take_events(),
        vec![Event::Refused {
            action: "OFFBOARD mode".into(),
            result: "no COMMAND_ACK after 3 tries".into()
        }]
    );
}

#[test]
fn ardupilot_gets_guided_nogps_and_a_lost_heartbeat_is_reported_once() {
    let mut a = Agent::new(MavlinkParams::default());
    a.on_message(&header(1), &heartbeat(MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA, false, 0), 0.0);
    a.take_outbox();
    a.command(VehicleCommand::Arm, 0.0);
    stream(&mut a, 0.0, 1.5);
    a.poll(0.1);
    assert_eq!(commands(&a.take_outbox()), vec![(MavCmd::MAV_CMD_DO_SET_MODE, 1.0, 20.0)]);
    a.poll(3.5);
    assert!(matches!(a.take_events().as_slice(), [Event::Lost { .. }]));
    a.poll(4.0);
    assert!(a.take_events().is_empty());
}

#[test]
fn setpoints_echo_the_state_stamp_and_go_to_ned() {
    let mut a = px4_agent();
    // Level, facing east in ENU: NED yaw +90°.
    let m = a.setpoint(&AttitudeThrust {
        seq: 7,
        stamp_s: 12.344,
        q_world_from_body: [1.0, 0.0, 0.0, 0.0],
        thrust: 0.61,
    });
    let MavMessage::SET_ATTITUDE_TARGET(sp) = m else { panic!() };
    assert_eq!(sp.time_boot_ms, 12_344);
    assert_eq!((sp.target_system, sp.target_component), (1, 1));
    assert!((sp.thrust - 0.61).abs() < 1e-6);
    let q = from_wxyz(sp.q.map(f64::from)).unwrap();
    let (r, p, y) = q.euler_angles();
    assert!(r.abs() < 1e-6 && p.abs() < 1e-6 && (y - std::f64::consts::FRAC_PI_2).abs() < 1e-6);
    assert_eq!(sp.type_mask.bits(), 1 | 2 | 4);
}

fn extended_state(landed: MavLandedState) -> MavMessage {
    MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
        landed_state: landed,
        ..Default::default()
    })
}

/// An agent armed in OFFBOARD and in control, as after a takeoff.
fn flying_px4_agent() -> Agent {
    let mut a = offboard_requested_px4_agent();
    a.on_message(
        &header(PX4_SYS),
        &ack(MavCmd::MAV_CMD_DO_SET_MODE, MavResult::MAV_RESULT_ACCEPTED),
        0.2,
    );
    a.on_message(
        &header(PX4_SYS),
        &ack(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, MavResult::MAV_RESULT_ACCEPTED),
        0.3,
    );
    a.on_message(
        &header(PX4_SYS),
        &heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4, true, px4::OFFBOARD),
        0.4,
    );
    assert!(a.in_control());
    a.take_outbox();
    a.take_events();
    a
}

#[test]
fn the_fallback_pair_is_asked_for_only_when_odometry_does_not_come() {
    let mut a = px4_agent();
    let first = commands(&a.take_outbox());
    let asked = |c: &[(MavCmd, f32, f32)], id: u32| c.iter().any(|c| c.1 == id as f32);
    assert!(asked(&first, ODOMETRY_DATA::ID));
    assert!(!asked(&first, LOCAL_POSITION_NED_DATA::ID), "{first:?}");
    a.on_message(&header(PX4_SYS), &heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4, false, 0), 5.5);
    a.poll(5.5);
    let second = commands(&a.take_outbox());
    assert!(
        asked(&second, LOCAL_POSITION_NED_DATA::ID) && asked(&second, ATTITUDE_QUATERNION_DATA::ID)
    );
}

#[test]
fn in_progress_extends_the_wait_a_bounded_number_of_times() {
    let mut a = offboard_requested_px4_agent();
    let busy = ack(MavCmd::MAV_CMD_DO_SET_MODE, MavResult::MAV_RESULT_IN_PROGRESS);
    for i in 0..3 {
        a.on_message(&header(PX4_SYS), &busy, 0.5 + f64::from(i));
        assert!(a.take_events().is_empty(), "answer {i}");
    }
    a.on_message(&header(PX4_SYS), &busy, 3.5);
    assert_eq!(
        a.take_events(),
        vec![Event::Refused {
            action: "OFFBOARD mode".into(),
            result: "still MAV_RESULT_IN_PROGRESS after 4 answers".into()
        }]
    );
    assert!(!a.in_control());
}

#[test]
fn a_retried_command_counts_up_its_confirmation() {
    let mut a = px4_agent();
    a.command(VehicleCommand::Arm, 0.0);
    stream(&mut a, 0.0, 1.5);
    a.take_outbox();
    let px4_heartbeat = heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4, false, 0);
    let mut confirmations = Vec::new();
    for now in [0.1, 1.15, 2.2] {
        a.on_message(&header(PX4_SYS), &px4_heartbeat, now);
        a.poll(now);
        for m in a.take_outbox() {
            if let MavMessage::COMMAND_LONG(c) = m {
                confirmations.push(c.confirmation);
            }
        }
    }
    assert_eq!(confirmations, vec![0, 1, 2]);
}

#[test]
fn an_autopilot_that_disarms_in_flight_is_reported() {
    let mut a = flying_px4_agent();
    a.on_message(&header(PX4_SYS), &extended_state(MavLandedState::MAV_LANDED_STATE_IN_AIR), 1.0);
    a.on_message(
        &header(PX4_SYS),
        &heartbeat(MavAutopilot::MAV_AUTOPILOT_PX4, false, px4::OFFBOARD),
        1.1,
    );
    assert_eq!(
        a.take_events(),
        vec![Event::LeftOffboard { mode: "disarmed by the autopilot".into() }]
    );
    assert!(!a.in_control());
}

#[test]
fn a_disarm_waits_until_the_autopilot_reports_the_ground_and_a_kill_does_not() {
    let mut a = flying_px4_agent();
    a.on_message(&header(PX4_SYS), &extended_state(MavLandedState::MAV_LANDED_STATE_IN_AIR), 1.0);
    a.command(VehicleCommand::Disarm, 1.0);
    assert!(commands(&a.take_outbox()).is_empty(), "disarmed in the air");
    a.on_message(&header(PX4_SYS), &extended_state(MavLandedState::MAV_LANDED_STATE_LANDING), 1.5);
    assert!(commands(&a.take_outbox()).is_empty());
    a.on_message(
        &header(PX4_SYS),
        &extended_state(MavLandedState::MAV_LANDED_STATE_ON_GROUND),
        2.0,
    );
    assert_eq!(commands(&a.take_outbox()), vec![(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 0.0, 0.0)]);
    // A kill disarms at once, in the air too.
    let mut b = flying_px4_agent();
    b.on_message(&header(PX4_SYS), &extended_state(MavLandedState::MAV_LANDED_STATE_IN_AIR), 1.0);
    b.command(VehicleCommand::Kill, 1.0);
    assert_eq!(
        commands(&b.take_outbox()),
        vec![(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 0.0, 21196.0)]
    );
}

#[test]
fn another_component_of_the_autopilots_system_is_not_the_vehicle() {
    let mut a = px4_agent();
    let o = odometry(1_000, MavFrame::MAV_FRAME_LOCAL_NED, [0.0; 3], [1.0, 0.0, 0.0, 0.0]);
    let bridge = MavHeader { system_id: PX4_SYS, component_id: 197, sequence: 0 };
    assert!(a.on_message(&bridge, &o, 0.1).state.is_none());
    assert_eq!(a.counters.other_components, 1);
    assert!(a.on_message(&header(PX4_SYS), &o, 0.1).state.is_some());
}

#[test]
fn an_odometry_velocity_frame_we_cannot_place_is_refused() {
    let mut a = px4_agent();
    let o = odometry(1_000, MavFrame::MAV_FRAME_GLOBAL, [1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]);
    assert!(a.on_message(&header(PX4_SYS), &o, 0.1).state.is_none());
    assert_eq!(a.counters.unsupported_frames, 1);
}
