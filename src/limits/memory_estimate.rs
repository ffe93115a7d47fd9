//! The memory estimate ([`Estimate`]): a run's peak resident memory, in
//! parts, each an upper bound on what its structures touch, measured with
//! `pmsim run` (each constant says what it was measured at).

use super::RunMode;
use super::scene::{SceneSize, gather_reads, ray_reads};
use crate::config::Config;
use crate::error::Error;
use crate::memory::DataKind;

/// [bytes] The process before it holds a scene: the binary, its libraries,
/// the thread stacks and the allocator's arenas; measured 8.5 to 9.1 MiB
/// (`pmsim run` of a 4x4 Cornell box in each mode).
pub const PROCESS_BYTES: u64 = 10 << 20;
/// [bytes/triangle] The scene as loaded, at the peak of loading (the OBJ's
/// vertices, the triangles, the BVH and its build); measured 470 on the
/// 215,340-triangle `large` scene when this was set, and 512 to 522 in
/// session 6 (the peak of a 16x16 functional run, less the process:
/// `tests/memory_estimate.rs`), which 512 no longer covered.
pub const MEMORY_PER_TRIANGLE: u64 = 576;
/// [bytes/pixel] Memory per pixel in functional mode: the image, each tile's
/// pixels until the image is assembled, the pixel-write counts, the EXR and
/// PNG encodings; measured 40 at 512x512 and 1024x1024.
pub const FUNCTIONAL_MEMORY_PER_PIXEL: u64 = 44;
/// [bytes/pixel] In memory mode (the tiles' pixels are placed as each window
/// of tiles is absorbed); measured 29 at 512x512.
pub const MEMORY_MODE_MEMORY_PER_PIXEL: u64 = 32;
/// [bytes/pixel] In timing mode (the chip's frame buffer and the tiles'
/// records besides); measured 46 at 512x512, 65 at 384x384, 68 at 256x256.
pub const TIMING_MEMORY_PER_PIXEL: u64 = 72;
/// [bytes/chip] A chip's units, FIFOs, engines and counters, besides its
/// caches' tag arrays; measured 0.2 to 0.4 MiB a chip.
pub const MEMORY_PER_CHIP: u64 = 1 << 19;
/// [bytes/photon] Memory per stored photon: the traced photon (40 bytes),
/// its kd-tree node and record (28 bytes) and its layout slot (4 bytes);
/// measured 67 to 70 at 500,000 and 10^6 photons in every mode.
pub const MEMORY_PER_PHOTON: u64 = 80;
/// [bytes/hit point] A hit point of a tile being rendered, with its record
/// slots and results, besides its energy table and final-gather rays.
pub const MEMORY_PER_HIT_POINT: u64 = 256;
/// [bytes/cell] One energy-table cell of a hit point of a tile being rendered.
pub const MEMORY_PER_TABLE_CELL: u64 = 4;
/// [bytes/ray] One final-gather ray of a tile the functional renderer
/// renders (functional and memory modes): the ray as drawn and in bin
/// order, its bin and hash entries, its secondary point and its result
/// slot; measured 195 to 222 (32x32, 512 and 1024 rays, the cache off).
pub const RENDER_MEMORY_PER_FINAL_GATHER_RAY: u64 = 240;
/// [bytes/ray] One final-gather ray of the tile the chip's controller is
/// deciding (the plan's rays as drawn and in bin order, their directions
/// and bins), measured 143.
pub const PLAN_MEMORY_PER_FINAL_GATHER_RAY: u64 = 160;
/// [bytes/ray] One final-gather ray of every tile the chip holds in flight:
/// the ray (48 bytes), what its bin held (4) and its result slot (24).
pub const HELD_MEMORY_PER_FINAL_GATHER_RAY: u64 = 76;
/// [bytes/ray] The same under `reorder.binning = regenerate` or
/// `bin-first`: its result slot only (the passes draw the rays as they
/// are sent).
pub const REGENERATED_MEMORY_PER_FINAL_GATHER_RAY: u64 = 24;
/// [bytes/hit point] A record's draws that regenerating (or bin-first) passes keep, besides
/// [`MEMORY_PER_REGENERATED_CELL`] a cell: its shading point twice, the
/// sampler's frame and cell grid, the distributions' headers.
pub const REGENERATED_MEMORY_PER_RECORD: u64 = 400;
/// [bytes/cell] A regenerated record's distributions: the pdf and cdf
/// (32-bit floats) of at most two (`cis-product`).
pub const MEMORY_PER_REGENERATED_CELL: u64 = 16;
/// [bytes/pixel] `image.exr` (three 32-bit floats, uncompressed at worst)
/// and `image.png` (three bytes).
pub const OUTPUT_PER_PIXEL: u64 = 15;

