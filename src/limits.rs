//! Runs too large for the machine are refused before anything is allocated.
//!
//! [`check`] (part of [`Config::validate`]) estimates, from the configuration
//! alone, the memory a run needs and the bytes of `image.exr` and
//! `image.png` it writes, and refuses the run when either is above its limit
//! (`limits.max_memory_mib`, `limits.max_output_mib`), with the estimate and
//! its parts in the message. The estimates are generous: they were measured
//! on the Cornell box (peak resident memory of `pmsim run`) and rounded up.
//! The scene itself is not counted (it is loaded before the configuration
//! is built), nor is `trace.csv`, which has its own limit
//! (`sim.max_trace_mib`, [`crate::chip::check_config`]).

use serde::{Deserialize, Serialize};

use crate::config::Config;
use crate::error::Error;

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

/// [bytes/pixel] Memory per pixel: the frame buffer and each tile's result
/// (28 bytes), the EXR and PNG encodings (15 bytes); measured 37 at 2048x2048.
pub const MEMORY_PER_PIXEL: u64 = 48;
/// [bytes/photon] Memory per stored photon: the traced photon (40 bytes)
/// and its kd-tree node and record (28 bytes); measured 70 at 10^7 photons.
pub const MEMORY_PER_PHOTON: u64 = 80;
/// [bytes/hit point] A hit point of a tile being rendered, with its record
/// slots and results, besides its energy table and final-gather rays.
pub const MEMORY_PER_HIT_POINT: u64 = 256;
/// [bytes/ray] One final-gather ray of a tile being rendered.
pub const MEMORY_PER_FINAL_GATHER_RAY: u64 = 48;
/// [tiles] Tiles the estimate takes to be rendered at once, at least: the
/// functional renderer works on one per thread (two on this project's
/// machines), the chip on `controller.tiles_in_flight`.
pub const MIN_TILES_AT_ONCE: u64 = 2;
/// [bytes/pixel] `image.exr` (three 32-bit floats, uncompressed at worst)
/// and `image.png` (three bytes).
pub const OUTPUT_PER_PIXEL: u64 = 15;

/// A run's estimated memory, in parts, and its image files.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Estimate {
    /// [bytes] [`MEMORY_PER_PIXEL`] for every pixel.
    pub pixels: u64,
    /// [bytes] [`MEMORY_PER_PHOTON`] for every photon of both maps.
    pub photons: u64,
    /// [bytes] The tiles rendered at once: each hit point of a tile
    /// ([`MEMORY_PER_HIT_POINT`], 4 bytes per energy-table cell and
    /// [`MEMORY_PER_FINAL_GATHER_RAY`] per final-gather ray).
    pub tiles: u64,
    /// [bytes] `image.exr` and `image.png`.
    pub output: u64,
}

impl Estimate {
    pub fn new(config: &Config) -> Estimate {
        let (w, h) = (config.image.width as u64, config.image.height as u64);
        let pixels = w * h;
        let photons = config.photons.global as u64 + config.photons.caustic as u64;
        let side = config.tile.size as u64;
        let points = side.min(w) * side.min(h) * config.eye.samples_per_pixel as u64;
        let cells = config.importance.table_theta as u64 * config.importance.table_phi as u64;
        let per_point = MEMORY_PER_HIT_POINT
            + 4 * cells
            + MEMORY_PER_FINAL_GATHER_RAY * config.final_gather.rays as u64;
        let tiles_at_once = (config.controller.tiles_in_flight as u64).max(MIN_TILES_AT_ONCE);
        Estimate {
            pixels: pixels.saturating_mul(MEMORY_PER_PIXEL),
            photons: photons.saturating_mul(MEMORY_PER_PHOTON),
            tiles: points
                .saturating_mul(per_point)
                .saturating_mul(tiles_at_once),
            output: pixels.saturating_mul(OUTPUT_PER_PIXEL),
        }
    }

    /// [bytes] The whole memory estimate.
    pub fn memory(&self) -> u64 {
        self.pixels
            .saturating_add(self.photons)
            .saturating_add(self.tiles)
    }
}

/// [bytes/line] A cache line's tag and its last-use stamp (two `u64`s of
/// [`crate::memory::TagStore`]), allocated for every line of every cache.
pub const TAG_BYTES_PER_LINE: u64 = 16;
/// [reads/ray] Reads (BVH nodes and triangles) memory mode logs per ray,
/// generously (the `large` scene averages under 40).
pub const READS_PER_RAY: u64 = 64;
/// [reads/photon] Reads memory mode logs per photon a gather visits (its
/// record and about one kd-tree node).
pub const READS_PER_GATHERED_PHOTON: u64 = 2;
/// [bytes/read] A logged read (its address in 4-byte words, a `u32`).
pub const BYTES_PER_READ: u64 = 4;
/// [bytes/gather] A gather held for the Hilbert sort, as held and as
/// sorted ([`crate::memsim::HELD_GATHER_BYTES`] each, and the sort key).
pub const BYTES_PER_HELD_GATHER: u64 = 2 * crate::memsim::HELD_GATHER_BYTES + 16;

