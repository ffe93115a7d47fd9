//! The `pmsim` command line.

mod bench;

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use clap::{Parser, Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};

use pmsim::chip::simulate;
use pmsim::error::Error;
use pmsim::explore::sensitivity::SensitivityArgs;
use pmsim::explore::sweep::SweepArgs;
use pmsim::photon::trace_photon_maps;
use pmsim::render::functional::render_with_maps;
use pmsim::run_report::{ImageSummary, ModeResults, RunReport};
use pmsim::setup::{build_config, load_scene};
use pmsim::{ConfigBuilder, compare, output};

#[derive(Parser)]
#[command(
    name = "pmsim",
    version,
    about = "Simulator of a photon-mapping ray-tracing chip"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Mode {
    /// The cycle-level chip model (writes trace.csv and report.md too).
    Timing,
    /// The untimed renderer: the chip's algorithm without its timing.
    Functional,
    /// The order-only memory model: the functional renderer's reads, in
    /// `reorder.order`, through the caches, with no clock (writes report.md too).
    Memory,
}

#[derive(Subcommand)]
enum Command {
    /// Render a scene; writes image.exr, image.png, report.json and
    /// config.toml; in timing and memory mode also report.md; in timing mode
    /// also trace.csv and plots/.
    Run {
        #[arg(long, value_enum, default_value = "timing")]
        mode: Mode,
        /// A chip preset (see `pmsim presets`), applied before --config and --set.
        #[arg(long)]
        preset: Option<String>,
        /// scene.toml of a scene folder (default: the embedded Cornell box).
        #[arg(long)]
        scene: Option<PathBuf>,
        /// Output folder.
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// A TOML file of configuration keys.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Override one configuration key, e.g. `--set gather.k=32` (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
        /// Worker threads (default: all cores). The image does not depend on it.
        #[arg(long)]
        threads: Option<usize>,
        /// Print nothing but errors.
        #[arg(long)]
        quiet: bool,
        /// Also write trace.perfetto.json, a timeline for ui.perfetto.dev of
        /// the cycles sim.perfetto_start_cycle + sim.perfetto_cycles (timing mode).
        #[arg(long)]
        perfetto: bool,
        /// Also write a waveform for GTKWave or Surfer of the cycles
        /// sim.waveform_start_cycle + sim.waveform_cycles (timing mode):
        /// trace.fst, or trace.vcd with `--waveform vcd`.
        #[arg(long, value_enum, value_name = "FORMAT", num_args = 0..=1, default_missing_value = "fst")]
        waveform: Option<pmsim::chip::waveform::WaveFormat>,
        /// Stop the chip model at this cycle (timing mode): report.json then
        /// holds what was counted so far, marked "complete": false; no image;
        /// exit code 7.
        #[arg(long, value_name = "N")]
        max_cycles: Option<u64>,
        /// Stop the chip model after this much host time (timing mode), as
        /// --max-cycles does.
        #[arg(long, value_name = "SECONDS")]
        timeout: Option<f64>,
    },
    /// List the embedded chip presets, or show one's full configuration.
    Presets {
        #[command(subcommand)]
        action: Option<PresetsAction>,
    },
    /// Time pmsim itself: per workload, functional and timing wall time,
    /// their ratio, simulated cycles and memory requests per second, and
    /// peak memory (or, with --frame, photon tracing and one frame in detail).
    Bench {
        /// A workload to measure (repeatable; default all): cornell-128,
        /// cornell-256, large-128, cornell-128-2chips.
        #[arg(long = "workload")]
        workloads: Vec<String>,
        /// Override one configuration key in every run (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
        /// Worker threads of every run (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// A chip preset for every run.
        #[arg(long)]
        preset: Option<String>,
        /// Instead: time photon tracing and the functional frame in-process,
        /// with rays and gathers per second.
        #[arg(long)]
        frame: bool,
        /// After the table: the chip kernel's instructions per memory line
        /// request on a 32x32 frame (`perf stat` where the machine counts
        /// instructions, else callgrind: about 5 minutes).
        #[arg(long)]
        instructions: bool,
        /// With --frame: scene.toml of a scene folder (default: the embedded Cornell box).
        #[arg(long, requires = "frame")]
        scene: Option<PathBuf>,
        /// With --frame: frames to render; the median is reported.
        #[arg(long, default_value_t = 3, requires = "frame")]
        repeat: u32,
        /// With --frame: also simulate the chip once and report simulated cycles per second.
        #[arg(long, requires = "frame")]
        timing: bool,
    },
    /// Compare two run folders (every report number with its ratio, the
    /// configuration keys that differ, the bottleneck), or an EXR image with
    /// a reference EXR (mean per channel, 8x8-block luminance).
    Compare {
        /// A run folder (or its report.json), or an EXR image.
        a: PathBuf,
        /// A run folder (or its report.json), or the reference EXR image.
        b: PathBuf,
        /// Block side of the image comparison.
        #[arg(long, default_value_t = 8)]
        block: u32,
        /// Run folders: print the comparison as JSON.
        #[arg(long)]
        json: bool,
        /// Images: write |A - B| per channel to FILE (EXR, or a PNG preview if FILE ends in .png).
        #[arg(long, value_name = "FILE")]
        diff_image: Option<PathBuf>,
    },
    /// Run every combination of configuration values (`--grid`), one run per
    /// point, then sweep.csv, summary.md and plots.
    Sweep(SweepArgs),
    /// Build sweep.csv and summary.md from any run folders (random designs,
    /// an optimiser's points): a row per folder, the configuration keys that
    /// differ between them as columns.
    Collect(pmsim::explore::collect::CollectArgs),
    /// Rank the resources by the frame time saved when each is made twice as large.
    Sensitivity(SensitivityArgs),
    /// Run one of the bandwidth experiments of docs/results.md: its runs,
    /// a table (results.md) and a plot (NAME.svg) in --out.
    Experiment(pmsim::explore::experiments::ExperimentArgs),
    /// List every configuration key: type, default, unit, allowed values, meaning.
    Keys {
        /// As the Markdown table of docs/config.md.
        #[arg(long)]
        markdown: bool,
    },
}

