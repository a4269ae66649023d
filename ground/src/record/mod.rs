//! Flight recordings for the Rerun viewer, and the PNG figures of a run.
//!
//! [`Recorder`] is the translation from rrtqx telemetry to Rerun log calls:
//! it takes messages one at a time ([`Telemetry`]) and a
//! [`rerun::RecordingStream`], keeps what a message only updates (the tree's
//! edge set from its deltas, the known obstacles, the flown trail, the last
//! mode and health flags) and logs the entities of [`entities`] on the
//! `sim_time` timeline (seconds of the vehicle clock, each message's
//! `stamp_s`). It opens no session and no thread, so a test feeds it
//! synthetic messages and reads a memory sink back.
//!
//! [`live`] wires a recorder to a Zenoh [`Link`](rrtqx_common::link::Link):
//! its own subscriptions push into a channel drained by one recorder thread,
//! so a Zenoh callback never waits on Rerun (whose SDK batches and writes
//! on threads of its own). [`live::open_stream`] picks the sinks: a `.rrd`
//! file, a live viewer (spawned `rerun`, or a URL), or both.
//! [`flight`] is the hook `demo` and `run` fly with; [`plots`] draws the
//! time series the recorder collected as PNGs.

pub mod entities;
pub mod flight;
pub mod live;
pub mod plots;

use entities as e;
use rerun::{AsComponents, EntityPath, RecordingStream};
use rrtqx_common::geometry::{Arena, Obstacle};
use rrtqx_common::msg::{
    Health, LearningStatus, MapEdit, MapSnapshot, Mode, NavStatus, Plan, TrackedObstacles,
    TreeUpdate, VehicleState,
};
use rrtqx_common::scenario::Scenario;
use std::collections::BTreeMap;
use std::time::Duration;

/// The vehicle's pose and position plots are logged at most this often
/// (s of sim time); states come at 125 Hz.
const VEHICLE_PERIOD_S: f64 = 0.02;
/// A trail point every this many metres flown.
const TRAIL_SPACING_M: f32 = 0.03;
/// The trail strip is re-logged at most this often (s of sim time).
const TRAIL_PERIOD_S: f64 = 0.5;
/// A moving obstacle is re-logged at most this often (s of sim time).
const TRACKED_PERIOD_S: f64 = 0.1;
/// How long finishing a recording may wait for its sinks.
const FLUSH_TIMEOUT: Duration = Duration::from_secs(10);

/// One telemetry message.
#[derive(Clone, Debug)]
pub enum Telemetry {
    State(VehicleState),
    Status(NavStatus),
    Plan(Plan),
    Tree(TreeUpdate),
    Learning(LearningStatus),
    Map(MapSnapshot),
    Tracked(TrackedObstacles),
    /// An operator map edit (it carries no stamp: the last vehicle clock).
    Edit(MapEdit),
}

/// The level of an event log line.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Level {
    Info,
    Warn,
    Error,
}

impl Level {
    fn rerun(self) -> &'static str {
        match self {
            Level::Info => rerun::TextLogLevel::INFO,
            Level::Warn => rerun::TextLogLevel::WARN,
            Level::Error => rerun::TextLogLevel::ERROR,
        }
    }
}

/// The time series a recording's PNG figures are drawn from, in sim time.
#[derive(Clone, Debug, Default)]
pub struct Series {
    /// (t, p) from `vehicle/state`, decimated like the position plots.
    pub position: Vec<(f64, [f64; 3])>,
    /// (t, p_r) from `learning`.
    pub setpoint: Vec<(f64, [f64; 3])>,
    /// (t, Q̂) from `learning`.
    pub q_hat: Vec<(f64, f64)>,
}

/// An obstacle as last logged.
struct Known {
    obstacle: Obstacle,
    /// Moving (from `map/tracked` or a tracked entry of the map).
    tracked: bool,
    logged_s: f64,
    inflation_m: f64,
}

/// Telemetry in, Rerun log calls out (see the module docs).
pub struct Recorder {
    rec: RecordingStream,
    /// The last vehicle clock seen, for what carries no stamp.
    clock_s: f64,
    tree: BTreeMap<u32, [[f32; 3]; 2]>,
    trail: Vec<[f32; 3]>,
    trail_dirty: bool,
    trail_logged_s: f64,
    vehicle_logged_s: f64,
    vehicle_radius_m: Option<f64>,
    offboard_loss: bool,
    status: Option<NavStatus>,
    goal: Option<[f64; 3]>,
    waypoints: Vec<[f64; 3]>,
    active: u32,
    obstacles: BTreeMap<String, Known>,
    inflation_m: f64,
    arena: Option<Arena>,
    learning_fallback: Option<bool>,
    log_errors: u64,
    series: Series,
}

