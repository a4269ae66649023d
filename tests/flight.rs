//! End to end: ground → Zenoh → air → sim, real processes on loopback.
//!
//! - the lab flown by `rrtqx-ground demo` (takeoff → goto → land, no contact);
//! - a sphere dropped by `rrtqx-ground map add` on the current path
//!   mid-flight: repaired, flown around, no contact;
//! - a tracked sphere crossing the corridors (`scenarios/lab-crossing.toml`),
//!   and there and back to a goal under the ceiling that a grown margin
//!   must not wall off (`scenarios/lab-crossing-return.toml`);
//! - rejections with their reasons, nothing changed;
//! - ground killed mid-flight → the vehicle finishes and loiters; sim killed
//!   → air reports "vehicle lost" and stops commanding; both restarted →
//!   air takes the new vehicle idle on the ground, and the new ground flies it;
//! - air killed and restarted mid-flight → it holds the vehicle in the air;
//! - a lossy link; the operator's kill; the low-battery failsafe; a
//!   pre-arm refusal;
//! - ground restarted mid-flight → air sees it and flies on; a restarted
//!   sim's token restarts air's plausibility gate.
//!
//! The flights run one at a time (real-time sims on a 2-core machine).

mod support;

use rrtqx_common::geometry::Vec3;
use rrtqx_common::link::Link;
use rrtqx_common::msg::{AttitudeThrust, NavStatus, Plan, TreeQuery, TreeUpdate};
use std::path::PathBuf;
use std::process::Output;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};
use support::{
    demo_json, free_port, ground_cmd, link_flags, numbers_after, plain, repo_path, said,
    spawn_watch, test_link, text, ChildGuard, StatusWatch,
};

const GOAL: [f64; 3] = [3.9, 4.5, 0.95];

/// One flight at a time.
fn serial() -> MutexGuard<'static, ()> {
    static LOCK: Mutex<()> = Mutex::new(());
    LOCK.lock().unwrap_or_else(|p| p.into_inner())
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// sim + air on fresh loopback ports, and a test peer connected to both.
struct Stack {
    sim: Option<ChildGuard>,
    air: Option<ChildGuard>,
    sim_args: Vec<String>,
    air_args: Vec<String>,
    ports: [u16; 2],
    summary: PathBuf,
    /// Air's log (its stderr), one file per air process started.
    air_logs: Vec<PathBuf>,
    watch: StatusWatch,
    link: Link,
    plans: Arc<Mutex<Vec<(Instant, Plan)>>>,
    /// Set-points air sent, as a peer with a faultless link saw them: how
    /// many, and when the last one came.
    setpoints: Arc<Mutex<(u64, Option<Instant>)>>,
    _subs: Vec<rrtqx_common::link::Subscription>,
}

impl Stack {
    fn start(scenario: &str) -> Stack {
        Self::start_with(scenario, &[])
    }

    /// With `extra` flags for both sim and air.
    fn start_with(scenario: &str, extra: &[&str]) -> Stack {
        Self::start_full(scenario, extra, &[])
    }

