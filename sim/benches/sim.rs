//! Simulator speed and wire sizes (figures in BENCHMARKS.md).
//!
//! - `sim/advance_one_state_period`: the pure core stepping one 8 ms state
//!   period (8 RK4 substeps, inner loop, judge, wind, noise) while hovering in
//!   the lab; simulated seconds per wall second = 0.008 s / time.
//! - lockstep over loopback: `rrtqx-sim --lockstep` as a child process with
//!   this bench answering every state at once over Zenoh on 127.0.0.1;
//!   reports simulated seconds per wall second.
//! - encoded sizes of `VehicleState` and `AttitudeThrust`.

use criterion::{criterion_group, Criterion};
use rrtqx_common::link::{loopback, Link, LinkArgs, Qos};
use rrtqx_common::msg::{self, AttitudeThrust, VehicleCommand, VehicleState};
use rrtqx_common::scenario::Scenario;
use rrtqx_sim::{RigidBodyState, Simulator};
use std::hint::black_box;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn lab() -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/lab-21-boxes.toml");
    Scenario::load(&path).expect("lab scenario")
}

fn advance(c: &mut Criterion) {
    let scenario = lab();
    let mut sim = Simulator::from_scenario(&scenario, 1);
    sim.place_airborne(RigidBodyState::at_rest(rrtqx_common::geometry::Vec3::new(0.0, 0.0, 1.0)));
    let period = sim.state_period_s();
    c.bench_function("sim/advance_one_state_period", |b| {
        b.iter(|| {
            sim.advance(black_box(period));
            black_box(sim.measured_state());
        })
    });
}

criterion_group!(benches, advance);

fn encoded_sizes() {
    let state = VehicleState {
        seq: 123_456,
        stamp_s: 61.232,
        p_world: [1.234, 2.345, 1.0],
        v_world: [0.3, -0.2, 0.01],
        q_world_from_body: [0.998, 0.01, -0.02, 0.05],
        omega_body: [0.01, 0.02, -0.03],
        armed: true,
        landed: false,
        offboard_loss: false,
        battery: 0.93,
    };
    let sp = AttitudeThrust {
        seq: 123_456,
        stamp_s: 61.232,
        q_world_from_body: [0.998, 0.01, -0.02, 0.05],
        thrust: 0.52,
    };
    println!("encoded VehicleState: {} bytes", msg::encode(&state).len());
    println!("encoded AttitudeThrust: {} bytes", msg::encode(&sp).len());
}

fn lockstep_over_loopback(sim_seconds: f64) {
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let scenario = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/lab-21-boxes.toml");
    let mut child = Command::new(env!("CARGO_BIN_EXE_rrtqx-sim"))
        .arg("--scenario")
        .arg(&scenario)
        .args(["--lockstep", "--duration", &sim_seconds.to_string(), "--listen", &loopback(port)])
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .spawn()
        .expect("spawn rrtqx-sim");
    let link = Link::open(&LinkArgs {
        connect: vec![loopback(port)],
        vehicle_id: "uav1".into(),
        ..Default::default()
    })
    .expect("open link");
    let keys = link.keys().clone();
    let (tx, rx) = std::sync::mpsc::sync_channel::<VehicleState>(1024);
    let _sub = link
        .subscribe::<VehicleState, _>(&keys.vehicle_state(), move |s| {
            let _ = tx.try_send(s);
        })
        .unwrap();
    let sp_pub = link.publisher::<AttitudeThrust>(&keys.vehicle_setpoint(), Qos::Control).unwrap();
    let cmd_pub = link.publisher::<VehicleCommand>(&keys.vehicle_command(), Qos::Command).unwrap();
    let first = rx.recv_timeout(Duration::from_secs(10)).expect("first state");
    cmd_pub.put(&VehicleCommand::Arm).unwrap();
    std::thread::sleep(Duration::from_millis(100));
    let (mut t0, mut s0, mut last) = (None, 0.0, first.clone());
    let mut t_last = Instant::now();
    let mut next = Some(first);
    while let Some(s) = next {
        if t0.is_none() && s.seq > 0 {
            t0 = Some(Instant::now());
            s0 = s.stamp_s;
        }
        let sp = AttitudeThrust {
            seq: s.seq,
            stamp_s: s.stamp_s,
            q_world_from_body: [1.0, 0.0, 0.0, 0.0],
            thrust: 0.5,
        };
        sp_pub.put(&sp).unwrap();
        last = s;
        t_last = Instant::now();
        next = rx.recv_timeout(Duration::from_secs(2)).ok();
    }
    let wall = t0.map(|t| (t_last - t).as_secs_f64()).unwrap_or(f64::NAN);
    let _ = child.wait();
    println!(
        "lockstep over loopback: {:.1} simulated s in {:.2} wall s = {:.1} simulated s per wall s ({} states answered)",
        last.stamp_s - s0,
        wall,
        (last.stamp_s - s0) / wall,
        last.seq
    );
}

fn main() {
    benches();
    Criterion::default().configure_from_args().final_summary();
    encoded_sizes();
    lockstep_over_loopback(60.0);
}
