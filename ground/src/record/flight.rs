//! The recording of one flight of `demo` or `run`: started on the flight's
//! ground link before the script runs, finished after it. It writes
//! `recording.rrd` (and streams to a live viewer when asked), then draws
//! `position.png` and `q_hat.png` from what it recorded, all in the
//! flight's folder. A recording that cannot be made is a warning: the
//! flight flies without it.

use super::live::{open_stream, LiveRecorder};
use super::{plots, Recorder, Telemetry};
use crate::flight::FlightSetup;
use crate::script::{Monitor, RunResult};
use rrtqx_common::link::Link;
use rrtqx_common::msg::{MapQuery, MapSnapshot};
use rrtqx_common::scenario::Scenario;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// The recording in a flight's folder.
pub const RECORDING_FILE: &str = "recording.rrd";
/// Position against the reference per axis (the seed's Fig. 5).
pub const POSITION_PNG: &str = "position.png";
/// Q̂ against sim time (the seed's Fig. 6).
pub const Q_HAT_PNG: &str = "q_hat.png";

/// A flight being recorded.
pub struct FlightRecording {
    live: LiveRecorder,
    /// Sim time when the script started (its events count from there).
    t0: f64,
    dir: PathBuf,
}

impl FlightRecording {
    /// Record the flight of `scenario` seen on `link` into the setup's
    /// work folder, and to its viewer when it has one. Call just before the
    /// script runs.
    pub fn start(
        link: &Link,
        monitor: &Monitor,
        scenario: &Scenario,
        setup: &FlightSetup,
    ) -> Option<FlightRecording> {
        let dir = &setup.work_dir;
        let file = dir.join(RECORDING_FILE);
        let name = format!("{}-s{}", scenario.name(), setup.seed);
        let opened = match open_stream(&name, Some(&file), setup.viewer.as_ref()) {
            Ok(o) => o,
            Err(e) => {
                tracing::warn!(error = %e, "flying without a recording");
                return None;
            }
        };
        if let Some(e) = opened.viewer_error {
            static SAID: AtomicBool = AtomicBool::new(false);
            if !SAID.swap(true, Ordering::SeqCst) {
                eprintln!("rrtqx-ground: {e}; recording to the .rrd files only");
            }
        }
        let t0 = monitor.sim_time().unwrap_or(0.0);
        let mut recorder = Recorder::new(opened.rec);
        recorder.scenario(scenario, t0);
        let live = match LiveRecorder::start(link, recorder) {
            Ok(l) => l,
            Err(e) => {
                tracing::warn!(error = %e, "flying without a recording");
                return None;
            }
        };
        // air publishes its map when it changes; ask for it as it is now.
        let timeout = Duration::from_secs(2);
        match link.query::<MapQuery, MapSnapshot>(&link.keys().map_state(), &MapQuery, timeout) {
            Ok(m) => live.send(Telemetry::Map(m)),
            Err(e) => tracing::warn!(error = %e, "no map snapshot for the recording"),
        }
        Some(FlightRecording { live, t0, dir: dir.to_path_buf() })
    }

    /// Stop recording: the script's events, the file's footer, the figures.
    pub fn finish(self, result: &RunResult) {
        let Some(mut recorder) = self.live.stop() else {
            tracing::warn!("the recorder thread failed; the recording may be cut short");
            return;
        };
        recorder.script_events(self.t0, &result.events);
        let series = recorder.finish();
        type Draw = fn(&Path, &super::Series) -> Result<(), plots::PlotError>;
        let figures: [(&str, Draw); 2] =
            [(POSITION_PNG, plots::position_png), (Q_HAT_PNG, plots::q_hat_png)];
        for (name, draw) in figures {
            if let Err(e) = draw(&self.dir.join(name), &series) {
                tracing::warn!(error = %e, file = name, "could not draw a figure");
            }
        }
    }
}
