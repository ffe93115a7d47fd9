//! Ctrl-C (SIGINT) and SIGTERM stop a run or a sweep cleanly: exit code
//! 130, nothing under a final name that looks complete, and a message that
//! says what finished.

use std::path::Path;
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use crate::common::{read_json, temp_dir};

fn spawn(args: &[&str]) -> Child {
    crate::common::pmsim_command(&[])
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Wait (at most a minute) until `path` exists, then send `signal`.
fn signal_when(child: &Child, path: &Path, signal: i32) {
    let started = Instant::now();
    while !path.exists() {
        assert!(started.elapsed() < Duration::from_secs(60), "{path:?}");
        std::thread::sleep(Duration::from_millis(10));
    }
    // SAFETY: kill(2) of our own child.
    unsafe {
        libc::kill(child.id() as libc::pid_t, signal);
    }
}

fn finish(child: Child) -> (Option<i32>, String) {
    let o = child.wait_with_output().unwrap();
    (o.status.code(), String::from_utf8_lossy(&o.stderr).into())
}

#[test]
fn an_interrupted_timing_run_keeps_its_counts_marked_incomplete() {
    let dir = temp_dir("interrupt-timing");
    let out = dir.join("run");
    let child = spawn(&[
        "run",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "image.width=64",
        "--set",
        "image.height=64",
    ]);
    // The trace streams to its temporary name in the run's staging folder
    // (beside --out) once the chip model runs.
    let staged = pmsim::run::folder::staging_dir(&out);
    signal_when(&child, &staged.join(".trace.csv.partial"), libc::SIGINT);
    let (code, stderr) = finish(child);
    assert_eq!(code, Some(130), "{stderr}");
    assert!(stderr.contains("error: interrupted: at cycle"), "{stderr}");
    let report = read_json(out.join("report.json"));
    assert_eq!(report["complete"], false);
    assert!(
        report["stopped"]
            .as_str()
            .unwrap()
            .starts_with("interrupted at cycle"),
        "{}",
        report["stopped"]
    );
    assert_eq!(report["invariants"]["hold"], true);
    for f in ["image.exr", "image.png", "report.md", ".trace.csv.partial"] {
        assert!(!out.join(f).exists(), "{f}");
    }
    assert!(out.join("trace.csv").is_file());
    assert!(!staged.exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn an_interrupted_functional_run_writes_nothing() {
    let dir = temp_dir("interrupt-functional");
    let out = dir.join("run");
    let child = spawn(&[
        "run",
        "--quiet",
        "--mode",
        "functional",
        "--threads",
        "1",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "image.width=256",
        "--set",
        "image.height=256",
    ]);
    signal_when(&child, &out, libc::SIGTERM);
    let (code, stderr) = finish(child);
    assert_eq!(code, Some(130), "{stderr}");
    assert!(stderr.contains("nothing written to"), "{stderr}");
    assert_eq!(std::fs::read_dir(&out).unwrap().count(), 0);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn an_interrupted_sweep_says_what_finished_and_marks_the_rest() {
    let dir = temp_dir("interrupt-sweep");
    let out = dir.join("sweep");
    let child = spawn(&[
        "sweep",
        "--out",
        out.to_str().unwrap(),
        "--jobs",
        "1",
        "--set",
        "image.width=64",
        "--set",
        "image.height=64",
        "--grid",
        "memory.photon_cache_kib=16,64,256",
    ]);
    // Only the sweep gets the signal (as from `kill -INT`): it passes it on.
    let first = out.join("memory.photon_cache_kib=16");
    let staged = pmsim::run::folder::staging_dir(&first);
    signal_when(&child, &staged.join(".trace.csv.partial"), libc::SIGINT);
    let (code, stderr) = finish(child);
    assert_eq!(code, Some(130), "{stderr}");
    assert!(
        stderr.contains("0 of 3 runs finished, 1 stopped or failed, 2 not started"),
        "{stderr}"
    );
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    let statuses: Vec<&str> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap())
        .collect();
    assert_eq!(statuses, ["stopped", "missing", "missing"], "{csv}");
    assert_eq!(read_json(first.join("report.json"))["complete"], false);
    let error = std::fs::read_to_string(first.join("error.txt")).unwrap();
    assert!(
        error.starts_with("exit code 130\ninterrupted: at cycle"),
        "{error}"
    );
    assert!(!first.join("image.exr").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}
