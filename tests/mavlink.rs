//! End to end over MAVLink: `rrtqx-air --vehicle mavlink:udpin:…` flying
//! `rrtqx-sim --mavlink udpout:…` as it would fly PX4, in lockstep on UDP
//! loopback, ground still on Zenoh.
//!
//! - the lab: takeoff, goto, land, no contact;
//! - OFFBOARD refused before set-points have streamed, then granted;
//! - the link cut mid-flight: the sim's failsafe and air's "vehicle lost";
//! - garbage on air's MAVLink port (random bytes, frames from another
//!   system, MAVLink 1 frames): ignored and counted, the flight goes on.

mod support;

use mavlink::MavHeader;
use rand::{RngExt, SeedableRng};
use rrtqx_common::link::Link;
use rrtqx_common::mavlink_link::common::{
    AttitudeTargetTypemask, MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavResult, MavType,
    COMMAND_LONG_DATA, HEARTBEAT_DATA, ODOMETRY_DATA, SET_ATTITUDE_TARGET_DATA,
};
use rrtqx_common::mavlink_link::MavLink;
use rrtqx_common::msg::NavStatus;
use rrtqx_common::px4;
use std::net::{SocketAddr, UdpSocket};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};
use support::*;

const LAB: &str = "scenarios/lab-21-boxes.toml";

/// One flight at a time.
fn serial() -> MutexGuard<'static, ()> {
    static LOCK: Mutex<()> = Mutex::new(());
    LOCK.lock().unwrap_or_else(|p| p.into_inner())
}

fn free_udp_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// A UDP relay between the sim and air that the test can cut.
struct Relay {
    cut: Arc<AtomicBool>,
    stop: Arc<AtomicBool>,
}

impl Relay {
    /// Listen on `listen`; datagrams from air (`air`) go to the sim's
    /// last address, all others to air.
    fn start(listen: u16, air: SocketAddr) -> Relay {
        let socket = UdpSocket::bind(("127.0.0.1", listen)).unwrap();
        socket.set_read_timeout(Some(Duration::from_millis(20))).unwrap();
        let (cut, stop) = (Arc::new(AtomicBool::new(false)), Arc::new(AtomicBool::new(false)));
        let (c, s) = (cut.clone(), stop.clone());
        std::thread::spawn(move || {
            let mut sim: Option<SocketAddr> = None;
            let mut buf = [0u8; 4096];
            while !s.load(Ordering::Relaxed) {
                let Ok((n, from)) = socket.recv_from(&mut buf) else { continue };
                if c.load(Ordering::Relaxed) {
                    continue;
                }
                let to = if from == air { sim } else { Some(air) };
                if from != air {
                    sim = Some(from);
                }
                if let Some(to) = to {
                    let _ = socket.send_to(&buf[..n], to);
                }
            }
        });
        Relay { cut, stop }
    }
}

