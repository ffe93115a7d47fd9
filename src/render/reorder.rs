//! The two reorderings of the seed (Steinhurst, Chapter 3).
//!
//! * **Direction-bin reordering** of a tile's final-gather rays: a ray's
//!   world direction is mapped to the unit square by the octahedral map,
//!   quantised to 256 x 256, and ordered along the Morton (Z-order) curve;
//!   the curve is cut into `bins` equal runs. Rays are emitted bin by bin,
//!   in generation order within a bin, so rays with similar directions
//!   from nearby origins follow each other through the BVH and the scene.
//!   By default the rays are generated bin by bin, drawn again in one pass
//!   per bin ([`crate::render::final_gather::BinPasses`]), so no ray
//!   waits; [`binned_order`] is the baseline that sorts rays drawn once
//!   (`reorder.binning = sort`).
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
use serde::Serialize;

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

/// [bytes] One final-gather ray waiting in a direction bin: octahedral
/// direction (4), weight (3 x 16-bit), irradiance weight (2), point (2),
/// sample (2).
pub const BINNED_RAY_BYTES: u64 = 16;

/// A tile's rays in emission order, and what the bins held on the way.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct BinnedOrder {
    /// A permutation of `0..n`: the generation index of each ray emitted.
    pub order: Vec<u32>,
    /// [rays] Rays in the bins when each emitted ray leaves (itself
    /// included), in emission order.
    pub held: Vec<u32>,
}

impl BinnedOrder {
    /// [rays] The most the bins held.
    pub fn peak(&self) -> u32 {
        self.held.iter().copied().max().unwrap_or(0)
    }
}

/// Emission order of rays generated in order with directions `dirs`, into
/// `bins` direction bins of `depth` rays each (`None`: unbounded).
///
/// A ray goes into its bin as it is generated; a bin that fills is
/// emitted whole, at once; when all rays are generated the other bins are
/// emitted in bin order. Unbounded, that is a stable sort by bin, with
/// every ray generated before the first leaves (the whole tile held). With
/// one bin nothing waits: each ray leaves as it is generated.
pub fn binned_order(dirs: &[Vec3], bins: u32, depth: Option<u32>) -> BinnedOrder {
    let n = dirs.len();
    if bins <= 1 {
        return BinnedOrder {
            order: (0..n as u32).collect(),
            held: vec![1; n],
        };
    }
    let depth = depth.map_or(usize::MAX, |d| d.max(1) as usize);
    let mut queues: Vec<Vec<u32>> = vec![Vec::new(); bins as usize];
    let mut out = BinnedOrder {
        order: Vec::with_capacity(n),
        held: Vec::with_capacity(n),
    };
    let mut holding = 0u32;
    let emit = |queue: &mut Vec<u32>, holding: &mut u32, out: &mut BinnedOrder| {
        for i in queue.drain(..) {
            out.order.push(i);
            out.held.push(*holding);
            *holding -= 1;
        }
    };
    for (i, &d) in dirs.iter().enumerate() {
        let b = direction_bin(d, bins) as usize;
        queues[b].push(i as u32);
        holding += 1;
        if queues[b].len() >= depth {
            emit(&mut queues[b], &mut holding, &mut out);
        }
    }
    for q in &mut queues {
        emit(q, &mut holding, &mut out);
    }
    out
}

/// Emission order of rays with directions `dirs` into unbounded bins: a
/// permutation of `0..n` (a stable sort by bin).
pub fn direction_bin_order(dirs: &[Vec3], bins: u32) -> Vec<u32> {
    binned_order(dirs, bins, None).order
}

/// Peak and mean bytes of one reorder buffer over a frame, in every mode:
/// the most it held and the mean of what it held at each step (a ray or a
/// gather leaving it).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, schemars::JsonSchema)]
pub struct BufferUse {
    /// [bytes] What the buffer may hold (`None`: unbounded).
    pub capacity_bytes: Option<u64>,
    /// [bytes] Most held at once.
    pub peak_bytes: u64,
    /// [bytes] Mean held, over the steps.
    pub mean_bytes: f64,
    /// [entries x steps] Sum over the steps of the entries held.
    #[serde(skip)]
    pub held_sum: u64,
    /// Steps: entries that left the buffer.
    #[serde(skip)]
    pub steps: u64,
    /// [bytes] One entry.
    #[serde(skip)]
    pub entry_bytes: u64,
}

