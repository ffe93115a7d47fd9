//! Runs too large for the machine are refused before anything is allocated.
//!
//! [`check`] (part of [`Config::validate`]) refuses, from the configuration
//! alone, a run that even the least of the three modes could not fit in
//! `limits.max_memory_mib` ([`Estimate::floor`]), or whose `image.exr` and
//! `image.png` exceed `limits.max_output_mib`. Once the scene is loaded,
//! [`check_run`] refuses a run whose [`Estimate`] for its mode, threads and
//! scene exceeds the limit, or whose caches' tag arrays would allocate
//! more. Each part of the estimate is an upper bound on the peak resident
//! memory of its structures, measured with `pmsim run` (each constant says
//! what it was measured at); `tests/memory_estimate.rs` holds the whole to
//! 1..2 times the measured peak over a grid of configurations. A timing
//! run is also refused if its deadlock window is shorter than twice the
//! longest stretch a healthy chip may move nothing ([`quiet_stretch`]), or
//! if its `trace.csv` would outgrow `sim.max_trace_mib` ([`trace_estimate`],
//! held to 1..10 times the measured run by `tests/trace_estimate.rs`;
//! [`crate::chip::check_config`] makes its own, coarser estimate too). A
//! sweep checks every point's estimates before it runs one
//! ([`check_sweep`]).

use serde::{Deserialize, Serialize};

use crate::config::Config;
use crate::error::Error;
use crate::memory::DataKind;

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct LimitsConfig {
    /// [MiB] Largest memory a run may be estimated to need ([`Estimate`]);
    /// a larger run is refused before it starts. Default 4096 (a sixth of
    /// this project's 24 GiB machines, so that two sweep points fit beside
    /// a build).
    pub max_memory_mib: u32,
    /// [MiB] Largest `image.exr` plus `image.png` a run may be estimated
    /// to write; a larger run is refused before it starts. Default 1024.
    pub max_output_mib: u32,
    /// [points] Most points a sweep may have, checked from its `--grid`
    /// value counts before any point is planned. Default 10000 (at the
    /// default run's 30 s, four days on 2 cores); at most
    /// [`MAX_POINTS_CEILING`].
    pub max_points: u32,
}

/// [pixels] The largest image `compare` reads (8192 x 8192): the image,
/// the reference and their difference take 12 bytes a pixel each, 2.25
/// GiB at most.
pub const MAX_COMPARED_PIXELS: u64 = 1 << 26;

/// [points] The largest `limits.max_points` accepted, and the most points
/// `sweep --collect` reads from a `sweep.toml`.
pub const MAX_POINTS_CEILING: u32 = 1_000_000;

impl Default for LimitsConfig {
    fn default() -> Self {
        LimitsConfig {
            max_memory_mib: 4096,
            max_output_mib: 1024,
            max_points: 10_000,
        }
    }
}

/// Which mode of `pmsim run` a run is in: each holds different structures.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RunMode {
    Functional,
    Memory,
    Timing,
}

impl RunMode {
    pub const ALL: [RunMode; 3] = [RunMode::Functional, RunMode::Memory, RunMode::Timing];

    pub const fn name(self) -> &'static str {
        match self {
            RunMode::Functional => "functional",
            RunMode::Memory => "memory",
            RunMode::Timing => "timing",
        }
    }
}

/// What the estimate needs of the scene, known once it is loaded.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SceneSize {
    pub triangles: u64,
    pub bvh_nodes: u64,
    /// Whether a material is a mirror or glass (rays continue through it).
    pub delta: bool,
}

impl SceneSize {
    pub fn of(scene: &crate::scene::Scene) -> Self {
        SceneSize {
            triangles: scene.triangles.len() as u64,
            bvh_nodes: scene.bvh_nodes().len() as u64,
            delta: scene.materials.iter().any(|m| m.bsdf.is_delta()),
        }
    }
}

