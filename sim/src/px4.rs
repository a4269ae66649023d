//! The simulated vehicle as a PX4 autopilot at the far end of a MAVLink
//! link: what PX4 sends (HEARTBEAT with its modes, ODOMETRY in NED/FRD at
//! the state rate, EXTENDED_SYS_STATE, SYS_STATUS) and what it accepts
//! (SET_ATTITUDE_TARGET in OFFBOARD; COMMAND_LONG arm / disarm, set-mode and
//! set-message-interval, each answered with COMMAND_ACK).
//!
//! PX4's rules that a flight stack must meet are kept: OFFBOARD is refused
//! unless set-points have streamed at more than 2 Hz for the last second;
//! in OFFBOARD, set-points that stop for the offboard timeout trip the
//! simulator's failsafe (level, descend), which PX4 reports as AUTO.LAND.
//!
//! Pure: messages and sim time in, messages out; the binary moves bytes.

use crate::simulator::{Simulator, StateSample, VehicleCommand};
use mavlink::dialects::common::{
    AttitudeTargetTypemask, MavAutopilot, MavCmd, MavEstimatorType, MavFrame, MavLandedState,
    MavMessage, MavModeFlag, MavResult, MavState, MavType, MavVtolState, COMMAND_ACK_DATA,
    COMMAND_LONG_DATA, EXTENDED_SYS_STATE_DATA, HEARTBEAT_DATA, ODOMETRY_DATA,
    SET_ATTITUDE_TARGET_DATA, SYS_STATUS_DATA,
};
use mavlink::MessageData;
use nalgebra::{Quaternion, UnitQuaternion};
use rrtqx_common::ned::{flu_from_frd_vec, ArenaInLocal};
use rrtqx_common::px4;
use std::collections::{BTreeMap, VecDeque};

/// PX4's magic second parameter of a forced disarm (kill).
pub const FORCE_DISARM: f32 = 21196.0;

/// Counts of what the autopilot received, for the summary and tests.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Px4Counters {
    pub setpoints: u64,
    /// Set-points outside OFFBOARD (they only feed the stream check).
    pub setpoints_outside_offboard: u64,
    pub commands: u64,
    pub commands_refused: u64,
    pub offboard_granted: u64,
    pub offboard_refused: u64,
}

/// PX4 at the other end of the link.
pub struct Px4Autopilot {
    custom_mode: u32,
    frame: ArenaInLocal,
    /// Sim times of the set-points of the last second.
    stream: VecDeque<f64>,
    /// Requested message intervals (s; `None`: stopped).
    intervals: BTreeMap<u32, Option<f64>>,
    last_sent: BTreeMap<u32, f64>,
    state_period_s: f64,
    pub counters: Px4Counters,
}

const STREAM_WINDOW_S: f64 = 1.0;
const STREAM_MIN_HZ: f64 = 2.0;

/// Which sending of a state [`Px4Autopilot::outgoing`] is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Sending {
    /// A new state.
    New,
    /// The same state again (lockstep), because its answer seems lost;
    /// with a HEARTBEAT (`hello`) only before the flight stack first
    /// answered, or when no answer has come for long (a restarted flight
    /// stack must find the autopilot again). A HEARTBEAT in every re-send
    /// would tell the flight stack of an arming or a mode change at a
    /// state that depends on how loaded the machine is.
    Again { hello: bool },
}

impl Px4Autopilot {
    pub fn new(state_period_s: f64) -> Px4Autopilot {
        Px4Autopilot {
            custom_mode: px4::custom_mode(px4::main::POSCTL, 0),
            frame: ArenaInLocal::default(),
            stream: VecDeque::new(),
            intervals: BTreeMap::new(),
            last_sent: BTreeMap::new(),
            state_period_s,
            counters: Px4Counters::default(),
        }
    }

    pub fn custom_mode(&self) -> u32 {
        self.custom_mode
    }

    pub fn in_offboard(&self) -> bool {
        px4::main_mode(self.custom_mode) == px4::main::OFFBOARD
    }

    /// Set-points have streamed at more than 2 Hz over the last second: no
    /// gap of 0.5 s or more, up to now.
    fn stream_ok(&self, t: f64) -> bool {
        let max_gap = 1.0 / STREAM_MIN_HZ;
        let Some(&last) = self.stream.back() else { return false };
        // The start of the unbroken stream that ends with the last set-point.
        let mut start = last;
        for &s in self.stream.iter().rev().skip(1) {
            if start - s >= max_gap {
                break;
            }
            start = s;
        }
        t - last < max_gap && t - start >= STREAM_WINDOW_S - self.state_period_s - 1e-9
    }

