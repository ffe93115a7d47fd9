//! The cycle-level chip model.
//!
//! ```text
//!  host ──tile_assignments──▶ controller ──finished_tiles──▶ host
//!                             │  ▲  ▲  ▲
//!            eye_requests ────┘  │  │  └──── gather_results, indirect_results
//!            final_gather_rays   │  │                      ▲
//!                  ▼             │  └ final_gather_misses  │
//!              ray caster ──eye_hits                        │
//!                  │                                        │
//!                  └──secondary_hits──▶ photon gatherer ────┘
//!                                      ▲ hit_gathers (controller)
//!   ray caster ⇄ ray cache ─┐                  photon gatherer ⇄ photon cache ─┐
//!   controller (tile writes, uncached) ────────────────────────────────────────┤
//!                                                                    DRAM (round-robin)
//! ```
//!
//! Units ([`controller`], [`ray_caster`], [`gatherer`], [`host`]) are clocked
//! state machines that own their state and counters; [`fifo::Fifo`]s are
//! their only coupling; [`system`] wires them and runs the clock. The units
//! call the functional stages of [`crate::render`] when a request starts,
//! record every record those stages read ([`engine::StepRecorder`]), and
//! replay the reads through [`memory`] at the simulated time, so the image
//! is the functional renderer's, byte for byte.

pub mod config;
pub mod controller;
pub mod engine;
pub mod fifo;
pub mod gatherer;
pub mod host;
pub mod memory;
pub mod messages;
pub mod ray_caster;
pub mod report;
pub mod state;
pub mod system;
pub mod trace;

use crate::config::Config;
use crate::error::Error;
use crate::math::Color;
use crate::photon::PhotonMaps;
use crate::render::functional::{Resolved, Work};
use crate::scene::Scene;
use memory::{Layout, LayoutCounts};

/// What every unit reads and nobody writes: the scene, the photon maps, the
/// configuration, and where the data lives in each chip's DRAM.
pub struct World<'a> {
    pub scene: &'a Scene,
    pub maps: &'a PhotonMaps,
    pub config: &'a Config,
    pub layout: Layout,
    pub resolved: Resolved,
}

impl<'a> World<'a> {
    pub fn new(scene: &'a Scene, maps: &'a PhotonMaps, config: &'a Config) -> Self {
        let layout = Layout::new(&LayoutCounts {
            bvh_nodes: scene.bvh_nodes().len() as u64,
            triangles: scene.triangles.len() as u64,
            global_photons: maps.global.len() as u64,
            caustic_photons: maps.caustic.len() as u64,
            pixels: config.image.width as u64 * config.image.height as u64,
        });
        World {
            scene,
            maps,
            config,
            layout,
            resolved: Resolved::new(scene, config),
        }
    }
}

/// The outputs of a timing run.
pub struct Simulation {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<Color>,
    pub work: Work,
    pub cycles: u64,
    pub report: report::Report,
    /// `trace.csv`.
    pub trace_csv: String,
}

/// Checks that need the whole configuration, made before the first cycle.
pub fn check_config(config: &Config) -> Result<(), Error> {
    // Nothing moves while a request waits out the fixed latencies, so a
    // shorter deadlock window would report a healthy chip as stuck.
    let m = &config.memory;
    let wait = m.dram_latency_cycles(config.chip.clock_ghz) + m.hit_cycles as u64;
    if config.sim.deadlock_cycles <= 2 * wait {
        return Err(Error::Config {
            key: "sim.deadlock_cycles".into(),
            message: format!(
                "must exceed twice the DRAM latency plus the cache hit time ({} cycles at this clock); got {}",
                2 * wait,
                config.sim.deadlock_cycles
            ),
        });
    }
    let per_tile = controller::tile_record_bytes(config);
    let need = per_tile * config.controller.tiles_in_flight as u64;
    let have = config.controller.tile_memory_kib as u64 * 1024;
    if need > have {
        return Err(Error::Config {
            key: "controller.tile_memory_kib".into(),
            message: format!(
                "{} tiles of {}x{} pixels at {} samples and {} final-gather rays need {} KiB \
                 of tile memory ({} KiB each, worst case); {} KiB is configured",
                config.controller.tiles_in_flight,
                config.tile.size,
                config.tile.size,
                config.eye.samples_per_pixel,
                config.final_gather.rays,
                need.div_ceil(1024),
                per_tile.div_ceil(1024),
                have / 1024
            ),
        });
    }
    Ok(())
}

/// Simulate the chips rendering the image. `progress` is called with
/// `(tiles done, tiles total)` whenever a tile reaches the host.
pub fn simulate(
    scene: &Scene,
    maps: &PhotonMaps,
    config: &Config,
    progress: &dyn Fn(u64, u64),
) -> Result<Simulation, Error> {
    check_config(config)?;
    let world = World::new(scene, maps, config);
    let mut system = system::System::new(&world);
    let mut trace = trace::TraceRecorder::new(config.sim.trace_interval_cycles);
    let total = system.host.tiles_total() as u64;
    let mut reported = 0;
    system.run(|s| {
        trace.observe(s);
        let done = s.host.stats.tiles_finished;
        if done != reported {
            reported = done;
            progress(done, total);
        }
    })?;
    trace.finish(&system);
    let mut work = system.host.work.clone();
    work.add_photons(maps);
    let report = report::Report::new(&system, &work);
    Ok(Simulation {
        width: config.image.width,
        height: config.image.height,
        pixels: system.host.pixels.clone(),
        work,
        cycles: system.cycle,
        report,
        trace_csv: trace.into_csv(),
    })
}
