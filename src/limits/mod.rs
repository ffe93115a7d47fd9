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
//! what it was measured at; in `memory_estimate`); `tests/memory_estimate.rs` holds
//! the whole to 1..2 times the measured peak over a grid of configurations.
//! A timing run is also refused, by [`crate::chip::check_config`], which
//! every caller of the chip model makes, if its deadlock window is shorter
//! than twice the longest stretch a healthy chip may move nothing
//! ([`quiet_stretch`], in `deadlock`), or if its `trace.csv` would outgrow
//! `sim.max_trace_mib` ([`check_trace`]: the run's length from
//! [`trace_estimate`], in `trace_estimate`, held to 1..10 times the measured run by
//! `tests/trace_estimate.rs`, and the rows' bytes at that length from
//! [`crate::chip::observers::trace::size_bound`]). A sweep checks every point's
//! estimates before it runs one ([`check_sweep`], [`check_point`]).

mod deadlock;
mod memory_estimate;
mod scene;
mod trace_estimate;

use std::path::Path;

use serde::{Deserialize, Serialize};

pub use deadlock::{
    CHANNEL_CYCLES, check_deadlock_window, dram_latency_bound, dram_line_cycles,
    dram_mean_latency_bound, longest_memory_wait, mean_memory_wait, quiet_stretch,
};
use memory_estimate::mib;
pub use memory_estimate::*;
pub use scene::*;
pub use trace_estimate::{
    MISS_SHARE, MISS_SHARE_FEW_LINES, RECORD_SHARE_SIDE, TraceEstimate, check_trace, trace_estimate,
};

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

/// Refuse a run of `config` in `mode` on `threads` threads, of a scene of
/// `scene`'s size, estimated to need more than `limits.max_memory_mib`, or
/// whose tag arrays would allocate more. (A timing run's deadlock window
/// and trace are checked with the rest of the chip's configuration, by
/// [`crate::chip::check_config`], which every caller of the chip makes.)
pub fn check_run(
    config: &Config,
    mode: RunMode,
    threads: usize,
    scene: SceneSize,
) -> Result<(), Error> {
    Estimate::for_run(config, mode, threads, scene)
        .refuse(config, &format!(" in {} mode", mode.name()))
}

/// Refuse one point of a sweep, a run of `config` in `mode` on the one
/// thread a point runs on, of a scene of `scene`'s size, whose memory
/// estimate, or in timing mode whose trace, exceeds its limit.
pub fn check_point(config: &Config, mode: RunMode, scene: SceneSize) -> Result<(), Error> {
    check_run(config, mode, 1, scene)?;
    if mode == RunMode::Timing {
        check_trace(config, scene)?;
    }
    Ok(())
}

/// Refuse a sweep, before any of its points runs, if a point's run would
/// exceed the limits ([`check_point`], or the memory and image estimates
/// of [`check`]). The sweep's runs are in `mode` (`timing`, `memory` or
/// `functional`; no check for another) on `scene` (none: the embedded
/// Cornell box), from `preset`, the `config` file and `base_sets`, and
/// each of `points` is its name and its own `KEY=VALUE`s. The error names
/// the point, its keys and the key to change. A point refused for another
/// reason runs, to fail as itself.
pub fn check_sweep<'a>(
    mode: &str,
    scene: Option<&Path>,
    preset: Option<&str>,
    config: Option<&Path>,
    base_sets: &[String],
    points: impl IntoIterator<Item = (&'a str, &'a [String])>,
) -> Result<(), Error> {
    let Some(mode) = RunMode::ALL.into_iter().find(|m| m.name() == mode) else {
        return Ok(());
    };
    let scene = crate::setup::load_scene(scene)?;
    let size = SceneSize::of(&scene);
    let build = |sets: &[String]| crate::setup::build_config(&scene, preset, config, sets);
    for (name, point_sets) in points {
        let mut sets: Vec<String> = base_sets.iter().chain(point_sets).cloned().collect();
        let refused = match build(&sets) {
            Ok(config) => check_point(&config, mode, size).err(),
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
                message: format!("at sweep point `{name}`: {message}; no point was run"),
            });
        }
    }
    Ok(())
}

/// Refuse a run whose estimated memory or image files exceed the limits.
/// The error names the key whose part of the estimate is largest.
pub fn check(config: &Config) -> Result<(), Error> {
    // Each key's range is the registry's (checked before this).
    let limits = &config.limits;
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