/// [bytes] The process before it holds a scene: the binary, its libraries,
/// the thread stacks and the allocator's arenas; measured 8.5 to 9.1 MiB
/// (`pmsim run` of a 4x4 Cornell box in each mode).
pub const PROCESS_BYTES: u64 = 10 << 20;
/// [bytes/triangle] The scene as loaded, at the peak of loading (the OBJ's
/// vertices, the triangles, the BVH and its build); measured 470 on the
/// 215,340-triangle `large` scene.
pub const MEMORY_PER_TRIANGLE: u64 = 512;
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
/// [bytes/pixel] `image.exr` (three 32-bit floats, uncompressed at worst)
/// and `image.png` (three bytes).
pub const OUTPUT_PER_PIXEL: u64 = 15;

/// [bytes/line] A cache line's tag and its last-use stamp (two `u64`s of
/// [`crate::memory::TagStore`]), allocated for every line of every cache.
pub const TAG_BYTES_PER_LINE: u64 = 16;
/// [reads/ray] Reads (BVH nodes and triangles) memory mode logs per ray:
/// this many, plus [`READS_PER_RAY_PER_LEVEL`] for each level of a binary
/// tree over the scene's triangles (measured 5.6 on the Cornell box, 11.6
/// on `large`).
pub const READS_PER_RAY: f64 = 4.0;
/// [reads/level] See [`READS_PER_RAY`].
pub const READS_PER_RAY_PER_LEVEL: f64 = 0.6;
/// [reads/photon] Reads memory mode logs per photon a gather asks for
/// (its record and the kd-tree nodes around it), besides
/// [`READS_PER_GATHER_PER_LEVEL`] for each level of the map's kd tree, and
/// at most 2 per photon of the map. Measured: 66.5 reads a gather at
/// k = 8 and 229 at k = 64 in a map of 20,000 photons, 290 at k = 64 in
/// 500,000.
pub const READS_PER_GATHERED_PHOTON: f64 = 3.5;
/// [reads/level] See [`READS_PER_GATHERED_PHOTON`].
pub const READS_PER_GATHER_PER_LEVEL: f64 = 4.0;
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
    /// [`crate::chip::ahead::MAX_PENDING`] of them, their reads packed.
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

/// [reads] What memory mode logs for a gather of `k` photons in a map of
/// `photons` (what the photon gatherer reads for it, the same).
pub fn gather_reads(k: u32, photons: u32) -> u64 {
    let levels = (photons as f64 + 1.0).log2();
    let reads = READS_PER_GATHERED_PHOTON * k as f64 + READS_PER_GATHER_PER_LEVEL * levels;
    (reads.ceil() as u64).min(2 * photons as u64)
}

