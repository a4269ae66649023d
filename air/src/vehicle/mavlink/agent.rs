//! The MAVLink side of the vehicle interface, as a pure state machine:
//! messages and time in, vehicle states, messages to send and events out.
//!
//! - Picks its autopilot from the first HEARTBEAT of an autopilot (of
//!   `target_system` when set); every other system's messages are counted
//!   and ignored.
//! - Turns ODOMETRY (pose in LOCAL_NED or LOCAL_FRD, velocity in the local
//!   frame or BODY_FRD) — or, without it, LOCAL_POSITION_NED +
//!   ATTITUDE_QUATERNION — into [`VehicleState`]s in the arena's ENU frame,
//!   and set-points into SET_ATTITUDE_TARGET (NED/FRD, rates ignored).
//! - Arms and takes offboard control when the navigator asks to arm: it
//!   first streams set-points for `stream_before_offboard_s`, then asks for
//!   OFFBOARD (PX4) or GUIDED_NOGPS (ArduPilot), then arms, each command
//!   waiting for its COMMAND_ACK with a timeout and bounded retries. A
//!   refusal becomes [`Event::Refused`] with the autopilot's result named.
//! - Reports the autopilot leaving offboard on its own ([`Event::LeftOffboard`])
//!   and a lost heartbeat ([`Event::Lost`]).
//!
//! Two clocks: `now` for heartbeats and acknowledgements — the process's
//! monotonic seconds, or in lockstep the vehicle's clock (the caller's
//! choice, `super::TimerClock`) — and the vehicle's stamps for the
//! set-point stream.

use super::params::MavlinkParams;
use mavlink::dialects::common::{
    AttitudeTargetTypemask, MavAutopilot, MavCmd, MavFrame, MavLandedState, MavMessage,
    MavModeFlag, MavResult, MavState, MavType, ATTITUDE_QUATERNION_DATA, COMMAND_LONG_DATA,
    EXTENDED_SYS_STATE_DATA, HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA, ODOMETRY_DATA,
    SET_ATTITUDE_TARGET_DATA, SYS_STATUS_DATA, TIMESYNC_DATA,
};
use mavlink::{MavHeader, MessageData};
use nalgebra::UnitQuaternion;
use rrtqx_common::geometry::Vec3;
use rrtqx_common::msg::{AttitudeThrust, VehicleCommand, VehicleState};
use rrtqx_common::ned::{flu_from_frd_vec, from_wxyz, wxyz, ArenaInLocal};
use rrtqx_common::px4;

pub use crate::vehicle::VehicleEvent as Event;

/// PX4's magic second parameter of a forced disarm (kill).
const FORCE_DISARM: f32 = 21196.0;

/// Which autopilot firmware answers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Firmware {
    Px4,
    ArduPilot,
    Other,
}

#[derive(Clone, Debug)]
struct Autopilot {
    system_id: u8,
    component_id: u8,
    firmware: Firmware,
    armed: bool,
    custom_mode: u32,
    last_heartbeat: f64,
}

impl Autopilot {
    fn in_offboard(&self) -> bool {
        match self.firmware {
            Firmware::ArduPilot => self.custom_mode == px4::ARDUPILOT_GUIDED_NOGPS,
            _ => px4::main_mode(self.custom_mode) == px4::main::OFFBOARD,
        }
    }
    fn mode_name(&self) -> String {
        match self.firmware {
            Firmware::ArduPilot => format!("ArduPilot mode {}", self.custom_mode),
            _ => px4::name(self.custom_mode),
        }
    }
}

/// Where the arm-and-take-control sequence stands.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Control {
    Idle,
    /// The navigator asked to arm: stream, then ask for offboard.
    Wanted,
    /// The mode command is out.
    ModeRequested,
    /// The arm command is out.
    ArmRequested,
    /// Armed in offboard: we fly it.
    Flying,
}

#[derive(Clone, Debug)]
struct Pending {
    command: MavCmd,
    message: MavMessage,
    what: &'static str,
    sent_at: f64,
    tries: u32,
    /// MAV_RESULT_IN_PROGRESS answers so far: each extends the wait by one
    /// `ack_timeout_s`, at most `command_tries` times.
    in_progress: u32,
}

