//! In-process flights for the controller tests: the sim's rigid body with
//! its inner attitude loop, rotors, battery, wind and sensing (`rrtqx-sim`,
//! a dev-dependency only — air's library never sees it) flown by the flight
//! core (navigator + tracker) under the flight configuration, in lockstep
//! at the state rate. Gotos go straight to their goal (the room is open, so
//! the planner's path is the vehicle's position and the goal).
//!
//! The harness integrates the realised tracking cost ∫(x̄ᵀMx̄ + uᵀRu) dt per
//! segment (a goto and the wait after it) with the tracker's own M and R.
#![allow(dead_code)]

use nalgebra::Quaternion;
use rrtqx_air::config::AirConfig;
use rrtqx_air::control::{Tracker, TrackerStatus};
use rrtqx_air::flight::{FlightCore, RequestOutcome};
use rrtqx_air::learned::{LearnedStore, LoadOutcome};
use rrtqx_air::mapping::ObstacleMap;
use rrtqx_air::navigator::Navigator;
use rrtqx_common::geometry::Vec3;
use rrtqx_common::msg::{Mode, NavReply, NavRequest, VehicleCommand as MsgCommand};
use rrtqx_common::scenario::{Command, Scenario};
use rrtqx_sim::params::{SimParams, VehicleParams};
use rrtqx_sim::simulator::{Simulator, VehicleCommand};
use std::path::{Path, PathBuf};

/// The workspace's scenario folder.
pub fn scenario_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join("scenarios").join(name)
}

/// Disturbances of a flight beyond the scenario's.
#[derive(Clone, Copy, Debug)]
pub struct Truth {
    /// The vehicle is this much heavier than the airframe its thrust curve
    /// and inertia were sized for (1.3 = a 30 % mass error: the hover
    /// throttle is not the controller's 0.5).
    pub mass_factor: f64,
    /// Steady wind (m/s); None keeps the scenario's.
    pub wind: Option<Vec3>,
    /// Gust standard deviation (m/s); None keeps the scenario's.
    pub gust_std: Option<f64>,
    /// No wind, gusts, sag, noise or latency at all.
    pub calm: bool,
}

impl Default for Truth {
    fn default() -> Self {
        Truth { mass_factor: 1.0, wind: None, gust_std: None, calm: false }
    }
}

pub fn sim_params(scenario: &Scenario, truth: &Truth) -> SimParams {
    let mut p = SimParams::from_scenario(scenario);
    let nominal = VehicleParams::for_mass(scenario.file.vehicle.mass_kg, scenario.vehicle_radius());
    let mass_kg = nominal.mass_kg * truth.mass_factor;
    p.vehicle = nominal.loaded_to(mass_kg);
    if let Some(w) = truth.wind {
        p.wind.steady_world = w;
    }
    if let Some(g) = truth.gust_std {
        p.wind.gust_std_mps = g;
    }
    if truth.calm {
        p = p.calm();
    }
    p
}

/// One segment: a goto (or the takeoff) and the wait after it.
#[derive(Clone, Debug, Default)]
pub struct Segment {
    pub goal: Vec3,
    /// ∫(x̄ᵀMx̄ + uᵀRu) dt from the request to the next request.
    pub cost: f64,
    /// Until the navigator took the goal as reached (s).
    pub reach_s: Option<f64>,
    pub duration_s: f64,
    /// Largest distance from the straight line start → goal (m).
    pub max_deviation_m: f64,
    /// Mean and max |p − p_r| over the wait after reaching, from
    /// [`World::settle_s`] after reaching on (m).
    pub hold_mean_m: f64,
    pub hold_max_m: f64,
    /// |mean(p − p_r)| over the wait after reaching: the steady error (m).
    pub hold_bias_m: f64,
}

/// The segment being flown.
struct Current {
    seg: Segment,
    start_t: f64,
    start_p: Vec3,
    reached: bool,
    hold_abs_s: f64,
    hold_vec_s: Vec3,
    hold_t: f64,
}

