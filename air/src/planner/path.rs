//! The robot → goal path out of the tree, optional shortcutting (every
//! shortcut segment checked against the inflated map), and read-only views
//! of the graph (tree edges for a decimated snapshot, node states for tests).

use super::graph::{INF, NONE};
use super::rrtx::Rrtx;
use rrtqx_common::geometry::Vec3;

/// A collision-free robot → goal polyline and its length.
#[derive(Clone, Debug, PartialEq)]
pub struct PlannedPath {
    /// Robot position first, goal last (world frame).
    pub waypoints: Vec<Vec3>,
    /// Length of the polyline (m).
    pub cost: f64,
}

/// Length of a polyline.
pub fn polyline_length(waypoints: &[Vec3]) -> f64 {
    waypoints.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
}

/// A read-only view of one node.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NodeInfo<'a> {
    pub p_world: Vec3,
    pub g: f64,
    pub lmc: f64,
    pub parent: Option<u32>,
    pub children: &'a [u32],
}

/// Halvings of the edge past the last vertex in sight (a 64th of it).
const PULL_BISECTIONS: usize = 6;

impl Rrtx {
    /// The best robot → goal path (shortcut when configured), or `None` when
    /// the goal is unreachable at the moment.
    pub fn path(&self) -> Option<PlannedPath> {
        let mut waypoints = self.tree_path()?;
        if self.cfg.shortcut {
            waypoints = self.shortcut(&waypoints);
        }
        let cost = polyline_length(&waypoints);
        Some(PlannedPath { waypoints, cost })
    }

    /// Robot, target, and the target's ancestors up to the goal.
    pub fn tree_path(&self) -> Option<Vec<Vec3>> {
        if !self.has_path() {
            return None;
        }
        let mut out = vec![self.robot_world];
        let mut v = self.robot;
        if (self.graph.get(v).p_world - self.robot_world).norm() > 1e-9 {
            out.push(self.graph.get(v).p_world);
        }
        let mut guard = self.graph.len();
        while v != self.goal {
            v = self.graph.cost(v).parent;
            if v == NONE || guard == 0 {
                return None;
            }
            guard -= 1;
            out.push(self.graph.get(v).p_world);
        }
        if out.len() == 1 {
            out.push(self.graph.get(self.goal).p_world);
        }
        Some(out)
    }

    /// Shortcutting, two passes of [`Self::pull_string`]: the tree path's
    /// corners are cut where the map allows, so the cost read is close to
    /// the shortest path in the tree path's homotopy class.
    fn shortcut(&self, w: &[Vec3]) -> Vec<Vec3> {
        let once = self.pull_string(w);
        self.pull_string(&once)
    }

    /// Greedy forward shortcutting along the polyline: from each kept
    /// waypoint jump to the farthest later vertex reachable by a free
    /// segment (scanning forward until the first blocked one), then on past
    /// it along the next edge, bisected to the farthest point still in
    /// sight ([`PULL_BISECTIONS`] halvings) with `pull_slack_m` more than
    /// the inflation: a vehicle cuts the inside of a corner, toward what the
    /// corner wraps. The new waypoint lies on an edge of the input, so the
    /// rest of that edge stays free.
    fn pull_string(&self, w: &[Vec3]) -> Vec<Vec3> {
        let inflation = self.inflation();
        let free = |a: &Vec3, b: &Vec3| self.obstacles.segment_free(a, b, inflation);
        let slack = self.cfg.pull_slack_m;
        let corner_free =
            |a: &Vec3, b: &Vec3| self.obstacles.segment_free_with_slack(a, b, inflation, slack);
        let mut out = vec![w[0]];
        let mut from = w[0];
        let mut j = 0;
        while j + 1 < w.len() {
            j += 1;
            while j + 1 < w.len() && free(&from, &w[j + 1]) {
                j += 1;
            }
            let mut to = w[j];
            if j + 1 < w.len() {
                let (mut lo, mut hi) = (0.0, 1.0);
                for _ in 0..PULL_BISECTIONS {
                    let t = 0.5 * (lo + hi);
                    if corner_free(&from, &w[j].lerp(&w[j + 1], t)) {
                        lo = t;
                    } else {
                        hi = t;
                    }
                }
                to = w[j].lerp(&w[j + 1], lo);
            }
            out.push(to);
            from = to;
        }
        out
    }

