//! The recorder fed a synthetic flight, read back without any viewer: from
//! the SDK's memory sink, and from a `.rrd` file decoded with
//! `re_log_encoding`. Every entity path of the table must appear, every
//! temporal chunk must be on `sim_time`, and the figures must be real PNGs
//! with the series drawn in them.

use super::*;
use rerun::log::{Chunk, LogMsg};
use rrtqx_common::geometry::{Shape, Vec3};
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

fn lab() -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/lab-21-boxes.toml");
    Scenario::load(&path).expect("the lab scenario loads")
}

fn state(t: f64, p: [f64; 3], offboard_loss: bool) -> VehicleState {
    VehicleState {
        seq: (t * 125.0) as u64,
        stamp_s: t,
        p_world: p,
        v_world: [0.5, 0.0, 0.0],
        q_world_from_body: [1.0, 0.0, 0.0, 0.0],
        omega_body: [0.0; 3],
        armed: true,
        landed: false,
        offboard_loss,
        battery: 1.0,
    }
}

fn status(t: f64, mode: Mode, goal: Option<[f64; 3]>, index: u32, blocked: bool) -> NavStatus {
    NavStatus {
        stamp_s: t,
        mode,
        position: [0.0; 3],
        velocity: [0.0; 3],
        goal,
        waypoint_index: index,
        path_cost: None,
        health: Health {
            vehicle_link: true,
            ground_link: true,
            blocked,
            armed: mode != Mode::Idle,
            ..Default::default()
        },
    }
}

fn learning(t: f64, p_ref: [f64; 3]) -> LearningStatus {
    LearningStatus {
        stamp_s: t,
        q_hat: 10.0 * (-t).exp(),
        x_bar: [0.1, -0.05, 0.02, 0.0, 0.0, 0.0],
        u: [0.0; 3],
        p_ref,
        critic_norm: 3.0 + t,
        actor_norm: 2.0,
        e_c1: 0.0,
        e_c2: 0.0,
        e_a: [0.0; 3],
        fallback: t > 1.5,
        tracking_cost: t,
        tracking_rms_m: 0.05,
        tracked_s: t,
        update_us_p50: 20.0,
        update_us_p99: 40.0,
        ..Default::default()
    }
}

fn obstacle(id: &str, shape: Shape, c: [f64; 3]) -> Obstacle {
    Obstacle::new(id, shape, Vec3::from(c))
}

const GOAL: [f64; 3] = [4.0, 4.6, 1.0];

fn plan(t: f64, waypoints: Vec<[f64; 3]>, cost: f64, replan_ms: f64) -> Plan {
    Plan {
        stamp_s: t,
        goal: GOAL,
        waypoints,
        cost: Some(cost),
        tree_nodes: 800,
        replan_ms,
        compute_us: 1e3 * replan_ms,
    }
}

/// A two-second flight with every kind of message.
fn fly(r: &mut Recorder) {
    r.scenario(&lab(), 0.0);
    let sphere = obstacle("ball", Shape::Sphere { radius: 0.3 }, [2.0, 2.0, 1.0]);
    let pillar =
        obstacle("pillar", Shape::Cylinder { radius: 0.2, half_height: 0.6 }, [3.0, 1.0, 0.6]);
    let mut mover = obstacle("mover", Shape::Sphere { radius: 0.25 }, [1.0, 3.0, 1.0]);
    mover.velocity = [0.3, 0.0, 0.0];
    let scenario = lab();
    r.on(Telemetry::Map(MapSnapshot {
        stamp_s: 0.0,
        arena: scenario.file.arena,
        vehicle_radius_m: 0.2,
        inflation_m: 0.25,
        obstacles: scenario.obstacles.iter().cloned().chain([sphere, pillar.clone()]).collect(),
        tracked: vec![mover.clone()],
    }));
    r.on(Telemetry::Status(status(0.0, Mode::Idle, None, 0, false)));
    r.on(Telemetry::Status(status(0.1, Mode::Takeoff, None, 0, false)));
    r.on(Telemetry::Tree(TreeUpdate {
        stamp_s: 0.2,
        nodes: 3,
        full: true,
        upserts: vec![
            (1, [[0.0, 0.0, 1.0], [1.0, 0.0, 1.0]]),
            (2, [[1.0, 0.0, 1.0], [2.0, 1.0, 1.0]]),
        ],
        removed: vec![],
    }));
    r.on(Telemetry::Plan(plan(0.3, vec![[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], GOAL], 6.2, 0.8)));
    r.on(Telemetry::Status(status(0.4, Mode::NavigateToPose, Some(GOAL), 1, false)));
    for i in 0..250 {
        let t = i as f64 * 0.008;
        r.on(Telemetry::State(state(t, [0.5 * t, 0.1 * t, 1.0], (1.0..1.2).contains(&t))));
        if i % 5 == 0 {
            r.on(Telemetry::Learning(learning(t, [1.0, 0.0, 1.0])));
            mover.center[0] = 1.0 + 0.3 * t;
            r.on(Telemetry::Tracked(TrackedObstacles {
                stamp_s: t,
                obstacles: vec![mover.clone()],
            }));
        }
    }
    r.on(Telemetry::Edit(MapEdit::Upsert(obstacle(
        "drop-1",
        Shape::Sphere { radius: 0.5 },
        [2.0, 2.3, 1.0],
    ))));
    r.on(Telemetry::Status(status(1.3, Mode::NavigateToPose, Some(GOAL), 1, true)));
    r.on(Telemetry::Tree(TreeUpdate {
        stamp_s: 1.4,
        nodes: 4,
        full: false,
        upserts: vec![(3, [[2.0, 1.0, 1.0], [3.0, 2.0, 1.0]])],
        removed: vec![1],
    }));
    r.on(Telemetry::Plan(plan(1.5, vec![[1.0, 0.1, 1.0], [2.0, 0.5, 1.0], GOAL], 5.9, 2.5)));
    r.on(Telemetry::Status(status(1.6, Mode::NavigateToPose, Some(GOAL), 2, false)));
    r.on(Telemetry::Edit(MapEdit::Remove { id: "pillar".into() }));
    r.script_events(
        0.0,
        &["   0.00 s  takeoff to 1.00 m".into(), "   0.35 s  rejected: wrong mode: x".into()],
    );
}

