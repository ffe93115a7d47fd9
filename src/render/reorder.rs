//! The two reorderings of the seed (Steinhurst, Chapter 3).
//!
//! * **Direction-bin reordering** of a tile's final-gather rays: a ray's
//!   world direction is mapped to the unit square by the octahedral map,
//!   quantised to 256 x 256, and ordered along the Morton (Z-order) curve;
//!   the curve is cut into `bins` equal runs. Rays are emitted bin by bin,
//!   in generation order within a bin, so rays with similar directions
//!   from nearby origins follow each other through the BVH and the scene.
//! * **Hashed reordering** of the indirect gathers at `y_i`: the position is
//!   quantised to a grid of cell side `cell`, and the cell hashed (Teschner
//!   et al. 2003: `(x 73856093) ^ (y 19349663) ^ (z 83492791)`) to one of
//!   `queues` queues of `depth` entries. A queue that fills up is drained
//!   whole, one queue at a time; at the end of a tile the others are drained,
//!   fullest first ([`HashQueues`] holds the rule both renderers use). Gathers drained together are near each other in space,
//!   so they share kd-tree nodes and photons in the photon cache.
//!
//! With one bin or one queue the order is unchanged. Either way the image
//! is not: each result is accumulated by its sample index, not by order.

use std::collections::VecDeque;

use glam::Vec3;

use crate::math::{morton2, octahedral};

/// The bin of a unit direction among `bins`.
pub fn direction_bin(d: Vec3, bins: u32) -> u32 {
    if bins <= 1 {
        return 0;
    }
    let (u, v) = octahedral(d);
    let q = |x: f32| ((x * 256.0) as u32).min(255);
    let key = morton2(q(u), q(v)) as u64; // 16 bits
    ((key * bins as u64) >> 16) as u32
}

/// Emission order of rays with directions `dirs`: a permutation of `0..n`.
pub fn direction_bin_order(dirs: &[Vec3], bins: u32) -> Vec<u32> {
    let mut order: Vec<u32> = (0..dirs.len() as u32).collect();
    if bins > 1 {
        order.sort_by_key(|&i| direction_bin(dirs[i as usize], bins)); // stable
    }
    order
}

/// The queue of a gather at `p` among `queues`, for grid cell side `cell`.
pub fn hash_queue(p: Vec3, cell: f32, queues: u32) -> u32 {
    if queues <= 1 {
        return 0;
    }
    let c = (p / cell).floor();
    let (x, y, z) = (c.x as i32 as u32, c.y as i32 as u32, c.z as i32 as u32);
    let h = x.wrapping_mul(73_856_093) ^ y.wrapping_mul(19_349_663) ^ z.wrapping_mul(83_492_791);
    h % queues
}

/// The hashed-reordering queues and their drain rule, shared by the chip's
/// photon gatherer and the functional renderer.
///
/// [bytes] One entry of the hashed-reordering queues: a secondary hit as
/// the photon gatherer keeps it until its gather starts: position,
/// shading normal and outgoing direction (12 bytes each), the final-gather
/// weight (RGB, 12), the irradiance weight (4), the record and sample it
/// belongs to (4), rounded up to 64 for the queue's rows.
pub const HASH_ENTRY_BYTES: u64 = 64;

/// The rule: a queue being drained is drained until it is empty; otherwise
/// the queues that filled are drained whole, in the order they filled;
/// otherwise, when nothing else waits (`quiet`), the fullest queue (the
/// lowest index on ties) is drained, so the tail of a tile is not stranded.
pub struct HashQueues<T> {
    queues: Vec<VecDeque<T>>,
    depth: usize,
    entries: usize,
    /// Queues that filled, in the order they did (each listed once).
    full: VecDeque<usize>,
    draining: Option<usize>,
    pub full_drains: u64,
    pub partial_drains: u64,
    /// [entries] Most entries held at once.
    pub max_entries: u64,
}

impl<T> HashQueues<T> {
    /// `queues` queues (at least 1) of `depth` entries (at least 1).
    pub fn new(queues: u32, depth: u32) -> Self {
        HashQueues {
            queues: (0..queues.max(1)).map(|_| VecDeque::new()).collect(),
            depth: depth.max(1) as usize,
            entries: 0,
            full: VecDeque::new(),
            draining: None,
            full_drains: 0,
            partial_drains: 0,
            max_entries: 0,
        }
    }

    pub fn queue_count(&self) -> u32 {
        self.queues.len() as u32
    }

    /// Entries in all queues.
    pub fn len(&self) -> usize {
        self.entries
    }

    pub fn is_empty(&self) -> bool {
        self.entries == 0
    }

    pub fn has_room(&self, queue: usize) -> bool {
        self.queues[queue].len() < self.depth
    }

