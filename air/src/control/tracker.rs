//! The full per-update pipeline: x̄ from the state estimate and the reference,
//! the Q-learning actor-critic, the horizontal disturbance estimate, the
//! tilt/thrust limits, the Mellinger conversion and the thrust map, plus a
//! status value for telemetry.
//!
//! u = u_learner − d̂: the learner solves the seed's problem on the
//! compensated plant (a double integrator again), the disturbance observer
//! ([`super::disturbance`]) removes the steady forces it has no term for.
//!
//! Pure: time and state are arguments; no threads, clocks or I/O; no heap
//! allocation per update.

use super::disturbance::DisturbanceObserver;
use super::guidance::guided_error;
use super::mellinger::mellinger;
use super::params::{LimitParams, ParamError, TrackerParams};
use super::qlearning::{QLearner, StepGate, XBar};
use super::thrust::ThrustMap;
use nalgebra::{UnitQuaternion, Vector3};
use rrtqx_common::geometry::Vec3;

/// The vehicle state the tracker needs (world ENU).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateEstimate {
    pub p_world: Vec3,
    pub v_world: Vec3,
    pub q_world_from_body: UnitQuaternion<f64>,
}

/// The set-point for the autopilot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeThrustCmd {
    pub q_des_world_from_body: UnitQuaternion<f64>,
    /// Normalised collective thrust in [0, 1].
    pub thrust_normalised: f64,
}

/// The tracked reference x_r = [p_r; v_r].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reference {
    pub p_world: Vec3,
    pub v_world: Vec3,
}

/// What the reference is for (the navigator's mode, as the tracker needs it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TrackingMode {
    /// A segment towards a waypoint (takeoff, navigate-to-pose): learning
    /// and probing above the minimum altitude.
    #[default]
    Segment,
    /// Position hold (loiter, blocked): the receding-horizon law, learning
    /// and probing paused.
    Hold,
    /// Landing: the segment law, no learning, no probing (the ground is near).
    Land,
}

/// Telemetry of one update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerStatus {
    pub t: f64,
    /// τ = (t − t_k)/T on the current horizon.
    pub tau: f64,
    pub q_hat: f64,
    pub xbar: XBar,
    /// The learner's applied u (mass-normalised force minus gravity, world),
    /// the input of the problem it solves: the commanded force minus
    /// gravity plus the disturbance estimate.
    pub u_world: Vec3,
    /// The probing in u at this update.
    pub probe_world: Vec3,
    /// The horizontal disturbance estimate d̂ (m/s²).
    pub disturbance_world: Vec3,
    pub f_des_world: Vec3,
    pub e_c1: f64,
    pub e_c2: f64,
    pub e_a: Vec3,
    /// The supervisor tripped the fallback to the initial law.
    pub fallback: bool,
    /// Learning is running at this update (every gate open).
    pub learning: bool,
    /// An IRL interval completed and the weights were stepped.
    pub learned: bool,
    pub new_horizon: bool,
    /// The receding-horizon hold law flew.
    pub hold: bool,
    /// The force limits changed the policy's output.
    pub saturated: bool,
    /// The state estimate was not finite: a level, hover-thrust command was sent.
    pub invalid_input: bool,
    /// Collective mass-normalised thrust c (m/s²).
    pub c: f64,
    pub hover_throttle: f64,
}

/// The tracker. Plain data.
#[derive(Debug, Clone)]
pub struct Tracker {
    params: TrackerParams,
    learner: QLearner,
    thrust: ThrustMap,
    disturbance: DisturbanceObserver,
    reference: Option<Reference>,
    /// Start of the edge flown to the reference ([`super::guidance`]).
    line_from: Option<Vec3>,
    /// The look-ahead (and so the speed) as a fraction of the configured one.
    speed_scale: f64,
    mode: TrackingMode,
    last_t: Option<f64>,
    /// The collective c and the disturbance estimate of the last command.
    last_command: Option<(f64, Vec3)>,
}

