//! Dead nodes: nodes whose point an obstacle now covers (within the
//! inflation). Every edge of such a node is blocked, so it can be no one's
//! parent; left in the kd-tree it would still be found as the nearest node
//! to grow from (a wasted collision check and sample) and as a neighbour of
//! every new node nearby. So an obstacle event takes the nodes it covers out
//! of the kd-tree, and an event that frees space (a removal, a move, a
//! smaller margin) puts back those no obstacle covers any more, before their
//! blocked edges are re-checked.
//!
//! A dead node keeps its slot and its edge lists (its ids are referenced
//! from its neighbours' lists): the node count, and with it memory, stays
//! bounded by `max_nodes` however long an obstacle keeps moving.

use super::obstacles::Entry;
use super::rrtx::{arr, Rrtx};

impl Rrtx {
    /// Nodes out of the kd-tree because an obstacle covers them.
    pub fn dead_nodes(&self) -> usize {
        self.dead.len()
    }

    /// Nodes the kd-tree holds: every node but the dead ones.
    pub fn live_nodes(&self) -> usize {
        self.kd.size()
    }

    /// Take the nodes of `region` that `e` covers within `inflation` out of
    /// the kd-tree (never the goal or the robot's node, whose edges the
    /// escape rule may still use). Their edges are blocked already.
    pub(crate) fn bury_covered(&mut self, e: &Entry, inflation: f64, region: &[u32]) {
        for &v in region {
            if v == self.goal || v == self.robot {
                continue;
            }
            let n = self.graph.get(v);
            // Most of the region is beyond the bounding sphere: no exact test.
            let reach = e.bounding_radius + inflation;
            let far = (n.p_world - e.bounding_center_world).norm_squared() >= reach * reach;
            if n.dead || far || e.collider.point_distance(&n.p_world) >= e.inflation(inflation) {
                continue;
            }
            let p = arr(&n.p_world);
            self.kd.remove(&p, v);
            self.graph.get_mut(v).dead = true;
            self.dead.push(v);
        }
    }

    /// Put back into the kd-tree every dead node that no obstacle (and no
    /// arena face) covers any more at the present inflation.
    pub(crate) fn revive_freed(&mut self) {
        let inflation = self.inflation();
        let mut dead = std::mem::take(&mut self.dead);
        dead.retain(|&v| {
            let p_world = self.graph.get(v).p_world;
            if !self.obstacles.point_free(&p_world, inflation) {
                return true;
            }
            self.graph.get_mut(v).dead = false;
            self.kd_add(v);
            false
        });
        self.dead = dead;
    }
}

#[cfg(test)]
mod tests {
    use crate::planner::{PlannerConfig, Rrtx, UntilNodes};
    use rrtqx_common::geometry::{Arena, Obstacle, Shape, Vec3};

    fn open_room() -> Rrtx {
        let arena = Arena { min: [0.0, 0.0, 0.0], max: [6.0, 4.0, 3.0] };
        let mut p = Rrtx::new(
            PlannerConfig::for_arena(&arena),
            arena,
            &[],
            0.2,
            Vec3::new(0.5, 2.0, 1.5),
            Vec3::new(5.5, 2.0, 1.5),
            7,
        )
        .expect("valid problem");
        p.step(UntilNodes { nodes: 3_000, max_iterations: 100_000 });
        p
    }

    /// Nodes the sphere covers, counted over the whole graph.
    fn covered(p: &Rrtx, c: Vec3, reach: f64) -> usize {
        (0..p.node_count() as u32).filter(|&v| (p.node(v).p_world - c).norm() < reach).count()
    }

    #[test]
    fn covered_nodes_leave_the_kd_tree_and_come_back_when_freed() {
        let mut p = open_room();
        let n = p.node_count();
        assert_eq!((p.live_nodes(), p.dead_nodes()), (n, 0));
        let c = Vec3::new(3.0, 2.0, 1.5);
        let reach = 0.5 + p.inflation();
        let inside = covered(&p, c, reach);
        assert!(inside > 20, "{inside} nodes under the sphere");
        p.add_obstacle(Obstacle::new("s", Shape::Sphere { radius: 0.5 }, c)).expect("valid");
        assert_eq!(p.dead_nodes(), inside);
        assert_eq!(p.live_nodes() + p.dead_nodes(), n);
        // Growth never extends from, or links to, a covered node.
        p.step(UntilNodes { nodes: n + 500, max_iterations: 100_000 });
        for v in n as u32..p.node_count() as u32 {
            for (u, _) in p.out_neighbours(v) {
                assert!((p.node(u).p_world - c).norm() >= reach, "new node {v} links to {u}");
            }
        }
        // Moved away: the old spot's nodes are back, the new spot's gone.
        let c2 = Vec3::new(3.0, 0.8, 1.5);
        assert!(p.move_obstacle("s", c2));
        assert_eq!(p.dead_nodes(), covered(&p, c2, reach));
        assert!(p.remove_obstacle("s"));
        assert_eq!((p.live_nodes(), p.dead_nodes()), (p.node_count(), 0));
        // Revived nodes have their edges back: the tree reaches them again.
        p.settle();
        let unreached = (0..p.node_count() as u32).filter(|&v| p.node(v).g.is_infinite()).count();
        assert_eq!(unreached, 0);
    }
}
