//! `pmsim bench`: the simulator's own speed, per workload, as a user runs it.
//!
//! Each measurement is a child `pmsim run` (functional, then timing mode,
//! same `--threads`), timed from outside and reaped with `wait4` for its
//! peak resident memory; the simulated cycles and memory requests come from
//! the child's `report.json`. With `--frame`, photon tracing and the
//! functional frame are timed in this process instead ([`frame`]).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use crate::chip::simulate;
use crate::error::Error;
use crate::photon::trace_photon_maps;
use crate::render::frame::render_with_maps;
use crate::run::checks::thread_pool;
use crate::run::setup::{build_config, load_scene};

/// The arguments of `pmsim bench`.
#[derive(clap::Args)]
pub struct BenchArgs {
    /// A workload to measure (repeatable; default all): cornell-128,
    /// cornell-256, large-128, cornell-128-2chips.
    #[arg(long = "workload")]
    pub workloads: Vec<String>,
    /// Override one configuration key in every run (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Worker threads of every run (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// A chip preset for every run.
    #[arg(long)]
    pub preset: Option<String>,
    /// Instead: time photon tracing and the functional frame in-process,
    /// with rays and gathers per second.
    #[arg(long)]
    pub frame: bool,
    /// After the table: the chip kernel's instructions per memory line
    /// request on a 32x32 frame (`perf stat` where the machine counts
    /// instructions, else callgrind: about 5 minutes).
    #[arg(long)]
    pub instructions: bool,
    /// With --frame: scene.toml of a scene folder (default: the embedded Cornell box).
    #[arg(long, requires = "frame")]
    pub scene: Option<PathBuf>,
    /// With --frame: frames to render; the median is reported.
    #[arg(long, default_value_t = 3, requires = "frame")]
    pub repeat: u32,
    /// With --frame: also simulate the chip once and report simulated cycles per second.
    #[arg(long, requires = "frame")]
    pub timing: bool,
}

/// `pmsim bench`: the table of workloads (and the instruction count), or
/// with `--frame` one frame in detail.
pub fn bench(args: BenchArgs) -> Result<(), Error> {
    if args.frame {
        let timing = args.timing.then_some(args.preset);
        return frame(args.scene, args.sets, args.repeat, args.threads, timing);
    }
    let mut extra = Vec::new();
    if let Some(p) = args.preset {
        extra.extend(["--preset".to_string(), p]);
    }
    for s in args.sets {
        extra.extend(["--set".to_string(), s]);
    }
    run(&args.workloads, args.threads, &extra)?;
    if args.instructions {
        instructions(&extra)?;
    }
    Ok(())
}

/// A benchmark workload: a name and the `pmsim run` arguments that make it.
pub struct Workload {
    pub name: &'static str,
    pub args: &'static [&'static str],
}

/// The workloads of `docs/performance.md`.
pub const WORKLOADS: &[Workload] = &[
    Workload {
        name: "cornell-128",
        args: &[],
    },
    Workload {
        name: "cornell-256",
        args: &["--set", "image.width=256", "--set", "image.height=256"],
    },
    Workload {
        name: "large-128",
        args: &[
            "--scene",
            concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/large/scene.toml"),
        ],
    },
    Workload {
        name: "cornell-128-2chips",
        args: &["--set", "chips=2"],
    },
];

/// One child run's measurements.
struct Measured {
    wall_s: f64,
    peak_mib: f64,
    report: serde_json::Value,
}

fn bench_error(message: String) -> Error {
    Error::Output {
        path: PathBuf::from("bench"),
        message,
    }
}

/// Run `pmsim run <args> --out <out> --quiet` and measure it.
fn measure(exe: &Path, args: &[String], out: &Path) -> Result<Measured, Error> {
    let started = Instant::now();
    let child = Command::new(exe)
        .arg("run")
        .args(args)
        .arg("--out")
        .arg(out)
        .arg("--quiet")
        .spawn()
        .map_err(|e| bench_error(format!("cannot start {}: {e}", exe.display())))?;
    let pid = child.id() as libc::pid_t;
    let mut status = 0;
    // SAFETY: plain FFI call on our own child's pid with valid out-pointers;
    // the child is reaped here, and `child` is not waited on again.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let reaped = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
    let wall_s = started.elapsed().as_secs_f64();
    drop(child);
    if reaped != pid || !libc::WIFEXITED(status) || libc::WEXITSTATUS(status) != 0 {
        return Err(bench_error(format!(
            "`pmsim run {}` failed (status {status})",
            args.join(" ")
        )));
    }
    let text = std::fs::read_to_string(out.join("report.json"))
        .map_err(|e| bench_error(format!("{}: {e}", out.display())))?;
    let report = serde_json::from_str(&text).map_err(|e| bench_error(e.to_string()))?;
    Ok(Measured {
        wall_s,
        // ru_maxrss is in KiB on Linux.
        peak_mib: usage.ru_maxrss as f64 / 1024.0,
        report,
    })
}