/// [bytes/line] A cache line's tag and its last-use stamp (two `u64`s of
/// [`crate::memory::TagStore`]), allocated for every line of every cache.
pub const TAG_BYTES_PER_LINE: u64 = 16;
/// [bytes/read] A logged read (its address in 4-byte words, a `u32`).
pub const BYTES_PER_READ: u64 = 4;
/// [bytes/query] Under `naive`, a query's key and first read as logged
/// (20 bytes) and as sorted with its tile and span (32).
pub const NAIVE_BYTES_PER_QUERY: u64 = 56;
/// [bytes/gather] A gather held for the Hilbert sort, as held and as
/// sorted ([`crate::memsim::HELD_GATHER_BYTES`] each, and the sort key).
pub const BYTES_PER_HELD_GATHER: u64 = 2 * crate::memsim::HELD_GATHER_BYTES + 16;
/// [gathers/thread] Gathers the Hilbert order searches again at once, per
/// thread (256-gather chunks, four a thread).
pub const HILBERT_GATHERS_PER_THREAD: u64 = 1024;

/// A run's estimated peak resident memory, in parts, and its image files.
/// Each part is an upper bound on what its structures touch.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Estimate {
    /// [bytes] [`PROCESS_BYTES`] and [`MEMORY_PER_TRIANGLE`] per triangle.
    pub process: u64,
    /// [bytes] The mode's memory per pixel for every pixel.
    pub pixels: u64,
    /// [bytes] [`MEMORY_PER_PHOTON`] for every photon of both maps.
    pub photons: u64,
    /// [bytes] The tiles rendered at once: their hit points, energy tables
    /// and final-gather rays (one per thread in functional and memory mode;
    /// the chip's tiles in flight, and the one its controller decides).
    pub tiles: u64,
    /// [bytes] The chips' units and FIFOs (timing mode), and with more than
    /// one thread the indirect gathers computed ahead for each chip: up to
    /// [`crate::chip::ahead::MAX_PENDING`] of them, a step per read.
    pub chips: u64,
    /// [bytes] The caches' tag arrays, as far as the run can touch them: a
    /// set is touched only by a line of the data its cache holds (timing
    /// mode: on every chip; memory mode: its one hierarchy).
    pub tags: u64,
    /// [bytes] Memory mode: the reads logged for the tiles in flight (two
    /// windows: a row of tiles under `naive`, two tiles a thread otherwise),
    /// and under `naive` their queries.
    pub read_logs: u64,
    /// [bytes] Memory mode under `hilbert`: every gather of the frame, held,
    /// sorted, and the reads of those searched again at once.
    pub held_gathers: u64,
    /// [bytes] The caches' tag arrays as allocated (whole; the pages no
    /// line touches stay unused): refused above the limit too.
    pub tag_allocation: u64,
    /// [bytes] `image.exr` and `image.png`.
    pub output: u64,
}

/// [lines] The lines a region of `bytes` spans, at most.
fn lines_of(bytes: u64, line: u64) -> u64 {
    bytes.div_ceil(line) + 1
}

/// `(entries, touchable entries)` of a cache of `kib` KiB whose data is
/// `data_lines` lines: a set holds `ways` entries, and a set no line of
/// the data maps to is never touched.
fn tag_entries(config: &Config, kib: u32, data_lines: u64) -> (u64, u64) {
    let m = &config.memory;
    let lines = (kib as u64 * 1024 / m.line_bytes.max(1) as u64).max(1);
    let ways = m.ways.max(1) as u64;
    let sets = (lines / ways).max(1);
    (sets * ways, sets.min(data_lines) * ways)
}

