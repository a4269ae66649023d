//! The scenario file contract (`scenarios/*.toml`, ../shared/DESIGN.md §5).
//!
//! [`ScenarioFile`] mirrors the TOML exactly (every field of the contract,
//! plus the sim-only `[sim]` table); [`Scenario::load`] / [`Scenario::parse`]
//! validate it into typed values and report the file, the field and the
//! reason of the first problem found. `air` reads only the arena, the
//! vehicle radius and the obstacles; the rest is the sim's truth and the
//! ground's script.

use crate::geometry::{Arena, Obstacle, Shape, Vec3};
use crate::map_edit::{self, Held};
use crate::msg::{MapEdit, RejectReason};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// A goto is reached within this distance of its goal (the seed's 0.1 m):
/// air's navigator default (`navigator.goal_tolerance_m`) and what the
/// ground's script judges a goto by when no air config says otherwise.
pub const GOAL_TOLERANCE_M: f64 = 0.1;

/// A scenario problem: which file, which field, and why.
#[derive(Debug, thiserror::Error)]
#[error("{file}: {field}: {reason}")]
pub struct ScenarioError {
    pub file: String,
    pub field: String,
    pub reason: String,
}

/// The raw TOML document.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub arena: Arena,
    pub vehicle: VehicleSpec,
    #[serde(default, rename = "obstacle")]
    pub obstacles: Vec<ObstacleSpec>,
    #[serde(default, rename = "step")]
    pub steps: Vec<StepSpec>,
    #[serde(default)]
    pub expect: Option<Expect>,
    #[serde(default)]
    pub sim: SimSpec,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleSpec {
    /// Collision radius (m).
    pub radius: f64,
    pub start: [f64; 3],
    /// Sim truth only; air never reads it.
    #[serde(default = "default_mass")]
    pub mass_kg: f64,
    /// Steady wind (m/s, world frame), sim only.
    #[serde(default)]
    pub wind: Option<[f64; 3]>,
}

fn default_mass() -> f64 {
    0.73
}

/// Sim-only disturbances and sensing; every field has a default.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimSpec {
    /// Standard deviation of the wind gusts (m/s), first-order filtered.
    pub gust_std: f64,
    /// Gust correlation time (s).
    pub gust_tau_s: f64,
    /// Fraction of the available thrust lost per minute of flight.
    pub battery_sag_per_min: f64,
    /// Lowest fraction of full thrust the battery sags to.
    pub battery_min_fraction: f64,
    /// Vehicle state publication rate (Hz).
    pub state_rate_hz: f64,
    /// Standard deviation of position noise (m) and velocity noise (m/s).
    pub position_noise_m: f64,
    pub velocity_noise_mps: f64,
    /// Added latency of published states (ms).
    pub latency_ms: f64,
    /// The mass (kg) the airframe's thrust curve and inertia are sized for;
    /// absent: `vehicle.mass_kg`. A vehicle heavier than its airframe hovers
    /// at a higher throttle than the one the controller starts from — a real
    /// mass error (with it equal, a heavier vehicle is only a bigger one).
    pub airframe_mass_kg: Option<f64>,
}

impl Default for SimSpec {
    fn default() -> Self {
        SimSpec {
            gust_std: 0.0,
            gust_tau_s: 1.0,
            battery_sag_per_min: 0.0,
            battery_min_fraction: 0.6,
            state_rate_hz: 125.0,
            position_noise_m: 0.0,
            velocity_noise_mps: 0.0,
            latency_ms: 0.0,
            airframe_mass_kg: None,
        }
    }
}

/// An obstacle as written in the file (flat: the kind picks the fields).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleSpec {
    pub id: String,
    pub kind: String,
    pub center: [f64; 3],
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub half_extents: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub half_height: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity: Option<[f64; 3]>,
}

