//! Memory mode's caches: the ray and photon caches, the optional L2 and
//! the DRAM bytes below them, fed one read at a time.

use crate::config::Config;
use crate::invariants::Check;
use crate::memory::{DataKind, Layout, TagStore};

/// A read is kept as its address in 4-byte words (every record size and
/// region start is a multiple of 4); its kind follows from the layout.
/// Memory mode therefore needs a layout under this many bytes.
pub const MAX_LAYOUT_BYTES: u64 = 4 << 32;

pub(super) fn pack(address: u64) -> u32 {
    debug_assert!(address.is_multiple_of(4) && address < MAX_LAYOUT_BYTES);
    (address >> 2) as u32
}

/// One cache's counters.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(super) struct CacheCounts {
    /// Lines looked up (every line a read spans, or a miss above).
    lookups: u64,
    pub(super) hits: u64,
    pub(super) misses: u64,
}

/// Look `line` up in `cache`, counting the lookup and its outcome; a miss
/// installs the line. Whether it hit.
#[inline]
fn access(cache: &mut TagStore, counts: &mut CacheCounts, line: u64) -> bool {
    counts.lookups += 1;
    if cache.lookup(line) {
        counts.hits += 1;
        return true;
    }
    counts.misses += 1;
    cache.install(line);
    false
}

/// The caches and what passed them.
pub(super) struct Hierarchy<'a> {
    pub(super) layout: &'a Layout,
    line_shift: u32,
    pub(super) line_bytes: u64,
    ray: TagStore,
    photon: TagStore,
    l2: Option<TagStore>,
    pub(super) counts: [CacheCounts; 3],
    /// [bytes] By `DataKind as usize`.
    pub(super) demand: [u64; 5],
    pub(super) dram: [u64; 5],
}

pub(super) const RAY: usize = 0;
pub(super) const PHOTON: usize = 1;
pub(super) const L2: usize = 2;

impl<'a> Hierarchy<'a> {
    pub(super) fn new(config: &Config, layout: &'a Layout) -> Self {
        let m = &config.memory;
        let store = |kib: u32| TagStore::new(kib as u64 * 1024, m.line_bytes, m.ways);
        Hierarchy {
            layout,
            line_shift: m.line_bytes.trailing_zeros(),
            line_bytes: m.line_bytes as u64,
            ray: store(m.ray_cache_kib),
            photon: store(m.photon_cache_kib),
            l2: (m.l2_kib > 0).then(|| store(m.l2_kib)),
            counts: [CacheCounts::default(); 3],
            demand: [0; 5],
            dram: [0; 5],
        }
    }

    /// One record read: every line it spans, through its cache.
    #[inline]
    pub(super) fn read(&mut self, packed: u32) {
        let address = (packed as u64) << 2;
        let kind = self.layout.kind_at(address);
        let bytes = self.layout.record_bytes(kind) as u64;
        let kind = kind as usize;
        self.demand[kind] += bytes;
        let level = if kind <= DataKind::Triangle as usize {
            RAY
        } else {
            PHOTON
        };
        let first = address >> self.line_shift;
        let last = (address + bytes - 1) >> self.line_shift;
        let [ray, photon, l2_counts] = &mut self.counts;
        let (cache, counts) = if level == RAY {
            (&mut self.ray, ray)
        } else {
            (&mut self.photon, photon)
        };
        for line in first..=last {
            if access(cache, counts, line) {
                continue;
            }
            if let Some(l2) = &mut self.l2
                && access(l2, l2_counts, line)
            {
                continue;
            }
            self.dram[kind] += self.line_bytes;
        }
    }

