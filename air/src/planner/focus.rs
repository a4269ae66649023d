//! Focused repair: the robot's new path found first, by a search from the
//! robot, before RRTˣ re-propagates the orphaned branch.
//!
//! When an obstacle cuts the branch the robot hangs from, RRTˣ resets every
//! orphan and pops, in cost order from the goal, each one cheaper than the
//! robot: in a maze whose goal corridor carries most of the tree that is
//! nearly all of it (17 000 of 20 000 nodes for a drop near the goal), and
//! the robot gets its path only at the end. The robot needs only its own
//! path, so this module searches for it first: A* from the robot's node
//! over every neighbour entry of the graph, blocked ones excluded, ending
//! at the first node that is not an orphan (its cost to the goal is known
//! and still exact, since an added obstacle only lengthens paths). The
//! heuristic of an orphan is its cost before the event, weighted by
//! `focus_weight` w (weighted A*: each node is expanded once, even at
//! w = 1, and the path is at most w × the shortest when the heuristic is
//! consistent; the old costs over every entry are so only in practice). On a
//! detour the unweighted search floods every orphan whose old cost plus
//! its distance from the robot is under the detour's cost, which near the
//! robot is nearly all of them; w = 1.1 cuts the lab's expansions to a
//! quarter (BENCHMARKS.md), and the settling that follows the hand-over
//! makes the tree exact again.
//!
//! Every entry, not only N+: a rewire gives u the parent v over any entry
//! of N−(v), but the paper's repair reaches an orphan only over the N+ that
//! CullNeighbors has thinned, so it can miss a shorter path, or any: on the
//! lab's corridor its tree is up to 2 % longer in 7 of 51 drops at 5 000
//! nodes, and at 20 000 one drop that has a path gets none. Searching N+
//! alone was tried first and gave a longer path than the repair in the
//! first drop (`planner_events.rs` checks both). Over every entry the old
//! costs are no longer strictly a lower bound (they were the optimum of
//! the thinner graph), so the path is the shortest only in practice; the
//! flight process weighs the settled path against it.
//!
//! When nothing the robot's node reaches has a path, the search goes on
//! from every other node the robot could take as its target (near it, edge
//! free: what [`Rrtx::refresh_robot`] picks from after a repair), each
//! started at its distance from the robot; a path found that way comes with
//! its new target. Exhausting that too proves the robot has no path. On a
//! drop that seals the robot's side off that proof visits the whole side
//! whatever the order, so past `focus_flood_after` expansions a flood (no
//! costs, no heap, a third of the A*'s time per node) first decides
//! whether anything the robot's node reaches has a path: if nothing does,
//! that proves the robot's own node has none and the other targets are
//! searched as before; if something does, the A* goes on where it
//! stopped. The flood's nodes count against the same budget as the A*'s
//! expansions, so a search that would give up still gives up.
//!
//! The path's nodes then take their costs and parents from the search and
//! are queued; the other orphans are reset (no parent, infinite cost) and
//! their pull (PropagateDescendants' last part) and ReduceInconsistency wait
//! for the next call that processes the queue, grows the tree, moves the
//! robot or applies an event (`PlannerWork` reads the path first, then
//! settles). A search that exceeds its budget of expansions is dropped and
//! the event repairs as the paper does.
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
    /// Nodes expanded by the A*.
    pub expansions: usize,
    /// Nodes the flood visited (0 when the A* ended first).
    pub flooded: usize,
    pub outcome: FocusOutcome,
}

