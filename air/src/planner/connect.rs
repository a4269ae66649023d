//! Bidirectional seeding before a tree's first path (RRT-Connect, Kuffner
//! & LaValle 2000). The RRTˣ tree is rooted at the goal and waits for
//! uniform samples to find the way to the robot; in a maze the holes
//! between levels take hundreds of milliseconds of them. Until the tree's
//! first path, samples go instead to two plain trees (points, parents and a
//! kd-tree: no ball neighbours, no rewiring), one rooted at the robot and
//! one at the goal: one extends a δ step toward the sample, the other
//! marches greedily (δ steps) to the new node, and the turn passes. When
//! they meet, the goal branch (goal outward) and then the robot branch join
//! the RRTˣ tree as ordinary insertions (ball neighbours, FindParent,
//! rewiring), so what follows is the paper's algorithm on a tree that
//! already reaches the robot. The seed trees are dropped on the first path,
//! on any obstacle event (their edges were checked against the old map),
//! when the robot moved from their root by more than δ/2, and when one
//! reaches `seed_max_nodes`. A path lost later is repaired by growth;
//! [`Rrtx::seek`] seeds again for a tree too full to grow.

use super::config::{Budget, StepProgress};
use super::graph::NONE;
use super::obstacles::ObstacleStore;
use super::rrtx::{arr, Rrtx};
use kiddo::{MutableKdTree, SquaredEuclidean};
use rrtqx_common::geometry::Vec3;

/// A plain tree: points, each one's parent index, and a kd-tree.
#[derive(Default)]
pub(crate) struct SeedTree {
    points: Vec<Vec3>,
    parents: Vec<u32>,
    kd: MutableKdTree<f64, 3>,
    /// The root is a robot inside the margin: its own edges follow the
    /// robot's escape rule instead of the full inflation.
    escape_root: bool,
}

impl SeedTree {
    fn rooted_at(root_world: Vec3, escape_root: bool) -> SeedTree {
        let mut t = SeedTree { escape_root, ..SeedTree::default() };
        t.push(root_world, NONE);
        t
    }
    fn push(&mut self, p_world: Vec3, parent: u32) -> u32 {
        let id = self.points.len() as u32;
        self.points.push(p_world);
        self.parents.push(parent);
        let _ = self.kd.add(&arr(&p_world), id);
        id
    }
    fn root(&self) -> Vec3 {
        self.points[0]
    }
    fn nearest(&self, p_world: &Vec3) -> (u32, f64) {
        let r = self.kd.query(&arr(p_world)).nearest_one::<SquaredEuclidean<f64>>().execute();
        (r.item, r.distance.sqrt())
    }
    fn len(&self) -> usize {
        self.points.len()
    }
    /// The points from `id` back to the root, the root left out (it is the
    /// robot's or the goal's own node).
    fn branch(&self, mut id: u32) -> Vec<Vec3> {
        let mut out = Vec::new();
        while self.parents[id as usize] != NONE {
            out.push(self.points[id as usize]);
            id = self.parents[id as usize];
        }
        out
    }
}

/// Saturate: `from` moved at most `step` toward `to`.
pub(crate) fn saturate(from: &Vec3, to: &Vec3, step: f64) -> Vec3 {
    let d = (to - from).norm();
    if d > step {
        from + (to - from) * (step / d)
    } else {
        *to
    }
}

/// The two plain trees, and whose turn it is to extend toward the sample.
pub(crate) struct Seeds {
    robot: SeedTree,
    goal: SeedTree,
    robot_turn: bool,
}

/// What a seed-tree step checks: the map, the inflation and the floor.
struct StepCheck<'a> {
    obstacles: &'a ObstacleStore,
    inflation: f64,
    floor: f64,
    delta: f64,
}

impl StepCheck<'_> {
    /// Is the edge from node `near` (at `from`) of `tree` to `p` free?
    fn edge(&self, tree: &SeedTree, near: u32, from: &Vec3, p: &Vec3) -> bool {
        if tree.escape_root && near == 0 {
            self.obstacles.escape_free(from, p, self.inflation, self.floor)
        } else {
            self.obstacles.segment_free(from, p, self.inflation)
        }
    }

    /// Extend `tree` one δ step toward `target`: the new node.
    fn extend(&self, tree: &mut SeedTree, target: &Vec3) -> Option<u32> {
        let (near, d) = tree.nearest(target);
        if d < 1e-9 {
            return None;
        }
        let from = tree.points[near as usize];
        let p = saturate(&from, target, self.delta);
        (self.obstacles.point_free(&p, self.inflation) && self.edge(tree, near, &from, &p))
            .then(|| tree.push(p, near))
    }

    /// March `tree` toward `target` in δ steps: the node that reached it
    /// (within δ by a free segment), if one did.
    fn march(&self, tree: &mut SeedTree, target: &Vec3) -> Option<u32> {
        loop {
            let (near, d) = tree.nearest(target);
            let from = tree.points[near as usize];
            if d <= self.delta {
                return self.edge(tree, near, &from, target).then_some(near);
            }
            let p = saturate(&from, target, self.delta);
            if !self.obstacles.point_free(&p, self.inflation) || !self.edge(tree, near, &from, &p) {
                return None;
            }
            tree.push(p, near);
        }
    }
}

