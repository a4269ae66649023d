//! `rrtqx-sim --lockstep`: the sim steps one state period per answered
//! state, so a peer that answers at once runs faster than real time, every
//! state is answered in order, and the same seed gives the same flight.

mod support;

use rrtqx_common::link::Qos;
use rrtqx_common::msg::{AttitudeThrust, VehicleCommand, VehicleState};
use std::sync::mpsc;
use std::time::{Duration, Instant};
use support::*;

/// Run a 4 s lockstep flight at constant climb throttle; returns the states
/// seen and the wall time it took.
fn lockstep_flight(seed: u64) -> (Vec<VehicleState>, Duration) {
    let port = free_port();
    let mut args: Vec<String> = vec![
        "--scenario".into(),
        repo_path("scenarios/lab-21-boxes.toml").display().to_string(),
        "--lockstep".into(),
        "--duration".into(),
        "4".into(),
        "--seed".into(),
        seed.to_string(),
        // Generous: a missed answer must show up as a gap, not a stall.
        "--lockstep-timeout-ms".into(),
        "2000".into(),
    ];
    args.extend(link_flags(Some(port), &[]));
    let mut sim = ChildGuard::spawn("rrtqx-sim", &args);
    let link = test_link(None, &[port]);
    let keys = link.keys().clone();
    let (tx, rx) = mpsc::sync_channel::<VehicleState>(4096);
    let _sub = link
        .subscribe::<VehicleState, _>(&keys.vehicle_state(), move |s| {
            let _ = tx.try_send(s);
        })
        .unwrap();
    let sp_pub = link.publisher::<AttitudeThrust>(&keys.vehicle_setpoint(), Qos::Control).unwrap();
    let cmd_pub = link.publisher::<VehicleCommand>(&keys.vehicle_command(), Qos::Command).unwrap();

    let mut states = Vec::new();
    let first = rx.recv_timeout(Duration::from_secs(10)).expect("first state within 10 s");
    cmd_pub.put(&VehicleCommand::Arm).unwrap();
    // Give the command a head start over the first set-point (both on loopback).
    std::thread::sleep(Duration::from_millis(100));
    let started = Instant::now();
    let mut last_state_at = started;
    let mut next = Some(first);
    while let Some(s) = next {
        last_state_at = Instant::now();
        let sp = AttitudeThrust {
            seq: s.seq,
            stamp_s: s.stamp_s,
            q_world_from_body: [1.0, 0.0, 0.0, 0.0],
            thrust: 0.56,
        };
        sp_pub.put(&sp).unwrap();
        // Before its clock starts the sim repeats its first state.
        if states.last().is_none_or(|l: &VehicleState| s.seq > l.seq) {
            states.push(s);
        }
        next = rx.recv_timeout(Duration::from_secs(3)).ok();
        if states.len() >= 500 {
            break;
        }
    }
    let wall = last_state_at - started;
    let status = wait_bounded(sim.child.as_mut().unwrap(), Duration::from_secs(10));
    assert!(status.is_some_and(|s| s.success()), "lockstep sim did not end cleanly");
    (states, wall)
}

#[test]
fn lockstep_is_ordered_fast_and_deterministic() {
    let (a, wall) = lockstep_flight(7);
    // 4 s at 125 Hz: 500 states, numbered without gaps, one period apart.
    assert_eq!(a.len(), 500, "states of a 4 s lockstep run");
    assert_eq!(a[0].seq, 0);
    for w in a.windows(2) {
        assert_eq!(w[1].seq, w[0].seq + 1, "sequence gap");
        assert!((w[1].stamp_s - w[0].stamp_s - 0.008).abs() < 1e-9, "stamps not one period apart");
    }
    assert!(wall < Duration::from_secs(4), "lockstep slower than real time: {wall:?}");
    // The climb happened.
    assert!(a.last().unwrap().p_world[2] > 0.3, "z {}", a.last().unwrap().p_world[2]);

    let (b, _) = lockstep_flight(7);
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.p_world, y.p_world, "runs with the same seed differ at seq {}", x.seq);
    }
}
