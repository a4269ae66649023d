//! Physics a test can compute: hover, free fall, held tilt, attitude step,
//! battery sag, the collision judge, ground contact, set-point validation,
//! offboard loss and determinism — each against its closed-form answer.

use nalgebra::{Quaternion, UnitQuaternion};
use rrtqx_common::geometry::Vec3;
use rrtqx_common::scenario::Scenario;
use rrtqx_sim::judge::ContactKind;
use rrtqx_sim::{RigidBodyState, SimParams, Simulator, VehicleCommand};
use std::path::Path;

const G: f64 = rrtqx_sim::params::GRAVITY_MPS2;
/// The state period the flight stack runs at (125 Hz).
const PERIOD: f64 = 0.008;

fn scenario(extra: &str) -> Scenario {
    let text = format!(
        r#"
name = "physics"
[arena]
min = [-20.0, -20.0, 0.0]
max = [20.0, 20.0, 30.0]
[vehicle]
radius = 0.2
start = [0.0, 0.0, 0.0]
mass_kg = 0.73
[[obstacle]]
id = "box-a"
kind = "box"
center = [5.0, 0.0, 1.0]
half_extents = [0.5, 0.5, 1.0]
{extra}
"#
    );
    Scenario::parse(&text, Path::new("<physics test>")).expect("test scenario")
}

/// `[sim] airframe_mass_kg` below the vehicle's mass is a real mass error:
/// the same airframe hovers at a higher throttle (without the key a heavier
/// vehicle is a bigger airframe and hovers at 0.5 like the nominal one).
#[test]
fn a_vehicle_heavier_than_its_airframe_hovers_higher() {
    let heavy = |extra: &str| {
        let text = format!(
            "name = \"m\"\n[arena]\nmin = [0.0, 0.0, 0.0]\nmax = [5.0, 5.0, 3.0]\n\
             [vehicle]\nradius = 0.2\nstart = [1.0, 1.0, 0.0]\nmass_kg = 0.949\n{extra}"
        );
        let s = Scenario::parse(&text, Path::new("<mass test>")).expect("test scenario");
        Simulator::with_params(&s, SimParams::from_scenario(&s).calm(), 0)
    };
    let bigger = heavy("");
    assert!((bigger.hover_throttle() - 0.5).abs() < 1e-9, "{}", bigger.hover_throttle());
    let loaded = heavy("[sim]\nairframe_mass_kg = 0.73\n");
    let u = loaded.hover_throttle();
    assert!((u - 0.623).abs() < 0.002, "hover throttle {u}");
    assert!((loaded.params().vehicle.mass_kg - 0.949).abs() < 1e-12);
    let bad = "name = \"m\"\n[arena]\nmin = [0.0, 0.0, 0.0]\nmax = [5.0, 5.0, 3.0]\n\
               [vehicle]\nradius = 0.2\nstart = [1.0, 1.0, 0.0]\n[sim]\nairframe_mass_kg = -1.0\n";
    let err = Scenario::parse(bad, Path::new("<mass test>")).unwrap_err().to_string();
    assert!(err.contains("sim.airframe_mass_kg"), "{err}");
}

/// Calm air, no sag, no noise, no latency.
fn calm_sim(seed: u64) -> Simulator {
    let s = scenario("");
    let params = SimParams::from_scenario(&s).calm();
    Simulator::with_params(&s, params, seed)
}

fn calm_sim_without_drag() -> Simulator {
    let s = scenario("");
    let mut params = SimParams::from_scenario(&s).calm();
    params.vehicle = params.vehicle.without_drag();
    Simulator::with_params(&s, params, 0)
}

fn level() -> Quaternion<f64> {
    *UnitQuaternion::identity().quaternion()
}

fn airborne_at(p: Vec3, q: UnitQuaternion<f64>) -> RigidBodyState {
    RigidBodyState { q_world_from_body: q, ..RigidBodyState::at_rest(p) }
}

#[test]
fn hover_at_hover_throttle_holds_altitude_within_1cm_for_10s() {
    let mut sim = calm_sim(1);
    sim.place_airborne(airborne_at(Vec3::new(0.0, 0.0, 1.0), UnitQuaternion::identity()));
    let u = sim.hover_throttle();
    assert!((u - 0.5).abs() < 1e-12, "hover throttle at full battery {u}");
    let mut worst: f64 = 0.0;
    for _ in 0..1250 {
        sim.apply_setpoint(level(), u).unwrap();
        sim.advance(PERIOD);
        worst = worst.max((sim.true_state().p_world.z - 1.0).abs());
    }
    assert!((sim.time_s() - 10.0).abs() < 1e-9);
    eprintln!("hover: worst altitude error over 10 s = {worst:.3e} m");
    assert!(worst < 0.01, "altitude error {worst}");
    assert!(!sim.in_offboard_loss());
    assert!(sim.is_armed());
}

