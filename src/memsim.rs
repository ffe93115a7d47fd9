//! The order-only memory model (`pmsim run --mode memory`): the functional
//! renderer's reads, in the order `reorder.order` issues them, one query
//! after another, through caches of the configured size, line and ways,
//! with no clock.
//!
//! This is the papers' methodology (a cache simulation of the query
//! stream): it isolates what the order does to memory traffic from the
//! chip's interleaving of many queries in flight. Every order issues the
//! same queries (irradiance-cache decisions are made per tile in all of
//! them), so the demand bytes are the same in every order and equal to the
//! timing mode's; only the bytes past the caches change.
//!
//! ```text
//!  tiles (rayon, a window at a time) ──reads, by query──▶ order ──▶ ray cache ──┐
//!                                                             └──▶ photon cache ┴─▶ [L2] ─▶ DRAM bytes
//! ```
//!
//! Rays (BVH nodes, triangles) go to the ray cache and gathers (kd nodes,
//! photon records) to the photon cache, as on the chip; tile frame buffers
//! are written straight to DRAM. Orders:
//! * `tiled`, `bins`, `hashed`, `both`: tile after tile, each in the order
//!   the functional renderer issues its reads (the chip's stages; the
//!   reorderings the order names);
//! * `naive`: one pixel after another in scanline order over the whole
//!   image, each pixel's eye ray, its gathers, then each final-gather ray
//!   followed by its indirect gather (regrouped a row of tiles at a time);
//! * `hilbert`: rays as in `both`; every photon gather of the frame sorted
//!   along a 3-D Hilbert curve of its position (16 bits per axis over the
//!   scene's bounds, ties in frame order), then searched again in that
//!   order. It holds every gather of the frame: unbounded storage.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};

use rayon::prelude::*;
use serde::Serialize;

use crate::config::{Config, Order};
use crate::error::Error;
use crate::invariants::{Check, PixelWrites};
use crate::math::Color;
use crate::memory::{
    DataKind, GatherQuery, MapRegion, MemoryObserver, NaiveKey, Query, QueryObserver,
    bytes_by_kind, photon_bytes_per_gather,
};
use crate::memory::{Layout, TagStore};
use crate::photon::{KnnScratch, PhotonMaps};
use crate::render::functional::{Resolved, Tile, Work, render_tile_observed, tiles};
use crate::render::reorder::ReorderStorage;
use crate::scene::Scene;
use crate::table::Table;

/// [bytes] Size of a gather request held for the Hilbert sort: position
/// (12), map and k (4), and the frame-order sequence number (4), as
/// [`HeldGather`] stores it.
pub const HELD_GATHER_BYTES: u64 = 20;

/// A read is kept as its address in 4-byte words (every record size and
/// region start is a multiple of 4); its kind follows from the layout.
/// Memory mode therefore needs a layout under this many bytes.
pub const MAX_LAYOUT_BYTES: u64 = 4 << 32;

fn pack(address: u64) -> u32 {
    debug_assert!(address.is_multiple_of(4) && address < MAX_LAYOUT_BYTES);
    (address >> 2) as u32
}

/// One cache's counters.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
struct CacheCounts {
    /// Lines looked up (every line a read spans, or a miss above).
    lookups: u64,
    hits: u64,
    misses: u64,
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
struct Hierarchy<'a> {
    layout: &'a Layout,
    line_shift: u32,
    line_bytes: u64,
    ray: TagStore,
    photon: TagStore,
    l2: Option<TagStore>,
    counts: [CacheCounts; 3],
    /// [bytes] By `DataKind as usize`.
    demand: [u64; 5],
    dram: [u64; 5],
}

const RAY: usize = 0;
const PHOTON: usize = 1;
const L2: usize = 2;

