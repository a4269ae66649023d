//! The learned-weights file: the tracker's weights carried from flight to
//! flight (warm start).
//!
//! - `--learned FILE` or `control.learning.learned_file` (a relative path
//!   in the config is taken from the config file's folder, see
//!   [`resolve_path`]).
//! - At start air loads the weights; when the file does not exist yet it
//!   flies the initial PD law and creates the file with it. When the vehicle
//!   lands, air saves them ([`crate::flight::FlightCore`]).
//! - Writes are atomic: a temporary file in the same folder, flushed to
//!   disk, then renamed over the old one.
//! - The file is JSON and carries a format version and every learning
//!   parameter it was learned with. A file of another version, or one
//!   learned for another problem — horizon T, P(T), M, R, the critic's
//!   coordinates or the basis nodes — is refused with the reason: its
//!   weights would mean something else. Rates, probing, excitation and
//!   safety settings may differ (they shape how the weights are learned,
//!   not what they mean).
//! - With α_c = α_a = 0 (the fixed initial law) no file is read or written.

use crate::control::bases::{NODE_TAU, N_NODES};
use crate::control::qlearning::{ActorWeights, CriticWeights, N_FEAT};
use crate::control::{LearningParams, Tracker};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The `format` field of every learned-weights file.
pub const FORMAT: &str = "rrtqx-learned-weights";
/// The version this air reads and writes.
pub const VERSION: u32 = 1;

/// Why a learned-weights file was not read or written.
#[derive(Debug, thiserror::Error)]
pub enum LearnedError {
    #[error("learned weights {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("learned weights {path}: not a learned-weights file: {reason}")]
    Parse { path: String, reason: String },
    #[error("learned weights {path}: format version {found}, this air reads version {expected}")]
    Version { path: String, found: u32, expected: u32 },
    #[error(
        "learned weights {path}: learned with {key} = {file}, the config has {config}; refused (the weights would mean something else)"
    )]
    Mismatch { path: String, key: &'static str, file: String, config: String },
    #[error("learned weights {path}: {reason}")]
    Weights { path: String, reason: String },
}

/// The file's contents.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LearnedFile {
    pub format: String,
    pub version: u32,
    /// Every learning parameter of the air that saved it.
    pub learned_with: LearningParams,
    /// The basis nodes τ_j.
    pub node_tau: Vec<f64>,
    /// Flights (landings) the weights have been learned over.
    pub flights: u32,
    /// Fallback trips in the flight that saved it.
    pub trips: u32,
    /// Critic weights ½svec(Q̄_j), one list of 45 per node.
    pub critic: Vec<Vec<f64>>,
    /// Actor gains K_j (u = K_j x̄), 3 × 6 row-major, one list of 18 per node.
    pub actor: Vec<Vec<f64>>,
}

/// What loading did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoadOutcome {
    /// Weights learned over this many flights are flying.
    Loaded { flights: u32 },
    /// There was no file: the initial law flies and the file was created.
    Created,
    /// α_c = α_a = 0: the fixed initial law flies; the file is not used.
    NotLearning,
}

/// The learned-weights file of `--learned` or of the config: the flag as
/// given; the config's value from the config file's folder when relative.
pub fn resolve_path(
    flag: Option<&Path>,
    config_value: &str,
    config_file: Option<&Path>,
) -> Option<PathBuf> {
    if let Some(f) = flag {
        return Some(f.to_path_buf());
    }
    if config_value.is_empty() {
        return None;
    }
    let p = PathBuf::from(config_value);
    if p.is_absolute() {
        return Some(p);
    }
    let base = config_file.and_then(Path::parent).unwrap_or(Path::new(""));
    Some(base.join(p))
}