#[test]
fn free_fall_matches_half_g_t_squared_within_1_percent() {
    let mut sim = calm_sim_without_drag();
    sim.place_airborne(airborne_at(Vec3::new(0.0, 0.0, 20.0), UnitQuaternion::identity()));
    sim.command(VehicleCommand::Kill).unwrap();
    assert_eq!(sim.motor_output().thrust_n, 0.0, "kill stops the motors at once");
    let mut worst: f64 = 0.0;
    for k in 1..=250 {
        sim.advance(PERIOD);
        let t = k as f64 * PERIOD;
        let expect = 0.5 * G * t * t;
        let fell = 20.0 - sim.true_state().p_world.z;
        worst = worst.max((fell - expect).abs() / expect);
        assert!((sim.true_state().v_world.z + G * t).abs() < 1e-6 * (1.0 + G * t));
    }
    eprintln!("free fall: worst relative error over 2 s = {worst:.3e}");
    assert!(worst < 0.01);
}

#[test]
fn held_tilt_gives_g_tan_theta_horizontal_acceleration() {
    for deg in [5.0f64, 10.0, 20.0] {
        let theta = deg.to_radians();
        let mut sim = calm_sim_without_drag();
        let q = UnitQuaternion::from_axis_angle(&Vec3::x_axis(), theta);
        sim.place_airborne(airborne_at(Vec3::new(0.0, 0.0, 10.0), q));
        let p = sim.params().vehicle.clone();
        let u = p.thrust.throttle_for_force(p.weight_n() / theta.cos(), 1.0);
        let n = 250; // 2 s
        for _ in 0..n {
            sim.apply_setpoint(*q.quaternion(), u).unwrap();
            sim.advance(PERIOD);
        }
        let t = n as f64 * PERIOD;
        let s = sim.true_state();
        // Roll about +x tilts the thrust towards −y.
        let a_horizontal = -s.v_world.y / t;
        let expect = G * theta.tan();
        let rel = (a_horizontal - expect).abs() / expect;
        eprintln!(
            "tilt {deg}°: a = {a_horizontal:.4} m/s², g·tanθ = {expect:.4}, rel err {rel:.2e}, v_z {:.2e}",
            s.v_world.z
        );
        assert!(rel < 0.02, "tilt {deg}: {a_horizontal} vs {expect}");
        assert!(s.v_world.x.abs() < 1e-6 && s.v_world.z.abs() < 1e-3);
    }
}

/// Time after which the attitude error stays within 5 % of the step.
fn settling_time(sim: &mut Simulator, q_des: UnitQuaternion<f64>, step_rad: f64) -> (f64, f64) {
    let p = sim.params().vehicle.clone();
    let mut settled_at = 0.0;
    let mut overshoot: f64 = 0.0;
    let t0 = sim.time_s();
    for _ in 0..(2.0 / 0.001) as usize {
        let s = *sim.true_state();
        let cos = (s.q_world_from_body * Vec3::z()).z;
        let u = p.thrust.throttle_for_force(p.weight_n() / cos.max(0.5), 1.0);
        sim.apply_setpoint(*q_des.quaternion(), u).unwrap();
        sim.advance(0.001);
        let q = sim.true_state().q_world_from_body;
        let err = q.angle_to(&q_des);
        // Overshoot: the angle travelled beyond the target from the start.
        let travelled = q.angle_to(&UnitQuaternion::identity());
        overshoot = overshoot.max(travelled - step_rad);
        if err > 0.05 * step_rad {
            settled_at = sim.time_s() - t0;
        }
    }
    (settled_at, overshoot / step_rad)
}

#[test]
fn attitude_steps_settle_within_the_configured_time() {
    let steps = [
        ("roll 10°", UnitQuaternion::from_euler_angles(10f64.to_radians(), 0.0, 0.0), 10.0),
        ("pitch 10°", UnitQuaternion::from_euler_angles(0.0, 10f64.to_radians(), 0.0), 10.0),
        ("roll 30°", UnitQuaternion::from_euler_angles(30f64.to_radians(), 0.0, 0.0), 30.0),
    ];
    for (name, q_des, deg) in steps {
        let mut sim = calm_sim(0);
        sim.place_airborne(airborne_at(Vec3::new(0.0, 0.0, 10.0), UnitQuaternion::identity()));
        let limit = sim.params().vehicle.attitude_settling_time_s;
        let (ts, os) = settling_time(&mut sim, q_des, f64::to_radians(deg));
        eprintln!(
            "{name}: settles (5 %) in {ts:.3} s (limit {limit} s), overshoot {:.1} %",
            os * 100.0
        );
        assert!(ts <= limit, "{name}: {ts} s");
        assert!(os < 0.15, "{name}: overshoot {os}");
    }
    // Yaw is slower (PX4 yaw gain 2.8): 30° within 2 s.
    let mut sim = calm_sim(0);
    sim.place_airborne(airborne_at(Vec3::new(0.0, 0.0, 10.0), UnitQuaternion::identity()));
    let q_des = UnitQuaternion::from_euler_angles(0.0, 0.0, 30f64.to_radians());
    let (ts, _) = settling_time(&mut sim, q_des, 30f64.to_radians());
    eprintln!("yaw 30°: settles (5 %) in {ts:.3} s");
    assert!(ts < 2.0);
}

