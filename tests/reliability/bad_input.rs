//! Files and arguments with errors (issue 12): every binary refuses them
//! at once with exit 2 and a message that names the file, the field or the
//! flag and the reason, and nothing starts (no session, no child).

use crate::support::*;
use std::path::PathBuf;
use std::time::{Duration, Instant};

fn write(name: &str, text: &str) -> PathBuf {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("bad-input-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// Run `bin ARGS`; it must exit 2 within a few seconds saying `says`.
fn refused(bin_name: &str, args: &[String], says: &[&str]) {
    let began = Instant::now();
    let mut child = std::process::Command::new(bin(bin_name))
        .args(args)
        .env("RRTQX_NO_BUILD", "1")
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let status = wait_bounded(&mut child, Duration::from_secs(10));
    let _ = child.kill();
    let o = child.wait_with_output().unwrap();
    let all = said(&o);
    assert_eq!(status.and_then(|s| s.code()), Some(2), "{bin_name} {args:?}: {all}");
    for s in says {
        assert!(all.contains(s), "{bin_name} {args:?} does not say '{s}': {all}");
    }
    assert!(began.elapsed() < Duration::from_secs(10));
}

/// A listen endpoint on loopback (multicast scouting off), for a sim that
/// must be refused before it opens its session: should it not be, it
/// still reaches nothing beyond this machine.
fn loopback_only() -> Vec<String> {
    link_flags(Some(free_port()), &[])
}

fn strs(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

const GOOD_ARENA: &str = "name = \"bad\"\n[arena]\nmin = [0.0, 0.0, 0.0]\nmax = [4.0, 4.0, 2.0]\n[vehicle]\nradius = 0.2\nstart = [1.0, 1.0, 0.0]\n";

#[test]
fn scenario_files_with_errors_are_refused_by_every_binary_naming_file_and_field() {
    let cases = [
        ("unknown-key.toml", format!("{GOOD_ARENA}colour = \"red\"\n"), "colour"),
        ("bad-arena.toml", GOOD_ARENA.replace("max = [4.0, 4.0, 2.0]", "max = [4.0, 4.0, -1.0]"), "arena.max"),
        ("wrong-type.toml", GOOD_ARENA.replace("radius = 0.2", "radius = \"big\""), "radius"),
        (
            "bad-obstacle.toml",
            format!("{GOOD_ARENA}[[obstacle]]\nid = \"o\"\nkind = \"sphere\"\ncenter = [2.0, 2.0, 1.0]\nradius = -0.3\n"),
            "radius",
        ),
        (
            "bad-step.toml",
            format!("{GOOD_ARENA}[[step]]\ncommand = \"fly\"\n"),
            "fly",
        ),
        (
            "bad-reason.toml",
            format!("{GOOD_ARENA}[[step]]\ncommand = \"takeoff\"\nexpect_rejected = \"because\"\n"),
            "because",
        ),
    ];
    for (name, text, field) in cases {
        let path = write(name, &text).display().to_string();
        refused("rrtqx-sim", &strs(&["--scenario", &path]), &[name, field]);
        refused("rrtqx-air", &strs(&["--scenario", &path]), &[name, field]);
        refused("rrtqx-air", &strs(&["--print-config", "--scenario", &path]), &[name, field]);
        refused("rrtqx-ground", &strs(&["demo", &path]), &[name, field]);
        refused("rrtqx-ground", &strs(&["run", &path]), &[name, field]);
    }
}

#[test]
fn air_configs_with_errors_are_refused_naming_the_key() {
    let lab = repo_path("scenarios/lab-21-boxes.toml").display().to_string();
    for (name, text, says) in [
        ("unknown.toml", "[failsafe]\nland_batery = 0.2\n", "land_batery"),
        ("range.toml", "[failsafe]\nland_battery = 2.0\n", "failsafe.land_battery"),
        ("type.toml", "[failsafe]\nvehicle_lost_s = \"soon\"\n", "vehicle_lost_s"),
        (
            "order.toml",
            "[failsafe]\nland_battery = 0.5\ntakeoff_min_battery = 0.4\n",
            "land_battery",
        ),
    ] {
        let path = write(name, text).display().to_string();
        refused("rrtqx-air", &strs(&["--scenario", &lab, "--config", &path]), &[name, says]);
        refused("rrtqx-air", &strs(&["--print-config", "--config", &path]), &[name, says]);
        // Ground checks the file with air before it starts anything.
        let out = write("never", "").with_file_name(format!("out-{name}"));
        let out_flag = out.display().to_string();
        for args in [
            vec!["run", &lab, "--air-config", &path, "--out", &out_flag],
            vec!["demo", &lab, "--air-config", &path],
            vec!["soak", &lab, "--flights", "1", "--air-config", &path, "--out", &out_flag],
        ] {
            refused("rrtqx-ground", &strs(&args), &["--air-config", name, says]);
            assert!(!out.exists(), "{args:?} made {}", out.display());
        }
    }
    // A good file is printed with its values over the defaults.
    let good = write("good.toml", "[failsafe]\nland_battery = 0.25\n");
    let o = std::process::Command::new(bin("rrtqx-air"))
        .args(["--print-config", "--config"])
        .arg(&good)
        .output()
        .unwrap();
    let printed = text(&o.stdout);
    assert!(o.status.success(), "{}", said(&o));
    assert!(printed.contains("land_battery = 0.25"), "{printed}");
    assert!(printed.contains("takeoff_min_battery = 0.3"), "{printed}");
}

#[test]
fn arguments_out_of_range_are_refused_before_anything_starts() {
    let lab = repo_path("scenarios/lab-21-boxes.toml").display().to_string();
    let ground: &[(&[&str], &str)] = &[
        (&["goto", "nan", "0", "1"], "finite"),
        (&["goto", "1", "inf", "1"], "finite"),
        (&["takeoff", "--alt", "-1"], "--alt"),
        (&["takeoff", "--alt", "0"], "--alt"),
        (&["run", &lab, "--jobs", "0"], "--jobs"),
        (&["run", &lab, "--seeds", "0"], "--seeds"),
        (&["run", &lab, "--shard", "3/2"], "--shard"),
        (&["run", "scenarios/none.toml"], "none.toml"),
        (&["soak", "--flights", "0"], "--flights"),
        (&["kill"], "--confirm"),
        (&["status", "--vehicle-id", "a/b"], "vehicle id"),
        (&["status", "--link-faults", "drop=2"], "drop must be in"),
        (&["status", "--link-faults", "loss=0.1"], "unknown key 'loss'"),
        (&["status", "--zenoh-config", "/nonexistent/z.json5"], "/nonexistent/z.json5"),
    ];
    for (args, says) in ground {
        refused("rrtqx-ground", &strs(args), &[says]);
    }
    refused(
        "rrtqx-sim",
        &strs(&["--scenario", &lab, "--lockstep", "--link-faults", "drop=0.1"]),
        &["--link-faults", "lockstep"],
    );
    refused("rrtqx-sim", &strs(&["--scenario", &lab, "--duration", "-1"]), &["--duration"]);
    // written at exit, so checked at start
    refused(
        "rrtqx-sim",
        &[strs(&["--scenario", &lab, "--summary-json", "/nonexistent/s.json"]), loopback_only()]
            .concat(),
        &["--summary-json", "cannot be written"],
    );
    // a dangling symbolic link is refused and left as it was (the check
    // once removed the link and left an empty target)
    let link = write("placeholder", "").with_file_name("gone-target");
    let dangling = link.with_file_name("dangling.json");
    let _ = std::fs::remove_file(&dangling);
    std::os::unix::fs::symlink(&link, &dangling).unwrap();
    refused(
        "rrtqx-sim",
        &[
            strs(&["--scenario", &lab, "--summary-json", dangling.to_str().unwrap()]),
            loopback_only(),
        ]
        .concat(),
        &["--summary-json"],
    );
    assert!(std::fs::symlink_metadata(&dangling).is_ok_and(|m| m.file_type().is_symlink()));
    assert!(!link.exists(), "the link's target was created");
    // a demo's folder is made after every other check, and one that cannot
    // be made is refused before anything flies
    refused(
        "rrtqx-ground",
        &strs(&["demo", &lab, "--out", "/proc/none/demo"]),
        &["/proc/none/demo"],
    );
    refused(
        "rrtqx-ground",
        &strs(&["keys", "init", "/proc/none/k", "--host", "uav 1"]),
        &["--host"],
    );
    refused("rrtqx-air", &strs(&["--scenario", &lab, "--vehicle", "serial"]), &["serial"]);
    refused("rrtqx-air", &strs(&["--scenario", &lab, "--vehicle-id", "*"]), &["vehicle id"]);
}
