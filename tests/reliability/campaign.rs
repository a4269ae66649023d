//! Garbage on every key (issue 12): random bytes, mutated encodings that no
//! longer decode, a non-finite value in every numeric field of every
//! message a process listens to, and vehicle states that decode but cannot
//! be the vehicle's. Air, sim and a watching ground stay up, nothing
//! changes (mode, position, map), each rejection is counted, and the
//! vehicle then flies.
//!
//! CI sends `RRTQX_CAMPAIGN_N` payloads (10 000 by default); the full
//! campaign (100 000) is the ignored test, `cargo test --test reliability campaign --
//! --ignored` (RELIABILITY.md).

use crate::support::*;
use rand::{RngExt, SeedableRng};
use rrtqx_common::geometry::{Arena, Obstacle, Shape, Vec3};
use rrtqx_common::msg::{
    self, AttitudeThrust, DecodeError, Health, LearningStatus, LearningWeights, MapEdit, MapQuery,
    MapSnapshot, Message, Mode, NavRequest, NavStatus, Plan, Release, TrackedObstacles, TreeUpdate,
    VehicleState,
};
use std::time::Duration;
use zenoh::Wait;

/// Floats that stand out in an encoding: the k-th is found by its bytes.
#[derive(Default)]
struct Sentinels(Vec<f64>, Vec<f32>);

impl Sentinels {
    fn next(&mut self) -> f64 {
        let v = 7_000.0 + self.0.len() as f64 + 0.375;
        self.0.push(v);
        v
    }
    fn three(&mut self) -> [f64; 3] {
        [self.next(), self.next(), self.next()]
    }
    fn next32(&mut self) -> f32 {
        let v = 5_000.0 + self.1.len() as f32 + 0.625;
        self.1.push(v);
        v
    }
    fn three32(&mut self) -> [f32; 3] {
        [self.next32(), self.next32(), self.next32()]
    }
}

/// `m` built with sentinel floats, then one payload per float with it
/// replaced by NaN, +∞ and −∞ in turn. Each must fail to decode as
/// non-finite (checked here, so a field the validation forgets fails the
/// test).
fn poisoned<M: Message + std::fmt::Debug>(build: impl Fn(&mut Sentinels) -> M) -> Vec<Vec<u8>> {
    let mut s = Sentinels::default();
    let m = build(&mut s);
    let clean = msg::encode(&m);
    let mut out = Vec::new();
    let wide = s.0.iter().map(|v| {
        let bad = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY].map(|b| b.to_le_bytes().to_vec());
        (v.to_le_bytes().to_vec(), bad)
    });
    let narrow = s.1.iter().map(|v| {
        let bad = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY].map(|b| b.to_le_bytes().to_vec());
        (v.to_le_bytes().to_vec(), bad)
    });
    for (needle, bads) in wide.chain(narrow) {
        let at = clean
            .windows(needle.len())
            .position(|w| w == needle)
            .unwrap_or_else(|| panic!("{}: sentinel {needle:?} not in its encoding", M::NAME));
        for bad in bads {
            let mut p = clean.clone();
            p[at..at + needle.len()].copy_from_slice(&bad);
            match msg::decode::<M>(&p) {
                Err(DecodeError::NonFinite { .. }) => {}
                // Set-points are judged by the vehicle, not the decoder.
                Ok(_) if M::NAME == "AttitudeThrust" => {}
                other => panic!("{} with {bad:?} at byte {at}: {other:?}", M::NAME),
            }
            out.push(p);
        }
    }
    out
}

fn obstacle(s: &mut Sentinels, shape: u8) -> Obstacle {
    let shape = match shape {
        0 => Shape::Box { half_extents: s.three() },
        1 => Shape::Sphere { radius: s.next() },
        _ => Shape::Cylinder { radius: s.next(), half_height: s.next() },
    };
    Obstacle { id: "poison".into(), shape, center: s.three(), velocity: s.three() }
}

fn state(s: &mut Sentinels) -> VehicleState {
    VehicleState {
        seq: 1,
        stamp_s: s.next(),
        p_world: s.three(),
        v_world: s.three(),
        q_world_from_body: [s.next(), s.next(), s.next(), s.next()],
        omega_body: s.three(),
        armed: false,
        landed: true,
        offboard_loss: false,
        battery: s.next(),
    }
}