impl Rrtx {
    /// Nodes in the two seed trees (0 once a path exists).
    pub fn seed_nodes(&self) -> usize {
        self.seed.as_ref().map_or(0, |s| s.robot.len() + s.goal.len())
    }

    /// Can seed rounds look for a path (none yet, and `connect` on)?
    pub fn can_seek(&self) -> bool {
        self.cfg.connect && !self.has_path()
    }

    /// Forget the seed trees (an obstacle event, or the first path).
    pub(crate) fn drop_seed(&mut self) {
        self.seed = None;
    }

    /// One RRT-Connect round toward `sample` while there is no path: one
    /// tree extends, the other marches to the new node, and the turn
    /// passes. Returns false when seeding does not apply (a path exists, or
    /// `connect` is off), and the caller grows the RRTˣ tree instead. The
    /// robot tree is rooted at the robot's position, target node or not.
    pub(crate) fn connect_round(&mut self, sample: Vec3) -> bool {
        if !self.can_seek() {
            self.drop_seed();
            return false;
        }
        let inflation = self.inflation();
        let robot = self.robot_world;
        let stale = self.seed.as_ref().is_none_or(|s| {
            (s.robot.root() - robot).norm() > 0.5 * self.cfg.delta
                || s.robot.len().max(s.goal.len()) >= self.cfg.seed_max_nodes
        });
        if stale {
            // A robot inside the margin (it deviated, or the margin grew)
            // leaves by its own escape rule, as its edge in the tree does.
            let escape = !self.obstacles.point_free(&robot, inflation);
            let goal = self.graph.get(self.goal).p_world;
            self.seed = Some(Seeds {
                robot: SeedTree::rooted_at(robot, escape),
                goal: SeedTree::rooted_at(goal, false),
                robot_turn: true,
            });
        }
        let Some(mut seeds) = self.seed.take() else { return false };
        let check = StepCheck {
            obstacles: &self.obstacles,
            inflation,
            floor: self.floor(),
            delta: self.cfg.delta,
        };
        let turn = seeds.robot_turn;
        let (a, b) = if turn {
            (&mut seeds.robot, &mut seeds.goal)
        } else {
            (&mut seeds.goal, &mut seeds.robot)
        };
        if let Some(na) = check.extend(a, &sample) {
            let target = a.points[na as usize];
            if let Some(nb) = check.march(b, &target) {
                let (r, g) = if turn { (na, nb) } else { (nb, na) };
                self.splice(&seeds, r, g);
                return true;
            }
        }
        seeds.robot_turn = !turn;
        self.seed = Some(seeds);
        true
    }

    /// Look for a path with the seed trees alone, no RRTˣ growth: for a
    /// tree at its node budget that lost its path (a margin that grew, a
    /// map edit), which would otherwise say "no path" for ever. Returns the
    /// rounds run.
    pub fn seek(&mut self, mut budget: impl Budget) -> usize {
        self.pull_deferred();
        let mut rounds = 0;
        while !self.has_path() {
            let progress =
                StepProgress { iterations: rounds, nodes: self.graph.len(), has_path: false };
            if budget.exhausted(&progress) {
                break;
            }
            let sample = self.uniform_sample();
            if !self.connect_round(sample) {
                break;
            }
            rounds += 1;
        }
        rounds
    }

    /// The trees met at robot-side node `r` and goal-side node `g` (within
    /// δ by a free segment). The goal branch (goal outward to `g`), then
    /// the robot branch (`r` back toward the robot) join the RRTˣ tree,
    /// each node inserted next to the one before it; the robot then takes
    /// its best target among them.
    fn splice(&mut self, seeds: &Seeds, r: u32, g: u32) {
        let mut chain = seeds.goal.branch(g);
        chain.reverse();
        chain.extend(seeds.robot.branch(r));
        let mut prev = self.goal;
        for p in chain {
            self.r = self.ball_radius(self.graph.len());
            match self.insert_node(p, prev, false) {
                Some(v) => {
                    self.rewire_new(v);
                    prev = v;
                }
                None => break,
            }
        }
        self.reduce_inconsistency();
        self.refresh_robot();
    }
}