/// What a whole flight showed.
#[derive(Clone, Debug, Default)]
pub struct FlightReport {
    pub segments: Vec<Segment>,
    pub landed: bool,
    pub collisions: u64,
    pub fallback_updates: u64,
    pub trips: u32,
    pub sim_time_s: f64,
    pub learned_updates: u64,
    /// Q̂ at each update, with the segment index (the seed's Fig. 6).
    pub q_hat: Vec<(f64, usize, f64)>,
    pub load: Option<LoadOutcome>,
    /// The kinodynamic margin the map grew to from the measured deviation
    /// of the flown edges (m), and that deviation.
    pub margin_m: f64,
    pub max_edge_deviation_m: f64,
    /// The actor's gain at τ = 0 when each segment began (k_p, k_d of x).
    pub gain_at_segment_start: Vec<(f64, f64)>,
    /// The `learning` telemetry, once a second while tracking.
    pub telemetry: Vec<rrtqx_common::msg::LearningStatus>,
}

impl FlightReport {
    /// Σ cost of the goto segments (the takeoff excluded).
    pub fn goto_cost(&self) -> f64 {
        self.segments.iter().skip(1).map(|s| s.cost).sum()
    }
}

pub struct World {
    pub sim: Simulator,
    pub core: FlightCore,
    pub map: ObstacleMap,
    seq: u64,
    m: [f64; 6],
    r: [f64; 3],
    report: FlightReport,
    current: Option<Current>,
    keep_q_hat: bool,
    /// The hold figures start this long after the goal was reached (s).
    pub settle_s: f64,
}

impl World {
    /// `config` is the flight configuration (the caller changes nothing but
    /// what a comparison needs, e.g. α = 0 for the baseline).
    pub fn new(
        scenario: &Scenario,
        truth: &Truth,
        seed: u64,
        config: &AirConfig,
        learned: Option<&Path>,
    ) -> World {
        let sim = Simulator::with_params(scenario, sim_params(scenario, truth), seed);
        let mut control = config.control.clone();
        control.learning.probing_seed = seed;
        let tracker = Tracker::new(control).expect("flight configuration");
        let mut core = FlightCore::new(Navigator::new(config.navigator.clone()), tracker);
        let mut report = FlightReport::default();
        if let Some(path) = learned {
            report.load = Some(core.attach_learned(LearnedStore::new(path)).expect("learned file"));
        }
        let map = ObstacleMap::new(
            config.mapping.clone(),
            scenario.arena(),
            scenario.vehicle_radius(),
            &config.planner.rrtx,
            &scenario.obstacles,
        );
        let lp = &config.control.learning;
        World {
            sim,
            core,
            map,
            seq: 0,
            m: lp.m_diag,
            r: lp.r_diag,
            report,
            current: None,
            keep_q_hat: false,
            settle_s: 0.0,
        }
    }

    pub fn keep_q_hat(&mut self) {
        self.keep_q_hat = true;
    }

    pub fn time(&self) -> f64 {
        self.sim.time_s()
    }

    /// One state period: measured state → flight core → set-point and
    /// commands → the sim advances.
    pub fn step(&mut self) -> Option<TrackerStatus> {
        let s = self.sim.measured_state();
        let state = s.to_msg(self.seq);
        self.seq += 1;
        let tick = self.core.on_state(&state);
        if let Some(sp) = &tick.setpoint {
            let [w, x, y, z] = sp.q_world_from_body;
            let _ = self.sim.apply_setpoint(Quaternion::new(w, x, y, z), sp.thrust);
        }
        let _ = self.core.follow_deviation(&tick, &mut self.map);
        if let Some(c) = tick.command {
            let c = match c {
                MsgCommand::Arm => VehicleCommand::Arm,
                MsgCommand::Disarm => VehicleCommand::Disarm,
                MsgCommand::Kill => VehicleCommand::Kill,
            };
            let _ = self.sim.command(c);
        }
        let status = self.core.tracker_status().copied();
        if let Some(st) = &status {
            self.report.fallback_updates += st.fallback as u64;
            self.report.learned_updates += st.learned as u64;
            let dt = self.sim.state_period_s();
            let seg_index = self.report.segments.len();
            if let Some(c) = &mut self.current {
                let x = &st.xbar;
                let u = &st.u_world;
                let xc: f64 = (0..6).map(|i| self.m[i] * x[i] * x[i]).sum();
                let uc: f64 = (0..3).map(|i| self.r[i] * u[i] * u[i]).sum();
                c.seg.cost += (xc + uc) * dt;
                let p = s.p_world;
                let dir = c.seg.goal - c.start_p;
                let along = if dir.norm() > 1e-9 {
                    (p - c.start_p).dot(&dir) / dir.norm_squared()
                } else {
                    0.0
                };
                let closest = c.start_p + dir * along.clamp(0.0, 1.0);
                c.seg.max_deviation_m = c.seg.max_deviation_m.max((p - closest).norm());
                if !c.reached && self.core.mode() == Mode::Loiter {
                    c.reached = true;
                    c.seg.reach_s = Some(self.sim.time_s() - c.start_t);
                }
                let settled = c
                    .seg
                    .reach_s
                    .is_some_and(|r| self.sim.time_s() - c.start_t >= r + self.settle_s);
                if settled {
                    // the truth, not the noisy measurement
                    let e = self.sim.true_state().p_world - c.seg.goal;
                    c.hold_abs_s += e.norm() * dt;
                    c.hold_vec_s += e * dt;
                    c.hold_t += dt;
                    c.seg.hold_max_m = c.seg.hold_max_m.max(e.norm());
                }
            }
            if self.keep_q_hat {
                self.report.q_hat.push((st.t, seg_index, st.q_hat));
            }
            if self.seq.is_multiple_of(125) {
                self.report.telemetry.extend(self.core.learning_status());
            }
        }
        self.sim.advance(self.sim.state_period_s());
        status
    }