impl<'a> Hierarchy<'a> {
    fn new(config: &Config, layout: &'a Layout) -> Self {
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
    fn read(&mut self, packed: u32) {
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
    fn invariants(&self) -> Vec<Check> {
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

    fn read_all(&mut self, reads: &[u32]) {
        for &r in reads {
            self.read(r);
        }
    }

    /// A finished tile's frame buffer, written past the caches.
    fn write_tile(&mut self, pixels: u64) {
        let bytes = pixels * DataKind::TileData.record_bytes() as u64;
        self.demand[DataKind::TileData as usize] += bytes;
        self.dram[DataKind::TileData as usize] += bytes;
    }
}

/// A gather kept for the Hilbert sort.
#[derive(Clone, Copy, Debug)]
struct HeldGather {
    key: u64,
    sequence: u32,
    query: GatherQuery,
}

/// Records a tile's reads as packed addresses, grouped by query.
struct ReadLog<'a> {
    layout: &'a Layout,
    map: MapRegion,
    reads: Vec<u32>,
    /// `(naive key, first read)` of every query (naive order only).
    queries: Vec<(NaiveKey, u32)>,
    keep_queries: bool,
    /// Hilbert order: gathers are held, not read now.
    hold_gathers: bool,
    in_gather: bool,
    held: Vec<GatherQuery>,
}

impl<'a> ReadLog<'a> {
    fn new(layout: &'a Layout, keep_queries: bool, hold_gathers: bool) -> Self {
        ReadLog {
            layout,
            map: MapRegion::Global,
            reads: Vec::new(),
            queries: Vec::new(),
            keep_queries,
            hold_gathers,
            in_gather: false,
            held: Vec::new(),
        }
    }
}

impl MemoryObserver for ReadLog<'_> {
    #[inline]
    fn touch(&mut self, kind: DataKind, index: u32) {
        if self.in_gather && self.hold_gathers {
            return;
        }
        let address = self.layout.address(kind, index, self.map);
        self.reads.push(pack(address));
    }
}

impl QueryObserver for ReadLog<'_> {
    fn begin(&mut self, query: &Query) {
        self.in_gather = query.gather.is_some();
        if let Some(g) = query.gather {
            self.map = g.map;
            if self.hold_gathers {
                self.held.push(g);
            }
        }
        if self.keep_queries {
            self.queries
                .push((query.naive_key(), self.reads.len() as u32));
        }
    }
}

/// What one tile gave: its pixels, its work, and its reads.
#[derive(Default)]
struct TileRun {
    pixels: Vec<(u32, Color)>,
    work: Work,
    /// `None` for a tile skipped on an interrupt.
    storage: Option<ReorderStorage>,
    /// Under the sequential cache: the tile, resolved with the frame.
    decided: Option<crate::render::sequential::DecidedTile>,
    reads: Vec<u32>,
    queries: Vec<(NaiveKey, u32)>,
    held: Vec<GatherQuery>,
}

/// One cache's line in the report.
#[derive(Clone, Debug, Serialize, schemars::JsonSchema)]
pub struct MemoryCacheReport {
    pub name: &'static str,
    pub size_kib: u64,
    /// Line lookups (a record spanning two lines is two).
    pub accesses: u64,
    pub hits: u64,
    pub misses: u64,
    pub hit_rate: f64,
    /// [bytes] Asked of the level below: misses times the line.
    pub bytes_below: u64,
}

#[derive(Clone, Debug, Serialize, schemars::JsonSchema)]
pub struct MemoryDramReport {
    pub bytes_read: u64,
    pub bytes_written: u64,
    pub bytes_by_kind: BTreeMap<&'static str, u64>,
    /// [bytes/gather] Photon-map DRAM bytes per photon gather.
    pub bytes_per_gather: f64,
}

/// The memory-mode report (merged into `report.json`).
#[derive(Clone, Debug, Serialize, schemars::JsonSchema)]
pub struct MemoryReport {
    pub order: &'static str,
    /// [bytes] What the algorithm asked of memory, by kind, before any cache.
    pub demand_bytes_by_kind: BTreeMap<&'static str, u64>,
    /// [bytes/gather] Photon-map demand bytes per photon gather.
    pub demand_bytes_per_gather: f64,
    pub caches: Vec<MemoryCacheReport>,
    pub dram: MemoryDramReport,
    /// [bytes] The hashed-reordering queues' storage (their part of
    /// `reorder.storage_kib`, or hash queues × depth × 64 bytes; one queue
    /// when the order hashes nothing).
    pub reorder_storage_bytes: u64,
    /// The reorder buffers (direction-binned rays, hashed queues): peak and
    /// mean bytes against the budget.
    pub reorder_storage: ReorderStorage,
    /// Gathers held at once for reordering beyond a tile (the Hilbert
    /// order holds the whole frame's), and their bytes.
    pub held_gathers: u64,
    pub held_gather_bytes: u64,
}

