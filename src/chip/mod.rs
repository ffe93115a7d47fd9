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
//! Units ([`controller`], [`ray_caster`], [`gatherer`], [`host`]) are clocked
//! state machines that own their state and counters; [`fifo::Fifo`]s are
//! their only coupling; [`system`] wires them and runs the clock. The units
//! call the functional stages of [`crate::render`] when a request starts,
//! record every record those stages read ([`engine::StepRecorder`]), and
//! replay the reads through [`memory`] at the simulated time, so the image
//! is the functional renderer's, byte for byte.

pub mod ahead;
pub mod answers;
pub mod arbiter;
pub mod config;
pub mod controller;
pub mod dram_parts;
#[cfg(feature = "dramsim3")]
pub mod dramsim;
pub mod engine;
pub mod fifo;
pub mod gatherer;
pub mod host;
pub mod invariants;
pub mod latency;
pub mod links;
pub mod memory;
pub mod memory_probe;
pub mod messages;
pub mod perfetto;
pub mod ray_caster;
pub mod report;
pub mod ring;
pub mod state;
pub mod storage;
pub mod system;
pub mod trace;
pub mod unit;
pub mod waveform;

use crate::config::Config;
use crate::error::Error;
use crate::math::Color;
use crate::memory::Layout;
use crate::photon::PhotonMaps;
use crate::render::functional::{Resolved, Work};
use crate::scene::Scene;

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
        let layout = Layout::for_frame(scene, maps, config);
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
    pub pixel_writes: crate::invariants::PixelWrites,
    pub work: Work,
    pub cycles: u64,
    pub report: report::Report,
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

/// `(cycles, bytes)`: a generous estimate of a timing run's length and of
/// its `trace.csv`, made before the run. Every pixel sample is taken to hit
/// a surface, and half of the hit points to be irradiance records (all of
/// them with irradiance caching off; the Cornell box at 128x128 has 28%).
/// The cycles are the larger of the photon gatherer's engine work (about
/// 4.5 records read per photon gathered, one cycle each, at 60% engine use)
/// and the DRAM time of every record read missing the cache.
pub fn trace_estimate(config: &Config) -> (u64, u64) {
    let points = config.image.width as u64
        * config.image.height as u64
        * config.eye.samples_per_pixel as u64;
    let g = &config.gather;
    let records_per_two_points = if config.irradiance_cache.enabled {
        1
    } else {
        2
    };
    let photons = points * (g.caustic_k as u64 + g.importance_k as u64)
        + points * records_per_two_points / 2 * config.final_gather.rays as u64 * g.k as u64;
    let records = photons * 9 / 2;
    let engines = (config.gatherer.engines as u64 * config.chips as u64).max(1);
    let compute = records * 10 / (engines * 6);
    let record_bytes = (crate::photon::kdtree::KD_NODE_BYTES
        + crate::photon::kdtree::PHOTON_RECORD_BYTES) as f64
        / 2.0;
    let memory = (records as f64 * record_bytes
        / (config.memory.dram_bytes_per_cycle(config.chip.clock_ghz) * config.chips as f64))
        as u64;
    // The counts above are at the default cost of each operation and
    // latency; a configuration that makes one slower (65,536 cycles a
    // photon, a slow L2) stretches the run by up to that factor.
    let cycles = compute.max(memory).saturating_mul(slowdown(config));
    // Units and FIFOs per chip: the most the wiring builds (with an L2).
    let rows = trace::rows_per_interval(config.chips as u64, 7, 23);
    let intervals = cycles.div_ceil(config.sim.trace_interval_cycles) + 1;
    (
        cycles,
        intervals
            .saturating_mul(rows)
            .saturating_mul(trace::ROW_BYTES_ESTIMATE),
    )
}