impl Tracker {
    pub fn new(params: TrackerParams) -> Result<Self, ParamError> {
        params.validate()?;
        Ok(Self {
            learner: QLearner::new(&params.learning)?,
            thrust: ThrustMap::new(&params.thrust, params.gravity),
            disturbance: DisturbanceObserver::new(&params.disturbance),
            params,
            reference: None,
            line_from: None,
            speed_scale: 1.0,
            mode: TrackingMode::Segment,
            last_t: None,
            last_command: None,
        })
    }

    pub fn params(&self) -> &TrackerParams {
        &self.params
    }

    pub fn learner(&self) -> &QLearner {
        &self.learner
    }

    pub fn learner_mut(&mut self) -> &mut QLearner {
        &mut self.learner
    }

    pub fn reference(&self) -> Option<Reference> {
        self.reference
    }

    pub fn mode(&self) -> TrackingMode {
        self.mode
    }

    /// What the reference is for; takes effect at the next update.
    pub fn set_mode(&mut self, mode: TrackingMode) {
        self.mode = mode;
    }

    /// Whether the vehicle is armed (its motors run); the hover estimate's
    /// ground ramp waits for it. True until told otherwise.
    pub fn set_armed(&mut self, armed: bool) {
        self.thrust.set_motors_running(armed);
    }

    /// The horizontal disturbance estimate (m/s²).
    pub fn disturbance(&self) -> Vec3 {
        self.disturbance.estimate()
    }

    /// The edge to the reference starts at `from` (None: fly straight to
    /// the reference); see [`super::guidance`]. Takes effect at the next update.
    pub fn set_line_from(&mut self, from: Option<Vec3>) {
        self.line_from = from;
    }

    /// Fly at this fraction (0, 1] of the configured speed: the look-ahead
    /// `limits.max_position_error_m`, which bounds the speed near
    /// k_p L / k_d, is scaled by it. Takes effect at the next update.
    pub fn set_speed_scale(&mut self, scale: f64) {
        if scale.is_finite() && scale > 0.0 {
            self.speed_scale = scale.min(1.0);
        }
    }

    /// The fraction of the configured speed flown at.
    pub fn speed_scale(&self) -> f64 {
        self.speed_scale
    }

    /// A new waypoint (zero reference velocity): start a new horizon at
    /// `t_now`. The learned weights carry over (Algorithm 1 restarts only the
    /// horizon clock t_k: the problem in x̄ is the same at every waypoint).
    pub fn set_reference(&mut self, p_ref_world: Vec3, t_now: f64) {
        self.set_reference_state(p_ref_world, Vec3::zeros(), t_now);
    }

    /// A new reference with a velocity; the weights carry over.
    pub fn set_reference_state(&mut self, p_ref_world: Vec3, v_ref_world: Vec3, t_now: f64) {
        self.reference = Some(Reference { p_world: p_ref_world, v_world: v_ref_world });
        self.learner.new_segment(t_now);
    }

    /// Hold a position (a reference with zero velocity, hold mode; the new
    /// horizon is a hold's, not a segment's: it does not learn).
    pub fn hold(&mut self, p_world: Vec3, t_now: f64) {
        self.mode = TrackingMode::Hold;
        self.line_from = None;
        self.reference = Some(Reference { p_world, v_world: Vec3::zeros() });
        self.learner.new_horizon(t_now);
    }

    /// Forget the flight: horizon, reference, hover-thrust and disturbance
    /// estimates. The learned weights stay (they are the vehicle's, not the
    /// flight's). The next update holds the position it sees.
    pub fn reset(&mut self) {
        self.learner.restart();
        self.thrust.reset();
        self.disturbance.reset();
        self.reference = None;
        self.line_from = None;
        self.last_t = None;
        self.last_command = None;
    }