impl Estimate {
    /// The estimate of a run of `config` in `mode` on `threads` threads, of
    /// a scene of `scene`'s size.
    pub fn for_run(config: &Config, mode: RunMode, threads: usize, scene: SceneSize) -> Estimate {
        use crate::config::Order;
        let (w, h) = (config.image.width as u64, config.image.height as u64);
        let pixels = w * h;
        let spp = config.eye.samples_per_pixel as u64;
        let side = config.tile.size as u64;
        let tile_count = w.div_ceil(side) * h.div_ceil(side);
        let tile_points = side.min(w) * side.min(h) * spp;
        let rays = config.final_gather.rays as u64;
        let cells = config.importance.table_theta as u64 * config.importance.table_phi as u64;
        let point_bytes = MEMORY_PER_HIT_POINT + MEMORY_PER_TABLE_CELL * cells;
        let workers = crate::chip::ahead::workers(threads);
        let threads = (threads.max(1) as u64).min(tile_count);
        let (global, caustic) = (config.photons.global, config.photons.caustic);
        let photons = global as u64 + caustic as u64;
        let chips = config.chips as u64;

        // The caches' data: the scene's records and the photon maps'.
        let line = config.memory.line_bytes.max(1) as u64;
        let align = |x: u64| x.div_ceil(4096) * 4096;
        let (node, record) = config.memory.photon_layout.photon_bytes();
        let ray_data = align(scene.bvh_nodes * DataKind::BvhNode.record_bytes() as u64)
            + align(scene.triangles * DataKind::Triangle.record_bytes() as u64);
        let photon_data = [global, caustic]
            .map(|n| align(n as u64 * node as u64) + align(n as u64 * record as u64))
            .iter()
            .sum::<u64>();
        let m = &config.memory;
        let mut caches = vec![
            tag_entries(config, m.ray_cache_kib, lines_of(ray_data, line)),
            tag_entries(config, m.photon_cache_kib, lines_of(photon_data, line)),
        ];
        if m.l2_kib > 0 {
            caches.push(tag_entries(
                config,
                m.l2_kib,
                lines_of(ray_data + photon_data, line),
            ));
        }
        let tag_bytes = |touched: bool| {
            caches
                .iter()
                .map(|&(all, some)| if touched { some } else { all })
                .sum::<u64>()
                .saturating_mul(TAG_BYTES_PER_LINE)
        };
        let hierarchies = match mode {
            RunMode::Functional => 0,
            RunMode::Memory => 1,
            RunMode::Timing => chips,
        };

        let rendered = tile_points
            .saturating_mul(point_bytes + rays * RENDER_MEMORY_PER_FINAL_GATHER_RAY)
            .saturating_mul(threads);
        let (per_pixel, tiles) = match mode {
            RunMode::Functional => (FUNCTIONAL_MEMORY_PER_PIXEL, rendered),
            RunMode::Memory => (MEMORY_MODE_MEMORY_PER_PIXEL, rendered),
            RunMode::Timing => {
                let in_flight = (config.controller.tiles_in_flight as u64).min(tile_count);
                // Regenerated bins keep each record's draws, not its rays.
                let (plan, held) = match config.reorder.binning {
                    crate::config::Binning::Sort => (
                        rays * PLAN_MEMORY_PER_FINAL_GATHER_RAY,
                        point_bytes + rays * HELD_MEMORY_PER_FINAL_GATHER_RAY,
                    ),
                    crate::config::Binning::Regenerate | crate::config::Binning::BinFirst => (
                        0,
                        point_bytes
                            + REGENERATED_MEMORY_PER_RECORD
                            + cells * MEMORY_PER_REGENERATED_CELL
                            + rays * REGENERATED_MEMORY_PER_FINAL_GATHER_RAY,
                    ),
                };
                (
                    TIMING_MEMORY_PER_PIXEL,
                    tile_points.saturating_mul(plan + held.saturating_mul(in_flight)),
                )
            }
        };

        let (mut read_logs, mut held_gathers) = (0, 0);
        if mode == RunMode::Memory {
            let order = config.reorder.order;
            let ray_reads = ray_reads(scene.triangles);
            let g = &config.gather;
            let indirect = gather_reads(g.k, global);
            let gathers = gather_reads(g.caustic_k, caustic)
                + gather_reads(g.importance_k, global)
                + if order == Order::Hilbert {
                    0
                } else {
                    rays * indirect
                };
            let point_reads = (1 + config.direct.shadow_rays as u64 + rays) * ray_reads + gathers;
            let window_tiles = match order {
                Order::Naive => w.div_ceil(side),
                _ => 2 * threads,
            }
            .min(tile_count);
            let logged_points = (2 * window_tiles * tile_points).min(pixels * spp);
            let queries = if order == Order::Naive {
                (3 + 2 * rays) * NAIVE_BYTES_PER_QUERY
            } else {
                0
            };
            read_logs = logged_points.saturating_mul(point_reads * BYTES_PER_READ + queries);
            if order == Order::Hilbert {
                held_gathers = (pixels * spp)
                    .saturating_mul(rays + 2)
                    .saturating_mul(BYTES_PER_HELD_GATHER)
                    .saturating_add(
                        2 * HILBERT_GATHERS_PER_THREAD * threads * indirect * BYTES_PER_READ,
                    );
            }
        }

        Estimate {
            process: PROCESS_BYTES + scene.triangles.saturating_mul(MEMORY_PER_TRIANGLE),
            pixels: pixels.saturating_mul(per_pixel),
            photons: photons.saturating_mul(MEMORY_PER_PHOTON),
            tiles,
            chips: if mode == RunMode::Timing {
                let ahead = if workers > 0 {
                    crate::chip::ahead::MAX_PENDING as u64
                        * gather_reads(config.gather.k, global)
                        * crate::chip::ahead::BYTES_PER_READ
                } else {
                    0
                };
                chips * (MEMORY_PER_CHIP + ahead)
            } else {
                0
            },
            tags: tag_bytes(true).saturating_mul(hierarchies),
            read_logs,
            held_gathers,
            tag_allocation: tag_bytes(false).saturating_mul(hierarchies),
            output: pixels.saturating_mul(OUTPUT_PER_PIXEL),
        }
    }

