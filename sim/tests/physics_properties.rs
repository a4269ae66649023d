//! Properties over random set-point sequences and random wrenches: the
//! vehicle never sinks below the floor, its state stays finite with a unit
//! quaternion, the mixer never asks a rotor for a negative or excess force.

use nalgebra::{Quaternion, UnitQuaternion};
use proptest::prelude::*;
use rrtqx_common::geometry::Vec3;
use rrtqx_common::scenario::Scenario;
use rrtqx_sim::mixer::Mixer;
use rrtqx_sim::{BodyWrench, Simulator, VehicleCommand};
use std::path::Path;

fn sim(seed: u64) -> Simulator {
    let text = r#"
name = "props"
[arena]
min = [-10.0, -10.0, 0.0]
max = [10.0, 10.0, 10.0]
[vehicle]
radius = 0.2
start = [0.0, 0.0, 0.0]
wind = [0.3, 0.0, 0.0]
[sim]
gust_std = 0.3
position_noise_m = 0.01
latency_ms = 10
"#;
    let s = Scenario::parse(text, Path::new("<props>")).unwrap();
    Simulator::from_scenario(&s, seed)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn random_flights_stay_above_the_floor_and_finite(
        seed in 0u64..1000,
        steps in prop::collection::vec(
            (-0.6f64..0.6, -0.6f64..0.6, -3.2f64..3.2, 0.0f64..1.0, 1usize..40, 0u8..20),
            1..25,
        ),
    ) {
        let mut sim = sim(seed);
        sim.command(VehicleCommand::Arm).unwrap();
        for (roll, pitch, yaw, thrust, n, event) in steps {
            match event {
                0 => { let _ = sim.command(VehicleCommand::Kill); }
                1 => { let _ = sim.command(VehicleCommand::Disarm); }
                2 | 3 => { let _ = sim.command(VehicleCommand::Arm); }
                _ => {}
            }
            let q = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
            for _ in 0..n {
                if event != 4 {
                    sim.apply_setpoint(*q.quaternion(), thrust).unwrap();
                }
                sim.advance(0.008);
                let s = sim.true_state();
                prop_assert!(s.p_world.z >= 0.0);
                prop_assert!(s.p_world.iter().chain(s.v_world.iter()).chain(s.omega_body.iter()).all(|x| x.is_finite()));
                prop_assert!((s.q_world_from_body.quaternion().norm() - 1.0).abs() < 1e-9);
                if sim.is_landed() {
                    prop_assert_eq!(s.v_world, Vec3::zeros());
                }
                let m = sim.measured_state();
                prop_assert!(m.p_world.iter().all(|x| x.is_finite()));
            }
        }
        let summary = sim.summary();
        prop_assert!(summary.min_clearance_m.is_finite());
        prop_assert_eq!(summary.setpoints_rejected, 0);
    }

    #[test]
    fn mixer_keeps_rotors_in_range_and_is_exact_when_unsaturated(
        thrust in -5.0f64..30.0,
        tx in -2.0f64..2.0, ty in -2.0f64..2.0, tz in -0.5f64..0.5,
        rotor_max in 0.5f64..6.0,
    ) {
        let m = Mixer { lever_m: 0.085, yaw_moment_m: 0.016 };
        let cmd = BodyWrench { thrust_n: thrust, torque_body: Vec3::new(tx, ty, tz) };
        let f = m.mix(&cmd, rotor_max);
        prop_assert!(f.iter().all(|&x| (0.0..=rotor_max).contains(&x)));
        let w = m.wrench(&f);
        // Roll and pitch keep their sign (never reversed by desaturation).
        prop_assert!(w.torque_body.x * tx >= -1e-12 && w.torque_body.y * ty >= -1e-12);
        // Unsaturated (every ideal rotor force in range): exact.
        let ideal: Vec<f64> = (0..4).map(|i| {
            let (x, y, s) = ([1.0, -1.0, 1.0, -1.0][i], [-1.0, 1.0, 1.0, -1.0][i], [1.0, 1.0, -1.0, -1.0][i]);
            thrust / 4.0 + (tx * y - ty * x) / (4.0 * 0.085) + tz * s / (4.0 * 0.016)
        }).collect();
        if ideal.iter().all(|&x| x >= 0.0 && x <= rotor_max) {
            prop_assert!((w.thrust_n - thrust).abs() < 1e-9);
            prop_assert!((w.torque_body - cmd.torque_body).norm() < 1e-9);
        }
    }

    #[test]
    fn setpoint_validation_matches_the_rule(
        w in -2.0f64..2.0, x in -2.0f64..2.0, y in -2.0f64..2.0, z in -2.0f64..2.0,
        thrust in -0.5f64..1.5,
    ) {
        let mut sim = sim(0);
        let q = Quaternion::new(w, x, y, z);
        let ok = (q.norm() - 1.0).abs() <= 1e-3 && (0.0..=1.0).contains(&thrust);
        prop_assert_eq!(sim.apply_setpoint(q, thrust).is_ok(), ok);
        // Normalised unit quaternions are always accepted.
        if q.norm() > 1e-6 && (0.0..=1.0).contains(&thrust) {
            prop_assert!(sim.apply_setpoint(q / q.norm(), thrust).is_ok());
        }
    }
}
