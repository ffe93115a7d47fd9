//! The seed's bandwidth claims, in shape, on small runs of the order-only
//! memory model (`--mode memory`): a 32x32 Cornell box, 25 k global
//! photons (a 0.7 MB photon map) and a 64 KiB photon cache, so the map is
//! about ten times the cache, as a 512x512 frame's map is to a chip's cache.
//! `docs/results.md` holds the full-size experiments.

use pmsim::Config;
use pmsim::config::Order;
use pmsim::memsim::{MemoryRun, simulate_memory};
use pmsim::photon::trace_photon_maps;
use pmsim::scene::{Scene, load_embedded_cornell};

use crate::common::config;

/// The memory-mode workload of these tests: 32x32 pixels, 25 000 global
/// photons, a 64 KiB photon cache.
const MEMORY_32: &[&str] = &[
    "image.width=32",
    "image.height=32",
    "photons.global=25000",
    "memory.photon_cache_kib=64",
];

fn memory_run(scene: &Scene, config: &Config) -> MemoryRun {
    let maps = trace_photon_maps(scene, &config.photons, config.seed);
    simulate_memory(scene, &maps, config, &|_, _| {}).expect("memory mode runs")
}

fn small(order: Order, extra: &[&str]) -> Config {
    let mut sets = MEMORY_32.to_vec();
    let order = format!("reorder.order={}", order.name());
    sets.push(&order);
    sets.extend_from_slice(extra);
    config(&sets)
}

/// [bytes] Photon-map bytes (kd nodes and records) that reached DRAM.
fn photon_dram(r: &MemoryRun) -> u64 {
    r.report.photon_map_dram_bytes()
}

#[test]
fn every_order_issues_the_same_reads_and_the_reorderings_cut_traffic() {
    let scene = load_embedded_cornell().unwrap();
    let runs: Vec<(Order, MemoryRun)> = Order::ALL
        .iter()
        .map(|&o| (o, memory_run(&scene, &small(o, &[]))))
        .collect();
    let bytes = |o: Order| photon_dram(&runs.iter().find(|r| r.0 == o).unwrap().1);
    for (o, r) in &runs {
        eprintln!(
            "{}: {} photon-map bytes from DRAM",
            o.name(),
            photon_dram(r)
        );
        assert_eq!(
            r.report.demand_bytes_by_kind,
            runs[0].1.report.demand_bytes_by_kind,
            "{}: the same queries ask for the same bytes",
            o.name()
        );
        assert_eq!(
            r.pixels,
            runs[0].1.pixels,
            "{}: the order changes no pixel",
            o.name()
        );
    }
    let (naive, tiled, bins, both, hilbert) = (
        bytes(Order::Naive),
        bytes(Order::Tiled),
        bytes(Order::Bins),
        bytes(Order::Both),
        bytes(Order::Hilbert),
    );
    assert!(hilbert <= both && both <= tiled && tiled <= naive);
    assert!(
        naive >= 4 * both,
        "both reorderings cut photon-map traffic {:.2}x, not 4x",
        naive as f64 / both as f64
    );
    assert!(
        both <= bins,
        "hashing on top of direction bins raised traffic: {both} > {bins}"
    );
}

#[test]
fn demand_bytes_are_the_same_in_memory_and_timing_modes() {
    let scene = load_embedded_cornell().unwrap();
    let c = config(&["image.width=8", "image.height=8", "photons.global=5000"]);
    let maps = trace_photon_maps(&scene, &c.photons, c.seed);
    let timing = pmsim::chip::simulate(&scene, &maps, &c, &|_, _| {}).unwrap();
    let memory = simulate_memory(&scene, &maps, &c, &|_, _| {}).unwrap();
    assert_eq!(
        timing.report.demand_bytes_by_kind,
        memory.report.demand_bytes_by_kind
    );
    assert_eq!(
        timing.report.demand_bytes_per_gather,
        memory.report.demand_bytes_per_gather
    );
    assert!(memory.report.demand_bytes_by_kind["kd_node"] > 0);
    assert_eq!(timing.pixels, memory.pixels);
}

#[test]
fn the_irradiance_cache_cuts_indirect_gathers_by_40_percent() {
    // At 32x32 a 16-pixel tile spans so much of the box that only 15% of
    // the gathers are saved; from 64x64 on the claim holds (47% here, 70%
    // at 128x128: docs/results.md, experiment 4).
    let scene = load_embedded_cornell().unwrap();
    let counts = |enabled: &str| {
        let c = config(&["image.width=64", "image.height=64", enabled]);
        crate::common::render_quiet(&scene, &c).work
    };
    let on = counts("irradiance_cache.enabled=true");
    let off = counts("irradiance_cache.enabled=false");
    let saved = 1.0 - on.indirect_gathers as f64 / off.indirect_gathers as f64;
    eprintln!(
        "indirect gathers {} with the cache, {} without: {:.1}% saved",
        on.indirect_gathers,
        off.indirect_gathers,
        100.0 * saved
    );
    assert!(saved >= 0.40, "saved {:.1}%", 100.0 * saved);
    // The image with the cache on is held to the Mitsuba reference.
    crate::validation::check_against_reference("cornell", &[]);
}

