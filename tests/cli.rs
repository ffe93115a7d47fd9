//! The `pmsim` binary: outputs, exit codes, and no half-written files.

use crate::common::{SMALL, pmsim, pmsim_command, stderr, stdout, temp_dir, write_scene};

/// The files a timing run writes.
const TIMING_OUTPUTS: [&str; 6] = [
    "image.exr",
    "image.png",
    "report.json",
    "report.md",
    "trace.csv",
    "config.toml",
];

#[test]
fn run_writes_every_output() {
    let out = temp_dir("cli-run");
    let o = out.to_str().unwrap();
    let r = pmsim(&[
        "run",
        "--mode",
        "functional",
        "--out",
        o,
        "--quiet",
        "--set",
        "image.width=24",
        "--set",
        "image.height=16",
        "--set",
        "photons.global=5000",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(r.stdout.is_empty(), "--quiet prints nothing");
    for f in ["image.exr", "image.png", "report.json", "config.toml"] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let (w, h, _) = pmsim::output::read_exr(&out.join("image.exr")).unwrap();
    assert_eq!((w, h), (24, 16));
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["work"]["eye_rays"], 24 * 16);
    let config: pmsim::Config =
        toml::from_str(&std::fs::read_to_string(out.join("config.toml")).unwrap()).unwrap();
    assert_eq!(config.photons.global, 5000);
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn config_errors_exit_2_and_name_the_key() {
    for (set, key) in [
        ("gather.k=0", "gather.k"),
        ("image.width=0", "image.width"),
        (
            "irradiance_cache.tolerance=nan",
            "irradiance_cache.tolerance",
        ),
        ("reorder.hash_queus=4", "reorder.hash_queus"),
    ] {
        let out = temp_dir("cli-config");
        let r = pmsim(&["run", "--out", out.to_str().unwrap(), "--set", set]);
        assert_eq!(r.status.code(), Some(2), "{set}");
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(err.contains(key), "{set}: {err}");
        assert!(!out.join("image.exr").exists());
        std::fs::remove_dir_all(&out).unwrap();
    }
}

#[test]
fn scene_errors_exit_3_and_leave_no_output() {
    let dir = temp_dir("cli-scene");
    let toml = write_scene(
        &dir,
        "mtllib scene.mtl\nv 0 0 0\nf 1 2 3\n",
        Some("newmtl a\nKe 1 1 1\n"),
    );
    let out = dir.join("out");
    let r = pmsim(&[
        "run",
        "--scene",
        toml.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(3));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("scene.obj:3:"), "{err}");
    assert!(
        !out.exists(),
        "no output folder for a run that failed before rendering"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn compare_reports_metrics() {
    let reference = crate::common::repo().join("scenes/cornell/reference_64.exr");
    let r = pmsim(&[
        "compare",
        reference.to_str().unwrap(),
        reference.to_str().unwrap(),
    ]);
    assert!(r.status.success());
    let c: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    assert_eq!(c["block_relative_l1"], 0.0);
}

#[test]
fn outputs_are_byte_identical_whatever_the_thread_count() {
    let runs: Vec<_> = ["1", "2"]
        .iter()
        .map(|threads| {
            let out = temp_dir(&format!("cli-threads-{threads}"));
            let mut args = vec!["run", "--out", out.to_str().unwrap(), "--quiet"];
            args.extend([
                "--threads",
                threads,
                "--set",
                "sim.trace_interval_cycles=500",
            ]);
            for s in SMALL {
                args.extend(["--set", s]);
            }
            let r = pmsim(&args);
            assert!(r.status.success());
            out
        })
        .collect();
    // The provenance's command line names --threads and --out; the rest must agree.
    for f in TIMING_OUTPUTS {
        let a = crate::common::without_invocation(&runs[0], f);
        let b = crate::common::without_invocation(&runs[1], f);
        assert!(a == b, "{f} differs between 1 and 2 threads");
    }
    for out in runs {
        std::fs::remove_dir_all(out).unwrap();
    }
}

#[test]
fn the_embedded_scene_needs_no_files() {
    let dir = temp_dir("cli-anywhere");
    let r = pmsim_command(&[])
        .current_dir(&dir)
        .args([
            "run",
            "--quiet",
            "--set",
            "image.width=8",
            "--set",
            "image.height=8",
        ])
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(dir.join("out/image.exr").is_file());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn timing_run_is_the_default_and_writes_trace_and_reports() {
    let out = temp_dir("cli-timing");
    let o = out.to_str().unwrap();
    let mut args = vec!["run", "--out", o, "--quiet", "--preset", "modern"];
    for s in SMALL {
        args.extend(["--set", s]);
    }
    args.extend([
        "--set",
        "sim.trace_interval_cycles=1000",
        "--set",
        "chips=2",
    ]);
    let r = pmsim(&args);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    for f in TIMING_OUTPUTS {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["mode"], "timing");
    assert_eq!(report["clock_ghz"], 1.5);
    assert_eq!(report["chips"], 2);
    let cycles = report["cycles"].as_u64().unwrap();
    let ms = report["frame_time_ms"].as_f64().unwrap();
    assert!((ms - cycles as f64 / 1.5e6).abs() < 1e-9);
    for key in ["units", "fifos", "caches"] {
        assert!(!report[key].as_array().unwrap().is_empty(), "{key}");
    }
    for key in [
        "bytes_read",
        "bytes_written",
        "peak_gbps",
        "achieved_gbps",
        "bytes_by_kind",
    ] {
        assert!(!report["dram"][key].is_null(), "dram.{key}");
    }
    assert_eq!(report["dram"]["peak_gbps"], 512.0);
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(md.contains("**Bottleneck:** chip "), "{md}");
    // Every interval has one row per component; the cycle column ends at the run's end.
    let trace = std::fs::read_to_string(out.join("trace.csv")).unwrap();
    let mut lines = trace.lines();
    assert_eq!(
        lines.next().unwrap(),
        pmsim::chip::observers::trace::COLUMNS.join(",")
    );
    let last = lines.last().unwrap();
    assert!(last.starts_with(&format!("{cycles},1,")), "{last}");
    let config: pmsim::Config =
        toml::from_str(&std::fs::read_to_string(out.join("config.toml")).unwrap()).unwrap();
    assert_eq!(config.chips, 2);
    assert_eq!(config.memory.dram_gbps, 256.0);
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn presets_are_listed_and_unknown_ones_refused() {
    let r = pmsim(&["presets"]);
    let listed = String::from_utf8_lossy(&r.stdout);
    assert!(
        listed.contains("era2007") && listed.contains("modern"),
        "{listed}"
    );
    let out = temp_dir("cli-preset");
    let r = pmsim(&["run", "--out", out.to_str().unwrap(), "--preset", "future"]);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("unknown preset `future`"));
    for (set, key) in [
        ("memory.dram_gbps=0", "memory.dram_gbps"),
        ("memory.dram_gbps=nan", "memory.dram_gbps"),
        ("fifos.depth=0", "fifos.depth"),
        ("chips=0", "chips"),
        ("memory.line_bytes=48", "memory.line_bytes"),
        ("controller.tile_memory_kib=1", "controller.tile_memory_kib"),
    ] {
        let r = pmsim(&["run", "--out", out.to_str().unwrap(), "--set", set]);
        assert_eq!(r.status.code(), Some(2), "{set}");
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(err.contains(key), "{set}: {err}");
        assert!(
            std::fs::read_dir(&out).unwrap().next().is_none(),
            "{set}: wrote output"
        );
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
