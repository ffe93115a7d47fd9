//! `pmsim bench`: the simulator's own speed, per workload, as a user runs it.
//!
//! Each measurement is a child `pmsim run` (functional, then timing mode,
//! same `--threads`), timed from outside and reaped with `wait4` for its
//! peak resident memory; the simulated cycles and memory requests come from
//! the child's `report.json`.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use pmsim::error::Error;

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