/// How a focused search ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FocusOutcome {
    /// The robot's path, taken by the repair (from a new target when the
    /// robot's node has none).
    Found,
    /// No node the robot could target (its own, or one near it with a free
    /// edge) reaches a node with a path: re-propagation cannot give the
    /// robot one, so it holds without a path and the whole repair waits
    /// like a focused one — unless its own edge is blocked too: then
    /// `refresh_robot` takes another node (or adds one at the robot) and
    /// runs the queue, as after the paper's repair. (Searching from the
    /// robot's node alone and answering "no path" left 6 of the lab's 51
    /// bench drops at 5 000 nodes without the path the full repair finds
    /// from another target.)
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
    /// Cost from the start: 0 at the robot's node, the distance from the
    /// robot at the other targets; valid where `seen` holds the epoch.
    from_robot: Vec<f64>,
    prev: Vec<u32>,
    seen: Vec<u32>,
    /// Expanded in this search (weighted A* closes a node once).
    closed: Vec<u32>,
    /// Visited by this search's flood.
    flooded: Vec<u32>,
    stack: Vec<u32>,
    epoch: u32,
    /// The path found, the robot's target first (its node, or the new
    /// target), with each node's new cost to the goal; the last entry is
    /// the non-orphan it ends at.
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
            + (self.prev.capacity() + self.seen.capacity() + self.closed.capacity()) * 4
            + (self.flooded.capacity() + self.stack.capacity()) * 4
            + self.path.capacity() * std::mem::size_of::<(u32, f64)>()
    }

    fn begin(&mut self, n: usize) -> u32 {
        self.open.clear();
        self.path.clear();
        self.expansions = 0;
        self.from_robot.resize(n, INF);
        self.prev.resize(n, NONE);
        self.seen.resize(n, 0);
        self.closed.resize(n, 0);
        self.flooded.resize(n, 0);
        self.stack.clear();
        self.epoch = self.epoch.wrapping_add(1);
        if self.epoch == 0 {
            self.seen.iter_mut().for_each(|s| *s = 0);
            self.closed.iter_mut().for_each(|s| *s = 0);
            self.flooded.iter_mut().for_each(|s| *s = 0);
            self.epoch = 1;
        }
        self.epoch
    }

    /// Open `v` at cost `g` from the robot, reached from `prev` (`NONE`:
    /// a start), with `f` = g + heuristic.
    fn open_at(&mut self, v: u32, prev: u32, g: f64, f: f64, epoch: u32) {
        let i = v as usize;
        self.seen[i] = epoch;
        self.from_robot[i] = g;
        self.prev[i] = prev;
        self.open.push(Open { f, g, id: v });
    }
}

