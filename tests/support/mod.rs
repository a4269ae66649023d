//! Shared pieces of the end-to-end tests: free loopback ports, the built
//! binaries, child processes that die with the test, and bounded waits.
//!
//! The binaries come from `cargo test --workspace`, which builds every
//! member's binaries before running any test (each member has tests).
#![allow(dead_code)]

use rrtqx_common::link::{loopback, Link, LinkArgs, Subscription};
use rrtqx_common::msg::NavStatus;
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// A TCP port on 127.0.0.1 that was free a moment ago.
pub fn free_port() -> u16 {
    free_ports::<1>()[0]
}

/// `N` distinct free ports: held at once while they are picked.
pub fn free_ports<const N: usize>() -> [u16; N] {
    let held: Vec<TcpListener> =
        (0..N).map(|_| TcpListener::bind("127.0.0.1:0").expect("bind 127.0.0.1:0")).collect();
    std::array::from_fn(|i| held[i].local_addr().unwrap().port())
}

/// Path of a workspace binary next to this test's target directory.
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("current exe");
    let dir = exe.parent().and_then(Path::parent).expect("target/<profile>");
    let path = dir.join(name);
    assert!(
        path.exists(),
        "{} is missing: run the tests with `cargo test --workspace`, which builds it",
        path.display()
    );
    path
}