    /// Each cache's hits and misses against its lookups, and the bytes it
    /// missed against those the level below was asked for.
    pub(super) fn invariants(&self) -> Vec<Check> {
        let names = ["ray_cache", "photon_cache", "l2"];
        let levels = if self.l2.is_some() { 3 } else { 2 };
        let mut out = Vec::new();
        for (level, name) in names.iter().enumerate().take(levels) {
            let c = self.counts[level];
            out.push(
                Check::new(
                    "cache_lookups",
                    &[
                        ("requests", c.lookups),
                        ("hits", c.hits),
                        ("misses", c.misses),
                    ],
                    if c.hits + c.misses == c.lookups {
                        Vec::new()
                    } else {
                        vec![format!(
                            "hits {} + misses {} != requests {}",
                            c.hits, c.misses, c.lookups
                        )]
                    },
                )
                .of(*name),
            );
        }
        let dram = |kinds: &[DataKind]| kinds.iter().map(|&k| self.dram[k as usize]).sum::<u64>();
        let ray_kinds = [DataKind::BvhNode, DataKind::Triangle];
        let photon_kinds = [DataKind::KdNode, DataKind::PhotonRecord];
        let below = |name: &'static str, misses: u64, served: u64| {
            Check::equal(
                "cache_bytes_below",
                ("misses_x_line", misses * self.line_bytes),
                ("bytes_served_below", served),
            )
            .of(name)
        };
        if self.l2.is_some() {
            let l1 = self.counts[RAY].misses + self.counts[PHOTON].misses;
            out.push(below(
                "ray_cache+photon_cache",
                l1,
                self.counts[L2].lookups * self.line_bytes,
            ));
            out.push(below(
                "l2",
                self.counts[L2].misses,
                dram(&ray_kinds) + dram(&photon_kinds),
            ));
        } else {
            out.push(below(
                "ray_cache",
                self.counts[RAY].misses,
                dram(&ray_kinds),
            ));
            out.push(below(
                "photon_cache",
                self.counts[PHOTON].misses,
                dram(&photon_kinds),
            ));
        }
        out
    }

    pub(super) fn read_all(&mut self, reads: &[u32]) {
        for &r in reads {
            self.read(r);
        }
    }

    /// A finished tile's frame buffer, written past the caches.
    pub(super) fn write_tile(&mut self, pixels: u64) {
        let bytes = pixels * DataKind::TileData.record_bytes() as u64;
        self.demand[DataKind::TileData as usize] += bytes;
        self.dram[DataKind::TileData as usize] += bytes;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::memory::LayoutCounts;

    fn layout() -> Layout {
        Layout::new(&LayoutCounts {
            bvh_nodes: 0,
            triangles: 1000,
            global_photons: 1000,
            caustic_photons: 0,
            pixels: 0,
            kd_layout: Default::default(),
            photon_layout: Default::default(),
        })
    }

    fn hierarchy(layout: &Layout, l2_kib: u32) -> Hierarchy<'_> {
        let mut config = Config::default();
        config.memory.ray_cache_kib = 1;
        config.memory.photon_cache_kib = 1;
        config.memory.line_bytes = 64;
        config.memory.ways = 1;
        config.memory.l2_kib = l2_kib;
        Hierarchy::new(&config, layout)
    }

    #[test]
    fn a_record_spanning_two_lines_reads_both_and_misses_once_each() {
        let layout = layout();
        let mut h = hierarchy(&layout, 0);
        let kd = DataKind::KdNode.record_bytes() as u64;
        // A kd node that starts 4 bytes before a line boundary spans two lines.
        let at = layout.global_kd_nodes + 64 - 4;
        h.read(pack(at));
        h.read(pack(at));
        assert_eq!(
            h.counts[PHOTON],
            CacheCounts {
                lookups: 4,
                hits: 2,
                misses: 2
            }
        );
        assert_eq!(h.demand[DataKind::KdNode as usize], 2 * kd);
        assert_eq!(h.dram[DataKind::KdNode as usize], 128);
        assert_eq!(h.counts[RAY], CacheCounts::default());
    }

    #[test]
    fn conflicting_lines_evict_and_the_l2_catches_them() {
        // 1 KiB direct-mapped: lines 0 and 16 share set 0.
        let layout = layout();
        let mut h = hierarchy(&layout, 4);
        for line in [0u64, 16, 0, 16] {
            h.read(pack(layout.triangles + line * 64));
        }
        let counts = |lookups, hits, misses| CacheCounts {
            lookups,
            hits,
            misses,
        };
        assert_eq!(h.counts[RAY], counts(4, 0, 4));
        assert_eq!(h.counts[L2], counts(4, 2, 2));
        assert_eq!(h.dram[DataKind::Triangle as usize], 2 * 64);
        assert_eq!(h.demand[DataKind::Triangle as usize], 4 * 48);
        let checks = h.invariants();
        assert_eq!(checks.len(), 5);
        assert!(checks.iter().all(|c| c.failures.is_empty()), "{checks:?}");
        // A miss the level below never saw.
        h.counts[L2].misses += 1;
        let broken: Vec<_> = h
            .invariants()
            .into_iter()
            .filter(|c| !c.failures.is_empty())
            .map(|c| (c.name, c.of.unwrap()))
            .collect();
        assert_eq!(
            broken,
            [
                ("cache_lookups", "l2".to_string()),
                ("cache_bytes_below", "l2".to_string())
            ]
        );
    }
}