    /// What every mode needs of `config`, before the scene is known (on one
    /// thread, with no triangles): the least pixels, photons and tiles of
    /// the three modes, and the program. [`check`] refuses above it.
    pub fn floor(config: &Config) -> Estimate {
        let all = RunMode::ALL.map(|mode| Estimate::for_run(config, mode, 1, SceneSize::default()));
        let least = |part: fn(&Estimate) -> u64| all.iter().map(part).min().unwrap_or(0);
        Estimate {
            process: least(|e| e.process),
            pixels: least(|e| e.pixels),
            photons: least(|e| e.photons),
            tiles: least(|e| e.tiles),
            chips: 0,
            tags: 0,
            read_logs: 0,
            held_gathers: 0,
            tag_allocation: 0,
            output: all[0].output,
        }
    }

    /// [bytes] The whole memory estimate (peak resident).
    pub fn memory(&self) -> u64 {
        [
            self.pixels,
            self.photons,
            self.tiles,
            self.chips,
            self.tags,
            self.read_logs,
            self.held_gathers,
        ]
        .into_iter()
        .fold(self.process, u64::saturating_add)
    }

    /// `(bytes, what, the key that sets it)` of each part, largest first.
    fn parts(&self, config: &Config) -> Vec<(u64, String, &'static str)> {
        let mut parts = vec![
            (
                self.pixels,
                format!("{}x{} pixels", config.image.width, config.image.height),
                "image.width",
            ),
            (
                self.photons,
                format!(
                    "{} photons",
                    config.photons.global as u64 + config.photons.caustic as u64
                ),
                "photons.global",
            ),
            (
                self.tiles,
                "the tiles rendered at once".to_string(),
                "final_gather.rays",
            ),
            (
                self.tags,
                "the caches' tag arrays (16 B a line)".to_string(),
                "memory.photon_cache_kib",
            ),
            (
                self.read_logs,
                "memory mode's read logs".to_string(),
                "final_gather.rays",
            ),
            (
                self.held_gathers,
                "the gathers hilbert holds".to_string(),
                "reorder.order",
            ),
            (self.chips, "the chips".to_string(), "chips"),
            (
                self.process,
                "the program and the scene".to_string(),
                "limits.max_memory_mib",
            ),
        ];
        parts.retain(|p| p.0 > 0);
        parts.sort_by_key(|p| std::cmp::Reverse(p.0));
        parts
    }

    /// Refuse the run if it is estimated above `limits.max_memory_mib`
    /// (`when`: the mode and scene it was estimated for).
    pub(super) fn refuse(&self, config: &Config, when: &str) -> Result<(), Error> {
        let limit = config.limits.max_memory_mib as u64 * (1 << 20);
        if self.memory() > limit {
            let parts = self.parts(config);
            let list: Vec<String> = parts
                .iter()
                .map(|(bytes, what, _)| format!("{} MiB for {what}", mib(*bytes)))
                .collect();
            return Err(Error::Config {
                key: parts[0].2.into(),
                message: format!(
                    "the run would need about {} MiB of memory{when} ({}), more than \
                     limits.max_memory_mib = {}; make the image, the photon maps, the tiles, \
                     final_gather.rays or the caches smaller, or raise limits.max_memory_mib",
                    mib(self.memory()),
                    list.join(", "),
                    config.limits.max_memory_mib
                ),
            });
        }
        if self.tag_allocation > limit {
            return Err(Error::Config {
                key: "memory.photon_cache_kib".into(),
                message: format!(
                    "the caches' tag arrays (16 B a line of every cache{}) would allocate {} \
                     MiB, more than limits.max_memory_mib = {}; make the caches smaller, their \
                     lines longer, or raise limits.max_memory_mib",
                    if config.chips > 1 {
                        ", on every chip"
                    } else {
                        ""
                    },
                    mib(self.tag_allocation),
                    config.limits.max_memory_mib
                ),
            });
        }
        Ok(())
    }
}

/// [MiB] `bytes`, rounded up.
pub(super) fn mib(bytes: u64) -> u64 {
    bytes.div_ceil(1 << 20)
}