/// [reads] What memory mode logs for a ray (its BVH nodes and triangles)
/// in a scene of `triangles` (what the ray caster reads for it, the same).
pub fn ray_reads(triangles: u64) -> u64 {
    let levels = (triangles as f64 + 1.0).log2();
    (READS_PER_RAY + READS_PER_RAY_PER_LEVEL * levels).ceil() as u64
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
                let held = point_bytes + rays * HELD_MEMORY_PER_FINAL_GATHER_RAY;
                (
                    TIMING_MEMORY_PER_PIXEL,
                    tile_points.saturating_mul(
                        rays * PLAN_MEMORY_PER_FINAL_GATHER_RAY + held.saturating_mul(in_flight),
                    ),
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
                        * crate::chip::ahead::BYTES_PER_PACKED_READ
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
    fn refuse(&self, config: &Config, when: &str) -> Result<(), Error> {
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

/// Refuse a run of `config` in `mode` on `threads` threads, of a scene of
/// `scene`'s size, estimated to need more than `limits.max_memory_mib`, or
/// whose tag arrays would allocate more.
pub fn check_run(
    config: &Config,
    mode: RunMode,
    threads: usize,
    scene: SceneSize,
) -> Result<(), Error> {
    check_estimates(config, mode, threads, scene)?;
    if mode == RunMode::Timing {
        check_deadlock_window(config)?;
    }
    Ok(())
}

/// Refuse a run whose memory estimate exceeds `limits.max_memory_mib`, or,
/// in timing mode, whose trace estimate exceeds `sim.max_trace_mib`.
fn check_estimates(
    config: &Config,
    mode: RunMode,
    threads: usize,
    scene: SceneSize,
) -> Result<(), Error> {
    Estimate::for_run(config, mode, threads, scene)
        .refuse(config, &format!(" in {} mode", mode.name()))?;
    if mode == RunMode::Timing {
        check_trace(config, scene)?;
    }
    Ok(())
}

/// Refuse a sweep, before any of its points runs, if a point's run would
/// exceed the limits: its configuration is refused by the memory or image
/// estimate, or its run's memory or trace estimate (on the one thread a
/// point runs on, on the sweep's scene) is too large. The error names the
/// point, its keys and the key to change. A point refused for another
/// reason runs, to fail as itself.
pub fn check_sweep(
    base: &crate::explore::runner::RunBase,
    points: &[crate::explore::runner::Point],
) -> Result<(), Error> {
    let Some(mode) = RunMode::ALL.into_iter().find(|m| m.name() == base.mode) else {
        return Ok(());
    };
    let scene = crate::setup::load_scene(base.scene.as_deref())?;
    let size = SceneSize::of(&scene);
    let build = |sets: &[String]| {
        crate::setup::build_config(&scene, base.preset.as_deref(), base.config.as_deref(), sets)
    };
    for point in points {
        let mut sets: Vec<String> = base.sets.iter().chain(&point.sets).cloned().collect();
        let refused = match build(&sets) {
            Ok(config) => check_estimates(&config, mode, 1, size).err(),
            // Refused by the limits only if it builds without them.
            Err(e) => {
                sets.extend([
                    format!("limits.max_memory_mib={}", 1 << 24),
                    format!("limits.max_output_mib={}", 1 << 24),
                ]);
                build(&sets).is_ok().then_some(e)
            }
        };
        if let Some(Error::Config { key, message }) = refused {
            return Err(Error::Config {
                key,
                message: format!(
                    "at sweep point `{}`: {message}; no point was run",
                    point.name
                ),
            });
        }
    }
    Ok(())
}

fn mib(bytes: u64) -> u64 {
    bytes.div_ceil(1 << 20)
}

/// Refuse a run whose estimated memory or image files exceed the limits.
/// The error names the key whose part of the estimate is largest.
pub fn check(config: &Config) -> Result<(), Error> {
    let limits = &config.limits;
    for (key, value) in [
        ("limits.max_memory_mib", limits.max_memory_mib),
        ("limits.max_output_mib", limits.max_output_mib),
    ] {
        if !(1..=1 << 24).contains(&value) {
            return Err(Error::Config {
                key: key.into(),
                message: format!("must be between 1 and 16777216 (got {value})"),
            });
        }
    }
    if !(1..=MAX_POINTS_CEILING).contains(&limits.max_points) {
        return Err(Error::Config {
            key: "limits.max_points".into(),
            message: format!(
                "must be between 1 and {MAX_POINTS_CEILING} (got {})",
                limits.max_points
            ),
        });
    }
    // The least any mode needs, before the scene is loaded; the run's own
    // mode, thread count and scene are checked by [`check_run`].
    let e = Estimate::floor(config);
    e.refuse(config, " in any mode")?;
    if e.output > limits.max_output_mib as u64 * (1 << 20) {
        return Err(Error::Config {
            key: "image.width".into(),
            message: format!(
                "a {}x{} image would write about {} MiB of image.exr and image.png, more than \
                 limits.max_output_mib = {}; lower image.width and image.height or raise \
                 limits.max_output_mib",
                config.image.width,
                config.image.height,
                mib(e.output),
                limits.max_output_mib
            ),
        });
    }
    Ok(())
}

// ---- timing runs: the deadlock window and the trace ----------------------

/// [fraction] Once a cache's data outgrows it, the share of its requests
/// that miss, besides each line's first miss, is this times
/// `(room / data)^-0.5 (1 - room / data)^2` (`room`: the cache less one
/// way in `ways + 1`, lost to conflicts), for 64-byte or longer lines in a
/// cache of 256 lines or more; times `sqrt(64 / line)` for shorter lines,
/// and [`MISS_SHARE_FEW_LINES`] in place of it for fewer lines. Fitted to
/// the photon cache's miss rates measured at 4 KiB to 1 MiB, 16- to
/// 4096-byte lines, 1 and 8 ways, 32 and 128 final-gather rays and maps
/// of 70,000 and 150,000 photons: the rates fit 0.023 to 0.032 at 64-byte
/// lines with 32 rays a record, 0.015 at the default 128 (the default
/// frame with a 16 KiB photon cache misses 28%, where this gives 45%), up
/// to 0.064 at 16-byte lines, up to 0.059 in caches of 16 lines. A cache
/// that misses more than this is covered by the estimate's other margins
/// (`tests/trace_estimate.rs`).
pub const MISS_SHARE: f64 = 0.025;
/// [fraction] See [`MISS_SHARE`].
pub const MISS_SHARE_FEW_LINES: f64 = 0.05;
/// [pixels] With the irradiance cache on, the share of the hit points
/// taken to be records is this over the image's side (the square root of
/// its pixels), at most 1: the per-tile cache's records grow with the
/// side, not the area. The Cornell box has 83%, 51%, 28% and 14% at 32,
/// 64, 128 and 256 pixels a side (this gives 100%, 75%, 38% and 19%).
pub const RECORD_SHARE_SIDE: f64 = 48.0;
/// [cycles] A request's cycles in the channels to a cache and back.
pub const CHANNEL_CYCLES: f64 = 2.0;

/// How long a timing run may take and how large its `trace.csv` may grow,
/// estimated before it starts: each part is a bound on the cycles its
/// resource or chain adds, and [`TraceEstimate::cycles`] is their sum.
#[derive(Clone, Debug, PartialEq)]
pub struct TraceEstimate {
    /// [cycles] The run's length, at most (the parts' sum).
    pub cycles: u64,
    /// [bytes] `trace.csv`, at most: a row
    /// ([`crate::chip::trace::ROW_BYTES_ESTIMATE`]) per component every
    /// `sim.trace_interval_cycles`.
    pub bytes: u64,
    /// `(what, [cycles])` of each part, largest first.
    pub parts: Vec<(&'static str, u64)>,
}

/// The work of one chip's units, counted for the tiles it renders.
struct ChipWork {
    /// Rays the ray caster traces (segments and shadow rays).
    rays: f64,
    /// Gathers the photon gatherer runs.
    gathers: f64,
    /// [steps] Records the rays read.
    ray_steps: f64,
    /// [steps] Records the gathers read.
    gather_steps: f64,
    /// [cycles] The controller's datapath.
    controller_cycles: f64,
    /// Messages on the busiest link (the final-gather requests).
    link_messages: f64,
    /// Irradiance records (each a large message: its importance result).
    records: f64,
    /// [bytes] The tiles' frame buffers written to DRAM.
    tile_bytes: f64,
}

/// [rays] The segments of a ray: one, or in a scene with mirrors or glass
/// one per specular bounce besides.
fn segments(config: &Config, scene: SceneSize) -> f64 {
    if scene.delta {
        1.0 + config.eye.max_specular_depth as f64
    } else {
        1.0
    }
}

/// `misses` of a cache of `kib` KiB holding `data` bytes, sent
/// `requests` requests: every line once, and then, once the data outgrows
/// the cache, a share of the requests that falls as the cache holds more
/// of it (an envelope of measured miss rates, [`MISS_SHARE_AT_FULL`]).
fn misses(config: &Config, kib: u64, data: f64, requests: f64) -> f64 {
    let m = &config.memory;
    let line = m.line_bytes.max(1) as f64;
    let bytes = kib as f64 * 1024.0;
    let compulsory = (data / line).ceil() + 1.0;
    let ways = m.ways.max(1) as f64;
    let x = bytes * ways / (ways + 1.0) / data.max(1.0);
    let share = if x >= 1.0 {
        0.0
    } else {
        let base = if bytes / line < 256.0 {
            MISS_SHARE_FEW_LINES
        } else {
            MISS_SHARE * (64.0 / line).sqrt().max(1.0)
        };
        (base / x.sqrt()).min(1.0) * (1.0 - x).powi(2)
    };
    (compulsory + share * requests).min(requests)
}

/// [requests/step] The lines a record of `bytes` spans on average.
fn lines_per_record(config: &Config, bytes: u32) -> f64 {
    1.0 + (bytes.max(1) - 1) as f64 / config.memory.line_bytes.max(1) as f64
}

impl ChipWork {
    /// The work of one chip: its share of the tiles (every tile taken to
    /// be full, every sample to hit a surface, a share of them to be
    /// irradiance records ([`RECORD_SHARE_SIDE`]) (all with the cache off), and in a scene with mirrors or glass every segment to bounce
    /// `eye.max_specular_depth` times).
    fn of(config: &Config, scene: SceneSize) -> ChipWork {
        use crate::config::Sampling;
        let (w, h) = (config.image.width as u64, config.image.height as u64);
        let side = config.tile.size as u64;
        let tiles = w.div_ceil(side) * h.div_ceil(side);
        let tiles = tiles.div_ceil(config.chips.max(1) as u64) as f64;
        let pixels = (side.min(w) * side.min(h)) as f64;
        let points = pixels * config.eye.samples_per_pixel as f64;
        let segments = segments(config, scene);
        let rays_per_record = config.final_gather.rays as f64;
        let records = if config.irradiance_cache.enabled {
            let side = ((w * h) as f64).sqrt();
            (points * (RECORD_SHARE_SIDE / side).min(1.0)).ceil()
        } else {
            points
        };
        let final_gather = records * rays_per_record;
        let rays = points * (segments + config.direct.shadow_rays as f64) + final_gather * segments;
        let g = &config.gather;
        let (global, caustic) = (config.photons.global, config.photons.caustic);
        let gather_steps = points * gather_reads(g.caustic_k, caustic.max(1)) as f64
            + records * gather_reads(g.importance_k, global) as f64
            + final_gather * gather_reads(g.k, global) as f64;
        let c = &config.controller;
        let cells = (config.importance.table_theta * config.importance.table_phi) as f64;
        let tables = match config.sampling {
            Sampling::Brdf => 0.0,
            Sampling::CisProduct => 2.0,
            _ => 1.0,
        };
        // A point is compared with at most every record (those before it,
        // then, if not recorded, all of them), and interpolates from at most
        // every record.
        let (comparisons, terms) = if config.irradiance_cache.enabled {
            (
                records * (2.0 * points - records),
                (points - records) * records,
            )
        } else {
            (0.0, 0.0)
        };
        let controller = comparisons * c.decide_cycles_per_comparison as f64
            + records * tables * cells * c.pdf_cycles_per_cell as f64
            + final_gather
                * (c.ray_cycles.max(1) as f64 + cells.log2().ceil() * c.cdf_cycles_per_step as f64)
            + points * c.resolve_cycles_per_point as f64
            + terms * c.resolve_cycles_per_term as f64
            + points;
        ChipWork {
            rays: rays * tiles,
            gathers: (points + records + final_gather) * tiles,
            ray_steps: rays * ray_reads(scene.triangles) as f64 * tiles,
            gather_steps: gather_steps * tiles,
            controller_cycles: controller * tiles,
            link_messages: final_gather * segments * tiles,
            records: records * tiles,
            tile_bytes: pixels * DataKind::TileData.record_bytes() as f64 * tiles,
        }
    }
}

/// [cycles] The longest a memory request may wait with nothing moving:
/// its channels, the L1 hit, the L2 hit (with an L2) and its channels, the
/// DRAM latency, a line's transfer on the bus, and the fill's way back.
pub fn longest_memory_wait(config: &Config) -> u64 {
    let m = &config.memory;
    let clock = config.chip.clock_ghz;
    let l2 = if m.l2_kib > 0 {
        m.l2_hit_cycles as u64 + CHANNEL_CYCLES as u64
    } else {
        0
    };
    let transfer = (m.line_bytes as f64 / m.dram_bytes_per_cycle(clock)).ceil() as u64;
    CHANNEL_CYCLES as u64 + m.hit_cycles as u64 + l2 + m.dram_latency_cycles(clock) + transfer + 2
}

/// [cycles] The cycles a message of `bytes` occupies its link (1 with
/// `fifos.link_bytes_per_cycle = 0`: a message a cycle).
fn link_cycles(config: &Config, bytes: u32) -> u64 {
    match config.fifos.link_bytes_per_cycle {
        0 => 1,
        width => bytes.div_ceil(width).max(1) as u64,
    }
}

/// [bytes] The largest message a final-gather ray sends on a link: its
/// request, its secondary hit or its result.
fn final_gather_message_bytes() -> u32 {
    use crate::chip::messages::{FinalGatherRequest, IndirectResult, Message, SecondaryHit};
    [
        FinalGatherRequest::FIXED_BYTES,
        SecondaryHit::FIXED_BYTES,
        IndirectResult::FIXED_BYTES,
    ]
    .into_iter()
    .flatten()
    .max()
    .unwrap_or(0)
}

/// The trace estimate of a timing run of `config` on a scene of `scene`'s
/// size: per chip, the sum of
/// * each engine's pipelines: its records times their cycles (the larger
///   of its two per-record keys), over its pipelines;
/// * each engine's contexts: every record's request, memory wait and
///   cycles, over its contexts (the contexts hide each other's waits);
/// * the controller's datapath, every cost at its worst count;
/// * the busiest memory resource: the DRAM bus, the MSHRs of the caches
///   (each miss holds one for its fill) or the cache ports;
/// * the busiest link;
/// * each tile's chain of dependent work (its eye ray, gathers,
///   final-gather ray and indirect gather, every record a miss), once per
///   `controller.tiles_in_flight` tiles.
pub fn trace_estimate(config: &Config, scene: SceneSize) -> TraceEstimate {
    let work = ChipWork::of(config, scene);
    let m = &config.memory;
    let clock = config.chip.clock_ghz;
    let line = m.line_bytes.max(1) as f64;
    let (r, g) = (&config.ray_caster, &config.gatherer);
    let hit = m.hit_cycles as f64 + CHANNEL_CYCLES;
    let fill = longest_memory_wait(config) as f64 - m.hit_cycles as f64;
    let miss = hit + fill;
    let link = link_cycles(config, final_gather_message_bytes()) as f64;
    let largest = crate::chip::messages::largest_link_message_bytes(config);
    let record_link = link_cycles(config, largest) as f64;

    // The data each cache holds.
    let ray_data = scene.bvh_nodes as f64 * DataKind::BvhNode.record_bytes() as f64
        + scene.triangles as f64 * DataKind::Triangle.record_bytes() as f64;
    let photon_data = (config.photons.global as f64 + config.photons.caustic as f64)
        * (DataKind::KdNode.record_bytes() + DataKind::PhotonRecord.record_bytes()) as f64;
    let ray_record = DataKind::BvhNode
        .record_bytes()
        .max(DataKind::Triangle.record_bytes());
    let photon_record = DataKind::KdNode
        .record_bytes()
        .max(DataKind::PhotonRecord.record_bytes());
    let ray_requests = work.ray_steps * lines_per_record(config, ray_record);
    let gather_requests = work.gather_steps * lines_per_record(config, photon_record);
    let ray_misses = misses(config, m.ray_cache_kib as u64, ray_data, ray_requests);
    let gather_misses = misses(
        config,
        m.photon_cache_kib as u64,
        photon_data,
        gather_requests,
    );

    // An engine: `(pipelines, its contexts' bound)`.
    let engine = |pipelines: u32,
                  contexts: u32,
                  jobs: f64,
                  steps: f64,
                  step_cycles: u32,
                  job_cycles: u32,
                  requests: f64,
                  misses: f64| {
        let p = pipelines.max(1) as f64;
        let compute = steps * step_cycles.max(1) as f64 + jobs * job_cycles as f64;
        let waits = requests * hit + misses * fill + jobs * 3.0 * link;
        (
            compute / p,
            (compute + waits) / (p * contexts.max(1) as f64),
        )
    };
    let (rc_pipes, rc_contexts) = engine(
        r.pipelines,
        r.rays_per_pipeline,
        work.rays,
        work.ray_steps,
        r.node_cycles.max(r.triangle_cycles),
        r.shade_cycles,
        ray_requests,
        ray_misses,
    );
    let (g_pipes, g_contexts) = engine(
        g.engines,
        g.gathers_per_engine,
        work.gathers,
        work.gather_steps,
        g.node_cycles.max(g.photon_cycles),
        g.setup_cycles,
        gather_requests,
        gather_misses,
    );

    let tile_lines = (work.tile_bytes / line).ceil();
    let dram_misses = ray_misses + gather_misses + tile_lines;
    let bus = dram_misses * line / m.dram_bytes_per_cycle(clock);
    let mshrs = m.mshrs.max(1) as f64;
    // Each cache has its MSHRs; a miss holds one for its fill.
    let mshr = ray_misses.max(gather_misses) * fill / mshrs;
    let ports = (ray_requests.max(gather_requests) + if m.l2_kib > 0 { dram_misses } else { 0.0 })
        / m.cache_ports.max(1) as f64;
    let memory = bus.max(mshr).max(ports);
    let links = work.link_messages * link + work.records * 2.0 * record_link;

    let (w, h) = (config.image.width as u64, config.image.height as u64);
    let side = config.tile.size as u64;
    let tiles = (w.div_ceil(side) * h.div_ceil(side)).div_ceil(config.chips.max(1) as u64);
    let rounds = tiles.div_ceil(config.controller.tiles_in_flight.max(1) as u64) as f64;
    // A tile's dependent chain: each segment of its eye ray, its shadow
    // rays one after another, its three gathers and a final-gather ray's
    // segments, at a wait per record read of `ray_wait` and `gather_wait`.
    let segments = segments(config, scene);
    let gk = &config.gather;
    let chain = |ray_wait: f64, gather_wait: f64| {
        let per_ray = ray_reads(scene.triangles) as f64
            * (lines_per_record(config, ray_record) * ray_wait
                + r.node_cycles.max(r.triangle_cycles) as f64)
            + r.shade_cycles as f64
            + 3.0 * link;
        let per_gather = |k: u32, photons: u32| {
            gather_reads(k, photons.max(1)) as f64
                * (lines_per_record(config, photon_record) * gather_wait
                    + g.node_cycles.max(g.photon_cycles) as f64)
                + g.setup_cycles as f64
                + 3.0 * link
        };
        per_ray * (2.0 * segments + 1.0)
            + per_gather(gk.caustic_k, config.photons.caustic)
            + per_gather(gk.importance_k, config.photons.global)
            + per_gather(gk.k, config.photons.global)
            + 2.0 * miss
    };
    // The first tiles find the caches cold: every read misses. The later
    // ones miss as often as the caches' requests do on the whole.
    // The controller decides, draws and resolves each tile on its path.
    let per_tile = work.controller_cycles / tiles.max(1) as f64;
    let cold = chain(miss, miss) + per_tile;
    let warm = chain(
        hit + fill * ray_misses / ray_requests.max(1.0),
        hit + fill * gather_misses / gather_requests.max(1.0),
    ) + per_tile;

    // The resources work at once: the busiest bounds the run's throughput.
    // The controller's datapath also runs between the tiles in flight.
    let resources = [
        ("the ray caster's pipelines", rc_pipes),
        ("the photon gatherer's pipelines", g_pipes),
        ("the controller's datapath", work.controller_cycles),
        ("the busiest memory resource", memory),
        ("the busiest link", links),
    ];
    let busiest = resources
        .into_iter()
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .expect("five resources");
    let in_flight = config.controller.tiles_in_flight.max(1) as f64;
    let mut parts = vec![
        busiest,
        ("the ray caster's contexts", rc_contexts),
        ("the photon gatherer's contexts", g_contexts),
        (
            "the controller between tiles in flight",
            work.controller_cycles / in_flight,
        ),
        (
            "each tile's chain of dependent reads",
            cold + warm * (rounds - 1.0),
        ),
    ];
    parts.retain(|p| p.1 > 0.0);
    parts.sort_by(|a, b| b.1.total_cmp(&a.1));
    let parts: Vec<(&'static str, u64)> = parts
        .into_iter()
        .map(|(what, c)| (what, as_cycles(c)))
        .collect();
    let cycles = parts
        .iter()
        .map(|p| p.1)
        .fold(0, u64::saturating_add)
        .max(1);
    let rows = crate::chip::trace::rows_per_interval(config.chips as u64, 7, 23);
    let intervals = cycles.div_ceil(config.sim.trace_interval_cycles.max(1)) + 1;
    TraceEstimate {
        cycles,
        bytes: intervals
            .saturating_mul(rows)
            .saturating_mul(crate::chip::trace::ROW_BYTES_ESTIMATE),
        parts,
    }
}

/// [cycles] Rounded up, saturating.
fn as_cycles(c: f64) -> u64 {
    if c >= u64::MAX as f64 {
        u64::MAX
    } else {
        c.ceil() as u64
    }
}

/// `(cycles, why)`: the longest stretch a healthy timing run of `config`
/// may have in which no unit is busy and nothing moves: a memory request
/// waiting out its fixed latencies ([`longest_memory_wait`]), or a message
/// crossing a narrow link. `sim.deadlock_cycles` must exceed twice it.
pub fn quiet_stretch(config: &Config) -> (u64, String) {
    let wait = longest_memory_wait(config);
    let link = if config.fifos.link_bytes_per_cycle == 0 {
        0
    } else {
        link_cycles(
            config,
            crate::chip::messages::largest_link_message_bytes(config),
        )
    };
    if link > wait {
        (
            link,
            format!(
                "the largest message on a link ({link} cycles at fifos.link_bytes_per_cycle = {})",
                config.fifos.link_bytes_per_cycle
            ),
        )
    } else {
        (
            wait,
            format!(
                "the longest memory wait: the channels, the cache hit time, the L2 hit time \
                 (memory.l2_hit_cycles, with an L2) both ways, the DRAM latency and a line's \
                 transfer ({wait} cycles at this clock)"
            ),
        )
    }
}

/// Refuse a timing run of `config` whose deadlock window a healthy chip
/// could outlast ([`quiet_stretch`]).
pub fn check_deadlock_window(config: &Config) -> Result<(), Error> {
    let (quiet, why) = quiet_stretch(config);
    if config.sim.deadlock_cycles <= 2 * quiet {
        return Err(Error::Config {
            key: "sim.deadlock_cycles".into(),
            message: format!(
                "must exceed twice {why}, so at least {}; got {}",
                2 * quiet + 1,
                config.sim.deadlock_cycles
            ),
        });
    }
    Ok(())
}

/// Refuse a timing run of `config` on a scene of `scene`'s size whose
/// `trace.csv` would outgrow `sim.max_trace_mib` ([`trace_estimate`]).
pub fn check_trace(config: &Config, scene: SceneSize) -> Result<(), Error> {
    let e = trace_estimate(config, scene);
    let limit = config.sim.max_trace_mib as u64 * (1 << 20);
    if e.bytes > limit {
        let interval =
            (config.sim.trace_interval_cycles as u128 * e.bytes as u128).div_ceil(limit as u128);
        let list: Vec<String> = e
            .parts
            .iter()
            .take(3)
            .map(|(what, c)| format!("{c} for {what}"))
            .collect();
        return Err(Error::Config {
            key: "sim.trace_interval_cycles".into(),
            message: format!(
                "a trace row every {} cycles of a run estimated at up to {} cycles ({}) would \
                 make trace.csv about {} MiB, more than sim.max_trace_mib = {}; set \
                 sim.trace_interval_cycles to at least {interval} or raise sim.max_trace_mib",
                config.sim.trace_interval_cycles,
                e.cycles,
                list.join(", "),
                mib(e.bytes),
                config.sim.max_trace_mib,
            ),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::ConfigBuilder;

    fn error(sets: &[&str]) -> Option<String> {
        let mut b = ConfigBuilder::new();
        for s in sets {
            b.set(s).unwrap();
        }
        b.build().err().map(|e| e.to_string())
    }

    #[test]
    fn the_defaults_are_far_below_the_limits() {
        let e = Estimate::floor(&Config::default());
        assert!(e.memory() < 64 << 20, "{e:?}");
        assert_eq!(error(&[]), None);
    }

    #[test]
    fn absurd_runs_are_refused_with_the_estimate() {
        let e = error(&["image.width=16384", "image.height=16384"]).unwrap();
        assert!(
            e.contains("`image.width`") && e.contains("8192 MiB for 16384x16384 pixels"),
            "{e}"
        );
        let e = error(&["photons.global=100000000", "photons.caustic=100000000"]).unwrap();
        assert!(
            e.contains("`photons.global`") && e.contains("15259 MiB for"),
            "{e}"
        );
        let e = error(&[
            "image.width=9000",
            "image.height=9000",
            "limits.max_memory_mib=100000",
        ])
        .unwrap();
        assert!(e.contains("limits.max_output_mib = 1024"), "{e}");
        assert_eq!(
            error(&[
                "image.width=16384",
                "image.height=16384",
                "limits.max_memory_mib=20000",
                "limits.max_output_mib=5000"
            ]),
            None
        );
    }
}
