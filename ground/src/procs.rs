//! Child processes of `demo`: the sibling binaries, free loopback ports,
//! and children that are stopped (SIGTERM, then kill) whatever happens.

use crate::cpu_slot::CpuSlot;
use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// `N` TCP ports on 127.0.0.1 that were free a moment ago, distinct: all
/// held at once while they are picked, so one flight's children never draw
/// the same port. Another process may still take one before its child
/// binds it; `flight::Running::start` then starts again on new ports.
pub fn free_ports<const N: usize>() -> Result<[u16; N]> {
    let mut held = Vec::with_capacity(N);
    let mut ports = [0; N];
    for port in &mut ports {
        let l = std::net::TcpListener::bind("127.0.0.1:0").context("binding 127.0.0.1:0")?;
        *port = l.local_addr()?.port();
        held.push(l);
    }
    Ok(ports)
}

/// Is nothing listening on TCP port `port` of 127.0.0.1? (A process that
/// outlived its stop still holds its listener; closed connections in
/// TIME_WAIT do not count, as std's listener reuses the address.)
pub fn port_free(port: u16) -> bool {
    std::net::TcpListener::bind(("127.0.0.1", port)).is_ok()
}

/// A UDP port on 127.0.0.1 that was free a moment ago.
pub fn free_udp_port() -> Result<u16> {
    let s = std::net::UdpSocket::bind("127.0.0.1:0").context("binding udp 127.0.0.1:0")?;
    Ok(s.local_addr()?.port())
}

/// The directory holding this binary (and its siblings rrtqx-sim, rrtqx-air).
fn bin_dir() -> Result<PathBuf> {
    let exe = std::env::current_exe().context("locating rrtqx-ground")?;
    Ok(exe.parent().context("rrtqx-ground has no directory")?.to_path_buf())
}

/// Path of a sibling binary. Under `cargo run` (CARGO is set) the siblings
/// are built first, once per process and in the same profile, so the demo
/// never runs stale ones — with cargo's progress on stderr, since the first
/// build takes minutes; `RRTQX_NO_BUILD=1` (the end-to-end tests, which
/// cargo already built) skips that. The build names rrtqx-ground too, though
/// it is fresh: cargo unifies the dependencies' features over the packages
/// it is given, and without ground serde, syn, rustls, tokio-util and a
/// dozen more would get other features than `cargo run -p rrtqx-ground`
/// gave them, so everything above them (zenoh's whole tree) would be
/// compiled a second time.
pub fn sibling(name: &str) -> Result<PathBuf> {
    static BUILT: std::sync::OnceLock<Result<(), String>> = std::sync::OnceLock::new();
    let dir = bin_dir()?;
    let no_build = std::env::var_os("RRTQX_NO_BUILD").is_some_and(|v| !v.is_empty() && v != "0");
    if let (Ok(cargo), false) = (std::env::var("CARGO"), no_build) {
        let built = BUILT.get_or_init(|| {
            let release = dir.file_name().is_some_and(|d| d == "release");
            let mut cmd = Command::new(cargo);
            cmd.args(["build", "--bins"]);
            cmd.args(["-p", "rrtqx-ground", "-p", "rrtqx-sim", "-p", "rrtqx-air"]);
            if release {
                cmd.arg("--release");
            }
            if let Ok(manifest) = std::env::var("CARGO_MANIFEST_DIR") {
                cmd.current_dir(Path::new(&manifest).join(".."));
            }
            // `cargo run` gave this process its package's variables; build
            // scripts that watch them (ring's: CARGO_PKG_NAME,
            // CARGO_MANIFEST_DIR) would see them change, run again, and
            // take rustls, zenoh's links and rerun's gRPC client with them,
            // here and again in the next plain cargo command.
            for (key, _) in std::env::vars_os() {
                if key.to_str().is_some_and(is_package_variable) {
                    cmd.env_remove(key);
                }
            }
            eprintln!("rrtqx-ground: building rrtqx-sim and rrtqx-air (minutes the first time)");
            match cmd.stdout(Stdio::null()).status() {
                Ok(s) if s.success() => Ok(()),
                Ok(s) => Err(format!("building rrtqx-sim and rrtqx-air failed ({s})")),
                Err(e) => Err(format!("building rrtqx-sim and rrtqx-air: {e}")),
            }
        });
        if let Err(e) = built {
            bail!("{e}");
        }
    }
    let path = dir.join(name);
    if !path.exists() {
        bail!(
            "{} not found next to rrtqx-ground (build the workspace: cargo build --workspace)",
            path.display()
        );
    }
    Ok(path)
}