impl LearnedFile {
    /// The weights the tracker should keep (the checkpoint while in fallback).
    pub fn from_tracker(tracker: &Tracker, flights: u32) -> LearnedFile {
        let learner = tracker.learner();
        let (wc, wa) = learner.weights_to_keep();
        LearnedFile {
            format: FORMAT.into(),
            version: VERSION,
            learned_with: learner.params().clone(),
            node_tau: NODE_TAU.to_vec(),
            flights,
            trips: learner.trips(),
            critic: (0..N_NODES).map(|j| wc.column(j).iter().copied().collect()).collect(),
            // W_a,j column-major is K_j row-major
            actor: wa.iter().map(|w| w.iter().copied().collect()).collect(),
        }
    }

    /// Refuse a file learned for another problem.
    pub fn check(&self, config: &LearningParams, path: &str) -> Result<(), LearnedError> {
        if self.format != FORMAT {
            return Err(LearnedError::Parse {
                path: path.into(),
                reason: format!("format is {:?}, not {FORMAT:?}", self.format),
            });
        }
        if self.version != VERSION {
            return Err(LearnedError::Version {
                path: path.into(),
                found: self.version,
                expected: VERSION,
            });
        }
        let f = &self.learned_with;
        let mismatch = |key: &'static str, file: String, config: String| {
            Err(LearnedError::Mismatch { path: path.into(), key, file, config })
        };
        if f.horizon_s != config.horizon_s {
            return mismatch("horizon_s", f.horizon_s.to_string(), config.horizon_s.to_string());
        }
        if f.p_terminal_diag != config.p_terminal_diag {
            return mismatch(
                "p_terminal_diag",
                format!("{:?}", f.p_terminal_diag),
                format!("{:?}", config.p_terminal_diag),
            );
        }
        if f.m_diag != config.m_diag {
            return mismatch("m_diag", format!("{:?}", f.m_diag), format!("{:?}", config.m_diag));
        }
        if f.r_diag != config.r_diag {
            return mismatch("r_diag", format!("{:?}", f.r_diag), format!("{:?}", config.r_diag));
        }
        if f.critic_form != config.critic_form {
            return mismatch(
                "critic_form",
                format!("{:?}", f.critic_form),
                format!("{:?}", config.critic_form),
            );
        }
        if self.node_tau != NODE_TAU {
            return mismatch("node_tau", format!("{:?}", self.node_tau), format!("{NODE_TAU:?}"));
        }
        let shape_ok = self.critic.len() == N_NODES
            && self.actor.len() == N_NODES
            && self.critic.iter().all(|c| c.len() == N_FEAT)
            && self.actor.iter().all(|a| a.len() == 18);
        if !shape_ok {
            return Err(LearnedError::Parse {
                path: path.into(),
                reason: format!(
                    "expected {N_NODES} critic lists of {N_FEAT} and actor lists of 18"
                ),
            });
        }
        Ok(())
    }

    /// The weights as the learner's types.
    pub fn weights(&self) -> (CriticWeights, ActorWeights) {
        let mut wc = CriticWeights::zeros();
        let mut wa: ActorWeights = Default::default();
        for j in 0..N_NODES {
            for (i, v) in self.critic[j].iter().enumerate() {
                wc[(i, j)] = *v;
            }
            let k = crate::control::qlearning::Gain::from_row_slice(&self.actor[j]);
            wa[j] = k.transpose();
        }
        (wc, wa)
    }
}

/// A learned-weights file on disk.
#[derive(Debug, Clone, PartialEq)]
pub struct LearnedStore {
    path: PathBuf,
    flights: u32,
}

