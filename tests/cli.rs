//! The `pmsim` binary: outputs, exit codes, and no half-written files.

use std::process::Command;

use crate::common::{temp_dir, write_scene};

fn pmsim(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_pmsim"))
        .args(args)
        .output()
        .expect("pmsim runs")
}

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
            let r = pmsim(&[
                "run",
                "--out",
                out.to_str().unwrap(),
                "--quiet",
                "--threads",
                threads,
                "--set",
                "image.width=32",
                "--set",
                "image.height=32",
                "--set",
                "photons.global=10000",
            ]);
            assert!(r.status.success());
            out
        })
        .collect();
    for f in ["image.exr", "image.png", "report.json", "config.toml"] {
        let a = std::fs::read(runs[0].join(f)).unwrap();
        let b = std::fs::read(runs[1].join(f)).unwrap();
        assert!(a == b, "{f} differs between 1 and 2 threads");
    }
    for out in runs {
        std::fs::remove_dir_all(out).unwrap();
    }
}

#[test]
fn the_embedded_scene_needs_no_files() {
    let dir = temp_dir("cli-anywhere");
    let r = Command::new(env!("CARGO_BIN_EXE_pmsim"))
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
