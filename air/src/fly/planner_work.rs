//! The planner's work, driven by its caller: one RRTˣ tree per goal for the
//! whole flight. It grows and rewires between events, applies map events as
//! RRTˣ obstacle events, follows the vehicle, and hands the navigator a new
//! path only when the one it flies is blocked, there was none, or the new one
//! is clearly shorter ([`rrtqx_air::replan`]) — never on every rewire, so the
//! vehicle neither dithers between near-equal routes nor has its tracker
//! reset needlessly.
//!
//! Two drivers share it: the planner thread in real time (wall-clock
//! budgets, [`Pacing::Wall`]) and, in lockstep, the control thread between
//! two vehicle states (counted samples, [`Pacing::Counted`]), which makes a
//! run's decisions independent of the machine's speed. Time is always the
//! vehicle's clock, passed in as `now_s`.

use rrtqx_air::config::PlannerParams;
use rrtqx_air::mapping::{MapEvent, ObstacleMap};
use rrtqx_air::planner::{FocusOutcome, PlannedPath, Rrtx, StepProgress};
use rrtqx_air::replan::{decide, Switch};
use rrtqx_air::tree_view::TreeView;
use rrtqx_common::geometry::Vec3;
use rrtqx_common::msg::TreeUpdate;
use std::sync::mpsc::SyncSender;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// A path for the navigator: waypoints (robot first) and length.
pub type PathReply = Result<(Vec<Vec3>, f64), String>;

/// A goal's path is answered "blocked" after this long without one (s,
/// vehicle clock): growth may find a way round first.
const BLOCKED_AFTER_S: f64 = 0.1;

pub enum PlannerMsg {
    /// Plan a new tree; the reply comes within the goal budget.
    NewGoal {
        start: Vec3,
        goal: Vec3,
        reply: SyncSender<PathReply>,
    },
    Event(MapEvent),
    Robot(Vec3),
    /// The vehicle could not fly to the path's start from here: move the
    /// robot here and hand over the path from here (or "blocked").
    ReplanFrom(Vec3),
    /// Navigation ended: drop the tree.
    Stop,
    /// A viewer asks for the whole (decimated) tree now.
    TreeRequest {
        reply: SyncSender<TreeUpdate>,
    },
}

/// What the planner reports.
pub trait PlannerSink: Send {
    /// The path changed (`None`: no path), stamped `now_s`: `replan_ms` on
    /// the vehicle's clock since the event, `compute_us` of planner work.
    fn path_changed(&self, change: PathChange<'_>);
    /// A new goal's first path, answered to the goto (the navigator takes
    /// it from the answer): for the viewers only.
    fn first_path(&self, change: PathChange<'_>);
    /// The viewer's tree: a delta, or a full snapshot after a new goal.
    fn tree(&self, update: TreeUpdate);
}

/// A path handed to the navigator, and what it cost to find.
pub struct PathChange<'a> {
    pub path: Option<&'a PlannedPath>,
    pub goal: Vec3,
    pub nodes: usize,
    pub now_s: f64,
    pub replan_ms: f64,
    pub compute_us: f64,
}

/// How work is bounded.
#[derive(Clone, Copy, Debug)]
pub enum Pacing {
    /// Real time: wall-clock budgets (`goal_budget_ms`, `step_budget_ms`).
    Wall,
    /// Lockstep: counted samples (`lockstep_*` parameters).
    Counted,
}

struct Tree {
    rrtx: Rrtx,
    goal: Vec3,
    /// The path the navigator flies (last reported), robot first.
    flown: Option<Vec<Vec3>>,
    /// Since a map event (vehicle clock), with the compute spent on it.
    dirty: Option<(f64, Duration)>,
    /// The kinodynamic margin the tree last had a path with.
    margin_with_path: f64,
}

pub struct PlannerWork<S: PlannerSink> {
    params: PlannerParams,
    pacing: Pacing,
    map: Arc<Mutex<ObstacleMap>>,
    sink: S,
    tree: Option<Tree>,
    view: TreeView,
    tree_period_s: f64,
    last_tree_s: f64,
}

impl<S: PlannerSink> PlannerWork<S> {
    pub fn new(
        params: PlannerParams,
        pacing: Pacing,
        tree_hz: f64,
        map: Arc<Mutex<ObstacleMap>>,
        sink: S,
    ) -> Self {
        let stride = (params.max_nodes / params.tree_snapshot_edges.max(1)).max(1);
        PlannerWork {
            params,
            pacing,
            map,
            sink,
            tree: None,
            view: TreeView::new(u32::try_from(stride).unwrap_or(u32::MAX)),
            tree_period_s: 1.0 / tree_hz,
            last_tree_s: f64::NEG_INFINITY,
        }
    }

