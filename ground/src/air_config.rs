//! The keys of an air parameter file (`--air-config`) that ground must
//! know too: where the learned weights live (`run` gives several runs their
//! own copies) and the goal tolerance a goto is judged by. Read from the
//! TOML as air reads it; air validates the whole file itself.

use rrtqx_common::scenario::GOAL_TOLERANCE_M;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, PartialEq)]
pub struct AirConfigKeys {
    /// `control.learning.learned_file`, relative to the config's folder.
    pub learned_file: Option<PathBuf>,
    /// `navigator.goal_tolerance_m`.
    pub goal_tolerance_m: f64,
}

impl Default for AirConfigKeys {
    fn default() -> Self {
        AirConfigKeys { learned_file: None, goal_tolerance_m: GOAL_TOLERANCE_M }
    }
}

impl AirConfigKeys {
    /// The keys of `config`, or of air's defaults when there is none.
    pub fn read(config: Option<&Path>) -> Result<AirConfigKeys, String> {
        let Some(config) = config else {
            return Ok(AirConfigKeys::default());
        };
        let text = std::fs::read_to_string(config).map_err(|e| e.to_string())?;
        let doc: toml::Table = toml::from_str(&text).map_err(|e| e.to_string())?;
        let key = |table: &str, sub: Option<&str>, name: &str| {
            let t = doc.get(table)?;
            let t = match sub {
                Some(s) => t.get(s)?,
                None => t,
            };
            t.get(name).cloned()
        };
        let learned_file = match key("control", Some("learning"), "learned_file") {
            Some(v) => {
                let s = v.as_str().ok_or("control.learning.learned_file: not a string")?;
                (!s.is_empty()).then(|| config.parent().unwrap_or(Path::new("")).join(s))
            }
            None => None,
        };
        let goal_tolerance_m = match key("navigator", None, "goal_tolerance_m") {
            Some(v) => v
                .as_float()
                .or_else(|| v.as_integer().map(|i| i as f64))
                .filter(|t| *t > 0.0)
                .ok_or("navigator.goal_tolerance_m: not a positive number")?,
            None => GOAL_TOLERANCE_M,
        };
        Ok(AirConfigKeys { learned_file, goal_tolerance_m })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_read_relative_to_the_config_with_airs_defaults() {
        assert_eq!(AirConfigKeys::read(None).unwrap(), AirConfigKeys::default());
        let dir = std::env::temp_dir().join(format!("rrtqx-air-keys-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("air.toml");
        std::fs::write(&file, "[rates]\nstatus_hz = 10.0\n").unwrap();
        assert_eq!(AirConfigKeys::read(Some(&file)).unwrap(), AirConfigKeys::default());
        std::fs::write(
            &file,
            "[navigator]\ngoal_tolerance_m = 0.2\n[control.learning]\nlearned_file = \"w.json\"\n",
        )
        .unwrap();
        let keys = AirConfigKeys::read(Some(&file)).unwrap();
        assert_eq!(keys.learned_file, Some(dir.join("w.json")));
        assert_eq!(keys.goal_tolerance_m, 0.2);
        std::fs::write(&file, "[navigator]\ngoal_tolerance_m = \"near\"\n").unwrap();
        let err = AirConfigKeys::read(Some(&file)).unwrap_err();
        assert!(err.contains("navigator.goal_tolerance_m"), "{err}");
        std::fs::write(&file, "not toml [").unwrap();
        assert!(AirConfigKeys::read(Some(&file)).is_err());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