    /// With `extra` flags for both sim and air, and `air_extra` for air.
    fn start_full(scenario: &str, extra: &[&str], air_extra: &[&str]) -> Stack {
        let (sim_port, air_port) = (free_port(), free_port());
        let summary = std::env::temp_dir()
            .join(format!("rrtqx-flight-{}-{sim_port}.json", std::process::id()));
        let scenario = repo_path(scenario).display().to_string();
        let mut sim_args = vec!["--scenario".into(), scenario.clone()];
        sim_args.extend(["--summary-json".into(), summary.display().to_string()]);
        sim_args.extend(link_flags(Some(sim_port), &[]));
        sim_args.extend(extra.iter().map(|s| s.to_string()));
        let sim = ChildGuard::spawn("rrtqx-sim", &sim_args);
        let mut air_args = vec!["--scenario".into(), scenario];
        air_args.extend(link_flags(Some(air_port), &[sim_port]));
        air_args.extend(extra.iter().chain(air_extra).map(|s| s.to_string()));
        let air_log = summary.with_extension("air.log");
        let air = ChildGuard::spawn_logged("rrtqx-air", &air_args, &air_log);
        let air_args_kept = air_args.clone();
        let link = test_link(None, &[air_port, sim_port]);
        let keys = link.keys().clone();
        let plans = Arc::new(Mutex::new(Vec::new()));
        let setpoints = Arc::new(Mutex::new((0, None)));
        let (p, q) = (plans.clone(), setpoints.clone());
        let subs = vec![
            link.subscribe::<Plan, _>(&keys.plan(), move |m| lock(&p).push((Instant::now(), m)))
                .unwrap(),
            link.subscribe::<AttitudeThrust, _>(&keys.vehicle_setpoint(), move |_| {
                let mut seen = lock(&q);
                *seen = (seen.0 + 1, Some(Instant::now()));
            })
            .unwrap(),
        ];
        let stack = Stack {
            sim: Some(sim),
            air: Some(air),
            sim_args,
            air_args: air_args_kept,
            ports: [air_port, sim_port],
            summary,
            air_logs: vec![air_log],
            watch: StatusWatch::new(&link),
            link,
            plans,
            setpoints,
            _subs: subs,
        };
        assert!(
            stack.wait(Duration::from_secs(30), |s| s.health.vehicle_link),
            "air never reported a vehicle link"
        );
        stack
    }

    fn status(&self) -> Option<NavStatus> {
        self.watch.status()
    }

    fn wait(&self, within: Duration, cond: impl Fn(&NavStatus) -> bool) -> bool {
        self.watch.wait(within, cond)
    }

    /// `rrtqx-ground ARGS` against this stack.
    fn ground(&self, args: &[&str]) -> Output {
        let mut all: Vec<String> = args.iter().map(|s| s.to_string()).collect();
        all.extend(link_flags(None, &self.ports));
        ground_cmd(&all, Duration::from_secs(30))
    }

    /// Stop the sim (SIGTERM) and read its judge's summary.
    fn sim_summary(&mut self) -> serde_json::Value {
        let sim = self.sim.take().expect("sim running");
        let (status, _) = sim.terminate(Duration::from_secs(10));
        assert!(status.success(), "sim exit {status}");
        let text = std::fs::read_to_string(&self.summary).expect("sim summary");
        let _ = std::fs::remove_file(&self.summary);
        serde_json::from_str(&text).expect("summary JSON")
    }

    /// A new sim process (the vehicle restarted: on the ground at the start).
    fn restart_sim(&mut self) {
        drop(self.sim.take());
        self.sim = Some(ChildGuard::spawn("rrtqx-sim", &self.sim_args));
    }

    /// SIGKILL air (a crash), then start it again after `down_for`.
    fn crash_and_restart_air(&mut self, down_for: Duration) {
        drop(self.air.take());
        std::thread::sleep(down_for);
        let log = self.summary.with_extension(format!("air-{}.log", self.air_logs.len() + 1));
        self.air = Some(ChildGuard::spawn_logged("rrtqx-air", &self.air_args, &log));
        self.air_logs.push(log);
    }

    /// Stop air (SIGTERM) and read its log, colours removed.
    fn stop_air(&mut self) -> String {
        let air = self.air.take().expect("air running");
        let (status, _) = air.terminate(Duration::from_secs(10));
        assert!(status.success(), "air exit {status}");
        plain(&std::fs::read_to_string(self.air_logs.last().unwrap()).expect("air's log"))
    }

    /// Land on request and wait until disarmed on the ground.
    fn land(&self) {
        let o = self.ground(&["land"]);
        assert!(o.status.success(), "land: {}", said(&o));
        assert!(
            self.wait(Duration::from_secs(30), |s| s.mode.as_str() == "idle" && !s.health.armed),
            "did not land: {:?}",
            self.status()
        );
    }

    fn takeoff(&self) {
        let o = self.ground(&["takeoff"]);
        assert!(o.status.success(), "takeoff: {}", text(&o.stderr));
        assert!(
            self.wait(Duration::from_secs(20), |s| s.mode.as_str() == "loiter"),
            "takeoff did not end in loiter: {:?}",
            self.status()
        );
    }
}

