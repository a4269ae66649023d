//! The operator CLI's contract without a vehicle: help, bad input (exit 2)
//! and an unreachable vehicle (exit 4), each bounded in time. Flights with a
//! vehicle are in the workspace's end-to-end tests (`tests/flight.rs`).

use std::net::TcpListener;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// Run rrtqx-ground with `args`, killing it if it runs longer than `limit`.
fn run(args: &[&str], limit: Duration) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_rrtqx-ground"))
        .args(args)
        .env("RRTQX_NO_BUILD", "1")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn rrtqx-ground");
    let deadline = Instant::now() + limit;
    while Instant::now() < deadline {
        if child.try_wait().expect("try_wait").is_some() {
            return child.wait_with_output().expect("output");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = child.kill();
    let _ = child.wait();
    panic!("rrtqx-ground {args:?} ran longer than {limit:?}");
}

/// A loopback endpoint nobody listens on.
fn dead_endpoint() -> String {
    let port = TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    format!("tcp/127.0.0.1:{port}")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn help_lists_every_command() {
    let o = run(&["--help"], Duration::from_secs(10));
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    for cmd in [
        "takeoff", "goto", "loiter", "land", "cancel", "status", "watch", "map", "demo", "run",
        "report",
    ] {
        assert!(text.contains(cmd), "--help does not mention {cmd}:\n{text}");
    }
}

#[test]
fn no_vehicle_exits_4_naming_the_vehicle() {
    let ep = dead_endpoint();
    for mut args in [
        vec!["goto", "1", "2", "1", "--timeout-ms", "300"],
        vec!["status", "--timeout-ms", "300"],
        vec!["map", "ls", "--timeout-ms", "300"],
    ] {
        args.extend(["--connect", &ep, "--vehicle-id", "uav7"]);
        let o = run(&args, Duration::from_secs(20));
        assert_eq!(o.status.code(), Some(4), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains("no vehicle uav7 reachable"), "{args:?}: {}", stderr(&o));
    }
}

#[test]
fn bad_input_exits_2_saying_what_is_wrong() {
    let ep = dead_endpoint();
    let o = run(
        &["map", "add", "b1", "--kind", "pyramid", "--center", "1", "1", "1", "--connect", &ep],
        Duration::from_secs(20),
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("pyramid"), "{}", stderr(&o));

    let o = run(&["demo", "no/such/scenario.toml"], Duration::from_secs(20));
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("no/such/scenario.toml"), "{}", stderr(&o));

    let o = run(&["goto", "1", "2"], Duration::from_secs(10));
    assert_eq!(o.status.code(), Some(2), "clap rejects a missing coordinate");
}

#[test]
fn run_refuses_bad_scenarios_and_arguments_before_anything_flies() {
    let scenarios = concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios");
    let lab = format!("{scenarios}/lab-21-boxes.toml");
    let out = std::env::temp_dir().join(format!("rrtqx-cli-run-{}", std::process::id()));
    let out_s = out.display().to_string();
    // A missing file, then the same scenario twice (one result folder).
    for (args, says) in [
        (vec!["run", lab.as_str(), "no/such.toml", "--out", &out_s], "no/such.toml"),
        (vec!["run", lab.as_str(), lab.as_str(), "--out", &out_s], "is also the name of"),
        (vec!["run", lab.as_str(), "--shard", "3/2", "--out", &out_s], "1..=N"),
        (vec!["run", lab.as_str(), "--jobs", "0", "--out", &out_s], "jobs"),
    ] {
        let o = run(&args, Duration::from_secs(20));
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(says), "{args:?}: {}", stderr(&o));
    }
    assert!(!out.exists(), "nothing flew, nothing was written");
    let o = run(&["report", "no/such/dir"], Duration::from_secs(10));
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}

/// `view` with no `rerun` on PATH and nothing to record to says how to get
/// the viewer (the SDK's version) and how to record instead, and exits 2.
#[test]
fn view_without_a_viewer_says_how_to_get_one() {
    let empty = std::env::temp_dir().join(format!("rrtqx-no-rerun-{}", std::process::id()));
    std::fs::create_dir_all(&empty).unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_rrtqx-ground"))
        .args(["view", "--connect", &dead_endpoint()])
        .env("PATH", &empty)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn rrtqx-ground");
    let deadline = Instant::now() + Duration::from_secs(20);
    while child.try_wait().expect("try_wait").is_none() {
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!("view without a viewer did not exit");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let o = child.wait_with_output().expect("output");
    let said = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{said}");
    assert!(said.contains("pip install rerun-sdk==0.36.3"), "{said}");
    assert!(said.contains("--record FILE.rrd"), "{said}");
    let _ = std::fs::remove_dir(&empty);
}