    /// Is there work without a message (growth or a pending repair)?
    pub fn busy(&self) -> bool {
        self.tree.as_ref().is_some_and(|t| {
            t.rrtx.node_count() < self.params.max_nodes || t.dirty.is_some() || t.rrtx.can_seek()
        })
    }

    /// Take one message. `true`: drain further messages before working
    /// (every queued event is applied before a repair).
    pub fn handle(&mut self, msg: PlannerMsg, now_s: f64) -> bool {
        match msg {
            PlannerMsg::NewGoal { start, goal, reply } => {
                let began = Instant::now();
                let (new_tree, answer) = self.plan_new(start, goal);
                if let Some(t) = new_tree {
                    self.sink.first_path(PathChange {
                        path: t.rrtx.path().as_ref(),
                        goal,
                        nodes: t.rrtx.node_count(),
                        now_s,
                        replan_ms: 0.0,
                        compute_us: began.elapsed().as_secs_f64() * 1e6,
                    });
                    self.tree = Some(t);
                    self.view.reset();
                }
                let _ = reply.send(answer);
                true
            }
            PlannerMsg::Event(ev) => {
                if let Some(t) = self.tree.as_mut() {
                    apply(t, ev);
                    t.dirty.get_or_insert((now_s, Duration::ZERO));
                }
                true
            }
            PlannerMsg::Robot(p) => {
                // Robot updates come every 40 ms and must not starve growth,
                // repairs and the tree snapshots: work follows. A new target
                // (the vehicle's own edge blocked from where it now is, or
                // the target reached) goes to `decide` like a repair: before,
                // a vehicle that drifted until the straight line to its
                // target cut a box's corner flew that line on, to 4.2 cm.
                if let Some(t) = self.tree.as_mut() {
                    let target = t.rrtx.robot_node();
                    t.rrtx.update_robot(p);
                    if t.rrtx.robot_node() != target {
                        t.dirty.get_or_insert((now_s, Duration::ZERO));
                    }
                }
                false
            }
            PlannerMsg::ReplanFrom(p) => {
                if let Some(t) = self.tree.as_mut() {
                    t.rrtx.update_robot(p);
                    t.flown = None;
                    t.dirty.get_or_insert((now_s, Duration::ZERO));
                }
                true
            }
            PlannerMsg::Stop => {
                self.tree = None;
                self.view.reset();
                true
            }
            PlannerMsg::TreeRequest { reply } => {
                let whole = match &self.tree {
                    Some(t) => {
                        self.view.snapshot(now_s, t.rrtx.node_count(), t.rrtx.tree_edges_with_ids())
                    }
                    None => empty_tree(now_s),
                };
                let _ = reply.send(whole);
                true
            }
        }
    }