#[test]
fn battery_sag_lowers_available_thrust_as_configured() {
    let s = scenario("[sim]\nbattery_sag_per_min = 0.1\nbattery_min_fraction = 0.6\n");
    let mut sim = Simulator::from_scenario(&s, 0);
    let f_full = sim.max_thrust_n();
    assert!((sim.hover_throttle() - 0.5).abs() < 1e-12);
    sim.command(VehicleCommand::Arm).unwrap();
    for _ in 0..(60.0 / PERIOD).round() as usize {
        sim.apply_setpoint(level(), 0.0).unwrap();
        sim.advance(PERIOD);
    }
    let frac = sim.max_thrust_n() / f_full;
    eprintln!(
        "after 60 s armed at 0.1/min: max force {frac:.6} of full, hover throttle {:.4}",
        sim.hover_throttle()
    );
    assert!((frac - 0.9).abs() < 1e-9);
    assert!((sim.measured_state().battery_fraction - 0.9).abs() < 1e-9);
    assert!(sim.hover_throttle() > 0.5);
    // The motors really give 90 %: full throttle for 0.3 s (15 motor τ).
    for _ in 0..(0.3 / PERIOD).round() as usize {
        sim.apply_setpoint(level(), 1.0).unwrap();
        sim.advance(PERIOD);
    }
    let rel = sim.motor_output().thrust_n / sim.max_thrust_n();
    assert!((rel - 1.0).abs() < 1e-4, "{rel}");
    assert!(sim.max_thrust_n() / f_full < 0.9);
    // And the floor holds.
    let mut sim = Simulator::from_scenario(&s, 0);
    sim.command(VehicleCommand::Arm).unwrap();
    for _ in 0..(300.0 / 0.1) as usize {
        sim.apply_setpoint(level(), 0.0).unwrap();
        sim.advance(0.1);
    }
    assert!((sim.max_thrust_n() / f_full - 0.6).abs() < 1e-12);
}

#[test]
fn judge_flags_a_planted_contact_and_not_a_1cm_near_miss() {
    // box-a: x ∈ [4.5, 5.5], y ∈ [−0.5, 0.5], z ∈ [0, 2]; radius 0.2.
    let cases = [
        ("touching", Vec3::new(4.3, 0.0, 1.0), true),
        ("overlapping", Vec3::new(4.4, 0.0, 1.0), true),
        ("centre inside", Vec3::new(5.0, 0.0, 1.0), true),
        ("1 cm near miss (face)", Vec3::new(4.29, 0.0, 1.0), false),
        (
            "1 cm near miss (edge)",
            Vec3::new(4.5 - 0.21 / 2f64.sqrt(), 0.5 + 0.21 / 2f64.sqrt(), 1.0),
            false,
        ),
        ("1 cm above the top", Vec3::new(5.0, 0.0, 2.21), false),
    ];
    for (name, p, hit) in cases {
        let mut sim = calm_sim(0);
        sim.place_airborne(airborne_at(p, UnitQuaternion::identity()));
        let u = sim.hover_throttle();
        for _ in 0..10 {
            sim.apply_setpoint(level(), u).unwrap();
            sim.advance(PERIOD);
        }
        let summary = sim.summary();
        assert_eq!(summary.collisions, u64::from(hit), "{name}: {:?}", sim.contacts());
        assert_eq!(summary.boundary_violations, 0, "{name}");
        if hit {
            let c = &sim.contacts()[0];
            assert_eq!(c.kind, ContactKind::Obstacle);
            assert_eq!(c.what, "box-a");
            assert!((Vec3::from(c.p_world) - p).norm() < 1e-9);
        } else {
            assert!(
                (summary.min_clearance_m - 0.01).abs() < 1e-6,
                "{name}: {}",
                summary.min_clearance_m
            );
        }
    }
}