/// What was ignored, for logs and tests.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct AgentCounters {
    pub other_systems: u64,
    /// Messages of the autopilot's system from another component.
    pub other_components: u64,
    pub unsupported_frames: u64,
    pub states: u64,
    pub setpoints: u64,
    pub commands_sent: u64,
}

/// What one received message produced.
#[derive(Clone, Debug, Default)]
pub struct Incoming {
    pub state: Option<VehicleState>,
    /// This message's sender just became our autopilot: reply to it.
    pub new_peer: bool,
}

pub struct Agent {
    params: MavlinkParams,
    frame: ArenaInLocal,
    autopilot: Option<Autopilot>,
    control: Control,
    pending: Option<Pending>,
    /// Vehicle stamps: the first and last set-point of the unbroken stream.
    stream: Option<(f64, f64)>,
    /// The autopilot took control back while we had it.
    taken_over: bool,
    /// A disarm waits for the autopilot to report the ground.
    disarm_when_landed: bool,
    lost_reported: bool,
    seq: u64,
    landed: Option<bool>,
    battery: f64,
    last_odometry: Option<f64>,
    last_intervals: Option<f64>,
    interval_requests: u32,
    last_heartbeat_sent: Option<f64>,
    attitude: Option<(UnitQuaternion<f64>, Vec3)>,
    outbox: Vec<MavMessage>,
    events: Vec<Event>,
    pub counters: AgentCounters,
}

impl Agent {
    pub fn new(params: MavlinkParams) -> Agent {
        let o = params.arena_origin_ned;
        let frame =
            ArenaInLocal::new(Vec3::new(o[0], o[1], o[2]), params.arena_yaw_deg.to_radians());
        Agent {
            params,
            frame,
            autopilot: None,
            control: Control::Idle,
            pending: None,
            stream: None,
            taken_over: false,
            disarm_when_landed: false,
            lost_reported: false,
            seq: 0,
            landed: None,
            battery: 1.0,
            last_odometry: None,
            last_intervals: None,
            interval_requests: 0,
            last_heartbeat_sent: None,
            attitude: None,
            outbox: Vec::new(),
            events: Vec::new(),
            counters: AgentCounters::default(),
        }
    }

    /// Messages to send now.
    pub fn take_outbox(&mut self) -> Vec<MavMessage> {
        std::mem::take(&mut self.outbox)
    }

    /// Events for the navigator.
    pub fn take_events(&mut self) -> Vec<Event> {
        std::mem::take(&mut self.events)
    }

    pub fn firmware(&self) -> Option<Firmware> {
        self.autopilot.as_ref().map(|a| a.firmware)
    }

    pub fn in_control(&self) -> bool {
        self.control == Control::Flying
    }

    /// One message from the link at `now`.
    pub fn on_message(&mut self, header: &MavHeader, msg: &MavMessage, now: f64) -> Incoming {
        let mut incoming = Incoming::default();
        let from = header.system_id;
        match &self.autopilot {
            Some(a) if u32::from(a.system_id) != from => {
                self.counters.other_systems += 1;
                return incoming;
            }
            Some(_) => {}
            None => {
                let MavMessage::HEARTBEAT(hb) = msg else {
                    self.counters.other_systems += 1;
                    return incoming;
                };
                let wanted = (self.params.target_system == 0
                    || u32::from(self.params.target_system) == from)
                    && (self.params.target_component == 0
                        || self.params.target_component == header.component_id);
                let is_autopilot = hb.autopilot != MavAutopilot::MAV_AUTOPILOT_INVALID
                    && hb.mavtype != MavType::MAV_TYPE_GCS
                    && hb.mavtype != MavType::MAV_TYPE_ONBOARD_CONTROLLER;
                if !(wanted && is_autopilot && from <= 255) {
                    self.counters.other_systems += 1;
                    return incoming;
                }
                self.autopilot = Some(Autopilot {
                    system_id: from as u8,
                    component_id: header.component_id,
                    firmware: match hb.autopilot {
                        MavAutopilot::MAV_AUTOPILOT_PX4 => Firmware::Px4,
                        MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA => Firmware::ArduPilot,
                        _ => Firmware::Other,
                    },
                    armed: false,
                    custom_mode: hb.custom_mode,
                    last_heartbeat: now,
                });
                incoming.new_peer = true;
                self.request_intervals(now);
            }
        }
        let from_autopilot =
            self.autopilot.as_ref().is_some_and(|a| a.component_id == header.component_id);
        if !from_autopilot && !matches!(msg, MavMessage::HEARTBEAT(_)) {
            // Same system, another component (a camera, a VIO bridge
            // behind a router): not the vehicle's state, not our ACKs.
            self.counters.other_components += 1;
            return incoming;
        }
        match msg {
            MavMessage::HEARTBEAT(hb) => self.on_heartbeat(hb, header.component_id, now),
            MavMessage::ODOMETRY(o) => {
                incoming.state = self.on_odometry(o, now);
            }
            MavMessage::ATTITUDE_QUATERNION(a) => self.on_attitude(a),
            MavMessage::LOCAL_POSITION_NED(p) => incoming.state = self.on_local_position(p, now),
            MavMessage::SYS_STATUS(s) => self.on_sys_status(s),
            MavMessage::EXTENDED_SYS_STATE(e) => self.on_extended_state(e, now),
            MavMessage::COMMAND_ACK(ack) => self.on_ack(ack.command, ack.result, now),
            _ => {}
        }
        if incoming.state.is_some() {
            self.counters.states += 1;
        }
        incoming
    }