/// What air tells ground, every number a sentinel.
fn telemetry() -> Vec<(&'static str, Vec<u8>)> {
    let status = poisoned(|s| NavStatus {
        stamp_s: s.next(),
        mode: Mode::Idle,
        position: s.three(),
        velocity: s.three(),
        goal: Some(s.three()),
        waypoint_index: 0,
        path_cost: Some(s.next()),
        health: Health::default(),
    });
    let plan = poisoned(|s| Plan {
        stamp_s: s.next(),
        goal: s.three(),
        waypoints: vec![s.three(), s.three()],
        cost: Some(s.next()),
        tree_nodes: 2,
        replan_ms: s.next(),
        compute_us: s.next(),
    });
    let tree = poisoned(|s| TreeUpdate {
        stamp_s: s.next(),
        nodes: 2,
        full: false,
        upserts: vec![(1, [s.three32(), s.three32()])],
        removed: vec![],
    });
    let learning = poisoned(|s| LearningStatus {
        stamp_s: s.next(),
        q_hat: s.next(),
        x_bar: [s.next(), s.next(), s.next(), s.next(), s.next(), s.next()],
        u: s.three(),
        p_ref: s.three(),
        critic_norm: s.next(),
        actor_norm: s.next(),
        e_c1: s.next(),
        e_c2: s.next(),
        e_a: s.three(),
        tracking_cost: s.next(),
        tracking_rms_m: s.next(),
        tracked_s: s.next(),
        update_us_p50: s.next(),
        update_us_p99: s.next(),
        e_c1_rms: s.next(),
        e_a_rms: s.next(),
        actor_critic_gap: s.next(),
        excitation_value: s.next(),
        excitation_advantage: s.next(),
        actor_drift: s.next(),
        disturbance: s.three(),
        probe: s.three(),
        ..Default::default()
    });
    let weights = poisoned(|s| LearningWeights {
        stamp_s: s.next(),
        w_c: vec![s.next(), s.next()],
        w_a: vec![s.next(), s.next()],
    });
    let map = poisoned(|s| MapSnapshot {
        stamp_s: s.next(),
        arena: Arena { min: [0.0; 3], max: [10.0, 10.0, 3.0] },
        vehicle_radius_m: s.next(),
        inflation_m: s.next(),
        obstacles: vec![obstacle(s, 0)],
        tracked: vec![obstacle(s, 1)],
    });
    let keyed = |key: &'static str, ps: Vec<Vec<u8>>| ps.into_iter().map(move |p| (key, p));
    keyed("status", status)
        .chain(keyed("plan", plan))
        .chain(keyed("tree", tree))
        .chain(keyed("learning", learning))
        .chain(keyed("learning/weights", weights))
        .chain(keyed("map/state", map))
        .collect()
}

/// A valid payload of each kind a key takes, to mutate.
fn valid(key: &str) -> Vec<u8> {
    let mut s = Sentinels::default();
    match key {
        "vehicle/state" => msg::encode(&VehicleState {
            q_world_from_body: [1.0, 0.0, 0.0, 0.0],
            battery: 1.0,
            ..state(&mut s)
        }),
        "vehicle/setpoint" => msg::encode(&AttitudeThrust {
            seq: 3,
            stamp_s: 1.0,
            q_world_from_body: [1.0, 0.0, 0.0, 0.0],
            thrust: 0.5,
        }),
        "vehicle/command" => msg::encode(&msg::VehicleCommand::Arm),
        "map/edit" => msg::encode(&MapEdit::Upsert(Obstacle::new(
            "m",
            Shape::Sphere { radius: 0.3 },
            Vec3::new(1.0, 1.0, 1.0),
        ))),
        "map/tracked" => msg::encode(&TrackedObstacles { stamp_s: 1.0, obstacles: vec![] }),
        "pace" => msg::encode(&Release { stamp_s: 1.0, hold_from_s: Some(2.0) }),
        "nav" => msg::encode(&NavRequest::Goto { position: [1.0, 1.0, 1.0] }),
        "map/state" => msg::encode(&MapQuery),
        _ => msg::encode(&msg::TreeQuery),
    }
}

