//! A [`Recorder`] on a live Zenoh link, and the sinks it writes to.
//!
//! [`open_stream`] makes the Rerun stream: a `.rrd` file, a live viewer —
//! the `rerun` binary spawned through the SDK (or one already listening on
//! the default port), or a gRPC URL — or both at once (the SDK's
//! multi-sink). [`LiveRecorder`] opens its own subscriptions on a
//! [`Link`]; every callback only pushes the decoded message into a channel,
//! and one thread owns the recorder and drains it, so recording never
//! holds up a Zenoh callback (nor, through it, the flight).

use super::{Recorder, Telemetry};
use rerun::sink::{FileSink, GrpcSink, GrpcSinkConnectionState, LogSink};
use rerun::{RecordingStream, RecordingStreamBuilder};
use rrtqx_common::link::{Link, LinkError, Subscription};
use rrtqx_common::msg::{
    LearningStatus, MapEdit, MapSnapshot, NavStatus, Plan, TrackedObstacles, TreeUpdate,
    VehicleState,
};
use std::path::Path;
use std::sync::mpsc;
use std::thread::JoinHandle;

/// How to get the viewer's `rerun` binary (the SDK's version).
pub const INSTALL_HINT: &str = "pip install rerun-sdk==0.36.3";

/// How long a viewer has to accept the recording's connection.
const VIEWER_CONNECT_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(3);

/// The application id of every rrtqx recording.
pub const APPLICATION_ID: &str = "rrtqx";

/// Where a live viewer is.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Viewer {
    /// Spawn `rerun` from PATH (or use one already on the default port).
    Spawn,
    /// A viewer's gRPC proxy, e.g. `rerun+http://127.0.0.1:9876/proxy`.
    Url(String),
}

/// The live-viewer flags of `demo` and `run`.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct ViewArgs {
    /// Also stream each flight to a live Rerun viewer (spawns `rerun` when
    /// it is on PATH; the .rrd file is written either way).
    #[arg(long)]
    pub view: bool,
    /// The viewer's gRPC URL, e.g. rerun+http://127.0.0.1:9876/proxy
    /// (implies --view).
    #[arg(long, value_name = "URL")]
    pub rerun_url: Option<String>,
}

impl ViewArgs {
    pub fn viewer(&self) -> Option<Viewer> {
        match (&self.rerun_url, self.view) {
            (Some(url), _) => Some(Viewer::Url(url.clone())),
            (None, true) => Some(Viewer::Spawn),
            (None, false) => None,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("no Rerun viewer: `rerun` is not on PATH ({INSTALL_HINT} puts it there, or give --rerun-url URL)")]
    NoViewer,
    #[error("starting the Rerun viewer: {0}")]
    Spawn(String),
    #[error("no Rerun viewer answers at {url} (waited {within:?})")]
    Unreachable { url: String, within: std::time::Duration },
    #[error(
        "{url} is not a Rerun gRPC proxy URL (like rerun+http://127.0.0.1:9876/proxy): {reason}"
    )]
    BadUrl { url: String, reason: String },
    #[error("recording to {path}: {reason}")]
    File { path: String, reason: String },
    #[error("opening the Rerun stream: {0}")]
    Stream(String),
}

/// An open stream and what became of the viewer that was asked for.
pub struct Opened {
    pub rec: RecordingStream,
    /// The viewer could not be had; the stream writes the file only.
    pub viewer_error: Option<RecordError>,
}

fn viewer_sink(viewer: &Viewer) -> Result<GrpcSink, RecordError> {
    let url = match viewer {
        Viewer::Url(url) => url.clone(),
        Viewer::Spawn => {
            let opts = rerun::SpawnOptions { wait_for_bind: true, ..Default::default() };
            let info = rerun::spawn(&opts).map_err(|e| match e {
                rerun::SpawnError::ExecutableNotFoundInPath { .. } => RecordError::NoViewer,
                other => RecordError::Spawn(other.to_string()),
            })?;
            format!("rerun+http://127.0.0.1:{}/proxy", info.port)
        }
    };
    let bad = |reason: String| RecordError::BadUrl { url: url.clone(), reason };
    let sink = match url.parse::<rerun::external::re_uri::RedapUri>() {
        Ok(rerun::external::re_uri::RedapUri::Proxy(uri)) => GrpcSink::new(uri),
        Ok(_) => return Err(bad("not a /proxy endpoint".into())),
        Err(e) => return Err(bad(e.to_string())),
    };
    // The SDK's client retries a viewer that is not there forever, and its
    // sends block once 100 messages wait: the recording would stall and the
    // flight's end wait minutes. A viewer that does not answer now is none.
    let deadline = std::time::Instant::now() + VIEWER_CONNECT_TIMEOUT;
    loop {
        match sink.status() {
            GrpcSinkConnectionState::Connected => return Ok(sink),
            GrpcSinkConnectionState::Connecting { .. } if std::time::Instant::now() < deadline => {
                std::thread::sleep(std::time::Duration::from_millis(20));
            }
            _ => {
                // Dropping it waits for its flush (up to 5 s): not here.
                std::thread::spawn(move || drop(sink));
                return Err(RecordError::Unreachable { url, within: VIEWER_CONNECT_TIMEOUT });
            }
        }
    }
}