impl Recorder {
    /// A recorder on `rec`; logs the static entities at once.
    pub fn new(rec: RecordingStream) -> Recorder {
        let mut r = Recorder {
            rec,
            clock_s: 0.0,
            tree: BTreeMap::new(),
            trail: Vec::new(),
            trail_dirty: false,
            trail_logged_s: f64::NEG_INFINITY,
            vehicle_logged_s: f64::NEG_INFINITY,
            vehicle_radius_m: None,
            offboard_loss: false,
            status: None,
            goal: None,
            waypoints: Vec::new(),
            active: 0,
            obstacles: BTreeMap::new(),
            inflation_m: 0.0,
            arena: None,
            learning_fallback: None,
            log_errors: 0,
            series: Series::default(),
        };
        r.put_static(e::WORLD, &rerun::ViewCoordinates::RIGHT_HAND_Z_UP());
        r.vehicle_model(0.2);
        r.series_styles();
        r
    }

    /// What the recorder collected so far for the figures.
    #[cfg(test)]
    pub fn series(&self) -> &Series {
        &self.series
    }

    /// Rerun log calls that failed (the first is logged at warn).
    #[cfg(test)]
    pub fn log_errors(&self) -> u64 {
        self.log_errors
    }

    /// The scenario's truth before anything flies: the arena, the vehicle's
    /// size and every obstacle, at sim time `t`.
    pub fn scenario(&mut self, scenario: &Scenario, t: f64) {
        self.arena(scenario.file.arena);
        self.vehicle_model(scenario.file.vehicle.radius);
        self.inflation_m = self.inflation_m.max(scenario.file.vehicle.radius);
        for o in &scenario.obstacles {
            self.put_obstacle(t, o, o.is_moving(), true);
        }
    }

    /// Take one message.
    pub fn on(&mut self, m: Telemetry) {
        match m {
            Telemetry::State(s) => self.on_state(&s),
            Telemetry::Status(s) => self.on_status(s),
            Telemetry::Plan(p) => self.on_plan(p),
            Telemetry::Tree(t) => self.on_tree(&t),
            Telemetry::Learning(l) => self.on_learning(&l),
            Telemetry::Map(m) => self.on_map(&m),
            Telemetry::Tracked(t) => self.on_tracked(&t),
            Telemetry::Edit(edit) => self.on_edit(&edit),
        }
    }

    /// The script's event lines (`"{elapsed:7.2} s  text"`, elapsed from
    /// the script's start at sim time `t0`) on the event log.
    pub fn script_events(&mut self, t0: f64, events: &[String]) {
        for line in events {
            let (t, text) = match line.trim_start().split_once(" s  ") {
                Some((secs, text)) => match secs.trim().parse::<f64>() {
                    Ok(s) => (t0 + s, text.trim()),
                    Err(_) => (self.clock_s, line.trim()),
                },
                None => (self.clock_s, line.trim()),
            };
            let level = if text.contains("rejected") || text.contains("failed") {
                Level::Warn
            } else {
                Level::Info
            };
            self.event(t, level, &format!("script: {text}"));
        }
    }

    /// Log what is still pending, flush every sink and close them (a file
    /// gets its footer). Returns the collected series.
    pub fn finish(mut self) -> Series {
        if self.trail_dirty {
            self.log_trail(self.clock_s);
        }
        if self.log_errors > 0 {
            tracing::warn!(failed = self.log_errors, "some Rerun log calls failed");
        }
        if let Err(err) = self.rec.flush_with_timeout(FLUSH_TIMEOUT) {
            tracing::warn!(error = %err, "the recording did not flush completely");
        }
        // Swapping the sinks out drops them: a file sink writes its footer.
        self.rec.disconnect();
        std::mem::take(&mut self.series)
    }

    // ------------------------------------------------------------ messages

