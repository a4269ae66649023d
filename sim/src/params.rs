//! Vehicle, environment and failsafe parameters of the simulated quadrotor,
//! derived from a scenario.
//!
//! The scenario gives the mass (`vehicle.mass_kg`), the collision radius and
//! the disturbances (`vehicle.wind`, `[sim]`); everything else is a
//! 250-class quadrotor scaled by mass: inertia `m·[0.0067, 0.0067, 0.012] m²`,
//! a thrust curve whose hover throttle is exactly 0.5 at full battery
//! (thrust-to-weight 2.35), 20 ms motor lag and PX4-default-like attitude and
//! rate gains. Every field is public so a test can switch drag or lag off.

use crate::attitude::AttitudeGains;
use crate::mixer::Mixer;
use crate::thrust::ThrustCurve;
use rrtqx_common::geometry::Vec3;
use rrtqx_common::scenario::Scenario;

/// Standard gravity (m/s²).
pub const GRAVITY_MPS2: f64 = 9.80665;

/// Hover throttle the thrust curve is sized for, at full battery.
pub const HOVER_THROTTLE_FULL_BATTERY: f64 = 0.5;

/// The airframe: mass, inertia, thrust, drag, motor lag, actuator limits and
/// the inner-loop gains.
#[derive(Clone, Debug, PartialEq)]
pub struct VehicleParams {
    pub mass_kg: f64,
    pub gravity_mps2: f64,
    /// Principal moments of inertia about body x (forward), y (left), z (up), kg·m².
    pub inertia_kgm2: Vec3,
    /// Collision-sphere radius (m), centred on the state's position.
    pub radius_m: f64,
    /// Normalised throttle → collective force at full battery.
    pub thrust: ThrustCurve,
    /// Centre-of-gravity offset from the thrust centre (m, body frame): the
    /// thrust then makes a torque `r × T·z_B` the rate integrator must trim.
    pub cog_offset_body_m: Vec3,
    /// Rotor geometry (X frame) for the mixer.
    pub mixer: Mixer,
    /// First-order time constant of each rotor's force (s). 0 = no lag.
    pub motor_tau_s: f64,
    /// Rotor (blade-flapping / induced) drag in the body x–y plane at hover
    /// thrust, N per m/s of air-relative velocity; scales with rotor speed
    /// (√(thrust / weight)), so it vanishes with the motors off.
    pub rotor_drag_nspm: f64,
    /// Isotropic linear airframe drag, N per m/s of air-relative velocity.
    pub linear_drag_nspm: f64,
    /// Clamp of the rate controller's torque demand (N·m): what the mixer can
    /// give about each axis at full battery.
    pub torque_max_nm: Vec3,
    /// PX4-like attitude and rate controller gains.
    pub attitude: AttitudeGains,
    /// Attitude step settling time the inner loop is tuned for (s): a 10°
    /// step stays within 5 % of its size after this long.
    pub attitude_settling_time_s: f64,
}

impl VehicleParams {
    /// The default airframe scaled to `mass_kg` with collision radius `radius_m`.
    pub fn for_mass(mass_kg: f64, radius_m: f64) -> VehicleParams {
        let thrust = ThrustCurve::sized_for_hover(
            mass_kg * GRAVITY_MPS2,
            HOVER_THROTTLE_FULL_BATTERY,
            ThrustCurve::DEFAULT_QUAD_MIX,
        );
        // 0.12 m arms on an X frame (lever 0.085 m to the roll and pitch
        // axes), yaw moment coefficient 0.016 m.
        let mixer = Mixer { lever_m: 0.085, yaw_moment_m: 0.016 };
        VehicleParams {
            mass_kg,
            gravity_mps2: GRAVITY_MPS2,
            inertia_kgm2: Vec3::new(0.0067, 0.0067, 0.012) * mass_kg,
            radius_m,
            thrust,
            cog_offset_body_m: Vec3::zeros(),
            mixer,
            motor_tau_s: 0.02,
            rotor_drag_nspm: 0.35 * mass_kg,
            linear_drag_nspm: 0.10 * mass_kg,
            torque_max_nm: mixer.torque_max_nm(thrust.max_force_n / 4.0),
            attitude: AttitudeGains::default(),
            attitude_settling_time_s: 0.5,
        }
    }

