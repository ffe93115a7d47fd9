//! The run as a library: `pmsim run`'s arguments ([`RunArgs`]), the run
//! itself ([`execute`]), and what it leaves for the console
//! ([`RunOutcome`]). The binary parses the arguments, calls [`execute`]
//! with its progress bar ([`console::Console`]) and prints the outcome or
//! the error; nothing else of a run lives in `main.rs`.
//!
//! ```text
//!   RunArgs --> setup: scene, configuration, checks, thread pool
//!           --> photon maps --> the mode: functional | memory | timing
//!           --> invariants --> RunReport --> folder::RunFolder --> --out
//! ```
//!
//! * [`setup`]: the scene and the layered configuration (shared with the
//!   exploration commands, so a sweep resolves a point as a run would).
//! * [`checks`]: what is checked before a run starts: the flags against the
//!   mode, the chip's configuration, the thread pool, the memory.
//! * [`console`]: the progress bar and the notes of `pmsim run`.
//! * [`folder`]: the files of a run folder and their one writer.
//! * [`report`]: `report.json`'s typed top level and its schema.
//! * [`provenance`]: what made the run, in `report.json` and `config.toml`.
//! * [`bench`]: `pmsim bench`, the simulator's own speed.
//!
//! Sweeps, experiments, sensitivity and bench run each point as a `pmsim
//! run` process ([`crate::explore::runner`] says why), which comes here.

pub mod bench;
pub mod checks;
pub mod console;
pub mod folder;
pub mod provenance;
pub mod report;
pub mod setup;

use std::path::PathBuf;
use std::time::Instant;

use clap::ValueEnum;

use crate::chip::observers::utilization::Report as ChipReport;
use crate::error::Error;
use crate::interrupt::{self, Abandon};
use crate::memsim::MemoryReport;
use crate::photon::trace_photon_maps;
use crate::render::frame::render_with_maps;
use report::{ImageSummary, ModeResults, RunReport};

/// A run's mode: which model renders the frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Mode {
    /// The cycle-level chip model (writes trace.csv and report.md too).
    Timing,
    /// The untimed renderer: the chip's algorithm without its timing.
    Functional,
    /// The order-only memory model: the functional renderer's reads, in
    /// `reorder.order`, through the caches, with no clock (writes report.md too).
    Memory,
}

/// The arguments of `pmsim run`.
#[derive(Clone, Debug, clap::Args)]
pub struct RunArgs {
    #[arg(long, value_enum, default_value = "timing")]
    pub mode: Mode,
    /// A chip preset (see `pmsim presets`), applied before --config and --set.
    #[arg(long)]
    pub preset: Option<String>,
    /// scene.toml of a scene folder (default: the embedded Cornell box).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Output folder.
    #[arg(long, default_value = "out")]
    pub out: PathBuf,
    /// A TOML file of configuration keys.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Override one configuration key, e.g. `--set gather.k=32` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Worker threads (default: all cores). The image does not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Print nothing but errors.
    #[arg(long)]
    pub quiet: bool,
    /// Also write trace.perfetto.json, a timeline for ui.perfetto.dev of
    /// the cycles sim.perfetto_start_cycle + sim.perfetto_cycles (timing mode).
    #[arg(long)]
    pub perfetto: bool,
    /// Also write a waveform for GTKWave or Surfer of the cycles
    /// sim.waveform_start_cycle + sim.waveform_cycles (timing mode):
    /// trace.fst, or trace.vcd with `--waveform vcd`.
    #[arg(long, value_enum, value_name = "FORMAT", num_args = 0..=1, default_missing_value = "fst")]
    pub waveform: Option<crate::chip::observers::waveform::WaveFormat>,
    /// Stop the chip model at this cycle (timing mode): report.json then
    /// holds what was counted so far, marked "complete": false; no image;
    /// exit code 7.
    #[arg(long, value_name = "N")]
    pub max_cycles: Option<u64>,
    /// Stop the chip model after this much host time (timing mode), as
    /// --max-cycles does.
    #[arg(long, value_name = "SECONDS")]
    pub timeout: Option<f64>,
}

/// What a run tells the console while it runs. Every method does nothing
/// by default ([`Silent`]); the binary's is [`console::Console`].
pub trait Observer: Sync {
    /// A note on the inputs (e.g. triangles dropped from the scene).
    fn note(&self, _text: &str) {}
    /// The inputs are checked; the photon maps are being traced.
    fn started(&self) {}
    /// The chip model starts (timing mode).
    fn simulating(&self) {}
    /// `done` of `total` tiles are finished.
    fn tiles(&self, _done: u64, _total: u64) {}
    /// The frame is over (finished, stopped or interrupted).
    fn finished(&self) {}
}

/// An observer that shows nothing.
pub struct Silent;

impl Observer for Silent {}

/// A run that wrote its folder and reached its end.
pub struct RunOutcome {
    /// What `report.json` holds.
    pub report: RunReport,
    /// The folder the run wrote.
    pub out: PathBuf,
    /// [s] Host time of the whole run, and of the photon maps in it.
    pub elapsed_s: f64,
    pub maps_s: f64,
}

