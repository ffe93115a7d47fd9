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

mod hierarchy;
mod memory_report;
mod read_log;

use std::sync::atomic::{AtomicU64, Ordering};

use rayon::prelude::*;

use crate::config::{Config, Order};
use crate::error::Error;
use crate::invariants::{Check, PixelWrites};
use crate::math::Color;
use crate::memory::Layout;
use crate::memory::{
    DataKind, GatherQuery, MapRegion, NaiveKey, bytes_by_kind, photon_bytes_per_gather,
};
use crate::photon::{KnnScratch, PhotonMaps};
use crate::render::functional::{Resolved, Tile, Work, tiles};
use crate::render::reorder::ReorderStorage;
use crate::render::tile::render_tile_observed;
use crate::scene::Scene;
pub use hierarchy::MAX_LAYOUT_BYTES;
use hierarchy::{CacheCounts, Hierarchy, L2, PHOTON, RAY};
pub use memory_report::{MemoryCacheReport, MemoryDramReport, MemoryReport};
use read_log::{HeldGather, ReadLog, TileRun};

/// [bytes] Size of a gather request held for the Hilbert sort: position
/// (12), map and k (4), and the frame-order sequence number (4), as
/// [`HeldGather`] stores it.
pub const HELD_GATHER_BYTES: u64 = 20;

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
