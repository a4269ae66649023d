//! The secure profile end to end (issue 12): sim, air and ground with the
//! configurations `rrtqx-ground keys init` writes, on loopback, in real
//! time. Strangers and peers with another role's identity try to command
//! and to forge; nothing they send has an effect and the flight goes on.

use crate::support::*;
use rrtqx_common::geometry::{Obstacle, Shape, Vec3};
use rrtqx_common::keys::Role;
use rrtqx_common::link::{Link, LinkArgs, Qos};
use rrtqx_common::msg::{
    AttitudeThrust, MapEdit, MapQuery, MapSnapshot, NavStatus, TrackedObstacles, VehicleCommand,
    VehicleState,
};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// A set of keys and configurations, made by the real command.
fn keys_init(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let o = ground_cmd(
        &["keys".into(), "init".into(), dir.display().to_string()],
        Duration::from_secs(30),
    );
    assert!(o.status.success(), "keys init: {}", said(&o));
    dir
}

/// One profile: where each role's configuration is, and the scheme.
struct Profile {
    configs: PathBuf,
    scheme: &'static str,
}

impl Profile {
    fn config(&self, role: &str) -> String {
        self.configs.join(format!("{role}.json5")).display().to_string()
    }
    fn endpoint(&self, port: u16) -> String {
        format!("{}/127.0.0.1:{port}", self.scheme)
    }
    fn link(&self, config: &str, connect: &[u16]) -> Link {
        Link::open(&LinkArgs {
            zenoh_config: Some(config.into()),
            connect: connect.iter().map(|p| self.endpoint(*p)).collect(),
            vehicle_id: "uav1".into(),
            ..Default::default()
        })
        .expect("open a session")
    }
}

struct SecureStack {
    _sim: ChildGuard,
    _air: ChildGuard,
    air_port: u16,
}

/// The secure profile's star (common::access): air listens, the sim
/// connects to it and listens nowhere.
fn start(profile: &Profile, log_dir: &Path) -> SecureStack {
    let air_port = free_port();
    let scenario = repo_path("scenarios/lab-21-boxes.toml").display().to_string();
    let sim = ChildGuard::spawn_logged(
        "rrtqx-sim",
        &[
            "--scenario".into(),
            scenario.clone(),
            "--zenoh-config".into(),
            profile.config("sim"),
            "--connect".into(),
            profile.endpoint(air_port),
        ],
        &log_dir.join("sim.log"),
    );
    let air = ChildGuard::spawn_logged(
        "rrtqx-air",
        &[
            "--scenario".into(),
            scenario,
            "--zenoh-config".into(),
            profile.config("air"),
            "--listen".into(),
            profile.endpoint(air_port),
        ],
        &log_dir.join("air.log"),
    );
    SecureStack { _sim: sim, _air: air, air_port }
}

/// `rrtqx-ground ARGS` as the holder of `config`, talking to air.
fn ground_as(
    profile: &Profile,
    config: &str,
    air_port: u16,
    args: &[&str],
) -> std::process::Output {
    let mut a: Vec<String> = args.iter().map(|s| s.to_string()).collect();
    a.extend([
        "--timeout-ms".into(),
        "2000".into(),
        "--zenoh-config".into(),
        config.into(),
        "--connect".into(),
        profile.endpoint(air_port),
    ]);
    ground_cmd(&a, Duration::from_secs(20))
}

fn forged_state(n: u64) -> VehicleState {
    VehicleState {
        seq: 1_000_000 + n,
        stamp_s: 1.0e4 + n as f64 * 0.01,
        p_world: [3.0, 3.0, 3.0],
        v_world: [0.0; 3],
        q_world_from_body: [1.0, 0.0, 0.0, 0.0],
        omega_body: [0.0; 3],
        armed: false,
        landed: true,
        offboard_loss: false,
        battery: 1.0,
    }
}