impl RunOutcome {
    /// The chip's report, in timing mode.
    pub fn timing(&self) -> Option<&ChipReport> {
        match &self.report.results {
            ModeResults::Timing(t) => Some(t),
            _ => None,
        }
    }

    /// The memory model's report, in memory mode.
    pub fn memory(&self) -> Option<&MemoryReport> {
        match &self.report.results {
            ModeResults::Memory(m) => Some(m),
            _ => None,
        }
    }

    /// The lines `pmsim run` prints when it is done (unless `--quiet`).
    pub fn summary(&self) -> String {
        let r = &self.report;
        let w = &r.work;
        let mut lines = vec![
            format!(
                "{}: {}x{} in {:.2} s (photon maps {:.2} s) -> {}",
                r.scene,
                r.image.width,
                r.image.height,
                self.elapsed_s,
                self.maps_s,
                self.out.display()
            ),
            format!(
                "  photons {} global / {} caustic; eye rays {}, shadow rays {}, final-gather rays {}",
                w.global_photons_stored,
                w.caustic_photons_stored,
                w.eye_rays,
                w.shadow_rays,
                w.final_gather_rays
            ),
            format!(
                "  gathers: caustic {}, importance {}, indirect {}; irradiance records {}, interpolated {}",
                w.caustic_gathers,
                w.importance_gathers,
                w.indirect_gathers,
                w.irradiance_records,
                w.interpolated_points
            ),
        ];
        if let Some(m) = self.memory() {
            lines.push(format!(
                "  memory ({} order): photon map {:.1} MB asked for ({:.0} bytes per gather), {:.1} MB from DRAM ({:.1} DRAM bytes per gather)",
                m.order,
                (m.demand_bytes_by_kind["kd_node"] + m.demand_bytes_by_kind["photon_record"])
                    as f64
                    / 1e6,
                m.demand_bytes_per_gather,
                m.photon_map_dram_bytes() as f64 / 1e6,
                m.dram.bytes_per_gather
            ));
        }
        if let Some(t) = self.timing() {
            lines.push(format!(
                "  chip: {} cycles at {} GHz = {:.3} ms per frame; DRAM {:.2} of {:.2} GB/s; simulated at {:.2} M cycles/s",
                t.cycles,
                t.clock_ghz,
                t.frame_time_ms,
                t.dram.achieved_gbps,
                t.dram.peak_gbps,
                t.cycles as f64 / (self.elapsed_s - self.maps_s) / 1e6
            ));
            lines.push(format!("  bottleneck: {}", t.bottleneck.summary));
        }
        lines.iter().map(|l| format!("{l}\n")).collect()
    }
}

/// What a mode rendered: the frame and its counts, before the checks.
struct Frame {
    width: u32,
    height: u32,
    pixels: Vec<crate::math::Color>,
    pixel_writes: crate::invariants::PixelWrites,
    work: crate::render::functional::Work,
    checks: Vec<crate::invariants::Check>,
    results: ModeResults,
    reorder_storage: Option<crate::render::reorder::ReorderStorage>,
    /// A watchdog or an interrupt stopped the chip model.
    stopped: Option<Error>,
}

impl Frame {
    /// A functional mode's frame: no checks of its own, nothing stopped.
    fn new(
        width: u32,
        height: u32,
        pixels: Vec<crate::math::Color>,
        pixel_writes: crate::invariants::PixelWrites,
        work: crate::render::functional::Work,
    ) -> Frame {
        Frame {
            width,
            height,
            pixels,
            pixel_writes,
            work,
            checks: Vec::new(),
            results: ModeResults::Functional,
            reorder_storage: None,
            stopped: None,
        }
    }
}