/// The most any per-operation cost or latency of `config` exceeds its
/// default (`era2007`'s), at least 1: how much slower than the estimate's
/// counts the run may be.
fn slowdown(config: &Config) -> u64 {
    let defaults = Config::default();
    let (c, d) = (&config.controller, &defaults.controller);
    let (r, rd) = (&config.ray_caster, &defaults.ray_caster);
    let (g, gd) = (&config.gatherer, &defaults.gatherer);
    let (m, md) = (&config.memory, &defaults.memory);
    let latency = |x: &Config| x.memory.dram_latency_cycles(x.chip.clock_ghz).max(1);
    let costs: [(u64, u64); 15] = [
        (
            c.decide_cycles_per_comparison.into(),
            d.decide_cycles_per_comparison.into(),
        ),
        (c.pdf_cycles_per_cell.into(), d.pdf_cycles_per_cell.into()),
        (c.ray_cycles.into(), d.ray_cycles.into()),
        (c.cdf_cycles_per_step.into(), d.cdf_cycles_per_step.into()),
        (
            c.resolve_cycles_per_point.into(),
            d.resolve_cycles_per_point.into(),
        ),
        (
            c.resolve_cycles_per_term.into(),
            d.resolve_cycles_per_term.into(),
        ),
        (r.node_cycles.into(), rd.node_cycles.into()),
        (r.triangle_cycles.into(), rd.triangle_cycles.into()),
        (r.shade_cycles.into(), rd.shade_cycles.into()),
        (g.node_cycles.into(), gd.node_cycles.into()),
        (g.photon_cycles.into(), gd.photon_cycles.into()),
        (g.setup_cycles.into(), gd.setup_cycles.into()),
        (m.hit_cycles.into(), md.hit_cycles.into()),
        (
            if m.l2_kib > 0 {
                m.l2_hit_cycles.into()
            } else {
                0
            },
            md.l2_hit_cycles.into(),
        ),
        (latency(config), latency(&defaults)),
    ];
    costs
        .into_iter()
        .map(|(value, default)| value.div_ceil(default.max(1)))
        .max()
        .unwrap_or(1)
        .max(1)
}

/// [cycles] The longest a memory request may wait with nothing moving: an
/// L1 hit, an L2 hit, the DRAM latency and a line's transfer on the bus.
fn longest_memory_wait(config: &Config) -> u64 {
    let m = &config.memory;
    let l2 = if m.l2_kib > 0 {
        m.l2_hit_cycles as u64
    } else {
        0
    };
    let transfer = (m.line_bytes as f64 / m.dram_bytes_per_cycle(config.chip.clock_ghz)).ceil();
    m.dram_latency_cycles(config.chip.clock_ghz) + m.hit_cycles as u64 + l2 + transfer as u64
}