fn near_forged(s: &NavStatus) -> bool {
    (Vec3::from(s.position) - Vec3::new(3.0, 3.0, 3.0)).norm() < 1.0
}

/// The whole story on one profile: `stranger` is a configuration from
/// another `keys init` (another CA, other passwords).
fn strangers_and_other_roles_change_nothing(profile: &Profile, stranger: &str, log_dir: &Path) {
    let stack = start(profile, log_dir);
    let ground = profile.link(&profile.config("ground"), &[stack.air_port]);
    let watch = StatusWatch::new(&ground);
    assert!(
        watch.wait(Duration::from_secs(20), |s| s.health.vehicle_link),
        "no status with the vehicle link up over the secure profile; logs in {}",
        log_dir.display()
    );

    // Commands from a stranger and from the sim's identity get no reply.
    for (who, config) in [("a stranger", stranger.to_string()), ("the sim", profile.config("sim"))]
    {
        let o = ground_as(profile, &config, stack.air_port, &["takeoff"]);
        assert_eq!(o.status.code(), Some(4), "takeoff from {who}: {}", said(&o));
        assert!(said(&o).contains("no vehicle uav1 reachable"), "{}", said(&o));
        let o = ground_as(
            profile,
            &config,
            stack.air_port,
            &[
                "map", "add", "forged", "--kind", "sphere", "--center", "2", "2", "1", "--radius",
                "0.3",
            ],
        );
        assert_eq!(o.status.code(), Some(4), "map add from {who}: {}", said(&o));
    }
    assert_eq!(watch.status().unwrap().mode.as_str(), "idle");

    let o = ground_as(profile, &profile.config("ground"), stack.air_port, &["takeoff"]);
    assert!(o.status.success(), "the ground's takeoff: {}", said(&o));
    assert!(
        watch.wait(Duration::from_secs(20), |s| s.mode.as_str() == "loiter"
            && s.position[2] > 0.8
            && s.health.armed),
        "takeoff did not complete: {:?}",
        watch.status()
    );

    // A stranger reads no telemetry: it cannot even connect.
    let outsider = profile.link(stranger, &[stack.air_port]);
    let outsider_watch = StatusWatch::new(&outsider);
    std::thread::sleep(Duration::from_millis(1000));
    assert_eq!(outsider.connected_peers(), 0, "a stranger connected");
    assert!(outsider_watch.status().is_none(), "a stranger read the status");
    drop((outsider_watch, outsider));

    // Forgeries straight on the keys: the sim's identity edits the map and
    // asks it; the ground's identity publishes states, set-points and a
    // tracked obstacle, and kills the motors. Only air listens: what
    // reaches the vehicle goes through air's list.
    let as_sim = profile.link(&profile.config("sim"), &[stack.air_port]);
    assert!(wait_until(Duration::from_secs(5), || as_sim.connected_peers() >= 1));
    let as_ground = profile.link(&profile.config("ground"), &[stack.air_port]);
    assert!(wait_until(Duration::from_secs(5), || as_ground.connected_peers() >= 1));
    let edit = as_sim.publisher::<MapEdit>(&as_sim.keys().map_edit(), Qos::Command).unwrap();
    let sphere = Obstacle::new("forged", Shape::Sphere { radius: 0.3 }, Vec3::new(2.0, 2.0, 1.0));
    edit.put(&MapEdit::Upsert(sphere)).unwrap();
    let asked = as_sim.query::<MapQuery, MapSnapshot>(
        &as_sim.keys().map_state(),
        &MapQuery,
        Duration::from_millis(1500),
    );
    assert!(asked.is_err(), "air answered a map query from the sim's identity");
    // Air counted those refusals: Zenoh's trace event is the only sign of
    // them (`air/src/access_refusals.rs`).
    let air_log = log_dir.join("air.log");
    assert!(
        wait_until(Duration::from_secs(5), || std::fs::read_to_string(&air_log)
            .is_ok_and(|l| l.contains("access control refused"))),
        "air counted no refusal of the sim's nav query, map edit or map query; {}",
        air_log.display()
    );
    let state = as_ground
        .publisher::<VehicleState>(&as_ground.keys().vehicle_state(), Qos::Control)
        .unwrap();
    let command = as_ground
        .publisher::<VehicleCommand>(&as_ground.keys().vehicle_command(), Qos::VehicleCommand)
        .unwrap();
    let setpoint = as_ground
        .publisher::<AttitudeThrust>(&as_ground.keys().vehicle_setpoint(), Qos::Control)
        .unwrap();
    let tracked = as_ground
        .publisher::<TrackedObstacles>(&as_ground.keys().map_tracked(), Qos::Control)
        .unwrap();
    command.put(&VehicleCommand::Kill).unwrap();
    let until = Instant::now() + Duration::from_millis(1500);
    let mut seen = Vec::new();
    let mut n = 0;
    while Instant::now() < until {
        state.put(&forged_state(n)).unwrap();
        // Motors off, and a sphere on the vehicle: the sim would drop it,
        // air would hold it in its map.
        let now = watch.status().unwrap();
        let stamp_s = now.stamp_s;
        let q = [1.0, 0.0, 0.0, 0.0];
        setpoint
            .put(&AttitudeThrust { seq: 1_000_000 + n, stamp_s, q_world_from_body: q, thrust: 0.0 })
            .unwrap();
        let on_vehicle = Obstacle::new(
            "forged-tracked",
            Shape::Sphere { radius: 0.3 },
            Vec3::from(now.position),
        );
        tracked.put(&TrackedObstacles { stamp_s, obstacles: vec![on_vehicle] }).unwrap();
        n += 1;
        seen.extend(watch.status());
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(!seen.iter().any(near_forged), "air believed a forged state");
    let lowest = seen.iter().map(|s| s.position[2]).fold(f64::INFINITY, f64::min);
    assert!(
        lowest > 0.8,
        "forged set-points with the motors off moved the vehicle: down to {lowest:.2} m"
    );
    let map = ground
        .query::<MapQuery, MapSnapshot>(
            &ground.keys().map_state(),
            &MapQuery,
            Duration::from_secs(3),
        )
        .expect("the ground reads the map");
    assert!(map.tracked.is_empty(), "air took a forged tracked obstacle: {:?}", map.tracked);
    let now = watch.status().unwrap();
    assert!(
        now.mode.as_str() == "loiter" && now.health.armed && now.position[2] > 0.8,
        "the forged kill or state had an effect: {now:?}"
    );
    assert!(!map.obstacles.iter().any(|o| o.id == "forged"), "the sim's map edit was applied");

    // A spoofed liveliness token would hide a lost ground: with no ground
    // command running, the sim's identity declares `alive/ground`.
    assert!(
        watch.wait(Duration::from_secs(5), |s| !s.health.ground_link),
        "air still sees a ground with no ground command running: {:?}",
        watch.status()
    );
    let spoofed = as_sim.declare_alive(Role::Ground).expect("a token is declared locally");
    std::thread::sleep(Duration::from_millis(1500));
    assert!(
        !watch.status().unwrap().health.ground_link,
        "air believed the sim's alive/ground token"
    );
    drop(spoofed);

    // The flight goes on: the ground lands it.
    let o = ground_as(profile, &profile.config("ground"), stack.air_port, &["land"]);
    assert!(o.status.success(), "the ground's land: {}", said(&o));
    assert!(
        watch.wait(Duration::from_secs(30), |s| s.mode.as_str() == "idle" && !s.health.armed),
        "did not land: {:?}",
        watch.status()
    );
}

#[test]
fn with_tls_only_the_ground_commands_and_nothing_forged_has_an_effect() {
    let ours = keys_init("tls");
    let theirs = keys_init("tls-stranger");
    let profile = Profile { configs: ours.clone(), scheme: "tls" };
    let stranger = theirs.join("ground.json5").display().to_string();
    strangers_and_other_roles_change_nothing(&profile, &stranger, &ours);
    let _ = std::fs::remove_dir_all(&theirs);
    let _ = std::fs::remove_dir_all(&ours);
}

#[test]
fn with_user_passwords_only_the_ground_commands_and_nothing_forged_has_an_effect() {
    let ours = keys_init("usrpwd");
    let theirs = keys_init("usrpwd-stranger");
    let profile = Profile { configs: ours.join("usrpwd"), scheme: "tcp" };
    let stranger = theirs.join("usrpwd/ground.json5").display().to_string();
    strangers_and_other_roles_change_nothing(&profile, &stranger, &ours);
    let _ = std::fs::remove_dir_all(&theirs);
    let _ = std::fs::remove_dir_all(&ours);
}

/// What each binary says when asked to listen on `endpoint`, with `extra`
/// flags (its session then fails: no such address here).
fn listening_on(bin_name: &str, endpoint: &str, extra: &[String]) -> String {
    let scenario = repo_path("scenarios/lab-21-boxes.toml").display().to_string();
    let mut args: Vec<String> = match bin_name {
        "rrtqx-ground" => vec!["status".into(), "--timeout-ms".into(), "300".into()],
        _ => vec!["--scenario".into(), scenario],
    };
    args.extend(["--listen".into(), endpoint.into()]);
    args.extend(extra.iter().cloned());
    let mut child = std::process::Command::new(bin(bin_name))
        .args(&args)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("spawn {bin_name}: {e}"));
    let status = wait_bounded(&mut child, Duration::from_secs(20))
        .unwrap_or_else(|| panic!("{bin_name} did not exit"));
    let mut said = String::new();
    use std::io::Read;
    let _ = child.stderr.take().unwrap().read_to_string(&mut said);
    assert!(!status.success(), "{bin_name} listened on {endpoint}: {said}");
    plain(&said)
}

