//! The node store of the RRTˣ graph: per node its position, cost-to-goal `g`,
//! one-step look-ahead `lmc`, parent and children (the shortest-path tree
//! rooted at the goal) and the neighbour sets of the paper.
//!
//! Geometry is symmetric (π(v,u) is π(u,v) reversed), so one collision check
//! serves both directions and every edge {v, u} is one [`Nbr`] entry at each
//! end, in one list per node, tagged with the paper's sets it belongs to:
//! - [`ORIG`]: u was found when v was inserted — N0+(v) = N0−(v), never
//!   culled;
//! - [`RUN_IN`] and [`RUN_OUT`]: u was inserted later and took v as an
//!   original neighbour — u ∈ Nr−(v) (kept) and u ∈ Nr+(v) (dropped by
//!   CullNeighbors as the ball shrinks, restored when a rewire needs it).
//!
//! So N−(v) is the whole list and N+(v) the entries tagged ORIG or RUN_OUT.
//! Every entry carries the edge length, `INF` while the edge is blocked.
//! One contiguous list per node is what the repair loops stream through; the
//! three separate sets it replaced cost three cache misses per visit.
//!
//! The costs the repair loops read for every neighbour they visit (g, lmc,
//! parent, orphan mark) live apart from the rest, in a dense array of small
//! [`Cost`] records: at 20 000 nodes it stays in a core's L2 cache, while
//! the neighbour lists (tens of MB) stream past it.

use rrtqx_common::geometry::Vec3;

/// "No node".
pub const NONE: u32 = u32::MAX;
pub const INF: f64 = f64::INFINITY;

/// Tag: u ∈ N0+(v) = N0−(v).
pub const ORIG: u8 = 1;
/// Tag: u ∈ Nr+(v) (culled as the ball shrinks).
pub const RUN_OUT: u8 = 2;
/// Tag: u ∈ Nr−(v).
pub const RUN_IN: u8 = 4;

/// A neighbour entry of v: the other node u, the sets u is in, where the
/// mirror entry (v in u's list) sits, and the edge cost (`INF` when
/// blocked). Lists only grow (culling clears a tag), so the mirror slot
/// never moves: both ends of an edge are reached in O(1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Nbr {
    pub id: u32,
    /// mirror slot << 3 | set tags.
    link: u32,
    pub d: f64,
}

impl Nbr {
    pub fn new(id: u32, sets: u8, mirror: u32, d: f64) -> Self {
        debug_assert!(mirror < 1 << 29 && sets < 8);
        Nbr { id, link: mirror << 3 | u32::from(sets), d }
    }

    /// The set tags (ORIG / RUN_OUT / RUN_IN).
    #[inline]
    pub fn sets(&self) -> u8 {
        (self.link & 7) as u8
    }

    /// The slot of the mirror entry in the other node's list.
    #[inline]
    pub fn mirror(&self) -> usize {
        (self.link >> 3) as usize
    }

    /// In N+(v)?
    #[inline]
    pub fn is_out(&self) -> bool {
        self.link & u32::from(ORIG | RUN_OUT) != 0
    }

    /// CullNeighbors for one entry of v (whose parent is `parent`): leave
    /// Nr+(v) when longer than `r` (blocked counts as longer) and not the
    /// parent. Branch-free: the test is data-dependent.
    #[inline]
    pub fn cull(&mut self, r: f64, parent: u32) {
        let cull = (self.link & u32::from(RUN_OUT) != 0) & (r < self.d) & (self.id != parent);
        self.link &= !(u32::from(RUN_OUT) * u32::from(cull));
    }
}

/// The cost record of a node: what UpdateLMC, Rewire and the queue read.
#[derive(Clone, Copy, Debug)]
pub struct Cost {
    pub g: f64,
    pub lmc: f64,
    pub parent: u32,
    /// Member of the orphan set V_T^c during an obstacle event.
    pub orphan: bool,
    /// An orphan that PropagateDescendants gave the best parent among its
    /// out-neighbours: until it is popped, its lmc needs no UpdateLMC.
    pub pulled: bool,
}

impl Default for Cost {
    fn default() -> Self {
        Cost { g: INF, lmc: INF, parent: NONE, orphan: false, pulled: false }
    }
}

/// One graph node: its place and its sets (its costs are a [`Cost`]).
#[derive(Clone, Debug)]
pub struct Node {
    pub p_world: Vec3,
    pub children: Vec<u32>,
    /// Every neighbour, tagged with its sets (see the module doc).
    pub nbrs: Vec<Nbr>,
    /// Covered by an obstacle and out of the kd-tree (`dead.rs`).
    pub dead: bool,
}