impl LearnedStore {
    pub fn new(path: impl Into<PathBuf>) -> LearnedStore {
        LearnedStore { path: path.into(), flights: 0 }
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    fn name(&self) -> String {
        self.path.display().to_string()
    }

    /// Read the file, if there is one.
    pub fn read(&self) -> Result<Option<LearnedFile>, LearnedError> {
        let text = match std::fs::read_to_string(&self.path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(source) => return Err(LearnedError::Io { path: self.name(), source }),
        };
        serde_json::from_str(&text)
            .map(Some)
            .map_err(|e| LearnedError::Parse { path: self.name(), reason: e.to_string() })
    }

    /// Load the weights into `tracker`: a missing file leaves the initial
    /// law and creates the file; a refused one changes nothing.
    pub fn load_into(&mut self, tracker: &mut Tracker) -> Result<LoadOutcome, LearnedError> {
        if tracker.params().learning.learning_off() {
            return Ok(LoadOutcome::NotLearning);
        }
        match self.read()? {
            None => {
                self.flights = 0;
                tracker.learner_mut().set_flights_flown(0);
                self.write(&LearnedFile::from_tracker(tracker, 0))?;
                Ok(LoadOutcome::Created)
            }
            Some(file) => {
                file.check(&tracker.params().learning, &self.name())?;
                let (wc, wa) = file.weights();
                tracker.learner_mut().set_weights(&wc, &wa).map_err(|e| LearnedError::Weights {
                    path: self.name(),
                    reason: e.to_string(),
                })?;
                self.flights = file.flights;
                tracker.learner_mut().set_flights_flown(file.flights);
                Ok(LoadOutcome::Loaded { flights: file.flights })
            }
        }
    }

    /// Flights the file has flown (as loaded, plus those saved since).
    pub fn flights(&self) -> u32 {
        self.flights
    }

    /// Save the tracker's weights as one more flight.
    pub fn save_from(&mut self, tracker: &Tracker) -> Result<(), LearnedError> {
        if tracker.params().learning.learning_off() {
            return Ok(());
        }
        self.flights += 1;
        self.write(&LearnedFile::from_tracker(tracker, self.flights))
    }

    /// Atomic write: a temporary file in the same folder, synced, renamed.
    fn write(&self, file: &LearnedFile) -> Result<(), LearnedError> {
        let io = |source| LearnedError::Io { path: self.name(), source };
        let text = serde_json::to_string_pretty(file).expect("learned weights serialise");
        let dir =
            self.path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
        std::fs::create_dir_all(dir).map_err(io)?;
        let stem =
            self.path.file_name().map_or("learned".into(), |n| n.to_string_lossy().into_owned());
        let tmp = dir.join(format!(".{stem}.tmp-{}", std::process::id()));
        let result = (|| {
            let mut f = std::fs::File::create(&tmp)?;
            f.write_all(text.as_bytes())?;
            f.write_all(b"\n")?;
            f.sync_all()?;
            std::fs::rename(&tmp, &self.path)
        })();
        if result.is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
        result.map_err(io)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::TrackerParams;

    fn temp_dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("rrtqx-learned-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn paths_resolve_from_the_flag_or_the_config_folder() {
        let cfg = Path::new("/etc/rrtqx/air.toml");
        assert_eq!(resolve_path(None, "", Some(cfg)), None);
        assert_eq!(
            resolve_path(None, "w.json", Some(cfg)),
            Some(PathBuf::from("/etc/rrtqx/w.json"))
        );
        assert_eq!(
            resolve_path(None, "/abs/w.json", Some(cfg)),
            Some(PathBuf::from("/abs/w.json"))
        );
        assert_eq!(resolve_path(None, "w.json", None), Some(PathBuf::from("w.json")));
        assert_eq!(
            resolve_path(Some(Path::new("here.json")), "w.json", Some(cfg)),
            Some(PathBuf::from("here.json"))
        );
    }

    #[test]
    fn a_new_file_s_first_flights_probe_harder_and_no_file_never_does() {
        let mut params = TrackerParams::default();
        params.learning.probing_early_flights = 3;
        let l = &params.learning.clone();
        assert!(l.probing_amplitude_early > l.probing_amplitude);
        let fresh = Tracker::new(params.clone()).unwrap();
        assert_eq!(fresh.learner().probing_amplitude(), l.probing_amplitude, "no file");
        let dir = temp_dir("early-probing");
        let path = dir.join("w.json");
        let mut tracker = Tracker::new(params.clone()).unwrap();
        let mut store = LearnedStore::new(&path);
        assert_eq!(store.load_into(&mut tracker).unwrap(), LoadOutcome::Created);
        assert_eq!(tracker.learner().probing_amplitude(), l.probing_amplitude_early);
        for flown in 1..=l.probing_early_flights + 1 {
            store.save_from(&tracker).unwrap();
            let mut next = Tracker::new(params.clone()).unwrap();
            LearnedStore::new(&path).load_into(&mut next).unwrap();
            let expected = if flown < l.probing_early_flights {
                l.probing_amplitude_early
            } else {
                l.probing_amplitude
            };
            assert_eq!(next.learner().probing_amplitude(), expected, "after {flown} flights");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn missing_file_is_created_then_loaded_round_trip() {
        let dir = temp_dir("round-trip");
        let path = dir.join("sub").join("w.json");
        let mut tracker = Tracker::new(TrackerParams::default()).unwrap();
        let mut store = LearnedStore::new(&path);
        assert_eq!(store.load_into(&mut tracker).unwrap(), LoadOutcome::Created);
        assert!(path.exists());
        // change the weights, save, load into a fresh tracker
        let wc = tracker.learner().critic_weights();
        let mut wa = *tracker.learner().actor_weights();
        wa[1] *= 0.8;
        tracker.learner_mut().set_weights(&wc, &wa).unwrap();
        store.save_from(&tracker).unwrap();
        let mut other = Tracker::new(TrackerParams::default()).unwrap();
        let mut store2 = LearnedStore::new(&path);
        assert_eq!(store2.load_into(&mut other).unwrap(), LoadOutcome::Loaded { flights: 1 });
        assert!((other.learner().actor_weights()[1] - wa[1]).norm() < 1e-12);
        assert!((other.learner().critic_weights() - wc).norm() < 1e-9 * wc.norm());
        // no temporary file left behind
        let names: Vec<_> = std::fs::read_dir(path.parent().unwrap())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names.len(), 1, "{names:?}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_file_for_another_problem_or_version_is_refused_with_the_reason() {
        let dir = temp_dir("refused");
        let path = dir.join("w.json");
        let mut tracker = Tracker::new(TrackerParams::default()).unwrap();
        LearnedStore::new(&path).load_into(&mut tracker).unwrap();
        let mut other_params = TrackerParams::default();
        other_params.learning.horizon_s = 2.0;
        let mut other = Tracker::new(other_params).unwrap();
        let e = LearnedStore::new(&path).load_into(&mut other).unwrap_err().to_string();
        assert!(e.contains("horizon_s") && e.contains("refused"), "{e}");
        // rates may differ
        let mut rates = TrackerParams::default();
        rates.learning.alpha_a = 0.1;
        let mut t2 = Tracker::new(rates).unwrap();
        assert!(LearnedStore::new(&path).load_into(&mut t2).is_ok());
        // another version
        let text =
            std::fs::read_to_string(&path).unwrap().replace("\"version\": 1", "\"version\": 99");
        std::fs::write(&path, text).unwrap();
        let e = LearnedStore::new(&path).load_into(&mut tracker).unwrap_err().to_string();
        assert!(e.contains("version 99"), "{e}");
        std::fs::write(&path, "{ not json").unwrap();
        let e = LearnedStore::new(&path).load_into(&mut tracker).unwrap_err().to_string();
        assert!(e.contains("not a learned-weights file"), "{e}");
        // no learning: nothing read, nothing written
        let mut off = TrackerParams::default();
        off.learning.alpha_c = 0.0;
        off.learning.alpha_a = 0.0;
        let mut t3 = Tracker::new(off).unwrap();
        let fresh = dir.join("never.json");
        assert_eq!(LearnedStore::new(&fresh).load_into(&mut t3).unwrap(), LoadOutcome::NotLearning);
        assert!(!fresh.exists());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