#[test]
fn the_chip_refuses_the_orders_it_cannot_issue() {
    for order in Order::ALL {
        let c = config(&[&format!("reorder.order={}", order.name())]);
        let size = pmsim::limits::SceneSize::of(&load_embedded_cornell().unwrap());
        let result = pmsim::chip::check_config(&c, size);
        if order.on_chip() {
            assert!(result.is_ok(), "{}", order.name());
        } else {
            let e = result.unwrap_err().to_string();
            assert!(
                e.contains("reorder.order") && e.contains("--mode memory"),
                "{e}"
            );
        }
    }
}

#[test]
fn an_experiment_is_one_command_with_a_table_and_a_plot() {
    let dir = crate::common::temp_dir("experiment-orders");
    let out = dir.join("orders");
    let status = crate::common::pmsim_command(&[])
        .args(["experiment", "orders", "--out"])
        .arg(&out)
        .args(["--jobs", "2"])
        .args(["--set", "image.width=8", "--set", "image.height=8"])
        .args(["--set", "photons.global=2000"])
        .status()
        .unwrap();
    assert!(status.success());
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    for order in Order::ALL {
        assert!(
            md.contains(&format!("| {} |", order.name())),
            "{}: {md}",
            order.name()
        );
    }
    assert!(md.contains("![orders](orders.svg)"));
    let svg = std::fs::read_to_string(out.join("orders.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("hilbert"));
    // Every point is an ordinary run folder.
    assert!(out.join("reorder.order=naive/report.json").exists());
}

/// The kd tree's storage order moves addresses only: the image and the
/// demand stay, and in Hilbert order the van Emde Boas order, which keeps a
/// root-to-leaf path in few lines, reads less of the map than the heap's
/// level-by-level order (at 512x512: `docs/results.md`, `kd-layout`).
#[test]
fn the_kd_layout_changes_addresses_not_the_image_and_veb_cuts_hilbert_traffic() {
    let scene = load_embedded_cornell().unwrap();
    let run = |order: Order, layout: &str| {
        let key = format!("memory.kd_layout={layout}");
        memory_run(&scene, &small(order, &[&key]))
    };
    let heap = run(Order::Hilbert, "heap");
    for layout in ["depth-first", "veb"] {
        let other = run(Order::Hilbert, layout);
        assert_eq!(other.pixels, heap.pixels, "{layout}");
        assert_eq!(
            other.report.demand_bytes_by_kind, heap.report.demand_bytes_by_kind,
            "{layout}"
        );
        assert!(other.invariants.iter().all(|c| c.failures.is_empty()));
    }
    let veb = run(Order::Hilbert, "veb");
    assert!(
        photon_dram(&veb) < photon_dram(&heap),
        "veb {} >= heap {}",
        photon_dram(&veb),
        photon_dram(&heap)
    );
    // The chip reads the same addresses the layout gives, and its image stays.
    let c = config(&[
        "image.width=8",
        "image.height=8",
        "photons.global=5000",
        "memory.kd_layout=veb",
    ]);
    let maps = trace_photon_maps(&scene, &c.photons, c.seed);
    let timing = pmsim::chip::simulate(&scene, &maps, &c, &|_, _| {}).unwrap();
    let memory = simulate_memory(&scene, &maps, &c, &|_, _| {}).unwrap();
    assert_eq!(timing.pixels, memory.pixels);
}

/// The noise experiment measures against its own converged run, and
/// `--scene` moves an experiment to another scene.
#[test]
fn the_noise_experiment_runs_its_reference_and_takes_a_scene() {
    let dir = crate::common::temp_dir("experiment-noise");
    let out = dir.join("noise");
    let run = |scene: &str| {
        crate::common::run_experiment(
            "sampling-noise",
            &out,
            &[
                &["--scene", scene][..],
                &crate::common::set_args(crate::common::TINY_EXPERIMENT),
            ]
            .concat(),
        )
    };
    let o = run("indirect");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    assert!(md.contains("--scene indirect"), "{md}");
    assert!(md.contains("against the run `reference/`"), "{md}");
    let reference: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("reference/report.json")).unwrap()).unwrap();
    assert_eq!(reference["scene"], "indirect");
    // Noise falls with rays for BRDF sampling: 8 rays are noisier than 128.
    let noise = |rays: &str| -> f64 {
        let row = md
            .lines()
            .find(|l| l.starts_with(&format!("| {rays} | brdf |")))
            .unwrap_or_else(|| panic!("{md}"));
        row.split('|').nth(3).unwrap().trim().parse().unwrap()
    };
    assert!(noise("8") > noise("128"), "{md}");
    let bad = run("no-such-scene");
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("no scene `no-such-scene`"));
    std::fs::remove_dir_all(&dir).unwrap();
}