    /// Add `item` to `queue`, which must have room.
    pub fn push(&mut self, queue: usize, item: T) {
        debug_assert!(self.has_room(queue));
        self.queues[queue].push_back(item);
        self.entries += 1;
        self.max_entries = self.max_entries.max(self.entries as u64);
        if self.queues[queue].len() == self.depth
            && self.draining != Some(queue)
            && !self.full.contains(&queue)
        {
            self.full.push_back(queue);
        }
    }

    /// Choose the queue to drain if none is being drained (the rule above);
    /// returns whether an entry is ready for [`HashQueues::pop`].
    pub fn select(&mut self, quiet: bool) -> bool {
        if self.draining.is_some() {
            return true;
        }
        if let Some(q) = self.full.pop_front() {
            self.draining = Some(q);
            self.full_drains += 1;
            return true;
        }
        if quiet && self.entries > 0 {
            let q = (0..self.queues.len())
                .max_by_key(|&q| (self.queues[q].len(), std::cmp::Reverse(q)))
                .expect("at least one queue");
            self.draining = Some(q);
            self.partial_drains += 1;
            return true;
        }
        false
    }

    /// The next entry of the queue being drained; call after [`HashQueues::select`] said so.
    pub fn pop(&mut self) -> T {
        let q = self.draining.expect("select chose a queue");
        let item = self.queues[q]
            .pop_front()
            .expect("a drained queue is not empty");
        self.entries -= 1;
        if self.queues[q].is_empty() {
            self.draining = None;
        }
        item
    }
}

/// Processing order of gathers arriving in order at `positions`, under the
/// drain rule of [`HashQueues`]: arrivals never wait, so a queue is drained
/// as soon as it fills, and the rest when all have arrived.
pub fn hashed_order(positions: &[Vec3], cell: f32, queues: u32, depth: u32) -> Vec<u32> {
    let mut hash = HashQueues::new(queues, depth);
    let mut order = Vec::with_capacity(positions.len());
    for (i, &p) in positions.iter().enumerate() {
        let q = hash_queue(p, cell, hash.queue_count()) as usize;
        hash.push(q, i as u32);
        while hash.select(false) {
            order.push(hash.pop());
        }
    }
    while hash.select(true) {
        order.push(hash.pop());
    }
    order
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{Domain, Rng};

    fn is_permutation(order: &[u32], n: usize) -> bool {
        let mut seen = vec![false; n];
        order.len() == n
            && order.iter().all(|&i| {
                let fresh = !seen[i as usize];
                seen[i as usize] = true;
                fresh
            })
    }

    fn random_dirs(n: usize) -> Vec<Vec3> {
        let mut rng = Rng::new(1, Domain::FinalGather, 0, 0);
        (0..n)
            .map(|_| {
                Vec3::new(
                    rng.next_f32() - 0.5,
                    rng.next_f32() - 0.5,
                    rng.next_f32() - 0.5,
                )
                .normalize()
            })
            .collect()
    }

    #[test]
    fn direction_bins_are_a_sorted_permutation() {
        let dirs = random_dirs(1000);
        for bins in [1, 2, 16, 64, 1000] {
            let order = direction_bin_order(&dirs, bins);
            assert!(is_permutation(&order, dirs.len()), "bins {bins}");
            let keys: Vec<u32> = order
                .iter()
                .map(|&i| direction_bin(dirs[i as usize], bins))
                .collect();
            assert!(keys.windows(2).all(|w| w[0] <= w[1]));
            assert!(keys.iter().all(|&k| k < bins));
        }
        assert_eq!(direction_bin_order(&dirs, 1), (0..1000).collect::<Vec<_>>());
        // Opposite directions never share a bin once there are a few.
        assert_ne!(direction_bin(Vec3::Z, 16), direction_bin(-Vec3::Z, 16));
    }

    #[test]
    fn hashed_order_is_a_permutation_grouping_nearby_gathers() {
        let dirs = random_dirs(2000);
        let positions: Vec<Vec3> = dirs.iter().map(|d| *d * 3.0).collect();
        for (queues, depth) in [(1, 1), (1, 64), (8, 4), (64, 16), (256, 1000)] {
            let order = hashed_order(&positions, 0.5, queues, depth);
            assert!(is_permutation(&order, positions.len()), "{queues}x{depth}");
        }
        assert_eq!(
            hashed_order(&positions, 0.5, 1, 64),
            (0..2000).collect::<Vec<_>>()
        );
        // With deep queues, gathers of one queue come out together.
        let order = hashed_order(&positions, 0.5, 16, 100_000);
        let queues: Vec<u32> = order
            .iter()
            .map(|&i| hash_queue(positions[i as usize], 0.5, 16))
            .collect();
        let switches = queues.windows(2).filter(|w| w[0] != w[1]).count();
        assert!(switches < 16, "{switches}");
    }
}