/// The open default off loopback warns, once, in every binary; the secure
/// profile does not. 192.0.2.1 (TEST-NET-1, RFC 5737) is no address of
/// this machine: the listener cannot bind, so the test opens no socket
/// and sends nothing anywhere, and each process exits after its warning.
#[test]
fn an_open_session_off_loopback_warns_once_and_the_secure_profile_does_not() {
    let keys = keys_init("warning");
    const WARNING: &str = "is not on loopback without authentication";
    for name in ["rrtqx-ground", "rrtqx-air", "rrtqx-sim"] {
        let open = listening_on(name, &format!("tcp/192.0.2.1:{}", free_port()), &[]);
        assert_eq!(open.matches(WARNING).count(), 1, "{name}: {open}");
        assert!(open.contains("tcp/192.0.2.1"), "{name} did not name the endpoint: {open}");
        let role = name.trim_start_matches("rrtqx-");
        let usrpwd = keys.join(format!("usrpwd/{role}.json5")).display().to_string();
        let secure = listening_on(
            name,
            &format!("tcp/192.0.2.1:{}", free_port()),
            &["--zenoh-config".into(), usrpwd],
        );
        assert!(!secure.contains(WARNING), "{name} warned with user/password: {secure}");
        assert!(secure.contains("192.0.2.1"), "{name} failed for another reason: {secure}");
    }
    // On loopback: no warning (the vehicle is not there, exit 4).
    let o = ground_cmd(
        &[
            "status".into(),
            "--timeout-ms".into(),
            "300".into(),
            "--connect".into(),
            format!("tcp/127.0.0.1:{}", free_port()),
        ],
        Duration::from_secs(20),
    );
    assert_eq!(o.status.code(), Some(4), "{}", said(&o));
    assert!(!said(&o).contains(WARNING), "{}", said(&o));
    let _ = std::fs::remove_dir_all(&keys);
}