/// A stream named `name` into `file` and/or a live `viewer`. Without a
/// viewer to be had, a stream with a file still opens (the error is in
/// [`Opened::viewer_error`]); without a file it is the error.
pub fn open_stream(
    name: &str,
    file: Option<&Path>,
    viewer: Option<&Viewer>,
) -> Result<Opened, RecordError> {
    let mut sinks: Vec<Box<dyn LogSink>> = Vec::new();
    let mut viewer_error = None;
    if let Some(v) = viewer {
        match viewer_sink(v) {
            Ok(sink) => sinks.push(Box::new(sink)),
            Err(e) if file.is_some() => viewer_error = Some(e),
            Err(e) => return Err(e),
        }
    }
    if let Some(path) = file {
        let file_error =
            |reason: String| RecordError::File { path: path.display().to_string(), reason };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| file_error(e.to_string()))?;
        }
        sinks.push(Box::new(FileSink::new(path).map_err(|e| file_error(e.to_string()))?));
    }
    if sinks.is_empty() {
        return Err(RecordError::Stream("neither a file nor a viewer to record to".into()));
    }
    let rec = RecordingStreamBuilder::new(APPLICATION_ID)
        .recording_name(name)
        .set_sinks(sinks)
        .map_err(|e| RecordError::Stream(e.to_string()))?;
    Ok(Opened { rec, viewer_error })
}

/// A recorder fed by its own subscriptions, on its own thread.
pub struct LiveRecorder {
    /// `None` tells the recorder thread to stop.
    tx: mpsc::Sender<Option<Telemetry>>,
    thread: Option<JoinHandle<Recorder>>,
    subs: Vec<Subscription>,
}

impl LiveRecorder {
    /// Subscribe to every telemetry key of `link`'s vehicle and record
    /// what arrives with `recorder`.
    pub fn start(link: &Link, recorder: Recorder) -> Result<LiveRecorder, LinkError> {
        let (tx, rx) = mpsc::channel::<Option<Telemetry>>();
        let thread = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || {
                let mut recorder = recorder;
                while let Ok(Some(m)) = rx.recv() {
                    recorder.on(m);
                }
                recorder
            })
            .map_err(|e| LinkError::Zenoh(format!("starting the recorder thread: {e}")))?;
        let mut live = LiveRecorder { tx, thread: Some(thread), subs: Vec::new() };
        let keys = link.keys().clone();
        live.subscribe::<VehicleState>(link, &keys.vehicle_state(), Telemetry::State)?;
        live.subscribe::<NavStatus>(link, &keys.status(), Telemetry::Status)?;
        live.subscribe::<Plan>(link, &keys.plan(), Telemetry::Plan)?;
        live.subscribe::<TreeUpdate>(link, &keys.tree(), Telemetry::Tree)?;
        live.subscribe::<LearningStatus>(link, &keys.learning(), Telemetry::Learning)?;
        live.subscribe::<MapSnapshot>(link, &keys.map_state(), Telemetry::Map)?;
        live.subscribe::<TrackedObstacles>(link, &keys.map_tracked(), Telemetry::Tracked)?;
        live.subscribe::<MapEdit>(link, &keys.map_edit(), Telemetry::Edit)?;
        Ok(live)
    }

    fn subscribe<M: rrtqx_common::msg::Message + Send + 'static>(
        &mut self,
        link: &Link,
        key: &str,
        wrap: fn(M) -> Telemetry,
    ) -> Result<(), LinkError> {
        let tx = self.tx.clone();
        let sub = link.subscribe::<M, _>(key, move |m| {
            // A closed channel means the recorder finished: drop it.
            let _ = tx.send(Some(wrap(m)));
        })?;
        self.subs.push(sub);
        Ok(())
    }

    /// Record `m` as if it had arrived (a queried snapshot, an event).
    pub fn send(&self, m: Telemetry) {
        let _ = self.tx.send(Some(m));
    }

    /// Stop listening, record what is queued and hand the recorder back
    /// (None if its thread panicked).
    pub fn stop(mut self) -> Option<Recorder> {
        self.subs.clear();
        let _ = self.tx.send(None);
        self.thread.take().and_then(|t| t.join().ok())
    }
}

impl Drop for LiveRecorder {
    fn drop(&mut self) {
        self.subs.clear();
        let _ = self.tx.send(None);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