#[test]
fn judge_counts_contact_events_not_samples_and_walls_as_boundary() {
    let mut sim = calm_sim(0);
    // Drift through the box's face region: placed overlapping for many steps = one event.
    sim.place_airborne(airborne_at(Vec3::new(4.4, 0.0, 1.0), UnitQuaternion::identity()));
    let u = sim.hover_throttle();
    for _ in 0..100 {
        sim.apply_setpoint(level(), u).unwrap();
        sim.advance(PERIOD);
    }
    assert_eq!(sim.summary().collisions, 1);
    // Out, then back in: a second event.
    sim.place_airborne(airborne_at(Vec3::new(4.0, 0.0, 1.0), UnitQuaternion::identity()));
    sim.advance(PERIOD);
    sim.place_airborne(airborne_at(Vec3::new(4.4, 0.0, 1.0), UnitQuaternion::identity()));
    sim.advance(PERIOD);
    assert_eq!(sim.summary().collisions, 2);
    // Crossing the wall x = 20.
    sim.place_airborne(airborne_at(Vec3::new(19.9, 0.0, 1.0), UnitQuaternion::identity()));
    sim.advance(PERIOD);
    let s = sim.summary();
    assert_eq!(s.boundary_violations, 1);
    let c = sim.contacts().last().unwrap();
    assert_eq!((c.what.as_str(), c.face), ("boundary", Some("x-max")));
}

#[test]
fn ground_contact_never_lets_z_below_zero_and_standing_is_no_violation() {
    let mut sim = calm_sim(0);
    assert!(sim.is_landed());
    assert_eq!(sim.true_state().p_world.z, 0.0);
    // Armed on the ground below hover thrust: stays put.
    sim.command(VehicleCommand::Arm).unwrap();
    for _ in 0..125 {
        sim.apply_setpoint(level(), 0.45).unwrap();
        sim.advance(PERIOD);
        assert_eq!(sim.true_state().p_world.z, 0.0);
    }
    assert!(sim.is_landed());
    // Above hover: lifts off and climbs.
    for _ in 0..125 {
        sim.apply_setpoint(level(), 0.6).unwrap();
        sim.advance(PERIOD);
    }
    assert!(!sim.is_landed());
    let z = sim.true_state().p_world.z;
    assert!(z > 0.3, "climbed to {z}");
    // Cut to idle: falls, touches down, rests — never below the floor.
    let mut touchdown_speed: f64 = 0.0;
    for _ in 0..3000 {
        sim.apply_setpoint(level(), 0.0).unwrap();
        touchdown_speed = touchdown_speed.max(-sim.true_state().v_world.z);
        sim.advance(0.001);
        assert!(sim.true_state().p_world.z >= 0.0);
    }
    assert!(sim.is_landed());
    assert_eq!(sim.true_state().v_world, Vec3::zeros());
    // Standing, lifting off and a gentle landing are not violations;
    // this drop from ~0.5 m hits at ~3 m/s: a crash into the floor.
    let s = sim.summary();
    eprintln!("drop: touchdown at {touchdown_speed:.2} m/s, violations {}", s.boundary_violations);
    assert_eq!(s.boundary_violations, 1);
    assert_eq!(sim.contacts()[0].face, Some("floor"));
    assert_eq!(s.collisions, 0);
    // Disarm is accepted on the ground.
    sim.command(VehicleCommand::Disarm).unwrap();
    assert!(!sim.is_armed());
}

#[test]
fn disarmed_gives_no_thrust_disarm_in_air_is_refused_kill_is_not() {
    let mut sim = calm_sim(0);
    for _ in 0..50 {
        sim.apply_setpoint(level(), 1.0).unwrap();
        sim.advance(PERIOD);
    }
    assert_eq!(sim.motor_output().thrust_n, 0.0);
    assert!(sim.is_landed());
    sim.place_airborne(airborne_at(Vec3::new(0.0, 0.0, 5.0), UnitQuaternion::identity()));
    assert_eq!(sim.command(VehicleCommand::Disarm), Err(rrtqx_sim::CommandRejected::Airborne));
    assert!(sim.is_armed());
    sim.command(VehicleCommand::Kill).unwrap();
    assert!(!sim.is_armed());
    sim.advance(0.5);
    assert!(sim.true_state().v_world.z < -4.0);
}

