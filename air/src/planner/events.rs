//! Obstacle events of RRTˣ: AddNewObstacle (block edges, VerrifyOrphan,
//! PropagateDescendants, covered nodes out of the kd-tree), RemoveObstacle (re-check blocked edges,
//! UpdateLMC, inject samples into the freed region), moving an obstacle
//! (remove + add in one repair) and changing the kinodynamic margin (re-runs
//! the events for every obstacle and for the arena faces).

use super::error::PlanError;
use super::focus::{FocusOutcome, FocusReport};
use super::graph::{Cost, INF, NONE};
use super::obstacles::{segment_hits, Entry};
use super::rrtx::Rrtx;
use rrtqx_common::geometry::{Obstacle, Vec3};

/// Injected samples are kept for at most this many freed regions.
pub const MAX_PENDING_EVENTS: usize = 16;

impl Rrtx {
    /// Injected samples not yet used (at most
    /// [`MAX_PENDING_EVENTS`] × `inject_samples`).
    pub fn pending_samples(&self) -> usize {
        self.pending.len()
    }

    /// Add an obstacle, or replace the one with the same id (upsert), and
    /// repair the tree.
    pub fn add_obstacle(&mut self, obstacle: Obstacle) -> Result<(), PlanError> {
        if !obstacle.shape.is_valid() || !obstacle.center.iter().all(|c| c.is_finite()) {
            return Err(PlanError::BadObstacle(obstacle.id));
        }
        let removed = self.obstacles.remove(&obstacle.id);
        self.obstacles.insert(obstacle.clone());
        let added = self.obstacles.get(&obstacle.id).cloned();
        self.apply_events(removed.as_slice(), added.as_slice(), self.inflation());
        Ok(())
    }

    /// Remove an obstacle and repair; `false` if the id is unknown.
    pub fn remove_obstacle(&mut self, id: &str) -> bool {
        match self.obstacles.remove(id) {
            Some(e) => {
                self.apply_events(std::slice::from_ref(&e), &[], self.inflation());
                true
            }
            None => false,
        }
    }

    /// Move an obstacle's centre and repair; `false` if the id is unknown.
    pub fn move_obstacle(&mut self, id: &str, center_world: Vec3) -> bool {
        let Some(e) = self.obstacles.get(id) else {
            return false;
        };
        let mut o = e.obstacle.clone();
        o.center = center_world.into();
        self.add_obstacle(o).is_ok()
    }

    /// The kinodynamic margin (inflation = vehicle radius + margin).
    pub fn margin(&self) -> f64 {
        self.margin
    }

    /// Change the kinodynamic margin: raising it re-runs AddNewObstacle for
    /// every obstacle (and blocks edges of nodes now too close to an arena
    /// face); lowering it re-runs RemoveObstacle likewise.
    pub fn set_margin(&mut self, margin: f64) -> Result<(), PlanError> {
        if !(margin.is_finite() && margin >= 0.0) {
            return Err(PlanError::Inflation(margin));
        }
        let old = self.inflation();
        self.margin = margin;
        let new = self.inflation();
        let entries: Vec<Entry> = self.obstacles.iter().cloned().collect();
        if new > old {
            self.apply_events(&[], &entries, old);
        } else if new < old {
            self.apply_events(&entries, &[], old);
        }
        Ok(())
    }

