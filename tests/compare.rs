//! `pmsim compare` of two run folders: every number with its ratio, and the
//! keys that differ.

use crate::common::{pmsim, read_json, small_run, stderr, stdout, temp_dir};

#[test]
fn compare_of_a_run_with_itself_is_all_ones_and_of_two_runs_names_the_key() {
    let dir = temp_dir("explore-compare");
    let (a, b) = (dir.join("a"), dir.join("b"));
    small_run(&a, &[]);
    small_run(&b, &["--set", "memory.photon_cache_kib=16"]);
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