impl ObstacleSpec {
    /// The typed obstacle, or (field, reason).
    pub fn to_obstacle(&self) -> Result<Obstacle, (String, String)> {
        let need = |name: &str, v: Option<f64>| -> Result<f64, (String, String)> {
            let v = v.ok_or_else(|| (name.to_string(), format!("a {} needs {name}", self.kind)))?;
            if v.is_finite() && v > 0.0 {
                Ok(v)
            } else {
                Err((name.to_string(), format!("must be positive, got {v}")))
            }
        };
        let shape = match self.kind.as_str() {
            "box" => {
                let h = self.half_extents.ok_or_else(|| {
                    ("half_extents".to_string(), "a box needs half_extents".to_string())
                })?;
                for v in h {
                    need("half_extents", Some(v))?;
                }
                Shape::Box { half_extents: h }
            }
            "sphere" => Shape::Sphere { radius: need("radius", self.radius)? },
            "cylinder" => Shape::Cylinder {
                radius: need("radius", self.radius)?,
                half_height: need("half_height", self.half_height)?,
            },
            other => {
                return Err((
                    "kind".into(),
                    format!("unknown kind '{other}' (expected box, sphere or cylinder)"),
                ))
            }
        };
        if self.id.is_empty() {
            return Err(("id".into(), "must not be empty".into()));
        }
        if !self.center.iter().all(|v| v.is_finite()) {
            return Err(("center".into(), "must be finite".into()));
        }
        let velocity = self.velocity.unwrap_or([0.0; 3]);
        if !velocity.iter().all(|v| v.is_finite()) {
            return Err(("velocity".into(), "must be finite".into()));
        }
        Ok(Obstacle { id: self.id.clone(), shape, center: self.center, velocity })
    }

    /// The file form of a typed obstacle.
    pub fn from_obstacle(o: &Obstacle) -> Self {
        let mut spec = ObstacleSpec {
            id: o.id.clone(),
            kind: o.shape.kind().to_string(),
            center: o.center,
            velocity: o.is_moving().then_some(o.velocity),
            ..Default::default()
        };
        match o.shape {
            Shape::Box { half_extents } => spec.half_extents = Some(half_extents),
            Shape::Sphere { radius } => spec.radius = Some(radius),
            Shape::Cylinder { radius, half_height } => {
                spec.radius = Some(radius);
                spec.half_height = Some(half_height);
            }
        }
        spec
    }
}

/// A script step as written in the file.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StepSpec {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub at_s: Option<f64>,
    pub command: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub altitude: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub obstacle: Option<ObstacleSpec>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub id: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub center: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seconds: Option<f64>,
    /// The step is expected to be refused with this reason (snake_case,
    /// e.g. "goal_in_obstacle"); a refusal with another reason, or none,
    /// fails the run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub expect_rejected: Option<String>,
}

/// What a run must show.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Expect {
    /// reached | rejected | blocked | landed, or a list of them.
    pub outcome: OneOrMany,
    pub within_s: f64,
    #[serde(default)]
    pub max_collisions: u32,
}

/// A string or a list of strings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged, expecting = "an outcome name, e.g. \"landed\", or a list of them")]
pub enum OneOrMany {
    One(String),
    Many(Vec<String>),
}

impl OneOrMany {
    pub fn items(&self) -> Vec<&str> {
        match self {
            OneOrMany::One(s) => vec![s.as_str()],
            OneOrMany::Many(v) => v.iter().map(String::as_str).collect(),
        }
    }
}

/// A validated script command.
#[derive(Clone, Debug, PartialEq)]
pub enum Command {
    Takeoff { altitude: f64 },
    Goto { position: Vec3 },
    Loiter,
    Land,
    MapAdd { obstacle: Obstacle },
    MapRemove { id: String },
    MapMove { id: String, center: Vec3 },
    Wait { seconds: f64 },
}

