//! The RRTˣ core (Otte & Frazzoli, IJRR 2016): the planner state, the anytime
//! growth loop (sample → Saturate → Extend/FindParent → RewireNeighbors →
//! ReduceInconsistency), CullNeighbors, UpdateLMC and VerrifyQueue.
//!
//! Obstacle events live in `events.rs`, the robot in `robot.rs`, path
//! extraction in `path.rs`; all are `impl Rrtx` blocks on this struct.

use super::config::{Budget, PlannerConfig, StepProgress, StepReport};
use super::connect::{saturate, Seeds};
use super::error::PlanError;
use super::focus::FocusScratch;
use super::graph::{Cost, Graph, Nbr, INF, NONE, ORIG};
use super::obstacles::ObstacleStore;
use super::queue::{InconsistencyQueue, Key};
use kiddo::{MutableKdTree, SquaredEuclidean};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rrtqx_common::geometry::{Arena, Obstacle, Shape, Vec3};
use std::collections::VecDeque;

/// Dimension of the planning space.
const D: f64 = 3.0;

/// The dynamic RRTˣ replanner in 3-D position space.
///
/// The tree is rooted at the goal and one tree serves the whole query: obstacle
/// events and robot motion repair it. **A new goal means a new tree**:
/// construct a new `Rrtx` (the goal is the root of every cost-to-goal).
pub struct Rrtx {
    pub(crate) cfg: PlannerConfig,
    pub(crate) obstacles: ObstacleStore,
    pub(crate) vehicle_radius: f64,
    pub(crate) margin: f64,
    pub(crate) graph: Graph,
    pub(crate) kd: MutableKdTree<f64, 3>,
    pub(crate) queue: InconsistencyQueue,
    pub(crate) rng: ChaCha8Rng,
    pub(crate) goal: u32,
    /// The robot's position and its target node v_bot (`NONE`: no target).
    pub(crate) robot_world: Vec3,
    pub(crate) robot: u32,
    pub(crate) gamma: f64,
    /// The current shrinking-ball radius.
    pub(crate) r: f64,
    /// Longest edge (geometric) ever made, for edge searches around obstacles.
    pub(crate) max_edge: f64,
    /// Samples injected into freed regions, used before random ones.
    pub(crate) pending: VecDeque<Vec3>,
    /// Nodes an obstacle covers, out of the kd-tree (`dead.rs`).
    pub(crate) dead: Vec<u32>,
    /// Before the first path: the trees grown from the robot and the goal
    /// (`connect`).
    pub(crate) seed: Option<Seeds>,
    /// The focused repair's search buffers (`focus.rs`).
    pub(crate) focus: FocusScratch,
    /// Has this tree had a path? After that, growth repairs it (its dense
    /// tree finds the way round faster and better than a fresh seed path).
    pub(crate) had_path: bool,
    /// Orphans a focused repair reset but left to pull (`pull_deferred`).
    pub(crate) unpulled: Vec<u32>,
    // Scratch buffers, reused so the hot loops do not allocate.
    pub(crate) near: Vec<Nbr>,
    pub(crate) orphans: Vec<u32>,
    pub(crate) region: Vec<u32>,
    pub(crate) stamp: Vec<u32>,
    pub(crate) epoch: u32,
}

/// `if cond { a } else { b }` without a branch (the compiler keeps a branch
/// for the plain `if`, which mispredicts on data-dependent tests).
#[inline]
fn select(cond: bool, a: f64, b: f64) -> f64 {
    let mask = u64::from(cond).wrapping_neg();
    f64::from_bits((a.to_bits() & mask) | (b.to_bits() & !mask))
}

/// [`select`] for node ids.
#[inline]
fn select_u32(cond: bool, a: u32, b: u32) -> u32 {
    let mask = u32::from(cond).wrapping_neg();
    (a & mask) | (b & !mask)
}

pub(crate) fn arr(p: &Vec3) -> [f64; 3] {
    [p.x, p.y, p.z]
}

/// Volume of an obstacle grown by `inflation` (its bounding box grown for
/// boxes, the grown sphere / cylinder otherwise).
fn inflated_volume(shape: &Shape, inflation: f64) -> f64 {
    match *shape {
        Shape::Box { half_extents } => half_extents.iter().map(|h| 2.0 * (h + inflation)).product(),
        Shape::Sphere { radius } => Shape::Sphere { radius: radius + inflation }.volume(),
        Shape::Cylinder { radius, half_height } => {
            Shape::Cylinder { radius: radius + inflation, half_height: half_height + inflation }
                .volume()
        }
    }
}

