//! Property tests: the tracker's output is never NaN and always within its
//! limits, whatever the inputs; svec identities hold.

use nalgebra::{Quaternion, SMatrix, SVector, UnitQuaternion, Vector3};
use proptest::prelude::*;
use rrtqx_air::control::svec::{smat, svec};
use rrtqx_air::control::{StateEstimate, Tracker, TrackerParams};

fn wild() -> impl Strategy<Value = f64> {
    prop_oneof![
        -1e3..1e3f64,
        -1e12..1e12f64,
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(0.0),
        Just(1e300),
    ]
}

fn check_cmd(
    tr: &Tracker,
    cmd: &rrtqx_air::control::AttitudeThrustCmd,
    st: &rrtqx_air::control::TrackerStatus,
) {
    let q = cmd.q_des_world_from_body;
    assert!(q.coords.iter().all(|v| v.is_finite()));
    assert!((q.coords.norm() - 1.0).abs() < 1e-9);
    assert!(cmd.thrust_normalised.is_finite());
    assert!((0.0..=1.0).contains(&cmd.thrust_normalised));
    let z = q * Vector3::z();
    let tilt = z.z.clamp(-1.0, 1.0).acos().to_degrees();
    assert!(tilt <= tr.params().limits.max_tilt_deg + 1e-6, "tilt {tilt}");
    assert!(st.q_hat.is_finite() && st.e_c1.is_finite() && st.e_c2.is_finite());
    assert!(st.e_a.iter().all(|v| v.is_finite()));
    assert!(st.u_world.iter().all(|v| v.is_finite()));
    assert!(tr.learner().critic_weights().iter().all(|v| v.is_finite()));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn output_is_never_nan(
        steps in proptest::collection::vec((wild(), wild(), wild(), wild(), wild(), wild(), wild(), wild(), wild(), wild(), 0.0..0.2f64), 1..40),
        p_ref in (wild(), wild(), wild()),
    ) {
        let mut params = TrackerParams::default();
        params.learning.probing_amplitude = 1.0;
        let mut tr = Tracker::new(params).unwrap();
        tr.set_reference(Vector3::new(p_ref.0, p_ref.1, p_ref.2), 0.0);
        let mut t = 0.0;
        for (px, py, pz, vx, vy, vz, qw, qx, qy, qz, dt) in steps {
            t += dt;
            let q = UnitQuaternion::new_unchecked(Quaternion::new(qw, qx, qy, qz));
            let state = StateEstimate { p_world: Vector3::new(px, py, pz), v_world: Vector3::new(vx, vy, vz), q_world_from_body: q };
            let (cmd, st) = tr.update(t, &state);
            check_cmd(&tr, &cmd, &st);
        }
    }

    #[test]
    fn learning_on_large_errors_stays_finite(
        err in proptest::collection::vec(-50.0..50.0f64, 6),
        n in 50usize..400,
    ) {
        let mut params = TrackerParams::default();
        params.learning.probing_amplitude = 2.0;
        params.learning.alpha_c = 1e4;
        params.learning.alpha_a = 1e3;
        params.learning.critic_basis_scale = 1.0;
        let mut tr = Tracker::new(params).unwrap();
        tr.set_reference(Vector3::new(0.0, 0.0, 10.0), 0.0);
        for i in 0..n {
            let t = i as f64 * 0.008;
            let s = (t * 3.0).sin();
            let state = StateEstimate {
                p_world: Vector3::new(err[0] * s, err[1], 10.0 + err[2] * s),
                v_world: Vector3::new(err[3], err[4] * s, err[5]),
                q_world_from_body: UnitQuaternion::from_euler_angles(0.1 * s, 0.0, 0.0),
            };
            let (cmd, st) = tr.update(t, &state);
            check_cmd(&tr, &cmd, &st);
        }
    }

    #[test]
    fn svec_trace_identity(a in proptest::collection::vec(-10.0..10.0f64, 81), b in proptest::collection::vec(-10.0..10.0f64, 81)) {
        let a = SMatrix::<f64, 9, 9>::from_column_slice(&a);
        let b = SMatrix::<f64, 9, 9>::from_column_slice(&b);
        let (a, b) = (a + a.transpose(), b + b.transpose());
        let sa: SVector<f64, 45> = svec(&a);
        let sb: SVector<f64, 45> = svec(&b);
        prop_assert!((sa.dot(&sb) - (a * b).trace()).abs() < 1e-9 * (1.0 + (a * b).trace().abs()));
        let back: SMatrix<f64, 9, 9> = smat(&sa);
        prop_assert!((back - a).norm() < 1e-9);
    }
}

#[test]
fn diverging_weights_trip_the_fallback() {
    let mut params = TrackerParams::default();
    params.learning.weight_bound = 1e3;
    params.learning.alpha_c = 1e6;
    params.learning.critic_basis_scale = 1.0;
    params.learning.critic_normalisation_power = 1;
    let mut tr = Tracker::new(params).unwrap();
    tr.set_reference(Vector3::new(0.0, 0.0, 10.0), 0.0);
    let mut tripped = false;
    for i in 0..2000 {
        let t = i as f64 * 0.008;
        let state = StateEstimate {
            p_world: Vector3::new(30.0 * (t * 5.0).sin(), 0.0, 10.0),
            v_world: Vector3::new(150.0 * (t * 5.0).cos(), 0.0, 0.0),
            q_world_from_body: UnitQuaternion::identity(),
        };
        let (cmd, st) = tr.update(t, &state);
        check_cmd(&tr, &cmd, &st);
        if tripped {
            // the fallback is the initial PD law, learning off, latched
            assert!(st.fallback && !st.learning);
            assert_eq!(tr.learner().actor_gain(0.5), tr.learner().initial_gain());
        }
        tripped |= st.fallback;
    }
    assert!(tripped, "weights never exceeded the bound");
    // a new waypoint does not clear it (the fallback does not re-arm at
    // every waypoint)
    tr.set_reference(Vector3::new(0.0, 0.0, 5.0), 20.0);
    assert!(tr.learner().fallback());
}