impl BufferUse {
    pub fn new(entry_bytes: u64, capacity_bytes: Option<u64>) -> Self {
        BufferUse {
            capacity_bytes,
            entry_bytes,
            ..BufferUse::default()
        }
    }

    /// One entry left while the buffer held `held` entries (itself included).
    #[inline]
    pub fn step(&mut self, held: u64) {
        self.held_sum += held;
        self.steps += 1;
        self.peak_bytes = self.peak_bytes.max(held * self.entry_bytes);
    }

    pub fn add(&mut self, o: &BufferUse) {
        self.held_sum += o.held_sum;
        self.steps += o.steps;
        self.peak_bytes = self.peak_bytes.max(o.peak_bytes);
        self.finish();
    }

    /// Set the mean from the sums.
    pub fn finish(&mut self) {
        self.mean_bytes = if self.steps == 0 {
            0.0
        } else {
            self.held_sum as f64 * self.entry_bytes as f64 / self.steps as f64
        };
    }
}

/// The on-chip reorder storage of a frame in the functional and memory
/// modes, against `reorder.storage_kib` (timing mode reports the same two
/// buffers under the controller and the photon gatherer, per cycle).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, schemars::JsonSchema)]
pub struct ReorderStorage {
    /// [bytes] `reorder.storage_kib`, or `None` when unset.
    pub budget_bytes: Option<u64>,
    /// The direction bins' final-gather rays waiting to be cast (one tile's).
    pub binned_rays: BufferUse,
    /// The hashed queues' gathers.
    pub hash_queues: BufferUse,
}

impl ReorderStorage {
    pub fn new(config: &crate::config::Config) -> Self {
        let r = &config.reorder;
        let tiles = config.controller.tiles_in_flight;
        ReorderStorage {
            budget_bytes: (r.storage_kib > 0).then(|| r.storage_kib as u64 * 1024),
            binned_rays: BufferUse::new(
                BINNED_RAY_BYTES,
                if r.order.uses_bins() && !r.bins_hold_rays() {
                    // Regenerated bins hold no ray.
                    Some(0)
                } else {
                    r.bin_depth(tiles)
                        .map(|d| d as u64 * r.bins() as u64 * BINNED_RAY_BYTES)
                },
            ),
            hash_queues: BufferUse::new(HASH_ENTRY_BYTES, Some(r.storage_bytes())),
        }
    }

    pub fn add(&mut self, o: &ReorderStorage) {
        self.binned_rays.add(&o.binned_rays);
        self.hash_queues.add(&o.hash_queues);
    }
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
/// as soon as it fills, and the rest when all have arrived. Each gather
/// leaving is a step of `usage`.
pub fn hashed_order_counted(
    positions: &[Vec3],
    cell: f32,
    queues: u32,
    depth: u32,
    usage: &mut BufferUse,
) -> Vec<u32> {
    let mut hash = HashQueues::new(queues, depth);
    let mut order = Vec::with_capacity(positions.len());
    let mut pop = |hash: &mut HashQueues<u32>, order: &mut Vec<u32>| {
        usage.step(hash.len() as u64);
        order.push(hash.pop());
    };
    for (i, &p) in positions.iter().enumerate() {
        let q = hash_queue(p, cell, hash.queue_count()) as usize;
        hash.push(q, i as u32);
        while hash.select(false) {
            pop(&mut hash, &mut order);
        }
    }
    while hash.select(true) {
        pop(&mut hash, &mut order);
    }
    order
}

/// [`hashed_order_counted`] without the counts.
pub fn hashed_order(positions: &[Vec3], cell: f32, queues: u32, depth: u32) -> Vec<u32> {
    hashed_order_counted(positions, cell, queues, depth, &mut BufferUse::default())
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
