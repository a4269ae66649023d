//! The obstacle map the planner plans against: static obstacles from the
//! map file, operator edits (`map/edit`), tracked obstacles (`map/tracked`)
//! and the inflation: vehicle radius + the planner's clearance floor + a
//! kinodynamic margin that follows the largest measured deviation of the
//! flown path from its planned edge (RRT-Q^X's augmentation) up to a
//! maximum, past which the vehicle is slowed instead. Nothing is inflated
//! past the goal (`planner/goal_cap.rs`, the planner's own rule): a goal
//! checked with a 5 cm margin under a ceiling keeps 5 cm from the ceiling
//! only, and the vehicle is slowed near the ceiling, not on the whole leg.
//!
//! Pure: every change comes in as a call with its time and goes out as a
//! list of [`MapEvent`]s for the planner.

mod params;

pub use params::MapParams;

use crate::planner::goal_cap::{face_clearances, faces_clear, max_inflation_for_goal, FaceCaps};
use crate::planner::obstacles::escape_requirement;
use crate::planner::PlannerConfig;
use rrtqx_common::geometry::{Arena, Collider, Obstacle, Vec3};
use rrtqx_common::map_edit::{self, Held};
use rrtqx_common::msg::{MapEdit, MapSnapshot, TrackedObstacles};
use std::collections::BTreeMap;

/// A change the planner must apply (as RRTˣ obstacle events).
#[derive(Clone, Debug, PartialEq)]
pub enum MapEvent {
    /// Add this obstacle, or replace the one with its id.
    Upsert(Obstacle),
    Remove(String),
    /// The kinodynamic margin (m) on top of vehicle radius + clearance floor.
    SetMargin(f64),
}

/// Where an obstacle came from: the source decides who may change it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Source {
    Static,
    Operator,
    Tracked,
}

#[derive(Clone, Debug)]
struct Entry {
    obstacle: Obstacle,
    source: Source,
    last_seen_s: f64,
    /// The obstacle as last handed to the planner (a tracked one is re-sent
    /// only when it moved enough).
    planned: Obstacle,
    /// The volume the planner plans against for `planned` (swept when it
    /// moves), kept so that checks at every state build none.
    collider: Collider,
    /// The most `planned` is inflated by for the goal (∞ without one).
    max_inflation_m: f64,
}

/// What [`ObstacleMap::set_goal`] replaces: the goal (whose caps apply) and
/// the margin its path allowed once a larger one took the path away.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GoalLimit {
    goal_world: Option<Vec3>,
    by_path_m: Option<f64>,
}

/// The map.
#[derive(Clone, Debug)]
pub struct ObstacleMap {
    params: MapParams,
    arena: Arena,
    vehicle_radius_m: f64,
    /// The planner's clearance floor beyond the vehicle radius (m) ...
    min_clearance_m: f64,
    /// ... and the horizon over which it sweeps moving obstacles (s).
    sweep_horizon_s: f64,
    margin_m: f64,
    max_deviation_m: f64,
    /// The goal the planner plans to: nothing is inflated past it.
    goal_world: Option<Vec3>,
    /// The most each arena face is inflated by for that goal.
    faces: FaceCaps,
    /// For this goal, the margin the planner last had a path with, once a
    /// larger one took the path away ([`ObstacleMap::limit_margin`]).
    goal_margin_limit_m: Option<f64>,
    entries: BTreeMap<String, Entry>,
}

impl ObstacleMap {
    /// The map of the planner configured by `planner` (its clearance floor
    /// and sweep horizon): goals, landing spots and legs are checked against
    /// the volumes the planner plans against.
    pub fn new(
        params: MapParams,
        arena: Arena,
        vehicle_radius_m: f64,
        planner: &PlannerConfig,
        obstacles: &[Obstacle],
    ) -> Self {
        let mut map = ObstacleMap {
            margin_m: params.initial_margin_m,
            params,
            arena,
            vehicle_radius_m,
            min_clearance_m: planner.min_clearance_m,
            sweep_horizon_s: planner.sweep_horizon_s,
            max_deviation_m: 0.0,
            goal_world: None,
            faces: FaceCaps::NONE,
            goal_margin_limit_m: None,
            entries: BTreeMap::new(),
        };
        for o in obstacles {
            let source = if o.is_moving() { Source::Tracked } else { Source::Static };
            map.insert(o.clone(), source, 0.0);
        }
        map
    }