impl Drop for Relay {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

/// sim (lockstep, PX4 over MAVLink) + air (`--vehicle mavlink`), a test
/// peer on Zenoh, and optionally a relay on the MAVLink path. Air runs in
/// lockstep too unless a test needs its wall-clock failsafes: a real-time
/// air flying a sim that runs 50x faster plans 50x too slowly, and the
/// vehicle outruns its plan (a garbage test once hit three boxes so).
struct MavStack {
    sim: Option<ChildGuard>,
    air: Option<ChildGuard>,
    zenoh_ports: [u16; 2],
    air_mavlink: SocketAddr,
    summary: PathBuf,
    air_log: PathBuf,
    relay: Option<Relay>,
    watch: StatusWatch,
    _link: Link,
}

impl MavStack {
    fn start(with_relay: bool, lockstep_timeout_ms: u64, air_lockstep: bool) -> MavStack {
        let [sim_port, air_port] = free_ports();
        let air_mavlink: SocketAddr = format!("127.0.0.1:{}", free_udp_port()).parse().unwrap();
        let relay_port = free_udp_port();
        let tmp = std::env::temp_dir();
        let summary = tmp.join(format!("rrtqx-mav-{}-{sim_port}.json", std::process::id()));
        let air_log = tmp.join(format!("rrtqx-mav-{}-{sim_port}-air.log", std::process::id()));
        let relay = with_relay.then(|| Relay::start(relay_port, air_mavlink));
        let sim_to =
            if with_relay { format!("127.0.0.1:{relay_port}") } else { air_mavlink.to_string() };
        let scenario = repo_path(LAB).display().to_string();
        let mut sim_args: Vec<String> =
            vec!["--scenario".into(), scenario.clone(), "--lockstep".into()];
        sim_args.extend(["--lockstep-timeout-ms".into(), lockstep_timeout_ms.to_string()]);
        sim_args.extend(["--summary-json".into(), summary.display().to_string()]);
        sim_args.extend(["--mavlink".into(), format!("udpout:{sim_to}")]);
        sim_args.extend(link_flags(Some(sim_port), &[]));
        let sim = ChildGuard::spawn("rrtqx-sim", &sim_args);
        let mut air_args: Vec<String> = vec!["--scenario".into(), scenario];
        air_args.extend(["--vehicle".into(), format!("mavlink:udpin:{air_mavlink}")]);
        air_args.extend(link_flags(Some(air_port), &[sim_port]));
        if air_lockstep {
            air_args.push("--lockstep".into());
        }
        let air = ChildGuard::spawn_logged("rrtqx-air", &air_args, &air_log);
        let link = test_link(None, &[air_port, sim_port]);
        let stack = MavStack {
            sim: Some(sim),
            air: Some(air),
            zenoh_ports: [air_port, sim_port],
            air_mavlink,
            summary,
            air_log,
            relay,
            watch: StatusWatch::new(&link),
            _link: link,
        };
        assert!(
            stack.wait(Duration::from_secs(30), |s| s.health.vehicle_link),
            "air never reported a vehicle link over MAVLink"
        );
        stack
    }

    fn status(&self) -> Option<NavStatus> {
        self.watch.status()
    }

    fn wait(&self, within: Duration, cond: impl Fn(&NavStatus) -> bool) -> bool {
        self.watch.wait(within, cond)
    }

    fn ground(&self, args: &[&str]) {
        let mut all: Vec<String> = args.iter().map(|s| s.to_string()).collect();
        all.extend(link_flags(None, &self.zenoh_ports));
        let o = ground_cmd(&all, Duration::from_secs(30));
        assert!(o.status.success(), "rrtqx-ground {args:?}: {}", said(&o));
    }

    fn fly_to(&self, args: &[&str], mode: &str, within: Duration) {
        // A status from before the command (a goto from loiter to loiter)
        // must not count: only one stamped well after the last one seen.
        let before = self.status().map_or(f64::NEG_INFINITY, |s| s.stamp_s);
        self.ground(args);
        assert!(
            self.wait(within, |s| s.mode.as_str() == mode && s.stamp_s > before + 0.2),
            "{args:?} did not end in {mode}: {:?}",
            self.status()
        );
    }

    /// Stop both processes: the sim's judge summary and air's log.
    fn finish(&mut self) -> (serde_json::Value, String) {
        let (status, _) = self.air.take().unwrap().terminate(Duration::from_secs(10));
        assert!(status.success(), "air exit {status}");
        let (status, _) = self.sim.take().unwrap().terminate(Duration::from_secs(10));
        assert!(status.success(), "sim exit {status}");
        let summary = std::fs::read_to_string(&self.summary).expect("sim summary");
        let log = std::fs::read_to_string(&self.air_log).unwrap_or_default();
        let _ = std::fs::remove_file(&self.summary);
        let _ = std::fs::remove_file(&self.air_log);
        (serde_json::from_str(&summary).expect("summary JSON"), log)
    }
}

#[test]
fn the_lab_flies_over_mavlink_in_lockstep() {
    let _one = serial();
    let v = demo_json(LAB, &["--link", "mavlink", "--lockstep"]);
    assert_eq!(v["pass"], true, "{v}");
    assert_eq!(v["vehicle_link"], "mavlink", "{v}");
    assert_eq!(v["outcome"], "landed", "{v}");
    assert_eq!(v["collisions"], 0, "{v}");
    assert_eq!(v["boundary_violations"], 0, "{v}");
    assert!(v["goal_error_m"].as_f64().unwrap() <= 0.1, "{v}");
    assert_eq!(v["setpoints_rejected"], 0, "{v}");
    assert_eq!(v["mavlink"]["autopilot"]["offboard_granted"], 1, "{v}");
    assert!(v["mavlink"]["autopilot"]["setpoints"].as_u64().unwrap() > 1000, "{v}");
    // The sim publishes its judge's view on Zenoh, and air does not
    // republish it as well: one 125 Hz stream of ~128-byte states.
    assert!(v["path_length_m"].as_f64().unwrap() > 5.0, "no vehicle/state on Zenoh: {v}");
    let state_bps = v["link"]["bytes_per_s_by_key"]["rrtqx/uav1/vehicle/state"].as_f64().unwrap();
    assert!(state_bps < 1.5 * 128.0 * 125.0, "two vehicle/state publishers: {v}");
}

fn set_mode_offboard() -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_DO_SET_MODE,
        param1: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits() as f32,
        param2: f32::from(px4::main::OFFBOARD),
        target_system: 1,
        target_component: 1,
        ..Default::default()
    })
}