    /// One slice of work: repair first when the map changed, and hand a
    /// repaired path over at once; then settle what the repair left queued
    /// (the focused repair leaves the orphans behind the robot's path),
    /// growth (until `deadline` in real time, a fixed sample count in
    /// lockstep), and the viewer's tree when due.
    pub fn work(&mut self, now_s: f64, deadline: Instant) {
        let began = Instant::now();
        let max_nodes = self.params.max_nodes;
        let Some(t) = self.tree.as_mut() else { return };
        // The tree plans with the map's margin: whatever changed it (a
        // growth, a goto refused) reaches the tree here, if its event has
        // not already — but not a new goal's, while this tree's goal waits
        // for its successor.
        let margin = {
            let map = self.map.lock().unwrap_or_else(|p| p.into_inner());
            map.goal_world().is_none_or(|g| g == t.goal).then(|| map.margin_m())
        };
        if let Some(margin) = margin.filter(|&m| m != t.rrtx.margin()) {
            apply(t, MapEvent::SetMargin(margin));
            t.dirty.get_or_insert((now_s, Duration::ZERO));
        }
        let repaired = t.dirty.is_some();
        if repaired && t.rrtx.has_path() {
            self.hand_over(now_s, began);
        }
        let Some(t) = self.tree.as_mut() else { return };
        if repaired {
            // The rest of the repair: every node ε-consistent again. A
            // path handed over from the focused search (on a tree that was
            // not settled it may be a little longer than the settled one's)
            // is weighed against the settled path below, as any rewire is.
            t.rrtx.settle();
            if t.dirty.is_none()
                && t.rrtx.last_focus().is_some_and(|f| f.outcome == FocusOutcome::Found)
            {
                t.dirty = Some((now_s, Duration::ZERO));
            }
        }
        if t.rrtx.node_count() < max_nodes {
            match self.pacing {
                Pacing::Wall => {
                    t.rrtx.step(|p: &StepProgress| {
                        p.nodes >= max_nodes || Instant::now() >= deadline
                    });
                }
                Pacing::Counted => {
                    let n = self.params.lockstep_iterations_per_state;
                    t.rrtx.step(|p: &StepProgress| p.nodes >= max_nodes || p.iterations >= n);
                }
            }
        } else if t.rrtx.can_seek() {
            // Full and without a path: look for one with the seed trees.
            match self.pacing {
                Pacing::Wall => t.rrtx.seek(|_: &StepProgress| Instant::now() >= deadline),
                Pacing::Counted => {
                    let n = self.params.lockstep_iterations_per_state;
                    t.rrtx.seek(|p: &StepProgress| p.iterations >= n)
                }
            };
        }
        if t.dirty.is_none() && t.flown.is_none() && t.rrtx.has_path() {
            // Blocked until now, and growth found a way: hand it over.
            t.dirty = Some((now_s, Duration::ZERO));
        }
        if t.dirty.is_some() {
            self.hand_over(now_s, began);
        }
        let Some(t) = self.tree.as_mut() else { return };
        if t.rrtx.has_path() {
            t.margin_with_path = t.rrtx.margin();
        }
        if now_s - self.last_tree_s >= self.tree_period_s {
            self.last_tree_s = now_s;
            let n = t.rrtx.node_count();
            if let Some(update) = self.view.update(now_s, n, t.rrtx.tree_edges_with_ids()) {
                self.sink.tree(update);
            }
        }
    }

