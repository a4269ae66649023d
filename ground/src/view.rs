//! `rrtqx-ground view [link flags] [--rerun-url URL] [--record FILE.rrd]`:
//! a vehicle's telemetry in the Rerun viewer, live, until Ctrl-C.
//!
//! The viewer is the one at `--rerun-url`, or `rerun` spawned from PATH
//! (or one already listening on the default port). `--record` also writes
//! a `.rrd` file; with `--record` and no viewer to be had it records the
//! file alone. Without either it says how to get the viewer and exits 2.
//! It asks air for its map and its whole tree at the start (a viewer that
//! joins late), then follows the telemetry. Ctrl-C flushes the recording,
//! so a file ends with its footer. `view` is a passive observer: it
//! declares no ground liveliness token, so air's ground-link failsafe does
//! not count it as an operator.

use crate::commands::EXIT_BAD_INPUT;
use crate::record::live::{open_stream, LiveRecorder, RecordError, Viewer};
use crate::record::{Recorder, Telemetry};
use rrtqx_common::link::{Link, LinkArgs};
use rrtqx_common::msg::{MapQuery, MapSnapshot, TreeQuery, TreeUpdate};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

#[derive(clap::Args, Debug, Clone)]
pub struct ViewArgs {
    /// A Rerun viewer's gRPC URL, e.g. rerun+http://127.0.0.1:9876/proxy
    /// (default: spawn `rerun` from PATH).
    #[arg(long, value_name = "URL")]
    pub rerun_url: Option<String>,
    /// Also write the recording to this .rrd file (the file alone when no
    /// viewer can be had).
    #[arg(long, value_name = "FILE.rrd")]
    pub record: Option<PathBuf>,
    /// No viewer: only record to --record's file (a headless ground box).
    #[arg(long, requires = "record", conflicts_with = "rerun_url")]
    pub no_viewer: bool,
    #[command(flatten)]
    pub link: LinkArgs,
}

pub fn run(args: &ViewArgs) -> i32 {
    let viewer = match &args.rerun_url {
        Some(url) => Viewer::Url(url.clone()),
        None => Viewer::Spawn,
    };
    let link = match Link::open(&args.link) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("rrtqx-ground view: {e}");
            return EXIT_BAD_INPUT;
        }
    };
    let name = format!("{} live", link.keys().vehicle_id());
    let viewer = (!args.no_viewer).then_some(viewer);
    let opened = match open_stream(&name, args.record.as_deref(), viewer.as_ref()) {
        Ok(o) => o,
        Err(e @ RecordError::NoViewer) => {
            eprintln!("rrtqx-ground view: {e}");
            eprintln!(
                "  or record to a file with --record FILE.rrd and open it later: rerun FILE.rrd"
            );
            return EXIT_BAD_INPUT;
        }
        Err(e) => {
            eprintln!("rrtqx-ground view: {e}");
            return EXIT_BAD_INPUT;
        }
    };
    if let Some(e) = &opened.viewer_error {
        eprintln!("rrtqx-ground view: {e}; recording to the file only");
    }
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    if let Err(e) = ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst)) {
        eprintln!("rrtqx-ground view: installing the Ctrl-C handler: {e}");
        return EXIT_BAD_INPUT;
    }
    let live = match LiveRecorder::start(&link, Recorder::new(opened.rec)) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("rrtqx-ground view: {e}");
            return EXIT_BAD_INPUT;
        }
    };
    let keys = link.keys().clone();
    let timeout = Duration::from_secs(2);
    let mut answered = false;
    if let Ok(map) = link.query::<MapQuery, MapSnapshot>(&keys.map_state(), &MapQuery, timeout) {
        live.send(Telemetry::Map(map));
        answered = true;
    }
    if let Ok(tree) = link.query::<TreeQuery, TreeUpdate>(&keys.tree(), &TreeQuery, timeout) {
        live.send(Telemetry::Tree(tree));
        answered = true;
    }
    if !answered {
        eprintln!(
            "rrtqx-ground view: air of {} did not answer yet; showing telemetry as it comes",
            keys.vehicle_id()
        );
    }
    let mut to: Vec<String> = Vec::new();
    if viewer.is_some() && opened.viewer_error.is_none() {
        to.push("the viewer".into());
    }
    if let Some(p) = &args.record {
        to.push(p.display().to_string());
    }
    eprintln!("recording rrtqx/{}/** to {}; Ctrl-C stops", keys.vehicle_id(), to.join(" and "));
    while !stop.load(Ordering::SeqCst) {
        std::thread::sleep(Duration::from_millis(100));
    }
    match live.stop() {
        Some(recorder) => {
            recorder.finish();
        }
        None => eprintln!("rrtqx-ground view: the recorder thread failed"),
    }
    if let Some(p) = &args.record {
        eprintln!("wrote {} (open it with: rerun {})", p.display(), p.display());
    }
    let refused = link.decode_stats().total();
    if refused > 0 {
        eprintln!("rrtqx-ground view: dropped {refused} payloads that did not decode");
        for (reason, n) in link.decode_stats().by_reason() {
            eprintln!("  {n:>7}  {reason}");
        }
    }
    let _ = link.close();
    0
}
