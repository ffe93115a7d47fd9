//! Every run checks its invariants and records them in `report.json`; a
//! broken one is an error with exit code 8 and leaves no image.

use std::path::Path;
use std::process::Output;

use crate::common::{SIXTEEN, pmsim_command, set_args, temp_dir};

fn run(out: &Path, extra: &[&str], fault: Option<&str>) -> Output {
    let mut c = pmsim_command(&["run", "--quiet", "--out", out.to_str().unwrap()]);
    c.args(set_args(SIXTEEN)).args(extra);
    match fault {
        Some(f) => c.env("PMSIM_INJECT_FAULT", f),
        None => c.env_remove("PMSIM_INJECT_FAULT"),
    };
    c.output().unwrap()
}

fn report(out: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap()
}

/// `(name, of)` of every check, and whether all held.
fn checks(r: &serde_json::Value) -> (Vec<(String, String)>, bool) {
    let inv = &r["invariants"];
    let list = inv["checks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            assert_eq!(c["status"], "holds", "{c}");
            (
                c["name"].as_str().unwrap().to_string(),
                c["of"].as_str().unwrap_or("").to_string(),
            )
        })
        .collect();
    (list, inv["hold"].as_bool().unwrap())
}

#[test]
fn every_mode_records_its_invariants_and_they_hold() {
    let dir = temp_dir("invariants-modes");
    let timing = [
        "--set",
        "chips=2",
        "--set",
        "memory.l2_kib=64",
        "--set",
        "tile.size=8",
    ];
    for (mode, extra, want) in [
        // Each mode's own checks, and the pixels written once and finite.
        ("functional", &[][..], 2),
        ("memory", &["--set", "memory.l2_kib=64"][..], 7),
        // Per chip: FIFOs, six memory channels, three caches twice; then
        // the frame buffer and the unit states.
        ("timing", &timing[..], 2 + 2 * (1 + 6 + 3 * 2) + 2),
    ] {
        let out = dir.join(mode);
        let mut args = vec!["--mode", mode];
        args.extend(extra);
        let o = run(&out, &args, None);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let r = report(&out);
        assert_eq!(r["complete"], true);
        let (list, hold) = checks(&r);
        assert!(hold);
        assert_eq!(list.len(), want, "{mode}: {list:?}");
        assert_eq!(list[0].0, "pixels_written_once");
        if mode == "timing" {
            for name in [
                "fifos_conserve_messages",
                "memory_requests_answered_once",
                "cache_lookups",
                "cache_bytes_below",
                "frame_buffer_written_once",
                "unit_states_cover_every_cycle",
            ] {
                assert!(list.iter().any(|c| c.0 == name), "{name}");
            }
            let pixels = &r["invariants"]["checks"][0]["counts"];
            assert_eq!(pixels["written_once"], 256);
            assert_eq!(pixels["tiles"], 4);
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_broken_invariant_exits_8_and_leaves_no_image() {
    let dir = temp_dir("invariants-fault");
    for mode in ["functional", "memory", "timing"] {
        let out = dir.join(mode);
        // An earlier good run's image must not survive the broken one.
        assert!(run(&out, &["--mode", mode], None).status.success());
        assert!(out.join("image.exr").is_file());
        let o = run(&out, &["--mode", mode], Some("pixel"));
        assert_eq!(o.status.code(), Some(8), "{mode}");
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(
            stderr.contains(
                "invariants failed: pixels_written_once: 1 pixels written more than once"
            ),
            "{stderr}"
        );
        let r = report(&out);
        assert_eq!(r["complete"], false);
        assert_eq!(r["invariants"]["hold"], false);
        assert_eq!(r["invariants"]["checks"][0]["status"], "fails");
        assert_eq!(
            r["invariants"]["checks"][0]["counts"]["written_more_than_once"],
            1
        );
        for f in ["image.exr", "image.png", "report.md"] {
            assert!(!out.join(f).exists(), "{mode}: {f} left");
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_stopped_run_skips_the_checks_of_a_finished_one() {
    let dir = temp_dir("invariants-stopped");
    let out = dir.join("run");
    let o = run(&out, &["--max-cycles", "5000"], None);
    assert_eq!(o.status.code(), Some(7));
    let r = report(&out);
    let statuses: Vec<(&str, &str)> = r["invariants"]["checks"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| (c["name"].as_str().unwrap(), c["status"].as_str().unwrap()))
        .collect();
    for (name, status) in &statuses {
        let always = [
            "fifos_conserve_messages",
            "cache_lookups",
            "unit_states_cover_every_cycle",
        ];
        let want = if always.contains(name) {
            "holds"
        } else {
            "skipped"
        };
        assert_eq!(*status, want, "{name}");
    }
    assert_eq!(r["invariants"]["hold"], true);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn in_a_sweep_a_broken_invariant_is_a_failed_point() {
    let dir = temp_dir("invariants-sweep");
    let out = dir.join("sweep");
    let o = pmsim_command(&["sweep", "--out", out.to_str().unwrap(), "--jobs", "1"])
        .args(set_args(SIXTEEN))
        .args(["--grid", "memory.photon_cache_kib=16"])
        .env("PMSIM_INJECT_FAULT", "pixel")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(6));
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    let row = csv.lines().nth(1).unwrap();
    assert!(row.starts_with("16,failed,"), "{csv}");
    assert!(
        row.contains("exit code 8 invariants failed: pixels_written_once"),
        "{row}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