/// Requests the units sent to memory (every `*_mem_requests` FIFO push).
fn memory_requests(report: &serde_json::Value) -> u64 {
    report["fifos"]
        .as_array()
        .map(|fifos| {
            fifos
                .iter()
                .filter(|f| {
                    f["name"]
                        .as_str()
                        .is_some_and(|n| n.ends_with("_mem_requests"))
                })
                .filter_map(|f| f["pushes"].as_u64())
                .sum()
        })
        .unwrap_or(0)
}

/// Measure `workloads` (names; all when empty) with `extra` arguments for
/// every run, and print the table.
pub fn run(names: &[String], threads: Option<usize>, extra: &[String]) -> Result<(), Error> {
    let exe = std::env::current_exe().map_err(|e| bench_error(e.to_string()))?;
    let chosen: Vec<&Workload> = if names.is_empty() {
        WORKLOADS.iter().collect()
    } else {
        names
            .iter()
            .map(|n| {
                WORKLOADS
                    .iter()
                    .find(|w| w.name == n)
                    .ok_or_else(|| Error::Config {
                        key: "--workload".into(),
                        message: format!(
                            "unknown workload `{n}` (known: {})",
                            WORKLOADS
                                .iter()
                                .map(|w| w.name)
                                .collect::<Vec<_>>()
                                .join(", ")
                        ),
                    })
            })
            .collect::<Result<_, _>>()?
    };
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let threads = threads.unwrap_or(cores);
    let profile = if cfg!(debug_assertions) {
        "debug"
    } else {
        "release"
    };
    let scratch = std::env::temp_dir().join(format!("pmsim-bench-{}", std::process::id()));
    println!(
        "pmsim bench: {cores} cores, {profile} build, --threads {threads}{}",
        if extra.is_empty() {
            String::new()
        } else {
            format!(", {}", extra.join(" "))
        }
    );
    println!();
    println!(
        "| workload | functional s | timing s | ratio | cycles | M cycles/s | M mem requests/s | peak MiB functional / timing |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for w in chosen {
        let mut args: Vec<String> = w.args.iter().map(|s| s.to_string()).collect();
        args.extend(["--threads".to_string(), threads.to_string()]);
        args.extend(extra.iter().cloned());
        let mut functional_args = args.clone();
        functional_args.extend(["--mode".to_string(), "functional".to_string()]);
        let f = measure(
            &exe,
            &functional_args,
            &scratch.join(w.name).join("functional"),
        )?;
        let t = measure(&exe, &args, &scratch.join(w.name).join("timing"))?;
        let cycles = t.report["cycles"].as_u64().unwrap_or(0);
        let requests = memory_requests(&t.report);
        println!(
            "| {} | {:.2} | {:.2} | {:.1}x | {} | {:.2} | {:.2} | {:.0} / {:.0} |",
            w.name,
            f.wall_s,
            t.wall_s,
            t.wall_s / f.wall_s,
            cycles,
            cycles as f64 / t.wall_s / 1e6,
            requests as f64 / t.wall_s / 1e6,
            f.peak_mib,
            t.peak_mib
        );
    }
    let _ = std::fs::remove_dir_all(&scratch);
    Ok(())
}

/// The arguments of the instruction-count workload: 32x32 pixels on one
/// thread, so the count does not depend on the machine's cores.
const INSTRUCTION_WORKLOAD: &[&str] = &[
    "--set",
    "image.width=32",
    "--set",
    "image.height=32",
    "--threads",
    "1",
];

/// How instructions are counted: `perf stat` where the machine's counters
/// answer, else callgrind (exact and repeatable, about 50 times slower).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Counter {
    Perf,
    Callgrind,
}