    /// Tree edges (child, parent) in the world frame, for a (decimated)
    /// snapshot: `tree_edges().step_by(k)`.
    pub fn tree_edges(&self) -> impl Iterator<Item = (Vec3, Vec3)> + '_ {
        let g = &self.graph;
        g.nodes
            .iter()
            .zip(&g.costs)
            .filter(|(_, c)| c.parent != NONE)
            .map(|(n, c)| (n.p_world, g.get(c.parent).p_world))
    }

    /// Every tree edge with its node ids: (child, parent, positions).
    pub fn tree_edges_with_ids(&self) -> impl Iterator<Item = (u32, u32, Vec3, Vec3)> + '_ {
        let g = &self.graph;
        g.nodes
            .iter()
            .zip(&g.costs)
            .enumerate()
            .filter(|(_, (_, c))| c.parent != NONE)
            .map(|(i, (n, c))| (i as u32, c.parent, n.p_world, g.get(c.parent).p_world))
    }

    /// The goal node's id (the root).
    pub fn goal_node(&self) -> u32 {
        self.goal
    }

    /// One node's state.
    pub fn node(&self, id: u32) -> NodeInfo<'_> {
        let (n, c) = (self.graph.get(id), self.graph.cost(id));
        NodeInfo {
            p_world: n.p_world,
            g: c.g,
            lmc: c.lmc,
            parent: (c.parent != NONE).then_some(c.parent),
            children: &n.children,
        }
    }

    /// N+(v) with edge costs (`f64::INFINITY` while blocked).
    pub fn out_neighbours(&self, id: u32) -> impl Iterator<Item = (u32, f64)> + '_ {
        let n = self.graph.get(id);
        n.out().map(|e| (e.id, e.d))
    }

    /// N−(v) with edge costs.
    pub fn in_neighbours(&self, id: u32) -> impl Iterator<Item = (u32, f64)> + '_ {
        let n = self.graph.get(id);
        n.nbrs.iter().map(|e| (e.id, e.d))
    }

    /// Is v in the inconsistency queue?
    pub fn in_queue(&self, id: u32) -> bool {
        self.queue.contains(id)
    }

    pub fn queue_len(&self) -> usize {
        self.queue.len()
    }

    /// Bytes held by the planner's graph, kd-tree (estimated: point, item and
    /// a 1/3 leaf slack, plus stems), queue, injected samples, dead list and
    /// scratch, for memory-per-node figures and the memory-flat test.
    /// Capacities, not lengths.
    pub fn memory_bytes(&self) -> usize {
        let nodes = self.graph.heap_bytes();
        let kd = self.graph.len() * (3 * 8 + 4) * 4 / 3 + self.graph.len() / 32 * 16;
        // priority-queue: index map (key u32 + Key 24 B + hash/slot ~16 B) + heap u32.
        let queue = self.queue.capacity() * (4 + 24 + 16 + 8);
        let scratch = self.stamp.capacity() * 4
            + self.region.capacity() * 4
            + self.unpulled.capacity() * 4
            + self.focus.heap_bytes();
        let events = self.pending.capacity() * 24 + self.dead.capacity() * 4;
        nodes + kd + queue + scratch + events
    }

    /// Smallest / largest finite lmc (debug aid).
    pub fn lmc_range(&self) -> (f64, f64) {
        self.graph
            .costs
            .iter()
            .filter(|c| c.lmc < INF)
            .fold((INF, 0.0), |(lo, hi), c| (lo.min(c.lmc), hi.max(c.lmc)))
    }
}