    pub fn arena(&self) -> Arena {
        self.arena
    }
    pub fn vehicle_radius_m(&self) -> f64 {
        self.vehicle_radius_m
    }
    pub fn margin_m(&self) -> f64 {
        self.margin_m
    }
    /// Vehicle radius + clearance floor + kinodynamic margin.
    pub fn inflation_m(&self) -> f64 {
        self.vehicle_radius_m + self.min_clearance_m + self.margin_m
    }
    pub fn max_deviation_m(&self) -> f64 {
        self.max_deviation_m
    }

    /// The obstacles as the planner must see them.
    pub fn planner_obstacles(&self) -> Vec<Obstacle> {
        self.entries.values().map(|e| e.planned.clone()).collect()
    }

    fn insert(&mut self, o: Obstacle, source: Source, t: f64) -> MapEvent {
        let (collider, max_inflation_m) = self.planned_volume(&o);
        let e = Entry {
            obstacle: o.clone(),
            source,
            last_seen_s: t,
            planned: o.clone(),
            collider,
            max_inflation_m,
        };
        self.entries.insert(o.id.clone(), e);
        MapEvent::Upsert(o)
    }

    /// What the planner plans against for `planned` (swept when it moves)
    /// and the cap the goal sets on its inflation (the planner's rule).
    fn planned_volume(&self, planned: &Obstacle) -> (Collider, f64) {
        let collider = planned.swept_collider(self.sweep_horizon_s);
        let cap = self.max_inflation_of(planned, &collider);
        (collider, cap)
    }

    fn max_inflation_of(&self, planned: &Obstacle, collider: &Collider) -> f64 {
        self.goal_world.map_or(f64::INFINITY, |g| {
            max_inflation_for_goal(planned, collider, &g, self.floor_m())
        })
    }