fn counter() -> Option<Counter> {
    let works = |cmd: &mut Command| {
        cmd.output().is_ok_and(|o| {
            o.status.success() && !String::from_utf8_lossy(&o.stderr).contains("not supported")
        })
    };
    if works(Command::new("perf").args(["stat", "-x,", "-e", "instructions:u", "true"])) {
        Some(Counter::Perf)
    } else if works(Command::new("valgrind").arg("--version")) {
        Some(Counter::Callgrind)
    } else {
        None
    }
}

/// [instructions] User-space instructions of `pmsim run <args> --out out --quiet`.
fn count_instructions(
    counter: Counter,
    exe: &Path,
    args: &[String],
    out: &Path,
) -> Result<u64, Error> {
    let run_args: Vec<String> = ["run".to_string()]
        .into_iter()
        .chain(args.iter().cloned())
        .chain(["--out".into(), out.display().to_string(), "--quiet".into()])
        .collect();
    let failed = |what: String| bench_error(format!("counting instructions: {what}"));
    match counter {
        Counter::Perf => {
            let o = Command::new("perf")
                .args(["stat", "-x,", "-e", "instructions:u", "--"])
                .arg(exe)
                .args(&run_args)
                .output()
                .map_err(|e| failed(e.to_string()))?;
            // `perf stat -x,` prints `COUNT,,instructions:u,...` on stderr.
            String::from_utf8_lossy(&o.stderr)
                .lines()
                .find(|l| l.contains("instructions"))
                .and_then(|l| l.split(',').next()?.trim().parse().ok())
                .ok_or_else(|| failed("perf stat printed no count".into()))
        }
        Counter::Callgrind => {
            std::fs::create_dir_all(out).map_err(|e| failed(e.to_string()))?;
            let file = out.join("callgrind.out");
            let o = Command::new("valgrind")
                .arg("--tool=callgrind")
                .arg(format!("--callgrind-out-file={}", file.display()))
                .arg(exe)
                .args(&run_args)
                .output()
                .map_err(|e| failed(e.to_string()))?;
            if !o.status.success() {
                return Err(failed(String::from_utf8_lossy(&o.stderr).into_owned()));
            }
            // The profile's `summary: N` line is the total of event Ir.
            let text = std::fs::read_to_string(&file).map_err(|e| failed(e.to_string()))?;
            text.lines()
                .find_map(|l| l.strip_prefix("summary:"))
                .and_then(|n| n.trim().parse().ok())
                .ok_or_else(|| failed("no summary in the callgrind profile".into()))
        }
    }
}

/// The chip kernel's cost per memory line request: the instructions of a
/// timing run minus those of the functional run of the same frame (which
/// does the same functional stages), over the memory requests the units
/// sent. Printed after the table.
pub fn instructions(extra: &[String]) -> Result<(), Error> {
    let exe = std::env::current_exe().map_err(|e| bench_error(e.to_string()))?;
    let Some(counter) = counter() else {
        println!();
        println!("instructions: neither `perf stat` nor valgrind works here; not measured");
        return Ok(());
    };
    let scratch = std::env::temp_dir().join(format!("pmsim-instructions-{}", std::process::id()));
    let mut args: Vec<String> = INSTRUCTION_WORKLOAD.iter().map(|s| s.to_string()).collect();
    args.extend(extra.iter().cloned());
    let mut functional = args.clone();
    functional.extend(["--mode".to_string(), "functional".to_string()]);
    let f = count_instructions(counter, &exe, &functional, &scratch.join("functional"))?;
    let t = count_instructions(counter, &exe, &args, &scratch.join("timing"))?;
    let text = std::fs::read_to_string(scratch.join("timing").join("report.json"))
        .map_err(|e| bench_error(e.to_string()))?;
    let report: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| bench_error(e.to_string()))?;
    let requests = memory_requests(&report).max(1);
    println!();
    println!(
        "kernel instructions per memory line request (cornell 32x32, --threads 1, {}): {:.0} \
         ({} timing - {} functional instructions, {} requests, {} cycles)",
        match counter {
            Counter::Perf => "perf stat",
            Counter::Callgrind => "callgrind",
        },
        t.saturating_sub(f) as f64 / requests as f64,
        t,
        f,
        requests,
        report["cycles"].as_u64().unwrap_or(0)
    );
    let _ = std::fs::remove_dir_all(&scratch);
    Ok(())
}

fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    xs[xs.len() / 2]
}

/// `pmsim bench --frame`: photon tracing and the functional frame of
/// `scene_path`, timed in this process (the median of `repeat`), and with
/// `timing` (its preset) the chip model once.
fn frame(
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