pub fn repo_path(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// A child process that is killed when dropped (also when a test fails).
pub struct ChildGuard {
    pub child: Option<Child>,
    pub name: String,
}

impl ChildGuard {
    pub fn spawn(name: &str, args: &[String]) -> ChildGuard {
        Self::spawn_with_stderr(name, args, Stdio::inherit())
    }

    /// Like [`ChildGuard::spawn`], its log (stderr) written to `log`.
    pub fn spawn_logged(name: &str, args: &[String], log: &Path) -> ChildGuard {
        let file = std::fs::File::create(log).unwrap_or_else(|e| panic!("{}: {e}", log.display()));
        Self::spawn_with_stderr(name, args, Stdio::from(file))
    }

    fn spawn_with_stderr(name: &str, args: &[String], stderr: Stdio) -> ChildGuard {
        let child = Command::new(bin(name))
            .args(args)
            .env("RUST_LOG", "info,zenoh=warn")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(stderr)
            .spawn()
            .unwrap_or_else(|e| panic!("spawn {name}: {e}"));
        ChildGuard { child: Some(child), name: name.to_string() }
    }

    /// Send SIGTERM and wait (bounded) for a clean exit; returns stdout.
    pub fn terminate(mut self, within: Duration) -> (std::process::ExitStatus, String) {
        let mut child = self.child.take().expect("child");
        let pid = child.id() as i32;
        // SAFETY: plain kill(2) on our own child's pid.
        unsafe { libc::kill(pid, libc::SIGTERM) };
        let status = wait_bounded(&mut child, within)
            .unwrap_or_else(|| panic!("{} did not exit within {within:?} of SIGTERM", self.name));
        let mut out = String::new();
        if let Some(mut s) = child.stdout.take() {
            use std::io::Read;
            let _ = s.read_to_string(&mut out);
        }
        (status, out)
    }
}

impl Drop for ChildGuard {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

pub fn wait_bounded(child: &mut Child, within: Duration) -> Option<std::process::ExitStatus> {
    let deadline = Instant::now() + within;
    while Instant::now() < deadline {
        if let Ok(Some(status)) = child.try_wait() {
            return Some(status);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    None
}

/// Poll `cond` every 10 ms until it holds or `within` elapses.
pub fn wait_until(within: Duration, mut cond: impl FnMut() -> bool) -> bool {
    let deadline = Instant::now() + within;
    while Instant::now() < deadline {
        if cond() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    cond()
}

/// Link flags for a process that listens on `listen` and connects to `connect`.
pub fn link_flags(listen: Option<u16>, connect: &[u16]) -> Vec<String> {
    let mut v = Vec::new();
    if let Some(p) = listen {
        v.push("--listen".into());
        v.push(loopback(p));
    }
    for p in connect {
        v.push("--connect".into());
        v.push(loopback(*p));
    }
    v
}

/// A test peer's session on loopback.
pub fn test_link(listen: Option<u16>, connect: &[u16]) -> Link {
    let args = LinkArgs {
        listen: listen.map(loopback).into_iter().collect(),
        connect: connect.iter().map(|p| loopback(*p)).collect(),
        vehicle_id: "uav1".into(),
        ..Default::default()
    };
    Link::open(&args).expect("open test link")
}

/// A watching operator: `rrtqx-ground watch --json` against `ports`, its
/// output discarded (its liveliness token is the ground's presence).
pub fn spawn_watch(ports: &[u16]) -> Child {
    watch_with_stderr(ports, Stdio::null())
}

/// A watching operator whose log (stderr) goes to `log`.
pub fn spawn_watch_logged(ports: &[u16], log: &Path) -> Child {
    watch_with_stderr(ports, Stdio::from(std::fs::File::create(log).expect("the watch's log")))
}

fn watch_with_stderr(ports: &[u16], stderr: Stdio) -> Child {
    let mut args = vec!["watch".to_string(), "--json".into()];
    args.extend(link_flags(None, ports));
    Command::new(bin("rrtqx-ground"))
        .args(&args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(stderr)
        .spawn()
        .expect("spawn rrtqx-ground watch")
}

/// `rrtqx-ground ARGS`, killed if it runs longer than `limit`.
pub fn ground_cmd(args: &[String], limit: Duration) -> Output {
    ground_cmd_at(&bin("rrtqx-ground"), args, limit)
}

/// A directory holding rrtqx-ground beside an rrtqx-sim that starts 1.2 s
/// late and an rrtqx-air 0.4 s late (shell scripts that sleep, then exec the
/// real binaries): ground's first connection to the sim is refused, and air
/// reaches the sim before ground does. The sim also re-sends a lockstep
/// state after 40 ms without an answer instead of 2 s, as a loaded machine
/// makes it do now and then: air answers each again. Returns that ground.
pub fn ground_with_late_peers() -> PathBuf {
    // One folder per call: two tests of one binary may each want one.
    static CALLS: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
    let n = CALLS.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
    let dir =
        Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("late-{}-{n}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("create the late-peers directory");
    let ground = dir.join("rrtqx-ground");
    let _ = std::fs::remove_file(&ground);
    if std::fs::hard_link(bin("rrtqx-ground"), &ground).is_err() {
        std::fs::copy(bin("rrtqx-ground"), &ground).expect("copy rrtqx-ground");
    }
    for (name, delay_s, extra) in
        [("rrtqx-sim", "1.2", " --lockstep-resend-ms 40"), ("rrtqx-air", "0.4", "")]
    {
        let script = dir.join(name);
        let real = bin(name);
        std::fs::write(
            &script,
            format!("#!/bin/sh\nsleep {delay_s}\nexec '{}' \"$@\"{extra}\n", real.display()),
        )
        .expect("write a late-start script");
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&script, std::fs::Permissions::from_mode(0o755))
            .expect("make the script executable");
    }
    ground
}

/// The rrtqx-ground at `exe` with ARGS, killed if it runs longer than `limit`.
pub fn ground_cmd_at(exe: &Path, args: &[String], limit: Duration) -> Output {
    let mut child = Command::new(exe)
        .args(args)
        .env("RRTQX_NO_BUILD", "1")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn rrtqx-ground");
    if wait_bounded(&mut child, limit).is_none() {
        let _ = child.kill();
        let _ = child.wait();
        panic!("rrtqx-ground {args:?} ran longer than {limit:?}");
    }
    child.wait_with_output().expect("output")
}

pub fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// Everything a command printed.
pub fn said(o: &Output) -> String {
    format!("{}{}", text(&o.stdout), text(&o.stderr))
}

/// The latest `status` air published, and bounded waits on it.
pub struct StatusWatch {
    latest: Arc<Mutex<Option<NavStatus>>>,
    _sub: Subscription,
}

impl StatusWatch {
    pub fn new(link: &Link) -> StatusWatch {
        let latest = Arc::new(Mutex::new(None));
        let l = latest.clone();
        let sub = link
            .subscribe::<NavStatus, _>(&link.keys().status(), move |m| {
                *l.lock().unwrap_or_else(|p| p.into_inner()) = Some(m)
            })
            .expect("subscribe to status");
        StatusWatch { latest, _sub: sub }
    }

    pub fn status(&self) -> Option<NavStatus> {
        self.latest.lock().unwrap_or_else(|p| p.into_inner()).clone()
    }

    /// Poll until the latest status meets `cond`, for at most `within`.
    pub fn wait(&self, within: Duration, cond: impl Fn(&NavStatus) -> bool) -> bool {
        wait_until(within, || self.status().is_some_and(|s| cond(&s)))
    }
}

/// `rrtqx-ground demo SCENARIO --json EXTRA…`: its JSON summary, with the
/// exit code checked against its `pass`.
pub fn demo_json(scenario: &str, extra: &[&str]) -> serde_json::Value {
    let mut args =
        vec!["demo".to_string(), repo_path(scenario).display().to_string(), "--json".into()];
    args.extend(extra.iter().map(|s| s.to_string()));
    let o = ground_cmd(&args, Duration::from_secs(300));
    let out = text(&o.stdout);
    let line = out.lines().last().unwrap_or_else(|| panic!("no demo output: {}", text(&o.stderr)));
    let v: serde_json::Value = serde_json::from_str(line).expect("demo JSON");
    assert_eq!(o.status.code(), Some(if v["pass"] == true { 0 } else { 1 }), "{v}");
    v
}

/// A log line without its colours.
pub fn plain(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut chars = text.chars();
    while let Some(c) = chars.next() {
        if c == '\x1b' {
            for c in chars.by_ref() {
                if c.is_ascii_alphabetic() {
                    break;
                }
            }
        } else {
            out.push(c);
        }
    }
    out
}

/// The integers in `line` after `field` up to the next field (`[..]` lists too).
pub fn numbers_after(line: &str, field: &str) -> Vec<u64> {
    let at = line.find(field).unwrap_or_else(|| panic!("{field} in {line}")) + field.len();
    let rest = &line[at..];
    let end = if rest.starts_with('[') {
        rest.find(']').unwrap_or(rest.len())
    } else {
        rest.find(' ').unwrap_or(rest.len())
    };
    rest[..end]
        .split(|c: char| !c.is_ascii_digit())
        .filter(|t| !t.is_empty())
        .map(|t| t.parse().unwrap())
        .collect()
}