fn chunks(msgs: &[LogMsg]) -> Vec<Chunk> {
    msgs.iter()
        .filter_map(|m| match m {
            LogMsg::ArrowMsg(_, arrow) => Some(Chunk::from_arrow_msg(arrow).expect("a chunk")),
            _ => None,
        })
        .collect()
}

fn paths(chunks: &[Chunk]) -> BTreeSet<String> {
    chunks.iter().map(|c| c.entity_path().to_string().trim_start_matches('/').to_string()).collect()
}

/// Every path of the table with data of its own (the static ones static,
/// the others on `sim_time`: a plot's static series style alone does not
/// count), the obstacles of every kind, and nothing off the timeline.
fn check(chunks: &[Chunk]) {
    let statics = paths(&chunks.iter().filter(|c| c.is_static()).cloned().collect::<Vec<_>>());
    let temporal = paths(&chunks.iter().filter(|c| !c.is_static()).cloned().collect::<Vec<_>>());
    let fixed_static = [e::WORLD, e::ARENA, e::VEHICLE_BODY, e::VEHICLE_ARMS];
    for path in e::FIXED {
        let (set, what) = if fixed_static.contains(&path) {
            (&statics, "static")
        } else {
            (&temporal, "on sim_time")
        };
        assert!(set.contains(path), "{path} was not logged {what}; logged: {set:?}");
    }
    for id in ["box-01", "ball", "pillar", "mover", "drop-1"] {
        for parent in [e::OBSTACLES, e::OBSTACLES_INFLATED] {
            let p = format!("{parent}/{id}");
            assert!(temporal.contains(&p), "{p} was not logged; logged: {temporal:?}");
        }
    }
    for c in chunks.iter().filter(|c| !c.is_static()) {
        assert!(
            c.timelines().keys().any(|k| k.as_str() == e::TIMELINE),
            "{} is logged off the sim_time timeline",
            c.entity_path()
        );
    }
}

#[test]
fn every_entity_path_reaches_a_memory_sink() {
    let (rec, storage) = rerun::RecordingStreamBuilder::new("rrtqx-test").memory().unwrap();
    let mut r = Recorder::new(rec);
    fly(&mut r);
    assert_eq!(r.log_errors(), 0);
    // Read before finishing: finishing swaps the sinks out, and a memory
    // sink hands its backlog to the sink that replaces it.
    check(&chunks(&storage.take()));
    let series = r.finish();
    assert!(
        series.position.len() > 50 && series.position.len() <= 101,
        "{}",
        series.position.len()
    );
    assert_eq!(series.setpoint.len(), 50);
    assert_eq!(series.q_hat.len(), 50);
}

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rrtqx-record-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Does an .rrd end with the stream footer a finished file sink writes?
fn has_footer(bytes: &[u8]) -> bool {
    use re_log_encoding::{Decodable, StreamFooter};
    let n = StreamFooter::ENCODED_SIZE_BYTES;
    bytes.len() > n && StreamFooter::from_rrd_bytes(&bytes[bytes.len() - n..]).is_ok()
}