#[derive(Subcommand)]
enum PresetsAction {
    /// Print a preset's full effective configuration as TOML (every key).
    Show { name: String },
}

fn main() -> ExitCode {
    // Die of a closed pipe as Unix tools do (`pmsim keys | head`), instead
    // of Rust's default: ignore SIGPIPE, then panic in `println!`.
    // SAFETY: first thing in `main`, before any thread or handler exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    pmsim::interrupt::install();
    let result = match cli.command {
        Command::Run {
            mode,
            preset,
            scene,
            out,
            config,
            sets,
            threads,
            quiet,
            perfetto,
            waveform,
            max_cycles,
            timeout,
        } => run(RunArgs {
            mode,
            preset,
            scene_path: scene,
            out,
            config_path: config,
            sets,
            threads,
            quiet,
            perfetto,
            waveform,
            max_cycles,
            timeout,
        }),
        Command::Presets { action: None } => {
            for p in pmsim::chip::config::PRESETS {
                println!("{:<10} {}", p.name, p.summary);
            }
            Ok(())
        }
        Command::Presets {
            action: Some(PresetsAction::Show { name }),
        } => show_preset(&name),
        Command::Compare {
            a,
            b,
            block,
            json,
            diff_image,
        } => compare_paths(a, b, block, json, diff_image),
        Command::Sweep(args) => pmsim::explore::sweep::sweep(args),
        Command::Collect(args) => pmsim::explore::collect::collect(args),
        Command::Sensitivity(args) => pmsim::explore::sensitivity::sensitivity(args),
        Command::Experiment(args) => pmsim::explore::experiments::experiment(args),
        Command::Keys { markdown } => keys(markdown),
        Command::Bench {
            workloads: _,
            sets,
            threads,
            preset,
            frame: true,
            scene,
            repeat,
            timing,
            ..
        } => bench(scene, sets, repeat, threads, timing.then_some(preset)),
        Command::Bench {
            workloads,
            sets,
            threads,
            preset,
            instructions,
            ..
        } => {
            let mut extra = Vec::new();
            if let Some(p) = preset {
                extra.extend(["--preset".to_string(), p]);
            }
            for s in sets {
                extra.extend(["--set".to_string(), s]);
            }
            bench::run(&workloads, threads, &extra).and_then(|()| {
                if instructions {
                    bench::instructions(&extra)
                } else {
                    Ok(())
                }
            })
        }
    };
    pmsim::fault::report_peak_memory();
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("pmsim: error: {e}");
            ExitCode::from(e.exit_code() as u8)
        }
    }
}

fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool, Error> {
    let error = |message: String| Error::Config {
        key: "--threads".into(),
        message,
    };
    if threads == Some(0) {
        return Err(error("must be at least 1".into()));
    }
    if let Some(n) = threads.filter(|&n| n > pmsim::setup::MAX_THREADS) {
        return Err(error(format!(
            "must be at most {} (got {n}); the image does not depend on it",
            pmsim::setup::MAX_THREADS
        )));
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()
        .map_err(|e| error(e.to_string()))
}

struct RunArgs {
    mode: Mode,
    preset: Option<String>,
    scene_path: Option<PathBuf>,
    out: PathBuf,
    config_path: Option<PathBuf>,
    sets: Vec<String>,
    threads: Option<usize>,
    quiet: bool,
    perfetto: bool,
    waveform: Option<pmsim::chip::waveform::WaveFormat>,
    max_cycles: Option<u64>,
    timeout: Option<f64>,
}

/// The progress bar's look once the tiles are known: their count and an eta.
fn tiles_style() -> ProgressStyle {
    ProgressStyle::with_template(
        "{spinner} {msg:>12} [{bar:40}] {pos}/{len} tiles, {elapsed} (eta {eta})",
    )
    .expect("valid template")
    .progress_chars("=> ")
}

fn progress_bar(quiet: bool) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(0);
    // No tile count until there is one: a "0/0 tiles" would read as no work.
    bar.set_style(
        ProgressStyle::with_template("{spinner} {msg:>12} {elapsed}").expect("valid template"),
    );
    bar.set_message("photon maps");
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    bar
}

/// `--max-cycles` and `--timeout`, checked: timing mode only, positive.
fn watchdogs(args: &RunArgs) -> Result<pmsim::chip::Limits, Error> {
    let asked = args.max_cycles.is_some() || args.timeout.is_some();
    if asked && args.mode != Mode::Timing {
        return Err(Error::Config {
            key: if args.max_cycles.is_some() {
                "--max-cycles"
            } else {
                "--timeout"
            }
            .into(),
            message: "a watchdog stops the chip model: use --mode timing".into(),
        });
    }
    if args.max_cycles == Some(0) {
        return Err(Error::Config {
            key: "--max-cycles".into(),
            message: "must be at least 1".into(),
        });
    }
    let timeout = match args.timeout {
        None => None,
        Some(t) if t.is_finite() && t > 0.0 && t < 1e9 => {
            Some(std::time::Duration::from_secs_f64(t))
        }
        Some(t) => {
            return Err(Error::Config {
                key: "--timeout".into(),
                message: format!(
                    "must be a positive number of seconds below 1e9 (31 years); got {t}"
                ),
            });
        }
    };
    Ok(pmsim::chip::Limits {
        max_cycles: args.max_cycles,
        timeout,
        threads: None,
    })
}