/// Does `payload` decode as what `key` takes?
fn decodes(key: &str, payload: &[u8]) -> bool {
    match key {
        "vehicle/state" => msg::decode::<VehicleState>(payload).is_ok(),
        "vehicle/setpoint" => msg::decode::<AttitudeThrust>(payload).is_ok(),
        "vehicle/command" => msg::decode::<msg::VehicleCommand>(payload).is_ok(),
        "map/edit" => msg::decode::<MapEdit>(payload).is_ok(),
        "map/tracked" => msg::decode::<TrackedObstacles>(payload).is_ok(),
        "pace" => msg::decode::<Release>(payload).is_ok(),
        "nav" => msg::decode::<NavRequest>(payload).is_ok(),
        "map/state" => msg::decode::<MapQuery>(payload).is_ok(),
        _ => msg::decode::<msg::TreeQuery>(payload).is_ok(),
    }
}

/// Pub keys the processes subscribe to, and query keys they serve; ground's
/// status and telemetry keys too (a watching ground listens there).
const PUT_KEYS: [&str; 6] =
    ["vehicle/state", "vehicle/setpoint", "vehicle/command", "map/edit", "map/tracked", "pace"];
const QUERY_KEYS: [&str; 3] = ["nav", "map/state", "tree"];
const GROUND_KEYS: [&str; 5] = ["status", "plan", "tree", "learning", "learning/weights"];

