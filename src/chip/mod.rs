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
//!                                      ▲ caustic_gathers, importance_gathers
//!                                        (controller; two queues)
//!   ray caster ⇄ ray cache ─┐                  photon gatherer ⇄ photon cache ─┐
//!   controller (tile writes, uncached) ────────────────────────────────────────┤
//!                                                                    DRAM (round-robin)
//! ```
//!
//! Units ([`units::controller`], [`units::ray_caster`], [`units::gatherer`],
//! [`units::host`], and the caches and DRAMs of [`memory`]) are clocked
//! state machines that own their state and counters; [`kernel::fifo::Fifo`]s
//! are their only coupling; [`wiring`] connects them and [`system`] runs
//! the clock, which [`observers`] watch. The units
//! call the functional stages of [`crate::render`] when a request starts,
//! record every record those stages read ([`steps::StepRecorder`]), and
//! replay the reads through [`memory`] at the simulated time, so the image
//! is the functional renderer's, byte for byte.

pub mod ahead;
pub mod kernel;
pub mod memory;
pub mod messages;
pub mod observers;
pub mod steps;
pub mod system;
#[cfg(test)]
pub(crate) mod testing;
pub mod units;
pub mod wiring;
pub mod world;

use world::World;

use observers::{conservation, perfetto, trace, utilization, waveform};
use units::controller;

use crate::config::Config;
use crate::error::Error;
use crate::limits::SceneSize;
use crate::math::Color;
use crate::photon::PhotonMaps;
use crate::render::functional::Work;
use crate::scene::Scene;

/// The outputs of a timing run.
pub struct Simulation {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<Color>,
    pub pixel_writes: crate::invariants::PixelWrites,
    pub work: Work,
    pub cycles: u64,
    pub report: utilization::Report,
    /// `trace.csv` (empty when it was streamed to a writer).
    pub trace_csv: String,
    /// Why a watchdog stopped the run before its end (`None`: it finished).
    /// The report then holds what was counted so far.
    pub stopped: Option<Error>,
    /// The chip model's invariants (the pixels' check is the caller's,
    /// from [`Simulation::pixel_writes`]).
    pub invariants: Vec<crate::invariants::Check>,
}

/// Watchdogs of a timing run (`--max-cycles` and `--timeout`), and the
/// threads it may use.
#[derive(Clone, Copy, Debug, Default)]
pub struct Limits {
    /// Threads (`--threads`): the clocked thread and the workers that
    /// compute functional work ahead ([`ahead`]); `None`: rayon's count.
    pub threads: Option<usize>,
    /// [cycles] Stop on reaching this cycle.
    pub max_cycles: Option<u64>,
    /// Stop once this much host time has passed since the run began.
    pub timeout: Option<std::time::Duration>,
}