impl Command {
    pub fn name(&self) -> &'static str {
        match self {
            Command::Takeoff { .. } => "takeoff",
            Command::Goto { .. } => "goto",
            Command::Loiter => "loiter",
            Command::Land => "land",
            Command::MapAdd { .. } => "map-add",
            Command::MapRemove { .. } => "map-remove",
            Command::MapMove { .. } => "map-move",
            Command::Wait { .. } => "wait",
        }
    }
    pub fn is_map_edit(&self) -> bool {
        matches!(self, Command::MapAdd { .. } | Command::MapRemove { .. } | Command::MapMove { .. })
    }
}

/// A validated step: run at `at_s` sim time, or in order when `None`.
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    pub at_s: Option<f64>,
    pub command: Command,
    /// The refusal this step expects, if any.
    pub expect_rejected: Option<RejectReason>,
}

/// Expected outcome of a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Outcome {
    Reached,
    Rejected,
    Blocked,
    Landed,
}

impl Outcome {
    pub fn from_name(name: &str) -> Option<Outcome> {
        match name {
            "reached" => Some(Outcome::Reached),
            "rejected" => Some(Outcome::Rejected),
            "blocked" => Some(Outcome::Blocked),
            "landed" => Some(Outcome::Landed),
            _ => None,
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            Outcome::Reached => "reached",
            Outcome::Rejected => "rejected",
            Outcome::Blocked => "blocked",
            Outcome::Landed => "landed",
        }
    }
}

/// A validated scenario.
#[derive(Clone, Debug)]
pub struct Scenario {
    /// Where it was read from (for messages), or "<memory>".
    pub source: PathBuf,
    pub file: ScenarioFile,
    pub obstacles: Vec<Obstacle>,
    pub steps: Vec<Step>,
    /// The outcomes `[expect]` accepts (empty without `[expect]`).
    pub expect_outcomes: Vec<Outcome>,
    /// The `[expect]` table as written (keys, integers and lists as in the
    /// file), for results that report it.
    pub expect_table: Option<serde_json::Value>,
}