    /// One received message at sim time `t`; the replies to send.
    pub fn on_message(&mut self, msg: &MavMessage, t: f64, sim: &mut Simulator) -> Vec<MavMessage> {
        match msg {
            MavMessage::SET_ATTITUDE_TARGET(sp) => {
                self.on_setpoint(sp, t, sim);
                Vec::new()
            }
            MavMessage::COMMAND_LONG(c) => vec![self.on_command(c, t, sim)],
            _ => Vec::new(),
        }
    }

    fn on_setpoint(&mut self, sp: &SET_ATTITUDE_TARGET_DATA, t: f64, sim: &mut Simulator) {
        self.counters.setpoints += 1;
        self.stream.push_back(t);
        while self.stream.front().is_some_and(|s| t - s > 2.0 * STREAM_WINDOW_S) {
            self.stream.pop_front();
        }
        let ignored = AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
            | AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE;
        if !self.in_offboard() || sp.type_mask.intersects(ignored) {
            self.counters.setpoints_outside_offboard += 1;
            return;
        }
        let [w, x, y, z] = sp.q.map(f64::from);
        // Raw products keep a bad norm bad, for the simulator to judge.
        let q_ned_from_frd = UnitQuaternion::new_unchecked(Quaternion::new(w, x, y, z));
        let q = self.frame.q_world_from_body(&q_ned_from_frd).into_inner();
        let _ = sim.apply_setpoint(q, f64::from(sp.thrust));
    }