impl Node {
    pub fn new(p_world: Vec3) -> Self {
        Node { p_world, children: Vec::new(), nbrs: Vec::new(), dead: false }
    }

    /// N+(v): the entries tagged ORIG or RUN_OUT.
    pub fn out(&self) -> impl Iterator<Item = &Nbr> {
        self.nbrs.iter().filter(|e| e.is_out())
    }

    /// Heap bytes held by this node's sets (capacities, not lengths).
    pub fn heap_bytes(&self) -> usize {
        self.children.capacity() * std::mem::size_of::<u32>()
            + self.nbrs.capacity() * std::mem::size_of::<Nbr>()
    }
}

/// All nodes, indexed by `u32` ids in insertion order: `nodes[v]` and
/// `costs[v]` describe node v.
#[derive(Default)]
pub struct Graph {
    pub nodes: Vec<Node>,
    pub costs: Vec<Cost>,
}

impl Graph {
    /// Append a node with infinite costs; returns its id.
    pub fn push(&mut self, p_world: Vec3) -> u32 {
        self.nodes.push(Node::new(p_world));
        self.costs.push(Cost::default());
        (self.nodes.len() - 1) as u32
    }

    #[inline]
    pub fn cost(&self, id: u32) -> &Cost {
        &self.costs[id as usize]
    }

    #[inline]
    pub fn cost_mut(&mut self, id: u32) -> &mut Cost {
        &mut self.costs[id as usize]
    }

    /// Heap bytes of the node store: both arrays and every node's sets.
    pub fn heap_bytes(&self) -> usize {
        self.nodes.capacity() * std::mem::size_of::<Node>()
            + self.costs.capacity() * std::mem::size_of::<Cost>()
            + self.nodes.iter().map(Node::heap_bytes).sum::<usize>()
    }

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
        let old = self.cost(child).parent;
        if old == parent {
            return;
        }
        if old != NONE {
            self.remove_child(old, child);
        }
        self.cost_mut(child).parent = parent;
        if parent != NONE {
            self.get_mut(parent).children.push(child);
        }
    }

    /// Detach `child` from its parent, if it has one.
    pub fn clear_parent(&mut self, child: u32) {
        let old = self.cost(child).parent;
        if old != NONE {
            self.remove_child(old, child);
            self.cost_mut(child).parent = NONE;
        }
    }

    fn remove_child(&mut self, parent: u32, child: u32) {
        let c = &mut self.get_mut(parent).children;
        if let Some(i) = c.iter().position(|&x| x == child) {
            c.swap_remove(i);
        }
    }

    /// Append the edge {v, u} of cost `d`, found when v was inserted: u is
    /// an original neighbour of v, and v a running one of u.
    pub fn link(&mut self, v: u32, u: u32, d: f64) {
        let slot_v = self.get(v).nbrs.len() as u32;
        let slot_u = self.get(u).nbrs.len() as u32;
        self.get_mut(v).nbrs.push(Nbr::new(u, ORIG, slot_u, d));
        self.get_mut(u).nbrs.push(Nbr::new(v, RUN_OUT | RUN_IN, slot_v, d));
    }

    /// Set the cost of edge {a, b} at both ends.
    pub fn set_edge_cost(&mut self, a: u32, b: u32, d: f64) {
        if let Some(slot) = self.get(a).nbrs.iter().position(|e| e.id == b) {
            self.set_edge_cost_at(a, slot, d);
        }
    }

    /// Set the cost of the edge in `slot` of v's list at both ends; returns
    /// the other end.
    pub fn set_edge_cost_at(&mut self, v: u32, slot: usize, d: f64) -> u32 {
        let e = &mut self.get_mut(v).nbrs[slot];
        e.d = d;
        let (u, mirror) = (e.id, e.mirror());
        let m = &mut self.get_mut(u).nbrs[mirror];
        debug_assert_eq!(m.id, v, "mirror of {v}'s entry for {u}");
        m.d = d;
        u
    }

    /// v became the parent of u through v's entry `e` for u: put v back into
    /// N+(u) in case CullNeighbors dropped it (an ORIG entry of v means v
    /// sits in u's Nr+; otherwise v is in u's N0+, never culled).
    pub fn restore_out(&mut self, e: &Nbr) {
        if e.sets() & ORIG != 0 {
            self.get_mut(e.id).nbrs[e.mirror()].link |= u32::from(RUN_OUT);
        }
    }
}
