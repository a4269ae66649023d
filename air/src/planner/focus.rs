//! Focused repair: the robot's new path found first, by a search from the
//! robot, before RRTˣ re-propagates the orphaned branch.
//!
//! When an obstacle cuts the branch the robot hangs from, RRTˣ resets every
//! orphan and pops, in cost order from the goal, each one cheaper than the
//! robot: in a maze whose goal corridor carries most of the tree that is
//! nearly all of it (17 000 of 20 000 nodes for a drop near the goal), and
//! the robot gets its path only at the end. The robot needs only its own
//! path, so this module searches for it first: A* over the same graph (the
//! out-neighbour edges UpdateLMC offers, blocked ones excluded) from the
//! robot's node, ending at the first node that is not an orphan (its cost
//! to the goal is known and still exact, since an added obstacle only
//! lengthens paths). The heuristic of an orphan is its cost before the
//! event, a lower bound on its cost after it (the graph only lost edges) and
//! consistent (it satisfied the Bellman equation of the larger graph), so
//! the path found is the graph's shortest, the one RRTˣ would settle on.
//! A drop that lengthens the robot's path by a detour Δ makes the search
//! expand only the nodes whose old cost plus distance from the robot is
//! within Δ of the old path.
//!
//! The path's nodes then take their costs and parents from the search and
//! are queued; the other orphans are reset (no parent, infinite cost) and
//! their pull (PropagateDescendants' last part) and ReduceInconsistency wait
//! for the next call that processes the queue, grows the tree, moves the
//! robot or applies an event (`PlannerWork` reads the path first, then
//! settles). A search that exceeds its budget of expansions (no path, or a
//! long detour) is dropped and the event repairs as the paper does.
//!
//! On a tree that was not settled before the event the old costs may be
//! stale, and after a move the space it freed is not yet propagated, so
//! the path found may be a little longer than the settled one; the flight
//! process weighs the two once it has settled.

use super::graph::{INF, NONE};
use super::rrtx::Rrtx;
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// An open node: f = cost from the robot + heuristic, smallest first.
#[derive(Clone, Copy, Debug)]
struct Open {
    f: f64,
    g: f64,
    id: u32,
}

impl PartialEq for Open {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for Open {}
impl PartialOrd for Open {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Open {
    /// Reversed, so the max-heap pops the smallest f; ties on the id keep
    /// the search deterministic.
    fn cmp(&self, other: &Self) -> Ordering {
        other.f.total_cmp(&self.f).then(other.id.cmp(&self.id))
    }
}

/// What the last event's focused search did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FocusReport {
    /// Nodes expanded.
    pub expansions: usize,
    pub outcome: FocusOutcome,
}

/// How a focused search ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FocusOutcome {
    /// The robot's path, taken by the repair.
    Found,
    /// Every node the robot's node can reach was expanded and none has a
    /// path: re-propagation cannot give that node one. The event still
    /// repairs as the paper does, since another node near the robot may
    /// have a path once its orphans have pulled (answering "no path" at
    /// once left 6 of the lab's 51 bench drops without the path the full
    /// repair finds).
    NoPath,
    /// Past the budget: the event repaired as the paper does.
    GaveUp,
    /// No search: the event only added obstacles and the robot's branch
    /// was not cut, so its path stands (nothing got cheaper, and its own
    /// cost did not change) and the whole repair waits like a focused one.
    Uncut,
}

/// The search's buffers, kept between events so a search does not
/// allocate once they have grown.
#[derive(Default)]
pub(crate) struct FocusScratch {
    open: BinaryHeap<Open>,
    /// Cost from the robot's node, valid where `seen` holds the epoch.
    from_robot: Vec<f64>,
    prev: Vec<u32>,
    seen: Vec<u32>,
    epoch: u32,
    /// The path found, robot's node first, with each node's new cost to
    /// the goal; the last entry is the non-orphan it ends at.
    pub(crate) path: Vec<(u32, f64)>,
    /// Expansions of the last search.
    pub(crate) expansions: usize,
    /// The last event's search, if one ran.
    pub(crate) last: Option<FocusReport>,
}

impl FocusScratch {
    /// Heap bytes held by the buffers (capacities).
    pub(crate) fn heap_bytes(&self) -> usize {
        self.open.capacity() * std::mem::size_of::<Open>()
            + self.from_robot.capacity() * 8
            + (self.prev.capacity() + self.seen.capacity()) * 4
            + self.path.capacity() * std::mem::size_of::<(u32, f64)>()
    }