    /// One repair: re-check blocked edges near `removed`, block edges hitting
    /// `added`, follow an inflation change from `old_inflation` at the arena
    /// faces, then UpdateLMC, PropagateDescendants, VerrifyQueue(robot),
    /// ReduceInconsistency.
    ///
    /// When the event orphans the robot's node, its path is found first,
    /// or proved not to exist (`focus.rs`), and ReduceInconsistency is left
    /// to the next call that runs it (growth, the robot's move,
    /// [`settle`](Self::settle)): on a settled tree the path read right
    /// after is the one the repair would settle on, or shorter.
    fn apply_events(&mut self, removed: &[Entry], added: &[Entry], old_inflation: f64) {
        self.pull_deferred();
        self.focus.last = None;
        // The seed tree's edges were checked against the old map.
        self.drop_seed();
        let inflation = self.inflation();
        if !removed.is_empty() || old_inflation > inflation {
            // Back into the kd-tree first, so the re-check below finds them.
            self.revive_freed();
        }
        let mut changed = Vec::new();
        for e in removed {
            self.unblock_near(e, old_inflation, &mut changed);
            if old_inflation == inflation {
                self.inject_samples(e, old_inflation);
            }
        }
        if old_inflation > inflation {
            self.unblock_walls(old_inflation, &mut changed);
        }
        for e in added {
            self.block_near(e, inflation);
        }
        if old_inflation < inflation {
            self.block_walls();
        }
        for &v in &changed {
            if !self.graph.cost(v).orphan && v != self.goal {
                self.update_lmc(v);
                let n = self.graph.cost(v);
                if n.g - n.lmc > self.cfg.epsilon {
                    self.verify_queue(v);
                }
            }
        }
        let only_added = removed.is_empty() && old_inflation <= inflation;
        let focused = self.propagate_descendants(only_added);
        if self.robot != NONE {
            self.verify_queue(self.robot);
        }
        if !focused {
            self.reduce_inconsistency();
        }
        self.refresh_robot();
    }

    /// Nodes whose edges may pass within `inflation` of `e` into `region`.
    fn region_around(&mut self, e: &Entry, inflation: f64) -> Vec<u32> {
        let mut region = std::mem::take(&mut self.region);
        let radius = e.bounding_radius + inflation + 0.5 * self.max_edge + 1e-9;
        self.within(&e.bounding_center_world, radius, &mut region);
        region.sort_unstable();
        region
    }

    /// Edges {v, u} (each once) incident to `region` for which `pick` holds,
    /// as (v, slot of u in v's list).
    fn region_edges(
        &mut self,
        region: &[u32],
        mut pick: impl FnMut(&Vec3, &Vec3, f64) -> bool,
    ) -> Vec<(u32, usize)> {
        let epoch = self.new_epoch();
        for &v in region {
            self.stamp[v as usize] = epoch;
        }
        let mut out = Vec::new();
        for &v in region {
            let n = self.graph.get(v);
            for (slot, e) in n.nbrs.iter().enumerate() {
                // An edge inside the region is handled from its smaller end.
                if self.stamp[e.id as usize] == epoch && e.id < v {
                    continue;
                }
                if pick(&n.p_world, &self.graph.get(e.id).p_world, e.d) {
                    out.push((v, slot));
                }
            }
        }
        out
    }

    /// AddNewObstacle's first half: block edges hitting `e` and mark the
    /// nodes whose parent edge broke (VerrifyOrphan).
    fn block_near(&mut self, e: &Entry, inflation: f64) {
        let region = self.region_around(e, inflation);
        let hits = self.region_edges(&region, |a, b, d| {
            d < INF && segment_hits(e, a, b, e.inflation(inflation))
        });
        for (v, slot) in hits {
            let u = self.graph.set_edge_cost_at(v, slot, INF);
            self.orphan_if_parent_edge(v, u);
        }
        self.bury_covered(e, inflation, &region);
        self.region = region;
    }

    fn block_edge(&mut self, v: u32, u: u32) {
        self.graph.set_edge_cost(v, u, INF);
        self.orphan_if_parent_edge(v, u);
    }

    /// VerrifyOrphan for whichever end of the just-blocked edge {v, u} had
    /// it as its parent edge.
    fn orphan_if_parent_edge(&mut self, v: u32, u: u32) {
        if self.graph.cost(v).parent == u {
            self.verify_orphan(v);
        }
        if self.graph.cost(u).parent == v {
            self.verify_orphan(u);
        }
    }