    fn on_state(&mut self, s: &VehicleState) {
        let t = s.stamp_s;
        self.clock_s = t;
        if s.offboard_loss != self.offboard_loss {
            self.offboard_loss = s.offboard_loss;
            if s.offboard_loss {
                self.event(t, Level::Error, "failsafe: no set-points, the vehicle descends level");
            } else {
                self.event(t, Level::Info, "set-points again: failsafe over");
            }
        }
        let p = e::f32x3(s.p_world);
        if t - self.vehicle_logged_s >= VEHICLE_PERIOD_S || t < self.vehicle_logged_s {
            self.vehicle_logged_s = t;
            let [w, x, y, z] = s.q_world_from_body;
            let q = rerun::Quaternion::from_wxyz([w as f32, x as f32, y as f32, z as f32]);
            self.at(t);
            self.put(e::VEHICLE, &rerun::Transform3D::from_translation_rotation(p, q));
            for (i, path) in e::PLOT_POSITION.iter().enumerate() {
                self.put(*path, &rerun::Scalars::single(s.p_world[i]));
            }
            self.series.position.push((t, s.p_world));
        }
        let moved = self.trail.last().is_none_or(|last| {
            let d: f32 = (0..3).map(|i| (p[i] - last[i]).powi(2)).sum();
            d.sqrt() >= TRAIL_SPACING_M
        });
        if moved {
            self.trail.push(p);
            self.trail_dirty = true;
        }
        if self.trail_dirty && t - self.trail_logged_s >= TRAIL_PERIOD_S {
            self.log_trail(t);
        }
    }

    fn on_status(&mut self, s: NavStatus) {
        let t = s.stamp_s;
        let prev = self.status.take();
        match prev.as_ref().map(|p| p.mode) {
            None => self.event(t, Level::Info, &format!("mode {}", s.mode.as_str())),
            Some(m) if m != s.mode => {
                self.event(t, Level::Info, &format!("mode {} -> {}", m.as_str(), s.mode.as_str()))
            }
            _ => {}
        }
        if s.goal != prev.as_ref().and_then(|p| p.goal) {
            if let Some(g) = s.goal {
                self.event(
                    t,
                    Level::Info,
                    &format!("goal accepted: ({:.2}, {:.2}, {:.2})", g[0], g[1], g[2]),
                );
            }
        }
        self.health_events(t, prev.as_ref().map(|p| &p.health), &s.health);
        if s.waypoint_index != self.active {
            self.active = s.waypoint_index;
            if s.mode == Mode::NavigateToPose && !self.waypoints.is_empty() {
                self.at(t);
                self.log_waypoints();
            }
        }
        self.status = Some(s);
    }

    fn health_events(&mut self, t: f64, prev: Option<&Health>, h: &Health) {
        // (flag, (level, text) when it rises, (level, text) when it falls)
        type Flag = (fn(&Health) -> bool, (Level, &'static str), (Level, &'static str));
        let flags: [Flag; 6] = [
            (|h| h.blocked, (Level::Warn, "blocked: no path, holding"), (Level::Info, "unblocked")),
            (
                |h| h.learning_fallback,
                (Level::Warn, "failsafe: learning diverged, flying the initial law"),
                (Level::Info, "learning restored"),
            ),
            (
                |h| h.vehicle_lost,
                (Level::Error, "failsafe: vehicle lost, not commanding"),
                (Level::Info, "vehicle back"),
            ),
            (|h| h.armed, (Level::Info, "armed"), (Level::Info, "disarmed")),
            (
                |h| h.vehicle_link,
                (Level::Info, "vehicle link up"),
                (Level::Warn, "vehicle link down"),
            ),
            (|h| h.ground_link, (Level::Info, "ground link up"), (Level::Warn, "ground link down")),
        ];
        for (get, rise, fall) in flags {
            let (was, now) = (prev.is_some_and(get), get(h));
            if was != now {
                let (level, text) = if now { rise } else { fall };
                self.event(t, level, text);
            }
        }
        let prev_message = prev.map_or("", |p| p.message.as_str());
        if !h.message.is_empty() && h.message != prev_message {
            self.event(t, Level::Info, &format!("air: {}", h.message));
        }
    }

