//! On-chip storage in bytes: every buffer a unit keeps (the tile records,
//! the direction-binned rays, the hashed-reordering queues, the contexts of
//! the rays and gathers in flight) has a size computed from its contents,
//! entries times the documented entry size of each (the `*_BYTES`
//! constants beside the units). A [`Storage`] tracks each buffer's bytes
//! over time, and the unit's total, so the report gives their peak and
//! mean (`storage` in `report.json`, "On-chip storage" in `report.md`).
//!
//! Accounting is lazy, as in the FIFOs: a unit sets a buffer's bytes when
//! they change, at the end of the cycle's tick, and the cycles since the
//! last change are added then; skipped cycles need nothing.

/// The bytes of one buffer over time.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Meter {
    /// [bytes] Held now.
    bytes: u64,
    /// Counters up to cycle `accounted` (exclusive).
    accounted: u64,
    /// [bytes x cycles] Sum over cycles of the bytes held at the end of the cycle.
    bytes_sum: u64,
    /// [bytes] Most held at the end of a cycle.
    peak: u64,
}

impl Meter {
    /// The buffer holds `bytes` from the end of cycle `now` on.
    #[inline]
    pub fn set(&mut self, now: u64, bytes: u64) {
        if bytes == self.bytes {
            return;
        }
        if now > self.accounted {
            self.bytes_sum += self.bytes * (now - self.accounted);
            self.accounted = now;
        }
        self.bytes = bytes;
        self.peak = self.peak.max(bytes);
    }

    pub fn bytes(&self) -> u64 {
        self.bytes
    }

    /// `(peak bytes, bytes x cycles)` over cycles `0..end`.
    pub fn until(&self, end: u64) -> (u64, u64) {
        let rest = end.saturating_sub(self.accounted);
        (self.peak, self.bytes_sum + self.bytes * rest)
    }
}

/// One buffer of a unit.
#[derive(Clone, Debug)]
pub struct Buffer {
    pub name: &'static str,
    /// [bytes] Size of one entry, when all entries have one size.
    pub entry_bytes: Option<u64>,
    /// [bytes] What the buffer can hold, when it has a bound of its own.
    pub capacity_bytes: Option<u64>,
    pub meter: Meter,
}

/// The buffers of one unit and their total.
#[derive(Clone, Debug)]
pub struct Storage {
    pub buffers: Vec<Buffer>,
    /// [bytes] What all the buffers together may hold (the unit's on-chip
    /// memory), when known.
    pub capacity_bytes: Option<u64>,
    /// The sum of the buffers.
    pub total: Meter,
}

impl Storage {
    pub fn new(capacity_bytes: Option<u64>) -> Self {
        Storage {
            buffers: Vec::new(),
            capacity_bytes,
            total: Meter::default(),
        }
    }

    /// Add a buffer; returns its index for [`Storage::set`].
    pub fn add(
        &mut self,
        name: &'static str,
        entry_bytes: Option<u64>,
        capacity_bytes: Option<u64>,
    ) -> usize {
        self.buffers.push(Buffer {
            name,
            entry_bytes,
            capacity_bytes,
            meter: Meter::default(),
        });
        self.buffers.len() - 1
    }

    /// Buffer `i` holds `bytes` from the end of cycle `now` on.
    #[inline]
    pub fn set(&mut self, i: usize, now: u64, bytes: u64) {
        let old = self.buffers[i].meter.bytes();
        if old == bytes {
            return;
        }
        self.buffers[i].meter.set(now, bytes);
        let total = self.total.bytes() - old + bytes;
        self.total.set(now, total);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn peak_and_byte_cycles_are_exact() {
        let mut s = Storage::new(Some(1000));
        let a = s.add("a", Some(10), None);
        let b = s.add("b", None, None);
        s.set(a, 2, 30); // 30 from cycle 2
        s.set(b, 3, 100); // total 130 from cycle 3
        s.set(a, 5, 0); // total 100 from cycle 5
        assert_eq!(s.buffers[a].meter.until(10), (30, 3 * 30));
        assert_eq!(s.buffers[b].meter.until(10), (100, 7 * 100));
        assert_eq!(s.total.until(10), (130, 30 + 2 * 130 + 5 * 100));
    }

    /// A tiny run of one 8x8 tile: each buffer's and each FIFO's peak is
    /// its most entries times its entry size.
    #[test]
    fn peaks_on_a_tiny_run_are_entries_times_entry_size() {
        let bench = crate::chip::testing::Bench::new(&[
            "image.width=8",
            "image.height=8",
            "tile.size=8",
            "final_gather.rays=8",
            "controller.tiles_in_flight=1",
            "reorder.hash_queues=4",
            "reorder.queue_depth=16",
            // Sorted bins hold rays (regenerated ones hold none).
            "reorder.binning=sort",
        ]);
        let sim = crate::chip::simulate(&bench.scene, &bench.maps, &bench.config, &|_, _| {})
            .expect("the run finishes");
        let r = &sim.report;
        let buffer = |unit: &str, name: &str| {
            let u = r.storage.iter().find(|u| u.unit == unit).expect("unit");
            u.buffers
                .iter()
                .find(|b| b.name == name)
                .expect("buffer")
                .clone()
        };
        let hash = buffer("photon_gatherer", "hash_queues");
        assert!(r.reorder.max_hash_entries > 0);
        assert_eq!(hash.peak_bytes, r.reorder.max_hash_entries * 64);
        assert_eq!(hash.capacity_bytes, Some(4 * 16 * 64));
        // One tile, drawn at once: every final-gather ray waits in its bin.
        let rays = buffer("controller", "binned_rays");
        assert_eq!(rays.peak_bytes, sim.work.final_gather_rays * 16);
        let contexts = buffer("ray_caster", "ray_contexts");
        assert!(contexts.peak_bytes > 0 && contexts.peak_bytes % 112 == 0);
        assert!(contexts.peak_bytes <= contexts.capacity_bytes.expect("bounded"));
        // Links of one message size.
        for (name, bytes) in [
            ("caustic_gathers", 32),
            ("importance_gathers", 32),
            ("final_gather_rays", 56),
            ("secondary_hits", 64),
            ("indirect_results", 36),
        ] {
            let f = r.fifos.iter().find(|f| f.name == name).expect("FIFO");
            assert!(f.max_occupancy > 0, "{name}");
            assert_eq!(f.peak_bytes, f.max_occupancy * bytes, "{name}");
        }
        // A unit's peak is at most the sum of its buffers' peaks.
        for u in &r.storage {
            let sum: u64 = u.buffers.iter().map(|b| b.peak_bytes).sum();
            assert!(u.peak_bytes <= sum && u.peak_bytes > 0, "{}", u.unit);
        }
    }
}