fn run(args: RunArgs) -> Result<(), Error> {
    let started = Instant::now();
    // Nothing is written before the chip model or the renderer starts.
    let nothing_written = |when: &str| format!("{when}; nothing written to {}", args.out.display());
    let abandon = pmsim::interrupt::Abandon::new(nothing_written("while loading the scene"));
    let scene = load_scene(args.scene_path.as_deref())?;
    if let Some(note) = scene.dropped_triangles.note().filter(|_| !args.quiet) {
        eprintln!("pmsim: note: {}: {note}", scene.name);
    }
    abandon.now(nothing_written("while checking the configuration"));
    let config = build_config(
        &scene,
        args.preset.as_deref(),
        args.config_path.as_deref(),
        &args.sets,
    )?;
    let limits = watchdogs(&args)?;
    if args.mode == Mode::Timing {
        pmsim::chip::check_config(&config)?;
        if let Some(format) = args.waveform {
            pmsim::chip::waveform::check(&config, format)?;
        }
    } else if args.perfetto {
        return Err(Error::Config {
            key: "--perfetto".into(),
            message: "a timeline needs the chip model: use --mode timing".into(),
        });
    } else if args.waveform.is_some() {
        return Err(Error::Config {
            key: "--waveform".into(),
            message: "a waveform needs the chip model: use --mode timing".into(),
        });
    }
    let pool = thread_pool(args.threads)?;
    let limits = pmsim::chip::Limits {
        threads: Some(pool.current_num_threads()),
        ..limits
    };
    // The memory this mode holds, on these threads, for this scene.
    let mode = match args.mode {
        Mode::Functional => pmsim::limits::RunMode::Functional,
        Mode::Memory => pmsim::limits::RunMode::Memory,
        Mode::Timing => pmsim::limits::RunMode::Timing,
    };
    pmsim::limits::check_run(
        &config,
        mode,
        pool.current_num_threads(),
        pmsim::limits::SceneSize::of(&scene),
    )?;
    output::check_run_dir(&args.out)?;

    let bar = progress_bar(args.quiet);
    let progress = |done: u64, total: u64| {
        if bar.length() != Some(total) {
            bar.set_style(tiles_style());
            bar.set_length(total);
            bar.set_message("tiles");
        }
        bar.set_position(done);
    };
    abandon.now(nothing_written("while tracing the photon maps"));
    let maps = pool.install(|| trace_photon_maps(&scene, &config.photons, config.seed));
    drop(abandon);
    let maps_s = started.elapsed().as_secs_f64();
    let interrupted = |when: &str| Error::Interrupted {
        what: nothing_written(when),
    };
    if pmsim::interrupt::interrupted() {
        return Err(interrupted("while tracing the photon maps"));
    }
    // Every file goes into the staging folder, and into --out at the end.
    let staging = output::Staging::new(&args.out)?;
    let out = staging.dir();
    let mut trace = None;
    let mut timeline = None;
    let mut wave = None;
    let mut memory = None;
    let mut reorder_storage = None;
    let mut stopped = None;
    let (width, height, pixels, mut pixel_writes, work, timing, checks) = match args.mode {
        Mode::Functional => {
            let r = pool.install(|| render_with_maps(&scene, &maps, &config, &progress));
            reorder_storage = Some(r.storage);
            (
                r.width,
                r.height,
                r.pixels,
                r.pixel_writes,
                r.work,
                None,
                Vec::new(),
            )
        }
        Mode::Memory => {
            let r =
                pool.install(|| pmsim::memsim::simulate_memory(&scene, &maps, &config, &progress))?;
            memory = Some(r.report);
            (
                r.width,
                r.height,
                r.pixels,
                r.pixel_writes,
                r.work,
                None,
                r.invariants,
            )
        }
        Mode::Timing => {
            bar.set_message("simulating");
            // Streamed as it runs; renamed into place only if the run succeeds.
            let file = trace.insert(output::AtomicFile::create(&out.join("trace.csv"))?);
            if args.perfetto {
                timeline = Some(output::AtomicFile::create(
                    &out.join("trace.perfetto.json"),
                )?);
            }
            if let Some(format) = args.waveform {
                let file = output::AtomicFile::create(&out.join(format.file_name()))?;
                wave = Some((format, file));
            }
            let sim = pmsim::chip::simulate_with(
                &scene,
                &maps,
                &config,
                &progress,
                file.file(),
                timeline
                    .as_mut()
                    .map(|t| t.file() as &mut dyn std::io::Write),
                wave.as_mut()
                    .map(|(format, f)| pmsim::chip::waveform::WaveformOut {
                        format: *format,
                        out: f.file(),
                    }),
                limits,
            )?;
            stopped = sim.stopped;
            (
                sim.width,
                sim.height,
                sim.pixels,
                sim.pixel_writes,
                sim.work,
                Some(sim.report),
                sim.invariants,
            )
        }
    };
    if stopped.is_none() && pmsim::interrupt::interrupted() {
        bar.finish_and_clear();
        return Err(interrupted("while rendering the tiles"));
    }
    if pmsim::fault::injected("pixel") {
        pixel_writes.record(0);
    }
    let mut pixels = pixels;
    if pmsim::fault::injected("nan-pixel") && pixels.len() > 1 {
        pixels[1] = pmsim::math::Color::NAN;
    }
    let mut checks = checks;
    checks.push(pmsim::invariants::finite_image(
        width,
        &pixels,
        stopped.is_none(),
    ));
    let tiles = pmsim::render::functional::tiles(width, height, config.tile.size).len();
    let invariants =
        pmsim::invariants::Invariants::of_run(&pixel_writes, tiles, stopped.is_none(), checks);
    // A run that broke an invariant is kept like a stopped one: its
    // counts for diagnosis, no image.
    let failure = stopped.or_else(|| invariants.error());
    bar.finish_and_clear();
    let elapsed = started.elapsed().as_secs_f64();

    let config_toml = config.to_toml();
    let provenance = pmsim::provenance::Provenance::new(
        args.scene_path.as_deref(),
        args.preset.as_deref(),
        args.config_path.as_deref(),
        &config_toml,
    )?;
    let stopped_at = match &failure {
        Some(Error::Stopped { cycle, limit, .. }) => Some(if limit == pmsim::interrupt::LIMIT {
            format!("interrupted at cycle {cycle}")
        } else {
            format!("{limit} reached at cycle {cycle}")
        }),
        _ => None,
    };
    let results = match (args.mode, &timing, &memory) {
        (Mode::Timing, Some(t), _) => ModeResults::Timing(Box::new(t.clone())),
        (Mode::Memory, _, Some(m)) => ModeResults::Memory(Box::new(m.clone())),
        _ => ModeResults::Functional,
    };
    let report = RunReport {
        schema_version: pmsim::run_report::SCHEMA_VERSION,
        scene: scene.name.clone(),
        image: ImageSummary {
            width,
            height,
            mean_rgb: compare::mean_rgb(&pixels),
            digest: output::image_digest(&pixels),
        },
        work: work.clone(),
        provenance: provenance.clone(),
        complete: failure.is_none(),
        invariants,
        stopped: stopped_at,
        reorder_storage,
        results,
    };
    let report_text = report.to_json_text();
    // A stopped run keeps what was counted so far, marked incomplete, and
    // its trace; no image, no plots.
    if failure.is_none() {
        output::write_images(out, width, height, &pixels)?;
    }
    output::write_atomic(&out.join("report.json"), report_text.as_bytes())?;
    let config_text = provenance.toml_header() + &config_toml;
    output::write_atomic(&out.join("config.toml"), config_text.as_bytes())?;
    if let Some(trace) = trace {
        trace.commit()?;
    }
    if let Some(failure) = failure {
        // What was counted so far replaces the earlier run's files whole.
        staging.publish()?;
        let report_path = args.out.join("report.json");
        let partial = format!(
            "{} holds what was counted so far (\"complete\": false) and the trace; no image",
            report_path.display()
        );
        return Err(match failure {
            Error::Stopped { cycle, limit, .. } if limit == pmsim::interrupt::LIMIT => {
                Error::Interrupted {
                    what: format!("at cycle {cycle}; {partial}"),
                }
            }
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
        });
    }
    if let Some(timeline) = timeline {
        timeline.commit()?;
    }
    if let Some((_, wave)) = wave {
        wave.commit()?;
    }
    if let Some(m) = &memory {
        let md = pmsim::provenance::insert_after_title(
            &m.to_markdown(&scene.name),
            &provenance.markdown(),
        );
        output::write_atomic(&out.join("report.md"), md.as_bytes())?;
    }
    if let Some(timing_report) = &timing {
        pmsim::explore::write_timing_extras(
            out,
            &timing_report.to_markdown(&scene.name),
            &report,
            &provenance,
            &out.join("trace.csv"),
            &config,
        )?;
    }
    staging.publish()?;
    if !args.quiet {
        let w = &work;
        println!(
            "{}: {}x{} in {:.2} s (photon maps {:.2} s) -> {}",
            scene.name,
            width,
            height,
            elapsed,
            maps_s,
            args.out.display()
        );
        println!(
            "  photons {} global / {} caustic; eye rays {}, shadow rays {}, final-gather rays {}",
            w.global_photons_stored,
            w.caustic_photons_stored,
            w.eye_rays,
            w.shadow_rays,
            w.final_gather_rays
        );
        println!(
            "  gathers: caustic {}, importance {}, indirect {}; irradiance records {}, interpolated {}",
            w.caustic_gathers,
            w.importance_gathers,
            w.indirect_gathers,
            w.irradiance_records,
            w.interpolated_points
        );
        if let Some(m) = &memory {
            println!(
                "  memory ({} order): photon map {:.1} MB asked for ({:.0} bytes per gather), {:.1} MB from DRAM ({:.1} DRAM bytes per gather)",
                m.order,
                (m.demand_bytes_by_kind["kd_node"] + m.demand_bytes_by_kind["photon_record"])
                    as f64
                    / 1e6,
                m.demand_bytes_per_gather,
                m.photon_map_dram_bytes() as f64 / 1e6,
                m.dram.bytes_per_gather
            );
        }
        if let Some(r) = &timing {
            println!(
                "  chip: {} cycles at {} GHz = {:.3} ms per frame; DRAM {:.2} of {:.2} GB/s; simulated at {:.2} M cycles/s",
                r.cycles,
                r.clock_ghz,
                r.frame_time_ms,
                r.dram.achieved_gbps,
                r.dram.peak_gbps,
                r.cycles as f64 / (elapsed - maps_s) / 1e6
            );
            println!("  bottleneck: {}", r.bottleneck.summary);
        }
    }
    Ok(())
}