    fn on_plan(&mut self, p: Plan) {
        let t = p.stamp_s;
        let repair = self.goal == Some(p.goal);
        self.goal = Some(p.goal);
        self.at(t);
        self.put(e::PLOT_REPAIR_MS, &rerun::Scalars::single(p.replan_ms));
        let g = p.goal;
        if p.waypoints.is_empty() {
            self.waypoints.clear();
            self.put(e::PATH, &rerun::Clear::flat());
            self.put(e::WAYPOINTS, &rerun::Clear::flat());
            self.event(
                t,
                Level::Warn,
                &format!(
                    "no path to ({:.2}, {:.2}, {:.2}) ({:.1} ms)",
                    g[0], g[1], g[2], p.replan_ms
                ),
            );
            return;
        }
        self.waypoints = p.waypoints;
        // A new path is flown from its first waypoint.
        self.active = 0;
        let strip: Vec<[f32; 3]> = self.waypoints.iter().map(|w| e::f32x3(*w)).collect();
        self.put(
            e::PATH,
            &rerun::LineStrips3D::new([strip])
                .with_colors([rerun::Color::from_rgb(40, 200, 255)])
                .with_radii([0.015]),
        );
        self.log_waypoints();
        let what = if repair { "repaired path" } else { "first path" };
        self.event(
            t,
            Level::Info,
            &format!(
                "{what} to ({:.2}, {:.2}, {:.2}): {} waypoints, cost {}, {:.2} ms, tree {} nodes",
                g[0],
                g[1],
                g[2],
                self.waypoints.len(),
                p.cost.map_or("-".into(), |c| format!("{c:.2} m")),
                p.replan_ms,
                p.tree_nodes
            ),
        );
    }

    fn log_waypoints(&mut self) {
        let active = self.active as usize;
        let points: Vec<[f32; 3]> = self.waypoints.iter().map(|w| e::f32x3(*w)).collect();
        let colors: Vec<rerun::Color> = (0..points.len())
            .map(|i| {
                if i == active {
                    rerun::Color::from_rgb(255, 60, 60)
                } else {
                    rerun::Color::from_rgb(40, 200, 255)
                }
            })
            .collect();
        let radii: Vec<f32> =
            (0..points.len()).map(|i| if i == active { 0.06 } else { 0.03 }).collect();
        self.put(e::WAYPOINTS, &rerun::Points3D::new(points).with_colors(colors).with_radii(radii));
    }

    fn on_tree(&mut self, u: &TreeUpdate) {
        if u.full {
            self.tree.clear();
        }
        for id in &u.removed {
            self.tree.remove(id);
        }
        for (id, edge) in &u.upserts {
            self.tree.insert(*id, *edge);
        }
        self.at(u.stamp_s);
        if self.tree.is_empty() {
            self.put(e::TREE, &rerun::Clear::flat());
        } else {
            self.put(
                e::TREE,
                &rerun::LineStrips3D::new(self.tree.values().copied())
                    .with_colors([rerun::Color::from_unmultiplied_rgba(80, 200, 120, 140)])
                    .with_radii([0.004]),
            );
        }
    }

    fn on_learning(&mut self, l: &LearningStatus) {
        let t = l.stamp_s;
        self.at(t);
        self.put(
            e::SETPOINT,
            &rerun::Points3D::new([e::f32x3(l.p_ref)])
                .with_colors([rerun::Color::from_rgb(255, 210, 0)])
                .with_radii([0.04]),
        );
        for (i, path) in e::PLOT_SETPOINT.iter().enumerate() {
            self.put(*path, &rerun::Scalars::single(l.p_ref[i]));
        }
        let error = (l.x_bar[0].powi(2) + l.x_bar[1].powi(2) + l.x_bar[2].powi(2)).sqrt();
        self.put(e::PLOT_Q_HAT, &rerun::Scalars::single(l.q_hat));
        self.put(e::PLOT_CRITIC_NORM, &rerun::Scalars::single(l.critic_norm));
        self.put(e::PLOT_ACTOR_NORM, &rerun::Scalars::single(l.actor_norm));
        self.put(e::PLOT_TRACKING_ERROR, &rerun::Scalars::single(error));
        self.series.setpoint.push((t, l.p_ref));
        self.series.q_hat.push((t, l.q_hat));
        if self.learning_fallback != Some(l.fallback) {
            if l.fallback {
                self.event(t, Level::Warn, "learning fallback: the initial law flies");
            } else if self.learning_fallback.is_some() {
                self.event(t, Level::Info, "learning fallback cleared");
            }
            self.learning_fallback = Some(l.fallback);
        }
    }