    /// After a map event (`dirty`): read the path, decide whether the
    /// navigator takes it, and report it; without one for
    /// [`BLOCKED_AFTER_S`], report "blocked" (and lower a margin that grew
    /// since the last path).
    fn hand_over(&mut self, now_s: f64, began: Instant) {
        let Some(t) = self.tree.as_mut() else { return };
        let Some((since_s, spent)) = t.dirty else { return };
        let spent = spent + began.elapsed();
        let path = t.rrtx.path();
        let rrtx = &t.rrtx;
        let decision = decide(
            t.flown.as_deref(),
            &rrtx.robot_world(),
            path.as_ref().map(|p| (p.waypoints.as_slice(), p.cost)),
            self.params.switch_improvement,
            |a, b| {
                if *a == rrtx.robot_world() {
                    rrtx.is_robot_edge_free(b)
                } else {
                    rrtx.is_segment_free(a, b)
                }
            },
        );
        tracing::debug!(
            has_path = path.is_some(),
            ?decision,
            nodes = rrtx.node_count(),
            "repaired"
        );
        // A path: act now. No path: keep repairing for a while before
        // saying "blocked" (growth may find a way round).
        let lost = path.is_none();
        if path.is_some() || now_s - since_s > BLOCKED_AFTER_S {
            if decision != Switch::Keep {
                self.sink.path_changed(PathChange {
                    path: path.as_ref(),
                    goal: t.goal,
                    nodes: t.rrtx.node_count(),
                    now_s,
                    replan_ms: (now_s - since_s) * 1e3,
                    compute_us: spent.as_secs_f64() * 1e6,
                });
                t.flown = path.map(|p| p.waypoints);
            }
            t.dirty = None;
            if lost && t.rrtx.margin() > t.margin_with_path {
                // The margin grew since the last path and walled it off:
                // back to the margin that had one, and slower.
                let lowered = {
                    let mut map = self.map.lock().unwrap_or_else(|p| p.into_inner());
                    map.limit_margin(&t.goal, t.margin_with_path).then(|| map.margin_m())
                };
                if let Some(m) = lowered {
                    tracing::info!(
                        margin_m = m,
                        "no path since the margin grew: lowered for this goal"
                    );
                    apply(t, MapEvent::SetMargin(m));
                    t.dirty = Some((now_s, Duration::ZERO));
                }
            }
        } else {
            t.dirty = Some((since_s, spent));
        }
    }