impl Scenario {
    pub fn load(path: &Path) -> Result<Scenario, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|e| ScenarioError {
            file: path.display().to_string(),
            field: "(file)".into(),
            reason: e.to_string(),
        })?;
        Self::parse(&text, path)
    }

    /// Parse and validate `text`; `source` only names it in errors.
    pub fn parse(text: &str, source: &Path) -> Result<Scenario, ScenarioError> {
        let file_name = source.display().to_string();
        let err = |field: String, reason: String| ScenarioError {
            file: file_name.clone(),
            field,
            reason,
        };
        let file: ScenarioFile = toml::from_str(text).map_err(|e| {
            // The line, and its text: it names the key (`radius = "big"`).
            let field = e
                .span()
                .map(|s| {
                    // Lines before the span's start, plus its own (a span
                    // can start a line: an unknown key's does).
                    let n = text[..s.start].matches('\n').count() + 1;
                    let line = text.lines().nth(n - 1).unwrap_or_default().trim();
                    format!("line {n} ({line})")
                })
                .unwrap_or_else(|| "(document)".into());
            err(field, e.message().to_string())
        })?;
        let mut scenario =
            Self::validate(file, source).map_err(|(field, reason)| err(field, reason))?;
        // It parsed as a scenario, so it parses as a table.
        let table: toml::Table = toml::from_str(text).unwrap_or_default();
        scenario.expect_table = table.get("expect").and_then(|e| serde_json::to_value(e).ok());
        Ok(scenario)
    }

    fn validate(file: ScenarioFile, source: &Path) -> Result<Scenario, (String, String)> {
        let name_ok = !file.name.is_empty()
            && file.name.bytes().all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-');
        if !name_ok {
            return Err((
                "name".into(),
                format!(
                    "'{}' must be lowercase letters, digits and '-' (it names result folders)",
                    file.name
                ),
            ));
        }
        let arena = file.arena;
        for i in 0..3 {
            if !(arena.min[i].is_finite() && arena.max[i].is_finite()) {
                return Err(("arena".into(), "bounds must be finite".into()));
            }
            if arena.max[i] <= arena.min[i] {
                return Err((
                    format!("arena.max[{i}]"),
                    format!("must exceed arena.min[{i}] ({} <= {})", arena.max[i], arena.min[i]),
                ));
            }
        }
        let v = &file.vehicle;
        if !(v.radius.is_finite() && v.radius > 0.0) {
            return Err(("vehicle.radius".into(), format!("must be positive, got {}", v.radius)));
        }
        if !(v.mass_kg.is_finite() && v.mass_kg > 0.0) {
            return Err(("vehicle.mass_kg".into(), format!("must be positive, got {}", v.mass_kg)));
        }
        if let Some(m) = file.sim.airframe_mass_kg {
            if !(m.is_finite() && m > 0.0) {
                return Err(("sim.airframe_mass_kg".into(), format!("must be positive, got {m}")));
            }
        }
        if !v.start.iter().all(|x| x.is_finite()) {
            return Err(("vehicle.start".into(), "must be finite".into()));
        }
        if let Some(w) = v.wind {
            if !w.iter().all(|x| x.is_finite()) {
                return Err(("vehicle.wind".into(), format!("must be finite, got {w:?}")));
            }
        }
        check_sim(&file.sim)?;
        let start = Vec3::from(v.start);
        if !arena.contains(&start, 0.0) {
            return Err(("vehicle.start".into(), format!("{:?} is outside the arena", v.start)));
        }
        let obstacles = file
            .obstacles
            .iter()
            .enumerate()
            .map(|(i, spec)| {
                let o = spec.to_obstacle().map_err(|(f, r)| (format!("obstacle[{i}].{f}"), r))?;
                check_inside(&arena, &o).map_err(|r| (format!("obstacle[{i}].center"), r))?;
                Ok(o)
            })
            .collect::<Result<Vec<_>, (String, String)>>()?;
        for (i, o) in obstacles.iter().enumerate() {
            if obstacles[..i].iter().any(|p| p.id == o.id) {
                return Err((format!("obstacle[{i}].id"), format!("duplicate id '{}'", o.id)));
            }
            // Standing on the ground is fine; inside the body is not.
            if o.collider().point_distance(&start) < v.radius * 0.5 {
                return Err((
                    "vehicle.start".into(),
                    format!("{:?} is inside obstacle '{}'", v.start, o.id),
                ));
            }
        }
        let steps = file
            .steps
            .iter()
            .enumerate()
            .map(|(i, s)| parse_step(&arena, s).map_err(|(f, r)| (format!("step[{i}].{f}"), r)))
            .collect::<Result<Vec<_>, _>>()?;
        check_map_steps(&arena, &obstacles, &steps)?;
        let expect_outcomes = match &file.expect {
            None => Vec::new(),
            Some(e) => {
                if !(e.within_s.is_finite() && e.within_s > 0.0) {
                    return Err(("expect.within_s".into(), "must be positive".into()));
                }
                let names = e.outcome.items();
                if names.is_empty() {
                    return Err(("expect.outcome".into(), "lists no outcome".into()));
                }
                names
                    .into_iter()
                    .map(|name| {
                        Outcome::from_name(name).ok_or_else(|| {
                            (
                                "expect.outcome".to_string(),
                                format!(
                                    "unknown outcome '{name}' (reached, rejected, blocked or landed)"
                                ),
                            )
                        })
                    })
                    .collect::<Result<Vec<_>, _>>()?
            }
        };
        let s = &file.sim;
        if !(s.state_rate_hz.is_finite() && s.state_rate_hz > 0.0) {
            return Err(("sim.state_rate_hz".into(), "must be positive".into()));
        }
        Ok(Scenario {
            source: source.to_path_buf(),
            obstacles,
            steps,
            expect_outcomes,
            expect_table: None,
            file,
        })
    }

    pub fn name(&self) -> &str {
        &self.file.name
    }
    pub fn arena(&self) -> Arena {
        self.file.arena
    }
    pub fn vehicle_radius(&self) -> f64 {
        self.file.vehicle.radius
    }
    pub fn start(&self) -> Vec3 {
        Vec3::from(self.file.vehicle.start)
    }
    /// The first goto goal of the script, if any.
    pub fn first_goal(&self) -> Option<Vec3> {
        self.steps.iter().find_map(|s| match s.command {
            Command::Goto { position } => Some(position),
            _ => None,
        })
    }
}