    /// Each entry's planned collider and what `inflation` comes to for it,
    /// `capped` for the goal or not.
    fn inflated(
        &self,
        inflation: f64,
        capped: bool,
    ) -> impl Iterator<Item = (&Collider, f64)> + '_ {
        self.entries.values().map(move |e| {
            let cap = if capped { e.max_inflation_m } else { f64::INFINITY };
            (&e.collider, inflation.min(cap))
        })
    }

    /// Is `p_world` inside the arena and clear of every inflated obstacle
    /// (as the planner inflates them for the goal)?
    pub fn check_point(&self, p_world: &Vec3) -> Result<(), PointProblem> {
        self.check_point_with(p_world, self.inflation_m(), true)
    }

    /// Is `p_world` a valid goal? It must be clear with the initial margin
    /// ([`Self::goal_inflation_m`]), uncapped: what is near it then keeps
    /// at least that once [`Self::set_goal`] caps it for the flight there.
    pub fn check_goal(&self, p_world: &Vec3) -> Result<(), PointProblem> {
        self.check_point_with(p_world, self.goal_inflation_m(), false)
    }

    /// The inflation a goal is checked with: vehicle radius + clearance
    /// floor + the initial margin.
    pub fn goal_inflation_m(&self) -> f64 {
        self.floor_m() + self.params.initial_margin_m
    }

    /// `inflation` from the arena faces and every obstacle, `capped` for
    /// the goal or not.
    fn check_point_with(
        &self,
        p_world: &Vec3,
        inflation: f64,
        capped: bool,
    ) -> Result<(), PointProblem> {
        let faces = if capped { self.faces } else { FaceCaps::NONE };
        if !faces.contains(&self.arena, p_world, inflation) {
            return Err(PointProblem::OutsideArena);
        }
        match self.obstacle_within(p_world, inflation, capped) {
            Some(id) => Err(PointProblem::InObstacle(id.to_string())),
            None => Ok(()),
        }
    }

    /// The id of an obstacle whose inflated shape (capped for the goal)
    /// holds `p_world`.
    pub fn inflated_obstacle_at(&self, p_world: &Vec3) -> Option<&str> {
        self.obstacle_within(p_world, self.inflation_m(), true)
    }

    fn obstacle_within(&self, p_world: &Vec3, inflation: f64, capped: bool) -> Option<&str> {
        self.entries
            .values()
            .find(|e| {
                let inflation = if capped { inflation.min(e.max_inflation_m) } else { inflation };
                e.collider.point_distance(p_world) <= inflation
            })
            .map(|e| e.obstacle.id.as_str())
    }

    /// An operator edit. Static and tracked obstacles are not the operator's
    /// to change: editing one is refused with the reason.
    pub fn apply_edit(&mut self, edit: &MapEdit, t: f64) -> Result<Vec<MapEvent>, String> {
        self.edit(edit, t)
    }

    fn edit(&mut self, edit: &MapEdit, t: f64) -> Result<Vec<MapEvent>, String> {
        let held = |id: &str| match self.entries.get(id) {
            None => Held::Nothing,
            Some(e) if e.source == Source::Tracked => Held::Tracked,
            Some(_) => Held::Editable,
        };
        if let Some(why) = map_edit::refusal(edit, &self.arena, &held) {
            return Err(why);
        }
        match edit {
            MapEdit::Upsert(o) => {
                // Moving a static obstacle keeps it static (clear leaves it).
                let source = self.entries.get(&o.id).map_or(Source::Operator, |e| e.source);
                Ok(vec![self.insert(o.clone(), source, t)])
            }
            MapEdit::Remove { id } => {
                self.entries.remove(id);
                Ok(vec![MapEvent::Remove(id.clone())])
            }
            MapEdit::Clear => {
                let ids: Vec<String> = self
                    .entries
                    .iter()
                    .filter(|(_, e)| e.source == Source::Operator)
                    .map(|(id, _)| id.clone())
                    .collect();
                Ok(ids
                    .into_iter()
                    .map(|id| {
                        self.entries.remove(&id);
                        MapEvent::Remove(id)
                    })
                    .collect())
            }
            MapEdit::Snapshot(all) => {
                let mut events = self.edit(&MapEdit::Clear, t)?;
                for o in all {
                    events.extend(self.edit(&MapEdit::Upsert(o.clone()), t)?);
                }
                Ok(events)
            }
        }
    }

    /// Tracked obstacles sensed at `tracked.stamp_s`, applied at `t` (the
    /// vehicle's clock): each is first carried forward at its measured
    /// velocity to where it is at `t`, so a message that came late (Zenoh
    /// behind a MAVLink state stream, a loaded machine) is planned against
    /// where the obstacle is, not where it was. The carry is at most the
    /// tracked timeout (a sensor on another clock must not fling an
    /// obstacle metres off); one stamped after `t` is not moved back.
    /// Moved ones become events when they moved more than the threshold
    /// since they were last handed over.
    pub fn on_tracked(&mut self, tracked: &TrackedObstacles, t: f64) -> Vec<MapEvent> {
        let age_s = (t - tracked.stamp_s).clamp(0.0, self.params.tracked_timeout_s);
        let mut events = Vec::new();
        for o in &tracked.obstacles {
            let o = &o.advanced_by(age_s);
            match self.entries.get_mut(&o.id) {
                Some(e) if e.source != Source::Tracked => {
                    // An id collision with a static/operator obstacle: keep ours.
                    continue;
                }
                Some(e) => {
                    e.last_seen_s = t;
                    let moved = (o.center_world() - e.planned.center_world()).norm();
                    let speed_change = (o.velocity_world() - e.obstacle.velocity_world()).norm();
                    e.obstacle = o.clone();
                    if moved > self.params.move_threshold_m || speed_change > 0.1 {
                        events.push(MapEvent::Upsert(o.clone()));
                        let (collider, cap) = self.planned_volume(o);
                        if let Some(e) = self.entries.get_mut(&o.id) {
                            e.planned = o.clone();
                            (e.collider, e.max_inflation_m) = (collider, cap);
                        }
                    }
                }
                None => events.push(self.insert(o.clone(), Source::Tracked, t)),
            }
        }
        events
    }

    /// Tracked obstacles not seen for the timeout are dropped.
    pub fn expire_tracked(&mut self, t: f64) -> Vec<MapEvent> {
        let timeout = self.params.tracked_timeout_s;
        let stale: Vec<String> = self
            .entries
            .iter()
            .filter(|(_, e)| {
                e.source == Source::Tracked && t - e.last_seen_s > timeout && e.last_seen_s > 0.0
            })
            .map(|(id, _)| id.clone())
            .collect();
        stale
            .into_iter()
            .map(|id| {
                self.entries.remove(&id);
                MapEvent::Remove(id)
            })
            .collect()
    }

    /// The vehicle flew `deviation_m` off the planned edge it tracks: the
    /// margin follows the largest deviation seen plus the headroom (up to
    /// [`Self::margin_limit_m`]). A deviation that comes within the
    /// headroom of the margin raises it, to the deviation plus the
    /// headroom rounded up to the next multiple of the step: a deviation
    /// just past the margin used to be covered only from then on (5.5 cm
    /// past a 5 cm margin passed a box at 4.5 cm; 5.3–5.9 cm, with the
    /// margin grown only past them, 4.1–4.7 cm), and the planner still
    /// hears of it at most once per step.
    pub fn observe_deviation(&mut self, deviation_m: f64) -> Option<MapEvent> {
        if !deviation_m.is_finite() {
            return None;
        }
        self.max_deviation_m = self.max_deviation_m.max(deviation_m);
        let wanted = self.wanted_margin_m();
        (wanted > self.margin_m).then(|| {
            self.margin_m = wanted;
            MapEvent::SetMargin(wanted)
        })
    }

    /// The planner is to plan to `goal_world` (its tree is built with the
    /// margin as it is then): this goal's caps replace the last one's, and
    /// a limit the last goal's path set ([`Self::limit_margin`]) is lifted,
    /// so the margin follows the measured deviation up to `max_margin_m`
    /// at once. Returns the goal and limit before, for
    /// [`Self::restore_goal`] when the goto is refused. The planner work brings its tree to the map's
    /// margin at its next slice, so no event is needed.
    pub fn set_goal(&mut self, goal_world: Option<Vec3>) -> GoalLimit {
        let before = GoalLimit { goal_world: self.goal_world, by_path_m: self.goal_margin_limit_m };
        self.restore_goal(GoalLimit { goal_world, by_path_m: None });
        before
    }

    /// Put back what limited the margin before [`Self::set_goal`]: the goal
    /// and the margin its path allowed ([`Self::limit_margin`]).
    pub fn restore_goal(&mut self, limit: GoalLimit) {
        self.goal_world = limit.goal_world;
        self.goal_margin_limit_m = limit.by_path_m;
        self.refresh_goal_caps();
        self.margin_m = self.wanted_margin_m();
    }

    /// The caps of the goal on the arena faces and every obstacle.
    fn refresh_goal_caps(&mut self) {
        self.faces = self
            .goal_world
            .map_or(FaceCaps::NONE, |g| FaceCaps::for_goal(&self.arena, &g, self.floor_m()));
        let caps: Vec<f64> =
            self.entries.values().map(|e| self.max_inflation_of(&e.planned, &e.collider)).collect();
        for (e, cap) in self.entries.values_mut().zip(caps) {
            e.max_inflation_m = cap;
        }
    }

    /// The planner lost its path to `goal_world` when the margin grew past
    /// `margin_m`, the one it last had a path with (a corridor narrower
    /// than the grown inflation): for the rest of this goal the margin
    /// stays at most that and the vehicle flies slower instead of holding
    /// "blocked" for good. Returns whether the margin fell; nothing changes
    /// when `goal_world` is no longer the goal.
    pub fn limit_margin(&mut self, goal_world: &Vec3, margin_m: f64) -> bool {
        if self.goal_world != Some(*goal_world) {
            return false;
        }
        self.goal_margin_limit_m = Some(margin_m);
        let before = self.margin_m;
        self.margin_m = self.wanted_margin_m();
        self.margin_m < before
    }

    /// The goal the margin is limited by.
    pub fn goal_world(&self) -> Option<Vec3> {
        self.goal_world
    }

    /// The largest margin to fly with: `max_margin_m`, or less where a
    /// larger one took the path to the goal away ([`Self::limit_margin`]);
    /// never below the initial margin. (What is near the goal keeps less:
    /// the caps, and [`Self::speed_scale_at`].)
    pub fn margin_limit_m(&self) -> f64 {
        let by_path = self.goal_margin_limit_m.unwrap_or(f64::INFINITY);
        self.params.max_margin_m.min(by_path).max(self.params.initial_margin_m)
    }

    /// The largest deviation seen plus the headroom, rounded up to the
    /// margin's step, within the initial margin and the limit.
    fn wanted_margin_m(&self) -> f64 {
        let step = self.params.margin_step_m;
        let wanted = self.max_deviation_m + self.params.margin_headroom_m;
        let rounded = if step > 0.0 { (wanted / step - 1e-9).ceil() * step } else { wanted };
        rounded.min(self.margin_limit_m()).max(self.params.initial_margin_m)
    }

    /// The fraction of the configured speed to fly at from `p_world`: 1
    /// while the margin kept there covers the largest measured deviation
    /// and the headroom; past it margin / (deviation + headroom), down to
    /// `min_speed_scale`, which brings a deviation proportional to the
    /// speed under the margin with margin × headroom / (deviation +
    /// headroom) to spare. The margin kept is the margin's limit, and
    /// within `slow_zone_m` of where a deviation could reach an arena face
    /// or obstacle the goal caps lower, that capped margin. (Counting a
    /// deviation flown slowed as what it would be at full speed, so that a
    /// slow-down that fell short slows further, was tried: deviations that
    /// do not shrink with speed then ratcheted the forest's flight down
    /// until it timed out.)
    pub fn speed_scale_at(&self, p_world: &Vec3) -> f64 {
        let needed = self.max_deviation_m + self.params.margin_headroom_m;
        let floor = self.floor_m();
        let mut kept = self.margin_limit_m();
        let mut near = |capped_inflation: f64, distance: f64| {
            let capped = capped_inflation - floor;
            if capped < needed && distance < floor + capped + needed + self.params.slow_zone_m {
                kept = kept.min(capped);
            }
        };
        let (faces, clearances) =
            (self.faces.inflations(f64::INFINITY), face_clearances(&self.arena, p_world));
        for (cap, clearance) in faces.iter().flatten().zip(clearances.iter().flatten()) {
            near(*cap, *clearance);
        }
        for e in self.entries.values().filter(|e| e.max_inflation_m - floor < needed) {
            near(e.max_inflation_m, e.collider.point_distance(p_world));
        }
        if needed <= kept {
            1.0
        } else {
            (kept.max(0.0) / needed).max(self.params.min_speed_scale)
        }
    }

    pub fn snapshot(&self, t: f64) -> MapSnapshot {
        let (mut obstacles, mut tracked) = (Vec::new(), Vec::new());
        for e in self.entries.values() {
            if e.source == Source::Tracked {
                tracked.push(e.obstacle.clone());
            } else {
                obstacles.push(e.obstacle.clone());
            }
        }
        MapSnapshot {
            stamp_s: t,
            arena: self.arena,
            vehicle_radius_m: self.vehicle_radius_m,
            inflation_m: self.inflation_m(),
            obstacles,
            tracked,
        }
    }
}

