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
//! 1..2 times the measured peak over a grid of configurations. `trace.csv`
//! has its own limit (`sim.max_trace_mib`, [`crate::chip::check_config`]).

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
}

impl SceneSize {
    pub fn of(scene: &crate::scene::Scene) -> Self {
        SceneSize {
            triangles: scene.triangles.len() as u64,
            bvh_nodes: scene.bvh_nodes().len() as u64,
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
    Estimate::for_run(config, mode, threads, scene)
        .refuse(config, &format!(" in {} mode", mode.name()))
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