impl Drop for Stack {
    /// Air's log goes with the stack; a failed test shows its end first.
    fn drop(&mut self) {
        for log in &self.air_logs {
            if std::thread::panicking() {
                let text = std::fs::read_to_string(log).unwrap_or_default();
                let tail: Vec<&str> = text.lines().rev().take(40).collect();
                eprintln!("--- the end of {}:", log.display());
                tail.iter().rev().for_each(|l| eprintln!("{l}"));
            }
            let _ = std::fs::remove_file(log);
        }
    }
}

fn distance_to_segment(p: &Vec3, a: &Vec3, b: &Vec3) -> f64 {
    let ab = b - a;
    let t = if ab.norm_squared() > 0.0 {
        ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (a + ab * t - p).norm()
}

#[test]
fn lab_demo_takes_off_reaches_the_goal_and_lands_without_contact() {
    let _one = serial();
    let v = demo_json("scenarios/lab-21-boxes.toml", &[]);
    assert_eq!(v["outcome"], "landed", "{v}");
    assert_eq!(v["pass"], true, "{v}");
    assert!(v["goal_error_m"].as_f64().unwrap() <= 0.1, "{v}");
    assert_eq!(v["collisions"], 0, "{v}");
    assert_eq!(v["boundary_violations"], 0, "{v}");
    // every set-point the sim received was finite, unit and in range
    assert_eq!(v["setpoints_rejected"], 0, "{v}");
    assert!(v["setpoints_received"].as_u64().unwrap() > 1000, "{v}");
    assert!(v["min_clearance_m"].as_f64().unwrap() >= 0.05, "{v}");
}

#[test]
fn a_tracked_sphere_crossing_the_corridors_is_avoided() {
    let _one = serial();
    // In lockstep: what the flight decides does not depend on the machine.
    // (Flown in real time, seed 1 once grazed box-06 by 0.8 mm at 0.66 m/s,
    // when the margin was capped at 6 cm and there was no clearance floor;
    // every edge now keeps radius + 5 cm + the measured deviation.)
    let v = demo_json("scenarios/lab-crossing.toml", &["--lockstep"]);
    assert_eq!(v["outcome"], "landed", "{v}");
    assert_eq!(v["collisions"], 0, "{v}");
    assert_eq!(v["boundary_violations"], 0, "{v}");
    assert!(v["min_clearance_m"].as_f64().unwrap() >= 0.05, "{v}");
}

/// The way back ends 0.30 m under the ceiling: the goal is free with the
/// initial 5 cm margin only. A margin grown on the way there once walled it
/// off for good (a ten-minute flight held "blocked" to its end); seed 2's
/// goto back is refused ("no path") when the margin's limit ignores the
/// goal.
#[test]
fn a_grown_margin_does_not_wall_off_a_goal_under_the_ceiling() {
    let _one = serial();
    let v = demo_json("scenarios/lab-crossing-return.toml", &["--lockstep", "--seed", "2"]);
    assert_eq!(v["outcome"], "landed", "{v}");
    assert_eq!(v["pass"], true, "{v}");
    assert_eq!(v["collisions"], 0, "{v}");
    assert!(v["min_clearance_m"].as_f64().unwrap() >= 0.05, "{v}");
}

#[test]
fn a_sphere_dropped_on_the_path_is_flown_around() {
    let _one = serial();
    let mut stack = Stack::start("scenarios/lab-21-boxes.toml");
    stack.takeoff();
    let o = stack.ground(&["goto", "3.9", "4.5", "0.95"]);
    assert!(o.status.success(), "goto: {}", text(&o.stderr));
    // Let the vehicle get going, then drop a sphere on the middle of the
    // first edge of the current path that starts ≥ 1 m ahead of it.
    std::thread::sleep(Duration::from_secs(4));
    // A viewer that joins late asks for the whole tree (then follows deltas).
    let keys = stack.link.keys().clone();
    let whole: TreeUpdate =
        stack.link.query(&keys.tree(), &TreeQuery, Duration::from_secs(2)).expect("tree query");
    assert!(whole.full && whole.nodes > 100 && !whole.upserts.is_empty(), "{:?}", whole.nodes);
    let ids: std::collections::BTreeSet<u32> = whole.upserts.iter().map(|u| u.0).collect();
    assert_eq!(ids.len(), whole.upserts.len(), "one edge per child node");
    // Every 10th node (max_nodes 20 000 / tree_snapshot_edges 2 000).
    let shown = whole.upserts.len() as u32;
    assert!(shown <= whole.nodes / 10 + 1, "decimated: {shown} edges of {} nodes", whole.nodes);
    assert!(whole.upserts.iter().all(|u| u.0 % 10 == 0), "a stable selection by node id");
    let s = stack.status().expect("status");
    let p_vehicle = Vec3::from(s.position);
    let plan = lock(&stack.plans).last().expect("a plan").1.clone();
    let wps: Vec<Vec3> = plan.waypoints.iter().map(|w| Vec3::from(*w)).collect();
    // Only edges still ahead (from the waypoint being flown to), far enough
    // that the vehicle is not already at the sphere when air repairs.
    let ahead = &wps[(s.waypoint_index as usize).saturating_sub(1).min(wps.len() - 1)..];
    let drop = ahead
        .windows(2)
        .map(|w| (w[0] + w[1]) * 0.5)
        .find(|m| (m - p_vehicle).norm() > 1.5 && (m - Vec3::from(GOAL)).norm() > 0.8)
        .unwrap_or_else(|| {
            panic!(
                "no edge ahead of the vehicle at {p_vehicle:?}: {:?} from {}",
                wps, s.waypoint_index
            )
        });
    let radius = 0.12;
    let dropped_at = Instant::now();
    let (x, y, z) = (drop.x.to_string(), drop.y.to_string(), drop.z.to_string());
    let r = radius.to_string();
    let o = stack.ground(&[
        "map", "add", "dropped", "--kind", "sphere", "--center", &x, &y, &z, "--radius", &r,
    ]);
    assert!(o.status.success(), "map add: {}", text(&o.stderr));
    // The repaired path (published after the drop) keeps clear of it.
    let clear = 0.2 + radius;
    assert!(
        support::wait_until(Duration::from_secs(10), || {
            lock(&stack.plans).iter().any(|(at, p)| *at > dropped_at && p.cost.is_some())
        }),
        "no repaired path after the drop"
    );
    let repaired = lock(&stack.plans).iter().find(|(at, _)| *at > dropped_at).unwrap().1.clone();
    let wps: Vec<Vec3> = repaired.waypoints.iter().map(|w| Vec3::from(*w)).collect();
    for w in wps.windows(2) {
        let d = distance_to_segment(&drop, &w[0], &w[1]);
        assert!(d >= clear - 1e-6, "repaired edge {w:?} passes {d:.3} m from the sphere");
    }
    assert!(
        stack.wait(Duration::from_secs(120), |s| {
            s.mode.as_str() == "loiter" && (Vec3::from(s.position) - Vec3::from(GOAL)).norm() <= 0.1
        }),
        "goal not reached after the repair: {:?}",
        stack.status()
    );
    let summary = stack.sim_summary();
    assert_eq!(summary["collisions"], 0, "{summary}");
    assert_eq!(summary["setpoints_rejected"], 0, "{summary}");
}

/// DESIGN §3's outcome for an air that crashes in flight: the sim, without
/// set-points, holds level and descends; the restarted air finds the
/// vehicle armed in the air and holds where it is (no takeoff from the
/// ground), and lands it on request.
#[test]
fn air_restarted_mid_flight_finds_the_vehicle_in_the_air_and_holds() {
    let _one = serial();
    let mut stack = Stack::start("scenarios/lab-21-boxes.toml");
    stack.takeoff();
    stack.crash_and_restart_air(Duration::from_millis(100));
    assert!(
        stack.wait(Duration::from_secs(15), |s| s.mode.as_str() == "loiter"
            && s.health.armed
            && s.health.message.contains("found the vehicle armed in the air")),
        "the restarted air did not hold: {:?}",
        stack.status()
    );
    let held = stack.status().unwrap().position;
    std::thread::sleep(Duration::from_secs(2));
    let now = stack.status().unwrap();
    assert!(now.mode.as_str() == "loiter" && now.health.armed, "{now:?}");
    let drift = (Vec3::from(now.position) - Vec3::from(held)).norm();
    assert!(now.position[2] > 0.3 && drift < 0.3, "did not hold at {held:?}: {now:?}");
    stack.land();
    let summary = stack.sim_summary();
    assert_eq!(summary["collisions"], 0, "{summary}");
}

/// A bad Wi-Fi link between air and the vehicle, both ways: a fifth of the
/// states and set-points lost, the rest up to 50 ms late (so reordered),
/// some twice. The vehicle still reaches the goal and lands, touching
/// nothing.
#[test]
fn over_a_lossy_link_the_vehicle_reaches_the_goal_and_touches_nothing() {
    let _one = serial();
    let faults = ["--link-faults", "drop=0.2,jitter_ms=50,duplicate=0.02,seed=5"];
    let mut stack = Stack::start_with("scenarios/lab-21-boxes.toml", &faults);
    stack.takeoff();
    let o = stack.ground(&["goto", "3.9", "4.5", "0.95"]);
    assert!(o.status.success(), "goto: {}", said(&o));
    assert!(
        stack.wait(Duration::from_secs(120), |s| {
            s.mode.as_str() == "loiter" && (Vec3::from(s.position) - Vec3::from(GOAL)).norm() <= 0.1
        }),
        "goal not reached over the lossy link: {:?}",
        stack.status()
    );
    stack.land();
    let summary = stack.sim_summary();
    eprintln!("over the lossy link: {summary}");
    assert_eq!(summary["collisions"], 0, "{summary}");
    assert!(summary["min_clearance_m"].as_f64().unwrap() > 0.0, "{summary}");
    // The faults were there: of the set-points air sent (seen whole by this
    // test's faultless peer) the sim got about 0.8 × 1.02, not all.
    let sent = lock(&stack.setpoints).0 as f64;
    let received = summary["setpoints_received"].as_f64().unwrap();
    eprintln!("the sim received {received} of the {sent} set-points air sent");
    assert!(
        (0.7 * sent..0.9 * sent).contains(&received),
        "the sim received {received} of {sent} set-points: the link was not lossy"
    );
}

#[test]
fn rejections_give_their_reason_and_change_nothing() {
    let _one = serial();
    let stack = Stack::start("scenarios/lab-21-boxes.toml");
    let o = stack.ground(&["goto", "3.9", "4.5", "0.95"]);
    assert_eq!(o.status.code(), Some(1), "goto while idle: {}", said(&o));
    assert!(said(&o).contains("wrong mode"), "{}", said(&o));
    assert_eq!(stack.status().unwrap().mode.as_str(), "idle");

    stack.takeoff();
    let before = stack.status().unwrap();
    // inside box (0, 2): centre (0, 1.2192, 0.489)
    let o = stack.ground(&["goto", "0", "1.2192", "0.6"]);
    assert_eq!(o.status.code(), Some(1), "{}", said(&o));
    assert!(said(&o).contains("goal inside an inflated obstacle"), "{}", said(&o));
    let o = stack.ground(&["goto", "10", "10", "1"]);
    assert_eq!(o.status.code(), Some(1), "{}", said(&o));
    assert!(said(&o).contains("goal outside the arena"), "{}", said(&o));

    let o = stack.ground(&["status", "--json"]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let v: serde_json::Value = serde_json::from_str(text(&o.stdout).trim()).expect("status JSON");
    assert_eq!(v["mode"], "loiter", "{v}");
    assert!(v["goal"].is_null(), "{v}");
    for key in ["vehicle_id", "position", "velocity", "waypoint_index", "path_cost", "health"] {
        assert!(v.get(key).is_some(), "status --json lacks {key}: {v}");
    }
    // Map edits the vehicle's map would refuse are refused by the CLI
    // before anything is sent, with the rule's own reason (the vehicle's
    // refusal would be a generic one, after the edit timeout).
    let t = Instant::now();
    let o = stack.ground(&["map", "rm", "nosuch"]);
    assert_eq!(o.status.code(), Some(1), "{}", said(&o));
    assert!(said(&o).contains("rejected: no obstacle 'nosuch'"), "{}", said(&o));
    let o = stack.ground(&["map", "mv", "box-01", "50", "50", "1"]);
    assert_eq!(o.status.code(), Some(1), "{}", said(&o));
    assert!(said(&o).contains("rejected: 'box-01' is outside the arena"), "{}", said(&o));
    assert!(t.elapsed() < Duration::from_secs(3), "refused only after {:?}", t.elapsed());
    let o = stack.ground(&["map", "ls", "--json"]);
    let map: serde_json::Value = serde_json::from_str(text(&o.stdout).trim()).expect("map JSON");
    let box01 = map["obstacles"].as_array().unwrap().iter().find(|b| b["id"] == "box-01");
    assert!(box01.unwrap()["center"][0].as_f64().unwrap() < 7.0, "box-01 moved: {map}");

    let after = stack.status().unwrap();
    assert_eq!(after.mode, before.mode);
    assert!((Vec3::from(after.position) - Vec3::from(before.position)).norm() < 0.1);
}

/// `map load` of a scenario with a tracked obstacle: the tracker owns it,
/// so it is skipped and said so; the rest of the file applies (a box the
/// file adds is then on the vehicle's map).
#[test]
fn map_load_skips_the_tracked_obstacles_and_applies_the_rest() {
    let _one = serial();
    let stack = Stack::start("scenarios/lab-crossing.toml");
    let deadline = Instant::now() + Duration::from_secs(10);
    let tracked = || {
        let o = stack.ground(&["map", "ls"]);
        text(&o.stdout).lines().any(|l| l.starts_with("crosser") && l.ends_with("tracked"))
    };
    while !tracked() {
        assert!(Instant::now() < deadline, "the tracked sphere never reached air's map");
        std::thread::sleep(Duration::from_millis(200));
    }
    let scenario = std::fs::read_to_string(repo_path("scenarios/lab-crossing.toml")).unwrap();
    let file = std::env::temp_dir().join(format!("rrtqx-map-load-{}.toml", std::process::id()));
    let added = "\n[[obstacle]]\nid = \"loaded-box\"\nkind = \"box\"\ncenter = [3.9, 0.2, 1.1]\nhalf_extents = [0.05, 0.05, 0.05]\n";
    std::fs::write(&file, format!("{scenario}{added}")).unwrap();
    let o = stack.ground(&["map", "load", &file.display().to_string()]);
    let _ = std::fs::remove_file(&file);
    assert_eq!(o.status.code(), Some(0), "{}", said(&o));
    assert!(said(&o).contains("skipped: 'crosser' is a tracked obstacle"), "{}", said(&o));
    assert!(said(&o).contains("applied"), "{}", said(&o));
    let o = stack.ground(&["map", "ls"]);
    assert!(text(&o.stdout).lines().any(|l| l.starts_with("loaded-box")), "{}", said(&o));
}

/// A crate set down 2.6 cm beside the vehicle (no contact with its 0.2 m
/// body, but inside the planner's inflation): the takeoff is refused by
/// its pre-arm check, named, and the vehicle is never armed or commanded.
/// With the crate gone the same takeoff flies.
#[test]
fn a_takeoff_beside_a_crate_is_refused_by_its_pre_arm_check() {
    let _one = serial();
    let mut stack = Stack::start("scenarios/lab-21-boxes.toml");
    let crate_at = ["--center", "0.27", "0", "0.1", "--half-extents", "0.05", "0.05", "0.05"];
    let mut add = vec!["map", "add", "crate", "--kind", "box"];
    add.extend(crate_at);
    let o = stack.ground(&add);
    assert!(o.status.success(), "map add: {}", said(&o));
    let o = stack.ground(&["takeoff"]);
    assert_eq!(o.status.code(), Some(1), "takeoff beside the crate: {}", said(&o));
    assert!(
        said(&o).contains("pre-arm check 'obstacle'") && said(&o).contains("crate"),
        "{}",
        said(&o)
    );
    std::thread::sleep(Duration::from_millis(500));
    let s = stack.status().unwrap();
    assert!(s.mode.as_str() == "idle" && !s.health.armed && s.position[2] < 0.05, "{s:?}");
    assert_eq!(lock(&stack.setpoints).0, 0, "air commanded a refused takeoff");
    let o = stack.ground(&["map", "rm", "crate"]);
    assert!(o.status.success(), "map rm: {}", said(&o));
    stack.takeoff();
    stack.land();
    let summary = stack.sim_summary();
    assert_eq!(summary["collisions"], 0, "{summary}");
}

/// The operator's emergency stop: refused without --confirm, then the
/// motors stop in the air and the vehicle falls; air commands nothing more.
#[test]
fn kill_needs_confirm_then_stops_the_motors_where_the_vehicle_is() {
    let _one = serial();
    let stack = Stack::start("scenarios/lab-21-boxes.toml");
    stack.takeoff();
    let o = stack.ground(&["kill"]);
    assert_eq!(o.status.code(), Some(2), "kill without --confirm: {}", said(&o));
    assert!(said(&o).contains("--confirm"), "{}", said(&o));
    assert!(
        stack.wait(Duration::from_millis(500), |s| s.health.armed && s.mode.as_str() == "loiter")
    );
    let o = stack.ground(&["kill", "--confirm"]);
    assert!(o.status.success(), "kill: {}", said(&o));
    assert!(
        stack.wait(Duration::from_secs(5), |s| !s.health.armed && s.mode.as_str() == "idle"),
        "still armed after a kill: {:?}",
        stack.status()
    );
    assert!(stack.status().unwrap().health.message.contains("killed by the operator"));
    let killed_at = Instant::now();
    std::thread::sleep(Duration::from_millis(1000));
    let last = lock(&stack.setpoints).1.expect("set-points were seen");
    assert!(last < killed_at, "air kept commanding after the kill");
    assert!(
        stack.status().unwrap().position[2] < 0.2,
        "the vehicle did not fall: {:?}",
        stack.status()
    );
}

#[test]
fn ground_loss_lets_the_mission_finish_and_sim_loss_stops_commanding() {
    let _one = serial();
    let stack = Stack::start("scenarios/lab-21-boxes.toml");
    // A watching operator is the ground's presence.
    let mut watch = spawn_watch(&stack.ports);
    assert!(stack.wait(Duration::from_secs(10), |s| s.health.ground_link), "ground link not seen");
    stack.takeoff();
    let o = stack.ground(&["goto", "3.9", "4.5", "0.95"]);
    assert!(o.status.success(), "goto: {}", text(&o.stderr));
    std::thread::sleep(Duration::from_secs(2));
    assert!(stack.wait(Duration::from_secs(5), |s| s.mode.as_str() == "navigate-to-pose"));
    let _ = watch.kill();
    let _ = watch.wait();
    assert!(
        stack.wait(Duration::from_secs(10), |s| !s.health.ground_link),
        "air did not notice the ground going"
    );
    // A ground restarted mid-flight: air sees it again, still on its way.
    let mut watch = spawn_watch(&stack.ports);
    assert!(
        stack.wait(Duration::from_secs(10), |s| s.health.ground_link
            && s.mode.as_str() == "navigate-to-pose"),
        "air did not see the restarted ground mid-flight: {:?}",
        stack.status()
    );
    let o = stack.ground(&["status", "--json"]);
    assert!(o.status.success(), "status from the new ground: {}", said(&o));
    assert!(text(&o.stdout).contains("navigate-to-pose"), "{}", said(&o));
    assert!(
        stack.wait(Duration::from_secs(120), |s| {
            s.mode.as_str() == "loiter" && (Vec3::from(s.position) - Vec3::from(GOAL)).norm() <= 0.1
        }),
        "after the ground's restart the mission did not finish in loiter: {:?}",
        stack.status()
    );
    let _ = watch.kill();
    let _ = watch.wait();
    assert!(stack.wait(Duration::from_secs(10), |s| !s.health.ground_link), "ground still seen");

    // The sim dies: air reports vehicle lost and sends no more set-points.
    let mut stack = stack;
    let mut sim = stack.sim.take().unwrap();
    let _ = sim.child.as_mut().unwrap().kill();
    drop(sim);
    assert!(
        stack.wait(Duration::from_secs(10), |s| s.health.vehicle_lost),
        "air did not report the vehicle lost: {:?}",
        stack.status()
    );
    let lost_at = Instant::now();
    std::thread::sleep(Duration::from_millis(1500));
    let last = lock(&stack.setpoints).1.expect("set-points were seen");
    assert!(last < lost_at, "air kept commanding after the vehicle was lost");

    // The sim restarts (a new vehicle on the ground at the start): air takes
    // its states from seq 0 again and waits, idle, for the operator.
    stack.restart_sim();
    assert!(
        stack.wait(Duration::from_secs(15), |s| {
            !s.health.vehicle_lost
                && s.health.vehicle_link
                && s.mode.as_str() == "idle"
                && !s.health.armed
                && Vec3::from(s.position).norm() < 0.1
        }),
        "air did not take the restarted sim, idle on the ground: {:?}",
        stack.status()
    );
    std::thread::sleep(Duration::from_millis(500));
    let idle = lock(&stack.setpoints).1.expect("set-points were seen");
    assert!(idle < lost_at, "air commanded the restarted vehicle unasked");
    // The operator comes back: air sees the ground again and it commands.
    let mut watch = spawn_watch(&stack.ports);
    assert!(
        stack.wait(Duration::from_secs(10), |s| s.health.ground_link),
        "air did not see the restarted ground"
    );
    stack.takeoff();
    stack.land();
    let _ = watch.kill();
    let _ = watch.wait();
    let summary = stack.sim_summary();
    assert_eq!(summary["collisions"], 0, "{summary}");
    // The restarted sim's `alive/sim` token restarted air's plausibility
    // gate, so its first state (seq 0, stamp 0, at the start) was taken at
    // once. Without that reset each of its states would be dropped as
    // going back in time until a quarter second of them re-anchored it.
    let log = stack.stop_air();
    assert!(log.contains("a new vehicle stream"), "no new stream in air's log");
    let stopping = log.lines().find(|l| l.contains("rrtqx-air stopping")).expect("air's last line");
    assert_eq!(numbers_after(stopping, "reanchored="), [0], "{stopping}");
}

/// The low-battery failsafe flown: a battery losing 10 % of its thrust a
/// minute and a land level just under full make air land on the way to the
/// far goal, at a free spot, where the operator did not ask.
#[test]
fn a_low_battery_lands_the_vehicle_before_the_goal() {
    let _one = serial();
    let config =
        std::env::temp_dir().join(format!("rrtqx-low-battery-{}.toml", std::process::id()));
    std::fs::write(&config, "[failsafe]\ntakeoff_min_battery = 1.0\nland_battery = 0.985\n")
        .unwrap();
    let air_extra = ["--config", config.to_str().unwrap()];
    let mut stack = Stack::start_full("scenarios/wind-sag-mass.toml", &[], &air_extra);
    let o = stack.ground(&["takeoff", "--alt", "1.2"]);
    assert!(o.status.success(), "takeoff: {}", said(&o));
    assert!(stack.wait(Duration::from_secs(20), |s| s.mode.as_str() == "loiter"), "no takeoff");
    let far = [4.8, 4.6, 1.5];
    let o = stack.ground(&["goto", "4.8", "4.6", "1.5"]);
    assert!(o.status.success(), "goto: {}", said(&o));
    assert!(
        stack.wait(Duration::from_secs(30), |s| s
            .health
            .message
            .contains("below failsafe.land_battery")),
        "the low battery did not land the vehicle: {:?}",
        stack.status()
    );
    assert!(
        stack.wait(Duration::from_secs(30), |s| s.mode.as_str() == "idle" && !s.health.armed),
        "did not touch down: {:?}",
        stack.status()
    );
    let down = stack.status().unwrap();
    assert!(down.position[2] < 0.1, "{down:?}");
    assert!(
        (Vec3::from(down.position) - Vec3::from(far)).norm() > 0.5,
        "reached the goal: {down:?}"
    );
    let summary = stack.sim_summary();
    let _ = std::fs::remove_file(&config);
    assert_eq!(summary["collisions"], 0, "{summary}");
}

#[test]
fn land_over_a_shelf_flies_to_a_free_column_and_lands_without_contact() {
    let _one = serial();
    let v = demo_json("scenarios/land-over-shelf.toml", &["--lockstep"]);
    assert_eq!(v["outcome"], "landed", "{v}");
    assert_eq!(v["pass"], true, "{v}");
    assert_eq!(v["collisions"], 0, "{v}");
    assert_eq!(v["boundary_violations"], 0, "{v}");
}