    fn on_map(&mut self, m: &MapSnapshot) {
        let t = m.stamp_s;
        self.arena(m.arena);
        if self.vehicle_radius_m != Some(m.vehicle_radius_m) {
            self.vehicle_model(m.vehicle_radius_m);
        }
        if m.inflation_m != self.inflation_m {
            self.inflation_m = m.inflation_m;
        }
        let present: Vec<&str> =
            m.obstacles.iter().chain(&m.tracked).map(|o| o.id.as_str()).collect();
        let gone: Vec<String> =
            self.obstacles.keys().filter(|id| !present.contains(&id.as_str())).cloned().collect();
        for id in gone {
            self.remove_obstacle(t, &id);
        }
        for o in &m.obstacles {
            self.put_obstacle(t, o, false, false);
        }
        for o in &m.tracked {
            // map/tracked (the sim's truth) is newer than air's copy.
            if !self.obstacles.contains_key(&o.id) {
                self.put_obstacle(t, o, true, false);
            }
        }
        // A grown margin re-inflates everything.
        let stale: Vec<Obstacle> = self
            .obstacles
            .values()
            .filter(|k| k.inflation_m != self.inflation_m)
            .map(|k| k.obstacle.clone())
            .collect();
        for o in stale {
            let tracked = self.obstacles.get(&o.id).is_some_and(|k| k.tracked);
            self.put_obstacle(t, &o, tracked, true);
        }
    }

    fn on_tracked(&mut self, m: &TrackedObstacles) {
        for o in &m.obstacles {
            self.put_obstacle(m.stamp_s, o, true, false);
        }
    }

    fn on_edit(&mut self, edit: &MapEdit) {
        let t = self.clock_s;
        match edit {
            MapEdit::Upsert(o) => {
                self.put_obstacle(t, o, o.is_moving(), true);
                self.event(t, Level::Info, &format!("map edit: {} ({})", o.id, o.shape.kind()));
            }
            MapEdit::Remove { id } => {
                self.remove_obstacle(t, id);
                self.event(t, Level::Info, &format!("map edit: remove {id}"));
            }
            MapEdit::Clear => {
                let ids: Vec<String> = self
                    .obstacles
                    .iter()
                    .filter(|(_, k)| !k.tracked)
                    .map(|(id, _)| id.clone())
                    .collect();
                for id in ids {
                    self.remove_obstacle(t, &id);
                }
                self.event(t, Level::Info, "map edit: clear");
            }
            MapEdit::Snapshot(all) => {
                let ids: Vec<String> = self
                    .obstacles
                    .iter()
                    .filter(|(id, k)| !k.tracked && !all.iter().any(|o| &o.id == *id))
                    .map(|(id, _)| id.clone())
                    .collect();
                for id in ids {
                    self.remove_obstacle(t, &id);
                }
                for o in all {
                    self.put_obstacle(t, o, o.is_moving(), true);
                }
                self.event(t, Level::Info, &format!("map edit: {} obstacles", all.len()));
            }
        }
    }

    // ------------------------------------------------------------- helpers

    /// Log `o` (true and inflated) at `t` when it changed; moving ones at
    /// most every [`TRACKED_PERIOD_S`] unless `force`.
    fn put_obstacle(&mut self, t: f64, o: &Obstacle, tracked: bool, force: bool) {
        // Air's map snapshots and the sim's tracked messages can disagree a
        // little on the time: keep each obstacle's own timeline in order.
        let t = self.obstacles.get(&o.id).map_or(t, |k| t.max(k.logged_s));
        if let Some(k) = self.obstacles.get(&o.id) {
            let same = k.obstacle.shape == o.shape
                && k.obstacle.center == o.center
                && k.inflation_m == self.inflation_m;
            let soon = tracked && (0.0..TRACKED_PERIOD_S).contains(&(t - k.logged_s));
            if same || (soon && !force) {
                return;
            }
        }
        let kind_changed =
            self.obstacles.get(&o.id).is_some_and(|k| k.obstacle.shape.kind() != o.shape.kind());
        let true_path = e::obstacle_path(e::OBSTACLES, &o.id);
        let inflated_path = e::obstacle_path(e::OBSTACLES_INFLATED, &o.id);
        self.at(t);
        if kind_changed {
            self.put(true_path.clone(), &rerun::Clear::flat());
            self.put(inflated_path.clone(), &rerun::Clear::flat());
        }
        let color = if tracked { e::TRACKED_COLOR } else { e::TRUE_COLOR };
        self.put_shape(true_path, e::obstacle_shape(o, 0.0, color, true));
        self.put_shape(
            inflated_path,
            e::obstacle_shape(o, self.inflation_m, e::INFLATED_COLOR, false),
        );
        self.obstacles.insert(
            o.id.clone(),
            Known { obstacle: o.clone(), tracked, logged_s: t, inflation_m: self.inflation_m },
        );
    }