    /// One update on a new state estimate.
    pub fn update(
        &mut self,
        t_now: f64,
        state: &StateEstimate,
    ) -> (AttitudeThrustCmd, TrackerStatus) {
        let g = self.params.gravity;
        let finite = t_now.is_finite()
            && state.p_world.iter().all(|v| v.is_finite())
            && state.v_world.iter().all(|v| v.is_finite())
            && state.q_world_from_body.coords.iter().all(|v| v.is_finite());
        // A state estimate whose quaternion is far from unit norm is garbage;
        // a slightly denormalised one is renormalised.
        let q_norm = state.q_world_from_body.coords.norm();
        if !finite || !(0.5..2.0).contains(&q_norm) {
            return self.invalid_update(t_now);
        }
        let state = &StateEstimate {
            q_world_from_body: UnitQuaternion::new_normalize(*state.q_world_from_body.quaternion()),
            ..*state
        };
        if self.reference.is_none() {
            self.hold(state.p_world, t_now);
        }
        let reference =
            self.reference.unwrap_or(Reference { p_world: state.p_world, v_world: Vec3::zeros() });
        let dt = self.last_t.map_or(0.0, |t| t_now - t);
        let dt_ok = dt > 0.0 && dt < self.params.learning.max_dt_s;
        self.last_t = Some(t_now);

        let z_b = state.q_world_from_body * Vector3::z();
        self.thrust.observe(dt, state.v_world.z, z_b.z, state.p_world.z, dt_ok);
        self.disturbance.observe(dt, &state.v_world, state.p_world.z, dt_ok);
        let d_hat = self.disturbance.estimate();

        let mut xbar = XBar::zeros();
        let e_world = guided_error(
            &state.p_world,
            self.line_from.as_ref(),
            &reference.p_world,
            self.params.limits.max_position_error_m * self.speed_scale,
        );
        xbar.fixed_rows_mut::<3>(0).copy_from(&e_world);
        xbar.fixed_rows_mut::<3>(3).copy_from(&(state.v_world - reference.v_world));

        let limits = self.params.limits;
        // The learner's model is the double integrator in x̄, which holds only
        // while the law flies the waypoint's own error: on the look-ahead
        // point of a long edge, or with the error capped, the aim moves with
        // the vehicle (ė_p ≠ e_v), and such intervals bias the critic (with
        // the whitened actor the lab's chained cost rose flight after flight,
        // 1.15–2.1 × the PD law's by the fifth). Neither learning nor probing
        // runs there.
        let on_waypoint = (e_world - (state.p_world - reference.p_world)).norm() <= 1e-9;
        let learnable = state.p_world.z > self.params.learning.min_altitude_m && on_waypoint;
        let gate = match self.mode {
            TrackingMode::Segment => StepGate { learn: learnable, probe: learnable, hold: false },
            TrackingMode::Hold => StepGate { learn: learnable, probe: false, hold: true },
            TrackingMode::Land => StepGate { learn: false, probe: false, hold: false },
        };
        let mut saturated = false;
        let gz = Vector3::z() * g;
        if let (Some((c, d)), true) = (self.last_command, dt_ok) {
            // the specific force that acted since the last update: the
            // commanded collective along the measured body axis
            self.learner.set_realised_input(z_b * c - gz + d);
        }
        let step = self.learner.step(t_now, &xbar, gate, |u| {
            let f_raw = u - d_hat + gz;
            let f = limit_force(&f_raw, &gz, &limits);
            saturated = (f - f_raw).norm() > 1e-9;
            f - gz + d_hat
        });
        let f_des = step.u - d_hat + gz;
        let mel = mellinger(&f_des, self.params.yaw_rad, &state.q_world_from_body);
        self.disturbance.command(mel.c, &z_b);
        self.last_command = Some((mel.c, d_hat));
        let thrust = self.thrust.map(mel.c);
        let cmd = AttitudeThrustCmd {
            q_des_world_from_body: mel.q_des_world_from_body,
            thrust_normalised: thrust,
        };
        let status = TrackerStatus {
            t: t_now,
            tau: step.tau,
            q_hat: step.q_hat,
            xbar,
            u_world: step.u,
            probe_world: step.probe,
            disturbance_world: d_hat,
            f_des_world: f_des,
            e_c1: step.e_c1,
            e_c2: step.e_c2,
            e_a: step.e_a,
            fallback: step.fallback,
            learning: step.learning,
            learned: step.learned,
            new_horizon: step.new_horizon,
            hold: step.hold,
            saturated,
            invalid_input: false,
            c: mel.c,
            hover_throttle: self.thrust.hover_throttle(),
        };
        (cmd, status)
    }