    fn begin(&mut self, n: usize) -> u32 {
        self.open.clear();
        self.path.clear();
        self.expansions = 0;
        self.from_robot.resize(n, INF);
        self.prev.resize(n, NONE);
        self.seen.resize(n, 0);
        self.epoch = self.epoch.wrapping_add(1);
        if self.epoch == 0 {
            self.seen.iter_mut().for_each(|s| *s = 0);
            self.epoch = 1;
        }
        self.epoch
    }
}

impl Rrtx {
    /// The focused search of the last obstacle event (`None`: none ran —
    /// the robot's branch was not cut, or the search is off).
    pub fn last_focus(&self) -> Option<FocusReport> {
        self.focus.last
    }

    /// The search, run with the orphan marks up and the orphans' old costs
    /// still in place, when the robot's node is an orphan: fills
    /// `focus.path` when it finds the path. `None`: no search ran.
    pub(crate) fn focused_search(&mut self) -> Option<FocusOutcome> {
        let start = self.robot;
        // Past the orphans' count the search can only be going through
        // nodes without a path, and the repair it replaces pops at most
        // every orphan. (A cap of an eighth of the orphans gave up 5 of the
        // maze's 44 searches and tripled its p95 without helping the lab.)
        let cap = self.cfg.focus_expansions.min(self.orphans.len());
        if cap == 0 || start == NONE || !self.graph.cost(start).orphan {
            return None;
        }
        let mut s = std::mem::take(&mut self.focus);
        let epoch = s.begin(self.graph.len());
        let costs = &self.graph.costs;
        let nodes = &self.graph.nodes;
        // The search ends at a non-orphan with a path (its cost is exact);
        // it goes through orphans (their old cost as heuristic) and through
        // nodes without a path (0, still a lower bound), so that running
        // out of nodes proves the robot's node has none.
        let ends = |v: u32| {
            let c = &costs[v as usize];
            !c.orphan && c.lmc < INF
        };
        let h = |v: u32| {
            let c = &costs[v as usize];
            let known = if c.orphan { c.g.min(c.lmc) } else { c.lmc };
            if known < INF {
                known
            } else {
                0.0
            }
        };
        s.seen[start as usize] = epoch;
        s.from_robot[start as usize] = 0.0;
        s.prev[start as usize] = NONE;
        s.open.push(Open { f: h(start), g: 0.0, id: start });
        let mut end = None;
        let mut outcome = FocusOutcome::NoPath;
        while let Some(Open { g, id, .. }) = s.open.pop() {
            if g > s.from_robot[id as usize] {
                continue; // a stale entry
            }
            if ends(id) {
                end = Some((id, g + costs[id as usize].lmc));
                outcome = FocusOutcome::Found;
                break;
            }
            s.expansions += 1;
            if s.expansions > cap {
                outcome = FocusOutcome::GaveUp;
                break;
            }
            for e in &nodes[id as usize].nbrs {
                if !e.is_out() || e.d == INF {
                    continue;
                }
                let u = e.id as usize;
                let to_u = g + e.d;
                if s.seen[u] == epoch && to_u >= s.from_robot[u] {
                    continue;
                }
                let hu = h(e.id);
                s.seen[u] = epoch;
                s.from_robot[u] = to_u;
                s.prev[u] = id;
                s.open.push(Open { f: to_u + hu, g: to_u, id: e.id });
            }
        }
        if let Some((last, total)) = end {
            let mut v = last;
            while v != NONE {
                s.path.push((v, total - s.from_robot[v as usize]));
                v = s.prev[v as usize];
            }
            s.path.reverse();
        }
        s.last = Some(FocusReport { expansions: s.expansions, outcome });
        self.focus = s;
        Some(outcome)
    }

    /// After PropagateDescendants reset the orphans: the path's orphans take
    /// the search's parents (back in N+ if CullNeighbors dropped them) and
    /// costs, leave the orphan set, and are queued, so that, popped, they
    /// check their lmc over N+ (UpdateLMC) and offer it to their neighbours
    /// as every orphan does.
    pub(crate) fn apply_focused_path(&mut self) {
        let path = std::mem::take(&mut self.focus.path);
        for w in path.windows(2).rev() {
            let ((v, cost), (parent, _)) = (w[0], w[1]);
            if cost < self.graph.cost(v).lmc {
                self.graph.make_parent_of(parent, v);
                // The pull's CullNeighbors may have dropped the parent from
                // N+(v) since the search used the edge: put it back.
                if let Some(e) = self.graph.get(v).nbrs.iter().find(|e| e.id == parent) {
                    let back = self.graph.get(parent).nbrs[e.mirror()];
                    self.graph.restore_out(&back);
                }
                let c = self.graph.cost_mut(v);
                c.lmc = cost;
                c.orphan = false;
                c.pulled = false;
                let g = c.g;
                self.queue.push(v, g, cost);
            }
        }
        self.focus.path = path;
    }
}