impl ObstacleMap {
    /// Vehicle radius + clearance floor: the least clearance a planned leg
    /// may keep.
    pub fn floor_m(&self) -> f64 {
        self.vehicle_radius_m + self.min_clearance_m
    }

    /// May the vehicle fly straight from `from_world` (where it is, perhaps
    /// inside the margin) to `to_world`? The planner's rule for the robot's
    /// own edge ([`escape_requirement`]) against every obstacle as planned
    /// and the arena faces.
    pub fn escape_free(&self, from_world: &Vec3, to_world: &Vec3) -> bool {
        let (inflation, floor) = (self.inflation_m(), self.floor_m());
        let faces = self.faces.escape_requirements(&self.arena, from_world, inflation, floor);
        faces_clear(&self.arena, from_world, &faces)
            && faces_clear(&self.arena, to_world, &faces)
            && self.inflated(inflation, true).all(|(c, inflation)| {
                let required = escape_requirement(c.point_distance(from_world), inflation, floor);
                c.segment_distance(from_world, to_world) >= required
            })
    }

    /// Can the vehicle descend from `p_world` straight down to `ground_z`
    /// with `extra` metres more than the inflation (capped for the goal it
    /// is at) to every obstacle?
    pub fn column_free(&self, p_world: &Vec3, ground_z: f64, extra: f64) -> bool {
        let foot = Vec3::new(p_world.x, p_world.y, ground_z);
        self.inflated(self.inflation_m(), true)
            .all(|(c, inflation)| c.segment_distance(p_world, &foot) > inflation + extra)
    }