#[test]
fn invalid_setpoints_are_rejected_counted_and_the_last_valid_kept() {
    let mut a = calm_sim(3);
    let mut b = calm_sim(3);
    for sim in [&mut a, &mut b] {
        sim.place_airborne(airborne_at(Vec3::new(0.0, 0.0, 1.0), UnitQuaternion::identity()));
    }
    let good = UnitQuaternion::from_euler_angles(0.05, 0.0, 0.0);
    let bad: [(Quaternion<f64>, f64); 6] = [
        (Quaternion::new(f64::NAN, 0.0, 0.0, 0.0), 0.5),
        (Quaternion::new(1.0, f64::INFINITY, 0.0, 0.0), 0.5),
        (Quaternion::new(1.01, 0.0, 0.0, 0.0), 0.5),
        (level(), 1.5),
        (level(), -0.1),
        (level(), f64::NAN),
    ];
    for k in 0..250 {
        for sim in [&mut a, &mut b] {
            sim.apply_setpoint(*good.quaternion(), 0.52).unwrap();
        }
        let (q, u) = bad[k % bad.len()];
        assert!(b.apply_setpoint(q, u).is_err());
        assert_eq!(b.setpoint(), a.setpoint());
        a.advance(PERIOD);
        b.advance(PERIOD);
    }
    // Within tolerance is accepted (and normalised).
    assert!(b.apply_setpoint(Quaternion::new(1.0005, 0.0, 0.0, 0.0), 0.5).is_ok());
    assert_eq!(a.true_state(), b.true_state(), "rejected set-points change nothing");
    let s = b.summary();
    assert_eq!((s.setpoints_received, s.setpoints_rejected), (501, 250));
    assert_eq!(a.summary().setpoints_rejected, 0);
}

#[test]
fn offboard_loss_triggers_after_half_a_second_and_descends_then_disarms() {
    let mut sim = calm_sim(0);
    sim.place_airborne(airborne_at(Vec3::new(0.0, 0.0, 1.0), UnitQuaternion::identity()));
    let u = sim.hover_throttle();
    for _ in 0..125 {
        sim.apply_setpoint(level(), u).unwrap();
        sim.advance(PERIOD);
    }
    sim.apply_setpoint(level(), u).unwrap();
    let last = sim.time_s();
    sim.advance(0.499);
    assert!(!sim.in_offboard_loss(), "not yet at {:.3} s", sim.time_s() - last);
    sim.advance(0.002);
    assert!(sim.in_offboard_loss());
    assert!(sim.measured_state().offboard_loss);
    assert_eq!(sim.summary().offboard_loss_events, 1);
    // Level, descending at ~0.5 m/s.
    sim.advance(1.0);
    let s = *sim.true_state();
    eprintln!(
        "failsafe after 1 s: v_z {:.3} m/s, z {:.3} m, tilt {:.2e} rad",
        s.v_world.z,
        s.p_world.z,
        s.q_world_from_body.angle()
    );
    assert!((s.v_world.z + 0.5).abs() < 0.05, "v_z {}", s.v_world.z);
    assert!(s.q_world_from_body.angle() < 1e-3);
    // Touchdown in failsafe → disarmed, gently (no crash).
    sim.advance(2.0);
    assert!(sim.is_landed());
    assert!(!sim.is_armed());
    let summary = sim.summary();
    assert_eq!((summary.offboard_loss_events, summary.boundary_violations), (1, 0));
}

#[test]
fn a_valid_setpoint_ends_the_offboard_loss() {
    let mut sim = calm_sim(0);
    sim.place_airborne(airborne_at(Vec3::new(0.0, 0.0, 5.0), UnitQuaternion::identity()));
    sim.advance(0.8);
    assert!(sim.in_offboard_loss());
    // A rejected one does not.
    assert!(sim.apply_setpoint(level(), f64::NAN).is_err());
    assert!(sim.in_offboard_loss());
    let u = sim.hover_throttle();
    sim.apply_setpoint(level(), u).unwrap();
    assert!(!sim.in_offboard_loss());
    sim.advance(0.3);
    assert!(!sim.in_offboard_loss());
    sim.advance(0.3);
    assert!(sim.in_offboard_loss());
    assert_eq!(sim.summary().offboard_loss_events, 2);
}

fn gusty_noisy_run(seed: u64) -> (Vec<[f64; 6]>, String) {
    let s = scenario(
        "[sim]\ngust_std = 0.4\ngust_tau_s = 0.5\nposition_noise_m = 0.01\nvelocity_noise_mps = 0.02\nlatency_ms = 16\nbattery_sag_per_min = 0.05\n",
    );
    let mut sim = Simulator::from_scenario(&s, seed);
    sim.command(VehicleCommand::Arm).unwrap();
    let mut trace = Vec::new();
    for _ in 0..500 {
        let m = sim.measured_state();
        // A crude altitude + position hold on the measured state.
        let e = Vec3::new(0.0, 0.0, 1.0) - m.p_world;
        let a = e * 2.0 - m.v_world * 2.5 + Vec3::new(0.0, 0.0, G);
        let z_b = a.normalize();
        let q = UnitQuaternion::rotation_between(&Vec3::z(), &z_b)
            .unwrap_or_else(UnitQuaternion::identity);
        let p = sim.params().vehicle.clone();
        let u = p.thrust.throttle_for_force(p.mass_kg * a.norm(), m.battery_fraction);
        sim.apply_setpoint(*q.quaternion(), u).unwrap();
        sim.advance(PERIOD);
        trace.push([m.p_world.x, m.p_world.y, m.p_world.z, m.v_world.x, m.v_world.y, m.v_world.z]);
    }
    (trace, serde_json::to_string(&sim.summary()).unwrap())
}