/// Run `args`: load and check the inputs, trace the photon maps, render
/// the frame in the mode, check the invariants, and write the run folder
/// `args.out`. A run stopped by a watchdog or an interrupt, or that broke
/// an invariant, writes what it counted (`"complete": false`) and returns
/// the error; any other failure leaves `args.out` as it was.
pub fn execute(args: &RunArgs, observer: &dyn Observer) -> Result<RunOutcome, Error> {
    let started = Instant::now();
    // Nothing is written before the chip model or the renderer starts.
    let nothing_written = |when: &str| format!("{when}; nothing written to {}", args.out.display());
    let abandon = Abandon::new(nothing_written("while loading the scene"));
    let scene = setup::load_scene(args.scene.as_deref())?;
    if let Some(note) = scene.dropped_triangles.note() {
        observer.note(&format!("{}: {note}", scene.name));
    }
    abandon.now(nothing_written("while checking the configuration"));
    let config = setup::build_config(
        &scene,
        args.preset.as_deref(),
        args.config.as_deref(),
        &args.sets,
    )?;
    let (pool, limits) = checks::check_run(args, &config, &scene)?;
    folder::check_run_dir(&args.out)?;

    observer.started();
    let progress = |done: u64, total: u64| observer.tiles(done, total);
    abandon.now(nothing_written("while tracing the photon maps"));
    let maps = pool.install(|| trace_photon_maps(&scene, &config.photons, config.seed));
    drop(abandon);
    let maps_s = started.elapsed().as_secs_f64();
    let interrupted = |when: &str| Error::Interrupted {
        what: nothing_written(when),
    };
    if interrupt::interrupted() {
        return Err(interrupted("while tracing the photon maps"));
    }
    // Every file goes into the staging folder, and into --out at the end.
    let mut run_folder = folder::RunFolder::new(&args.out)?;
    let frame = match args.mode {
        Mode::Functional => {
            let r = pool.install(|| render_with_maps(&scene, &maps, &config, &progress));
            Frame {
                reorder_storage: Some(r.storage),
                ..Frame::new(r.width, r.height, r.pixels, r.pixel_writes, r.work)
            }
        }
        Mode::Memory => {
            let r =
                pool.install(|| crate::memsim::simulate_memory(&scene, &maps, &config, &progress))?;
            Frame {
                checks: r.invariants,
                results: ModeResults::Memory(Box::new(r.report)),
                ..Frame::new(r.width, r.height, r.pixels, r.pixel_writes, r.work)
            }
        }
        Mode::Timing => {
            observer.simulating();
            // Streamed as it runs; renamed into place only if the run succeeds.
            let (trace, timeline, wave) =
                run_folder.streams(args.perfetto, args.waveform)?.writers();
            let sim = crate::chip::simulate_with(
                &scene, &maps, &config, &progress, trace, timeline, wave, limits,
            )?;
            Frame {
                checks: sim.invariants,
                results: ModeResults::Timing(Box::new(sim.report)),
                stopped: sim.stopped,
                ..Frame::new(
                    sim.width,
                    sim.height,
                    sim.pixels,
                    sim.pixel_writes,
                    sim.work,
                )
            }
        }
    };
    let Frame {
        width,
        height,
        mut pixels,
        mut pixel_writes,
        work,
        mut checks,
        results,
        reorder_storage,
        stopped,
    } = frame;
    if stopped.is_none() && interrupt::interrupted() {
        observer.finished();
        return Err(interrupted("while rendering the tiles"));
    }
    if crate::fault::injected("pixel") {
        pixel_writes.record(0);
    }
    if crate::fault::injected("nan-pixel") && pixels.len() > 1 {
        pixels[1] = crate::math::Color::NAN;
    }
    checks.push(crate::invariants::finite_image(
        width,
        &pixels,
        stopped.is_none(),
    ));
    let tiles = crate::render::functional::tiles(width, height, config.tile.size).len();
    let invariants =
        crate::invariants::Invariants::of_run(&pixel_writes, tiles, stopped.is_none(), checks);
    // A run that broke an invariant is kept like a stopped one: its
    // counts for diagnosis, no image.
    let failure = stopped.or_else(|| invariants.error());
    observer.finished();
    let elapsed_s = started.elapsed().as_secs_f64();

    let config_toml = config.to_toml();
    let provenance = provenance::Provenance::new(
        args.scene.as_deref(),
        args.preset.as_deref(),
        args.config.as_deref(),
        &config_toml,
    )?;
    let stopped_at = match &failure {
        Some(Error::Stopped { cycle, limit, .. }) => Some(if limit == interrupt::LIMIT {
            format!("interrupted at cycle {cycle}")
        } else {
            format!("{limit} reached at cycle {cycle}")
        }),
        _ => None,
    };
    let report = RunReport {
        schema_version: report::SCHEMA_VERSION,
        scene: scene.name.clone(),
        image: ImageSummary {
            width,
            height,
            mean_rgb: crate::image_error::mean_rgb(&pixels),
            digest: crate::output::image_digest(&pixels),
        },
        work,
        provenance,
        complete: failure.is_none(),
        invariants,
        stopped: stopped_at,
        reorder_storage,
        results,
    };
    run_folder.write(&report, &pixels, &config, &config_toml)?;
    if let Some(failure) = failure {
        return Err(kept_error(failure, &args.out));
    }
    Ok(RunOutcome {
        report,
        out: args.out.clone(),
        elapsed_s,
        maps_s,
    })
}

/// The error of a run that wrote its counts so far into `out` instead of
/// an image: a watchdog, an interrupt, or an invariant that failed.
fn kept_error(failure: Error, out: &std::path::Path) -> Error {
    let report_path = out.join("report.json");
    let partial = format!(
        "{} holds what was counted so far (\"complete\": false) and the trace; no image",
        report_path.display()
    );
    match failure {
        Error::Stopped { cycle, limit, .. } if limit == interrupt::LIMIT => Error::Interrupted {
            what: format!("at cycle {cycle}; {partial}"),
        },
        Error::Stopped { cycle, limit, .. } => Error::Stopped {
            cycle,
            limit,
            what: partial,
        },
        Error::Invariant { failed, .. } => Error::Invariant {
            failed,
            what: format!(
                "; {} lists the checks (\"complete\": false); no image",
                report_path.display()
            ),
        },
        other => other,
    }
}
