//! `pmsim sweep`: a grid of points run `--jobs` at a time, the jobs it emits
//! for a cluster, a failing point among good ones, `--resume`, and
//! `pmsim collect` of any run folders.

use std::path::Path;
use std::process::Command;
use std::process::Output;

use crate::common::{
    assert_svg, csv_rows, pmsim, pmsim_in, read, repo, stderr, stdout, temp_dir, with_small_traced,
    without_invocation,
};

/// Run a sweep of `grids` (each `KEY=V1,V2`) into `out`.
fn sweep(out: &Path, grids: &[&str], extra: &[&str]) -> Output {
    let mut args = vec!["sweep", "--out", out.to_str().unwrap()];
    for g in grids {
        args.extend(["--grid", g]);
    }
    args.extend(extra);
    pmsim(&with_small_traced(&args))
}

const GRID: [&str; 2] = [
    "memory.photon_cache_kib=16,1024",
    "memory.dram_gbps=6.4,25.6",
];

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
        "latencies.chip0.photon_cache.misses.p99_cycles",
        "latencies.chip0.dram.queue.mean_cycles",
        "latencies.chip0.photon_gatherer.indirect_gathers.p50_cycles",
        "latencies.chip0.controller.final_gather_rays.max_cycles",
        "latencies.host.tiles.p90_cycles",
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
    // Each distribution's figures but its sample count, as its report has them.
    assert!(
        !header
            .iter()
            .any(|h| h.starts_with("latencies.") && h.ends_with(".count"))
    );
    assert_latencies_are_the_reports(&rows, &one);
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

/// Every `latencies.` column of `rows` (a sweep.csv of points in `dir`)
/// holds the point's report's number.
fn assert_latencies_are_the_reports(rows: &[Vec<String>], dir: &Path) {
    let header = &rows[0];
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let latency_columns: Vec<&String> = header
        .iter()
        .filter(|h| h.starts_with("latencies."))
        .collect();
    assert!(latency_columns.len() >= 5 * 12, "{latency_columns:?}");
    for row in &rows[1..] {
        let point = Path::new(&row[col("point")]);
        let report = crate::common::read_json(dir.join(point).join("report.json"));
        for &column in &latency_columns {
            // `latencies.chip0.photon_cache.misses.p99_cycles`, `latencies.host.tiles.p50_cycles`.
            let parts: Vec<&str> = column.split('.').collect();
            let (chip, name, of, figure) = match parts[..] {
                [_, "host", of, figure] => (None, "host", of, figure),
                [_, chip, name, of, figure] => (chip.strip_prefix("chip"), name, of, figure),
                _ => panic!("{column}"),
            };
            let chip = chip.map(|c| serde_json::json!(c.parse::<u64>().unwrap()));
            let element = report["latencies"]
                .as_array()
                .unwrap()
                .iter()
                .find(|l| {
                    l["chip"] == chip.clone().unwrap_or(serde_json::Value::Null)
                        && l["name"] == name
                        && l["of"] == of
                })
                .unwrap_or_else(|| panic!("{column} is not in {}", point.display()));
            assert_eq!(row[col(column)], element[figure].to_string(), "{column}");
        }
    }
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
    // A point whose report an older pmsim wrote (the format before the L2's,
    // DRAMsim3's and the indirect gathers' latencies) runs again.
    let old = out.join("memory.photon_cache_kib=256");
    crate::common::small_run(&old, &["--set", "memory.photon_cache_kib=256"]);
    let mut report = crate::common::read_json(old.join("report.json"));
    report["schema_version"] = serde_json::json!(2);
    report["latencies"]
        .as_array_mut()
        .unwrap()
        .retain(|l| l["name"] != "photon_gatherer");
    std::fs::write(old.join("report.json"), report.to_string()).unwrap();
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
    // The kept point, the rerun one and the old-format one all have their
    // latencies in the table.
    assert_latencies_are_the_reports(&csv_rows(&out.join("sweep.csv")), &out);
    let rerun = crate::common::read_json(old.join("report.json"));
    assert_eq!(rerun["schema_version"], pmsim::run::report::SCHEMA_VERSION);
    // Another base configuration is another hash: every point runs.
    let mut other = vec!["--jobs", "2", "--resume", "--set", "seed=7"];
    other.extend(["--emit-jobs", "jobs.txt"]);
    let r = pmsim_in(
        Some(&dir),
        &with_small_traced(&{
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
    // Collected rows are named by their path: the latencies are theirs too.
    assert_latencies_are_the_reports(&rows, Path::new(""));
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

/// An experiment killed part way goes on with `--resume`: the runs whose
/// report is complete with the same configuration are not run again, and
/// its table is the same as a whole run's.
#[test]
fn a_resumed_experiment_runs_only_what_is_missing() {
    let dir = temp_dir("experiment-resume");
    let out = dir.join("orders");
    let experiment = |extra: &[&str]| {
        let mut args = vec!["experiment", "orders", "--out", out.to_str().unwrap()];
        args.extend([
            "--jobs",
            "2",
            "--set",
            "image.width=8",
            "--set",
            "image.height=8",
        ]);
        args.extend([
            "--set",
            "photons.global=2000",
            "--set",
            "final_gather.rays=8",
        ]);
        args.extend(extra);
        crate::common::pmsim(&args)
    };
    let r = experiment(&[]);
    assert!(r.status.success(), "{}", stderr(&r));
    let table = |md: &str| -> Vec<String> {
        md.lines()
            .filter(|l| l.starts_with('|'))
            .map(str::to_string)
            .collect()
    };
    let whole = table(&std::fs::read_to_string(out.join("results.md")).unwrap());
    let kept = out.join("reorder.order=naive/report.json");
    let before = (
        read(&kept),
        std::fs::metadata(&kept).unwrap().modified().unwrap(),
    );
    // As if killed while the hashed order ran: its folder has no report.
    std::fs::remove_file(out.join("reorder.order=hashed/report.json")).unwrap();
    std::fs::remove_file(out.join("results.md")).unwrap();
    let r = experiment(&["--resume"]);
    assert!(r.status.success(), "{}", stderr(&r));
    let runs = whole.len() - 2; // the table's header and rule
    let said = format!(
        "resuming: {} of {runs} runs are complete with the same configuration; 1 to run",
        runs - 1
    );
    assert!(stdout(&r).contains(&said), "{}", stdout(&r));
    let after = (
        read(&kept),
        std::fs::metadata(&kept).unwrap().modified().unwrap(),
    );
    assert!(before == after, "a complete run ran again");
    assert_eq!(
        table(&std::fs::read_to_string(out.join("results.md")).unwrap()),
        whole
    );
}