    fn remove_obstacle(&mut self, t: f64, id: &str) {
        if let Some(k) = self.obstacles.remove(id) {
            self.at(t.max(k.logged_s));
            self.put(e::obstacle_path(e::OBSTACLES, id), &rerun::Clear::flat());
            self.put(e::obstacle_path(e::OBSTACLES_INFLATED, id), &rerun::Clear::flat());
        }
    }

    fn put_shape(&mut self, path: EntityPath, shape: e::ObstacleShape) {
        match shape {
            e::ObstacleShape::Box(b) => self.put(path, &b),
            e::ObstacleShape::Sphere(s) => self.put(path, &s),
            e::ObstacleShape::Cylinder(c) => self.put(path, &c),
        }
    }

    fn arena(&mut self, arena: Arena) {
        if self.arena != Some(arena) {
            self.arena = Some(arena);
            self.put_static(e::ARENA, &e::arena_box(arena.min, arena.max));
        }
    }

    fn vehicle_model(&mut self, radius: f64) {
        self.vehicle_radius_m = Some(radius);
        let (body, arms) = e::vehicle_model(radius);
        self.put_static(e::VEHICLE_BODY, &body);
        self.put_static(e::VEHICLE_ARMS, &arms);
    }

    /// Names and colours of the plot series (static).
    fn series_styles(&mut self) {
        let axis = [
            rerun::Color::from_rgb(220, 50, 50),
            rerun::Color::from_rgb(50, 170, 50),
            rerun::Color::from_rgb(50, 90, 220),
        ];
        for i in 0..3 {
            let name = ["x", "y", "z"][i];
            self.put_static(
                e::PLOT_POSITION[i],
                &rerun::SeriesLines::new().with_names([name]).with_colors([axis[i]]),
            );
            self.put_static(
                e::PLOT_SETPOINT[i],
                &rerun::SeriesLines::new()
                    .with_names([format!("{name} ref")])
                    .with_colors([axis[i]])
                    .with_widths([0.5]),
            );
        }
        for (path, name) in [
            (e::PLOT_Q_HAT, "Q_hat"),
            (e::PLOT_CRITIC_NORM, "|W_c|"),
            (e::PLOT_ACTOR_NORM, "|W_a|"),
            (e::PLOT_TRACKING_ERROR, "|p − p_r| (m)"),
            (e::PLOT_REPAIR_MS, "new path (ms)"),
        ] {
            self.put_static(path, &rerun::SeriesLines::new().with_names([name]));
        }
    }

    fn log_trail(&mut self, t: f64) {
        self.trail_dirty = false;
        self.trail_logged_s = t;
        if self.trail.len() < 2 {
            return;
        }
        self.at(t);
        self.put(
            e::TRAIL,
            &rerun::LineStrips3D::new([self.trail.clone()])
                .with_colors([rerun::Color::from_rgb(255, 120, 0)])
                .with_radii([0.008]),
        );
    }

    fn event(&mut self, t: f64, level: Level, text: &str) {
        self.at(t);
        self.put(e::EVENTS, &rerun::TextLog::new(text).with_level(level.rerun()));
    }

    fn at(&self, t: f64) {
        // The vehicle's clock starts at 0; a script line's elapsed time
        // rounded to its printed 0.01 s can land a few ms before it.
        if t.is_finite() {
            self.rec.set_duration_secs(e::TIMELINE, t.max(0.0));
        }
    }

    fn put<A: AsComponents + ?Sized>(&mut self, path: impl Into<EntityPath>, what: &A) {
        let result = self.rec.log(path, what);
        self.check(result);
    }

    fn put_static<A: AsComponents + ?Sized>(&mut self, path: impl Into<EntityPath>, what: &A) {
        let result = self.rec.log_static(path, what);
        self.check(result);
    }

    fn check(&mut self, result: rerun::RecordingStreamResult<()>) {
        if let Err(err) = result {
            self.log_errors += 1;
            if self.log_errors == 1 {
                tracing::warn!(error = %err, "a Rerun log call failed (logged once)");
            } else {
                tracing::debug!(error = %err, "a Rerun log call failed");
            }
        }
    }
}

#[cfg(test)]
mod tests;
