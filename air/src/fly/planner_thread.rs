//! The planner thread: one RRTˣ tree per goal for the whole flight. It grows
//! and rewires between events, applies map events as RRTˣ obstacle events,
//! follows the vehicle, and hands the navigator a new path only when the one
//! it flies is blocked, there was none, or the new one is clearly shorter
//! ([`rrtqx_air::replan`]) — never on every rewire, so the vehicle neither
//! dithers between near-equal routes nor has its tracker reset needlessly.

use rrtqx_air::config::PlannerParams;
use rrtqx_air::mapping::{MapEvent, ObstacleMap};
use rrtqx_air::planner::{PlannedPath, Rrtx, StepProgress};
use rrtqx_air::replan::{decide, Switch};
use rrtqx_air::tree_view::TreeView;
use rrtqx_common::geometry::{Obstacle, Vec3};
use rrtqx_common::msg::TreeUpdate;
use std::collections::BTreeMap;
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// A path for the navigator: waypoints (robot first) and length.
pub type PathReply = Result<(Vec<Vec3>, f64), String>;

pub enum PlannerMsg {
    /// Plan a new tree; the reply comes within the goal budget.
    NewGoal {
        start: Vec3,
        goal: Vec3,
        reply: SyncSender<PathReply>,
    },
    Event(MapEvent),
    Robot(Vec3),
    /// Navigation ended: drop the tree.
    Stop,
    /// A viewer asks for the whole (decimated) tree now.
    TreeRequest {
        reply: SyncSender<TreeUpdate>,
    },
}

/// What the planner thread reports.
pub trait PlannerSink: Send {
    /// The path changed (`None`: no path); `replan_ms` since the event.
    fn path_changed(&self, path: Option<&PlannedPath>, goal: Vec3, nodes: usize, replan_ms: f64);
    /// The viewer's tree: a delta, or a full snapshot after a new goal.
    fn tree(&self, update: TreeUpdate);
}

struct Tree {
    rrtx: Rrtx,
    goal: Vec3,
    /// What the tree holds, by id (to turn upserts into move or replace).
    obstacles: BTreeMap<String, Obstacle>,
    /// The path the navigator flies (last reported), robot first.
    flown: Option<Vec<Vec3>>,
    dirty_since: Option<Instant>,
}

pub fn run(
    params: PlannerParams,
    tree_hz: f64,
    map: Arc<Mutex<ObstacleMap>>,
    rx: Receiver<PlannerMsg>,
    sink: impl PlannerSink,
) {
    let mut tree: Option<Tree> = None;
    let tree_period = Duration::from_secs_f64(1.0 / tree_hz);
    let mut last_tree = Instant::now();
    let stride = (params.max_nodes / params.tree_snapshot_edges.max(1)).max(1);
    let mut view = TreeView::new(u32::try_from(stride).unwrap_or(u32::MAX));
    let step = Duration::from_secs_f64(params.step_budget_ms / 1000.0);
    loop {
        // Work to do: drain without waiting; idle: wait for a message.
        let growing = tree.as_ref().is_some_and(|t| t.rrtx.node_count() < params.max_nodes);
        let msg = if growing || tree.as_ref().is_some_and(|t| t.dirty_since.is_some()) {
            match rx.try_recv() {
                Ok(m) => Some(m),
                Err(std::sync::mpsc::TryRecvError::Empty) => None,
                Err(std::sync::mpsc::TryRecvError::Disconnected) => return,
            }
        } else {
            match rx.recv_timeout(Duration::from_millis(100)) {
                Ok(m) => Some(m),
                Err(RecvTimeoutError::Timeout) => None,
                Err(RecvTimeoutError::Disconnected) => return,
            }
        };
        match msg {
            Some(PlannerMsg::NewGoal { start, goal, reply }) => {
                let (new_tree, answer) = plan_new(&params, &map, start, goal);
                if let Some(t) = new_tree {
                    tree = Some(t);
                    view.reset();
                }
                let _ = reply.send(answer);
                continue;
            }
            Some(PlannerMsg::Event(ev)) => {
                if let Some(t) = tree.as_mut() {
                    apply(t, ev);
                    t.dirty_since.get_or_insert_with(Instant::now);
                }
                continue; // apply every queued event before repairing
            }
            Some(PlannerMsg::Robot(p)) => {
                // No `continue`: robot updates come every 40 ms and must not
                // starve growth, repairs and the tree snapshots below.
                if let Some(t) = tree.as_mut() {
                    t.rrtx.update_robot(p);
                }
            }
            Some(PlannerMsg::Stop) => {
                tree = None;
                view.reset();
                continue;
            }
            Some(PlannerMsg::TreeRequest { reply }) => {
                let whole = match &tree {
                    Some(t) => {
                        view.snapshot(0.0, t.rrtx.node_count(), t.rrtx.tree_edges_with_ids())
                    }
                    None => TreeUpdate {
                        stamp_s: 0.0,
                        nodes: 0,
                        full: true,
                        upserts: Vec::new(),
                        removed: Vec::new(),
                    },
                };
                let _ = reply.send(whole);
                continue;
            }
            None => {}
        }
        let Some(t) = tree.as_mut() else { continue };
        let deadline = Instant::now() + step;
        let max_nodes = params.max_nodes;
        if t.dirty_since.is_some() {
            // Repair first: just ReduceInconsistency (no new samples) until a
            // path is known or the step budget ends.
            t.rrtx.settle();
        }
        if t.rrtx.node_count() < max_nodes {
            t.rrtx.step(|p: &StepProgress| p.nodes >= max_nodes || Instant::now() >= deadline);
        }
        if let Some(since) = t.dirty_since {
            let path = t.rrtx.path();
            let rrtx = &t.rrtx;
            let decision = decide(
                t.flown.as_deref(),
                &rrtx.robot_world(),
                path.as_ref().map(|p| (p.waypoints.as_slice(), p.cost)),
                params.switch_improvement,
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
                robot = ?rrtx.robot_node(),
                robot_world = ?rrtx.robot_world(),
                nodes = rrtx.node_count(),
                "repaired"
            );
            // A path: act now. No path: keep repairing for a while before
            // saying "blocked" (growth may find a way round).
            if path.is_some() || since.elapsed() > Duration::from_millis(100) {
                if decision != Switch::Keep {
                    let ms = since.elapsed().as_secs_f64() * 1e3;
                    sink.path_changed(path.as_ref(), t.goal, t.rrtx.node_count(), ms);
                    t.flown = path.map(|p| p.waypoints);
                }
                t.dirty_since = None;
            }
        }
        if last_tree.elapsed() >= tree_period {
            last_tree = Instant::now();
            let n = t.rrtx.node_count();
            if let Some(update) = view.update(0.0, n, t.rrtx.tree_edges_with_ids()) {
                sink.tree(update);
            }
        }
    }
}

