//! The memory estimate against the measured peak (issue 18): over a grid of
//! configurations in every mode, each sized so that one structure the
//! estimate counts (pixels, photons, final-gather rays, tag arrays on one
//! or many chips, short lines, the orders of memory mode, the scene)
//! dominates the process's baseline, `pmsim run`'s peak resident memory
//! (its `VmHWM`) is at most the estimate and at least half of
//! it.
//!
//! `cargo test --release --test integration memory_estimate -- --nocapture`
//! prints the table.

use std::process::{Command, Stdio};

use pmsim::limits::{Estimate, RunMode, SceneSize};

use crate::common::{repo, temp_dir};

/// Threads every run is given (and the estimate assumes).
const THREADS: usize = 2;

/// Keys every case starts from: a small frame of a small run.
const BASE: [&str; 7] = [
    "image.width=16",
    "image.height=16",
    "photons.global=1000",
    "photons.caustic=0",
    "direct.shadow_rays=1",
    "final_gather.rays=4",
    "irradiance_cache.enabled=false",
];

struct Case {
    name: &'static str,
    mode: RunMode,
    /// A committed scene's folder, or the embedded Cornell box.
    scene: Option<&'static str>,
    sets: &'static [&'static str],
}

const fn case(
    name: &'static str,
    mode: RunMode,
    scene: Option<&'static str>,
    sets: &'static [&'static str],
) -> Case {
    Case {
        name,
        mode,
        scene,
        sets,
    }
}

use RunMode::{Functional, Memory, Timing};

/// Final-gather rays dominate: 32x32 pixels, two 16x16 tiles at once.
const RAYS: &[&str] = &[
    "image.width=32",
    "image.height=32",
    "final_gather.rays=256",
    "photons.global=20000",
    "gather.k=8",
    "gather.importance_k=16",
];
/// The chip's tile memory for [`RAYS`].
const RAYS_TIMING: &[&str] = &[
    "image.width=16",
    "image.height=32",
    "final_gather.rays=256",
    "photons.global=20000",
    "gather.k=8",
    "gather.importance_k=16",
    "controller.tile_memory_kib=4096",
];
/// Memory mode's read logs dominate: 8x8 tiles, so that two windows of
/// four tiles are logged at once (a row of eight under `naive`).
const fn logs(order: &'static str) -> [&'static str; 7] {
    [
        "image.width=64",
        "image.height=64",
        "tile.size=8",
        "final_gather.rays=32",
        "photons.global=50000",
        "gather.k=16",
        order,
    ]
}
/// Tag arrays dominate: a 16 MiB photon cache of 16-byte lines over 500,000
/// photons (14 MB of kd nodes and records), most of them gathered.
const TAGS: &[&str] = &[
    "image.width=32",
    "image.height=32",
    "photons.global=500000",
    "final_gather.rays=16",
    "memory.photon_cache_kib=16384",
    "memory.line_bytes=16",
    "memory.ways=1",
];

const CASES: &[Case] = &[
    case("functional, baseline", Functional, None, &[]),
    case("memory, baseline", Memory, None, &[]),
    case("timing, baseline", Timing, None, &[]),
    case("functional, large scene", Functional, Some("large"), &[]),
    case(
        "functional, 512x512",
        Functional,
        None,
        &["image.width=512", "image.height=512", "final_gather.rays=1"],
    ),
    case(
        "memory, 512x512",
        Memory,
        None,
        &["image.width=512", "image.height=512", "final_gather.rays=1"],
    ),
    case(
        "timing, 256x256",
        Timing,
        None,
        &["image.width=256", "image.height=256", "final_gather.rays=1"],
    ),
    case(
        "functional, 5x10^5 photons",
        Functional,
        None,
        &["photons.global=500000", "final_gather.rays=1"],
    ),
    case(
        "memory, 5x10^5 photons",
        Memory,
        None,
        &["photons.global=500000", "final_gather.rays=1"],
    ),
    case(
        "timing, 5x10^5 photons",
        Timing,
        None,
        &["photons.global=500000", "final_gather.rays=1"],
    ),
    case("functional, 256 rays", Functional, None, RAYS),
    case("memory, 256 rays", Memory, None, RAYS),
    case("timing, 256 rays", Timing, None, RAYS_TIMING),
    case(
        "memory, 32 rays, both",
        Memory,
        None,
        &logs("reorder.order=both"),
    ),
    case(
        "memory, 32 rays, naive",
        Memory,
        None,
        &logs("reorder.order=naive"),
    ),
    case(
        "memory, 32 rays, hilbert",
        Memory,
        None,
        &logs("reorder.order=hilbert"),
    ),
    case("memory, 16 MiB cache, 16 B lines", Memory, None, TAGS),
    case("timing, 16 MiB cache, 16 B lines", Timing, None, TAGS),
    case(
        "timing, 4 chips, 4 MiB caches and an L2",
        Timing,
        None,
        &[
            "image.width=32",
            "image.height=32",
            "chips=4",
            "photons.global=200000",
            "final_gather.rays=8",
            "memory.photon_cache_kib=4096",
            "memory.l2_kib=8192",
            "memory.line_bytes=16",
            "memory.ways=1",
        ],
    ),
];