    fn begin_segment(&mut self, goal: Vec3) {
        self.end_segment();
        let k = self.core.tracker().learner().actor_gain(0.0);
        self.report.gain_at_segment_start.push((-k[(0, 0)], -k[(0, 3)]));
        self.current = Some(Current {
            seg: Segment { goal, ..Default::default() },
            start_t: self.sim.time_s(),
            start_p: self.sim.true_state().p_world,
            reached: false,
            hold_abs_s: 0.0,
            hold_vec_s: Vec3::zeros(),
            hold_t: 0.0,
        });
    }

    fn end_segment(&mut self) {
        if let Some(c) = self.current.take() {
            let mut seg = c.seg;
            seg.duration_s = self.sim.time_s() - c.start_t;
            if c.hold_t > 0.0 {
                seg.hold_mean_m = c.hold_abs_s / c.hold_t;
                seg.hold_bias_m = (c.hold_vec_s / c.hold_t).norm();
            } else {
                seg.hold_mean_m = f64::NAN;
                seg.hold_bias_m = f64::NAN;
            }
            self.report.segments.push(seg);
        }
    }

    fn request(&mut self, req: NavRequest) -> Result<(), String> {
        match self.core.request(&req, &self.map) {
            RequestOutcome::Reply(NavReply::Accepted) => Ok(()),
            RequestOutcome::Reply(other) => Err(format!("{req:?}: {other:?}")),
            RequestOutcome::Plan { start, goal } => {
                // the planner's path starts at the vehicle (the navigator
                // skips it as reached), so the flown edge is start → goal
                let path = vec![start, goal];
                match self.core.commit_goto(goal, Ok((path, (goal - start).norm()))) {
                    NavReply::Accepted => Ok(()),
                    other => Err(format!("{req:?}: {other:?}")),
                }
            }
        }
    }

    /// Step until `done` or `timeout_s` of sim time.
    fn run_until(&mut self, timeout_s: f64, mut done: impl FnMut(&World) -> bool) -> bool {
        let end = self.sim.time_s() + timeout_s;
        while self.sim.time_s() < end {
            self.step();
            if done(self) {
                return true;
            }
        }
        false
    }