/// [bytes] The tag arrays of the caches of one chip (or of memory mode's
/// one hierarchy): the ray and photon caches and the L2.
pub fn tag_bytes(config: &Config) -> u64 {
    let m = &config.memory;
    let lines = |kib: u32| (kib as u64 * 1024 / m.line_bytes.max(1) as u64).max(1);
    let l2 = if m.l2_kib > 0 { lines(m.l2_kib) } else { 0 };
    (lines(m.ray_cache_kib) + lines(m.photon_cache_kib) + l2).saturating_mul(TAG_BYTES_PER_LINE)
}

/// What `--mode memory` holds besides a functional run: its tag arrays,
/// the reads of the tiles in flight (a window rendering while the one
/// before goes through the caches: a row of tiles under `naive`, two tiles
/// a thread otherwise) and, under `hilbert`, every gather of the frame.
pub fn memory_mode_bytes(config: &Config, threads: usize) -> u64 {
    use crate::config::Order;
    let (w, h) = (config.image.width as u64, config.image.height as u64);
    let spp = config.eye.samples_per_pixel as u64;
    let side = config.tile.size as u64;
    let rays = config.final_gather.rays as u64;
    let g = &config.gather;
    let per_point_reads = (1 + rays) * READS_PER_RAY
        + (g.caustic_k as u64 + g.importance_k as u64 + rays * g.k as u64)
            * READS_PER_GATHERED_PHOTON;
    let window_points = match config.reorder.order {
        Order::Naive => w * side.min(h) * spp,
        _ => 2 * threads.max(1) as u64 * side.min(w) * side.min(h) * spp,
    }
    .min(w * h * spp);
    let logs = (2 * window_points)
        .saturating_mul(per_point_reads)
        .saturating_mul(BYTES_PER_READ);
    let held = if config.reorder.order == Order::Hilbert {
        (w * h * spp)
            .saturating_mul(rays + 2)
            .saturating_mul(BYTES_PER_HELD_GATHER)
    } else {
        0
    };
    tag_bytes(config).saturating_add(logs).saturating_add(held)
}

/// Refuse a timing run whose caches' tag arrays, on every chip, with the
/// rest of the estimate, exceed `limits.max_memory_mib`.
pub fn check_timing(config: &Config) -> Result<(), Error> {
    let tags = tag_bytes(config).saturating_mul(config.chips as u64);
    check_with(
        config,
        tags,
        "the caches' tag arrays (16 B a line of every cache, on every chip)",
        "memory.ray_cache_kib",
    )
}

/// Refuse a memory-mode run whose tag arrays, read logs and held gathers,
/// with the rest of the estimate, exceed `limits.max_memory_mib`.
pub fn check_memory_mode(config: &Config, threads: usize) -> Result<(), Error> {
    check_with(
        config,
        memory_mode_bytes(config, threads),
        "memory mode's tag arrays, the reads of the tiles in flight and (hilbert) the gathers held",
        "final_gather.rays",
    )
}

fn check_with(config: &Config, extra: u64, what: &str, key: &str) -> Result<(), Error> {
    let e = Estimate::new(config);
    let total = e.memory().saturating_add(extra);
    let limit = config.limits.max_memory_mib as u64 * (1 << 20);
    if total <= limit {
        return Ok(());
    }
    Err(Error::Config {
        key: key.into(),
        message: format!(
            "the run would need about {} MiB of memory ({} MiB for {what}, {} MiB for the \
             pixels, photons and tiles), more than limits.max_memory_mib = {}; make the caches \
             or the run smaller, or raise limits.max_memory_mib",
            mib(total),
            mib(extra),
            mib(e.memory()),
            config.limits.max_memory_mib
        ),
    })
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
    let e = Estimate::new(config);
    let memory_limit = limits.max_memory_mib as u64 * (1 << 20);
    if e.memory() > memory_limit {
        let largest = [
            (e.pixels, "image.width"),
            (e.photons, "photons.global"),
            (e.tiles, "final_gather.rays"),
        ]
        .into_iter()
        .max_by_key(|(bytes, _)| *bytes)
        .map(|(_, key)| key)
        .expect("three parts");
        return Err(Error::Config {
            key: largest.into(),
            message: format!(
                "the run would need about {} MiB of memory ({} MiB for {}x{} pixels, {} MiB for \
                 {} photons, {} MiB for the tiles rendered at once), more than \
                 limits.max_memory_mib = {}; lower image.width and image.height, photons.global \
                 and photons.caustic, or tile.size and final_gather.rays, or raise \
                 limits.max_memory_mib",
                mib(e.memory()),
                mib(e.pixels),
                config.image.width,
                config.image.height,
                mib(e.photons),
                config.photons.global as u64 + config.photons.caustic as u64,
                mib(e.tiles),
                limits.max_memory_mib
            ),
        });
    }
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
        let e = Estimate::new(&Config::default());
        assert!(e.memory() < 64 << 20, "{e:?}");
        assert_eq!(error(&[]), None);
    }

    #[test]
    fn absurd_runs_are_refused_with_the_estimate() {
        let e = error(&["image.width=16384", "image.height=16384"]).unwrap();
        assert!(
            e.contains("`image.width`") && e.contains("12288 MiB for 16384x16384 pixels"),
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