    fn on_heartbeat(&mut self, hb: &HEARTBEAT_DATA, component_id: u8, now: f64) {
        let Some(a) = self.autopilot.as_mut() else { return };
        if component_id != a.component_id {
            return; // a camera, a gimbal: same system, not the autopilot
        }
        a.last_heartbeat = now;
        a.armed = hb.base_mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
        a.custom_mode = hb.custom_mode;
        self.lost_reported = false;
        if self.control == Control::Flying && !(a.armed && a.in_offboard()) {
            self.control = Control::Idle;
            if a.armed {
                self.taken_over = true;
                self.events.push(Event::LeftOffboard { mode: a.mode_name() });
            } else if self.landed != Some(true) {
                // Disarmed under us (a kill switch, a failsafe): say so, or
                // the navigator would go on commanding a dead vehicle.
                self.events.push(Event::LeftOffboard { mode: "disarmed by the autopilot".into() });
            }
        }
    }

    fn vehicle_state(
        &mut self,
        stamp_s: f64,
        p_ned: Vec3,
        v_ned: Vec3,
        q_ned_from_frd: UnitQuaternion<f64>,
        omega_frd: Vec3,
    ) -> Option<VehicleState> {
        let p = self.frame.p_world_from_ned(p_ned);
        let v = self.frame.v_world_from_ned(v_ned);
        let q = self.frame.q_world_from_body(&q_ned_from_frd);
        let w = flu_from_frd_vec(omega_frd);
        if !(p.iter().chain(v.iter()).chain(w.iter()).all(|x| x.is_finite()) && stamp_s.is_finite())
        {
            self.counters.unsupported_frames += 1;
            return None;
        }
        let armed = self.autopilot.as_ref().is_some_and(|a| a.armed);
        let state = VehicleState {
            seq: self.seq,
            stamp_s,
            p_world: p.into(),
            v_world: v.into(),
            q_world_from_body: wxyz(&q),
            omega_body: w.into(),
            armed,
            landed: self.landed.unwrap_or(!armed),
            offboard_loss: armed && self.taken_over,
            battery: self.battery,
        };
        self.seq += 1;
        Some(state)
    }

    fn on_odometry(&mut self, o: &ODOMETRY_DATA, now: f64) -> Option<VehicleState> {
        if !matches!(o.frame_id, MavFrame::MAV_FRAME_LOCAL_NED | MavFrame::MAV_FRAME_LOCAL_FRD) {
            self.counters.unsupported_frames += 1;
            return None;
        }
        let Some(q) = from_wxyz(o.q.map(f64::from)) else {
            self.counters.unsupported_frames += 1;
            return None;
        };
        let raw_v = Vec3::new(o.vx.into(), o.vy.into(), o.vz.into());
        let v_ned = match o.child_frame_id {
            // Older PX4: velocity in the body frame.
            MavFrame::MAV_FRAME_BODY_FRD => q * raw_v,
            MavFrame::MAV_FRAME_LOCAL_NED | MavFrame::MAV_FRAME_LOCAL_FRD => raw_v,
            _ => {
                // A velocity frame we cannot place: refused, not guessed.
                self.counters.unsupported_frames += 1;
                return None;
            }
        };
        self.last_odometry = Some(now);
        let p = Vec3::new(o.x.into(), o.y.into(), o.z.into());
        let w = Vec3::new(o.rollspeed.into(), o.pitchspeed.into(), o.yawspeed.into());
        self.vehicle_state(o.time_usec as f64 * 1e-6, p, v_ned, q, w)
    }