impl MemoryReport {
    /// [bytes] Photon-map (kd nodes and photon records) bytes that reached DRAM.
    pub fn photon_map_dram_bytes(&self) -> u64 {
        self.dram.bytes_by_kind["kd_node"] + self.dram.bytes_by_kind["photon_record"]
    }

    /// The report as tables a person reads.
    pub fn to_markdown(&self, scene: &str) -> String {
        let mut s = format!("# pmsim memory report: {scene}\n\n");
        s += &format!(
            "Order `{}`: the functional renderer's reads, one query after another, through the \
             caches (no clock).\n\n",
            self.order
        );
        s += &crate::memory::bytes_by_kind_table(
            &self.demand_bytes_by_kind,
            &self.dram.bytes_by_kind,
        )
        .markdown();
        s += &format!(
            "\nPer photon gather: {:.0} bytes of photon map asked for, {:.1} bytes from DRAM.\n\n",
            self.demand_bytes_per_gather, self.dram.bytes_per_gather
        );
        let mut caches = Table::new(["cache", "KiB", "line lookups", "hits", "misses", "hit rate"]);
        for c in &self.caches {
            caches.row([
                c.name.to_string(),
                c.size_kib.to_string(),
                c.accesses.to_string(),
                c.hits.to_string(),
                c.misses.to_string(),
                format!("{:.1}%", 100.0 * c.hit_rate),
            ]);
        }
        s += &caches.markdown();
        let st = &self.reorder_storage;
        s += &format!(
            "\nReorder storage (budget {}): direction-binned rays peak {} bytes, mean {:.0}; \
             hashed queues peak {} bytes, mean {:.0}.\n",
            st.budget_bytes
                .map_or("unset".to_string(), |b| format!("{b} bytes")),
            st.binned_rays.peak_bytes,
            st.binned_rays.mean_bytes,
            st.hash_queues.peak_bytes,
            st.hash_queues.mean_bytes
        );
        if self.held_gathers > 0 {
            s += &format!(
                "\nThe Hilbert sort held {} gathers ({} bytes) at once.\n",
                self.held_gathers, self.held_gather_bytes
            );
        }
        s
    }
}

/// The outputs of a memory-mode run.
pub struct MemoryRun {
    pub width: u32,
    pub height: u32,
    /// The functional renderer's image (the order changes no pixel).
    pub pixels: Vec<Color>,
    pub pixel_writes: PixelWrites,
    pub work: Work,
    pub report: MemoryReport,
    /// The caches' invariants (the pixels' check is the caller's).
    pub invariants: Vec<Check>,
}

/// The Hilbert index of `p` over the box `lo..hi`, 16 bits per axis.
fn hilbert_key(p: glam::Vec3, lo: glam::Vec3, hi: glam::Vec3) -> u64 {
    let extent = (hi - lo).max(glam::Vec3::splat(f32::MIN_POSITIVE));
    let q = ((p - lo) / extent).clamp(glam::Vec3::ZERO, glam::Vec3::ONE) * 65535.0;
    lindel::hilbert_encode([q.x as u16, q.y as u16, q.z as u16])
}

