//! The airborne process over loopback (figures in BENCHMARKS.md):
//!
//! - state → set-point latency through `rrtqx-air`: this bench plays the
//!   vehicle (a Zenoh peer on 127.0.0.1), publishes `VehicleState` at 125 Hz,
//!   arms when told, and times each state until the `AttitudeThrust` echoing
//!   its `seq` arrives (two loopback hops + one navigator/tracker update);
//! - nav request round trip: `goto` queries that air answers (rejected:
//!   outside the arena) — decode, checks, reply;
//! - over MAVLink: this bench plays PX4 on UDP loopback to
//!   `rrtqx-air --vehicle mavlink:udpin:…` (heartbeat, ODOMETRY at 125 Hz,
//!   COMMAND_ACKs), and times each ODOMETRY until the SET_ATTITUDE_TARGET
//!   that echoes its time arrives; and counts the bytes each way.
//!
//! Prints p50/p99 of each. A real process and a real link: not criterion.

use rrtqx_common::link::{loopback, Link, LinkArgs, Qos};
use rrtqx_common::mavlink_link::common::{
    MavAutopilot, MavCmd, MavFrame, MavLandedState, MavMessage, MavModeFlag, MavResult, MavType,
    COMMAND_ACK_DATA, EXTENDED_SYS_STATE_DATA, HEARTBEAT_DATA, ODOMETRY_DATA,
};
use rrtqx_common::mavlink_link::{MavCounters, MavLink};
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
    let lab = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/lab-21-boxes.toml");
    zenoh_figures(&lab);
    mavlink_figures(&lab);
}

/// Start `rrtqx-air` on the lab with these extra flags.
fn start_air(lab: &Path, port: u16, extra: &[String]) -> std::process::Child {
    Command::new(env!("CARGO_BIN_EXE_rrtqx-air"))
        .args(["--scenario", &lab.display().to_string(), "--listen", &loopback(port)])
        .args(extra)
        .env("RUST_LOG", "warn")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start rrtqx-air")
}