    fn plan_new(&self, start: Vec3, goal: Vec3) -> (Option<Tree>, PathReply) {
        let params = &self.params;
        let (arena, obstacles, radius, margin) = {
            let m = self.map.lock().unwrap_or_else(|p| p.into_inner());
            (m.arena(), m.planner_obstacles(), m.vehicle_radius_m(), m.margin_m())
        };
        let mut rrtx = match Rrtx::new(
            params.rrtx.clone(),
            arena,
            &obstacles,
            radius,
            start,
            goal,
            params.seed,
        ) {
            Ok(r) => r,
            Err(e) => return (None, Err(e.to_string())),
        };
        if let Err(e) = rrtx.set_margin(margin) {
            return (None, Err(e.to_string()));
        }
        let budget = match self.pacing {
            Pacing::Wall => grow_for_wall(&mut rrtx, params.goal_budget_ms),
            Pacing::Counted => grow_counted(&mut rrtx, params),
        };
        match rrtx.path() {
            Some(path) => {
                let answer = Ok((path.waypoints.clone(), path.cost));
                let flown = Some(path.waypoints.clone());
                let margin_with_path = rrtx.margin();
                (Some(Tree { rrtx, goal, flown, dirty: None, margin_with_path }), answer)
            }
            None => (None, Err(format!("no path within {budget}"))),
        }
    }
}

/// Grow until a first path, then up to 200 ms more to improve it, all
/// within `budget_ms` of wall time. Says what the budget was.
fn grow_for_wall(rrtx: &mut Rrtx, budget_ms: f64) -> String {
    let deadline = Instant::now() + Duration::from_secs_f64(budget_ms / 1000.0);
    let mut improve_until: Option<Instant> = None;
    while Instant::now() < deadline {
        let until = improve_until.unwrap_or(deadline).min(deadline);
        rrtx.step(|p: &StepProgress| {
            Instant::now() >= until || (improve_until.is_none() && p.has_path)
        });
        if rrtx.has_path() && improve_until.is_none() {
            improve_until = Some(Instant::now() + Duration::from_millis(200));
        } else if improve_until.is_some_and(|t| Instant::now() >= t) {
            break;
        }
    }
    format!("{budget_ms:.0} ms")
}

/// Lockstep: grow until a first path or `lockstep_goal_iterations` samples,
/// then `lockstep_improve_iterations` more.
fn grow_counted(rrtx: &mut Rrtx, params: &PlannerParams) -> String {
    let first = params.lockstep_goal_iterations;
    rrtx.step(|p: &StepProgress| p.has_path || p.iterations >= first);
    if rrtx.has_path() {
        let more = params.lockstep_improve_iterations;
        rrtx.step(|p: &StepProgress| p.iterations >= more);
    }
    format!("{first} samples")
}

pub fn empty_tree(stamp_s: f64) -> TreeUpdate {
    TreeUpdate { stamp_s, nodes: 0, full: true, upserts: Vec::new(), removed: Vec::new() }
}

fn apply(t: &mut Tree, ev: MapEvent) {
    match ev {
        MapEvent::Upsert(o) => {
            // A new obstacle, or one moved, re-shaped or with a new velocity:
            // one repair either way (add_obstacle replaces by id).
            if let Err(e) = t.rrtx.add_obstacle(o.clone()) {
                tracing::warn!(id = %o.id, error = %e, "obstacle refused by the planner");
            }
        }
        MapEvent::Remove(id) => {
            t.rrtx.remove_obstacle(&id);
        }
        MapEvent::SetMargin(m) => {
            if let Err(e) = t.rrtx.set_margin(m) {
                tracing::warn!(error = %e, "kinodynamic margin refused by the planner");
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rrtqx_air::mapping::MapParams;
    use rrtqx_air::planner::PlannerConfig;
    use rrtqx_common::geometry::Arena;

    /// What the work handed over: (first path?, waypoints).
    type Handed = Arc<Mutex<Vec<(bool, Option<Vec<Vec3>>)>>>;

    struct Recorder(Handed);

    impl PlannerSink for Recorder {
        fn path_changed(&self, c: PathChange<'_>) {
            self.0.lock().unwrap().push((false, c.path.map(|p| p.waypoints.clone())));
        }
        fn first_path(&self, c: PathChange<'_>) {
            self.0.lock().unwrap().push((true, c.path.map(|p| p.waypoints.clone())));
        }
        fn tree(&self, _: TreeUpdate) {}
    }

    /// A tree at `max_nodes` that loses its path to a wall, with a gap left
    /// beside it, finds a way again with the seed trees (`seek`): with
    /// `connect` off it no longer grows and stays without a path.
    fn full_tree_after_a_wall(connect: bool) -> Vec<(bool, Option<Vec<Vec3>>)> {
        let arena = Arena { min: [0.0; 3], max: [10.0, 10.0, 3.0] };
        let rrtx = PlannerConfig { connect, ..PlannerConfig::default() };
        let map = ObstacleMap::new(Default::default(), arena, 0.2, &rrtx, &[]);
        let params = PlannerParams {
            max_nodes: 200,
            lockstep_improve_iterations: 0,
            rrtx,
            ..PlannerParams::default()
        };
        let handed: Handed = Arc::default();
        let mut work = PlannerWork::new(
            params,
            Pacing::Counted,
            2.0,
            Arc::new(Mutex::new(map)),
            Recorder(handed.clone()),
        );
        let (start, goal) = (Vec3::new(1.0, 1.0, 1.0), Vec3::new(9.0, 1.0, 1.0));
        let (tx, rx) = std::sync::mpsc::sync_channel(1);
        work.handle(PlannerMsg::NewGoal { start, goal, reply: tx }, 0.0);
        rx.recv().unwrap().expect("a first path");
        for i in 0..200 {
            work.work(0.01 * i as f64, Instant::now());
        }
        // Wall to wall and floor to ceiling at x = 5 but for y in [8.5, 10].
        let wall = rrtqx_common::geometry::Obstacle::new(
            "wall",
            rrtqx_common::geometry::Shape::Box { half_extents: [0.2, 4.25, 1.5] },
            Vec3::new(5.0, 4.25, 1.5),
        );
        work.handle(PlannerMsg::Event(MapEvent::Upsert(wall)), 2.0);
        for i in 0..200 {
            work.work(2.0 + 0.01 * i as f64, Instant::now());
        }
        let handed = handed.lock().unwrap().clone();
        handed
    }

    #[test]
    fn a_full_tree_that_lost_its_path_seeks_one_with_the_seed_trees() {
        let with = full_tree_after_a_wall(true);
        let last = with.last().unwrap().1.as_ref().expect("a path round the wall");
        assert!(last.iter().any(|p| p.y > 8.5), "{last:?}");
        let without = full_tree_after_a_wall(false);
        assert_eq!(without.last().unwrap().1, None, "{without:?}");
    }

    /// A margin grown past a slot's width takes the only path away: the
    /// work puts the margin back to the one that had a path, for this goal
    /// (the vehicle flies slower), and hands the path over again; without
    /// it the vehicle would hold "blocked" for good.
    #[test]
    fn a_margin_that_walled_the_path_off_is_lowered_for_the_goal() {
        let arena = Arena { min: [0.0; 3], max: [10.0, 10.0, 3.0] };
        let rrtx = PlannerConfig::default();
        let params = MapParams { max_margin_m: 0.3, ..MapParams::default() };
        // Wall to wall at x = 5 but for a slot 1 m tall under the ceiling:
        // open with inflation 0.30 (0.4 m to fly in), shut with 0.55.
        let wall = rrtqx_common::geometry::Obstacle::new(
            "wall",
            rrtqx_common::geometry::Shape::Box { half_extents: [0.2, 5.0, 1.0] },
            Vec3::new(5.0, 5.0, 1.0),
        );
        let map = Arc::new(Mutex::new(ObstacleMap::new(params, arena, 0.2, &rrtx, &[wall])));
        let handed: Handed = Arc::default();
        let planner = PlannerParams { max_nodes: 3_000, rrtx, ..PlannerParams::default() };
        let mut work =
            PlannerWork::new(planner, Pacing::Counted, 2.0, map.clone(), Recorder(handed.clone()));
        let (start, goal) = (Vec3::new(1.0, 5.0, 1.0), Vec3::new(9.0, 5.0, 1.0));
        map.lock().unwrap().set_goal(Some(goal));
        let (tx, rx) = std::sync::mpsc::sync_channel(1);
        work.handle(PlannerMsg::NewGoal { start, goal, reply: tx }, 0.0);
        rx.recv().unwrap().expect("a first path through the slot");
        let grown = map.lock().unwrap().observe_deviation(0.3).expect("the margin grows");
        work.handle(PlannerMsg::Event(grown), 1.0);
        for i in 0..100 {
            work.work(1.0 + 0.01 * i as f64, Instant::now());
        }
        let handed = handed.lock().unwrap().clone();
        let blocked = handed.iter().position(|(_, p)| p.is_none()).expect("the slot shut");
        let back = handed[blocked..].last().unwrap().1.as_ref().expect("a path again");
        assert!(back.iter().any(|p| p.z > 2.0), "through the slot: {back:?}");
        let m = map.lock().unwrap().margin_m();
        assert!((m - 0.05).abs() < 1e-12, "{m}");
        assert!(map.lock().unwrap().speed_scale_at(&start) < 1.0);
        assert_eq!(work.tree.as_ref().unwrap().rrtx.margin(), m, "the tree flies the map's margin");
        // A margin changed without an event (here the goal's limit lifted,
        // as when a refused goto puts back the goal before) reaches the
        // tree at the next slice.
        map.lock().unwrap().set_goal(None);
        let m = map.lock().unwrap().margin_m();
        assert!((m - 0.3).abs() < 1e-12, "no limit without a goal: {m}");
        work.work(3.0, Instant::now());
        assert_eq!(work.tree.as_ref().unwrap().rrtx.margin(), m);
    }

    /// A new robot target — here the target reached, so it moves on to its
    /// parent; in flight also the vehicle's own edge blocked from where it
    /// drifted — is weighed by `decide` like a repair. Before, only map
    /// events and growth were, and a vehicle whose line to its target came
    /// to cut a box's corner flew it on (4.2 cm in a real-time lab flight).
    #[test]
    fn a_new_robot_target_is_weighed_like_a_repair() {
        let arena = Arena { min: [0.0; 3], max: [10.0, 10.0, 3.0] };
        let map = ObstacleMap::new(Default::default(), arena, 0.2, &PlannerConfig::default(), &[]);
        let mut work = PlannerWork::new(
            PlannerParams { max_nodes: 3_000, ..PlannerParams::default() },
            Pacing::Counted,
            2.0,
            Arc::new(Mutex::new(map)),
            Recorder(Handed::default()),
        );
        let (start, goal) = (Vec3::new(1.0, 1.0, 1.0), Vec3::new(9.0, 9.0, 1.0));
        let (tx, rx) = std::sync::mpsc::sync_channel(1);
        work.handle(PlannerMsg::NewGoal { start, goal, reply: tx }, 0.0);
        rx.recv().unwrap().expect("a first path");
        for i in 0..20 {
            work.work(0.01 * i as f64, Instant::now());
        }
        let t = work.tree.as_ref().unwrap();
        assert!(t.dirty.is_none(), "settled");
        let target = t.rrtx.robot_node().expect("a target");
        let at_target = t.rrtx.node(target).p_world;
        work.handle(PlannerMsg::Robot(at_target), 1.0);
        let t = work.tree.as_ref().unwrap();
        assert_ne!(t.rrtx.robot_node(), Some(target), "the target moved on");
        assert!(t.dirty.is_some(), "the new target is not weighed");
        // The robot moving without a new target changes nothing.
        work.work(1.0, Instant::now());
        let target = work.tree.as_ref().unwrap().rrtx.robot_node();
        work.handle(PlannerMsg::Robot(at_target + Vec3::new(0.0, 0.0, 0.01)), 1.1);
        let t = work.tree.as_ref().unwrap();
        assert_eq!(t.rrtx.robot_node(), target);
        assert!(t.dirty.is_none());
    }

    /// A new goal's path goes to the viewers; after "replan from here" the
    /// path handed over starts where the vehicle is.
    #[test]
    fn a_replan_from_a_point_hands_over_the_path_from_there() {
        let arena = Arena { min: [0.0; 3], max: [10.0, 10.0, 3.0] };
        let map = ObstacleMap::new(Default::default(), arena, 0.2, &PlannerConfig::default(), &[]);
        let handed: Handed = Arc::default();
        let mut work = PlannerWork::new(
            PlannerParams::default(),
            Pacing::Counted,
            2.0,
            Arc::new(Mutex::new(map)),
            Recorder(handed.clone()),
        );
        let (start, goal) = (Vec3::new(1.0, 1.0, 1.0), Vec3::new(9.0, 9.0, 1.0));
        let (tx, rx) = std::sync::mpsc::sync_channel(1);
        work.handle(PlannerMsg::NewGoal { start, goal, reply: tx }, 0.0);
        let (first, _) = rx.recv().unwrap().expect("a first path");
        assert_eq!(first[0], start);
        assert_eq!(handed.lock().unwrap().clone(), vec![(true, Some(first))]);
        let here = Vec3::new(1.0, 5.0, 1.5);
        work.handle(PlannerMsg::ReplanFrom(here), 0.1);
        for i in 0..50 {
            work.work(0.1 + 0.01 * i as f64, Instant::now());
        }
        let handed = handed.lock().unwrap();
        let (is_first, path) = handed.last().expect("a path after the replan");
        let path = path.as_ref().expect("a path, not 'blocked'");
        assert!(!is_first && handed.len() == 2, "{handed:?}");
        assert_eq!((path[0], *path.last().unwrap()), (here, goal), "{path:?}");
    }
}