    /// The free point nearest `p_world` (on a grid of about 0.5 m over the
    /// arena) whose column down to `ground_z` is free with `extra` metres to
    /// spare: where to land when the column below the vehicle is blocked.
    pub fn nearest_landing_spot(&self, p_world: &Vec3, ground_z: f64, extra: f64) -> Option<Vec3> {
        let inflation = self.inflation_m();
        let lo = self.arena.min_world().add_scalar(inflation + extra);
        let hi = self.arena.max_world().add_scalar(-(inflation + extra));
        if (0..3).any(|i| lo[i] > hi[i]) {
            return None;
        }
        // At most about 60 000 candidates, whatever the arena's size.
        let span = hi - lo;
        let volume = span.x.max(0.1) * span.y.max(0.1) * span.z.max(0.1);
        let step = (volume / 60_000.0).cbrt().max(0.5);
        let count = |i: usize| (span[i] / step).floor() as usize + 1;
        let mut candidates = Vec::with_capacity(count(0) * count(1) * count(2));
        for i in 0..count(0) {
            for j in 0..count(1) {
                for k in 0..count(2) {
                    let c = lo + Vec3::new(i as f64, j as f64, k as f64) * step;
                    if c.z > ground_z {
                        candidates.push(c);
                    }
                }
            }
        }
        candidates
            .sort_by(|a, b| (a - p_world).norm_squared().total_cmp(&(b - p_world).norm_squared()));
        // Uncapped: the spot is the next goal, not this one.
        let colliders: Vec<_> = self.inflated(inflation, false).collect();
        candidates.into_iter().find(|c| {
            let foot = Vec3::new(c.x, c.y, ground_z);
            colliders.iter().all(|(o, inflation)| {
                let clear = inflation + extra;
                o.point_distance(c) > clear && o.segment_distance(c, &foot) > clear
            })
        })
    }
}

/// Why a point is not a valid goal.
#[derive(Clone, Debug, PartialEq)]
pub enum PointProblem {
    OutsideArena,
    InObstacle(String),
}

pub use rrtqx_common::geometry::point_segment_distance;

#[cfg(test)]
mod tests;
