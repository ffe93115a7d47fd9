//! The exploration commands (`sweep`, `compare` of run folders,
//! `sensitivity`, `keys`, `presets show`), the provenance and plots every
//! timing run writes, and the configuration errors a user sees.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use pmsim::keys::{Allowed, KEYS};

use crate::common::{repo, temp_dir};

/// Beyond the chip tests' small workload: a trace with a few rows.
const TRACE_INTERVAL: &str = "sim.trace_interval_cycles=5000";

fn pmsim_in(dir: Option<&Path>, args: &[&str]) -> Output {
    let mut c = Command::new(env!("CARGO_BIN_EXE_pmsim"));
    if let Some(d) = dir {
        c.current_dir(d);
    }
    c.args(args).output().expect("pmsim runs")
}

fn pmsim(args: &[&str]) -> Output {
    pmsim_in(None, args)
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// `args` followed by `--set` of every key of the small workload (16x16
/// pixels, few photons and rays: a run takes a fraction of a second).
fn with_tiny<'a>(args: &[&'a str]) -> Vec<&'a str> {
    let mut v = args.to_vec();
    for s in crate::chip::SMALL.iter().chain([&TRACE_INTERVAL]) {
        v.extend(["--set", s]);
    }
    v
}

fn read(path: impl AsRef<Path>) -> Vec<u8> {
    let path = path.as_ref();
    std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn read_json(path: impl AsRef<Path>) -> serde_json::Value {
    serde_json::from_slice(&read(path)).unwrap()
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

#[test]
fn every_subcommand_has_help() {
    for sub in [
        &["run"][..],
        &["presets"],
        &["presets", "show"],
        &["bench"],
        &["compare"],
        &["sweep"],
        &["sensitivity"],
        &["keys"],
    ] {
        let mut args = sub.to_vec();
        args.push("--help");
        let r = pmsim(&args);
        assert!(r.status.success(), "{sub:?}: {}", stderr(&r));
        assert!(
            stdout(&r).contains("Usage: pmsim"),
            "{sub:?}: {}",
            stdout(&r)
        );
    }
}

/// Run a sweep of `grids` (each `KEY=V1,V2`) into `out`.
fn sweep(out: &Path, grids: &[&str], extra: &[&str]) -> Output {
    let mut args = vec!["sweep", "--out", out.to_str().unwrap()];
    for g in grids {
        args.extend(["--grid", g]);
    }
    args.extend(extra);
    pmsim(&with_tiny(&args))
}

const GRID: [&str; 2] = [
    "memory.photon_cache_kib=16,1024",
    "memory.dram_gbps=6.4,25.6",
];

fn csv_rows(path: &Path) -> Vec<Vec<String>> {
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .from_path(path)
        .unwrap();
    reader
        .records()
        .map(|r| r.unwrap().iter().map(str::to_string).collect())
        .collect()
}

#[test]
fn a_2x2_sweep_gives_4_rows_whatever_the_jobs() {
    let dir = temp_dir("explore-sweep-jobs");
    let (one, two) = (dir.join("jobs1"), dir.join("jobs2"));
    for (out, jobs) in [(&one, "1"), (&two, "2")] {
        let r = sweep(out, &GRID, &["--jobs", jobs]);
        assert!(r.status.success(), "{}", stderr(&r));
        assert!(stdout(&r).contains("4 points: 4 ok"), "{}", stdout(&r));
    }
    let csv = read(one.join("sweep.csv"));
    assert_eq!(
        csv,
        read(two.join("sweep.csv")),
        "sweep.csv depends on --jobs"
    );
    let rows = csv_rows(&one.join("sweep.csv"));
    assert_eq!(rows.len(), 5, "a header and 4 points");
    let header = &rows[0];
    for column in [
        "memory.photon_cache_kib",
        "memory.dram_gbps",
        "status",
        "point",
        "cycles",
        "frame_time_ms",
        "dram.bytes_read",
        "dram.bytes_by_kind.photon_record",
        "dram.achieved_gbps",
        "units.chip0.photon_gatherer.busy",
        "units.chip0.photon_gatherer.starved",
        "units.chip0.photon_gatherer.blocked",
        "units.chip0.ray_caster.mem_wait",
        "units.chip0.ray_caster.idle",
        "caches.chip0.photon_cache.hit_rate",
        "fifos.chip0.caustic_gathers.full_fraction",
        "work.eye_rays",
        "bottleneck.unit",
        "bottleneck.kind",
        "bottleneck.summary",
        "error",
    ] {
        assert!(
            header.iter().any(|h| h == column),
            "no column {column}: {header:?}"
        );
    }
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    // The first key is the outer loop.
    let points: Vec<(&str, &str, &str)> = rows[1..]
        .iter()
        .map(|r| (r[0].as_str(), r[1].as_str(), r[col("status")].as_str()))
        .collect();
    assert_eq!(
        points,
        [
            ("16", "6.4", "ok"),
            ("16", "25.6", "ok"),
            ("1024", "6.4", "ok"),
            ("1024", "25.6", "ok")
        ]
    );
    // One naming style: every column is a configuration key or a dotted report name.
    assert!(
        !header
            .iter()
            .any(|h| ["units_", "dram_", "caches_", "fifos_", "work_"]
                .iter()
                .any(|old| h.starts_with(old))),
        "{header:?}"
    );
    assert_eq!(
        rows[1][col("point")],
        "memory.photon_cache_kib=16__memory.dram_gbps=6.4"
    );
    for row in &rows[1..] {
        assert!(
            ["compute", "memory-bandwidth", "memory-latency"]
                .contains(&row[col("bottleneck.kind")].as_str()),
            "{row:?}"
        );
        assert!(row[col("bottleneck.summary")].contains(&row[col("bottleneck.unit")]));
    }
    // A bigger photon cache reads less from DRAM: the points really differ.
    let bytes = |row: usize| rows[row][col("dram.bytes_read")].parse::<u64>().unwrap();
    assert!(bytes(3) < bytes(1), "{} vs {}", bytes(3), bytes(1));
    // Each point is a complete run folder, named after its values.
    let point = one.join("memory.photon_cache_kib=16__memory.dram_gbps=6.4");
    for f in [
        "image.exr",
        "report.json",
        "report.md",
        "trace.csv",
        "config.toml",
    ] {
        assert!(point.join(f).is_file(), "{f}");
    }
    let summary = String::from_utf8(read(one.join("summary.md"))).unwrap();
    assert!(
        summary.contains("**Best point:** `memory.photon_cache_kib=1024__"),
        "{summary}"
    );
    for plot in [
        "frame_time_ms-vs-memory.photon_cache_kib.svg",
        "dram_bytes_read-vs-memory.dram_gbps.svg",
        "busy-vs-memory.photon_cache_kib.svg",
    ] {
        assert!(
            summary.contains(&format!("(plots/{plot})")),
            "{plot} not linked"
        );
        assert_svg(&one.join("plots").join(plot), &["memory."]);
        assert_eq!(
            read(one.join("plots").join(plot)),
            read(two.join("plots").join(plot))
        );
    }
    // 16 to 1024 KiB spans 1.8 orders of magnitude: a log axis.
    assert!(summary.contains("photon_cache_kib (log axis)"), "{summary}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Run each line of `jobs` as a shell command from `cwd`, two at a time,
/// with GNU parallel if it is installed (`.ci/run` installs it), else xargs.
fn run_job_lines(jobs: &Path, cwd: &Path) {
    let jobs = jobs.to_str().unwrap();
    let has_parallel = Command::new("sh")
        .args(["-c", "command -v parallel"])
        .output()
        .is_ok_and(|o| o.status.success());
    let script = if has_parallel {
        format!("parallel --will-cite -j 2 < '{jobs}'")
    } else {
        format!("xargs -d '\\n' -n 1 -P 2 sh -c < '{jobs}'")
    };
    let r = Command::new("sh")
        .current_dir(cwd)
        .args(["-c", &script])
        .output()
        .unwrap();
    assert!(r.status.success(), "{script}: {}", stderr(&r));
}

#[test]
fn emitted_jobs_run_anywhere_and_collect_to_the_direct_sweep() {
    let dir = temp_dir("explore-sweep-emit");
    let (direct, emitted) = (dir.join("direct"), dir.join("emitted"));
    let r = sweep(&direct, &GRID, &["--jobs", "2"]);
    assert!(r.status.success(), "{}", stderr(&r));
    let jobs = dir.join("jobs.txt");
    let r = sweep(&emitted, &GRID, &["--emit-jobs", jobs.to_str().unwrap()]);
    assert!(r.status.success(), "{}", stderr(&r));
    let lines = String::from_utf8(read(&jobs)).unwrap();
    assert_eq!(lines.lines().count(), 4);
    for line in lines.lines() {
        assert!(
            line.starts_with('/')
                && line.contains(" run ")
                && line.contains(emitted.to_str().unwrap()),
            "{line}"
        );
    }
    assert!(
        !emitted.join("sweep.csv").exists(),
        "--emit-jobs runs nothing"
    );
    // Before the jobs ran, --collect reports them missing.
    let r = pmsim(&["sweep", "--collect", emitted.to_str().unwrap()]);
    assert_eq!(r.status.code(), Some(6), "{}", stderr(&r));
    assert!(stdout(&r).contains("4 missing"), "{}", stdout(&r));
    let elsewhere = temp_dir("explore-sweep-elsewhere");
    run_job_lines(&jobs, &elsewhere);
    // The Slurm script runs a line by its array index (here again the first).
    let script = repo().join("docs/slurm-sweep.sh");
    let r = Command::new("bash")
        .arg(&script)
        .arg(&jobs)
        .env("SLURM_ARRAY_TASK_ID", "1")
        .current_dir(&elsewhere)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", stderr(&r));
    let r = pmsim(&["sweep", "--collect", emitted.to_str().unwrap()]);
    assert!(r.status.success(), "{}", stderr(&r));
    assert_eq!(
        String::from_utf8(read(emitted.join("sweep.csv"))).unwrap(),
        String::from_utf8(read(direct.join("sweep.csv"))).unwrap()
    );
    // The direct sweep ran the very command lines it emits: same outputs,
    // apart from the folder named in the command line.
    let point = "memory.photon_cache_kib=1024__memory.dram_gbps=6.4";
    for f in [
        "image.exr",
        "trace.csv",
        "report.json",
        "plots/unit_states.svg",
    ] {
        assert_eq!(
            without_invocation(&direct.join(point), f),
            without_invocation(&emitted.join(point), f),
            "{f}"
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
    std::fs::remove_dir_all(&elsewhere).unwrap();
}

#[test]
fn a_failing_point_is_reported_and_the_others_finish() {
    let dir = temp_dir("explore-sweep-fail");
    let r = sweep(&dir, &["fifos.depth=0,16"], &["--jobs", "2"]);
    assert_eq!(r.status.code(), Some(6), "{}", stderr(&r));
    assert!(stderr(&r).contains("1 of 2 runs failed"), "{}", stderr(&r));
    let rows = csv_rows(&dir.join("sweep.csv"));
    let col = |name: &str| rows[0].iter().position(|h| h == name).unwrap();
    assert_eq!(rows[1][col("status")], "failed");
    assert!(
        rows[1][col("error")].contains("exit code 2")
            && rows[1][col("error")].contains("fifos.depth"),
        "{:?}",
        rows[1]
    );
    assert!(rows[1][col("cycles")].is_empty());
    assert_eq!(rows[2][col("status")], "ok");
    assert!(rows[2][col("cycles")].parse::<u64>().unwrap() > 0);
    assert!(dir.join("fifos.depth=0/error.txt").is_file());
    let summary = String::from_utf8(read(dir.join("summary.md"))).unwrap();
    assert!(
        summary.contains("| 0 | failed |") && summary.contains("fifos.depth"),
        "{summary}"
    );
    // A typo in a grid key fails at once, with the suggestion.
    let r = sweep(&dir.join("typo"), &["memory.photon_cach_kib=1,2"], &[]);
    assert_eq!(r.status.code(), Some(2));
    assert!(
        stderr(&r).contains("did you mean `memory.photon_cache_kib`?"),
        "{}",
        stderr(&r)
    );
    assert!(!dir.join("typo").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `--resume` runs only the points without a complete report of the same
/// configuration; `pmsim collect` tables any run folders, the keys that
/// differ as columns.
#[test]
fn resume_skips_complete_points_and_collect_tables_any_run_folders() {
    let dir = temp_dir("explore-resume");
    let out = dir.join("sweep");
    let r = sweep(&out, &["memory.photon_cache_kib=16,64"], &["--jobs", "2"]);
    assert!(r.status.success(), "{}", stderr(&r));
    let kept = out.join("memory.photon_cache_kib=16/report.json");
    let before = (
        read(&kept),
        std::fs::metadata(&kept).unwrap().modified().unwrap(),
    );
    // One point lost its report; one point is new.
    std::fs::remove_file(out.join("memory.photon_cache_kib=64/report.json")).unwrap();
    let grid = ["memory.photon_cache_kib=16,64,256"];
    let r = sweep(&out, &grid, &["--jobs", "2", "--resume"]);
    assert!(r.status.success(), "{}", stderr(&r));
    assert!(
        stdout(&r)
            .contains("resuming: 1 of 3 points are complete with the same configuration; 2 to run"),
        "{}",
        stdout(&r)
    );
    let after = (
        read(&kept),
        std::fs::metadata(&kept).unwrap().modified().unwrap(),
    );
    assert!(before == after, "a complete point ran again");
    assert!(stdout(&r).contains("3 points: 3 ok"), "{}", stdout(&r));
    // Another base configuration is another hash: every point runs.
    let mut other = vec!["--jobs", "2", "--resume", "--set", "seed=7"];
    other.extend(["--emit-jobs", "jobs.txt"]);
    let r = pmsim_in(
        Some(&dir),
        &with_tiny(&{
            let mut a = vec!["sweep", "--out", out.to_str().unwrap(), "--grid", grid[0]];
            a.extend(&other);
            a
        }),
    );
    assert!(r.status.success(), "{}", stderr(&r));
    assert!(
        stdout(&r).contains("0 of 3 points are complete"),
        "{}",
        stdout(&r)
    );
    assert_eq!(
        String::from_utf8(read(dir.join("jobs.txt")))
            .unwrap()
            .lines()
            .count(),
        3
    );

    // Collect a point given alone, then the sweep's folder (the point once).
    let table = dir.join("table");
    let single = out.join("memory.photon_cache_kib=256");
    let r = pmsim(&[
        "collect",
        single.to_str().unwrap(),
        out.to_str().unwrap(),
        "--out",
        table.to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", stderr(&r));
    let rows = csv_rows(&table.join("sweep.csv"));
    let col = |name: &str| rows[0].iter().position(|h| h == name).unwrap();
    assert_eq!(
        &rows[0][..3],
        ["memory.photon_cache_kib", "status", "point"]
    );
    let values: Vec<&str> = rows[1..].iter().map(|r| r[0].as_str()).collect();
    assert_eq!(values, ["256", "16", "64"]);
    assert_eq!(rows[1][col("point")], single.display().to_string());
    assert!(rows[1..].iter().all(|r| r[col("status")] == "ok"));
    let summary = String::from_utf8(read(table.join("summary.md"))).unwrap();
    assert!(summary.contains("1 configuration key differs"), "{summary}");
    // A folder that is not there, or holds no run, is said so.
    for (path, says) in [("nowhere", "does not exist"), ("table", "holds no run")] {
        let r = pmsim(&[
            "collect",
            dir.join(path).to_str().unwrap(),
            "--out",
            table.to_str().unwrap(),
        ]);
        assert_eq!(r.status.code(), Some(4), "{}", stderr(&r));
        assert!(stderr(&r).contains(says), "{}", stderr(&r));
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A tiny timing run into `out` with `extra` arguments.
fn tiny_run(out: &Path, extra: &[&str]) {
    let mut args = vec!["run", "--quiet", "--out", out.to_str().unwrap()];
    args.extend(extra);
    let r = pmsim(&with_tiny(&args));
    assert!(r.status.success(), "{}", stderr(&r));
}

#[test]
fn compare_of_a_run_with_itself_is_all_ones_and_of_two_runs_names_the_key() {
    let dir = temp_dir("explore-compare");
    let (a, b) = (dir.join("a"), dir.join("b"));
    tiny_run(&a, &[]);
    tiny_run(&b, &["--set", "memory.photon_cache_kib=16"]);
    let (sa, sb) = (a.to_str().unwrap(), b.to_str().unwrap());
    let r = pmsim(&["compare", sa, sa, "--json"]);
    assert!(r.status.success(), "{}", stderr(&r));
    let c: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    let fields = c["fields"].as_array().unwrap();
    assert!(fields.len() > 50, "{} fields", fields.len());
    for f in fields {
        assert_eq!(f["ratio"], 1.0, "{f}");
    }
    for key in [
        "frame_time_ms",
        "units.chip0.photon_gatherer.mem_wait",
        "caches.chip0.ray_cache.hit_rate",
        "dram.bytes_by_kind.photon_record",
        "work.indirect_gathers",
    ] {
        assert!(fields.iter().any(|f| f["field"] == key), "{key}");
    }
    assert_eq!(c["config_differences"].as_array().unwrap().len(), 0);
    assert_eq!(c["text_differences"].as_array().unwrap().len(), 0);
    assert_eq!(c["bottleneck"]["changed"], false);
    // Two runs: the differing key, and ratios that are B / A.
    let r = pmsim(&["compare", sa, &format!("{sb}/report.json"), "--json"]);
    assert!(r.status.success(), "{}", stderr(&r));
    let c: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    let diffs = c["config_differences"].as_array().unwrap();
    assert_eq!(diffs.len(), 1, "{diffs:?}");
    assert_eq!(diffs[0]["key"], "memory.photon_cache_kib");
    assert_eq!(
        (diffs[0]["a"].as_str(), diffs[0]["b"].as_str()),
        (Some("128"), Some("16"))
    );
    let ra = read_json(a.join("report.json"));
    let rb = read_json(b.join("report.json"));
    let cycles = c["fields"]
        .as_array()
        .unwrap()
        .iter()
        .find(|f| f["field"] == "cycles")
        .unwrap();
    let expected = rb["cycles"].as_f64().unwrap() / ra["cycles"].as_f64().unwrap();
    assert!((cycles["ratio"].as_f64().unwrap() - expected).abs() < 1e-12);
    // The text form names the key and the bottleneck.
    let text = stdout(&pmsim(&["compare", sa, sb]));
    assert!(
        text.contains("memory.photon_cache_kib = 128 -> 16") && text.contains("bottleneck: "),
        "{text}"
    );
    // Images still compare, and give a difference image.
    let diff = dir.join("diff.exr");
    let (ia, ib) = (a.join("image.exr"), b.join("image.exr"));
    let r = pmsim(&[
        "compare",
        ia.to_str().unwrap(),
        ib.to_str().unwrap(),
        "--diff-image",
        diff.to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", stderr(&r));
    let (w, h, pixels) = pmsim::output::read_exr(&diff).unwrap();
    assert_eq!((w, h), (16, 16));
    assert!(
        pixels
            .iter()
            .all(|p| p.x == 0.0 && p.y == 0.0 && p.z == 0.0),
        "the image does not depend on the cache"
    );
    // A folder and an image do not compare.
    let r = pmsim(&["compare", sa, ia.to_str().unwrap()]);
    assert_eq!(r.status.code(), Some(4));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn sensitivity_ranks_the_resources_and_reports_a_refused_change() {
    let dir = temp_dir("explore-sensitivity");
    // Tiles of 8x8 hit points with 16 rays each need 32 KiB of tile memory
    // (docs/architecture.md): enough for the 2 tiles in flight; 4 get twice
    // the memory with them. 1024 gathers per engine are the most allowed,
    // so doubling them is refused.
    let r = pmsim(&with_tiny(&[
        "sensitivity",
        "--out",
        dir.to_str().unwrap(),
        "--jobs",
        "2",
        "--set",
        "controller.tile_memory_kib=64",
        "--set",
        "tile.size=8",
        "--set",
        "final_gather.rays=16",
        "--set",
        "gatherer.gathers_per_engine=1024",
    ]));
    assert!(r.status.success(), "{}", stderr(&r));
    let rows = csv_rows(&dir.join("sensitivity.csv"));
    let col = |name: &str| rows[0].iter().position(|h| h == name).unwrap();
    assert_eq!(rows.len(), 12, "a header, the base and 10 changes");
    assert_eq!(rows[1][col("key")], "base");
    let keys: Vec<&str> = rows[2..].iter().map(|r| r[col("key")].as_str()).collect();
    for key in [
        "ray_caster.pipelines",
        "ray_caster.rays_per_pipeline",
        "gatherer.engines",
        "gatherer.gathers_per_engine",
        "memory.ray_cache_kib",
        "memory.photon_cache_kib",
        "memory.dram_gbps",
        "memory.dram_latency_ns",
        "fifos.depth",
        "controller.tiles_in_flight",
    ] {
        assert!(keys.contains(&key), "{key} not ranked");
    }
    let ok: Vec<f64> = rows[2..]
        .iter()
        .filter(|r| r[col("status")] == "ok")
        .map(|r| r[col("frame_time_ms")].parse().unwrap())
        .collect();
    assert_eq!(ok.len(), 9);
    assert!(
        ok.windows(2).all(|w| w[0] <= w[1]),
        "not ranked by frame time: {ok:?}"
    );
    for r in rows[2..].iter().filter(|r| r[col("status")] == "ok") {
        assert!(r[col("bottleneck")].contains("chip 0 "), "{r:?}");
    }
    let last = rows.last().unwrap();
    assert_eq!(
        (last[col("key")].as_str(), last[col("status")].as_str()),
        ("gatherer.gathers_per_engine", "invalid")
    );
    assert!(
        last[col("error")].contains("gatherer.gathers_per_engine"),
        "{last:?}"
    );
    let tiles = rows[2..]
        .iter()
        .find(|r| r[col("key")] == "controller.tiles_in_flight")
        .unwrap();
    assert_eq!(tiles[col("status")], "ok", "{tiles:?}");
    assert!(
        tiles[col("new_value")].contains("controller.tile_memory_kib = 128"),
        "{tiles:?}"
    );
    let md = String::from_utf8(read(dir.join("sensitivity.md"))).unwrap();
    assert!(md.contains("| 1 | `") && md.contains("| invalid |"), "{md}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn keys_markdown_is_docs_config_md() {
    let r = pmsim(&["keys", "--markdown"]);
    assert!(r.status.success(), "{}", stderr(&r));
    let committed = String::from_utf8(read(repo().join("docs/config.md"))).unwrap();
    assert!(
        stdout(&r) == committed,
        "docs/config.md is stale: run `cargo run --release -- keys --markdown > docs/config.md`"
    );
    let text = stdout(&pmsim(&["keys"]));
    assert!(
        text.contains("memory.photon_cache_kib = 128  (integer [KiB]; 1 to 1048576"),
        "{text}"
    );
}

#[test]
fn the_example_config_is_valid() {
    let mut b = pmsim::ConfigBuilder::new();
    b.merge_toml_file(&repo().join("docs/example-config.toml"))
        .unwrap();
    let c = b.build().unwrap();
    assert_eq!((c.image.width, c.memory.photon_cache_kib), (64, 256));
}

#[test]
fn the_key_registry_covers_exactly_the_configuration() {
    if let Err(e) = pmsim::keys::reference() {
        panic!("{e}");
    }
    assert_eq!(KEYS.len(), pmsim::keys::default_keys().len());
}

/// Build the defaults with `key` set to `value`: the error, if any.
fn validate_with(key: &str, value: toml::Value) -> Result<(), String> {
    let mut b = pmsim::ConfigBuilder::new();
    b.set_value(key, value).map_err(|e| e.to_string())?;
    b.build().map(|_| ()).map_err(|e| e.to_string())
}

#[test]
fn the_key_registry_ranges_are_what_the_validator_accepts() {
    use toml::Value::{Boolean, Float, Integer, String as Text};
    for doc in KEYS.iter() {
        let key = doc.key;
        // Bounds shared with other keys can refuse a value that is fine alone.
        let alone = doc.also.is_empty();
        let accepts = |v: toml::Value| {
            if alone && let Err(e) = validate_with(key, v.clone()) {
                panic!("{key} = {v} refused: {e}");
            }
        };
        let refuses = |v: toml::Value| {
            let e = validate_with(key, v.clone()).expect_err(&format!("{key} = {v} accepted"));
            assert!(e.contains(key), "{key} = {v}: {e}");
        };
        match doc.allowed {
            Allowed::Int(min, max) => {
                accepts(Integer(min));
                accepts(Integer(max));
                refuses(Integer(min - 1));
                if max < i64::MAX {
                    refuses(Integer(max + 1));
                }
            }
            Allowed::IntAtLeast(min) => {
                accepts(Integer(min));
                refuses(Integer(min - 1));
            }
            Allowed::PowerOfTwo(min, max) => {
                accepts(Integer(min));
                accepts(Integer(max));
                refuses(Integer(min / 2));
                refuses(Integer(max * 2));
                refuses(Integer(min + 1));
            }
            Allowed::Float(min, max) => {
                accepts(Float(min));
                accepts(Float(max));
                refuses(Float(min - 0.001 * min.abs().max(1.0)));
                refuses(Float(max + 0.001 * max.abs().max(1.0)));
                refuses(Float(f64::NAN));
            }
            Allowed::FloatAbove(min) => {
                accepts(Float(min + 1e-3));
                refuses(Float(min));
                refuses(Float(f64::INFINITY));
            }
            Allowed::FloatAtLeast(min) => {
                accepts(Float(min));
                refuses(Float(min - 1e-3));
            }
            Allowed::Bool => {
                accepts(Boolean(true));
                accepts(Boolean(false));
                refuses(Integer(1));
            }
            Allowed::OneOf(values) => {
                for v in values {
                    accepts(Text(v.to_string()));
                }
                refuses(Text("no-such-value".into()));
            }
        }
    }
}

#[test]
fn a_run_reproduces_from_its_config_toml() {
    let dir = temp_dir("explore-provenance");
    let (a, b) = (dir.join("a"), dir.join("b"));
    let scene = repo().join("scenes/cornell/scene.toml");
    let scene = scene.to_str().unwrap();
    tiny_run(
        &a,
        &["--preset", "modern", "--scene", scene, "--set", "chips=2"],
    );
    let config = a.join("config.toml");
    let r = pmsim_in(
        Some(&dir),
        &[
            "run",
            "--quiet",
            "--out",
            "b",
            "--scene",
            scene,
            "--config",
            config.to_str().unwrap(),
        ],
    );
    assert!(r.status.success(), "{}", stderr(&r));
    for f in [
        "image.exr",
        "image.png",
        "trace.csv",
        "plots/unit_states.svg",
        "plots/fifo_occupancy.svg",
        "plots/dram_bandwidth.svg",
        "report.json",
        "config.toml",
        "report.md",
    ] {
        assert!(
            without_invocation(&a, f) == without_invocation(&b, f),
            "{f} differs"
        );
    }
    let (pa, pb) = (
        read_json(a.join("report.json")),
        read_json(b.join("report.json")),
    );
    let (pa, pb) = (&pa["provenance"], &pb["provenance"]);
    assert_eq!(pa["invocation"]["preset"], "modern");
    assert_eq!(pb["invocation"]["preset"], serde_json::Value::Null);
    assert_eq!(
        pb["invocation"]["config_file"],
        config.canonicalize().unwrap().to_str().unwrap()
    );
    assert!(
        pa["invocation"]["command_line"]
            .as_str()
            .unwrap()
            .contains("--preset modern --scene")
    );
    assert_eq!(pa["pmsim_version"], env!("CARGO_PKG_VERSION"));
    assert_eq!(
        pa["scene"]["path"],
        Path::new(scene).canonicalize().unwrap().to_str().unwrap()
    );
    let files = pa["scene"]["files"].as_object().unwrap();
    let names: Vec<&String> = files.keys().collect();
    assert_eq!(names, ["cornell.mtl", "cornell.obj", "scene.toml"]);
    let obj = read(repo().join("scenes/cornell/cornell.obj"));
    assert_eq!(files["cornell.obj"], pmsim::provenance::sha256_hex(&obj));
    // The configuration hash is that of config.toml's lines below the comments.
    let text = String::from_utf8(read(&config)).unwrap();
    let body: String = text
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| format!("{l}\n"))
        .collect();
    assert_eq!(
        pa["config_sha256"],
        pmsim::provenance::sha256_hex(body.as_bytes())
    );
    assert!(
        text.starts_with("# Provenance") && text.contains("# preset: modern\n"),
        "{text}"
    );
    let md = String::from_utf8(read(a.join("report.md"))).unwrap();
    assert!(
        md.contains("## Provenance") && md.contains("| preset | `modern` |"),
        "{md}"
    );
    // Nothing in the report depends on the time: a second identical run is identical.
    let c = dir.join("c");
    tiny_run(
        &c,
        &["--preset", "modern", "--scene", scene, "--set", "chips=2"],
    );
    for f in ["report.json", "config.toml", "report.md"] {
        assert!(
            without_invocation(&a, f) == without_invocation(&c, f),
            "{f} differs"
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn unknown_keys_get_the_nearest_key_and_config_files_their_line() {
    let dir = temp_dir("explore-errors");
    let out = dir.join("out");
    let o = out.to_str().unwrap();
    let r = pmsim(&["run", "--out", o, "--set", "memory.photon_cach_kib=64"]);
    assert_eq!(r.status.code(), Some(2));
    assert!(stderr(&r).contains("configuration key `memory.photon_cach_kib`: unknown key; did you mean `memory.photon_cache_kib`?"), "{}", stderr(&r));
    let file = |name: &str, text: &str| -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    for (name, text, expect) in [
        (
            "typo.toml",
            "# my chip\n[memory]\nphoton_cach_kib = 256\n",
            ":3: configuration key `memory.photon_cach_kib`: unknown key; did you mean `memory.photon_cache_kib`?",
        ),
        (
            "value.toml",
            "[gather]\nk = 0\n",
            ":2: configuration key `gather.k`: must be between 1 and 65536",
        ),
        (
            "type.toml",
            "chips = \"two\"\n",
            ":1: configuration key `chips`: expected an integer",
        ),
        ("syntax.toml", "[memory\nways = 2\n", ":1: "),
    ] {
        let path = file(name, text);
        let r = pmsim(&["run", "--out", o, "--config", path.to_str().unwrap()]);
        assert_eq!(r.status.code(), Some(2), "{name}");
        let err = stderr(&r);
        assert!(
            err.contains(&format!("{}{expect}", path.display())),
            "{name}: {err}"
        );
    }
    // A --set after the file takes the blame away from the file.
    let path = dir.join("value.toml");
    let r = pmsim(&[
        "run",
        "--out",
        o,
        "--config",
        path.to_str().unwrap(),
        "--set",
        "gather.k=0",
    ]);
    assert!(
        stderr(&r).starts_with("pmsim: error: configuration key `gather.k`"),
        "{}",
        stderr(&r)
    );
    // A scene folder instead of its scene.toml.
    let folder = repo().join("scenes/cornell");
    let r = pmsim(&["run", "--out", o, "--scene", folder.to_str().unwrap()]);
    assert_eq!(r.status.code(), Some(3));
    assert!(
        stderr(&r).contains("is a folder; pass its scene file instead: --scene")
            && stderr(&r).contains("cornell/scene.toml"),
        "{}",
        stderr(&r)
    );
    assert!(!out.exists(), "no output for failed runs");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A file that holds a complete SVG document with each of `texts`.
fn assert_svg(path: &Path, texts: &[&str]) {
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

#[test]
fn timing_runs_plot_their_trace_and_multi_chip_runs_their_balance() {
    let out = temp_dir("explore-plots");
    tiny_run(&out, &["--set", "chips=2"]);
    assert_svg(
        &out.join("plots/unit_states.svg"),
        &["chip 1 photon_gatherer", "host", "mem_wait"],
    );
    assert_svg(
        &out.join("plots/fifo_occupancy.svg"),
        &["chip 0", "chip 1", "eye_hits", "tile_assignments"],
    );
    assert_svg(
        &out.join("plots/dram_bandwidth.svg"),
        &["chip 0 dram", "chip 1 dram", "peak per chip (25.6 GB/s)"],
    );
    let md = String::from_utf8(read(out.join("report.md"))).unwrap();
    for link in [
        "(plots/unit_states.svg)",
        "(plots/fifo_occupancy.svg)",
        "(plots/dram_bandwidth.svg)",
    ] {
        assert!(md.contains(link), "{link}");
    }
    assert!(md.contains("## Balance across chips"), "{md}");
    assert!(
        md.contains("| 0 | ") && md.contains("| 1 | ") && md.contains("photon_gatherer busy"),
        "{md}"
    );
    // Functional runs have no trace, so no plots.
    let functional = out.join("functional");
    tiny_run(&functional, &["--mode", "functional"]);
    assert!(!functional.join("plots").exists());
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn presets_show_prints_every_key_of_the_preset() {
    let r = pmsim(&["presets", "show", "modern"]);
    assert!(r.status.success(), "{}", stderr(&r));
    let shown: pmsim::Config = toml::from_str(&stdout(&r)).unwrap();
    let mut b = pmsim::ConfigBuilder::new();
    b.preset("modern").unwrap();
    assert_eq!(shown, b.build().unwrap());
    let table: toml::Table = stdout(&r).parse().unwrap();
    assert_eq!(pmsim::keys::flatten_toml(&table).len(), KEYS.len());
    let r = pmsim(&["presets", "show", "future"]);
    assert_eq!(r.status.code(), Some(2));
    assert!(stderr(&r).contains("unknown preset `future`"));
}

/// The report's advice agrees with what `pmsim sensitivity` measures: the
/// resource ranked first is one the bottleneck names. A reduced default run
/// (64x64, 25 k photons) whose gatherer waits on memory while computing.
#[test]
fn the_bottleneck_names_the_resource_sensitivity_ranks_first() {
    let dir = temp_dir("explore-advice");
    let r = pmsim(&[
        "sensitivity",
        "--out",
        dir.to_str().unwrap(),
        "--jobs",
        "2",
        "--set",
        "image.width=64",
        "--set",
        "image.height=64",
        "--set",
        "photons.global=25000",
    ]);
    assert!(r.status.success(), "{}", stderr(&r));
    let rows = csv_rows(&dir.join("sensitivity.csv"));
    let col = |name: &str| rows[0].iter().position(|h| h == name).unwrap();
    let first = &rows[2][col("key")];
    let report: serde_json::Value =
        serde_json::from_slice(&read(dir.join("base").join("report.json"))).unwrap();
    let levers: Vec<&str> = report["bottleneck"]["levers"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert!(
        levers.contains(&first.as_str()),
        "sensitivity ranks {first} first; the report names {levers:?}: {}",
        report["bottleneck"]["summary"]
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `--perfetto` writes a Chrome trace-event timeline: a process per chip, a
/// track per unit with state slices, FIFO and DRAM counters, tile spans that
/// open and close, all within the event budget.
#[test]
fn perfetto_timeline_has_the_expected_tracks() {
    let dir = temp_dir("explore-perfetto");
    let out = dir.join("run");
    let r = pmsim(&with_tiny(&[
        "run",
        "--perfetto",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "chips=2",
    ]));
    assert!(r.status.success(), "{}", stderr(&r));
    let timeline = read_json(out.join("trace.perfetto.json"));
    let events = timeline["traceEvents"].as_array().unwrap();
    let named = |ph: &str, key: &str| -> Vec<String> {
        events
            .iter()
            .filter(|e| e["ph"] == ph && e["name"] == key)
            .map(|e| e["args"]["name"].as_str().unwrap().to_string())
            .collect()
    };
    let processes = named("M", "process_name");
    assert_eq!(processes, vec!["host", "chip 0", "chip 1"]);
    let threads = named("M", "thread_name");
    for unit in [
        "host",
        "controller",
        "ray_caster",
        "photon_gatherer",
        "ray_cache",
        "photon_cache",
        "dram",
    ] {
        assert!(
            threads.iter().any(|t| t == unit),
            "no track {unit}: {threads:?}"
        );
    }
    let states = ["busy", "starved", "blocked", "mem_wait", "idle"];
    let slices: Vec<&serde_json::Value> = events.iter().filter(|e| e["ph"] == "X").collect();
    assert!(!slices.is_empty());
    assert!(
        slices
            .iter()
            .all(|e| states.contains(&e["name"].as_str().unwrap())
                && e["dur"].as_f64().unwrap() > 0.0)
    );
    let counters: Vec<&str> = events
        .iter()
        .filter(|e| e["ph"] == "C")
        .map(|e| e["name"].as_str().unwrap())
        .collect();
    assert!(counters.contains(&"dram GB/s"));
    assert!(counters.contains(&"photon_mem_requests"));
    let spans = |ph: &str| {
        events
            .iter()
            .filter(|e| e["ph"] == ph && e["cat"] == "tile")
            .count()
    };
    assert!(spans("b") > 0);
    assert_eq!(spans("b"), spans("e"), "every tile span is closed");
    // The followed pixel's eye ray goes controller -> ray caster -> controller,
    // its gathers controller -> photon gatherer -> controller.
    let flow = |name: &str| -> Vec<(String, u64)> {
        events
            .iter()
            .filter(|e| e["cat"] == "flow" && e["name"] == name)
            .map(|e| {
                (
                    e["ph"].as_str().unwrap().to_string(),
                    e["tid"].as_u64().unwrap(),
                )
            })
            .collect()
    };
    let phases = |v: Vec<(String, u64)>| -> Vec<(String, u64)> { v.into_iter().take(3).collect() };
    let step = |ph: &str, tid: u64| (ph.to_string(), tid);
    assert_eq!(
        phases(flow("eye ray")),
        vec![step("s", 0), step("t", 1), step("f", 0)]
    );
    assert_eq!(
        phases(flow("importance gather")),
        vec![step("s", 0), step("t", 2), step("f", 0)]
    );
    assert!(
        flow("final-gather ray")
            .iter()
            .any(|(ph, tid)| ph == "t" && *tid == 2)
    );

    // A small event budget truncates the timeline, and it says so.
    let small = dir.join("small");
    let r = pmsim(&with_tiny(&[
        "run",
        "--perfetto",
        "--quiet",
        "--out",
        small.to_str().unwrap(),
        "--set",
        "sim.perfetto_max_events=50",
    ]));
    assert!(r.status.success(), "{}", stderr(&r));
    let events = read_json(small.join("trace.perfetto.json"))["traceEvents"]
        .as_array()
        .unwrap()
        .clone();
    let recorded = events.iter().filter(|e| e["ph"] != "M").count();
    assert_eq!(recorded, 50 + 1, "50 events and the truncation note");
    assert!(
        events.last().unwrap()["name"]
            .as_str()
            .unwrap()
            .contains("truncated")
    );

    // Functional mode has no chip to draw.
    let r = pmsim(&with_tiny(&[
        "run",
        "--perfetto",
        "--mode",
        "functional",
        "--out",
        dir.join("f").to_str().unwrap(),
    ]));
    assert_eq!(r.status.code(), Some(2), "{}", stderr(&r));
    assert!(stderr(&r).contains("--perfetto"));
    std::fs::remove_dir_all(&dir).unwrap();
}