/// The next COMMAND_ACK within `within`, keeping the latest heartbeat mode.
fn next_ack(link: &MavLink, within: Duration, mode: &mut u32) -> Option<MavResult> {
    let deadline = Instant::now() + within;
    while Instant::now() < deadline {
        match link.recv().map(|r| r.message) {
            Some(MavMessage::COMMAND_ACK(a)) => return Some(a.result),
            Some(MavMessage::HEARTBEAT(h)) => *mode = h.custom_mode,
            _ => {}
        }
    }
    None
}

#[test]
fn offboard_is_refused_until_setpoints_have_streamed_then_granted() {
    let _one = serial();
    let port = free_udp_port();
    let mut args: Vec<String> = vec!["--scenario".into(), repo_path(LAB).display().to_string()];
    args.extend(["--mavlink".into(), format!("udpout:127.0.0.1:{port}")]);
    args.extend(link_flags(Some(free_port()), &[]));
    let me = MavLink::open(&format!("udpin:127.0.0.1:{port}").parse().unwrap(), 1, 191).unwrap();
    let sim = ChildGuard::spawn("rrtqx-sim", &args);
    let mut mode = 0;
    let hb = wait_until(Duration::from_secs(20), || match me.recv() {
        Some(r) if matches!(r.message, MavMessage::HEARTBEAT(_)) => {
            me.set_peer(r.from.unwrap());
            true
        }
        _ => false,
    });
    assert!(hb, "no HEARTBEAT from rrtqx-sim --mavlink");
    me.send(&set_mode_offboard()).unwrap();
    assert_eq!(
        next_ack(&me, Duration::from_secs(5), &mut mode),
        Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED)
    );
    let sp = MavMessage::SET_ATTITUDE_TARGET(SET_ATTITUDE_TARGET_DATA {
        q: [0.0, 0.70710677, 0.70710677, 0.0],
        thrust: 0.2,
        target_system: 1,
        target_component: 1,
        type_mask: AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
            | AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
            | AttitudeTargetTypemask::ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE,
        ..Default::default()
    });
    // 50 Hz of set-points for 1.3 s (the sim runs in real time) from `from`.
    let stream = |from: &MavLink| {
        let start = Instant::now();
        while start.elapsed() < Duration::from_millis(1300) {
            from.send(&sp).unwrap();
            std::thread::sleep(Duration::from_millis(20));
        }
    };
    // Another system streaming to the sim (we asked first, so we are its
    // flight stack): its set-points do not count.
    let sim_at = me.peer().unwrap();
    let stranger = MavLink::open(&format!("udpout:{sim_at}").parse().unwrap(), 42, 1).unwrap();
    stream(&stranger);
    me.send(&set_mode_offboard()).unwrap();
    assert_eq!(
        next_ack(&me, Duration::from_secs(5), &mut mode),
        Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED),
        "a stranger's set-points counted"
    );
    stream(&me);
    me.send(&set_mode_offboard()).unwrap();
    assert_eq!(
        next_ack(&me, Duration::from_secs(5), &mut mode),
        Some(MavResult::MAV_RESULT_ACCEPTED)
    );
    let deadline = Instant::now() + Duration::from_secs(3);
    while mode != px4::OFFBOARD && Instant::now() < deadline {
        me.send(&sp).unwrap();
        next_ack(&me, Duration::from_millis(20), &mut mode);
    }
    assert_eq!(mode, px4::OFFBOARD, "the heartbeat reports OFFBOARD as PX4 encodes it");
    drop(sim);
}