fn compare_paths(
    a: PathBuf,
    b: PathBuf,
    block: u32,
    json: bool,
    diff_image: Option<PathBuf>,
) -> Result<(), Error> {
    use pmsim::explore::compare_runs;
    compare_runs::check_comparable(&a)?;
    compare_runs::check_comparable(&b)?;
    match (compare_runs::run_folder(&a), compare_runs::run_folder(&b)) {
        (Some(ra), Some(rb)) => {
            let c = compare_runs::compare(&ra, &rb)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&c).expect("serialises"));
            } else {
                print!("{}", c.to_text());
            }
            Ok(())
        }
        (None, None) => compare_images(a, b, block, diff_image),
        (ra, _) => {
            let (folder, other) = if ra.is_some() { (a, b) } else { (b, a) };
            Err(Error::Output {
                path: other,
                message: format!(
                    "is not a run folder, but {} is: compare takes two run folders or two EXR images",
                    folder.display()
                ),
            })
        }
    }
}

fn compare_images(
    image: PathBuf,
    reference: PathBuf,
    block: u32,
    diff_image: Option<PathBuf>,
) -> Result<(), Error> {
    let (w, h, a) = output::read_exr(&image)?;
    let (rw, rh, b) = output::read_exr(&reference)?;
    if (w, h) != (rw, rh) || block == 0 {
        return Err(Error::Output {
            path: image,
            message: format!("is {w}x{h}, the reference {rw}x{rh} (block {block})"),
        });
    }
    let c = compare::compare(w, h, &a, &b, block);
    if let Some(path) = diff_image {
        compare::write_difference_image(&path, w, h, &a, &b)?;
    }
    println!("{}", serde_json::to_string_pretty(&c).expect("serialises"));
    Ok(())
}