    /// The same airframe (thrust curve, drag) carrying `mass_kg` in all,
    /// its inertia scaled with the mass.
    pub fn loaded_to(self, mass_kg: f64) -> VehicleParams {
        let scale = mass_kg / self.mass_kg;
        VehicleParams { mass_kg, inertia_kgm2: self.inertia_kgm2 * scale, ..self }
    }

    /// Weight (N).
    pub fn weight_n(&self) -> f64 {
        self.mass_kg * self.gravity_mps2
    }

    /// The same airframe with every aerodynamic drag term switched off.
    pub fn without_drag(mut self) -> VehicleParams {
        self.rotor_drag_nspm = 0.0;
        self.linear_drag_nspm = 0.0;
        self
    }
}

/// Battery: the available thrust sags linearly with armed time to a floor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BatteryParams {
    /// Fraction of full thrust lost per minute armed.
    pub sag_per_min: f64,
    /// Lowest fraction of full thrust.
    pub min_fraction: f64,
}

/// Wind: steady plus first-order (Ornstein–Uhlenbeck) gusts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WindParams {
    /// Steady wind, world frame (m/s).
    pub steady_world: Vec3,
    /// Stationary standard deviation of the gusts per axis (m/s).
    pub gust_std_mps: f64,
    /// Gust correlation time (s).
    pub gust_tau_s: f64,
}

/// What the state stream looks like: rate, noise, latency.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensingParams {
    pub state_rate_hz: f64,
    pub position_noise_m: f64,
    pub velocity_noise_mps: f64,
    pub latency_s: f64,
}

/// The autopilot's own offboard-loss failsafe.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FailsafeParams {
    /// Armed with no valid set-point for this long → failsafe (s).
    pub offboard_timeout_s: f64,
    /// Failsafe vertical velocity set-point (m/s, negative = down).
    pub descent_rate_mps: f64,
    /// Vertical-velocity loop gain (1/s).
    pub vz_gain: f64,
}

impl Default for FailsafeParams {
    fn default() -> Self {
        FailsafeParams { offboard_timeout_s: 0.5, descent_rate_mps: -0.5, vz_gain: 3.0 }
    }
}

/// Everything the simulator needs besides the scenario's geometry.
#[derive(Clone, Debug, PartialEq)]
pub struct SimParams {
    pub vehicle: VehicleParams,
    pub battery: BatteryParams,
    pub wind: WindParams,
    pub sensing: SensingParams,
    pub failsafe: FailsafeParams,
    /// Fixed internal integration step (s); `advance` substeps at this.
    pub physics_dt_s: f64,
    /// World height of the ground the vehicle stands on (m).
    pub ground_z_m: f64,
    /// A touchdown faster than this (m/s, downwards) is a crash into the
    /// floor and counts as a boundary violation; slower is a landing.
    pub hard_landing_mps: f64,
}

impl SimParams {
    /// Parameters for `scenario`: its mass, radius, wind and `[sim]` table.
    pub fn from_scenario(scenario: &Scenario) -> SimParams {
        let v = &scenario.file.vehicle;
        let s = &scenario.file.sim;
        SimParams {
            vehicle: VehicleParams::for_mass(s.airframe_mass_kg.unwrap_or(v.mass_kg), v.radius)
                .loaded_to(v.mass_kg),
            battery: BatteryParams {
                sag_per_min: s.battery_sag_per_min.max(0.0),
                min_fraction: s.battery_min_fraction.clamp(0.0, 1.0),
            },
            wind: WindParams {
                steady_world: Vec3::from(v.wind.unwrap_or([0.0; 3])),
                gust_std_mps: s.gust_std.max(0.0),
                gust_tau_s: s.gust_tau_s,
            },
            sensing: SensingParams {
                state_rate_hz: s.state_rate_hz,
                position_noise_m: s.position_noise_m.max(0.0),
                velocity_noise_mps: s.velocity_noise_mps.max(0.0),
                latency_s: (s.latency_ms / 1000.0).max(0.0),
            },
            failsafe: FailsafeParams::default(),
            physics_dt_s: 0.001,
            ground_z_m: 0.0,
            hard_landing_mps: 1.5,
        }
    }

    /// No wind, no gusts, no battery sag, no noise, no latency.
    pub fn calm(mut self) -> SimParams {
        self.wind = WindParams { steady_world: Vec3::zeros(), gust_std_mps: 0.0, ..self.wind };
        self.battery.sag_per_min = 0.0;
        self.sensing.position_noise_m = 0.0;
        self.sensing.velocity_noise_mps = 0.0;
        self.sensing.latency_s = 0.0;
        self
    }
}
