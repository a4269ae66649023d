//! The airborne process over loopback (figures in BENCHMARKS.md):
//!
//! - state → set-point latency through `rrtqx-air`: this bench plays the
//!   vehicle (a Zenoh peer on 127.0.0.1), publishes `VehicleState` at 125 Hz,
//!   arms when told, and times each state until the `AttitudeThrust` echoing
//!   its `seq` arrives (two loopback hops + one navigator/tracker update);
//! - nav request round trip: `goto` queries that air answers (rejected:
//!   outside the arena) — decode, checks, reply.
//!
//! Prints p50/p99 of both. A real process and a real link: not criterion.

use rrtqx_common::link::{loopback, Link, LinkArgs, Qos};
use rrtqx_common::msg::{AttitudeThrust, NavReply, NavRequest, VehicleCommand, VehicleState};
use std::collections::HashMap;
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

fn main() {
    // `cargo bench` passes harness flags; this bench takes none.
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let lab = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/lab-21-boxes.toml");
    let mut air = Command::new(env!("CARGO_BIN_EXE_rrtqx-air"))
        .args(["--scenario", &lab.display().to_string(), "--listen", &loopback(port)])
        .env("RUST_LOG", "warn")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start rrtqx-air");
    let link = Link::open(&LinkArgs {
        connect: vec![loopback(port)],
        vehicle_id: "uav1".into(),
        ..Default::default()
    })
    .expect("bench link");
    let keys = link.keys().clone();
    let states = link.publisher::<VehicleState>(&keys.vehicle_state(), Qos::Control).unwrap();
    let sent: Arc<Mutex<HashMap<u64, Instant>>> = Arc::default();
    let latencies: Arc<Mutex<Vec<f64>>> = Arc::default();
    let (s, l) = (sent.clone(), latencies.clone());
    let _sp = link
        .subscribe::<AttitudeThrust, _>(&keys.vehicle_setpoint(), move |sp| {
            if let Some(t0) = lock(&s).remove(&sp.seq) {
                lock(&l).push(t0.elapsed().as_secs_f64() * 1e3);
            }
        })
        .unwrap();
    let armed = Arc::new(AtomicBool::new(false));
    let a = armed.clone();
    let _cmd = link
        .subscribe::<VehicleCommand, _>(&keys.vehicle_command(), move |c| {
            a.store(matches!(c, VehicleCommand::Arm), Ordering::SeqCst)
        })
        .unwrap();

    let period = Duration::from_millis(8);
    let state = |seq: u64, armed: bool| VehicleState {
        seq,
        stamp_s: seq as f64 * 0.008,
        p_world: [0.0, 0.0, 0.0],
        v_world: [0.0; 3],
        q_world_from_body: [1.0, 0.0, 0.0, 0.0],
        omega_body: [0.0; 3],
        armed,
        landed: !armed,
        offboard_loss: false,
        battery: 1.0,
    };
    // Until air takes off (it commands from then on), publish and ask.
    let mut seq = 0;
    let begin = Instant::now();
    let mut took_off = false;
    while begin.elapsed() < Duration::from_secs(30) {
        seq += 1;
        let _ = states.put(&state(seq, armed.load(Ordering::SeqCst)));
        std::thread::sleep(period);
        if !took_off && seq % 25 == 0 {
            let req = NavRequest::Takeoff { altitude: Some(1.0) };
            took_off = matches!(
                link.query::<NavRequest, NavReply>(&keys.nav(), &req, Duration::from_secs(2)),
                Ok(NavReply::Accepted)
            );
        }
        if took_off && !lock(&latencies).is_empty() {
            break;
        }
    }
    assert!(took_off, "rrtqx-air did not accept a takeoff");
    lock(&latencies).clear();
    let samples = 3000;
    let mut next = Instant::now();
    for _ in 0..samples {
        seq += 1;
        lock(&sent).insert(seq, Instant::now());
        let _ = states.put(&state(seq, armed.load(Ordering::SeqCst)));
        next += period;
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
    }
    std::thread::sleep(Duration::from_millis(200));
    let mut lat = lock(&latencies).clone();
    let lost = samples - lat.len();
    lat.sort_by(f64::total_cmp);

    let mut rtt = Vec::new();
    let far = NavRequest::Goto { position: [100.0, 100.0, 1.0] };
    for _ in 0..300 {
        // keep the vehicle link alive while asking
        seq += 1;
        let _ = states.put(&state(seq, armed.load(Ordering::SeqCst)));
        let t0 = Instant::now();
        let reply = link.query::<NavRequest, NavReply>(&keys.nav(), &far, Duration::from_secs(2));
        assert!(matches!(reply, Ok(NavReply::Rejected { .. })), "{reply:?}");
        rtt.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    rtt.sort_by(f64::total_cmp);
    let _ = air.kill();
    let _ = air.wait();

    println!(
        "air/state_to_setpoint: {} states at 125 Hz, {} unanswered; latency p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms",
        samples,
        lost,
        percentile(&lat, 0.5),
        percentile(&lat, 0.99),
        lat[lat.len() - 1]
    );
    println!(
        "air/nav_round_trip: {} queries; p50 {:.3} ms, p99 {:.3} ms",
        rtt.len(),
        percentile(&rtt, 0.5),
        percentile(&rtt, 0.99)
    );
}