    fn invalid_update(&mut self, t_now: f64) -> (AttitudeThrustCmd, TrackerStatus) {
        self.thrust.reset_history();
        self.disturbance.reset_history();
        self.learner.restart();
        self.last_command = None;
        let g = self.params.gravity;
        let q = UnitQuaternion::from_euler_angles(
            0.0,
            0.0,
            if self.params.yaw_rad.is_finite() { self.params.yaw_rad } else { 0.0 },
        );
        let thrust = self.thrust.map(g);
        let cmd = AttitudeThrustCmd { q_des_world_from_body: q, thrust_normalised: thrust };
        let status = TrackerStatus {
            t: if t_now.is_finite() { t_now } else { 0.0 },
            tau: 0.0,
            q_hat: 0.0,
            xbar: XBar::zeros(),
            u_world: Vec3::zeros(),
            probe_world: Vec3::zeros(),
            disturbance_world: self.disturbance.estimate(),
            f_des_world: Vector3::z() * g,
            e_c1: 0.0,
            e_c2: 0.0,
            e_a: Vec3::zeros(),
            fallback: self.learner.fallback(),
            learning: false,
            learned: false,
            new_horizon: false,
            hold: false,
            saturated: false,
            invalid_input: true,
            c: g,
            hover_throttle: self.thrust.hover_throttle(),
        };
        (cmd, status)
    }
}

