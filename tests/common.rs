//! Helpers shared by the integration tests: the `pmsim` binary, the small
//! configurations the tests run, and scratch folders and scenes.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use pmsim::render::frame::{Rendered, render};
use pmsim::scene::{self, Scene};
use pmsim::{Config, ConfigBuilder};

// ---- the binary -------------------------------------------------------------

/// `pmsim` with `args`, not yet started (to set its environment, its
/// folder, or to spawn it).
pub fn pmsim_command(args: &[&str]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_pmsim"));
    c.args(args);
    c
}

/// `pmsim` with `args`, run to its end; stdin is closed, stdout and stderr
/// are captured.
pub fn pmsim(args: &[&str]) -> Output {
    pmsim_command(args).output().expect("pmsim runs")
}

/// [`pmsim`], which must succeed.
pub fn pmsim_ok(args: &[&str]) -> Output {
    let o = pmsim(args);
    assert!(o.status.success(), "pmsim {args:?}: {}", stderr(&o));
    o
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// `pmsim` with `args` and the fault `fault` injected (`PMSIM_INJECT_FAULT`).
pub fn pmsim_with_fault(args: &[&str], fault: &str) -> Output {
    pmsim_command(args)
        .env("PMSIM_INJECT_FAULT", fault)
        .output()
        .expect("pmsim runs")
}

/// `--set KEY=VALUE` for each of `sets`.
pub fn set_args<'a>(sets: &[&'a str]) -> Vec<&'a str> {
    with_sets(&[], sets)
}

/// `args` followed by `--set KEY=VALUE` for each of `sets`.
pub fn with_sets<'a>(args: &[&'a str], sets: &[&'a str]) -> Vec<&'a str> {
    let mut v = args.to_vec();
    for s in sets {
        v.extend(["--set", s]);
    }
    v
}

// ---- the small configurations ------------------------------------------------

/// The chip tests' workload: 16x16 pixels in 8x8 tiles, few photons, 16
/// final-gather rays and small gathers; a timing run takes a fraction of a
/// second.
pub const SMALL: &[&str] = &[
    "image.width=16",
    "image.height=16",
    "tile.size=8",
    "photons.global=4000",
    "photons.caustic=2000",
    "direct.shadow_rays=4",
    "gather.k=16",
    "gather.importance_k=32",
    "gather.caustic_k=16",
    "final_gather.rays=16",
    "reorder.hash_queues=16",
    "reorder.queue_depth=8",
];

/// The snapshots' workload: 8x8 pixels in 4x4 tiles, a few thousand
/// photons, 8 final-gather rays.
pub const TINY: &[&str] = &[
    "image.width=8",
    "image.height=8",
    "photons.global=3000",
    "photons.caustic=2000",
    "final_gather.rays=8",
    "tile.size=4",
];

/// A 16x16 frame of the defaults with 2000 global photons: a run long
/// enough to stop or interrupt part way.
pub const SIXTEEN: &[&str] = &["image.width=16", "image.height=16", "photons.global=2000"];

/// A run that gets as far as rendering in milliseconds: 4x4 pixels, 200
/// global photons and no caustic ones, 4 final-gather rays, 1 shadow ray
/// (for the tests of inputs and errors, not of the numbers).
pub const FOUR_PIXELS: &[&str] = &[
    "image.width=4",
    "image.height=4",
    "photons.global=200",
    "photons.caustic=0",
    "final_gather.rays=4",
    "direct.shadow_rays=1",
];

/// A configuration from the defaults and `KEY=VALUE` overrides.
pub fn config(sets: &[&str]) -> Config {
    let mut b = ConfigBuilder::new();
    for s in sets {
        b.set(s).unwrap_or_else(|e| panic!("{s}: {e}"));
    }
    b.build().expect("valid test configuration")
}

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn committed_scene(name: &str) -> Scene {
    scene::load(&repo().join("scenes").join(name).join("scene.toml"))
        .expect("committed scene loads")
}

pub fn render_quiet(scene: &Scene, config: &Config) -> Rendered {
    render(scene, config, &|_, _| {})
}

/// A fresh empty folder under the system temp dir.
pub fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("pmsim-test-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Write a scene folder with the given OBJ and MTL text; returns its scene.toml.
pub fn write_scene(dir: &Path, obj: &str, mtl: Option<&str>) -> PathBuf {
    std::fs::write(
        dir.join("scene.toml"),
        "obj = \"scene.obj\"\n[camera]\nposition = [0.0, 0.0, 0.0]\nlook_at = [0.0, 0.0, -1.0]\nup = [0.0, 1.0, 0.0]\nfov_y_deg = 60.0\n",
    )
    .unwrap();
    std::fs::write(dir.join("scene.obj"), obj).unwrap();
    if let Some(mtl) = mtl {
        std::fs::write(dir.join("scene.mtl"), mtl).unwrap();
    }
    dir.join("scene.toml")
}

/// An experiment at a tiny size: 8x8, one eye ray a pixel, 2000 global
/// photons and no caustic ones.
pub const TINY_EXPERIMENT: &[&str] = &[
    "image.width=8",
    "image.height=8",
    "photons.global=2000",
    "photons.caustic=0",
    "eye.samples_per_pixel=1",
];

/// `pmsim experiment NAME --out OUT --jobs 2`, then `args` (its `--set`s, `--scene`).
pub fn run_experiment(name: &str, out: &Path, args: &[&str]) -> Output {
    pmsim_command(&["experiment", name, "--out"])
        .arg(out)
        .args(["--jobs", "2"])
        .args(args)
        .output()
        .unwrap()
}

pub fn read(path: impl AsRef<Path>) -> Vec<u8> {
    let path = path.as_ref();
    std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

pub fn read_json(path: impl AsRef<Path>) -> serde_json::Value {
    serde_json::from_slice(&read(path)).unwrap()
}

// ---- runs and their files -----------------------------------------------------

/// Beyond [`SMALL`]: a trace with a few rows.
const TRACE_INTERVAL: &str = "sim.trace_interval_cycles=5000";

/// [`pmsim`] started in `dir` (None: this folder).
pub fn pmsim_in(dir: Option<&Path>, args: &[&str]) -> Output {
    let mut c = pmsim_command(&[]);
    if let Some(d) = dir {
        c.current_dir(d);
    }
    c.args(args).output().expect("pmsim runs")
}

/// `args` followed by `--set` of every key of [`SMALL`] and a trace row
/// every 5000 cycles (a run takes a fraction of a second).
pub fn with_small_traced<'a>(args: &[&'a str]) -> Vec<&'a str> {
    let mut v = args.to_vec();
    for s in SMALL.iter().chain([&TRACE_INTERVAL]) {
        v.extend(["--set", s]);
    }
    v
}

