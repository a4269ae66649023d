//! The node store of the RRTˣ graph: per node its position, cost-to-goal `g`,
//! one-step look-ahead `lmc`, parent and children (the shortest-path tree
//! rooted at the goal) and the neighbour sets of the paper.
//!
//! Geometry is symmetric (π(v,u) is π(u,v) reversed), so one collision check
//! serves both directions and the paper's N0+(v) and N0−(v) are the same set,
//! stored once as `orig`. `run_out` is Nr+(v) (culled as the ball shrinks),
//! `run_in` is Nr−(v). N+(v) = orig ∪ run_out, N−(v) = orig ∪ run_in.
//! Every entry carries the edge length, `INF` while the edge is blocked.

use rrtqx_common::geometry::Vec3;

/// "No node".
pub const NONE: u32 = u32::MAX;
pub const INF: f64 = f64::INFINITY;

/// A neighbour entry: the other node and the edge cost (`INF` when blocked).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Nbr {
    pub id: u32,
    pub d: f64,
}

/// One graph node.
#[derive(Clone, Debug)]
pub struct Node {
    pub p_world: Vec3,
    pub g: f64,
    pub lmc: f64,
    pub parent: u32,
    pub children: Vec<u32>,
    /// N0+(v) = N0−(v): neighbours found when v was inserted (never culled).
    pub orig: Vec<Nbr>,
    /// Nr+(v): later nodes that took v as an original neighbour (culled).
    pub run_out: Vec<Nbr>,
    /// Nr−(v): later nodes that took v as an original neighbour.
    pub run_in: Vec<Nbr>,
    /// Member of the orphan set V_T^c during an obstacle event.
    pub orphan: bool,
}

impl Node {
    pub fn new(p_world: Vec3) -> Self {
        Node {
            p_world,
            g: INF,
            lmc: INF,
            parent: NONE,
            children: Vec::new(),
            orig: Vec::new(),
            run_out: Vec::new(),
            run_in: Vec::new(),
            orphan: false,
        }
    }

    /// Heap bytes held by this node's sets (capacities, not lengths).
    pub fn heap_bytes(&self) -> usize {
        self.children.capacity() * std::mem::size_of::<u32>()
            + (self.orig.capacity() + self.run_out.capacity() + self.run_in.capacity())
                * std::mem::size_of::<Nbr>()
    }
}

/// All nodes, indexed by `u32` ids in insertion order.
#[derive(Default)]
pub struct Graph {
    pub nodes: Vec<Node>,
}

impl Graph {
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    #[inline]
    pub fn get(&self, id: u32) -> &Node {
        &self.nodes[id as usize]
    }

    #[inline]
    pub fn get_mut(&mut self, id: u32) -> &mut Node {
        &mut self.nodes[id as usize]
    }

    /// Make `parent` the parent of `child` (detaching it from its old one).
    pub fn make_parent_of(&mut self, parent: u32, child: u32) {
        let old = self.get(child).parent;
        if old == parent {
            return;
        }
        if old != NONE {
            self.remove_child(old, child);
        }
        self.get_mut(child).parent = parent;
        if parent != NONE {
            self.get_mut(parent).children.push(child);
        }
    }

    /// Detach `child` from its parent, if it has one.
    pub fn clear_parent(&mut self, child: u32) {
        let old = self.get(child).parent;
        if old != NONE {
            self.remove_child(old, child);
            self.get_mut(child).parent = NONE;
        }
    }

    fn remove_child(&mut self, parent: u32, child: u32) {
        let c = &mut self.get_mut(parent).children;
        if let Some(i) = c.iter().position(|&x| x == child) {
            c.swap_remove(i);
        }
    }

    /// Set the cost of edge {a, b} in every set of both ends that holds it.
    pub fn set_edge_cost(&mut self, a: u32, b: u32, d: f64) {
        for (x, y) in [(a, b), (b, a)] {
            let n = self.get_mut(x);
            for list in [&mut n.orig, &mut n.run_out, &mut n.run_in] {
                for e in list.iter_mut().filter(|e| e.id == y) {
                    e.d = d;
                }
            }
        }
    }

    /// The cost of the edge v → u as v sees it (any of its sets), if known.
    pub fn edge_cost(&self, v: u32, u: u32) -> Option<f64> {
        let n = self.get(v);
        n.orig.iter().chain(&n.run_out).chain(&n.run_in).find(|e| e.id == u).map(|e| e.d)
    }

    /// Is u in N+(v) = orig ∪ run_out?
    pub fn is_out_neighbour(&self, v: u32, u: u32) -> bool {
        let n = self.get(v);
        n.orig.iter().chain(&n.run_out).any(|e| e.id == u)
    }
}
