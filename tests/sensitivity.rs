//! `pmsim sensitivity`: the ranking of the resources, a refused change, and
//! its agreement with the bottleneck a report names.

use crate::common::{csv_rows, pmsim, read, stderr, temp_dir, with_small_traced};

#[test]
fn sensitivity_ranks_the_resources_and_reports_a_refused_change() {
    let dir = temp_dir("explore-sensitivity");
    // Tiles of 8x8 hit points with 16 rays each need 32 KiB of tile memory
    // (docs/architecture.md): enough for the 2 tiles in flight; 4 get twice
    // the memory with them. 1024 gathers per engine are the most allowed,
    // so doubling them is refused.
    let r = pmsim(&with_small_traced(&[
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

/// Runs `pmsim sensitivity` on a reduced default frame (64x64, 25 k
/// photons) with `sets`, and asserts that the resource it ranks first is
/// one the base run's bottleneck names; returns that bottleneck.
fn advice_agrees_with_sensitivity(name: &str, sets: &[&str]) -> serde_json::Value {
    let dir = temp_dir(name);
    let mut args = vec![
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
    ];
    for set in sets {
        args.extend(["--set", set]);
    }
    let r = pmsim(&args);
    assert!(r.status.success(), "{}", stderr(&r));
    let rows = csv_rows(&dir.join("sensitivity.csv"));
    let col = |name: &str| rows[0].iter().position(|h| h == name).unwrap();
    let first = &rows[2][col("key")];
    let report: serde_json::Value =
        serde_json::from_slice(&read(dir.join("base").join("report.json"))).unwrap();
    let bottleneck = report["bottleneck"].clone();
    let levers: Vec<&str> = bottleneck["levers"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert!(
        levers.contains(&first.as_str()),
        "sensitivity ranks {first} first; the report names {levers:?}: {}",
        bottleneck["summary"]
    );
    std::fs::remove_dir_all(&dir).unwrap();
    bottleneck
}

/// The report's advice agrees with what `pmsim sensitivity` measures with
/// regenerated bins (`reorder.binning = regenerate`, the default before
/// bin-first): the photon gatherer works most, but it starves behind the
/// controller's passes (its misses are cheap), and a second tile's
/// overlap, `controller.tiles_in_flight`, ranks first; the rule names the
/// controller and that key. (Bin first, the default, the controller draws
/// each ray once and the gatherer is compute-bound, as with sorted bins
/// below.)
#[test]
fn the_bottleneck_names_the_resource_sensitivity_ranks_first() {
    let b = advice_agrees_with_sensitivity("explore-advice", &["reorder.binning=regenerate"]);
    assert_eq!(b["unit"], "controller", "{}", b["summary"]);
}

/// With sorted bins the controller draws each ray once, and the photon
/// gatherer, its pipelines 93% used, is compute-bound: `gatherer.engines`
/// ranks first and the rule's compute branch names it.
#[test]
fn the_bottleneck_under_sorted_bins_names_the_resource_sensitivity_ranks_first() {
    let b = advice_agrees_with_sensitivity(
        "explore-advice-sort",
        // Sorted bins hold a tile's rays: 1150 KiB for two 16x16 tiles.
        &["reorder.binning=sort", "controller.tile_memory_kib=1280"],
    );
    assert_eq!(
        (&b["unit"], &b["kind"]),
        (
            &serde_json::json!("photon_gatherer"),
            &serde_json::json!("compute")
        ),
        "{}",
        b["summary"]
    );
}