/// Bound f_des (world, m/s², gravity included) to f_z ≥ min_accel_z,
/// tilt ≤ max_tilt and ‖f‖ ≤ max_accel by shortening the commanded
/// acceleration `f − hover` along its own direction, so a saturated step
/// still accelerates along the line to the waypoint (clipping the
/// horizontal part alone bends the flight towards the vertical). Non-finite
/// → hover. `hover` must satisfy the bounds (validated parameters do).
pub fn limit_force(f: &Vec3, hover: &Vec3, limits: &LimitParams) -> Vec3 {
    if !f.iter().all(|v| v.is_finite()) {
        return Vec3::new(0.0, 0.0, limits.min_accel_z.max(1e-3));
    }
    let tan_tilt = limits.max_tilt_deg.to_radians().tan();
    let within = |f: &Vec3| {
        f.z >= limits.min_accel_z
            && f.xy().norm() <= f.z * tan_tilt + 1e-12
            && f.norm() <= limits.max_accel + 1e-12
    };
    if within(f) {
        return *f;
    }
    // f(s) = hover + s·a: each bound holds on an interval [0, s_max] of s
    // (the bounded set is convex and holds hover), so take the smallest.
    let a = f - hover;
    let mut s = 1.0_f64;
    if a.z < 0.0 {
        s = s.min((hover.z - limits.min_accel_z) / -a.z);
    }
    let tilt_rate = a.xy().norm() - tan_tilt * a.z;
    if tilt_rate > 0.0 {
        s = s.min((tan_tilt * hover.z - hover.xy().norm()).max(0.0) / tilt_rate);
    }
    let (aa, ha, hh) = (a.norm_squared(), hover.dot(&a), hover.norm_squared());
    let m2 = limits.max_accel * limits.max_accel;
    if aa > 0.0 && hh + 2.0 * ha + aa > m2 {
        s = s.min((-ha + (ha * ha - aa * (hh - m2)).max(0.0).sqrt()) / aa);
    }
    hover + a * s.clamp(0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A saturated command keeps its direction from hover: the flight
    /// stays on the line to the waypoint.
    #[test]
    fn a_saturated_force_keeps_its_direction() {
        let limits = LimitParams::default();
        let hover = Vec3::new(0.0, 0.0, 9.81);
        let tan_tilt = limits.max_tilt_deg.to_radians().tan();
        for a in [
            Vec3::new(8.0, 6.0, 6.0),
            Vec3::new(-20.0, 3.0, -2.0),
            Vec3::new(0.0, 1.0, -30.0),
            Vec3::new(1.0, 0.0, 40.0),
        ] {
            let f = limit_force(&(hover + a), &hover, &limits);
            let got = f - hover;
            assert!(got.cross(&a).norm() < 1e-9 * a.norm() * got.norm().max(1.0), "{a} -> {got}");
            assert!(got.dot(&a) > 0.0 && got.norm() < a.norm(), "{a} -> {got}");
            assert!(f.z >= limits.min_accel_z - 1e-9, "{f}");
            assert!(f.xy().norm() <= f.z * tan_tilt + 1e-9, "{f}");
            assert!(f.norm() <= limits.max_accel + 1e-9, "{f}");
            // the largest such: a little more breaks a bound
            let more = hover + got * 1.001;
            let broken = more.z < limits.min_accel_z
                || more.xy().norm() > more.z * tan_tilt
                || more.norm() > limits.max_accel;
            assert!(broken, "{a}: not the largest");
        }
        let inside = hover + Vec3::new(1.0, -1.0, 0.5);
        assert_eq!(limit_force(&inside, &hover, &limits), inside);
    }

    /// Flown on a point mass (v̇ = f_des − g), a vehicle starting 0.3 m off
    /// a 10 m edge comes back onto it with the edge's start given, and
    /// heads straight for the waypoint (0.15 m off at mid-edge) without.
    /// A tracker without learning, flying to (10, 0, 1) from the edge's
    /// start (0, 0, 1) when `line`, with the speed `scale`.
    fn point_mass_tracker(line: bool, scale: f64) -> Tracker {
        let mut params = TrackerParams::default();
        params.learning.alpha_c = 0.0;
        params.learning.alpha_a = 0.0;
        let mut tr = Tracker::new(params).unwrap();
        tr.set_reference(Vec3::new(10.0, 0.0, 1.0), 0.0);
        tr.set_line_from(line.then_some(Vec3::new(0.0, 0.0, 1.0)));
        tr.set_speed_scale(scale);
        tr
    }

    /// Fly a point mass (v̇ = f_des − g) from `p` at rest to mid-edge
    /// (x = 5 m): its position and velocity there.
    fn fly_to_mid_edge(tr: &mut Tracker, mut p: Vec3) -> (Vec3, Vec3) {
        let mut v = Vec3::zeros();
        let dt = 0.008;
        for i in 0..20_000 {
            let q = UnitQuaternion::identity();
            let (_, st) = tr.update(
                i as f64 * dt,
                &StateEstimate { p_world: p, v_world: v, q_world_from_body: q },
            );
            v += (st.f_des_world - Vec3::z() * 9.81) * dt;
            p += v * dt;
            if p.x >= 5.0 {
                return (p, v);
            }
        }
        panic!("never reached mid-edge: {p}");
    }

    #[test]
    fn the_edge_pulls_a_vehicle_back_onto_its_line() {
        let fly = |line: bool| {
            let mut tr = point_mass_tracker(line, 1.0);
            fly_to_mid_edge(&mut tr, Vec3::new(0.0, 0.3, 1.0)).0.y.abs()
        };
        let (with, without) = (fly(true), fly(false));
        assert!(with < 0.03, "with the edge: {with} m off at mid-edge");
        assert!(without > 0.1, "without: {without} m");
    }

    /// The speed scale slows the flight along an edge: on the point mass,
    /// the cruise speed over a 10 m edge at half scale is about half.
    #[test]
    fn the_speed_scale_slows_the_cruise() {
        let cruise = |scale: f64| {
            let mut tr = point_mass_tracker(true, scale);
            fly_to_mid_edge(&mut tr, Vec3::new(0.0, 0.0, 1.0)).1.norm()
        };
        let (full, half) = (cruise(1.0), cruise(0.5));
        assert!(full > 0.3, "{full} m/s");
        assert!((half / full - 0.5).abs() < 0.1, "half scale: {half} vs {full} m/s");
    }

    /// The learner's double integrator holds on the waypoint's own error
    /// only: along a 10 m edge, where the law aims at the look-ahead point,
    /// nothing learns or probes; within the look-ahead of the waypoint both
    /// run (point mass, the default learning).
    #[test]
    fn learning_and_probing_run_on_the_waypoints_own_error_only() {
        let mut tr = Tracker::new(TrackerParams::default()).unwrap();
        tr.set_reference(Vec3::new(10.0, 0.0, 1.0), 0.0);
        tr.set_line_from(Some(Vec3::new(0.0, 0.0, 1.0)));
        let look_ahead = tr.params().limits.max_position_error_m;
        let (mut p, mut v) = (Vec3::new(0.0, 0.0, 1.0), Vec3::zeros());
        let (mut far, mut near) = ((0, 0), (0, 0));
        let dt = 0.008;
        for i in 0..3_000 {
            let state = StateEstimate {
                p_world: p,
                v_world: v,
                q_world_from_body: UnitQuaternion::identity(),
            };
            let (_, st) = tr.update(i as f64 * dt, &state);
            let active = usize::from(st.learning) + usize::from(st.probe_world != Vec3::zeros());
            let counts = if 10.0 - p.x > look_ahead + 0.05 { &mut far } else { &mut near };
            *counts = (counts.0 + 1, counts.1 + active);
            v += (st.f_des_world - Vec3::z() * 9.81) * dt;
            p += v * dt;
        }
        assert!(far.0 > 100 && far.1 == 0, "along the edge: {far:?}");
        assert!(near.0 > 100 && near.1 > 100, "near the waypoint: {near:?}");
    }

    /// Algorithm 1: a new waypoint restarts the horizon clock only; the
    /// learned weights carry over.
    #[test]
    fn weights_carry_over_to_the_next_waypoint() {
        let mut params = TrackerParams::default();
        params.learning.probing_amplitude = 1.0;
        params.learning.probing_fraction = 1.0;
        // the gradient critic moves within these 2.4 s; the least-squares
        // one (the default) waits for identified nodes, and carries over
        // the same way
        params.learning.critic_update = crate::control::params::CriticUpdate::Gradient;
        let mut tr = Tracker::new(params).unwrap();
        tr.set_reference(Vec3::new(1.0, 0.0, 1.5), 0.0);
        let state = |t: f64| StateEstimate {
            p_world: Vec3::new(0.5 * (1.3 * t).sin(), 0.0, 1.5),
            v_world: Vec3::new(0.65 * (1.3 * t).cos(), 0.0, 0.0),
            q_world_from_body: UnitQuaternion::identity(),
        };
        let mut t = 0.0;
        for _ in 0..300 {
            t += 0.008;
            tr.update(t, &state(t));
        }
        let wa = *tr.learner().actor_weights();
        let wc = tr.learner().critic_weights();
        assert!((wa[0] - tr.learner().initial_gain().transpose()).norm() > 1e-6, "it learned");
        tr.set_reference(Vec3::new(-1.0, 0.0, 1.5), t);
        assert_eq!(*tr.learner().actor_weights(), wa);
        assert_eq!(tr.learner().critic_weights(), wc);
        assert_eq!(tr.learner().horizon_start(), t);
        tr.reset();
        assert_eq!(*tr.learner().actor_weights(), wa, "a reset keeps the weights");
    }

    /// In hold the law is the actor's gain at τ = 0 whatever τ, and nothing
    /// learns.
    #[test]
    fn hold_flies_the_receding_horizon_law() {
        let mut tr = Tracker::new(TrackerParams::default()).unwrap();
        // an actor whose gain at τ = 0 is half the PD law's
        let wc = tr.learner().critic_weights();
        let mut wa = *tr.learner().actor_weights();
        wa[0] *= 0.5;
        tr.learner_mut().set_weights(&wc, &wa).unwrap();
        let p = Vec3::new(0.0, 0.0, 1.5);
        tr.hold(p, 0.0);
        let state = StateEstimate {
            p_world: p + Vec3::new(0.05, 0.0, 0.0),
            v_world: Vec3::zeros(),
            q_world_from_body: UnitQuaternion::identity(),
        };
        let k0 = tr.learner().actor_gain(0.0);
        for i in 0..400 {
            let t = i as f64 * 0.008;
            let (_, st) = tr.update(t, &state);
            assert!(st.hold && !st.learning && st.probe_world == Vec3::zeros());
            let expected = k0 * st.xbar;
            assert!(
                (st.u_world - expected).norm() < 1e-9,
                "τ {}: {} vs {}",
                st.tau,
                st.u_world,
                expected
            );
        }
        assert_eq!(tr.learner().actor_gain(0.0), k0);
        assert!((tr.learner().actor_gain(0.9) - k0).norm() > 0.5, "τ = 0.9 would fly another law");
    }
}