#[test]
fn same_seed_same_run_other_seed_other_run() {
    let (a, sa) = gusty_noisy_run(42);
    let (b, sb) = gusty_noisy_run(42);
    let (c, _) = gusty_noisy_run(43);
    assert_eq!(a, b);
    assert_eq!(sa, sb);
    assert_ne!(a, c);
    // It flew: near 1 m at the end despite gusts.
    let z = a.last().unwrap()[2];
    assert!((z - 1.0).abs() < 0.2, "z {z}");
}

#[test]
fn measured_state_is_delayed_by_the_latency_and_noisy_as_configured() {
    let s = scenario("[sim]\nlatency_ms = 20\nposition_noise_m = 0.05\n");
    let mut sim = Simulator::from_scenario(&s, 9);
    sim.place_airborne(airborne_at(Vec3::new(0.0, 0.0, 10.0), UnitQuaternion::identity()));
    sim.command(VehicleCommand::Kill).unwrap();
    let (mut sum, mut sq, mut n) = (0.0, 0.0, 0);
    for _ in 0..100 {
        sim.advance(PERIOD);
        let m = sim.measured_state();
        // Always exactly 20 ms old (the delay line starts full).
        let expect_stamp = sim.time_s() - 0.020;
        assert!((m.stamp_s - expect_stamp).abs() < 1e-9, "{} {}", m.stamp_s, sim.time_s());
        // Free fall: z(t) known exactly; the noise is what is left.
        let t = m.stamp_s;
        let drag_free = 10.0 - 0.5 * G * t * t;
        let e = m.p_world.x;
        sum += e;
        sq += e * e;
        n += 1;
        assert!((m.p_world.z - drag_free).abs() < 0.3);
    }
    let std = (sq / n as f64 - (sum / n as f64).powi(2)).sqrt();
    assert!((std - 0.05).abs() < 0.015, "noise std {std}");
}

#[test]
fn moving_obstacles_move_reflect_and_are_tracked() {
    let s = scenario(
        "[[obstacle]]\nid = \"mover\"\nkind = \"sphere\"\ncenter = [18.0, 5.0, 2.0]\nradius = 0.3\nvelocity = [1.0, 0.0, 0.0]\n",
    );
    let mut sim = Simulator::from_scenario(&s, 0);
    assert_eq!(sim.tracked_obstacles().len(), 1);
    sim.advance(3.0);
    let o = &sim.tracked_obstacles()[0];
    assert!((o.center[0] - 19.0).abs() < 1e-9, "{:?}", o.center);
    assert_eq!(o.velocity, [-1.0, 0.0, 0.0]);
    assert_eq!(sim.obstacles()[0].center, [5.0, 0.0, 1.0], "static stays");
}

#[test]
fn summary_has_exactly_the_contract_fields() {
    let sim = calm_sim(0);
    let v = serde_json::to_value(sim.summary()).unwrap();
    let mut keys: Vec<_> = v.as_object().unwrap().keys().cloned().collect();
    keys.sort();
    assert_eq!(
        keys,
        [
            "boundary_violations",
            "collisions",
            "min_clearance_m",
            "offboard_loss_events",
            "setpoints_received",
            "setpoints_rejected",
            "sim_time_s"
        ]
    );
    assert!(v["min_clearance_m"].is_f64());
}

#[test]
fn steady_wind_acts_through_drag_on_the_air_relative_velocity() {
    let s = scenario("");
    let mut params = SimParams::from_scenario(&s).calm();
    params.wind.steady_world = Vec3::new(1.0, -0.5, 0.0);
    let mut sim = Simulator::with_params(&s, params.clone(), 0);
    sim.place_airborne(airborne_at(Vec3::new(0.0, 0.0, 10.0), UnitQuaternion::identity()));
    let u = sim.hover_throttle();
    // Level at hover thrust: the horizontal drag is (c_rotor + c_linear)·(w − v),
    // so v relaxes to the wind with τ = m / (c_rotor + c_linear).
    let v = &params.vehicle;
    let tau = v.mass_kg / (v.rotor_drag_nspm + v.linear_drag_nspm);
    let t = 2.0;
    for _ in 0..(t / PERIOD).round() as usize {
        sim.apply_setpoint(level(), u).unwrap();
        sim.advance(PERIOD);
    }
    let vx = sim.true_state().v_world.x;
    let expect = 1.0 * (1.0 - (-t / tau).exp());
    eprintln!(
        "wind: v_x after {t} s = {vx:.4} m/s, first-order drag model {expect:.4} (τ = {tau:.3} s)"
    );
    assert!((vx - expect).abs() < 0.01 * expect, "{vx} vs {expect}");
    for _ in 0..(20.0 / PERIOD) as usize {
        sim.apply_setpoint(level(), u).unwrap();
        sim.advance(PERIOD);
    }
    let vel = sim.true_state().v_world;
    assert!((vel - Vec3::new(1.0, -0.5, 0.0)).norm() < 1e-3, "drifts with the wind: {vel}");
    assert!((sim.wind_world() - params.wind.steady_world).norm() < 1e-12);
}

