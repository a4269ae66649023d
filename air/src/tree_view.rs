//! What the viewer is sent of the RRTˣ tree: a stable, decimated selection
//! of its edges (those of every `stride`-th node), sent as deltas — edges
//! added or changed and edges removed since the last message — with a full
//! snapshot after a reset (a new goal) or on request. Pure: edges in,
//! [`TreeUpdate`] out.

use rrtqx_common::geometry::Vec3;
use rrtqx_common::msg::TreeUpdate;
use std::collections::HashMap;

/// One edge of the tree: child node id, parent node id, their positions.
pub type TreeEdge = (u32, u32, Vec3, Vec3);

fn f32s(p: &Vec3) -> [f32; 3] {
    [p.x as f32, p.y as f32, p.z as f32]
}

pub struct TreeView {
    stride: u32,
    /// What the viewer has: child id → (parent id, child position).
    sent: HashMap<u32, (u32, [f32; 3])>,
    full_next: bool,
}

impl TreeView {
    /// Show the edges of every `stride`-th node.
    pub fn new(stride: u32) -> TreeView {
        TreeView { stride: stride.max(1), sent: HashMap::new(), full_next: true }
    }

    /// The next update is a full snapshot (a new tree).
    pub fn reset(&mut self) {
        self.sent.clear();
        self.full_next = true;
    }

    fn selected<'a>(
        &self,
        edges: impl Iterator<Item = TreeEdge> + 'a,
    ) -> impl Iterator<Item = TreeEdge> + 'a {
        let stride = self.stride;
        edges.filter(move |(child, ..)| child % stride == 0)
    }

    /// The delta since the last update (`None`: nothing changed).
    pub fn update(
        &mut self,
        stamp_s: f64,
        nodes: usize,
        edges: impl Iterator<Item = TreeEdge>,
    ) -> Option<TreeUpdate> {
        let full = std::mem::take(&mut self.full_next);
        let mut upserts = Vec::new();
        let mut now: HashMap<u32, (u32, [f32; 3])> = HashMap::with_capacity(self.sent.len());
        for (child, parent, p_child, p_parent) in self.selected(edges) {
            let key = (parent, f32s(&p_child));
            if full || self.sent.get(&child) != Some(&key) {
                upserts.push((child, [f32s(&p_child), f32s(&p_parent)]));
            }
            now.insert(child, key);
        }
        let mut removed: Vec<u32> =
            self.sent.keys().filter(|c| !now.contains_key(c)).copied().collect();
        removed.sort_unstable();
        self.sent = now;
        if !full && upserts.is_empty() && removed.is_empty() {
            return None;
        }
        Some(TreeUpdate {
            stamp_s,
            nodes: nodes as u32,
            full,
            upserts,
            removed: if full { Vec::new() } else { removed },
        })
    }

    /// A full snapshot of the selection, for a viewer that asks; the
    /// stream of deltas is not disturbed.
    pub fn snapshot(
        &self,
        stamp_s: f64,
        nodes: usize,
        edges: impl Iterator<Item = TreeEdge>,
    ) -> TreeUpdate {
        let upserts = self.selected(edges).map(|(c, _, a, b)| (c, [f32s(&a), f32s(&b)])).collect();
        TreeUpdate { stamp_s, nodes: nodes as u32, full: true, upserts, removed: Vec::new() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn edge(child: u32, parent: u32) -> TreeEdge {
        (child, parent, Vec3::new(child as f64, 0.0, 0.0), Vec3::new(parent as f64, 0.0, 0.0))
    }

    /// Apply updates the way a viewer does.
    fn apply(view: &mut HashMap<u32, [[f32; 3]; 2]>, u: &TreeUpdate) {
        if u.full {
            view.clear();
        }
        for r in &u.removed {
            view.remove(r);
        }
        for (c, e) in &u.upserts {
            view.insert(*c, *e);
        }
    }

    #[test]
    fn deltas_rebuild_the_selection_and_a_reset_sends_it_whole() {
        let mut tv = TreeView::new(2);
        let mut viewer = HashMap::new();
        let first = tv.update(0.0, 6, [edge(2, 0), edge(3, 0), edge(4, 2)].into_iter()).unwrap();
        assert!(first.full);
        assert_eq!(first.upserts.len(), 2, "node 3 is not selected");
        apply(&mut viewer, &first);
        assert!(tv.update(0.5, 6, [edge(2, 0), edge(3, 0), edge(4, 2)].into_iter()).is_none());
        // Node 4 rewired to 0, node 2 lost its parent, node 6 is new.
        let d = tv.update(1.0, 7, [edge(4, 0), edge(6, 4)].into_iter()).unwrap();
        assert!(!d.full);
        assert_eq!(d.removed, vec![2]);
        assert_eq!(d.upserts.iter().map(|u| u.0).collect::<Vec<_>>(), vec![4, 6]);
        apply(&mut viewer, &d);
        let whole = tv.snapshot(1.0, 7, [edge(4, 0), edge(6, 4)].into_iter());
        let mut fresh = HashMap::new();
        apply(&mut fresh, &whole);
        assert_eq!(viewer, fresh, "deltas and a snapshot agree");
        tv.reset();
        assert!(tv.update(2.0, 7, [edge(4, 0), edge(6, 4)].into_iter()).unwrap().full);
    }
}