fn plan_new(
    params: &PlannerParams,
    map: &Mutex<ObstacleMap>,
    start: Vec3,
    goal: Vec3,
) -> (Option<Tree>, PathReply) {
    let began = Instant::now();
    let (arena, obstacles, radius, margin) = {
        let m = map.lock().unwrap_or_else(|p| p.into_inner());
        (m.arena(), m.planner_obstacles(), m.vehicle_radius_m(), m.margin_m())
    };
    let mut rrtx =
        match Rrtx::new(params.rrtx.clone(), arena, &obstacles, radius, start, goal, params.seed) {
            Ok(r) => r,
            Err(e) => return (None, Err(e.to_string())),
        };
    if let Err(e) = rrtx.set_margin(margin) {
        return (None, Err(e.to_string()));
    }
    let budget = Duration::from_secs_f64(params.goal_budget_ms / 1000.0);
    let deadline = began + budget;
    // Grow until a first path, then up to 200 ms more to improve it.
    let mut improve_until: Option<Instant> = None;
    while Instant::now() < deadline {
        let until = improve_until.unwrap_or(deadline).min(deadline);
        rrtx.step(|p: &StepProgress| {
            let now = Instant::now();
            now >= until || (improve_until.is_none() && p.has_path)
        });
        if rrtx.has_path() && improve_until.is_none() {
            improve_until = Some(Instant::now() + Duration::from_millis(200));
        } else if improve_until.is_some_and(|t| Instant::now() >= t) {
            break;
        }
    }
    match rrtx.path() {
        Some(path) => {
            let answer = Ok((path.waypoints.clone(), path.cost));
            let flown = Some(path.waypoints.clone());
            let obstacles = obstacles.into_iter().map(|o| (o.id.clone(), o)).collect();
            (Some(Tree { rrtx, goal, obstacles, flown, dirty_since: None }), answer)
        }
        None => (None, Err(format!("no path within {:.0} ms", params.goal_budget_ms))),
    }
}

fn apply(t: &mut Tree, ev: MapEvent) {
    match ev {
        MapEvent::Upsert(o) => {
            match t.obstacles.get(&o.id) {
                Some(old) if old.shape == o.shape => {
                    t.rrtx.move_obstacle(&o.id, o.center_world());
                }
                Some(_) => {
                    t.rrtx.remove_obstacle(&o.id);
                    add(t, &o);
                }
                None => add(t, &o),
            }
            t.obstacles.insert(o.id.clone(), o);
        }
        MapEvent::Remove(id) => {
            t.rrtx.remove_obstacle(&id);
            t.obstacles.remove(&id);
        }
        MapEvent::SetMargin(m) => {
            if let Err(e) = t.rrtx.set_margin(m) {
                tracing::warn!(error = %e, "kinodynamic margin refused by the planner");
            }
        }
    }
}

fn add(t: &mut Tree, o: &Obstacle) {
    if let Err(e) = t.rrtx.add_obstacle(o.clone()) {
        tracing::warn!(id = %o.id, error = %e, "obstacle refused by the planner");
    }
}