/// How one call of [`Rrtx::expand`] ended.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Expanded {
    /// At `last`, a non-orphan with a path; `total` is the cost from the
    /// start (see `from_robot`) to the goal.
    Reached { last: u32, total: f64 },
    /// Nothing left to expand: no node reached has a path.
    Exhausted,
    /// Past the cap.
    Capped,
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
    ///
    /// It answers what the full repair and [`refresh_robot`] would: first
    /// from the robot's node, which keeps its place if it gets a path (and
    /// its edge is free); when nothing it reaches has one, from every node
    /// the robot could take as its new target (near it, edge free), each
    /// started at its distance from the robot, so the path found is the
    /// one that minimises |robot − u| + cost(u), as the new target's choice
    /// does. Exhausting both proves the robot has no path.
    ///
    /// [`refresh_robot`]: Rrtx::refresh_robot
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
        if self.is_robot_edge_free(&self.graph.get(start).p_world) {
            s.open_at(start, NONE, 0.0, self.heuristic(start), epoch);
        }
        // Past `focus_flood_after` expansions, first ask whether anything
        // the robot's node reaches has a path at all.
        let flood_after = self.cfg.focus_flood_after;
        let first_cap = if flood_after > 0 { cap.min(flood_after) } else { cap };
        let mut end = self.expand(&mut s, first_cap, epoch);
        let mut flooded = 0;
        if end == Expanded::Capped && first_cap < cap {
            let budget = cap - s.expansions;
            let (found, visited) = self.flood_reaches_path(&mut s, budget, epoch);
            flooded = visited;
            end = match found {
                Some(true) => self.expand(&mut s, cap, epoch),
                Some(false) => {
                    // Proved: the frontier leads nowhere with a path.
                    s.open.clear();
                    Expanded::Exhausted
                }
                None => Expanded::Capped,
            };
        }
        if end == Expanded::Exhausted {
            let mut region = std::mem::take(&mut self.region);
            self.within(&self.robot_world, self.target_radius(), &mut region);
            for &u in &region {
                let p_u = self.graph.get(u).p_world;
                let reached = s.seen[u as usize] == epoch || s.flooded[u as usize] == epoch;
                if !reached && self.is_robot_edge_free(&p_u) {
                    let g = (p_u - self.robot_world).norm();
                    s.open_at(u, NONE, g, g + self.heuristic(u), epoch);
                }
            }
            self.region = region;
            // The flood's nodes spent the same budget.
            end = self.expand(&mut s, cap.saturating_sub(flooded), epoch);
        }
        let outcome = match end {
            Expanded::Reached { last, total } => {
                let mut v = last;
                while v != NONE {
                    s.path.push((v, total - s.from_robot[v as usize]));
                    v = s.prev[v as usize];
                }
                s.path.reverse();
                FocusOutcome::Found
            }
            Expanded::Exhausted => FocusOutcome::NoPath,
            Expanded::Capped => FocusOutcome::GaveUp,
        };
        s.last = Some(FocusReport { expansions: s.expansions, flooded, outcome });
        self.focus = s;
        Some(outcome)
    }

    /// The search's heuristic: `focus_weight` × an orphan's cost before
    /// the event (the optimum of the thinner N+ graph, so over every entry
    /// a lower bound in practice only; after a move not even that), a
    /// non-orphan's cost, 0 for a node without a path. Running out of nodes
    /// proves there is no path whatever the heuristic.
    fn heuristic(&self, v: u32) -> f64 {
        let c = self.graph.cost(v);
        let known = if c.orphan { c.g.min(c.lmc) } else { c.lmc };
        if known < INF {
            self.cfg.focus_weight * known
        } else {
            0.0
        }
    }

    /// Weighted A* from what `s.open` holds until it pops a non-orphan with
    /// a path (its cost is exact: an added obstacle only lengthens paths),
    /// runs out of nodes, or passes `cap` expansions (counted over calls).
    /// A node is expanded once: with w > 1 reopening would re-expand nodes
    /// for a bound the settling restores anyway.
    fn expand(&self, s: &mut FocusScratch, cap: usize, epoch: u32) -> Expanded {
        let costs = &self.graph.costs;
        while let Some(top) = s.open.pop() {
            let Open { g, id, .. } = top;
            if g > s.from_robot[id as usize] || s.closed[id as usize] == epoch {
                continue; // a stale entry, or a node already expanded
            }
            let c = &costs[id as usize];
            if !c.orphan && c.lmc < INF {
                return Expanded::Reached { last: id, total: g + c.lmc };
            }
            if s.expansions >= cap {
                // Left open: a later call with a larger cap goes on from it.
                s.open.push(top);
                return Expanded::Capped;
            }
            s.closed[id as usize] = epoch;
            s.expansions += 1;
            for e in &self.graph.get(id).nbrs {
                if e.d == INF {
                    continue;
                }
                let u = e.id as usize;
                let to_u = g + e.d;
                if s.closed[u] == epoch || (s.seen[u] == epoch && to_u >= s.from_robot[u]) {
                    continue;
                }
                s.open_at(e.id, id, to_u, to_u + self.heuristic(e.id), epoch);
            }
        }
        Expanded::Exhausted
    }

    /// Whether anything the A*'s open nodes reach over free edges, beyond
    /// what it has expanded, is a non-orphan with a path (`None`: more
    /// than `budget` nodes visited without an answer); and how many nodes
    /// that took. A flood (depth first, no costs, no heap): a third of the
    /// A*'s time per node (BENCHMARKS.md), for the drops that seal the
    /// robot's side off, whose proof visits the whole side whatever the
    /// order. The A*'s own state is left as it was, so it can go on.
    fn flood_reaches_path(
        &self,
        s: &mut FocusScratch,
        budget: usize,
        epoch: u32,
    ) -> (Option<bool>, usize) {
        let costs = &self.graph.costs;
        let FocusScratch { open, closed, flooded, stack, .. } = s;
        stack.clear();
        for o in open.iter() {
            let v = o.id as usize;
            if closed[v] != epoch && flooded[v] != epoch {
                flooded[v] = epoch;
                stack.push(o.id);
            }
        }
        let mut visited = 0;
        while let Some(v) = stack.pop() {
            let c = &costs[v as usize];
            if !c.orphan && c.lmc < INF {
                return (Some(true), visited);
            }
            if visited >= budget {
                return (None, visited);
            }
            visited += 1;
            for e in &self.graph.get(v).nbrs {
                let u = e.id as usize;
                if e.d == INF || closed[u] == epoch || flooded[u] == epoch {
                    continue;
                }
                flooded[u] = epoch;
                stack.push(e.id);
            }
        }
        (Some(false), visited)
    }

    /// After PropagateDescendants reset the orphans: the path's orphans take
    /// the search's parents (back in N+ if CullNeighbors dropped them) and
    /// costs, leave the orphan set, and are queued, so that, popped, they
    /// check their lmc over N+ (UpdateLMC) and offer it to their neighbours
    /// as every orphan does.
    pub(crate) fn apply_focused_path(&mut self) {
        let path = std::mem::take(&mut self.focus.path);
        if let Some(&(target, _)) = path.first() {
            self.robot = target;
        }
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