#[test]
fn a_file_recording_decodes_with_its_footer() {
    let dir = temp("file");
    let file = dir.join("flight.rrd");
    let opened = live::open_stream("test", Some(&file), None).unwrap();
    assert!(opened.viewer_error.is_none());
    let mut r = Recorder::new(opened.rec);
    fly(&mut r);
    r.finish();
    let bytes = std::fs::read(&file).unwrap();
    assert!(has_footer(&bytes), "the recording has no footer");
    let msgs: Vec<LogMsg> = re_log_encoding::DecoderApp::decode_lazy(&bytes[..])
        .collect::<Result<_, _>>()
        .expect("the .rrd decodes to its end");
    check(&chunks(&msgs));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn without_a_viewer_or_a_file_there_is_no_stream() {
    // A viewer URL that is not a proxy URL is refused up front.
    let e = live::open_stream("t", None, Some(&live::Viewer::Url("http://x".into())));
    assert!(matches!(e, Err(live::RecordError::BadUrl { .. })), "{:?}", e.err());
    // ...and with a file the file alone is recorded.
    let dir = temp("nourl");
    let opened =
        live::open_stream("t", Some(&dir.join("a.rrd")), Some(&live::Viewer::Url("nope".into())))
            .unwrap();
    assert!(matches!(opened.viewer_error, Some(live::RecordError::BadUrl { .. })));
    drop(opened);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A viewer URL nobody answers at is no viewer: the file alone is
/// recorded, and finishing does not wait on the SDK's endless reconnects
/// (before, a flight's end waited minutes with its sends blocked).
#[test]
fn a_viewer_that_does_not_answer_is_reported_and_the_file_recorded() {
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let url = format!("rerun+http://127.0.0.1:{port}/proxy");
    let dir = temp("unreachable");
    let file = dir.join("flight.rrd");
    let opened = live::open_stream("t", Some(&file), Some(&live::Viewer::Url(url))).unwrap();
    let why = opened.viewer_error.as_ref().map(|e| e.to_string()).unwrap_or_default();
    assert!(why.contains("no Rerun viewer answers at") && why.contains(&port.to_string()), "{why}");
    let mut r = Recorder::new(opened.rec);
    let started = std::time::Instant::now();
    fly(&mut r);
    r.finish();
    assert!(
        started.elapsed() < std::time::Duration::from_secs(30),
        "finishing waited on the viewer"
    );
    assert!(has_footer(&std::fs::read(&file).unwrap()), "the recording has no footer");
    let _ = std::fs::remove_dir_all(&dir);
}

/// (width, height, RGBA pixels) of a PNG file.
fn decode_png(path: &Path) -> (u32, u32, Vec<[u8; 4]>) {
    let file = std::io::BufReader::new(std::fs::File::open(path).unwrap());
    let mut reader = png::Decoder::new(file).read_info().expect("a PNG");
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    let px = match info.color_type {
        png::ColorType::Rgb => {
            buf[..info.buffer_size()].chunks_exact(3).map(|c| [c[0], c[1], c[2], 255]).collect()
        }
        png::ColorType::Rgba => {
            buf[..info.buffer_size()].chunks_exact(4).map(|c| [c[0], c[1], c[2], c[3]]).collect()
        }
        other => panic!("unexpected PNG colour type {other:?}"),
    };
    (info.width, info.height, px)
}

fn count(px: &[[u8; 4]], c: plotters::style::RGBColor) -> usize {
    px.iter().filter(|p| p[0] == c.0 && p[1] == c.1 && p[2] == c.2).count()
}

#[test]
fn the_figures_are_pngs_with_the_series_drawn() {
    let (rec, _storage) = rerun::RecordingStreamBuilder::new("rrtqx-test").memory().unwrap();
    let mut r = Recorder::new(rec);
    fly(&mut r);
    let series = r.series().clone();
    let dir = temp("png");
    plots::position_png(&dir.join("position.png"), &series).unwrap();
    plots::q_hat_png(&dir.join("q_hat.png"), &series).unwrap();
    let (w, h, px) = decode_png(&dir.join("position.png"));
    assert_eq!((w, h), (1200, 1000));
    let white = px.iter().filter(|p| p[..3] == [255, 255, 255]).count();
    assert!(white < px.len() * 98 / 100, "position.png is nearly blank");
    for (i, c) in plots::AXIS.iter().enumerate() {
        assert!(count(&px, *c) > 200, "axis {i} is not drawn ({} pixels)", count(&px, *c));
    }
    assert!(count(&px, plots::REFERENCE) > 200, "the reference is not drawn");
    let (w, h, px) = decode_png(&dir.join("q_hat.png"));
    assert_eq!((w, h), (1200, 500));
    assert!(count(&px, plots::AXIS[2]) > 200, "Q̂ is not drawn");
    // No data still gives a (labelled, empty) figure.
    plots::q_hat_png(&dir.join("empty.png"), &Series::default()).unwrap();
    assert_eq!(decode_png(&dir.join("empty.png")).0, 1200);
    let _ = std::fs::remove_dir_all(&dir);
}
