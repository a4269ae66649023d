//! The whole simulated vehicle: rigid body + inner loop + mixer + rotors with
//! lag + battery +
//! wind + tracked obstacles + collision judge + the autopilot's own logic
//! (arm / disarm / kill, set-point validation, offboard-loss failsafe) + the
//! measured state (noise, latency delay line).
//!
//! Pure: time advances only through [`Simulator::advance`], which substeps at
//! the fixed internal step (1 ms by default); every random draw comes from
//! ChaCha8 streams seeded from the seed (gusts and measurement noise on
//! separate streams, so reading the state more or less often never changes
//! the flight). The per-step loop allocates nothing (contact events aside).
//!
//! Autopilot rules (PX4-like):
//! - starts disarmed on the ground; disarmed → motors stopped;
//! - `Arm` is accepted anywhere; `Disarm` only when landed (else rejected,
//!   nothing changes); `Kill` stops the motors at once, anywhere;
//! - a set-point with a non-finite or non-unit (|‖q‖ − 1| > 1e-3) quaternion,
//!   or a non-finite thrust or one outside [0, 1] is rejected and counted; the
//!   last valid one stays in force;
//! - armed with no valid set-point for 0.5 s (counted from the later of the
//!   last valid set-point and arming) → offboard loss: level attitude at the
//!   heading held when it began, vertical-velocity control to −0.5 m/s using
//!   the autopilot's own knowledge of mass and battery; flagged in the state,
//!   counted per event; touchdown (or being on the ground) in failsafe →
//!   disarm; a new valid set-point ends it.

use crate::attitude::AttitudeController;
pub use crate::commands::{
    CommandRejected, Setpoint, SetpointRejected, VehicleCommand, QUATERNION_NORM_TOLERANCE,
};
use crate::judge::{CollisionJudge, ContactEvent};
use crate::obstacles::ObstacleField;
use crate::params::SimParams;
use crate::rigid_body::{level_with_yaw, BodyWrench, RigidBodyModel, RigidBodyState};
use crate::thrust::{Battery, MotorLag};
use crate::wind::Wind;
use nalgebra::{Quaternion, UnitQuaternion};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rrtqx_common::geometry::{Obstacle, Vec3};
use rrtqx_common::map_edit::{self, Held};
use rrtqx_common::msg::MapEdit;
use rrtqx_common::scenario::Scenario;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// RNG stream numbers (one ChaCha key from the seed, one stream per use).
const STREAM_GUSTS: u64 = 1;
const STREAM_NOISE: u64 = 2;

/// One published vehicle state: measured (noisy), delayed by the latency.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct StateSample {
    /// Sim time at which this state was true (s); it is seen `latency` later.
    pub stamp_s: f64,
    pub p_world: Vec3,
    pub v_world: Vec3,
    pub q_world_from_body: UnitQuaternion<f64>,
    pub omega_body: Vec3,
    pub armed: bool,
    pub offboard_loss: bool,
    pub landed: bool,
    /// Fraction of full thrust the battery can give.
    pub battery_fraction: f64,
}

impl StateSample {
    /// The `vehicle/state` message of this sample, numbered `seq`.
    pub fn to_msg(&self, seq: u64) -> rrtqx_common::msg::VehicleState {
        let q = self.q_world_from_body.quaternion();
        rrtqx_common::msg::VehicleState {
            seq,
            stamp_s: self.stamp_s,
            p_world: self.p_world.into(),
            v_world: self.v_world.into(),
            q_world_from_body: [q.w, q.i, q.j, q.k],
            omega_body: self.omega_body.into(),
            armed: self.armed,
            landed: self.landed,
            offboard_loss: self.offboard_loss,
            battery: self.battery_fraction,
        }
    }
}

/// The run's figures, as written by `--summary-json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub collisions: u64,
    pub boundary_violations: u64,
    pub min_clearance_m: f64,
    pub sim_time_s: f64,
    pub setpoints_received: u64,
    pub setpoints_rejected: u64,
    pub offboard_loss_events: u64,
}

#[derive(Clone, Copy, Debug)]
struct Snapshot {
    t_s: f64,
    body: RigidBodyState,
    armed: bool,
    offboard_loss: bool,
    landed: bool,
    battery_fraction: f64,
}