#[test]
fn cutting_the_link_mid_flight_trips_the_sims_failsafe_and_air_reports_vehicle_lost() {
    let _one = serial();
    let mut stack = MavStack::start(true, 10, false);
    stack.fly_to(&["takeoff"], "loiter", Duration::from_secs(60));
    stack.relay.as_ref().unwrap().cut.store(true, Ordering::Relaxed);
    assert!(
        stack.wait(Duration::from_secs(10), |s| s.health.vehicle_lost && s.mode.as_str() == "idle"),
        "air did not report the vehicle lost: {:?}",
        stack.status()
    );
    // Let the sim's failsafe run (10 ms lockstep timeouts: ~0.8 sim-s per wall-s).
    std::thread::sleep(Duration::from_secs(2));
    let (summary, _) = stack.finish();
    assert!(summary["offboard_loss_events"].as_u64().unwrap() >= 1, "{summary}");
    assert_eq!(summary["collisions"], 0, "{summary}");
}

/// Datagrams a stranger might send: random bytes, valid frames of another
/// system (a heartbeat and a wild ODOMETRY), and MAVLink 1 frames.
fn garbage(rng: &mut rand_chacha::ChaCha8Rng, k: usize) -> Vec<u8> {
    let stranger = MavHeader { system_id: 42, component_id: 1, sequence: k as u8 };
    let heartbeat = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
        ..Default::default()
    });
    let odometry = MavMessage::ODOMETRY(ODOMETRY_DATA {
        x: 50.0,
        q: [1.0, 0.0, 0.0, 0.0],
        ..Default::default()
    });
    let mut out = Vec::new();
    match k % 5 {
        0 => out.extend((0..rng.random_range(1..300)).map(|_| rng.random::<u8>())),
        1 => mavlink::write_v2_msg(&mut out, stranger, &heartbeat).map(|_| ()).unwrap(),
        2 => mavlink::write_v2_msg(&mut out, stranger, &odometry).map(|_| ()).unwrap(),
        3 => {
            let autopilot = MavHeader { system_id: 1, ..stranger };
            mavlink::write_v1_msg(&mut out, autopilot, &heartbeat).map(|_| ()).unwrap()
        }
        _ => out = other_dialect_frame(k as u8),
    }
    out
}

/// A well-formed MAVLink 2 frame of ardupilotmega's SENSOR_OFFSETS (id 150,
/// CRC extra 134), which the `common` dialect does not know.
fn other_dialect_frame(sequence: u8) -> Vec<u8> {
    let payload = [7u8; 42];
    let mut frame = vec![0xFD, payload.len() as u8, 0, 0, sequence, 1, 1, 150, 0, 0];
    frame.extend_from_slice(&payload);
    let crc = mavlink::calculate_crc(&frame[1..], 134);
    frame.extend_from_slice(&crc.to_le_bytes());
    frame
}

#[test]
fn garbage_on_the_mavlink_port_is_ignored_and_the_flight_goes_on() {
    let _one = serial();
    let mut stack = MavStack::start(false, 100, true);
    let stop = Arc::new(AtomicBool::new(false));
    let (flag, to) = (stop.clone(), stack.air_mavlink);
    let spray = std::thread::spawn(move || {
        let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut sent = 0usize;
        while !flag.load(Ordering::Relaxed) {
            let _ = socket.send_to(&garbage(&mut rng, sent), to);
            sent += 1;
            std::thread::sleep(Duration::from_micros(500));
        }
        sent
    });
    stack.fly_to(&["takeoff"], "loiter", Duration::from_secs(60));
    stack.fly_to(&["goto", "3.9", "4.5", "0.95"], "loiter", Duration::from_secs(90));
    stack.fly_to(&["land"], "idle", Duration::from_secs(60));
    stop.store(true, Ordering::Relaxed);
    let sent = spray.join().unwrap();
    let (summary, log) = stack.finish();
    assert!(sent > 200, "only {sent} garbage datagrams");
    assert_eq!(summary["collisions"], 0, "{summary}\nair's log:\n{log}");
    let figures =
        log.lines().find(|l| l.contains("rrtqx-air stopping")).unwrap_or_else(|| panic!("{log}"));
    let count = |what: &str| -> u64 {
        let head = figures.split(what).next().unwrap_or("");
        head.rsplit(' ').find(|w| !w.is_empty()).and_then(|n| n.parse().ok()).unwrap_or(0)
    };
    assert!(count(" garbage") > 0, "{figures}");
    assert!(count(" MAVLink 1") > 0, "{figures}");
    assert!(count(" from other systems") > 0, "{figures}");
}