fn campaign(n: usize) {
    let [sim_port, air_port, view_port] = free_ports();
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("campaign-{}-{sim_port}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scenario = repo_path("scenarios/lab-21-boxes.toml").display().to_string();
    let mut sim_args = vec!["--scenario".into(), scenario.clone()];
    sim_args.extend(link_flags(Some(sim_port), &[]));
    let sim = ChildGuard::spawn_logged("rrtqx-sim", &sim_args, &dir.join("sim.log"));
    let mut air_args = vec!["--scenario".into(), scenario];
    air_args.extend(link_flags(Some(air_port), &[sim_port]));
    let mut air = ChildGuard::spawn_logged("rrtqx-air", &air_args, &dir.join("air.log"));
    let mut watch = spawn_watch(&[air_port, sim_port]);
    // The ground that listens to every telemetry key: a recorder. It
    // listens too, so that this test's peer reaches it (peers do not relay).
    let mut view_args = vec!["view".to_string(), "--no-viewer".into(), "--record".into()];
    view_args.push(dir.join("live.rrd").display().to_string());
    view_args.extend(link_flags(Some(view_port), &[air_port, sim_port]));
    let mut view = ChildGuard::spawn_logged("rrtqx-ground", &view_args, &dir.join("view.log"));
    let view_log = || std::fs::read_to_string(dir.join("view.log")).unwrap_or_default();
    assert!(
        wait_until(Duration::from_secs(30), || view_log().contains("Ctrl-C stops")),
        "the recorder did not start: {}",
        view_log()
    );

    let link = test_link(None, &[air_port, sim_port, view_port]);
    let status = StatusWatch::new(&link);
    assert!(status.wait(Duration::from_secs(30), |s| s.health.vehicle_link), "no vehicle link");
    let map_before = link
        .query::<MapQuery, MapSnapshot>(&link.keys().map_state(), &MapQuery, Duration::from_secs(3))
        .expect("the map");
    let before = status.status().unwrap();

    // The payloads: every poisoned field first, then random and mutated.
    let mut payloads: Vec<(&str, Vec<u8>)> = Vec::new();
    for p in poisoned(state) {
        payloads.push(("vehicle/state", p));
    }
    for p in poisoned(|s| AttitudeThrust {
        seq: 1,
        stamp_s: s.next(),
        q_world_from_body: [s.next(), s.next(), s.next(), s.next()],
        thrust: s.next(),
    }) {
        payloads.push(("vehicle/setpoint", p));
    }
    for shape in 0..3 {
        for p in poisoned(|s| MapEdit::Upsert(obstacle(s, shape))) {
            payloads.push(("map/edit", p));
        }
        for p in poisoned(|s| TrackedObstacles {
            stamp_s: s.next(),
            obstacles: vec![obstacle(s, shape)],
        }) {
            payloads.push(("map/tracked", p));
        }
    }
    for p in poisoned(|s| Release { stamp_s: s.next(), hold_from_s: Some(s.next()) }) {
        payloads.push(("pace", p));
    }
    for p in poisoned(|s| NavRequest::Goto { position: s.three() })
        .into_iter()
        .chain(poisoned(|s| NavRequest::Takeoff { altitude: Some(s.next()) }))
    {
        payloads.push(("nav", p));
    }
    payloads.extend(telemetry());
    let poisoned_n = payloads.len();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(12);
    let all_keys: Vec<&str> =
        PUT_KEYS.iter().chain(&QUERY_KEYS).chain(&GROUND_KEYS).copied().collect();
    let mut implausible = 0;
    while payloads.len() < n {
        let key = all_keys[rng.random_range(0..all_keys.len())];
        let payload = match rng.random_range(0..4) {
            0 => (0..rng.random_range(0..64)).map(|_| rng.random()).collect(),
            1 if key == "vehicle/state" => {
                // Decodes, but from nowhere: far, and at a random time.
                implausible += 1;
                let far = |r: &mut rand_chacha::ChaCha8Rng| r.random_range(50.0..1000.0);
                msg::encode(&VehicleState {
                    seq: rng.random(),
                    stamp_s: rng.random_range(-1.0e6..1.0e6),
                    p_world: [far(&mut rng), far(&mut rng), far(&mut rng)],
                    v_world: [0.0; 3],
                    q_world_from_body: [1.0, 0.0, 0.0, 0.0],
                    omega_body: [0.0; 3],
                    armed: rng.random(),
                    landed: rng.random(),
                    offboard_loss: rng.random(),
                    battery: rng.random(),
                })
            }
            _ => {
                let mut p = valid(key);
                for _ in 0..rng.random_range(1..4) {
                    match if p.is_empty() { 2 } else { rng.random_range(0..3) } {
                        0 => {
                            let i = rng.random_range(0..p.len());
                            p[i] ^= 1 << rng.random_range(0..8);
                        }
                        1 => p.truncate(rng.random_range(0..p.len())),
                        _ => p.push(rng.random()),
                    }
                }
                if decodes(key, &p) {
                    continue; // a valid command is not garbage
                }
                p
            }
        };
        payloads.push((key, payload));
    }

    let session = link.session();
    let prefix = format!("rrtqx/{}", link.keys().vehicle_id());
    // Air also puts `map/state` snapshots, which ground records.
    let publishers: Vec<_> = PUT_KEYS
        .iter()
        .chain(&GROUND_KEYS)
        .chain(&["map/state"])
        .map(|k| (*k, session.declare_publisher(format!("{prefix}/{k}")).wait().unwrap()))
        .collect();
    for (i, (key, payload)) in payloads.iter().enumerate() {
        let query = match *key {
            "nav" => true,
            // A query for air; poisoned: a snapshot for ground.
            "map/state" => i >= poisoned_n,
            // Air serves it and ground subscribes to it; poisoned: for ground.
            "tree" => i >= poisoned_n && i % 2 == 0,
            _ => false,
        };
        if query {
            // Answered or not, fast: nothing waits for the reply.
            let _ = session
                .get(format!("{prefix}/{key}"))
                .payload(payload.clone())
                .timeout(Duration::from_millis(50))
                .callback(|_| {})
                .wait();
        } else {
            let publisher = &publishers.iter().find(|(k, _)| k == key).unwrap().1;
            publisher.put(payload.clone()).wait().unwrap();
        }
        if i % 500 == 0 {
            std::thread::sleep(Duration::from_millis(5));
        }
    }
    std::thread::sleep(Duration::from_millis(500));

    // Everyone is up and nothing changed.
    assert!(air.child.as_mut().unwrap().try_wait().unwrap().is_none(), "air died");
    assert!(watch.try_wait().unwrap().is_none(), "the watching ground died");
    assert!(view.child.as_mut().unwrap().try_wait().unwrap().is_none(), "the viewing ground died");
    let after = status.status().unwrap();
    assert_eq!(after.mode, before.mode, "{after:?}");
    assert!(after.health.vehicle_link && !after.health.armed && !after.health.learning_fallback);
    let moved = (Vec3::from(after.position) - Vec3::from(before.position)).norm();
    assert!(moved < 0.01, "air's vehicle moved {moved} m: {after:?}");
    let map_after = link
        .query::<MapQuery, MapSnapshot>(&link.keys().map_state(), &MapQuery, Duration::from_secs(3))
        .expect("the map after");
    assert_eq!(map_after.obstacles, map_before.obstacles);
    assert_eq!(map_after.tracked, map_before.tracked);

    // And it flies.
    let mut takeoff = vec!["takeoff".to_string()];
    takeoff.extend(link_flags(None, &[air_port, sim_port]));
    let o = ground_cmd(&takeoff, Duration::from_secs(20));
    assert!(o.status.success(), "takeoff after the campaign: {}", said(&o));
    assert!(
        status
            .wait(Duration::from_secs(20), |s| s.mode.as_str() == "loiter" && s.position[2] > 0.8),
        "no takeoff after the campaign: {:?}",
        status.status()
    );

    let _ = watch.kill();
    let _ = watch.wait();
    let (code, _) = view.terminate(Duration::from_secs(10));
    assert!(code.success(), "view exit {code}");
    // Ground refused what it listens to, naming the message and the field.
    let view_log = plain(&view_log());
    for message in ["NavStatus", "Plan", "TreeUpdate", "LearningStatus", "MapSnapshot"] {
        assert!(
            view_log.contains(&format!("error={message}.")) && view_log.contains("is not finite"),
            "ground did not refuse a non-finite {message}: {view_log}"
        );
    }
    let refused_line = view_log.lines().find(|l| l.contains("payloads that did not decode"));
    let ground_refused = refused_line.map_or(0, |l| numbers_after(l, "dropped ")[0]);
    eprintln!("ground (view): {ground_refused} payloads refused");
    assert!(ground_refused > 0, "{view_log}");
    assert!(
        view_log.contains("status non-finite NavStatus."),
        "ground's counts by field: {view_log}"
    );
    let (code, _) = air.terminate(Duration::from_secs(10));
    assert!(code.success(), "air exit {code}");
    let (code, _) = sim.terminate(Duration::from_secs(10));
    assert!(code.success(), "sim exit {code}");
    let air_log = plain(&std::fs::read_to_string(dir.join("air.log")).unwrap());
    let stopping =
        air_log.lines().find(|l| l.contains("rrtqx-air stopping")).expect("air's last line");
    eprintln!(
        "{} payloads ({poisoned_n} non-finite, {implausible} implausible states); air: {stopping}",
        payloads.len()
    );
    let decode_errors = numbers_after(stopping, "decode_errors=")[0];
    assert!(decode_errors >= poisoned_n as u64 / 2, "{poisoned_n} poisoned: {stopping}");
    assert!(air_log.contains("is not finite"), "no field named in air's log");
    // Counted by the field each refusal names, on every key air listens to.
    for (key, field) in [
        ("vehicle/state", "VehicleState.battery"),
        ("vehicle/state", "VehicleState.p_world"),
        ("map/tracked", "TrackedObstacles.stamp_s"),
        ("pace", "Release.hold_from_s"),
        ("nav", "NavRequest.position"),
    ] {
        assert!(
            stopping.contains(&format!("{key} non-finite {field}")),
            "air's counts by reason lack {key} {field}: {stopping}"
        );
    }
    // Every implausible state was dropped by the gate, by field.
    let dropped: u64 = numbers_after(stopping, "implausible_states=").iter().sum();
    assert!(implausible > 0 && dropped > 0, "{implausible} sent: {stopping}");
    let sim_log = plain(&std::fs::read_to_string(dir.join("sim.log")).unwrap());
    let sim_errors = numbers_after(
        sim_log.lines().find(|l| l.contains("decode_errors=")).expect("the sim's figures"),
        "decode_errors=",
    )[0];
    assert!(sim_errors > 0, "{sim_log}");
    eprintln!("sim: {sim_errors} payloads refused");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn garbage_on_every_key_changes_nothing_and_the_vehicle_then_flies() {
    let n = std::env::var("RRTQX_CAMPAIGN_N").ok().and_then(|v| v.parse().ok()).unwrap_or(10_000);
    campaign(n);
}

#[test]
#[ignore = "the full campaign (100 000 payloads, about a minute): RELIABILITY.md"]
fn the_full_campaign() {
    campaign(100_000);
}