/// Checks that need the whole configuration and the scene's size, made
/// before the first cycle by every caller of the chip model (`pmsim run`,
/// a sweep's plan for each point, [`simulate_with`] for a library caller):
/// the chip's counterparts of the orders and caches, the deadlock window
/// ([`crate::limits::check_deadlock_window`]), the trace's size
/// ([`crate::limits::check_trace`]) and the controller's tile memory.
pub fn check_config(config: &Config, scene: SceneSize) -> Result<(), Error> {
    let order = config.reorder.order;
    if !order.on_chip() {
        return Err(Error::Config {
            key: "reorder.order".into(),
            message: format!(
                "`{}` has no chip counterpart: the chip issues its queries tile by tile with \
                 bounded storage; use `tiled` (tiles without reordering), `bins`, `hashed` or \
                 `both` here, or run `{}` with --mode memory",
                order.name(),
                order.name()
            ),
        });
    }
    if config.irradiance_cache.enabled
        && config.irradiance_cache.kind == crate::config::IrradianceCacheKind::Sequential
    {
        return Err(Error::Config {
            key: "irradiance_cache.kind".into(),
            message: "`sequential` (Ward's cache over the whole image) has no chip counterpart: \
                      each point waits for every earlier record's final gathers, so tiles \
                      could not run independently; the chip's cache is `per-tile`. Run \
                      `sequential` with --mode memory or --mode functional"
                .into(),
        });
    }
    // The chip's engines size each read by its kind's split record.
    if config.memory.photon_layout != crate::memory::layout::PhotonLayout::Split {
        return Err(Error::Config {
            key: "memory.photon_layout".into(),
            message: format!(
                "`{}` is measured in memory mode only (--mode memory): the chip's units size \
                 their reads by the split layout's 16-byte nodes and 12-byte records",
                config.memory.photon_layout.name()
            ),
        });
    }
    // Nothing moves while a request waits out its latencies, or while a
    // message crosses a narrow link, so a shorter deadlock window would
    // report a healthy chip as stuck.
    crate::limits::check_deadlock_window(config)?;
    crate::limits::check_trace(config, scene)?;
    let per_tile = controller::tile_record_bytes(config);
    let need = per_tile * config.controller.tiles_in_flight as u64;
    let have = config.controller.tile_memory_kib as u64 * 1024;
    if need > have {
        let sorted = if config.reorder.bins_hold_rays() {
            ": sorted bins (reorder.binning = sort) hold every final-gather ray of a tile"
        } else {
            ""
        };
        return Err(Error::Config {
            key: "controller.tile_memory_kib".into(),
            message: format!(
                "{} tiles of {}x{} pixels at {} samples and {} final-gather rays need {} KiB \
                 of tile memory ({} KiB each, worst case){sorted}; {} KiB is configured",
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

/// Simulate the chips rendering the image, with the trace in memory.
/// `progress` is called with `(tiles done, tiles total)` whenever a tile
/// reaches the host.
pub fn simulate(
    scene: &Scene,
    maps: &PhotonMaps,
    config: &Config,
    progress: &dyn Fn(u64, u64),
) -> Result<Simulation, Error> {
    let mut trace = Vec::new();
    let mut sim = simulate_to(scene, maps, config, progress, &mut trace, None)?;
    sim.trace_csv = String::from_utf8(trace).expect("the trace is ASCII");
    Ok(sim)
}

/// Simulate the chips rendering the image, streaming `trace.csv` to `trace`
/// and, if given, a timeline (`trace.perfetto.json`) to `perfetto`.
pub fn simulate_to(
    scene: &Scene,
    maps: &PhotonMaps,
    config: &Config,
    progress: &dyn Fn(u64, u64),
    trace: &mut dyn std::io::Write,
    perfetto: Option<&mut dyn std::io::Write>,
) -> Result<Simulation, Error> {
    simulate_limited(
        scene,
        maps,
        config,
        progress,
        trace,
        perfetto,
        Limits::default(),
    )
}

/// [`simulate_to`] under watchdogs: a run they stop returns its report so
/// far, with [`Simulation::stopped`] saying why.
pub fn simulate_limited(
    scene: &Scene,
    maps: &PhotonMaps,
    config: &Config,
    progress: &dyn Fn(u64, u64),
    trace: &mut dyn std::io::Write,
    perfetto: Option<&mut dyn std::io::Write>,
    limits: Limits,
) -> Result<Simulation, Error> {
    simulate_with(scene, maps, config, progress, trace, perfetto, None, limits)
}

/// [`simulate_limited`] that also writes a waveform (`--waveform`).
#[allow(clippy::too_many_arguments)]
pub fn simulate_with(
    scene: &Scene,
    maps: &PhotonMaps,
    config: &Config,
    progress: &dyn Fn(u64, u64),
    trace: &mut dyn std::io::Write,
    perfetto: Option<&mut dyn std::io::Write>,
    waveform: Option<waveform::WaveformOut<'_>>,
    limits: Limits,
) -> Result<Simulation, Error> {
    let size = SceneSize::of(scene);
    check_config(config, size)?;
    if let Some(w) = &waveform {
        waveform::check(config, w.format, size)?;
    }
    let world = World::new(scene, maps, config);
    let mut system = system::System::new(&world)?;
    system.stop_at = limits.max_cycles.unwrap_or(u64::MAX);
    system.threads = limits.threads.unwrap_or_else(rayon::current_num_threads);
    let started = std::time::Instant::now();
    let mut calls = 0u32;
    let interval = config.sim.trace_interval_cycles;
    let limit = config.sim.max_trace_mib as u64 * 1024 * 1024;
    let mut recorder = trace::TraceRecorder::new(interval, limit, std::io::BufWriter::new(trace));
    let total = system.host.tiles_total() as u64;
    let mut reported = 0;
    let mut timeline =
        perfetto.map(|out| perfetto::PerfettoRecorder::new(&system, std::io::BufWriter::new(out)));
    let wave_file = waveform.as_ref().map(|w| w.format.file_name());
    let mut wave = match waveform {
        Some(w) => Some(waveform::WaveformRecorder::new(&system, w)?),
        None => None,
    };
    // The timeline and the waveforms record cycle by cycle; the trace and
    // the progress bar need only the rows and the tiles' returns.
    let every_cycle = timeline.is_some() || wave.is_some();
    let outcome = system.run(interval, every_cycle, |s| {
        // Reading the clock every cycle would cost more than the cycle.
        calls = calls.wrapping_add(1);
        if !every_cycle || calls.is_multiple_of(4096) {
            let stop = |limit: String| Error::Stopped {
                cycle: s.cycle,
                limit,
                what: String::new(),
            };
            if crate::interrupt::interrupted() {
                return Err(stop(crate::interrupt::LIMIT.into()));
            }
            if let Some(timeout) = limits.timeout
                && started.elapsed() >= timeout
            {
                return Err(stop(format!("--timeout {} s", timeout.as_secs_f64())));
            }
        }
        recorder.observe(s)?;
        if let Some(t) = timeline.as_mut() {
            t.observe(s)?;
        }
        if let Some(w) = wave.as_mut() {
            w.observe(s)?;
        }
        let done = s.host.stats.tiles_finished;
        if done != reported {
            reported = done;
            progress(done, total);
        }
        Ok(())
    });
    let stopped = match outcome {
        Ok(()) => None,
        Err(e @ Error::Stopped { .. }) => Some(e),
        Err(e) => return Err(e),
    };
    recorder.finish(&system).map_err(|e| Error::Output {
        path: "trace.csv".into(),
        message: e.to_string(),
    })?;
    if let Some(t) = timeline {
        t.finish(&system).map_err(|e| Error::Output {
            path: "trace.perfetto.json".into(),
            message: e.to_string(),
        })?;
    }
    if let Some(w) = wave {
        w.finish(&system).map_err(|e| Error::Output {
            path: wave_file.unwrap_or("waveform").into(),
            message: e.to_string(),
        })?;
    }
    let mut work = system.host.work.clone();
    work.add_photons(maps);
    let report = utilization::Report::new(&system, &work);
    let invariants = conservation::checks(&system, stopped.is_none());
    Ok(Simulation {
        width: config.image.width,
        height: config.image.height,
        pixels: system.host.pixels.clone(),
        pixel_writes: system.host.pixel_writes.clone(),
        work,
        invariants,
        cycles: system.cycle,
        report,
        trace_csv: String::new(),
        stopped,
    })
}

/// What unit tests need to wire one unit to mock neighbours: a scene, its
/// photon maps and a configuration, owned, from which a [`World`] borrows.
#[cfg(test)]
mod tests {
    use super::testing::Bench;

    /// The units' links get `fifos.link_bytes_per_cycle`; the memory
    /// channels and the host's links have no width.
    #[test]
    fn links_carry_the_configured_width() {
        let bench = Bench::new(&["fifos.link_bytes_per_cycle=24"]);
        let world = bench.world();
        let system = super::system::System::new(&world).expect("the fixed DRAM");
        let widths: Vec<(&str, u32)> = system
            .fifo_views(0)
            .map(|f| (f.name(), f.width()))
            .collect();
        let unit_links = [
            "eye_requests",
            "eye_hits",
            "caustic_gathers",
            "importance_gathers",
            "gather_results",
            "final_gather_rays",
            "secondary_hits",
            "final_gather_misses",
            "indirect_results",
        ];
        for (name, width) in widths {
            let want = if unit_links.contains(&name) { 24 } else { 0 };
            assert_eq!(width, want, "{name}");
        }
    }

    /// The link table the event kernel wires its flags from lists the
    /// unit links in the order the wiring builds them.
    #[test]
    fn the_link_table_names_the_wiring_s_links() {
        let bench = Bench::new(&[]);
        let world = bench.world();
        let system = super::system::System::new(&world).expect("the fixed DRAM");
        let wired: Vec<&str> = system.links.chips[0].views().map(|f| f.name()).collect();
        let table: Vec<&str> = super::kernel::links::UNIT_LINKS
            .iter()
            .map(|l| l.0)
            .collect();
        assert_eq!(&wired[..table.len()], &table[..]);
        // Then the memory channels, a request and a response FIFO each.
        let channels = system.links.chips[0].mem_requests.len();
        assert_eq!(wired.len(), table.len() + 2 * channels);
    }

    /// A narrow link that would look like a stall is refused before the run.
    #[test]
    fn a_deadlock_window_shorter_than_a_message_is_refused() {
        let bench = Bench::new(&["fifos.link_bytes_per_cycle=1", "sim.deadlock_cycles=250"]);
        // An importance result of 4 x 8 cells: 8 + 4 + 128 bytes, 140 cycles.
        let size = crate::limits::SceneSize::of(&bench.scene);
        let err = super::check_config(&bench.config, size)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("sim.deadlock_cycles") && err.contains("140 cycles"),
            "{err}"
        );
    }
}