impl Rrtx {
    /// A planner from `start_world` to `goal_world` in `arena` among
    /// `obstacles`, for a vehicle of `vehicle_radius` (the clearance floor of
    /// `config` on top, kinodynamic margin 0: see
    /// [`set_margin`](Self::set_margin)). Start and goal are refused only
    /// when the vehicle there would touch something. Same `seed` and same
    /// calls → same tree.
    pub fn new(
        config: PlannerConfig,
        arena: Arena,
        obstacles: &[Obstacle],
        vehicle_radius: f64,
        start_world: Vec3,
        goal_world: Vec3,
        seed: u64,
    ) -> Result<Self, PlanError> {
        config.validate().map_err(PlanError::Config)?;
        if !(vehicle_radius.is_finite() && vehicle_radius >= 0.0) {
            return Err(PlanError::Inflation(vehicle_radius));
        }
        for (i, o) in obstacles.iter().enumerate() {
            if !o.shape.is_valid() || !o.center.iter().all(|c| c.is_finite()) {
                return Err(PlanError::BadObstacle(o.id.clone()));
            }
            if obstacles[..i].iter().any(|p| p.id == o.id) {
                return Err(PlanError::DuplicateObstacle(o.id.clone()));
            }
        }
        let mut store = ObstacleStore::with_obstacles(arena, config.sweep_horizon_s, obstacles);
        let inflation = vehicle_radius;
        for (what, p) in [("start", start_world), ("goal", goal_world)] {
            if !store.in_arena(&p, inflation) {
                return Err(PlanError::OutsideArena { what, p: arr(&p), inflation });
            }
            if let Some(e) = store.point_hit(&p, inflation) {
                return Err(PlanError::InObstacle { what, p: arr(&p), id: e.obstacle.id.clone() });
            }
        }
        store.set_goal(goal_world, vehicle_radius + config.min_clearance_m);
        let gamma = config.gamma.unwrap_or_else(|| {
            let shrunk: f64 =
                (0..3).map(|i| (arena.max[i] - arena.min[i] - 2.0 * inflation).max(0.0)).product();
            let blocked: f64 = obstacles.iter().map(|o| inflated_volume(&o.shape, inflation)).sum();
            let free = (shrunk - blocked).max(0.05 * shrunk).max(1e-9);
            let zeta = 4.0 / 3.0 * std::f64::consts::PI;
            config.gamma_factor
                * (2.0 * (1.0 + 1.0 / D)).powf(1.0 / D)
                * (free / zeta).powf(1.0 / D)
        });
        let mut planner = Rrtx {
            r: config.delta,
            rng: ChaCha8Rng::seed_from_u64(seed),
            cfg: config,
            obstacles: store,
            vehicle_radius,
            margin: 0.0,
            graph: Graph::default(),
            kd: MutableKdTree::default(),
            queue: InconsistencyQueue::default(),
            goal: 0,
            robot_world: start_world,
            robot: NONE,
            gamma,
            max_edge: 0.0,
            pending: VecDeque::new(),
            dead: Vec::new(),
            seed: None,
            focus: FocusScratch::default(),
            unpulled: Vec::new(),
            had_path: false,
            near: Vec::new(),
            orphans: Vec::new(),
            region: Vec::new(),
            stamp: Vec::new(),
            epoch: 0,
        };
        let goal = planner.graph.push(goal_world);
        let root = planner.graph.cost_mut(goal);
        root.g = 0.0;
        root.lmc = 0.0;
        planner.kd_add(0);
        planner.robot = if (start_world - goal_world).norm() < 1e-9 {
            0
        } else {
            planner.insert_node(start_world, 0, true).unwrap_or(NONE)
        };
        if planner.robot != NONE && planner.robot != 0 {
            planner.rewire_new(planner.robot);
            planner.reduce_inconsistency();
        }
        Ok(planner)
    }

    /// Vehicle radius + clearance floor + kinodynamic margin: the clearance
    /// every node and edge keeps from obstacles and arena faces, but for
    /// what the goal is nearer than that (`goal_cap.rs`).
    pub fn inflation(&self) -> f64 {
        self.floor() + self.margin
    }

    /// Vehicle radius + clearance floor: the least clearance of any planned
    /// edge, the robot's own escape edge included.
    pub fn floor(&self) -> f64 {
        self.vehicle_radius + self.cfg.min_clearance_m
    }

    pub fn config(&self) -> &PlannerConfig {
        &self.cfg
    }

    /// γ in use (configured or from the free volume).
    pub fn gamma(&self) -> f64 {
        self.gamma
    }