/// The simulated quadrotor.
#[derive(Clone)]
pub struct Simulator {
    /// Ids of the obstacles an operator's edit put in the world: theirs to
    /// edit even when they move (the tracked ones are the scenario's).
    operator_ids: Vec<String>,
    params: SimParams,
    model: RigidBodyModel,
    state: RigidBodyState,
    motors: MotorLag,
    attitude: AttitudeController,
    battery: Battery,
    wind: Wind,
    field: ObstacleField,
    judge: CollisionJudge,
    noise_rng: ChaCha8Rng,
    history: VecDeque<Snapshot>,
    history_len: usize,
    steps: u64,
    target_time_s: f64,
    armed: bool,
    landed: bool,
    offboard_loss: bool,
    armed_at_s: f64,
    last_valid_setpoint_s: f64,
    setpoint: Setpoint,
    failsafe_yaw: f64,
    command: BodyWrench,
    setpoints_received: u64,
    setpoints_rejected: u64,
    offboard_loss_events: u64,
}

impl Simulator {
    /// The scenario's vehicle, disarmed on the ground at its start.
    pub fn from_scenario(scenario: &Scenario, seed: u64) -> Simulator {
        Self::with_params(scenario, SimParams::from_scenario(scenario), seed)
    }

    /// The scenario's arena and obstacles with explicit parameters. The
    /// internal step is kept within [10 µs, 2 ms] (≥ 500 Hz); the latency is
    /// rounded to whole internal steps. A start above the ground starts
    /// disarmed in the air (it falls): use [`place_airborne`](Self::place_airborne).
    pub fn with_params(scenario: &Scenario, mut params: SimParams, seed: u64) -> Simulator {
        params.physics_dt_s = if params.physics_dt_s.is_finite() {
            params.physics_dt_s.clamp(1e-5, 0.002)
        } else {
            0.001
        };
        let rng_for = |stream: u64| {
            let mut r = ChaCha8Rng::seed_from_u64(seed);
            r.set_stream(stream);
            r
        };
        let arena = scenario.arena();
        let field = ObstacleField::new(arena, scenario.obstacles.clone());
        let judge = CollisionJudge::new(
            params.vehicle.radius_m,
            arena,
            scenario.obstacles.len(),
            params.hard_landing_mps,
        );
        let h = params.physics_dt_s;
        let history_len = (params.sensing.latency_s / h).round() as usize + 1;
        let mut state = RigidBodyState::at_rest(scenario.start());
        let landed = state.p_world.z <= params.ground_z_m;
        if landed {
            state.rest_on_ground(params.ground_z_m);
        }
        let mut sim = Simulator {
            operator_ids: Vec::new(),
            model: RigidBodyModel::from_params(&params.vehicle),
            state,
            motors: MotorLag::new(params.vehicle.motor_tau_s),
            attitude: AttitudeController::new(params.vehicle.attitude),
            battery: Battery::new(params.battery),
            wind: Wind::new(params.wind, rng_for(STREAM_GUSTS)),
            field,
            judge,
            noise_rng: rng_for(STREAM_NOISE),
            history: VecDeque::with_capacity(history_len),
            history_len,
            steps: 0,
            target_time_s: 0.0,
            armed: false,
            landed,
            offboard_loss: false,
            armed_at_s: 0.0,
            last_valid_setpoint_s: f64::NEG_INFINITY,
            setpoint: Setpoint { q_des_world_from_body: level_with_yaw(0.0), thrust: 0.0 },
            failsafe_yaw: 0.0,
            command: BodyWrench::zero(),
            setpoints_received: 0,
            setpoints_rejected: 0,
            offboard_loss_events: 0,
            params,
        };
        sim.judge_now();
        sim.fill_history();
        sim
    }

    /// Sim time (s): a whole number of internal steps.
    pub fn time_s(&self) -> f64 {
        self.steps as f64 * self.params.physics_dt_s
    }

    /// The state publication period (s).
    pub fn state_period_s(&self) -> f64 {
        1.0 / self.params.sensing.state_rate_hz
    }

    pub fn params(&self) -> &SimParams {
        &self.params
    }

    /// Validate and take an attitude + thrust set-point: `q_des` is
    /// `world_from_body` (ENU world, FLU body) as `[w, i, j, k]`, `thrust` the
    /// normalised collective in [0, 1]. Every call counts as received; a
    /// rejected one also as rejected, and changes nothing. A valid one ends
    /// an offboard loss.
    pub fn apply_setpoint(
        &mut self,
        q_des: Quaternion<f64>,
        thrust: f64,
    ) -> Result<(), SetpointRejected> {
        self.setpoints_received += 1;
        match Setpoint::validate(q_des, thrust) {
            Ok(sp) => {
                self.setpoint = sp;
                self.last_valid_setpoint_s = self.time_s();
                self.offboard_loss = false;
                Ok(())
            }
            Err(e) => {
                self.setpoints_rejected += 1;
                Err(e)
            }
        }
    }