    /// Fly the scenario's script: takeoff, gotos (each until reached), waits,
    /// land (until idle). Each goto times out after `goto_timeout_s`.
    pub fn fly_script(&mut self, scenario: &Scenario, goto_timeout_s: f64) -> Result<(), String> {
        // a first state so the navigator knows where the vehicle is
        self.step();
        for step in &scenario.steps {
            match &step.command {
                Command::Takeoff { altitude } => {
                    let start = self.sim.true_state().p_world;
                    self.request(NavRequest::Takeoff { altitude: Some(*altitude) })?;
                    self.begin_segment(start + Vec3::new(0.0, 0.0, *altitude));
                    if !self.run_until(goto_timeout_s, |w| w.core.mode() == Mode::Loiter) {
                        return Err(format!("takeoff not complete after {goto_timeout_s} s"));
                    }
                }
                Command::Goto { position } => {
                    self.request(NavRequest::Goto { position: (*position).into() })?;
                    self.begin_segment(*position);
                    if !self.run_until(goto_timeout_s, |w| w.core.mode() == Mode::Loiter) {
                        return Err(format!(
                            "goto {position:?} not reached after {goto_timeout_s} s"
                        ));
                    }
                }
                Command::Wait { seconds } => {
                    self.run_until(*seconds, |_| false);
                }
                Command::Land => {
                    self.end_segment();
                    self.request(NavRequest::Land)?;
                    if !self.run_until(goto_timeout_s, |w| w.core.mode() == Mode::Idle) {
                        return Err(format!("not landed after {goto_timeout_s} s"));
                    }
                    self.report.landed = true;
                }
                Command::Loiter => self.request(NavRequest::Loiter)?,
                other => return Err(format!("{} is not flown by this harness", other.name())),
            }
        }
        Ok(())
    }

    pub fn finish(mut self) -> FlightReport {
        self.end_segment();
        self.report.collisions = self.sim.summary().collisions;
        self.report.margin_m = self.map.margin_m();
        self.report.max_edge_deviation_m = self.map.max_deviation_m();
        self.report.trips = self.core.tracker().learner().trips();
        self.report.sim_time_s = self.sim.time_s();
        self.report
    }
}

/// The per-axis Riccati gain of the seed's problem on the double integrator
/// (the TEST's model, never the controller's): K*(τ) = −R⁻¹BᵀP(τ) as
/// (k_p, k_d), P from RK4 backwards from P(T).
pub fn riccati_gains(
    m: [f64; 2],
    r: f64,
    p_t: [f64; 2],
    horizon_s: f64,
    n: usize,
) -> Vec<(f64, f64)> {
    let rhs = |p: [f64; 3]| {
        // P = [[a, b], [b, c]]; dP/ds = PA + AᵀP + M − PBR⁻¹BᵀP
        let [a, b, c] = p;
        [m[0] - b * b / r, a - b * c / r, 2.0 * b + m[1] - c * c / r]
    };
    let add =
        |p: [f64; 3], k: [f64; 3], h: f64| [p[0] + h * k[0], p[1] + h * k[1], p[2] + h * k[2]];
    let h = horizon_s / n as f64;
    let mut p = [p_t[0], 0.0, p_t[1]];
    let mut out = vec![(0.0, 0.0); n + 1];
    out[n] = (p[1] / r, p[2] / r);
    for i in (0..n).rev() {
        let k1 = rhs(p);
        let k2 = rhs(add(p, k1, h / 2.0));
        let k3 = rhs(add(p, k2, h / 2.0));
        let k4 = rhs(add(p, k3, h));
        for c in 0..3 {
            p[c] += h / 6.0 * (k1[c] + 2.0 * k2[c] + 2.0 * k3[c] + k4[c]);
        }
        out[i] = (p[1] / r, p[2] / r);
    }
    out
}

/// ∫‖K̂(τ) − K*(τ)‖ dτ / ∫‖K*(τ)‖ dτ of a gain function against the Riccati
/// gains (3 decoupled axes, every entry of the 3 × 6 compared).
pub fn gain_error(
    gain: impl Fn(f64) -> rrtqx_air::control::qlearning::Gain,
    kstar: &[(f64, f64)],
) -> f64 {
    gain_error_by_tenth(gain, kstar).iter().sum()
}

/// [`gain_error`]'s sum split by tenth of the horizon (τ ∈ [0, 0.1), …,
/// [0.9, 1]), each over the same denominator: where the error lies.
pub fn gain_error_by_tenth(
    gain: impl Fn(f64) -> rrtqx_air::control::qlearning::Gain,
    kstar: &[(f64, f64)],
) -> [f64; 10] {
    let n = kstar.len() - 1;
    let (mut num, mut den) = ([0.0; 10], 0.0);
    for (i, &(kp, kd)) in kstar.iter().enumerate() {
        let tau = i as f64 / n as f64;
        let mut k = rrtqx_air::control::qlearning::Gain::zeros();
        for a in 0..3 {
            k[(a, a)] = -kp;
            k[(a, a + 3)] = -kd;
        }
        num[((tau * 10.0) as usize).min(9)] += (gain(tau) - k).norm();
        den += k.norm();
    }
    num.map(|x| x / den)
}