fn check_inside(arena: &Arena, o: &Obstacle) -> Result<(), String> {
    if arena.contains(&o.center_world(), 0.0) {
        Ok(())
    } else {
        Err(format!("obstacle '{}' at {:?} is outside the arena", o.id, o.center))
    }
}

/// The `[sim]` disturbances: spreads, times and rates are ≥ 0 (the gust
/// time > 0 when there are gusts), the battery's floor a fraction in (0, 1].
fn check_sim(s: &SimSpec) -> Result<(), (String, String)> {
    let at_least_0 = [
        ("sim.gust_std", s.gust_std),
        ("sim.battery_sag_per_min", s.battery_sag_per_min),
        ("sim.position_noise_m", s.position_noise_m),
        ("sim.velocity_noise_mps", s.velocity_noise_mps),
        ("sim.latency_ms", s.latency_ms),
    ];
    for (field, v) in at_least_0 {
        if !(v.is_finite() && v >= 0.0) {
            return Err((field.into(), format!("must be ≥ 0, got {v}")));
        }
    }
    // Without gusts their time is not read (≤ 0 means off).
    if !(s.gust_tau_s.is_finite() && (s.gust_tau_s > 0.0 || s.gust_std == 0.0)) {
        return Err((
            "sim.gust_tau_s".into(),
            format!("must be positive with gusts, got {}", s.gust_tau_s),
        ));
    }
    let f = s.battery_min_fraction;
    if !(f > 0.0 && f <= 1.0) {
        return Err(("sim.battery_min_fraction".into(), format!("must be in (0, 1], got {f}")));
    }
    Ok(())
}

/// The script's map edits, by the rule air's map and the simulated world
/// apply ([`crate::map_edit`]): a step they would refuse (removing or
/// moving an obstacle that is not there, or a tracked one — the file's
/// moving obstacles, not the ones a step adds; moving one outside the
/// arena) is an error of the file, not a step that silently does nothing
/// in flight. Untimed steps run in file order and are checked in it; a
/// step with `at_s` runs at its own time, whenever the untimed ones get
/// there, so when there is one the check asks only what no order could
/// make right: an id that neither the file nor any step adds.
fn check_map_steps(
    arena: &Arena,
    obstacles: &[Obstacle],
    steps: &[Step],
) -> Result<(), (String, String)> {
    let timed = steps.iter().any(|s| s.at_s.is_some() && s.command.is_map_edit());
    // (obstacle, tracked)
    let mut map: Vec<(Obstacle, bool)> =
        obstacles.iter().map(|o| (o.clone(), o.is_moving())).collect();
    if timed {
        for s in steps {
            if let Command::MapAdd { obstacle } = &s.command {
                if !map.iter().any(|(o, _)| o.id == obstacle.id) {
                    map.push((obstacle.clone(), false));
                }
            }
        }
    }
    for (i, step) in steps.iter().enumerate() {
        let edit = match &step.command {
            Command::MapAdd { obstacle } => MapEdit::Upsert(obstacle.clone()),
            Command::MapRemove { id } => MapEdit::Remove { id: id.clone() },
            Command::MapMove { id, center } => match map.iter().find(|(o, _)| &o.id == id) {
                Some((o, _)) => MapEdit::Upsert(Obstacle { center: (*center).into(), ..o.clone() }),
                None => {
                    return Err((format!("step[{i}].id"), format!("no obstacle '{id}' to move")))
                }
            },
            _ => continue,
        };
        let held = |id: &str| match map.iter().find(|(o, _)| o.id == id) {
            None => Held::Nothing,
            Some((_, true)) => Held::Tracked,
            Some((_, false)) => Held::Editable,
        };
        if let Some(why) = map_edit::refusal(&edit, arena, &held) {
            return Err((format!("step[{i}]"), why));
        }
        if timed {
            continue;
        }
        match edit {
            MapEdit::Upsert(o) => match map.iter_mut().find(|(m, _)| m.id == o.id) {
                Some((m, _)) => *m = o,
                None => map.push((o, false)),
            },
            MapEdit::Remove { id } => map.retain(|(o, _)| o.id != id),
            MapEdit::Clear | MapEdit::Snapshot(_) => {}
        }
    }
    Ok(())
}