fn zenoh_figures(lab: &Path) {
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let mut air = start_air(lab, port, &[]);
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

/// Play PX4 to `rrtqx-air --vehicle mavlink:udpin:…` and time the loop.
fn mavlink_figures(lab: &Path) {
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let udp = std::net::UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap();
    drop(std::net::UdpSocket::bind(udp)); // free again for air
    let mut air = start_air(lab, port, &["--vehicle".into(), format!("mavlink:udpin:{udp}")]);
    let px4 = Arc::new(MavLink::open(&format!("udpout:{udp}").parse().unwrap(), 1, 1).unwrap());
    let link = Link::open(&LinkArgs {
        connect: vec![loopback(port)],
        vehicle_id: "uav1".into(),
        ..Default::default()
    })
    .expect("bench link");
    let sent: Arc<Mutex<HashMap<u32, Instant>>> = Arc::default();
    let latencies: Arc<Mutex<Vec<f64>>> = Arc::default();
    // custom_mode, armed: PX4 grants every request at once.
    let mode = Arc::new(Mutex::new((0u32, false)));
    let stop = Arc::new(AtomicBool::new(false));
    let reader = {
        let (px4, sent, latencies, mode, stop) =
            (px4.clone(), sent.clone(), latencies.clone(), mode.clone(), stop.clone());
        std::thread::spawn(move || {
            while !stop.load(Ordering::Relaxed) {
                let Some(r) = px4.recv() else { continue };
                match r.message {
                    MavMessage::SET_ATTITUDE_TARGET(sp) => {
                        if let Some(t0) = lock(&sent).remove(&sp.time_boot_ms) {
                            lock(&latencies).push(t0.elapsed().as_secs_f64() * 1e3);
                        }
                    }
                    MavMessage::COMMAND_LONG(c) => {
                        let mut m = lock(&mode);
                        match c.command {
                            MavCmd::MAV_CMD_DO_SET_MODE => m.0 = (c.param2 as u32) << 16,
                            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => m.1 = c.param1 > 0.5,
                            _ => {}
                        }
                        let ack = COMMAND_ACK_DATA {
                            command: c.command,
                            result: MavResult::MAV_RESULT_ACCEPTED,
                            ..Default::default()
                        };
                        let _ = px4.send(&MavMessage::COMMAND_ACK(ack));
                    }
                    _ => {}
                }
            }
        })
    };
    let period = Duration::from_millis(8);
    let mut k: u64 = 0;
    let mut send_state = |timed: bool| {
        k += 1;
        let (custom_mode, armed) = *lock(&mode);
        if k % 125 == 1 {
            let mut base_mode = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
            if armed {
                base_mode |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
            }
            let hb = HEARTBEAT_DATA {
                custom_mode,
                mavtype: MavType::MAV_TYPE_QUADROTOR,
                autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
                base_mode,
                ..Default::default()
            };
            let _ = px4.send(&MavMessage::HEARTBEAT(hb));
            let landed_state = if armed {
                MavLandedState::MAV_LANDED_STATE_IN_AIR
            } else {
                MavLandedState::MAV_LANDED_STATE_ON_GROUND
            };
            let ext = EXTENDED_SYS_STATE_DATA { landed_state, ..Default::default() };
            let _ = px4.send(&MavMessage::EXTENDED_SYS_STATE(ext));
        }
        let time_ms = (k * 8) as u32;
        let odometry = ODOMETRY_DATA {
            time_usec: u64::from(time_ms) * 1000,
            q: [1.0, 0.0, 0.0, 0.0],
            frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
            child_frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
            ..Default::default()
        };
        if timed {
            lock(&sent).insert(time_ms, Instant::now());
        }
        let _ = px4.send(&MavMessage::ODOMETRY(odometry));
        k
    };
    let begin = Instant::now();
    let mut took_off = false;
    while begin.elapsed() < Duration::from_secs(30) {
        let k = send_state(false);
        std::thread::sleep(period);
        if !took_off && k % 25 == 0 {
            let req = NavRequest::Takeoff { altitude: Some(1.0) };
            took_off = matches!(
                link.query::<NavRequest, NavReply>(
                    &link.keys().nav(),
                    &req,
                    Duration::from_secs(2)
                ),
                Ok(NavReply::Accepted)
            );
        }
        if took_off && lock(&mode).1 {
            break;
        }
    }
    assert!(took_off && lock(&mode).1, "rrtqx-air did not take control over MAVLink");
    let (in0, out0) =
        (MavCounters::get(&px4.counters.bytes_in), MavCounters::get(&px4.counters.bytes_out));
    let samples = 3000;
    let t0 = Instant::now();
    let mut next = Instant::now();
    for _ in 0..samples {
        send_state(true);
        next += period;
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
    }
    std::thread::sleep(Duration::from_millis(200));
    let seconds = t0.elapsed().as_secs_f64();
    let from_air = (MavCounters::get(&px4.counters.bytes_in) - in0) as f64 / seconds;
    let to_air = (MavCounters::get(&px4.counters.bytes_out) - out0) as f64 / seconds;
    stop.store(true, Ordering::Relaxed);
    let _ = reader.join();
    let _ = air.kill();
    let _ = air.wait();
    let mut lat = lock(&latencies).clone();
    lat.sort_by(f64::total_cmp);
    println!(
        "air/mavlink_odometry_to_setpoint: {} ODOMETRY at 125 Hz, {} unanswered; latency p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms",
        samples,
        samples - lat.len(),
        percentile(&lat, 0.5),
        percentile(&lat, 0.99),
        lat[lat.len() - 1]
    );
    println!(
        "air/mavlink_bytes_per_s: {:.0} B/s autopilot -> air, {:.0} B/s air -> autopilot",
        to_air, from_air
    );
}
