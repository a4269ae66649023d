//! rrtqx-sim as a real child process over Zenoh on loopback: state rate,
//! a hover-climb flown by a test peer, the offboard-loss descent, and a NaN
//! set-point counted as rejected with the vehicle unaffected.

mod support;

use rrtqx_common::link::Qos;
use rrtqx_common::msg::{AttitudeThrust, VehicleCommand, VehicleState};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use support::*;

#[derive(Default)]
struct Seen {
    states: Vec<(Instant, VehicleState)>,
}

impl Seen {
    fn last(&self) -> Option<VehicleState> {
        self.states.last().map(|(_, s)| s.clone())
    }
}

#[test]
fn sim_flies_for_a_test_peer_and_fails_safe() {
    let port = free_port();
    let summary_path = std::env::temp_dir().join(format!("rrtqx-sim-link-{port}.json"));
    let mut args: Vec<String> = vec![
        "--scenario".into(),
        repo_path("scenarios/lab-21-boxes.toml").display().to_string(),
        "--summary-json".into(),
        summary_path.display().to_string(),
    ];
    args.extend(link_flags(Some(port), &[]));
    let sim = ChildGuard::spawn("rrtqx-sim", &args);

    let link = test_link(None, &[port]);
    let keys = link.keys().clone();
    let seen = Arc::new(Mutex::new(Seen::default()));
    let sink = seen.clone();
    let _sub = link
        .subscribe::<VehicleState, _>(&keys.vehicle_state(), move |s| {
            sink.lock().unwrap().states.push((Instant::now(), s));
        })
        .unwrap();
    let sp_pub = link.publisher::<AttitudeThrust>(&keys.vehicle_setpoint(), Qos::Control).unwrap();
    let cmd_pub = link.publisher::<VehicleCommand>(&keys.vehicle_command(), Qos::Command).unwrap();

    // 1. States arrive at >= 120 Hz.
    assert!(
        wait_until(Duration::from_secs(10), || seen.lock().unwrap().states.len() > 10),
        "no vehicle state from rrtqx-sim within 10 s"
    );
    let n0 = seen.lock().unwrap().states.len();
    std::thread::sleep(Duration::from_secs(2));
    let rate = {
        let s = seen.lock().unwrap();
        let (t0, _) = s.states[n0 - 1];
        let (t1, _) = *s.states.last().unwrap();
        (s.states.len() - n0) as f64 / (t1 - t0).as_secs_f64()
    };
    assert!(rate >= 120.0, "vehicle state rate {rate:.1} Hz < 120 Hz");
    let on_ground = seen.lock().unwrap().last().unwrap();
    assert!(on_ground.landed && !on_ground.armed);
    assert!(on_ground.p_world[2].abs() < 1e-6);

    // 2. Arm and fly a hover-climb to 1 m with a PID on altitude (the peer
    //    knows nothing of the vehicle but that hover is near half throttle).
    cmd_pub.put(&VehicleCommand::Arm).unwrap();
    let level = [1.0, 0.0, 0.0, 0.0];
    let mut integral = 0.0;
    let mut fly = |duration: Duration, target_z: f64, bad: bool| -> (f64, f64, bool) {
        let start = Instant::now();
        let (mut zmin, mut zmax, mut lost) = (f64::INFINITY, f64::NEG_INFINITY, false);
        while start.elapsed() < duration {
            let s = seen.lock().unwrap().last().unwrap();
            let (z, vz) = (s.p_world[2], s.v_world[2]);
            integral += (target_z - z) * 0.008;
            let thrust =
                (0.5 + 0.15 * (target_z - z) - 0.12 * vz + 0.05 * integral).clamp(0.0, 1.0);
            let sp = AttitudeThrust {
                seq: s.seq,
                stamp_s: s.stamp_s,
                q_world_from_body: if bad { [f64::NAN; 4] } else { level },
                thrust,
            };
            sp_pub.put(&sp).unwrap();
            zmin = zmin.min(z);
            zmax = zmax.max(z);
            lost |= s.offboard_loss;
            std::thread::sleep(Duration::from_millis(8));
        }
        (zmin, zmax, lost)
    };
    let (_, zmax_climb, lost) = fly(Duration::from_secs(6), 0.7, false);
    assert!(!lost, "offboard loss while streaming set-points");
    assert!(zmax_climb > 0.55, "did not climb: max z {zmax_climb:.3}");
    let (zmin, zmax, _) = fly(Duration::from_secs(2), 0.7, false);
    assert!(zmin > 0.5 && zmax < 0.9, "altitude hold band {zmin:.3}..{zmax:.3}");
    let held = seen.lock().unwrap().last().unwrap();
    assert!(held.armed && !held.landed);

    // 3. NaN set-points for 0.3 s (< the 0.5 s offboard timeout): rejected,
    //    the last valid set-point stays in force, no failsafe.
    let before = seen.lock().unwrap().last().unwrap().p_world[2];
    let (zmin, zmax, lost) = fly(Duration::from_millis(300), 0.7, true);
    assert!(!lost, "NaN set-points must not look like a valid stream or trip the failsafe early");
    assert!(
        (zmin - before).abs() < 0.15 && (zmax - before).abs() < 0.15,
        "vehicle disturbed by NaN set-points: {zmin:.3}..{zmax:.3} from {before:.3}"
    );
    let (zmin, _, _) = fly(Duration::from_secs(1), 0.7, false);
    assert!(zmin > 0.5);

    // 4. Silence: after 0.5 s the vehicle flags offboard loss and descends.
    let silent_from = Instant::now();
    assert!(
        wait_until(Duration::from_secs(3), || seen.lock().unwrap().last().unwrap().offboard_loss),
        "no offboard-loss flag within 3 s of silence"
    );
    let flagged_after = silent_from.elapsed().as_secs_f64();
    assert!(flagged_after >= 0.4, "offboard loss flagged too early: {flagged_after:.2} s");
    let z_at_loss = seen.lock().unwrap().last().unwrap().p_world[2];
    std::thread::sleep(Duration::from_millis(800));
    let s = seen.lock().unwrap().last().unwrap();
    assert!(s.v_world[2] < -0.1, "not descending in failsafe: vz {:.3}", s.v_world[2]);
    assert!(
        s.p_world[2] < z_at_loss - 0.1,
        "altitude {:.3} not below {z_at_loss:.3}",
        s.p_world[2]
    );

    // 5. Clean exit on SIGTERM with the judge's summary.
    let (status, stdout) = sim.terminate(Duration::from_secs(10));
    assert!(status.success(), "rrtqx-sim exit {status:?}");
    let text = std::fs::read_to_string(&summary_path).expect("summary written at SIGTERM");
    let _ = std::fs::remove_file(&summary_path);
    let summary: serde_json::Value = serde_json::from_str(&text).unwrap();
    assert_eq!(stdout.trim(), text.trim());
    for key in [
        "collisions",
        "boundary_violations",
        "min_clearance_m",
        "sim_time_s",
        "setpoints_received",
        "setpoints_rejected",
        "offboard_loss_events",
    ] {
        assert!(summary.get(key).is_some(), "summary lacks {key}: {text}");
    }
    assert_eq!(summary["collisions"], 0, "{text}");
    assert_eq!(summary["boundary_violations"], 0, "{text}");
    assert!(summary["setpoints_rejected"].as_u64().unwrap() >= 10, "{text}");
    assert!(summary["offboard_loss_events"].as_u64().unwrap() >= 1, "{text}");
    assert!(summary["setpoints_received"].as_u64().unwrap() > 500, "{text}");
}