    fn odometry_missing(&self, now: f64) -> bool {
        self.last_odometry.is_none_or(|t| now - t > self.params.odometry_timeout_s)
    }

    fn on_attitude(&mut self, a: &ATTITUDE_QUATERNION_DATA) {
        if let Some(q) = from_wxyz([a.q1, a.q2, a.q3, a.q4].map(f64::from)) {
            let w = Vec3::new(a.rollspeed.into(), a.pitchspeed.into(), a.yawspeed.into());
            self.attitude = Some((q, w));
        }
    }

    fn on_local_position(&mut self, p: &LOCAL_POSITION_NED_DATA, now: f64) -> Option<VehicleState> {
        if !self.odometry_missing(now) {
            return None;
        }
        let (q, w) = self.attitude?;
        let pos = Vec3::new(p.x.into(), p.y.into(), p.z.into());
        let vel = Vec3::new(p.vx.into(), p.vy.into(), p.vz.into());
        self.vehicle_state(f64::from(p.time_boot_ms) * 1e-3, pos, vel, q, w)
    }

    fn on_sys_status(&mut self, s: &SYS_STATUS_DATA) {
        if s.battery_remaining >= 0 {
            self.battery = f64::from(s.battery_remaining) / 100.0;
        }
    }

    fn on_extended_state(&mut self, e: &EXTENDED_SYS_STATE_DATA, now: f64) {
        self.landed = match e.landed_state {
            MavLandedState::MAV_LANDED_STATE_ON_GROUND => Some(true),
            MavLandedState::MAV_LANDED_STATE_UNDEFINED => None,
            _ => Some(false),
        };
        if self.disarm_when_landed && self.landed != Some(false) && self.pending.is_none() {
            self.disarm_when_landed = false;
            self.send_command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, [0.0; 7], "disarm", now);
        }
    }

    /// Lockstep with nothing to command: a TIMESYNC request whose `ts1`
    /// (ns) carries the state's time, which a lockstep simulator takes as
    /// the answer; an autopilot just answers it, and no set-point streams.
    pub fn idle_answer(&self, stamp_s: f64) -> MavMessage {
        let (target_system, target_component) = self.target();
        MavMessage::TIMESYNC(TIMESYNC_DATA {
            tc1: 0,
            ts1: (stamp_s.max(0.0) * 1e3).round() as i64 * 1_000_000,
            target_system,
            target_component,
        })
    }

    /// The set-point as SET_ATTITUDE_TARGET; `time_boot_ms` echoes the
    /// state it answers (lockstep).
    pub fn setpoint(&mut self, sp: &AttitudeThrust) -> MavMessage {
        self.counters.setpoints += 1;
        self.stream = match self.stream {
            Some((first, last)) if sp.stamp_s - last <= 0.5 && sp.stamp_s >= last => {
                Some((first, sp.stamp_s))
            }
            _ => Some((sp.stamp_s, sp.stamp_s)),
        };
        let q = from_wxyz(sp.q_world_from_body).unwrap_or_else(UnitQuaternion::identity);
        let q = self.frame.q_ned_from_frd(&q);
        let [w, x, y, z] = wxyz(&q);
        let (target_system, target_component) = self.target();
        MavMessage::SET_ATTITUDE_TARGET(SET_ATTITUDE_TARGET_DATA {
            time_boot_ms: (sp.stamp_s.max(0.0) * 1e3).round() as u32,
            q: [w as f32, x as f32, y as f32, z as f32],
            body_roll_rate: 0.0,
            body_pitch_rate: 0.0,
            body_yaw_rate: 0.0,
            thrust: sp.thrust.clamp(0.0, 1.0) as f32,
            target_system,
            target_component,
            type_mask: AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
                | AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
                | AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE,
            thrust_body: [0.0; 3],
        })
    }

    fn target(&self) -> (u8, u8) {
        self.autopilot
            .as_ref()
            .map_or((self.params.target_system, self.params.target_component), |a| {
                (a.system_id, a.component_id)
            })
    }

    fn command_long(&self, command: MavCmd, params: [f32; 7]) -> MavMessage {
        let (target_system, target_component) = self.target();
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: params[0],
            param2: params[1],
            param3: params[2],
            param4: params[3],
            param5: params[4],
            param6: params[5],
            param7: params[6],
            command,
            target_system,
            target_component,
            confirmation: 0,
        })
    }

    fn send_command(&mut self, command: MavCmd, params: [f32; 7], what: &'static str, now: f64) {
        let message = self.command_long(command, params);
        self.outbox.push(message.clone());
        self.counters.commands_sent += 1;
        self.pending =
            Some(Pending { command, message, what, sent_at: now, tries: 1, in_progress: 0 });
    }

    fn request_intervals(&mut self, now: f64) {
        self.last_intervals = Some(now);
        self.interval_requests += 1;
        let rate = |hz: f64| (1e6 / hz) as f32;
        let mut requests = vec![
            (ODOMETRY_DATA::ID, rate(self.params.state_rate_hz)),
            (EXTENDED_SYS_STATE_DATA::ID, rate(5.0)),
            (SYS_STATUS_DATA::ID, rate(1.0)),
        ];
        if self.interval_requests > 1 {
            // Still no ODOMETRY after the first request: the fallback pair too.
            requests.push((LOCAL_POSITION_NED_DATA::ID, rate(self.params.state_rate_hz)));
            requests.push((ATTITUDE_QUATERNION_DATA::ID, rate(self.params.state_rate_hz)));
        }
        for (id, interval_us) in requests {
            let m = self.command_long(
                MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                [id as f32, interval_us, 0.0, 0.0, 0.0, 0.0, 0.0],
            );
            self.outbox.push(m);
        }
    }

    /// A vehicle command from the navigator.
    pub fn command(&mut self, cmd: VehicleCommand, now: f64) {
        match cmd {
            VehicleCommand::Arm => {
                self.disarm_when_landed = false;
                if self.control == Control::Idle {
                    self.control = Control::Wanted;
                    self.taken_over = false;
                }
            }
            VehicleCommand::Disarm if self.landed == Some(false) => {
                // The autopilot still sees the vehicle in the air: disarm
                // when it reports the ground (only a kill disarms in the air).
                self.control = Control::Idle;
                self.disarm_when_landed = true;
            }
            VehicleCommand::Disarm | VehicleCommand::Kill => {
                self.control = Control::Idle;
                self.disarm_when_landed = false;
                let p2 = if cmd == VehicleCommand::Kill { FORCE_DISARM } else { 0.0 };
                let what = if cmd == VehicleCommand::Kill { "kill" } else { "disarm" };
                self.send_command(
                    MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                    [0.0, p2, 0.0, 0.0, 0.0, 0.0, 0.0],
                    what,
                    now,
                );
            }
        }
    }

    fn on_ack(&mut self, command: MavCmd, result: MavResult, now: f64) {
        let Some(p) = &mut self.pending else { return };
        if p.command != command {
            return;
        }
        match result {
            MavResult::MAV_RESULT_ACCEPTED => {}
            MavResult::MAV_RESULT_IN_PROGRESS if p.in_progress < self.params.command_tries => {
                p.in_progress += 1;
                p.sent_at = now;
                return;
            }
            MavResult::MAV_RESULT_IN_PROGRESS => {
                let (what, n) = (p.what, p.in_progress + 1);
                self.pending = None;
                self.refuse(what, format!("still MAV_RESULT_IN_PROGRESS after {n} answers"));
                return;
            }
            refused => {
                let what = p.what;
                self.pending = None;
                self.refuse(what, format!("{refused:?}"));
                return;
            }
        }
        self.pending = None;
        match self.control {
            Control::ModeRequested => self.arm_or_control(now),
            Control::ArmRequested => self.control = Control::Flying,
            _ => {}
        }
    }

    fn refuse(&mut self, what: &'static str, result: String) {
        if matches!(self.control, Control::Wanted | Control::ModeRequested | Control::ArmRequested)
        {
            self.control = Control::Idle;
        }
        self.events.push(Event::Refused { action: what.to_string(), result });
    }

    fn arm_or_control(&mut self, now: f64) {
        let armed = self.autopilot.as_ref().is_some_and(|a| a.armed);
        if armed {
            self.control = Control::Flying;
        } else {
            self.control = Control::ArmRequested;
            self.send_command(
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                "arm",
                now,
            );
        }
    }

    /// Timers at `now`: our heartbeat, then [`Agent::poll_protocol`].
    pub fn poll(&mut self, now: f64) {
        self.poll_heartbeat(now);
        self.poll_protocol(now);
    }

    /// Our 1 Hz HEARTBEAT, due at `now`. The autopilot only learns from it
    /// that we are there, so in lockstep it may run on the wall clock.
    pub fn poll_heartbeat(&mut self, now: f64) {
        if self.last_heartbeat_sent.is_none_or(|t| now - t >= 1.0) {
            self.last_heartbeat_sent = Some(now);
            self.outbox.push(MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                custom_mode: 0,
                mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
                autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
                base_mode: MavModeFlag::empty(),
                system_status: MavState::MAV_STATE_ACTIVE,
                mavlink_version: 3,
            }));
        }
    }

    /// The timers that decide what the vehicle does, at `now`: interval
    /// requests, the arm-and-control sequence, acknowledgement timeouts, a
    /// lost autopilot. In lockstep `now` is the vehicle's clock (the last
    /// state's stamp), so they fire between the same two states on every run.
    pub fn poll_protocol(&mut self, now: f64) {
        let Some(a) = self.autopilot.clone() else { return };
        if now - a.last_heartbeat > self.params.heartbeat_lost_s {
            if !self.lost_reported {
                self.lost_reported = true;
                self.control = Control::Idle;
                self.pending = None;
                self.events.push(Event::Lost {
                    detail: format!(
                        "no HEARTBEAT from the autopilot (system {}) for {:.1} s",
                        a.system_id, self.params.heartbeat_lost_s
                    ),
                });
            }
            return;
        }
        if self.odometry_missing(now) && self.last_intervals.is_none_or(|t| now - t >= 5.0) {
            self.request_intervals(now);
        }
        if let Some(p) = &mut self.pending {
            if now - p.sent_at >= self.params.ack_timeout_s {
                if p.tries < self.params.command_tries {
                    p.tries += 1;
                    p.sent_at = now;
                    // A retransmission counts up `confirmation` (MAVLink's
                    // command protocol), so the autopilot can tell it apart.
                    if let MavMessage::COMMAND_LONG(c) = &mut p.message {
                        c.confirmation = c.confirmation.saturating_add(1);
                    }
                    self.outbox.push(p.message.clone());
                    self.counters.commands_sent += 1;
                } else {
                    let (what, tries) = (p.what, p.tries);
                    self.pending = None;
                    self.refuse(what, format!("no COMMAND_ACK after {tries} tries"));
                }
            }
            return;
        }
        if self.control == Control::Wanted {
            let streamed = self.stream.map_or(0.0, |(first, last)| last - first);
            if streamed < self.params.stream_before_offboard_s {
                return;
            }
            if a.in_offboard() {
                self.arm_or_control(now);
            } else {
                self.control = Control::ModeRequested;
                let main = match a.firmware {
                    Firmware::ArduPilot => px4::ARDUPILOT_GUIDED_NOGPS as f32,
                    _ => f32::from(px4::main::OFFBOARD),
                };
                let what = match a.firmware {
                    Firmware::ArduPilot => "GUIDED_NOGPS mode",
                    _ => "OFFBOARD mode",
                };
                let custom = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as f32;
                self.send_command(
                    MavCmd::MAV_CMD_DO_SET_MODE,
                    [custom, main, 0.0, 0.0, 0.0, 0.0, 0.0],
                    what,
                    now,
                );
            }
        }
    }
}

#[cfg(test)]
mod tests;
