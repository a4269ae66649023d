//! The inconsistency queue of RRTˣ: nodes keyed `(min(g, lmc), g)` in
//! lexicographic order, smallest first, with decrease/increase-key
//! (`priority-queue`). Ties break on the node index, so the order — and the
//! whole planner — is deterministic.

use priority_queue::PriorityQueue;
use std::cmp::Ordering;
use std::hash::{BuildHasherDefault, Hasher};

/// A queue key. `Ord` is reversed so the max-heap pops the smallest key.
#[derive(Clone, Copy, Debug)]
pub struct Key {
    pub k1: f64,
    pub k2: f64,
    pub id: u32,
}

impl Key {
    pub fn new(g: f64, lmc: f64, id: u32) -> Self {
        Key { k1: g.min(lmc), k2: g, id }
    }
    /// Lexicographic `(k1, k2)` less-than (the paper's key comparison; the id
    /// tie-break is not part of it).
    pub fn less(&self, other: &Key) -> bool {
        self.k1 < other.k1 || (self.k1 == other.k1 && self.k2 < other.k2)
    }
    fn natural(&self, other: &Self) -> Ordering {
        self.k1.total_cmp(&other.k1).then(self.k2.total_cmp(&other.k2)).then(self.id.cmp(&other.id))
    }
}

impl PartialEq for Key {
    fn eq(&self, other: &Self) -> bool {
        self.natural(other) == Ordering::Equal
    }
}
impl Eq for Key {}
impl PartialOrd for Key {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Key {
    fn cmp(&self, other: &Self) -> Ordering {
        other.natural(self)
    }
}

/// A hasher for `u32` node ids (Fibonacci multiply), deterministic.
#[derive(Default, Clone, Copy)]
pub struct IdHasher(u64);

impl Hasher for IdHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0.rotate_left(8) ^ u64::from(b)).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        }
    }
    fn write_u32(&mut self, i: u32) {
        self.0 = u64::from(i).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    }
}

/// The priority queue of inconsistent nodes.
pub struct InconsistencyQueue {
    pq: PriorityQueue<u32, Key, BuildHasherDefault<IdHasher>>,
}

impl Default for InconsistencyQueue {
    fn default() -> Self {
        InconsistencyQueue { pq: PriorityQueue::with_default_hasher() }
    }
}

impl InconsistencyQueue {
    /// Insert `id`, or change its key when it is queued already.
    pub fn push(&mut self, id: u32, g: f64, lmc: f64) {
        self.pq.push(id, Key::new(g, lmc, id));
    }
    /// [`push`](Self::push) each `(id, g, lmc)`; the crate rebuilds the
    /// heap once when that is cheaper than sifting each in.
    pub fn extend(&mut self, items: impl IntoIterator<Item = (u32, f64, f64)>) {
        self.pq.extend(items.into_iter().map(|(id, g, lmc)| (id, Key::new(g, lmc, id))));
    }
    pub fn remove(&mut self, id: u32) {
        self.pq.remove(&id);
    }
    pub fn contains(&self, id: u32) -> bool {
        self.pq.contains(&id)
    }
    pub fn peek(&self) -> Option<Key> {
        self.pq.peek().map(|(_, k)| *k)
    }
    pub fn pop(&mut self) -> Option<u32> {
        self.pq.pop().map(|(id, _)| id)
    }
    pub fn len(&self) -> usize {
        self.pq.len()
    }
    pub fn is_empty(&self) -> bool {
        self.pq.is_empty()
    }
    pub fn capacity(&self) -> usize {
        self.pq.capacity()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pops_smallest_key_lexicographically() {
        let mut q = InconsistencyQueue::default();
        q.push(1, 5.0, 3.0); // (3, 5)
        q.push(2, 3.0, 4.0); // (3, 3)
        q.push(3, f64::INFINITY, 7.0); // (7, inf)
        q.push(3, f64::INFINITY, 1.0); // decrease-key: (1, inf)
        assert_eq!(q.pop(), Some(3));
        assert_eq!(q.pop(), Some(2));
        assert_eq!(q.pop(), Some(1));
        assert!(q.is_empty());
    }
}