fn parse_step(arena: &Arena, s: &StepSpec) -> Result<Step, (String, String)> {
    if let Some(t) = s.at_s {
        if !(t.is_finite() && t >= 0.0) {
            return Err(("at_s".into(), format!("must be a non-negative time, got {t}")));
        }
    }
    let missing = |f: &str| (f.to_string(), format!("'{}' needs {f}", s.command));
    let command = match s.command.as_str() {
        "takeoff" => {
            let altitude = s.altitude.unwrap_or(1.0);
            if !(altitude.is_finite() && altitude > 0.0 && altitude <= arena.max[2] - arena.min[2])
            {
                return Err((
                    "altitude".into(),
                    format!("{altitude} m does not fit the arena's height"),
                ));
            }
            Command::Takeoff { altitude }
        }
        "goto" => {
            let p = Vec3::from(s.position.ok_or_else(|| missing("position"))?);
            if !arena.contains(&p, 0.0) {
                return Err(("position".into(), format!("goal {:?} is outside the arena", p.as_slice())));
            }
            Command::Goto { position: p }
        }
        "loiter" => Command::Loiter,
        "land" => Command::Land,
        "map-add" => {
            let spec = s.obstacle.as_ref().ok_or_else(|| missing("obstacle"))?;
            let obstacle = spec.to_obstacle().map_err(|(f, r)| (format!("obstacle.{f}"), r))?;
            check_inside(arena, &obstacle).map_err(|r| ("obstacle.center".to_string(), r))?;
            Command::MapAdd { obstacle }
        }
        "map-remove" => Command::MapRemove { id: s.id.clone().ok_or_else(|| missing("id"))? },
        "map-move" => {
            let id = s.id.clone().ok_or_else(|| missing("id"))?;
            let center = Vec3::from(s.center.ok_or_else(|| missing("center"))?);
            if !arena.contains(&center, 0.0) {
                return Err(("center".into(), format!("{:?} is outside the arena", center.as_slice())));
            }
            Command::MapMove { id, center }
        }
        "wait" => {
            let seconds = s.seconds.ok_or_else(|| missing("seconds"))?;
            if !(seconds.is_finite() && seconds >= 0.0) {
                return Err(("seconds".into(), format!("must be non-negative, got {seconds}")));
            }
            Command::Wait { seconds }
        }
        other => {
            return Err((
                "command".into(),
                format!(
                    "unknown step command '{other}' (takeoff, goto, loiter, land, map-add, map-remove, map-move, wait)"
                ),
            ))
        }
    };
    let expect_rejected = match &s.expect_rejected {
        None => None,
        Some(name) => Some(RejectReason::from_snake(name).ok_or_else(|| {
            (
                "expect_rejected".to_string(),
                format!(
                    "unknown reason '{name}' (one of {})",
                    RejectReason::snake_names().join(", ")
                ),
            )
        })?),
    };
    Ok(Step { at_s: s.at_s, command, expect_rejected })
}
