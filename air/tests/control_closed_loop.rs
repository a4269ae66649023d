//! Closed loop: tracker (Q-learning + limits + Mellinger + thrust map) on a
//! rigid-body model written here (the TEST's model; the controller never sees
//! it): first-order attitude tracking of q_des, thrust along the current body
//! z, gravity, a throttle→thrust gain the controller does not know (and that
//! sags like a battery).
//!
//! Run with `--nocapture` to see the figures.

use nalgebra::{UnitQuaternion, Vector3};
use rrtqx_air::control::{StateEstimate, Tracker, TrackerParams};

const DT: f64 = 0.008;
const G: f64 = 9.81;
const TAU_ATT: f64 = 0.05;

struct Vehicle {
    p: Vector3<f64>,
    v: Vector3<f64>,
    q: UnitQuaternion<f64>,
    /// true hover throttle (throttle that gives c = g)
    hover_true: f64,
}

impl Vehicle {
    fn hovering_at(p: Vector3<f64>, hover_true: f64) -> Self {
        Self { p, v: Vector3::zeros(), q: UnitQuaternion::identity(), hover_true }
    }
    fn state(&self) -> StateEstimate {
        StateEstimate { p_world: self.p, v_world: self.v, q_world_from_body: self.q }
    }
    /// Step DT with the command held; `thrust_gain` scales the thrust (sag).
    fn step(&mut self, q_des: &UnitQuaternion<f64>, throttle: f64, thrust_gain: f64) {
        let sub = 8;
        let h = DT / sub as f64;
        for _ in 0..sub {
            self.q = self.q.slerp(q_des, (h / TAU_ATT).min(1.0));
            let c = throttle * G / self.hover_true * thrust_gain;
            let a = self.q * Vector3::z() * c - Vector3::z() * G;
            self.p += self.v * h + a * (0.5 * h * h);
            self.v += a * h;
        }
    }
}

struct StepResult {
    settle_s: Option<f64>,
    overshoot: f64,
    final_err: f64,
}

fn step_response(dir: Vector3<f64>, params: TrackerParams) -> StepResult {
    let start = Vector3::new(0.0, 0.0, 1.5);
    let target = start + dir;
    let mut veh = Vehicle::hovering_at(start, params.thrust.hover_throttle_init);
    let mut tr = Tracker::new(params).unwrap();
    tr.set_reference(target, 0.0);
    let mut settle = None;
    let mut overshoot: f64 = 0.0;
    let n = (15.0 / DT) as usize;
    for i in 0..n {
        let t = i as f64 * DT;
        let (cmd, st) = tr.update(t, &veh.state());
        assert!(!st.fallback);
        veh.step(&cmd.q_des_world_from_body, cmd.thrust_normalised, 1.0);
        let along = (veh.p - start).dot(&dir);
        overshoot = overshoot.max(along - 1.0);
        let inside = (veh.p - target).norm() < 0.1 && veh.v.norm() < 0.1;
        match (inside, settle) {
            (true, None) => settle = Some(t),
            (false, Some(_)) => settle = None,
            _ => {}
        }
    }
    StepResult { settle_s: settle, overshoot, final_err: (veh.p - target).norm() }
}

#[test]
fn one_metre_steps_settle_without_large_overshoot() {
    for (name, dir) in [
        ("x", Vector3::new(1.0, 0.0, 0.0)),
        ("z", Vector3::new(0.0, 0.0, 1.0)),
        ("-z", Vector3::new(0.0, 0.0, -1.0)),
        ("diag", Vector3::new(1.0, 1.0, 0.5).normalize()),
    ] {
        let r = step_response(dir, TrackerParams::default());
        eprintln!(
            "1 m step {name}: within 0.1 m & 0.1 m/s (for good) after {:?} s, overshoot {:.1} %, final error {:.4} m",
            r.settle_s, 100.0 * r.overshoot, r.final_err
        );
        assert!(r.settle_s.is_some_and(|s| s < 10.0), "{name} did not settle");
        assert!(r.overshoot <= 0.20, "{name} overshoot {}", r.overshoot);
    }
}

fn sag_run(params: TrackerParams) -> (f64, f64, f64) {
    let p_ref = Vector3::new(0.0, 0.0, 1.5);
    let mut veh = Vehicle::hovering_at(p_ref, params.thrust.hover_throttle_init);
    let mut tr = Tracker::new(params).unwrap();
    tr.hold(p_ref, 0.0);
    let n = (60.0 / DT) as usize;
    let mut max_late: f64 = 0.0;
    let mut hover = 0.0;
    let mut max_any: f64 = 0.0;
    for i in 0..n {
        let t = i as f64 * DT;
        // 20 % thrust loss, ramped in over 20 s from t = 5 s (battery sag)
        let gain = 1.0 - 0.2 * ((t - 5.0) / 20.0).clamp(0.0, 1.0);
        let (cmd, st) = tr.update(t, &veh.state());
        veh.step(&cmd.q_des_world_from_body, cmd.thrust_normalised, gain);
        max_any = max_any.max((veh.p.z - p_ref.z).abs());
        if t > 40.0 {
            max_late = max_late.max((veh.p.z - p_ref.z).abs());
        }
        hover = st.hover_throttle;
    }
    (max_late, max_any, hover)
}

#[test]
fn battery_sag_leaves_no_steady_altitude_error() {
    let (late, any, hover) = sag_run(TrackerParams::default());
    let mut fixed = TrackerParams::default();
    fixed.thrust.estimator_s = 0.0;
    let (late_fixed, _, _) = sag_run(fixed);
    eprintln!(
        "20 % sag: steady |z error| (t > 40 s) {:.4} m (max during sag {:.4} m), hover estimate {:.4} (true {:.4}); without the estimator {:.4} m",
        late, any, hover, 0.5 / 0.8, late_fixed
    );
    assert!(late <= 0.02);
    assert!((hover - 0.5 / 0.8).abs() < 0.01);
}