#[test]
fn motors_lag_a_throttle_step_by_their_time_constant() {
    let mut sim = calm_sim(0);
    sim.place_airborne(airborne_at(Vec3::new(0.0, 0.0, 10.0), UnitQuaternion::identity()));
    let p = sim.params().vehicle.clone();
    let (f0, f1) = (p.thrust.force_n(0.5, 1.0), p.thrust.force_n(0.7, 1.0));
    let tau = p.motor_tau_s;
    let n = (tau / 0.001).round() as usize;
    for _ in 0..n {
        sim.apply_setpoint(level(), 0.7).unwrap();
        sim.advance(0.001);
    }
    let f = sim.motor_output().thrust_n;
    let expect = f0 + (f1 - f0) * (1.0 - (-1.0f64).exp());
    eprintln!("motor lag: after τ = {tau} s, thrust {f:.4} N (first-order {expect:.4} N)");
    assert!((f - expect).abs() < 1e-9 * f1);
}

#[test]
fn armed_without_setpoints_the_failsafe_disarms_on_the_ground() {
    let mut sim = calm_sim(0);
    sim.command(VehicleCommand::Arm).unwrap();
    sim.advance(0.49);
    assert!(sim.is_armed());
    sim.advance(0.02);
    assert!(!sim.is_armed(), "offboard loss on the ground → disarmed");
    assert_eq!(sim.summary().offboard_loss_events, 1);
    assert_eq!(sim.true_state().p_world.z, 0.0);
}

#[test]
fn true_obstacles_can_be_added_moved_and_removed() {
    let mut sim = calm_sim(0);
    sim.place_airborne(airborne_at(Vec3::new(0.0, 0.0, 1.0), UnitQuaternion::identity()));
    let u = sim.hover_throttle();
    let drop = rrtqx_common::geometry::Obstacle::new(
        "drop-1",
        rrtqx_common::geometry::Shape::Sphere { radius: 0.5 },
        Vec3::new(0.0, 0.0, 1.71),
    );
    sim.upsert_obstacle(drop.clone());
    sim.apply_setpoint(level(), u).unwrap();
    sim.advance(PERIOD);
    assert_eq!(sim.summary().collisions, 0, "1 cm clear");
    assert!((sim.summary().min_clearance_m - 0.01).abs() < 1e-6);
    let mut moved = drop;
    moved.center = [0.0, 0.0, 1.6];
    sim.upsert_obstacle(moved);
    sim.apply_setpoint(level(), u).unwrap();
    sim.advance(PERIOD);
    assert_eq!(sim.summary().collisions, 1);
    assert_eq!(sim.contacts()[0].what, "drop-1");
    assert!(sim.remove_obstacle("drop-1"));
    assert!(!sim.remove_obstacle("drop-1"));
    sim.apply_setpoint(level(), u).unwrap();
    sim.advance(PERIOD);
    assert_eq!(sim.obstacles().len(), 1);
    assert_eq!(sim.summary().collisions, 1);
}