    /// Block every edge of nodes now closer than the inflation to an arena
    /// face.
    fn block_walls(&mut self) {
        let inflation = self.inflation();
        for v in 0..self.graph.len() as u32 {
            if self.obstacles.in_arena(&self.graph.get(v).p_world, inflation) {
                continue;
            }
            let n = self.graph.get(v);
            let ids: Vec<u32> = n.nbrs.iter().filter(|e| e.d < INF).map(|e| e.id).collect();
            for u in ids {
                self.block_edge(v, u);
            }
        }
    }

    /// RemoveObstacle's first half: blocked edges that passed within
    /// `inflation` of `e` and are now free get their length back.
    fn unblock_near(&mut self, e: &Entry, inflation: f64, changed: &mut Vec<u32>) {
        let region = self.region_around(e, inflation);
        let now = self.inflation();
        let hits = self.region_edges(&region, |a, b, d| {
            d == INF && segment_hits(e, a, b, e.inflation(inflation))
        });
        self.region = region;
        for (v, slot) in hits {
            let u = self.graph.get(v).nbrs[slot].id;
            let (a, b) = (self.graph.get(v).p_world, self.graph.get(u).p_world);
            if self.obstacles.segment_free(&a, &b, now) {
                self.graph.set_edge_cost_at(v, slot, (a - b).norm());
                changed.push(v);
                changed.push(u);
            }
        }
    }

    /// After the inflation shrank from `old`: re-check blocked edges of nodes
    /// that were too close to an arena face.
    fn unblock_walls(&mut self, old: f64, changed: &mut Vec<u32>) {
        let now = self.inflation();
        for v in 0..self.graph.len() as u32 {
            if self.obstacles.in_arena(&self.graph.get(v).p_world, old) {
                continue;
            }
            let n = self.graph.get(v);
            let ids: Vec<u32> = n.nbrs.iter().filter(|e| e.d == INF).map(|e| e.id).collect();
            for u in ids {
                let (a, b) = (self.graph.get(v).p_world, self.graph.get(u).p_world);
                if self.obstacles.segment_free(&a, &b, now) {
                    self.graph.set_edge_cost(v, u, (a - b).norm());
                    changed.push(v);
                    changed.push(u);
                }
            }
        }
    }

    /// Queue samples inside the region `e` (inflated) used to occupy.
    fn inject_samples(&mut self, e: &Entry, inflation: f64) {
        let (free_lo, free_hi) = self.obstacles.free_box(self.inflation());
        let lo = e.lo_world - Vec3::repeat(inflation);
        let hi = e.hi_world + Vec3::repeat(inflation);
        for _ in 0..self.cfg.inject_samples {
            let mut p = Vec3::zeros();
            for i in 0..3 {
                let (l, h) = (lo[i].max(free_lo[i]), hi[i].min(free_hi[i]));
                p[i] = if h > l {
                    use rand::RngExt;
                    self.rng.random_range(l..h)
                } else {
                    0.5 * (l + h)
                };
            }
            self.pending.push_back(p);
        }
        // Injected samples are used before random ones, but only while the
        // tree grows: past max_nodes a tracked obstacle moving all the time
        // would queue them for ever. Keep the newest (the freed region the
        // vehicle is nearest to in time).
        let cap = MAX_PENDING_EVENTS * self.cfg.inject_samples;
        while self.pending.len() > cap {
            self.pending.pop_front();
        }
    }

    /// VerrifyOrphan: take v out of the queue and into the orphan set.
    pub(crate) fn verify_orphan(&mut self, v: u32) {
        self.queue.remove(v);
        let n = self.graph.cost_mut(v);
        if !n.orphan {
            n.orphan = true;
            self.orphans.push(v);
        }
    }