/// The child's exit status, peak resident memory in bytes (its own
/// `VmHWM`, which it prints when `PMSIM_REPORT_PEAK_MEMORY` is set: this
/// process's `wait4` would report at least this process's own resident
/// memory, which Linux keeps across the child's `exec`) and its stderr.
fn run_measured(args: &[String]) -> (i32, u64, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_pmsim"))
        .args(args)
        .env("PMSIM_REPORT_PEAK_MEMORY", "1")
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    let kib: u64 = stderr
        .lines()
        .find_map(|l| l.strip_prefix("pmsim: peak resident memory: "))
        .and_then(|v| v.strip_suffix(" KiB"))
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no peak in {stderr}"));
    (out.status.code().unwrap_or(-1), kib * 1024, stderr)
}

#[test]
fn the_memory_estimate_covers_the_peak_within_twice() {
    let dir = temp_dir("memory-estimate");
    let mut table = String::from("case | estimate MiB | peak MiB | estimate/peak | seconds\n");
    let mut failures = Vec::new();
    for (i, c) in CASES.iter().enumerate() {
        let sets: Vec<&str> = BASE.iter().chain(c.sets).copied().collect();
        let scene = match c.scene {
            Some(name) => {
                let path = repo().join("scenes").join(name).join("scene.toml");
                let scene = pmsim::scene::load(&path).unwrap();
                (Some(path), scene)
            }
            None => (None, pmsim::scene::load_embedded_cornell().unwrap()),
        };
        let owned: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        let config = pmsim::setup::build_config(&scene.1, None, None, &owned).unwrap();
        let estimate =
            Estimate::for_run(&config, c.mode, THREADS, SceneSize::of(&scene.1)).memory();
        let mut args: Vec<String> = ["run", "--quiet", "--mode", c.mode.name()]
            .iter()
            .map(|s| s.to_string())
            .collect();
        args.extend(["--threads".into(), THREADS.to_string()]);
        args.extend([
            "--out".into(),
            dir.join(i.to_string()).display().to_string(),
        ]);
        if let Some(p) = &scene.0 {
            args.extend(["--scene".into(), p.display().to_string()]);
        }
        for s in &sets {
            args.extend(["--set".into(), s.to_string()]);
        }
        let started = std::time::Instant::now();
        let (code, peak, stderr) = run_measured(&args);
        let seconds = started.elapsed().as_secs_f64();
        assert_eq!(code, 0, "{}: {stderr}", c.name);
        let ratio = estimate as f64 / peak as f64;
        let line = format!(
            "{} | {:.1} | {:.1} | {ratio:.2} | {seconds:.1}\n",
            c.name,
            estimate as f64 / (1 << 20) as f64,
            peak as f64 / (1 << 20) as f64
        );
        print!("{line}");
        table.push_str(&line);
        if !(1.0..=2.0).contains(&ratio) {
            failures.push(c.name);
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
    assert!(
        failures.is_empty(),
        "estimate outside 1..2 x the peak for {failures:?}:\n{table}"
    );
}
