//! `rrtqx-ground run` records each flight without any Rerun viewer on the
//! machine: DIR/<name>-s<seed>/recording.rrd, decoded here with the SDK's
//! own decoder, holds every entity path of ARCHITECTURE.md's table (the
//! contract other tools read), on the `sim_time` timeline; position.png and
//! q_hat.png beside it are real figures. The scenario has boxes and a
//! tracked (moving) sphere. And `demo --view` without a viewer records
//! all the same, and its summary says where.

mod support;

use rerun::log::{Chunk, LogMsg};
use std::collections::BTreeSet;
use std::path::Path;
use std::time::Duration;
use support::{ground_cmd, repo_path, said, text};

/// ARCHITECTURE.md's entity paths, besides `world/obstacles/<id>` and
/// `world/obstacles_inflated/<id>`.
const FIXED: [&str; 22] = [
    "world",
    "world/arena",
    "world/tree",
    "world/path",
    "world/waypoints",
    "world/vehicle",
    "world/vehicle/body",
    "world/vehicle/arms",
    "world/trail",
    "world/setpoint",
    "plots/position/x",
    "plots/position/y",
    "plots/position/z",
    "plots/setpoint/x",
    "plots/setpoint/y",
    "plots/setpoint/z",
    "plots/q_hat",
    "plots/critic_norm",
    "plots/actor_norm",
    "plots/tracking_error",
    "plots/repair_ms",
    "events",
];

/// The paths of FIXED that are logged once, static.
const STATIC: [&str; 4] = ["world", "world/arena", "world/vehicle/body", "world/vehicle/arms"];