/// Checks that need the whole configuration, made before the first cycle.
pub fn check_config(config: &Config) -> Result<(), Error> {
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
    // Nothing moves while a request waits out the fixed latencies, so a
    // shorter deadlock window would report a healthy chip as stuck.
    // (A unit busy with a long operation moves, so the per-operation costs
    // do not count here; the latencies a request waits out do.)
    let wait = longest_memory_wait(config);
    if config.sim.deadlock_cycles <= 2 * wait {
        return Err(Error::Config {
            key: "sim.deadlock_cycles".into(),
            message: format!(
                "must exceed twice the longest memory wait: the cache hit time, the L2 hit time \
                 (memory.l2_hit_cycles, with an L2), the DRAM latency and a line's transfer \
                 ({} cycles at this clock); got {}",
                2 * wait,
                config.sim.deadlock_cycles
            ),
        });
    }
    // Nor may a message crossing a narrow link look like a stall.
    let width = config.fifos.link_bytes_per_cycle;
    if width > 0 {
        let link = messages::largest_link_message_bytes(config).div_ceil(width) as u64;
        if config.sim.deadlock_cycles <= 2 * link {
            return Err(Error::Config {
                key: "sim.deadlock_cycles".into(),
                message: format!(
                    "must exceed twice the cycles of the largest message on a link ({link} \
                     cycles at fifos.link_bytes_per_cycle = {width}); got {}",
                    config.sim.deadlock_cycles
                ),
            });
        }
    }
    let (cycles, bytes) = trace_estimate(config);
    let limit = config.sim.max_trace_mib as u64 * 1024 * 1024;
    if bytes > limit {
        let interval =
            (config.sim.trace_interval_cycles as u128 * bytes as u128).div_ceil(limit as u128);
        return Err(Error::Config {
            key: "sim.trace_interval_cycles".into(),
            message: format!(
                "a trace row every {} cycles of a run estimated at up to {} cycles would make \
                 trace.csv about {} MiB, more than sim.max_trace_mib = {}; set \
                 sim.trace_interval_cycles to at least {} or raise sim.max_trace_mib",
                config.sim.trace_interval_cycles,
                cycles,
                bytes.div_ceil(1024 * 1024),
                config.sim.max_trace_mib,
                interval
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
    check_config(config)?;
    if let Some(w) = &waveform {
        waveform::check(config, w.format)?;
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
    let outcome = system.run(interval, |s| {
        // Reading the clock every cycle would cost more than the cycle.
        calls = calls.wrapping_add(1);
        if calls.is_multiple_of(4096) {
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
    let report = report::Report::new(&system, &work);
    let invariants = invariants::checks(&system, stopped.is_none());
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
pub(crate) mod testing {
    use super::*;
    use crate::config::ConfigBuilder;

    pub struct Bench {
        pub scene: Scene,
        pub maps: PhotonMaps,
        pub config: Config,
    }

    impl Bench {
        /// The embedded Cornell box with few photons, and `sets` applied.
        pub fn new(sets: &[&str]) -> Self {
            let scene = crate::scene::load_embedded_cornell().expect("embedded scene");
            let mut b = ConfigBuilder::new();
            for s in ["photons.global=500", "photons.caustic=0"]
                .iter()
                .chain(sets)
            {
                b.set(s).expect("valid test key");
            }
            let config = b.build().expect("valid test configuration");
            let maps = crate::photon::trace_photon_maps(&scene, &config.photons, config.seed);
            Bench {
                scene,
                maps,
                config,
            }
        }

        pub fn world(&self) -> World<'_> {
            World::new(&self.scene, &self.maps, &self.config)
        }
    }

    /// A memory on channel 0 of a single chip's links that answers every
    /// request `latency` cycles after the cycle it reads it in.
    pub struct MockMemory {
        latency: u64,
        pending: std::collections::VecDeque<(u64, u64)>,
    }

    impl MockMemory {
        pub fn new(latency: u64) -> Self {
            MockMemory {
                latency,
                pending: Default::default(),
            }
        }

        /// Cycle `now`: the answers due, then `unit`'s tick, then the
        /// memory reads the unit's requests.
        pub fn tick(
            &mut self,
            unit: &mut dyn crate::chip::unit::Unit,
            now: u64,
            links: &mut crate::chip::unit::Links,
            world: &World,
        ) {
            let ch = &mut links.chips[0];
            while self.pending.front().is_some_and(|p| p.0 <= now) {
                let (_, id) = self.pending.pop_front().expect("checked");
                let answer = crate::chip::messages::MemResponse { id };
                ch.mem_responses[0].push(now, answer).expect("room");
            }
            unit.tick(now, links, world);
            while let Some(r) = links.chips[0].mem_requests[0].pop(now) {
                self.pending.push_back((now + self.latency, r.id));
            }
        }
    }
}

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
        let table: Vec<&str> = super::system::UNIT_LINKS.iter().map(|l| l.0).collect();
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
        let err = super::check_config(&bench.config).unwrap_err().to_string();
        assert!(
            err.contains("sim.deadlock_cycles") && err.contains("140 cycles"),
            "{err}"
        );
    }
}