    fn on_command(&mut self, c: &COMMAND_LONG_DATA, t: f64, sim: &mut Simulator) -> MavMessage {
        self.counters.commands += 1;
        let result = match c.command {
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
                let cmd = if c.param1 >= 0.5 {
                    VehicleCommand::Arm
                } else if c.param2 == FORCE_DISARM {
                    VehicleCommand::Kill
                } else {
                    VehicleCommand::Disarm
                };
                match sim.command(cmd) {
                    Ok(()) => MavResult::MAV_RESULT_ACCEPTED,
                    Err(_) => MavResult::MAV_RESULT_DENIED,
                }
            }
            MavCmd::MAV_CMD_DO_SET_MODE => {
                let main = c.param2 as u8;
                let sub = c.param3 as u8;
                let custom_enabled = (c.param1 as u32) & 1 == 1;
                if !custom_enabled {
                    MavResult::MAV_RESULT_UNSUPPORTED
                } else if main == px4::main::OFFBOARD && !self.stream_ok(t) {
                    self.counters.offboard_refused += 1;
                    MavResult::MAV_RESULT_TEMPORARILY_REJECTED
                } else {
                    if main == px4::main::OFFBOARD {
                        self.counters.offboard_granted += 1;
                    }
                    self.custom_mode = px4::custom_mode(main, sub);
                    MavResult::MAV_RESULT_ACCEPTED
                }
            }
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                let id = c.param1 as u32;
                let us = c.param2;
                let interval = if us < 0.0 { None } else { Some((us as f64 / 1e6).max(0.0)) };
                self.intervals.insert(id, interval);
                MavResult::MAV_RESULT_ACCEPTED
            }
            _ => MavResult::MAV_RESULT_UNSUPPORTED,
        };
        if result != MavResult::MAV_RESULT_ACCEPTED {
            self.counters.commands_refused += 1;
        }
        MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command: c.command,
            result,
            ..Default::default()
        })
    }

    /// Is message `id` due at `t`, with `default_s` as its default interval?
    fn due(&mut self, id: u32, default_s: f64, t: f64) -> bool {
        let interval = match self.intervals.get(&id) {
            Some(None) => return false,
            Some(Some(s)) if *s > 0.0 => *s,
            _ => default_s,
        };
        let due = self.last_sent.get(&id).is_none_or(|last| t - last >= interval - 1e-9);
        if due {
            self.last_sent.insert(id, t);
        }
        due
    }

    /// What PX4 sends at sim time `t`, published with the state `sample`.
    /// The ODOMETRY's `time_usec` is `t`: a set-point that echoes it (in
    /// `time_boot_ms`) answers this state (lockstep). A [`Sending::Again`]
    /// sends the same state's ODOMETRY again, with a HEARTBEAT only if it
    /// says `hello`. The ODOMETRY goes last: what the flight stack does on
    /// the step's other messages (a disarm on EXTENDED_SYS_STATE's landed)
    /// then goes out before its answer to the state, not racing it.
    pub fn outgoing(&mut self, t: f64, sample: &StateSample, send: Sending) -> Vec<MavMessage> {
        match send {
            Sending::New => {}
            Sending::Again { hello: true } => {
                return vec![self.heartbeat(sample.armed), self.odometry(t, sample)];
            }
            Sending::Again { hello: false } => return vec![self.odometry(t, sample)],
        }
        if self.in_offboard() && sample.offboard_loss {
            // COM_OBL_RC_ACT: PX4 lands when offboard set-points stop.
            self.custom_mode = px4::custom_mode(px4::main::AUTO, px4::auto::LAND);
        }
        let mut out = Vec::with_capacity(4);
        if self.due(HEARTBEAT_DATA::ID, 1.0, t) {
            out.push(self.heartbeat(sample.armed));
        }
        if self.due(EXTENDED_SYS_STATE_DATA::ID, 0.2, t) {
            out.push(MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
                vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
                landed_state: if sample.landed {
                    MavLandedState::MAV_LANDED_STATE_ON_GROUND
                } else {
                    MavLandedState::MAV_LANDED_STATE_IN_AIR
                },
            }));
        }
        if self.due(SYS_STATUS_DATA::ID, 1.0, t) {
            out.push(MavMessage::SYS_STATUS(SYS_STATUS_DATA {
                battery_remaining: (sample.battery_fraction * 100.0).round().clamp(0.0, 100.0)
                    as i8,
                voltage_battery: (16_800.0 * sample.battery_fraction.clamp(0.0, 1.0)) as u16,
                current_battery: -1,
                ..Default::default()
            }));
        }
        if self.due(ODOMETRY_DATA::ID, self.state_period_s, t) {
            out.push(self.odometry(t, sample));
        }
        out
    }

    fn heartbeat(&self, armed: bool) -> MavMessage {
        let mut base_mode = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        if armed {
            base_mode |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: self.custom_mode,
            mavtype: MavType::MAV_TYPE_QUADROTOR,
            autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
            base_mode,
            system_status: if armed {
                MavState::MAV_STATE_ACTIVE
            } else {
                MavState::MAV_STATE_STANDBY
            },
            mavlink_version: 3,
        })
    }

    fn odometry(&self, t: f64, s: &StateSample) -> MavMessage {
        let f = &self.frame;
        let p = f.p_ned_from_world(s.p_world);
        let v = f.v_ned_from_world(s.v_world);
        let q = f.q_ned_from_frd(&s.q_world_from_body);
        let q = q.quaternion();
        let w = flu_from_frd_vec(s.omega_body);
        MavMessage::ODOMETRY(ODOMETRY_DATA {
            time_usec: (t.max(0.0) * 1e6).round() as u64,
            x: p.x as f32,
            y: p.y as f32,
            z: p.z as f32,
            q: [q.w as f32, q.i as f32, q.j as f32, q.k as f32],
            vx: v.x as f32,
            vy: v.y as f32,
            vz: v.z as f32,
            rollspeed: w.x as f32,
            pitchspeed: w.y as f32,
            yawspeed: w.z as f32,
            pose_covariance: [f32::NAN; 21],
            velocity_covariance: [f32::NAN; 21],
            frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
            child_frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
            reset_counter: 0,
            estimator_type: MavEstimatorType::MAV_ESTIMATOR_TYPE_MOCAP,
            quality: 100,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rrtqx_common::scenario::Scenario;

    fn sim() -> Simulator {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/lab-21-boxes.toml");
        Simulator::from_scenario(&Scenario::load(std::path::Path::new(path)).unwrap(), 1)
    }

    fn set_mode(main: u8) -> MavMessage {
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_DO_SET_MODE,
            param1: 1.0,
            param2: f32::from(main),
            ..Default::default()
        })
    }

    fn hover_setpoint() -> MavMessage {
        let q = ArenaInLocal::default().q_ned_from_frd(&UnitQuaternion::identity());
        let q = q.quaternion();
        MavMessage::SET_ATTITUDE_TARGET(SET_ATTITUDE_TARGET_DATA {
            q: [q.w as f32, q.i as f32, q.j as f32, q.k as f32],
            thrust: 0.5,
            type_mask: AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
                | AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
                | AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE,
            ..Default::default()
        })
    }

    fn ack(replies: &[MavMessage]) -> MavResult {
        match replies {
            [MavMessage::COMMAND_ACK(a)] => a.result,
            other => panic!("expected one ack, got {other:?}"),
        }
    }

    #[test]
    fn offboard_needs_a_second_of_setpoints_above_2_hz() {
        let mut sim = sim();
        let mut ap = Px4Autopilot::new(sim.state_period_s());
        assert_eq!(
            ack(&ap.on_message(&set_mode(px4::main::OFFBOARD), 0.0, &mut sim)),
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED
        );
        // 2 Hz is not enough.
        for i in 0..5 {
            ap.on_message(&hover_setpoint(), 1.0 + 0.5 * i as f64, &mut sim);
        }
        assert_eq!(
            ack(&ap.on_message(&set_mode(px4::main::OFFBOARD), 3.0, &mut sim)),
            MavResult::MAV_RESULT_TEMPORARILY_REJECTED
        );
        // 10 Hz for a second is.
        for i in 0..=10 {
            ap.on_message(&hover_setpoint(), 4.0 + 0.1 * i as f64, &mut sim);
        }
        assert!(!ap.in_offboard());
        assert_eq!(
            ack(&ap.on_message(&set_mode(px4::main::OFFBOARD), 5.0, &mut sim)),
            MavResult::MAV_RESULT_ACCEPTED
        );
        assert_eq!(ap.custom_mode(), px4::OFFBOARD);
        assert_eq!((ap.counters.offboard_refused, ap.counters.offboard_granted), (2, 1));
    }

    #[test]
    fn arm_kill_and_messages() {
        let mut sim = sim();
        let mut ap = Px4Autopilot::new(sim.state_period_s());
        let arm = |p1: f32, p2: f32| {
            MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                param1: p1,
                param2: p2,
                ..Default::default()
            })
        };
        assert_eq!(
            ack(&ap.on_message(&arm(1.0, 0.0), 0.0, &mut sim)),
            MavResult::MAV_RESULT_ACCEPTED
        );
        assert!(sim.is_armed());
        assert_eq!(
            ack(&ap.on_message(&arm(0.0, FORCE_DISARM), 0.0, &mut sim)),
            MavResult::MAV_RESULT_ACCEPTED
        );
        assert!(!sim.is_armed());
        let unknown = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_NAV_TAKEOFF,
            ..Default::default()
        });
        assert_eq!(ack(&ap.on_message(&unknown, 0.0, &mut sim)), MavResult::MAV_RESULT_UNSUPPORTED);

        // The first call sends everything; ODOMETRY then at the state rate.
        let sample = sim.measured_state();
        let first = ap.outgoing(0.0, &sample, Sending::New);
        assert_eq!(first.len(), 4, "{first:?}");
        let next = ap.outgoing(sim.state_period_s(), &sample, Sending::New);
        assert!(matches!(next.as_slice(), [MavMessage::ODOMETRY(o)] if o.time_usec == 8_000));
        // The same state again: with a HEARTBEAT only before the flight
        // stack first answered (one mid-flight would tell it of a mode
        // change at a state that depends on the machine's pace).
        let t = sim.state_period_s();
        let hello = ap.outgoing(t, &sample, Sending::Again { hello: true });
        assert!(matches!(hello.as_slice(), [MavMessage::HEARTBEAT(_), MavMessage::ODOMETRY(_)]));
        let again = ap.outgoing(t, &sample, Sending::Again { hello: false });
        assert!(matches!(again.as_slice(), [MavMessage::ODOMETRY(o)] if o.time_usec == 8_000));
        // SET_MESSAGE_INTERVAL -1 stops a message.
        let stop = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            param1: ODOMETRY_DATA::ID as f32,
            param2: -1.0,
            ..Default::default()
        });
        assert_eq!(ack(&ap.on_message(&stop, 0.0, &mut sim)), MavResult::MAV_RESULT_ACCEPTED);
        assert!(ap.outgoing(2.0 * sim.state_period_s(), &sample, Sending::New).is_empty());
    }

    #[test]
    fn setpoints_fly_only_in_offboard_and_their_loss_lands() {
        let mut sim = sim();
        let period = sim.state_period_s();
        let mut ap = Px4Autopilot::new(period);
        let mut t = 0.0;
        for _ in 0..150 {
            ap.on_message(&hover_setpoint(), t, &mut sim);
            t += period;
        }
        assert_eq!(ap.counters.setpoints_outside_offboard, 150);
        ap.on_message(&set_mode(px4::main::OFFBOARD), t, &mut sim);
        assert!(ap.in_offboard());
        sim.place_airborne(crate::RigidBodyState::at_rest(nalgebra::Vector3::new(1.0, 1.0, 1.0)));
        ap.on_message(&hover_setpoint(), t, &mut sim);
        // Set-points stop: the simulator's failsafe trips, PX4 reports AUTO.LAND.
        for _ in 0..100 {
            sim.advance(period);
            t += period;
            let s = sim.measured_state();
            ap.outgoing(t, &s, Sending::New);
        }
        assert!(sim.in_offboard_loss());
        assert_eq!(ap.custom_mode(), px4::custom_mode(px4::main::AUTO, px4::auto::LAND));
    }
}