    /// The shrinking-ball radius r = min(δ, γ (ln(1+n)/n)^(1/3)) at `n` nodes.
    pub fn ball_radius(&self, n: usize) -> f64 {
        let n = n.max(1) as f64;
        (self.gamma * ((1.0 + n).ln() / n).powf(1.0 / D)).min(self.cfg.delta)
    }

    pub fn node_count(&self) -> usize {
        self.graph.len()
    }

    /// Is a robot → goal path known?
    pub fn has_path(&self) -> bool {
        self.robot != NONE && self.graph.cost(self.robot).lmc < INF
    }

    /// Tree cost of the best robot → goal path (before shortcutting).
    pub fn cost(&self) -> Option<f64> {
        self.has_path().then(|| {
            let t = self.graph.get(self.robot);
            (self.robot_world - t.p_world).norm() + self.graph.cost(self.robot).lmc
        })
    }

    /// Is `p_world` free: inside the arena and clear of every inflated
    /// obstacle (the navigator's goal check)?
    pub fn is_free(&self, p_world: &Vec3) -> bool {
        self.obstacles.point_free(p_world, self.inflation())
    }

    /// Is the segment clear of the inflated map?
    pub fn is_segment_free(&self, a_world: &Vec3, b_world: &Vec3) -> bool {
        self.obstacles.segment_free(a_world, b_world, self.inflation())
    }

    /// Grow and rewire until `budget` says stop (anytime).
    pub fn step(&mut self, mut budget: impl Budget) -> StepReport {
        self.pull_deferred();
        let n0 = self.graph.len();
        let mut iterations = 0;
        loop {
            let progress =
                StepProgress { iterations, nodes: self.graph.len(), has_path: self.has_path() };
            if budget.exhausted(&progress) {
                break;
            }
            self.iterate();
            iterations += 1;
        }
        if !self.has_path() {
            self.refresh_robot();
        }
        StepReport {
            iterations,
            nodes_added: self.graph.len() - n0,
            nodes: self.graph.len(),
            cost: self.cost(),
        }
    }

    /// Drain the whole queue (not only up to the robot's key), leaving every
    /// node ε-consistent. For tests and analysis; `step` stays lazy.
    pub fn settle(&mut self) {
        self.pull_deferred();
        while let Some(v) = self.queue.pop() {
            self.process_popped(v);
        }
    }

    /// One iteration: sample, saturate, extend, rewire, reduce; before the
    /// tree's first path, an RRT-Connect round of the seed trees instead
    /// (`connect.rs`), except for samples at the robot (goal bias). A path
    /// lost later is repaired by growth (or `seek` once the tree is full).
    pub(crate) fn iterate(&mut self) {
        self.r = self.ball_radius(self.graph.len());
        if !self.had_path && self.has_path() {
            self.had_path = true;
            self.drop_seed();
        }
        let (sample, toward_robot) = self.sample();
        if toward_robot || self.had_path || !self.connect_round(sample) {
            self.grow(sample, toward_robot);
        }
    }

    /// Saturate, Extend/FindParent, rewire and reduce toward `sample`: the
    /// node added, if any.
    fn grow(&mut self, sample: Vec3, toward_robot: bool) {
        // Before the first path the robot's own node is unconnected: a
        // sample at the robot grows the tree from its nearest other node.
        let unconnected_robot = (self.robot != NONE && !self.has_path()).then_some(self.robot);
        let nearest = match unconnected_robot {
            Some(robot) if toward_robot => self.nearest_other(&sample, robot),
            _ => Some(self.nearest(&sample)),
        };
        let Some((nearest, d2)) = nearest else { return };
        let dn = d2.sqrt();
        if dn < 1e-9 {
            return;
        }
        if toward_robot && dn <= self.cfg.delta && unconnected_robot.is_some() {
            // The tree is within δ of the robot: target it directly.
            self.refresh_robot();
            return;
        }
        let np = self.graph.get(nearest).p_world;
        let p = saturate(&np, &sample, self.cfg.delta);
        if !self.obstacles.point_free(&p, self.inflation()) {
            return;
        }
        if let Some(v) = self.insert_node(p, nearest, false) {
            self.rewire_new(v);
            self.reduce_inconsistency();
            // A new node within reach of a robot without a path may be its
            // target (the robot edge need not be a tree edge).
            let reach = 2.0 * self.cfg.delta.max(self.r);
            if !self.has_path() && (p - self.robot_world).norm() <= reach {
                self.refresh_robot();
            }
        }
    }