    /// PropagateDescendants: orphan every descendant of an orphan, reset the
    /// orphans (g = lmc = ∞, no parent), then give each orphan the best of
    /// its non-orphan out-neighbours as parent and queue it (g = ∞).
    ///
    /// The paper instead queues every non-orphan out-neighbour of an orphan
    /// with g ← ∞, so that when popped it offers itself to the orphans
    /// around it. Pulling from the orphan's side reaches the same lmc over
    /// N+ — the non-orphans' costs are untouched by the event, and every
    /// later fall reaches the orphans by a rewire — without queueing and
    /// popping the ring of non-orphans around the orphaned region, which was
    /// half the repair's work.
    ///
    /// The robot's path is searched for once the orphans are known and
    /// before they are reset (`focus.rs`); returns whether it answered
    /// (the path applied, or proved that there is none), leaving the rest
    /// to the next processing of the queue — as it does when `only_added`
    /// obstacles left the robot's branch whole.
    pub(crate) fn propagate_descendants(&mut self, only_added: bool) -> bool {
        if self.orphans.is_empty() {
            return false;
        }
        let mut orphans = std::mem::take(&mut self.orphans);
        let mut i = 0;
        while i < orphans.len() {
            let v = orphans[i];
            for k in 0..self.graph.get(v).children.len() {
                let c = self.graph.get(v).children[k];
                if !self.graph.cost(c).orphan {
                    self.graph.cost_mut(c).orphan = true;
                    self.queue.remove(c);
                    orphans.push(c);
                }
            }
            i += 1;
        }
        self.orphans = orphans;
        let robot_cut = self.robot != NONE && self.graph.cost(self.robot).orphan;
        let deferrable = only_added && self.cfg.focus_expansions > 0;
        let search = if deferrable && self.robot != NONE && !robot_cut {
            self.focus.last =
                Some(FocusReport { expansions: 0, flooded: 0, outcome: FocusOutcome::Uncut });
            Some(FocusOutcome::Uncut)
        } else {
            self.focused_search()
        };
        let mut orphans = std::mem::take(&mut self.orphans);
        // Reset. An orphan's parent is an orphan too unless v is where the
        // tree was cut, so only there is v taken out of a child set; the
        // orphans' own child sets are emptied whole.
        for &v in &orphans {
            let parent = self.graph.cost(v).parent;
            if parent != NONE && !self.graph.cost(parent).orphan {
                self.graph.clear_parent(v);
            }
            *self.graph.cost_mut(v) = Cost { orphan: true, ..Cost::default() };
        }
        for &v in &orphans {
            self.graph.get_mut(v).children.clear();
        }
        let answered = matches!(
            search,
            Some(FocusOutcome::Found | FocusOutcome::Uncut | FocusOutcome::NoPath)
        );
        if answered {
            // The robot's path (or that it has none) is known: the other
            // orphans, reset (no parent, infinite cost) and still marked,
            // pull when the queue is next processed.
            if search == Some(FocusOutcome::Found) {
                self.apply_focused_path();
            }
            self.unpulled.extend_from_slice(&orphans);
        } else {
            self.pull(&orphans);
        }
        orphans.clear();
        self.orphans = orphans;
        answered
    }

    /// Each reset orphan takes the best parent among its non-orphan
    /// out-neighbours and, with one, is queued. The orphan marks stay up
    /// while the orphans pull (UpdateLMC skips orphans), so no orphan pulls
    /// from another.
    fn pull(&mut self, orphans: &[u32]) {
        for &v in orphans {
            self.update_lmc(v);
        }
        for &v in orphans {
            let n = self.graph.cost_mut(v);
            n.orphan = false;
            n.pulled = n.lmc < INF;
        }
        // Queued at once: one heap build instead of a sift per orphan.
        let costs = &self.graph.costs;
        self.queue.extend(orphans.iter().filter_map(|&v| {
            let c = &costs[v as usize];
            c.pulled.then_some((v, c.g, c.lmc))
        }));
    }

    /// The pull a focused repair left for later (the path's own nodes
    /// excepted: they have their costs): run before anything processes the
    /// queue, grows the tree, moves the robot or applies the next event.
    pub(crate) fn pull_deferred(&mut self) {
        if self.unpulled.is_empty() {
            return;
        }
        let mut orphans = std::mem::take(&mut self.unpulled);
        orphans.retain(|&v| self.graph.cost(v).orphan);
        self.pull(&orphans);
        orphans.clear();
        self.unpulled = orphans;
    }
}
