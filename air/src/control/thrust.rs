//! Collective thrust c (mass-normalised, m/s²) → normalised throttle in
//! [0, 1], with an online hover-throttle estimate h (the throttle giving
//! c = g), so a sagging battery leaves no steady altitude error.
//!
//! Map: throttle = c · h / g (thrust linear in throttle about hover). The
//! estimator needs no mass: if the last throttle θ produced the measured
//! vertical acceleration a_z with current body axis z_B, the true hover
//! throttle is `θ g (z_B · e_z) / (a_z + g)`. Numerator and denominator are
//! low-passed with the same filter (a_z from successive v_z), and h follows
//! their ratio with a slow first-order law. At steady state a_z = 0, so the
//! estimate is exactly the throttle that holds altitude.
//!
//! On the ground the estimator cannot run (the ground carries the weight).
//! A vehicle heavier than the initial estimate assumes would then never
//! leave it: while a climb is commanded below the estimator's altitude and
//! the vehicle does not rise, h ramps up at `ground_ramp_per_s` (PX4's
//! takeoff ramp does the same) until it lifts off, and the estimator takes
//! over from there. Only while the motors run (the caller says so,
//! [`ThrustMap::set_motors_running`]): an autopilot that is still being
//! switched to offboard or armed does not climb either.

use super::params::ThrustParams;

/// Online hover-throttle estimator and thrust map. Plain data.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThrustMap {
    params: ThrustParams,
    gravity: f64,
    hover: f64,
    last_vz: Option<f64>,
    last_throttle: f64,
    num_f: f64,
    den_f: f64,
    primed: bool,
    motors_running: bool,
}

impl ThrustMap {
    pub fn new(params: &ThrustParams, gravity: f64) -> Self {
        Self {
            params: *params,
            gravity,
            hover: params.hover_throttle_init,
            last_vz: None,
            last_throttle: params.hover_throttle_init,
            num_f: 0.0,
            den_f: 0.0,
            primed: false,
            motors_running: true,
        }
    }

    /// Whether the motors run (armed): the ground ramp waits for them.
    pub fn set_motors_running(&mut self, on: bool) {
        self.motors_running = on;
    }

    /// Current hover-throttle estimate.
    pub fn hover_throttle(&self) -> f64 {
        self.hover
    }

    /// Forget the measurement history (keeps the estimate).
    pub fn reset_history(&mut self) {
        self.last_vz = None;
        self.primed = false;
    }

    /// Back to the initial estimate.
    pub fn reset(&mut self) {
        let running = self.motors_running;
        *self = Self::new(&self.params, self.gravity);
        self.motors_running = running;
    }

    /// Feed one measurement: Δt since the last one, world vertical velocity,
    /// the world-z component of the current body z axis, altitude.
    pub fn observe(&mut self, dt: f64, v_z: f64, z_b_up: f64, altitude: f64, dt_ok: bool) {
        let p = self.params;
        let valid =
            dt_ok && dt > 0.0 && v_z.is_finite() && z_b_up.is_finite() && altitude.is_finite();
        if !valid {
            self.last_vz = None;
            return;
        }
        let climb_commanded = self.last_throttle > 1.05 * self.hover;
        if self.motors_running
            && altitude <= p.min_altitude_m
            && climb_commanded
            && v_z.abs() < 0.05
        {
            self.hover = (self.hover + p.ground_ramp_per_s * dt).min(p.hover_throttle_max);
        }
        if let Some(last_vz) = self.last_vz {
            let a_z = (v_z - last_vz) / dt;
            let num = self.last_throttle * self.gravity * z_b_up;
            let den = a_z + self.gravity;
            let k = (dt / p.accel_filter_s).min(1.0);
            if self.primed {
                self.num_f += k * (num - self.num_f);
                self.den_f += k * (den - self.den_f);
            } else {
                self.num_f = num;
                self.den_f = den;
                self.primed = true;
            }
            let unsaturated =
                self.last_throttle > p.throttle_min && self.last_throttle < p.throttle_max;
            if p.estimator_s > 0.0
                && altitude > p.min_altitude_m
                && z_b_up > 0.5
                && unsaturated
                && self.den_f > 0.3 * self.gravity
            {
                let h_meas = self.num_f / self.den_f;
                if h_meas.is_finite() {
                    let ke = (dt / p.estimator_s).min(1.0);
                    self.hover = (self.hover + ke * (h_meas - self.hover))
                        .clamp(p.hover_throttle_min, p.hover_throttle_max);
                }
            }
        }
        self.last_vz = Some(v_z);
    }

    /// Map c to a throttle and remember it as the command in force.
    pub fn map(&mut self, c: f64) -> f64 {
        let p = self.params;
        let c = if c.is_finite() { c } else { self.gravity };
        let thr = (c * self.hover / self.gravity).clamp(p.throttle_min, p.throttle_max);
        self.last_throttle = thr;
        thr
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn converges_to_true_hover_throttle() {
        let p = ThrustParams::default();
        let g = 9.81;
        let mut tm = ThrustMap::new(&p, g);
        let h_true = 0.62;
        let (mut vz, dt) = (0.0, 0.008);
        for _ in 0..2000 {
            tm.observe(dt, vz, 1.0, 1.0, true);
            // simple altitude-rate damping so the vehicle stays near hover
            let c = g - 2.0 * vz;
            let thr = tm.map(c);
            let a = thr * g / h_true - g;
            vz += a * dt;
        }
        assert!((tm.hover_throttle() - h_true).abs() < 1e-3, "{}", tm.hover_throttle());
        assert!(tm.map(f64::NAN).is_finite());
    }

    /// A vehicle heavier than assumed: on the ground the estimate ramps up
    /// while a climb is commanded, until the vehicle lifts off.
    #[test]
    fn a_heavy_vehicle_lifts_off() {
        let p = ThrustParams::default();
        let g = 9.81;
        let mut tm = ThrustMap::new(&p, g);
        let h_true = 0.7;
        let (mut z, mut vz, dt) = (0.0_f64, 0.0_f64, 0.008);
        let mut lift_off = None;
        for i in 0..3000 {
            tm.observe(dt, vz, 1.0, z, true);
            // climb 1 m: PD on altitude
            let c = g + 2.0 * (1.0 - z) - 3.0 * vz;
            let thr = tm.map(c);
            let a = thr * g / h_true - g;
            if z <= 0.0 && a <= 0.0 {
                vz = 0.0; // the ground carries it
            } else {
                vz += a * dt;
                z = (z + vz * dt).max(0.0);
            }
            if z > 0.05 && lift_off.is_none() {
                lift_off = Some(i as f64 * dt);
            }
        }
        let t = lift_off.expect("it lifts off");
        assert!(t < 5.0, "{t}");
        assert!((z - 1.0).abs() < 0.02, "{z}");
        assert!((tm.hover_throttle() - h_true).abs() < 0.01, "{}", tm.hover_throttle());
        // disarmed (the autopilot is still being switched over), no ramp
        let mut waiting = ThrustMap::new(&p, g);
        waiting.set_motors_running(false);
        for _ in 0..500 {
            waiting.observe(dt, 0.0, 1.0, 0.0, true);
            waiting.map(g + 2.0);
        }
        assert_eq!(waiting.hover_throttle(), p.hover_throttle_init);
        // without the ramp it never does
        let mut stuck = ThrustMap::new(&ThrustParams { ground_ramp_per_s: 0.0, ..p }, g);
        for _ in 0..3000 {
            stuck.observe(dt, 0.0, 1.0, 0.0, true);
            let thr = stuck.map(g + 2.0);
            assert!(thr * g / h_true - g <= 0.0);
        }
    }
}