    /// Arm, disarm (on the ground only) or kill.
    pub fn command(&mut self, cmd: VehicleCommand) -> Result<(), CommandRejected> {
        match cmd {
            VehicleCommand::Arm => {
                if !self.armed {
                    self.armed = true;
                    self.armed_at_s = self.time_s();
                    self.attitude.reset();
                }
                Ok(())
            }
            VehicleCommand::Disarm => {
                if !self.landed {
                    return Err(CommandRejected::Airborne);
                }
                self.disarm_now();
                Ok(())
            }
            VehicleCommand::Kill => {
                self.disarm_now();
                Ok(())
            }
        }
    }

    fn disarm_now(&mut self) {
        self.armed = false;
        self.offboard_loss = false;
        self.motors.stop();
        self.command = BodyWrench::zero();
        self.attitude.reset();
    }

    /// Advance sim time by `dt_s` (internal fixed steps; a remainder shorter
    /// than a step carries over to the next call). Non-positive or
    /// non-finite `dt_s` does nothing.
    pub fn advance(&mut self, dt_s: f64) {
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return;
        }
        self.target_time_s += dt_s;
        let target_steps = (self.target_time_s / self.params.physics_dt_s + 1e-6).floor() as u64;
        while self.steps < target_steps {
            self.step();
        }
    }

    fn step(&mut self) {
        let h = self.params.physics_dt_s;
        let t = self.time_s();
        let weight = self.params.vehicle.weight_n();
        if self.armed && !self.offboard_loss {
            let since = t - self.last_valid_setpoint_s.max(self.armed_at_s);
            if since >= self.params.failsafe.offboard_timeout_s - 1e-9 {
                self.offboard_loss = true;
                self.offboard_loss_events += 1;
                self.failsafe_yaw = self.state.yaw();
            }
        }
        if self.armed && self.offboard_loss && self.landed {
            self.disarm_now();
        }
        self.field.step(h);
        self.wind.step(h);
        let battery = self.battery.fraction();
        self.command = if self.armed {
            let (q_des, throttle) = if self.offboard_loss {
                self.failsafe_setpoint(battery)
            } else {
                (self.setpoint.q_des_world_from_body, self.setpoint.thrust)
            };
            if self.landed {
                // PX4 keeps the integrators at zero on the ground.
                self.attitude.integral = Vec3::zeros();
            }
            let v = &self.params.vehicle;
            let torque = self.attitude.update(
                &self.state.q_world_from_body,
                &self.state.omega_body,
                &q_des,
                &v.inertia_kgm2,
                &v.torque_max_nm,
                h,
            );
            BodyWrench { thrust_n: v.thrust.force_n(throttle, battery), torque_body: torque }
        } else {
            BodyWrench::zero()
        };
        let mixer = self.params.vehicle.mixer;
        let rotor_max = self.params.vehicle.thrust.max_available_n(battery) / 4.0;
        let rotors = mixer.mix(&self.command, rotor_max);
        let out = mixer.wrench(&self.motors.update(&rotors, h));
        if self.landed && out.thrust_n * self.state.body_z_world().z > weight {
            self.landed = false;
        }
        let t_next = (self.steps + 1) as f64 * h;
        if !self.landed {
            let wind = self.wind.velocity_world();
            let next = self.model.rk4_step(&self.state, &out, &wind, h);
            let ground = self.params.ground_z_m;
            if next.p_world.z < ground {
                self.state = next;
                let v_impact = self.state.v_world;
                self.state.rest_on_ground(ground);
                self.landed = true;
                self.attitude.reset();
                self.judge.touchdown(t_next, &self.state.p_world, &v_impact);
                if self.offboard_loss {
                    self.disarm_now();
                }
            } else {
                self.state = next;
            }
        }
        if self.armed {
            self.battery.drain(h);
        }
        self.steps += 1;
        self.judge_now();
        self.record();
    }

    /// Level at the held heading, vertical speed to the descent rate.
    fn failsafe_setpoint(&self, battery: f64) -> (UnitQuaternion<f64>, f64) {
        let v = &self.params.vehicle;
        let fs = &self.params.failsafe;
        let a_z = v.gravity_mps2 + fs.vz_gain * (fs.descent_rate_mps - self.state.v_world.z);
        let tilt_cos = self.state.body_z_world().z.max(0.5);
        let force = v.mass_kg * a_z.max(0.0) / tilt_cos;
        (level_with_yaw(self.failsafe_yaw), v.thrust.throttle_for_force(force, battery))
    }

    fn judge_now(&mut self) {
        let t = self.time_s();
        self.judge.observe(t, &self.state.p_world, &self.state.v_world, !self.landed, &self.field);
    }

    fn record(&mut self) {
        if self.history.len() == self.history_len {
            self.history.pop_front();
        }
        let snap = self.snapshot();
        self.history.push_back(snap);
    }

    fn snapshot(&self) -> Snapshot {
        Snapshot {
            t_s: self.time_s(),
            body: self.state,
            armed: self.armed,
            offboard_loss: self.offboard_loss,
            landed: self.landed,
            battery_fraction: self.battery.fraction(),
        }
    }

    /// Fill the delay line with the current state, as if it had been so for
    /// the whole latency: the published stamps are always `t − latency`
    /// (negative at start-up: the vehicle stood there before t = 0).
    fn fill_history(&mut self) {
        self.history.clear();
        let h = self.params.physics_dt_s;
        let now = self.time_s();
        for i in (0..self.history_len).rev() {
            self.history.push_back(Snapshot { t_s: now - i as f64 * h, ..self.snapshot() });
        }
    }

    fn noise(&mut self, std: f64) -> Vec3 {
        if std > 0.0 {
            let rng = &mut self.noise_rng;
            Vec3::from_fn(|_, _| std * rng.sample::<f64, _>(StandardNormal))
        } else {
            Vec3::zeros()
        }
    }

    /// The state as the flight stack sees it: `latency` old, with position
    /// and velocity noise.
    pub fn measured_state(&mut self) -> StateSample {
        // The delay line is never empty; the fallback is only for form.
        let snap = self.history.front().copied().unwrap_or_else(|| self.snapshot());
        let dp = self.noise(self.params.sensing.position_noise_m);
        let dv = self.noise(self.params.sensing.velocity_noise_mps);
        StateSample {
            stamp_s: snap.t_s,
            p_world: snap.body.p_world + dp,
            v_world: snap.body.v_world + dv,
            q_world_from_body: snap.body.q_world_from_body,
            omega_body: snap.body.omega_body,
            armed: snap.armed,
            offboard_loss: snap.offboard_loss,
            landed: snap.landed,
            battery_fraction: snap.battery_fraction,
        }
    }

    /// The exact state now.
    pub fn true_state(&self) -> &RigidBodyState {
        &self.state
    }

    /// Current pose and velocity of the moving obstacles.
    pub fn tracked_obstacles(&self) -> Vec<Obstacle> {
        self.field.tracked()
    }

    /// The true world changed (a scripted map edit that is real, e.g. an
    /// obstacle dropped into the arena): add `obstacle`, or replace the one
    /// with its id. A replaced obstacle keeps its contact state, so moving
    /// it onto the vehicle while already touching is not a second event.
    pub fn upsert_obstacle(&mut self, obstacle: Obstacle) {
        let (_, new) = self.field.upsert(obstacle);
        if new {
            self.judge.obstacle_added();
        }
    }

    /// Remove the true obstacle `id`; false if there is none.
    pub fn remove_obstacle(&mut self, id: &str) -> bool {
        match self.field.remove(id) {
            Some(i) => {
                self.judge.obstacle_removed(i);
                true
            }
            None => false,
        }
    }

    /// An operator's map edit changes the simulated world's truth (a box
    /// dropped in the simulation is really there for the judge), by the rule
    /// air's map applies ([`rrtqx_common::map_edit`]): what air refuses the
    /// world refuses too, with the same reason. A clear or a snapshot is
    /// the map's business only (the world has no operator layer to clear).
    pub fn apply_map_edit(&mut self, edit: &MapEdit) -> Result<(), String> {
        let held = |id: &str| match self.field.obstacles().iter().find(|o| o.id == id) {
            None => Held::Nothing,
            Some(o) if o.is_moving() && !self.operator_ids.iter().any(|i| i == id) => Held::Tracked,
            Some(_) => Held::Editable,
        };
        if let Some(why) = map_edit::refusal(edit, &self.field.arena, &held) {
            return Err(why);
        }
        match edit {
            MapEdit::Upsert(o) => {
                if !self.field.obstacles().iter().any(|f| f.id == o.id) {
                    self.operator_ids.push(o.id.clone());
                }
                self.upsert_obstacle(o.clone())
            }
            MapEdit::Remove { id } => {
                self.remove_obstacle(id);
                self.operator_ids.retain(|i| i != id);
            }
            MapEdit::Clear | MapEdit::Snapshot(_) => {
                return Err("clear and snapshot edits are not applied to the simulated world".into())
            }
        }
        Ok(())
    }

    /// Every true obstacle, current poses.
    pub fn obstacles(&self) -> &[Obstacle] {
        self.field.obstacles()
    }

    pub fn summary(&self) -> Summary {
        Summary {
            collisions: self.judge.collisions(),
            boundary_violations: self.judge.boundary_violations(),
            min_clearance_m: self.min_clearance_m(),
            sim_time_s: self.time_s(),
            setpoints_received: self.setpoints_received,
            setpoints_rejected: self.setpoints_rejected,
            offboard_loss_events: self.offboard_loss_events,
        }
    }

    /// Least airborne clearance of the vehicle sphere to a true obstacle; with
    /// no obstacles, to the walls and ceiling; never airborne, the clearance
    /// where it stands. Always finite.
    pub fn min_clearance_m(&self) -> f64 {
        let j = &self.judge;
        let obstacles = j.min_obstacle_clearance_m();
        if obstacles.is_finite() {
            return obstacles;
        }
        let here = j.obstacle_clearance(&self.state.p_world, &self.field);
        if here.is_finite() {
            return here;
        }
        let boundary = j.min_boundary_clearance_m();
        if boundary.is_finite() {
            return boundary;
        }
        j.face_clearances(&self.state.p_world).into_iter().fold(f64::INFINITY, f64::min)
    }

    /// Every contact event so far.
    pub fn contacts(&self) -> &[ContactEvent] {
        self.judge.contacts()
    }

    pub fn judge(&self) -> &CollisionJudge {
        &self.judge
    }

    /// Throttle that hovers the vehicle at the current battery.
    pub fn hover_throttle(&self) -> f64 {
        let v = &self.params.vehicle;
        v.thrust.throttle_for_force(v.weight_n(), self.battery.fraction())
    }

    /// Largest collective force available now (N).
    pub fn max_thrust_n(&self) -> f64 {
        self.params.vehicle.thrust.max_available_n(self.battery.fraction())
    }

    pub fn battery_fraction(&self) -> f64 {
        self.battery.fraction()
    }
    pub fn is_armed(&self) -> bool {
        self.armed
    }
    pub fn is_landed(&self) -> bool {
        self.landed
    }
    pub fn in_offboard_loss(&self) -> bool {
        self.offboard_loss
    }
    /// The set-point in force.
    pub fn setpoint(&self) -> Setpoint {
        self.setpoint
    }
    /// What the rotors produce now: collective thrust and body torques.
    pub fn motor_output(&self) -> BodyWrench {
        self.params.vehicle.mixer.wrench(&self.motors.rotor_forces_n)
    }

    /// Each rotor's force now (N), in the mixer's order.
    pub fn rotor_forces_n(&self) -> [f64; 4] {
        self.motors.rotor_forces_n
    }
    /// Wind felt now (m/s, world).
    pub fn wind_world(&self) -> Vec3 {
        self.wind.velocity_world()
    }

    /// Put the body in `state` (tests, scripted starts); on or below the
    /// ground it rests there. Motors, arming and set-point are unchanged.
    pub fn set_true_state(&mut self, state: RigidBodyState) {
        self.state = state;
        self.landed = self.state.p_world.z <= self.params.ground_z_m;
        if self.landed {
            self.state.rest_on_ground(self.params.ground_z_m);
        }
        self.attitude.reset();
        self.fill_history();
    }

    /// Start airborne: body in `state`, armed, holding its attitude at the
    /// thrust whose vertical component carries the weight, motors already
    /// spinning at it, the set-point fresh.
    pub fn place_airborne(&mut self, state: RigidBodyState) {
        self.set_true_state(state);
        self.armed = true;
        self.armed_at_s = self.time_s();
        let v = &self.params.vehicle;
        let cos = self.state.body_z_world().z.max(0.1);
        let force = v.weight_n() / cos;
        let throttle = v.thrust.throttle_for_force(force, self.battery.fraction());
        self.setpoint =
            Setpoint { q_des_world_from_body: state.q_world_from_body, thrust: throttle };
        self.last_valid_setpoint_s = self.time_s();
        self.offboard_loss = false;
        let thrust_n = v.thrust.force_n(throttle, self.battery.fraction());
        let rotor_max = v.thrust.max_available_n(self.battery.fraction()) / 4.0;
        let rotors = v.mixer.mix(&BodyWrench { thrust_n, torque_body: Vec3::zeros() }, rotor_max);
        self.motors.prime(rotors);
    }
}