fn show_preset(name: &str) -> Result<(), Error> {
    let mut builder = ConfigBuilder::new();
    builder.preset(name)?;
    let preset = pmsim::chip::config::preset(name).expect("known after builder.preset");
    print!(
        "# Preset {name}: {}\n# Every key; pass this file to --config to start from it.\n{}",
        preset.summary,
        builder.build()?.to_toml()
    );
    Ok(())
}

fn keys(markdown: bool) -> Result<(), Error> {
    let rows = pmsim::keys::reference().map_err(|message| Error::Config {
        key: "(registry)".into(),
        message,
    })?;
    if markdown {
        print!("{}", pmsim::keys::to_markdown(&rows));
    } else {
        print!("{}", pmsim::keys::to_text(&rows));
    }
    Ok(())
}

fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    xs[xs.len() / 2]
}

fn bench(
    scene_path: Option<PathBuf>,
    sets: Vec<String>,
    repeat: u32,
    threads: Option<usize>,
    timing: Option<Option<String>>,
) -> Result<(), Error> {
    let t = Instant::now();
    let scene = load_scene(scene_path.as_deref())?;
    let load_s = t.elapsed().as_secs_f64();
    let preset = timing.clone().flatten();
    let config = build_config(&scene, preset.as_deref(), None, &sets)?;
    let pool = thread_pool(threads)?;
    let repeat = repeat.max(1);
    let (mut photon_s, mut frame_s) = (Vec::new(), Vec::new());
    let mut last = None;
    for _ in 0..repeat {
        let t = Instant::now();
        let maps = pool.install(|| trace_photon_maps(&scene, &config.photons, config.seed));
        photon_s.push(t.elapsed().as_secs_f64());
        let t = Instant::now();
        let rendered = pool.install(|| render_with_maps(&scene, &maps, &config, &|_, _| {}));
        frame_s.push(t.elapsed().as_secs_f64());
        last = Some(rendered.work);
    }
    let w = last.expect("at least one frame");
    let (photon, frame) = (median(photon_s), median(frame_s));
    let rays = w.eye_rays
        + w.eye_bounce_rays
        + w.shadow_rays
        + w.final_gather_rays
        + w.final_gather_bounce_rays;
    let gathers = w.caustic_gathers + w.importance_gathers + w.indirect_gathers;
    println!(
        "scene {} ({} triangles), {}x{}, {} threads, median of {repeat}",
        scene.name,
        scene.triangles.len(),
        config.image.width,
        config.image.height,
        pool.current_num_threads()
    );
    println!("  load + BVH build      {:>10.3} s", load_s);
    println!(
        "  photon tracing        {:>10.3} s  {:>12.0} photon rays/s",
        photon,
        w.photon_rays as f64 / photon
    );
    println!("  frame (after maps)    {:>10.3} s", frame);
    println!(
        "  rays                  {:>10}    {:>12.0} rays per frame-second",
        rays,
        rays as f64 / frame
    );
    println!(
        "  gathers               {:>10}    {:>12.0} gathers per frame-second",
        gathers,
        gathers as f64 / frame
    );
    if timing.is_some() {
        let maps = pool.install(|| trace_photon_maps(&scene, &config.photons, config.seed));
        let t = Instant::now();
        let sim = simulate(&scene, &maps, &config, &|_, _| {})?;
        let s = t.elapsed().as_secs_f64();
        let reads: u64 = sim.report.units.iter().filter_map(|u| u.records_read).sum();
        println!(
            "  chip simulation       {:>10.3} s  {:>12.0} cycles/s, {:.0} memory reads/s ({} cycles, {:.3} ms simulated)",
            s,
            sim.cycles as f64 / s,
            reads as f64 / s,
            sim.cycles,
            sim.report.frame_time_ms
        );
    }
    Ok(())
}