    /// The next sample, and whether it is the robot's position (goal bias).
    fn sample(&mut self) -> (Vec3, bool) {
        if let Some(p) = self.pending.pop_front() {
            return (p, false);
        }
        // While the seed trees grow (connect, before the first path) the
        // robot's own tree already reaches from the robot: a goal-bias
        // sample would only grow the RRTˣ tree by a full insertion.
        let seeding = !self.had_path && self.can_seek();
        if self.cfg.goal_bias > 0.0 && !seeding && self.rng.random::<f64>() < self.cfg.goal_bias {
            return (self.robot_world, true);
        }
        // Drawn only with a path, so the stream before it is unchanged.
        if self.cfg.informed_fraction > 0.0
            && self.has_path()
            && self.rng.random::<f64>() < self.cfg.informed_fraction
        {
            if let Some(p) = self.informed_sample() {
                return (p, false);
            }
        }
        (self.uniform_sample(), false)
    }

    pub(crate) fn uniform_sample(&mut self) -> Vec3 {
        let (lo, hi) = self.obstacles.free_box(self.inflation());
        let mut p = Vec3::zeros();
        for i in 0..3 {
            let (lo, hi) = (lo[i], hi[i]);
            p[i] = if hi > lo { self.rng.random_range(lo..hi) } else { 0.5 * (lo + hi) };
        }
        p
    }

    pub(crate) fn kd_add(&mut self, id: u32) {
        let p = arr(&self.graph.get(id).p_world);
        // A mutable kiddo tree only fails on a stem-strategy mismatch, which
        // the type fixes at compile time.
        let _ = self.kd.add(&p, id);
    }

    /// Nearest node and its squared distance.
    pub(crate) fn nearest(&self, p_world: &Vec3) -> (u32, f64) {
        let r = self.kd.query(&arr(p_world)).nearest_one::<SquaredEuclidean<f64>>().execute();
        (r.item, r.distance)
    }

    /// Nearest node other than `skip`, and its squared distance.
    fn nearest_other(&self, p_world: &Vec3, skip: u32) -> Option<(u32, f64)> {
        let two = std::num::NonZeroUsize::new(2).expect("2 is not zero");
        let found = self.kd.query(&arr(p_world)).nearest_n::<SquaredEuclidean<f64>>(two).execute();
        found.into_iter().find(|n| n.item != skip).map(|n| (n.item, n.distance))
    }

    /// Fill `out` with the nodes within `radius` of `p_world`.
    pub(crate) fn within(&self, p_world: &Vec3, radius: f64, out: &mut Vec<u32>) {
        out.clear();
        self.kd
            .query(&arr(p_world))
            .within::<SquaredEuclidean<f64>>(radius * radius)
            .unsorted()
            .visit(|it| out.push(it.item));
    }

    /// Extend + FindParent: insert a node at `p_world` with its ball
    /// neighbours (and `nearest`, so a saturated sample always has one).
    /// Without a finite-cost parent the sample is dropped unless
    /// `allow_unconnected` (the robot's node).
    pub(crate) fn insert_node(
        &mut self,
        p_world: Vec3,
        nearest: u32,
        allow_unconnected: bool,
    ) -> Option<u32> {
        let inflation = self.inflation();
        let mut near = std::mem::take(&mut self.near);
        near.clear();
        {
            let kd_query = arr(&p_world);
            self.kd
                .query(&kd_query)
                .within::<SquaredEuclidean<f64>>(self.r * self.r)
                .unsorted()
                .visit(|it| near.push(Nbr::new(it.item, ORIG, 0, 0.0)));
        }
        let nearest_far = (self.graph.get(nearest).p_world - p_world).norm();
        if nearest_far <= self.cfg.delta + 1e-9 && !near.iter().any(|e| e.id == nearest) {
            near.push(Nbr::new(nearest, ORIG, 0, 0.0));
        }
        // FindParent, with the collision check of every edge.
        let (mut best, mut parent) = (INF, NONE);
        for e in near.iter_mut() {
            let q = self.graph.get(e.id).p_world;
            let len = (q - p_world).norm();
            self.max_edge = self.max_edge.max(len);
            e.d = if self.obstacles.segment_free(&p_world, &q, inflation) { len } else { INF };
            let c = e.d + self.graph.cost(e.id).lmc;
            if c < best {
                best = c;
                parent = e.id;
            }
        }
        if parent == NONE && !allow_unconnected {
            self.near = near;
            return None;
        }
        let id = self.graph.push(p_world);
        for e in &near {
            self.graph.link(id, e.id, e.d);
        }
        if parent != NONE {
            self.graph.cost_mut(id).lmc = best;
            self.graph.make_parent_of(parent, id);
        }
        self.kd_add(id);
        self.near = near;
        Some(id)
    }