/// A run's file with what says how it was asked for (the provenance's
/// invocation: command line, preset, config file) taken out, so that two
/// runs that must agree can be compared byte for byte.
pub fn without_invocation(dir: &Path, file: &str) -> Vec<u8> {
    let bytes = read(dir.join(file));
    match file {
        "report.json" => {
            let mut report: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
            let provenance = report["provenance"].as_object_mut().expect("provenance");
            assert!(provenance.remove("invocation").is_some());
            serde_json::to_vec(&report).unwrap()
        }
        "config.toml" | "report.md" => String::from_utf8(bytes)
            .unwrap()
            .lines()
            .filter(|l| {
                !["command line", "preset", "config file"]
                    .iter()
                    .any(|field| {
                        l.starts_with(&format!("# {field}:"))
                            || l.starts_with(&format!("| {field} |"))
                    })
            })
            .collect::<Vec<_>>()
            .join("\n")
            .into_bytes(),
        _ => bytes,
    }
}

/// A timing run of [`with_small_traced`] into `out` with `extra` arguments.
pub fn small_run(out: &Path, extra: &[&str]) {
    let mut args = vec!["run", "--quiet", "--out", out.to_str().unwrap()];
    args.extend(extra);
    let r = pmsim(&with_small_traced(&args));
    assert!(r.status.success(), "{}", stderr(&r));
}

/// A file that holds a complete SVG document with each of `texts`.
pub fn assert_svg(path: &Path, texts: &[&str]) {
    let svg = String::from_utf8(read(path)).unwrap();
    assert!(
        svg.starts_with("<svg ") && svg.trim_end().ends_with("</svg>"),
        "{}",
        path.display()
    );
    assert_eq!(svg.matches("<svg").count(), 1);
    assert_eq!(svg.matches("<text").count(), svg.matches("</text>").count());
    for t in texts {
        assert!(svg.contains(t), "{}: no {t}", path.display());
    }
}

/// The rows of a CSV file, its header first.
pub fn csv_rows(path: &Path) -> Vec<Vec<String>> {
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .from_path(path)
        .unwrap();
    reader
        .records()
        .map(|r| r.unwrap().iter().map(str::to_string).collect())
        .collect()
}
