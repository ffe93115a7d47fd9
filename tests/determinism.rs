//! The image depends on the inputs and the seed only: not on threads, the
//! reorderings, or (with irradiance caching off) the tile size. Every output
//! file of every mode (image, report, trace, plots) is byte-identical on a
//! repeat, across thread counts and `--jobs`, and between a sweep point and
//! the same run alone.

use pmsim::output::image_digest;
use pmsim::scene::load_embedded_cornell;

use crate::common::{config, pmsim_ok, render_quiet, set_args};

/// The functional frame of the thread-count tests: 32x24 pixels, 20 000
/// global photons, 16 final-gather rays.
const FRAME_32: &[&str] = &[
    "image.width=32",
    "image.height=24",
    "photons.global=20000",
    "final_gather.rays=16",
];

fn digest(sets: &[&str], threads: usize) -> String {
    let scene = load_embedded_cornell().unwrap();
    let mut all = FRAME_32.to_vec();
    all.extend_from_slice(sets);
    let c = config(&all);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    image_digest(&pool.install(|| render_quiet(&scene, &c)).pixels)
}

#[test]
fn same_image_whatever_the_thread_count() {
    assert_eq!(digest(&[], 1), digest(&[], 2));
    assert_eq!(digest(&[], 1), digest(&[], 5));
}

#[test]
fn reorderings_change_the_order_of_work_not_the_image() {
    let reference = digest(&["reorder.direction_bins=1", "reorder.hash_queues=1"], 2);
    for sets in [
        &["reorder.direction_bins=64", "reorder.hash_queues=1"][..],
        &[
            "reorder.direction_bins=1",
            "reorder.hash_queues=256",
            "reorder.queue_depth=4",
        ],
        &[
            "reorder.direction_bins=7",
            "reorder.hash_queues=13",
            "reorder.queue_depth=1000",
        ],
    ] {
        assert_eq!(digest(sets, 2), reference, "{sets:?}");
    }
}

#[test]
fn without_irradiance_caching_the_tile_size_does_not_matter() {
    let off = "irradiance_cache.enabled=false";
    assert_eq!(
        digest(&[off, "tile.size=8"], 2),
        digest(&[off, "tile.size=13"], 2)
    );
}

#[test]
fn the_seed_changes_the_image() {
    assert_ne!(digest(&["seed=1"], 2), digest(&["seed=2"], 2));
}

/// Every file under `dir`, relative, sorted.
fn files(dir: &std::path::Path) -> Vec<String> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).unwrap();
                out.push(rel.to_str().unwrap().to_string());
            }
        }
    }
    out.sort();
    out
}

/// Two run folders hold the same files with the same bytes, but for how
/// each was asked for (the provenance's command line).
fn assert_same_run(a: &std::path::Path, b: &std::path::Path, what: &str) {
    let names = files(a);
    assert_eq!(names, files(b), "{what}: different files");
    assert!(names.contains(&"report.json".to_string()), "{names:?}");
    for f in &names {
        assert!(
            crate::common::without_invocation(a, f) == crate::common::without_invocation(b, f),
            "{what}: {f} differs"
        );
    }
}

/// A 16x16 run with a trace row every 2000 cycles.
const TINY_SETS: &[&str] = &[
    "image.width=16",
    "image.height=16",
    "photons.global=3000",
    "sim.trace_interval_cycles=2000",
];

#[test]
fn every_mode_writes_the_same_bytes_on_a_repeat_and_on_more_threads() {
    let dir = crate::common::temp_dir("determinism-modes");
    for mode in ["functional", "memory", "timing"] {
        let run = |name: &str, threads: &str| {
            let out = dir.join(format!("{mode}-{name}"));
            let mut args = vec!["run", "--quiet", "--mode", mode, "--threads", threads];
            let out_s = out.to_str().unwrap().to_string();
            args.extend(["--out", &out_s]);
            args.extend(set_args(TINY_SETS));
            pmsim_ok(&args);
            out
        };
        let one = run("one", "1");
        let two = run("two", "2");
        let again = run("again", "2");
        assert_same_run(&one, &two, &format!("{mode}, 1 and 2 threads"));
        assert_same_run(&two, &again, &format!("{mode}, repeated"));
        if mode == "timing" {
            // Three workers compute indirect gathers ahead, out of order.
            let four = run("four", "4");
            assert_same_run(&one, &four, "timing, 1 and 4 threads");
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_sweep_point_is_the_same_run_alone() {
    let dir = crate::common::temp_dir("determinism-sweep-point");
    let sweep = dir.join("sweep");
    let mut args = vec!["sweep", "--out", sweep.to_str().unwrap(), "--jobs", "2"];
    args.extend(set_args(TINY_SETS));
    args.extend(["--grid", "memory.photon_cache_kib=4,64"]);
    pmsim_ok(&args);
    let alone = dir.join("alone");
    let mut args = vec!["run", "--quiet", "--out", alone.to_str().unwrap()];
    args.extend(set_args(TINY_SETS));
    args.extend(["--set", "memory.photon_cache_kib=4"]);
    pmsim_ok(&args);
    assert_same_run(
        &sweep.join("memory.photon_cache_kib=4"),
        &alone,
        "a sweep point and the run alone",
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn an_experiment_writes_the_same_table_and_plot_whatever_the_jobs() {
    let dir = crate::common::temp_dir("determinism-experiment");
    let mut outs = Vec::new();
    for jobs in ["1", "2"] {
        let out = dir.join(format!("jobs{jobs}"));
        let out_s = out.to_str().unwrap().to_string();
        let mut args = vec!["experiment", "cache", "--out", &out_s, "--jobs", jobs];
        args.extend(set_args(TINY_SETS));
        pmsim_ok(&args);
        outs.push(out);
    }
    for f in ["results.md", "cache.svg"] {
        let read = |d: &std::path::Path| std::fs::read_to_string(d.join(f)).unwrap();
        // The command line in results.md names the folder, which differs.
        let a = read(&outs[0]).replace("jobs1", "JOBS");
        let b = read(&outs[1]).replace("jobs2", "JOBS");
        assert!(a == b, "{f} depends on --jobs");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