    /// UpdateLMC: the best parent among valid out-neighbours that are neither
    /// orphans nor v's children. CullNeighbors (drop running out-neighbours
    /// farther than r, never the parent, from N+(v); their Nr− entries stay,
    /// as the paper never culls the original in-neighbours they mirror) runs
    /// in the same pass, here and in RewireNeighbors.
    pub(crate) fn update_lmc(&mut self, v: u32) {
        let r = self.r;
        let Graph { nodes, costs } = &mut self.graph;
        let Cost { lmc: mut best, parent: old_parent, .. } = costs[v as usize];
        let mut parent = NONE;
        // Branch-free over the list: the tests are data-dependent and would
        // mispredict on most entries.
        for e in nodes[v as usize].nbrs.iter_mut() {
            e.cull(r, old_parent);
            let u = &costs[e.id as usize];
            let ok = e.is_out() & !u.orphan & (u.parent != v);
            let c = select(ok, e.d + u.lmc, INF);
            let better = c < best;
            best = select(better, c, best);
            parent = select_u32(better, e.id, parent);
        }
        if parent != NONE {
            self.graph.make_parent_of(parent, v);
            self.graph.cost_mut(v).lmc = best;
        }
    }

    /// A new node offers itself to its neighbours and is then consistent.
    pub(crate) fn rewire_new(&mut self, v: u32) {
        self.rewire_neighbors(v);
        let n = self.graph.cost_mut(v);
        n.g = n.lmc;
    }

    /// RewireNeighbors: offer v as parent to its in-neighbours when its cost
    /// fell by more than ε.
    pub(crate) fn rewire_neighbors(&mut self, v: u32) {
        let eps = self.cfg.epsilon;
        let Cost { g, lmc, parent: parent_v, .. } = *self.graph.cost(v);
        // g − lmc is NaN when both are infinite: no rewiring then either.
        if (g - lmc).partial_cmp(&eps) != Some(std::cmp::Ordering::Greater) {
            return;
        }
        // N−(v) is the whole list, walked by index (no copy), culled in the
        // same pass. An entry tagged ORIG means u is older and holds v in
        // its Nr+, from which CullNeighbors may have dropped it; otherwise v
        // is in u's N0+.
        let (r, count) = (self.r, self.graph.get(v).nbrs.len());
        for i in 0..count {
            let e = {
                let e = &mut self.graph.get_mut(v).nbrs[i];
                e.cull(r, parent_v);
                *e
            };
            if e.id == parent_v || e.d == INF || e.id == self.goal {
                continue;
            }
            let cand = e.d + lmc;
            if self.graph.cost(e.id).lmc > cand {
                self.graph.make_parent_of(v, e.id);
                self.graph.cost_mut(e.id).lmc = cand;
                self.graph.restore_out(&e);
                let u = self.graph.cost(e.id);
                if u.g - u.lmc > eps {
                    self.verify_queue(e.id);
                }
            }
        }
    }

    /// VerrifyQueue: insert v, or update its key.
    pub(crate) fn verify_queue(&mut self, v: u32) {
        let n = self.graph.cost(v);
        self.queue.push(v, n.g, n.lmc);
    }

    fn process_popped(&mut self, v: u32) {
        let n = *self.graph.cost(v);
        if n.g - n.lmc > self.cfg.epsilon {
            // A pulled orphan's lmc is the best over its out-neighbours
            // already, and any fall since reached it by a rewire.
            if !n.pulled {
                self.update_lmc(v);
            }
            self.rewire_neighbors(v);
        }
        let n = self.graph.cost_mut(v);
        n.pulled = false;
        n.g = n.lmc;
    }

    /// ReduceInconsistency: pop until the robot's node is consistent and no
    /// queued key is below its key (everything when there is no robot node).
    pub(crate) fn reduce_inconsistency(&mut self) {
        self.pull_deferred();
        while let Some(top) = self.queue.peek() {
            let rb = self.robot;
            let go_on = rb == NONE || {
                let n = self.graph.cost(rb);
                top.less(&Key::new(n.g, n.lmc, rb))
                    || n.lmc != n.g
                    || n.g == INF
                    || self.queue.contains(rb)
            };
            if !go_on {
                break;
            }
            if let Some(v) = self.queue.pop() {
                self.process_popped(v);
            }
        }
    }

    /// A fresh epoch for the `stamp` marks (sized to the node count).
    pub(crate) fn new_epoch(&mut self) -> u32 {
        self.stamp.resize(self.graph.len(), 0);
        self.epoch = self.epoch.wrapping_add(1);
        if self.epoch == 0 {
            self.stamp.iter_mut().for_each(|s| *s = 0);
            self.epoch = 1;
        }
        self.epoch
    }
}
