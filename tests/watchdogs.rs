//! `--max-cycles` and `--timeout`: a stopped run says so with its own exit
//! code and a report marked incomplete; in a sweep it is a row of its own.

use crate::common::{SIXTEEN, pmsim, set_args, temp_dir};

#[test]
fn max_cycles_stops_the_run_with_a_report_marked_incomplete() {
    let dir = temp_dir("max-cycles");
    let out = dir.join("run");
    let mut args = vec!["run", "--quiet", "--max-cycles", "5000", "--out"];
    let out_s = out.to_str().unwrap();
    args.push(out_s);
    args.extend(set_args(SIXTEEN));
    let o = pmsim(&args);
    assert_eq!(o.status.code(), Some(7));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("stopped at cycle 5000: --max-cycles 5000 reached"),
        "{stderr}"
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["complete"], false);
    assert_eq!(report["cycles"], 5000);
    assert_eq!(report["stopped"], "--max-cycles 5000 reached at cycle 5000");
    assert!(out.join("trace.csv").exists());
    assert!(!out.join("image.exr").exists() && !out.join("image.png").exists());

    // The same run without the watchdog is complete.
    let full = dir.join("full");
    let mut args = vec!["run", "--quiet", "--out", full.to_str().unwrap()];
    args.extend(set_args(SIXTEEN));
    assert!(pmsim(&args).status.success());
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(full.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["complete"], true);
    assert!(report["cycles"].as_u64().unwrap() > 5000);
}

#[test]
fn a_stopped_point_of_a_sweep_is_a_row_and_the_others_go_on() {
    let dir = temp_dir("sweep-stopped");
    let out = dir.join("sweep");
    // Both points finish; then one is run again under a watchdog into its
    // folder, leaving what the runner leaves for a stopped point.
    let mut args = vec![
        "sweep",
        "--grid",
        "memory.photon_cache_kib=64,128",
        "--out",
        out.to_str().unwrap(),
        "--jobs",
        "1",
    ];
    args.extend(set_args(SIXTEEN));
    let o = pmsim(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // Stop one point by hand as a watchdog would, then collect.
    let point = out.join("memory.photon_cache_kib=64");
    let mut run = vec![
        "run",
        "--quiet",
        "--max-cycles",
        "1000",
        "--threads",
        "1",
        "--set",
        "memory.photon_cache_kib=64",
        "--out",
        point.to_str().unwrap(),
    ];
    run.extend(set_args(SIXTEEN));
    let o = pmsim(&run);
    assert_eq!(o.status.code(), Some(7));
    std::fs::write(
        point.join("error.txt"),
        format!("exit code 7\n{}", String::from_utf8_lossy(&o.stderr)),
    )
    .unwrap();
    let o = pmsim(&["sweep", "--collect", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(6));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("2 points: 1 ok, 0 failed, 1 stopped, 0 missing"),
        "{stdout}"
    );
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    assert!(csv.lines().any(|l| l.starts_with("64,stopped,")), "{csv}");
    assert!(csv.lines().any(|l| l.starts_with("128,ok,")), "{csv}");
}