/// The chunks of a finished .rrd (it must end with its stream footer).
fn chunks(file: &Path) -> Vec<Chunk> {
    use re_log_encoding::{Decodable, StreamFooter};
    let bytes = std::fs::read(file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
    let n = StreamFooter::ENCODED_SIZE_BYTES;
    assert!(
        bytes.len() > n && StreamFooter::from_rrd_bytes(&bytes[bytes.len() - n..]).is_ok(),
        "{} has no footer: the recording was not finished",
        file.display()
    );
    re_log_encoding::DecoderApp::decode_lazy(&bytes[..])
        .map(|m| m.unwrap_or_else(|e| panic!("{} does not decode: {e}", file.display())))
        .filter_map(|m| match m {
            LogMsg::ArrowMsg(_, arrow) => Some(Chunk::from_arrow_msg(&arrow).expect("a chunk")),
            _ => None,
        })
        .collect()
}

/// (width, height, share of pixels that are not white) of a PNG.
fn png_figure(file: &Path) -> (u32, u32, f64) {
    let bytes = std::fs::read(file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
    assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"), "{} is not a PNG", file.display());
    let mut reader = png::Decoder::new(std::io::Cursor::new(bytes)).read_info().expect("a PNG");
    let mut buf = vec![0; reader.output_buffer_size().expect("a size")];
    let info = reader.next_frame(&mut buf).expect("a frame");
    let step = info.color_type.samples();
    let px = &buf[..info.buffer_size()];
    let inked = px.chunks_exact(step).filter(|p| p[..3] != [255, 255, 255]).count();
    (info.width, info.height, inked as f64 / (px.len() / step) as f64)
}

#[test]
fn run_records_every_flight_and_draws_its_figures() {
    let out = std::env::temp_dir().join(format!("rrtqx-record-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let scenario = repo_path("scenarios/lab-crossing.toml").display().to_string();
    let args: Vec<String> = ["run", &scenario, "--json", "--out", &out.display().to_string()]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let o = ground_cmd(&args, Duration::from_secs(300));
    let all = said(&o);
    let results: serde_json::Value =
        serde_json::from_str(text(&o.stdout).trim()).unwrap_or_else(|_| panic!("{all}"));
    let outcome = results[0]["outcome"].as_str().unwrap_or("?").to_string();
    assert!(!["error", "aborted"].contains(&outcome.as_str()), "the flight did not fly: {all}");

    let dir = out.join("lab-crossing-s1");
    assert!(dir.join("result.json").exists(), "{all}");
    let chunks = chunks(&dir.join("recording.rrd"));
    let paths = |is_static: bool| -> BTreeSet<String> {
        chunks
            .iter()
            .filter(|c| c.is_static() == is_static)
            .map(|c| c.entity_path().to_string().trim_start_matches('/').into())
            .collect()
    };
    let (statics, temporal) = (paths(true), paths(false));
    // Each path has data of its own: the static ones static, the others
    // on sim_time (a plot's static series style alone does not count).
    for path in FIXED {
        let (set, what) =
            if STATIC.contains(&path) { (&statics, "static") } else { (&temporal, "on sim_time") };
        assert!(set.contains(path), "{path} is not in the recording {what}; it has {set:?}");
    }
    for parent in ["world/obstacles", "world/obstacles_inflated"] {
        for id in ["box-01", "crosser"] {
            let p = format!("{parent}/{id}");
            assert!(temporal.contains(&p), "{p} is not in the recording; it has {temporal:?}");
        }
    }
    for c in chunks.iter().filter(|c| !c.is_static()) {
        assert!(
            c.timelines().keys().any(|t| t.as_str() == "sim_time"),
            "{} is logged off the sim_time timeline",
            c.entity_path()
        );
    }
    // The vehicle moved on the recording's timeline.
    let vehicle_rows: usize = chunks
        .iter()
        .filter(|c| c.entity_path().to_string() == "/world/vehicle")
        .map(|c| c.num_rows())
        .sum();
    assert!(vehicle_rows > 100, "only {vehicle_rows} vehicle poses");

    let (w, h, inked) = png_figure(&dir.join("position.png"));
    assert!(w >= 800 && h >= 600, "position.png is {w}x{h}");
    assert!(inked > 0.02, "position.png is nearly blank ({inked:.3} inked)");
    let (w, _, inked) = png_figure(&dir.join("q_hat.png"));
    assert!(w >= 800, "q_hat.png is {w} wide");
    assert!(inked > 0.01, "q_hat.png is nearly blank ({inked:.3} inked)");
    let _ = std::fs::remove_dir_all(&out);
}

/// `demo --view` on a machine without the viewer: it says how to get one,
/// flies anyway, and its summary gives the tracking RMS, the repairs and
/// the recording, a finished .rrd with the vehicle in it.
#[test]
fn demo_without_a_viewer_records_and_its_summary_says_where() {
    let no_rerun = std::env::temp_dir().join(format!("rrtqx-no-viewer-{}", std::process::id()));
    std::fs::create_dir_all(&no_rerun).unwrap();
    let scenario = repo_path("scenarios/lab-21-boxes.toml").display().to_string();
    let mut child = std::process::Command::new(support::bin("rrtqx-ground"))
        .args(["demo", &scenario, "--lockstep", "--view"])
        .env("RRTQX_NO_BUILD", "1")
        .env("PATH", &no_rerun)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn rrtqx-ground demo");
    assert!(
        support::wait_bounded(&mut child, Duration::from_secs(300)).is_some(),
        "the demo did not finish"
    );
    let o = child.wait_with_output().expect("output");
    let (out, all) = (text(&o.stdout), said(&o));
    assert_eq!(o.status.code(), Some(0), "{all}");
    assert!(text(&o.stderr).contains("pip install rerun-sdk==0.36.3"), "{all}");
    let line = |label: &str| -> String {
        let found = out.lines().find(|l| l.starts_with(label));
        found.unwrap_or_else(|| panic!("no '{label}' line: {out}")).to_string()
    };
    assert!(line("PASS").len() > 4, "{out}");
    let tracking = line("tracking ");
    assert!(tracking.contains("RMS 0.") && tracking.contains(" m of p - p_r"), "{tracking}");
    assert!(line("repairs ").contains("in flight (p50 "), "{out}");
    let recording = line("recording ");
    let path = recording.split_whitespace().nth(1).expect("a path");
    assert!(path.ends_with(".rrd"), "{recording}");
    let vehicle_rows: usize = chunks(Path::new(path))
        .iter()
        .filter(|c| c.entity_path().to_string() == "/world/vehicle")
        .map(|c| c.num_rows())
        .sum();
    assert!(vehicle_rows > 100, "only {vehicle_rows} vehicle poses in {path}");
    let logs = line("logs ");
    let _ = std::fs::remove_dir_all(logs.split_whitespace().nth(1).unwrap_or_default());
    let _ = std::fs::remove_dir(&no_rerun);
}

/// `demo --rerun-url URL` streams the flight live: a stand-in for the
/// viewer's gRPC port (a bare TCP listener, no rerun on the machine) is
/// connected to, sent the HTTP/2 preface of a gRPC client and then as much
/// recording as HTTP/2 sends before the server's first answer (its 64 KiB
/// window), and the demo ends without waiting for the viewer.
#[test]
fn demo_streams_to_a_live_viewer_url() {
    use std::io::Read;
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("a loopback port");
    let port = listener.local_addr().unwrap().port();
    let viewer = std::thread::spawn(move || {
        listener.set_nonblocking(true).unwrap();
        let deadline = std::time::Instant::now() + Duration::from_secs(120);
        let mut conn = loop {
            match listener.accept() {
                Ok((conn, _)) => break conn,
                Err(_) if std::time::Instant::now() < deadline => {
                    std::thread::sleep(Duration::from_millis(20))
                }
                Err(_) => return Vec::new(),
            }
        };
        conn.set_nonblocking(false).unwrap();
        conn.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        let mut got = Vec::new();
        let mut buf = [0u8; 65536];
        while let Ok(n) = conn.read(&mut buf) {
            if n == 0 {
                break;
            }
            got.extend_from_slice(&buf[..n]);
        }
        got
    });
    let scenario = repo_path("scenarios/lab-21-boxes.toml").display().to_string();
    let url = format!("rerun+http://127.0.0.1:{port}/proxy");
    let args: Vec<String> = ["demo", &scenario, "--lockstep", "--rerun-url", &url]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let o = ground_cmd(&args, Duration::from_secs(300));
    assert_eq!(o.status.code(), Some(0), "{}", said(&o));
    let got = viewer.join().expect("the viewer thread");
    assert!(
        got.starts_with(b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n"),
        "not gRPC: {:?}",
        &got[..24.min(got.len())]
    );
    assert!(got.len() > 32_000, "only {} bytes streamed to the viewer", got.len());
    let out = text(&o.stdout);
    if let Some(logs) = out.lines().find(|l| l.starts_with("logs ")) {
        let _ = std::fs::remove_dir_all(logs.split_whitespace().nth(1).unwrap_or_default());
    }
}