/// Run memory mode: the image, the work and the memory report.
/// `progress` is called with `(tiles done, tiles total)`.
pub fn simulate_memory(
    scene: &Scene,
    maps: &PhotonMaps,
    config: &Config,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<MemoryRun, Error> {
    let (width, height) = (config.image.width, config.image.height);
    let order = config.reorder.order;
    let layout = Layout::for_frame(scene, maps, config);
    if layout.end > MAX_LAYOUT_BYTES {
        return Err(Error::Config {
            key: "--mode memory".into(),
            message: format!(
                "the scene, photon maps and frame buffer take {} MiB of memory; memory mode \
                 handles at most {} MiB (fewer photons or a smaller image would fit)",
                layout.end >> 20,
                MAX_LAYOUT_BYTES >> 20
            ),
        });
    }
    let all = tiles(width, height, config.tile.size);
    let total = all.len() as u64;
    let done = AtomicU64::new(0);
    // Ward's sequential cache decides over the whole frame first (its
    // reads are not counted: each tile's first half is read again below).
    let frame = config
        .irradiance_cache
        .sequential()
        .then(|| crate::render::sequential::FrameCache::new(scene, maps, config, &all));
    let run_tile = |tile: &Tile| {
        let mut log = ReadLog::new(&layout, order == Order::Naive, order == Order::Hilbert);
        // Interrupted: the caller discards the run; finish quickly.
        if crate::interrupt::interrupted() {
            return TileRun::default();
        }
        if let Some(frame) = &frame {
            let index = tile.index as usize;
            let d = crate::render::sequential::tile_sequential(
                scene, maps, config, tile, index, frame, &mut log,
            );
            progress(done.fetch_add(1, Ordering::Relaxed) + 1, total);
            return TileRun {
                pixels: Vec::new(),
                work: d.work.clone(),
                storage: Some(d.storage),
                reads: log.reads,
                queries: log.queries,
                held: log.held,
                decided: Some(d),
            };
        }
        let out = render_tile_observed(scene, maps, config, tile, &mut log);
        progress(done.fetch_add(1, Ordering::Relaxed) + 1, total);
        TileRun {
            pixels: out.pixels,
            work: out.work,
            storage: Some(out.storage),
            reads: log.reads,
            queries: log.queries,
            held: log.held,
            decided: None,
        }
    };

    // Windows of tiles rendered in parallel while the previous window's
    // reads go through the caches: a row of tiles for the naive order (its
    // pixels interleave), a few tiles per thread otherwise.
    let windows: Vec<&[Tile]> = if order == Order::Naive {
        all.chunk_by(|a, b| a.y0 == b.y0).collect()
    } else {
        all.chunks(2 * rayon::current_num_threads().max(1))
            .collect()
    };
    let mut memory = Hierarchy::new(config, &layout);
    let mut image = vec![Color::ZERO; (width * height) as usize];
    let mut pixel_writes = PixelWrites::new(image.len());
    let mut work = Work::default();
    work.add_photons(maps);
    let mut held: Vec<GatherQuery> = Vec::new();
    let mut storage = ReorderStorage::new(config);
    let mut decided: Vec<crate::render::sequential::DecidedTile> = Vec::new();
    let mut pending: Option<Vec<TileRun>> = None;
    let mut absorb = |memory: &mut Hierarchy, runs: Vec<TileRun>| {
        feed_window(memory, &runs, order);
        for mut run in runs {
            if let Some(d) = run.decided.take() {
                let spp = config.eye.samples_per_pixel as u64;
                memory.write_tile(d.points.len() as u64 / spp);
                pixel_writes.record_tile();
                work.add(&run.work);
                if let Some(s) = &run.storage {
                    storage.add(s);
                }
                held.extend(run.held);
                decided.push(d);
                continue;
            }
            memory.write_tile(run.pixels.len() as u64);
            for (p, c) in run.pixels {
                image[p as usize] = c;
                pixel_writes.record(p);
            }
            pixel_writes.record_tile();
            work.add(&run.work);
            if let Some(s) = &run.storage {
                storage.add(s);
            }
            held.extend(run.held);
        }
    };
    for window in windows {
        let (runs, ()) = rayon::join(
            || window.par_iter().map(run_tile).collect::<Vec<_>>(),
            || {
                if let Some(p) = pending.take() {
                    absorb(&mut memory, p);
                }
            },
        );
        pending = Some(runs);
    }
    if let Some(p) = pending.take() {
        absorb(&mut memory, p);
    }

    if let Some(frame) = &frame {
        let spp = config.eye.samples_per_pixel;
        for (p, c) in crate::render::sequential::resolve_frame(frame, &decided, spp) {
            image[p as usize] = c;
            pixel_writes.record(p);
        }
    }
    let held_gathers = held.len() as u64;
    if order == Order::Hilbert {
        hilbert_gathers(scene, maps, config, &layout, held, &mut memory);
    }

    let gathers = work.caustic_gathers + work.importance_gathers + work.indirect_gathers;
    let m = &config.memory;
    let cache = |name, kib: u32, c: CacheCounts| MemoryCacheReport {
        name,
        size_kib: kib as u64,
        accesses: c.hits + c.misses,
        hits: c.hits,
        misses: c.misses,
        hit_rate: if c.hits + c.misses == 0 {
            0.0
        } else {
            c.hits as f64 / (c.hits + c.misses) as f64
        },
        bytes_below: c.misses * m.line_bytes as u64,
    };
    let mut caches = vec![
        cache("ray_cache", m.ray_cache_kib, memory.counts[RAY]),
        cache("photon_cache", m.photon_cache_kib, memory.counts[PHOTON]),
    ];
    if m.l2_kib > 0 {
        caches.push(cache("l2", m.l2_kib, memory.counts[L2]));
    }
    let written = memory.dram[DataKind::TileData as usize];
    let report = MemoryReport {
        order: order.name(),
        demand_bytes_by_kind: bytes_by_kind(&memory.demand),
        demand_bytes_per_gather: photon_bytes_per_gather(&memory.demand, gathers),
        caches,
        dram: MemoryDramReport {
            bytes_read: memory.dram.iter().sum::<u64>() - written,
            bytes_written: written,
            bytes_by_kind: bytes_by_kind(&memory.dram),
            bytes_per_gather: photon_bytes_per_gather(&memory.dram, gathers),
        },
        reorder_storage_bytes: config.reorder.storage_bytes(),
        reorder_storage: storage,
        held_gathers,
        held_gather_bytes: held_gathers * HELD_GATHER_BYTES,
    };
    Ok(MemoryRun {
        width,
        height,
        pixels: image,
        pixel_writes,
        work,
        report,
        invariants: memory.invariants(),
    })
}

/// A window's reads, in the order's sequence.
fn feed_window(memory: &mut Hierarchy, runs: &[TileRun], order: Order) {
    if order != Order::Naive {
        for run in runs {
            memory.read_all(&run.reads);
        }
        return;
    }
    // Every query of the row of tiles, by pixel, sample and stage.
    let mut spans: Vec<(NaiveKey, usize, u32, u32)> = Vec::new();
    for (t, run) in runs.iter().enumerate() {
        let ends = run
            .queries
            .iter()
            .skip(1)
            .map(|q| q.1)
            .chain([run.reads.len() as u32]);
        for (&(key, start), end) in run.queries.iter().zip(ends) {
            spans.push((key, t, start, end));
        }
    }
    spans.sort_unstable_by_key(|s| s.0);
    for (_, t, start, end) in spans {
        memory.read_all(&runs[t].reads[start as usize..end as usize]);
    }
}

/// Hilbert order: every held gather, sorted along the curve, searched again
/// (in parallel, a chunk at a time) and its reads fed in the sorted order.
fn hilbert_gathers(
    scene: &Scene,
    maps: &PhotonMaps,
    config: &Config,
    layout: &Layout,
    held: Vec<GatherQuery>,
    memory: &mut Hierarchy,
) {
    let (lo, hi) = (scene.bounds_min, scene.bounds_max);
    let mut sorted: Vec<HeldGather> = held
        .into_iter()
        .enumerate()
        .map(|(i, query)| HeldGather {
            key: hilbert_key(query.position, lo, hi),
            sequence: i as u32,
            query,
        })
        .collect();
    sorted.sort_unstable_by_key(|g| (g.key, g.sequence));
    let max_radius = Resolved::new(scene, config).max_radius;
    let search = |chunk: &[HeldGather]| {
        // Not holding gathers: every read is logged.
        let mut log = ReadLog::new(layout, false, false);
        let mut scratch = KnnScratch::default();
        for g in chunk {
            let map = match g.query.map {
                MapRegion::Global => &maps.global,
                MapRegion::Caustic => &maps.caustic,
            };
            if map.is_empty() {
                continue;
            }
            log.map = g.query.map;
            map.gather(
                g.query.position,
                g.query.k as usize,
                max_radius,
                &mut scratch,
                &mut log,
            );
        }
        log.reads
    };
    const CHUNK: usize = 256;
    let windows: Vec<&[HeldGather]> = sorted
        .chunks(CHUNK * 4 * rayon::current_num_threads().max(1))
        .collect();
    let mut pending: Option<Vec<Vec<u32>>> = None;
    for window in windows {
        let (reads, ()) = rayon::join(
            || window.par_chunks(CHUNK).map(search).collect::<Vec<_>>(),
            || {
                for r in pending.take().unwrap_or_default() {
                    memory.read_all(&r);
                }
            },
        );
        pending = Some(reads);
    }
    for r in pending.unwrap_or_default() {
        memory.read_all(&r);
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