/// An operator's edit reaches the world by air's rule: one outside the
/// arena, or of an obstacle that is not there, changes nothing and says why.
#[test]
fn the_world_refuses_the_edits_the_map_refuses() {
    use rrtqx_common::geometry::{Obstacle, Shape};
    use rrtqx_common::msg::MapEdit;
    let mut sim = calm_sim(0);
    let ball =
        |x: f64| Obstacle::new("drop", Shape::Sphere { radius: 0.3 }, Vec3::new(x, 0.0, 1.0));
    let outside = sim.apply_map_edit(&MapEdit::Upsert(ball(50.0))).unwrap_err();
    assert!(outside.contains("outside the arena"), "{outside}");
    assert_eq!(sim.obstacles().len(), 1, "nothing added");
    sim.apply_map_edit(&MapEdit::Upsert(ball(3.0))).unwrap();
    assert_eq!(sim.obstacles().len(), 2);
    assert!(sim.apply_map_edit(&MapEdit::Upsert(ball(50.0))).is_err());
    assert_eq!(sim.obstacles()[1].center, [3.0, 0.0, 1.0], "not moved outside");
    let none = sim.apply_map_edit(&MapEdit::Remove { id: "nosuch".into() }).unwrap_err();
    assert_eq!(none, "no obstacle 'nosuch'");
    sim.apply_map_edit(&MapEdit::Remove { id: "drop".into() }).unwrap();
    assert_eq!(sim.obstacles().len(), 1);
    // one the operator adds moving stays the operator's to move and remove
    let mut moving = ball(3.0);
    moving.velocity = [0.0, 1.0, 0.0];
    sim.apply_map_edit(&MapEdit::Upsert(moving.clone())).unwrap();
    moving.center = [4.0, 0.0, 1.0];
    sim.apply_map_edit(&MapEdit::Upsert(moving)).unwrap();
    sim.apply_map_edit(&MapEdit::Remove { id: "drop".into() }).unwrap();
    assert_eq!(sim.obstacles().len(), 1);
}

#[test]
fn the_rate_integrator_trims_an_offset_centre_of_gravity() {
    let s = scenario("");
    let mut params = SimParams::from_scenario(&s).calm();
    // 5 mm to the left: the thrust rolls the vehicle right (−x torque).
    params.vehicle.cog_offset_body_m = Vec3::new(0.0, -0.005, 0.0);
    let mut sim = Simulator::with_params(&s, params, 0);
    sim.place_airborne(airborne_at(Vec3::new(0.0, 0.0, 10.0), UnitQuaternion::identity()));
    let u = sim.hover_throttle();
    let mut worst: f64 = 0.0;
    for _ in 0..(5.0 / PERIOD) as usize {
        sim.apply_setpoint(level(), u).unwrap();
        sim.advance(PERIOD);
        worst = worst.max(sim.true_state().q_world_from_body.angle());
    }
    let end = sim.true_state().q_world_from_body.angle();
    eprintln!(
        "cog offset 5 mm: worst tilt {:.2}°, after 5 s {:.4}°",
        worst.to_degrees(),
        end.to_degrees()
    );
    assert!(worst > 0.1f64.to_radians(), "the offset is felt");
    assert!(end < 0.05f64.to_radians(), "and trimmed out: {}", end.to_degrees());
}

#[test]
fn a_closed_loop_takeoff_hover_and_landing_in_the_lab_is_clean() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/lab-21-boxes.toml");
    let s = Scenario::load(&path).expect("lab scenario");
    let mut sim = Simulator::from_scenario(&s, 11);
    sim.command(VehicleCommand::Arm).unwrap();
    let p = sim.params().vehicle.clone();
    let mut phase_landing = false;
    let mut max_z: f64 = 0.0;
    for k in 0..(12.0 / PERIOD) as usize {
        let m = sim.measured_state();
        let t = k as f64 * PERIOD;
        if t > 6.0 {
            phase_landing = true;
        }
        // Velocity-reference PD: climb to 1 m, hold, then descend at 0.3 m/s.
        let v_ref = if phase_landing {
            Vec3::new(0.0, 0.0, -0.3)
        } else {
            Vec3::new(0.0, 0.0, (1.0 - m.p_world.z).clamp(-0.5, 0.5) * 1.5)
        };
        let a = (v_ref - m.v_world) * 3.0 - Vec3::new(m.p_world.x, m.p_world.y, 0.0) * 2.0
            + Vec3::new(0.0, 0.0, G);
        let q = UnitQuaternion::rotation_between(&Vec3::z(), &a.normalize())
            .unwrap_or_else(UnitQuaternion::identity);
        let u = if phase_landing && m.landed {
            0.0
        } else {
            p.thrust.throttle_for_force(p.mass_kg * a.norm(), m.battery_fraction)
        };
        sim.apply_setpoint(*q.quaternion(), u).unwrap();
        sim.advance(PERIOD);
        max_z = max_z.max(sim.true_state().p_world.z);
    }
    let summary = sim.summary();
    eprintln!("lab hop: max z {max_z:.3} m, {summary:?}");
    assert!((max_z - 1.0).abs() < 0.05, "held ~1 m: {max_z}");
    assert!(sim.is_landed());
    assert_eq!((summary.collisions, summary.boundary_violations), (0, 0), "{:?}", sim.contacts());
    assert_eq!(summary.offboard_loss_events, 0);
    // Nearest box: box-01 at y = 1.2192, half-width 0.20955, radius 0.2.
    assert!((summary.min_clearance_m - (1.2192 - 0.20955 - 0.2)).abs() < 0.02);
    sim.command(VehicleCommand::Disarm).unwrap();
    assert!(!sim.is_armed());
}