/// A variable cargo sets for the package it runs or builds (not one of its
/// configuration variables such as `CARGO_HOME` or `CARGO_TARGET_DIR`).
fn is_package_variable(key: &str) -> bool {
    key.starts_with("CARGO_PKG_")
        || key.starts_with("CARGO_MANIFEST_")
        || matches!(
            key,
            "CARGO_CRATE_NAME" | "CARGO_BIN_NAME" | "CARGO_PRIMARY_PACKAGE" | "OUT_DIR"
        )
}

/// An `--air-config` file air would refuse: caught before anything starts.
#[derive(Debug, thiserror::Error)]
#[error("--air-config: {0}")]
pub struct BadAirConfig(String);

/// The air binary, once it accepts `config` (`rrtqx-air --print-config
/// --config FILE` checks every key as a flight would).
pub fn air_bin_checked(config: Option<&Path>) -> Result<PathBuf> {
    let air = sibling("rrtqx-air")?;
    let Some(config) = config else {
        return Ok(air);
    };
    let out = Command::new(&air)
        .arg("--print-config")
        .arg("--config")
        .arg(config)
        .stdin(Stdio::null())
        .output()
        .with_context(|| format!("starting {}", air.display()))?;
    if !out.status.success() {
        let said = String::from_utf8_lossy(&out.stderr);
        let said = said.trim().trim_start_matches("rrtqx-air: ");
        return Err(BadAirConfig(said.to_string()).into());
    }
    Ok(air)
}

/// A scenario path as given, or, when it is relative and not found from
/// here, the same path in the source tree this binary was built from (the
/// default `scenarios/…` of `demo` and `soak` then works from any folder).
pub fn scenario_file(path: &Path) -> PathBuf {
    let in_tree = Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(path);
    if path.is_relative() && !path.exists() && in_tree.is_file() {
        in_tree
    } else {
        path.to_path_buf()
    }
}

/// An `--out` folder that cannot be made.
#[derive(Debug, thiserror::Error)]
#[error("--out {0}")]
pub struct BadOutDir(String);

/// Make the `--out` folder (after every other check of the input, so a
/// refused command leaves nothing behind).
pub fn create_out_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| BadOutDir(format!("{}: {e}", dir.display())).into())
}

/// The exit code for a failed `demo`, `run` or `soak`: 2 for input the user
/// must fix, 1 otherwise.
pub fn exit_code_for(e: &anyhow::Error) -> i32 {
    if e.is::<BadAirConfig>() || e.is::<BadOutDir>() {
        crate::commands::EXIT_BAD_INPUT
    } else {
        crate::commands::EXIT_REFUSED
    }
}

/// A child that is stopped when dropped.
pub struct Proc {
    pub name: &'static str,
    child: Option<Child>,
}

impl Proc {
    pub fn spawn(
        name: &'static str,
        path: &Path,
        args: &[String],
        log: &Path,
        cpu: Option<&CpuSlot>,
    ) -> Result<Proc> {
        let stderr =
            std::fs::File::create(log).with_context(|| format!("creating {}", log.display()))?;
        let mut command = Command::new(path);
        crate::cpu_slot::confine(&mut command, cpu);
        let child = command
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(stderr)
            .spawn()
            .with_context(|| format!("starting {}", path.display()))?;
        Ok(Proc { name, child: Some(child) })
    }

    /// The child's process id (None once stopped).
    pub fn pid(&self) -> Option<u32> {
        self.child.as_ref().map(Child::id)
    }

    /// Has it exited by itself?
    pub fn exited(&mut self) -> Option<std::process::ExitStatus> {
        self.child.as_mut().and_then(|c| c.try_wait().ok().flatten())
    }

    /// SIGTERM, wait up to `grace`, then kill.
    pub fn stop(&mut self, grace: Duration) -> Option<std::process::ExitStatus> {
        let mut child = self.child.take()?;
        if let Ok(Some(s)) = child.try_wait() {
            return Some(s);
        }
        // SAFETY: kill(2) on our own child's pid.
        unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
        let deadline = Instant::now() + grace;
        while Instant::now() < deadline {
            if let Ok(Some(s)) = child.try_wait() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = child.kill();
        child.wait().ok()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.stop(Duration::from_secs(3));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_port_with_a_listener_is_not_free() {
        let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("a loopback port");
        let port = listener.local_addr().expect("its address").port();
        assert!(!port_free(port), "held by a listener");
        drop(listener);
        assert!(port_free(port), "free once the listener is gone");
    }

    #[test]
    fn the_nested_build_drops_the_package_variables_and_keeps_cargos_configuration() {
        for key in ["CARGO_PKG_NAME", "CARGO_PKG_VERSION_MAJOR", "CARGO_MANIFEST_DIR", "OUT_DIR"] {
            assert!(is_package_variable(key), "{key}");
        }
        for key in ["CARGO_HOME", "CARGO_TARGET_DIR", "CARGO_BUILD_JOBS", "CARGO", "PATH"] {
            assert!(!is_package_variable(key), "{key}");
        }
    }
}
