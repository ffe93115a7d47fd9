//! The papers' experiments, like for like (issue 16), in shape, on small
//! memory-mode runs: one reorder-storage budget, the photon record layouts,
//! the sequential irradiance cache and generative direction binning.
//! `docs/results.md` holds the full-size experiments.

use pmsim::Config;
use pmsim::memsim::{MemoryRun, simulate_memory};
use pmsim::photon::trace_photon_maps;
use pmsim::scene::{Scene, load_embedded_cornell};

use crate::common::config;

fn memory_run(scene: &Scene, config: &Config) -> MemoryRun {
    let maps = trace_photon_maps(scene, &config.photons, config.seed);
    simulate_memory(scene, &maps, config, &|_, _| {}).expect("memory mode runs")
}

/// A 16x16 box without the irradiance cache (every hit point casts 16
/// rays, 5,000 photons), with `extra`.
fn small_box(extra: &[&str]) -> Config {
    let mut sets = vec![
        "image.width=16",
        "image.height=16",
        "photons.global=5000",
        "final_gather.rays=16",
        "irradiance_cache.enabled=false",
    ];
    sets.extend_from_slice(extra);
    config(&sets)
}

/// [bytes] Photon-map bytes (kd nodes and records), asked for and from DRAM.
fn photon_bytes(r: &MemoryRun) -> (u64, u64) {
    let d = &r.report.demand_bytes_by_kind;
    (
        d["kd_node"] + d["photon_record"],
        r.report.photon_map_dram_bytes(),
    )
}

/// The 2005 configuration (no irradiance cache, about 1 MB of reorder
/// storage for both reorderings together) on a 48x48 box whose 0.7 MB
/// photon map is eleven times the 64 KiB photon cache: both reorderings
/// cut photon-map traffic at least 6x under the raw demand (the papers:
/// about 8x at 512x512; pmsim measured 9.9x here with regenerated bins,
/// whose queues get the whole budget as bin-first ones' do, and 6.7x with
/// `reorder.binning = sort`, whose bins take half of it).
#[test]
fn without_the_irradiance_cache_both_reorderings_cut_traffic_6x_under_raw() {
    let scene = load_embedded_cornell().unwrap();
    let c = config(&[
        "image.width=48",
        "image.height=48",
        "photons.global=25000",
        "memory.photon_cache_kib=64",
        "irradiance_cache.enabled=false",
        "reorder.storage_kib=1024",
        "reorder.order=both",
    ]);
    let (raw, dram) = photon_bytes(&memory_run(&scene, &c));
    let reduction = raw as f64 / dram as f64;
    assert!(reduction >= 6.0, "{reduction:.2}x under raw, not 6x");
}

/// A tight budget bounds both buffers in memory mode (peaks within their
/// parts, the parts within the budget), changes the order but not the
/// image, and the same budget bounds the chip's binned rays and hashed
/// queues, whose peaks together stay within it (sorted bins: regenerated
/// ones hold no rays, see `generative_binning_*`).
#[test]
fn the_reorder_storage_budget_bounds_the_bins_and_the_queues_in_every_mode() {
    let scene = load_embedded_cornell().unwrap();
    let with = |extra: &[&str]| {
        // Sorted bins hold a tile's rays in the tile memory too.
        let mut sets = vec!["reorder.binning=sort", "controller.tile_memory_kib=1280"];
        sets.extend_from_slice(extra);
        small_box(&sets)
    };
    let unbounded = memory_run(&scene, &with(&[]));
    let budget = 16 * 1024;
    let tight_config = with(&["reorder.storage_kib=16"]);
    let tight = memory_run(&scene, &tight_config);
    assert_eq!(tight.pixels, unbounded.pixels, "the budget moves no pixel");
    let s = &tight.report.reorder_storage;
    assert_eq!(s.budget_bytes, Some(budget));
    let (bins, queues) = (
        s.binned_rays.capacity_bytes.expect("bounded bins"),
        s.hash_queues.capacity_bytes.expect("bounded queues"),
    );
    assert!(bins + queues <= budget, "{bins} + {queues} > {budget}");
    assert!(s.binned_rays.peak_bytes > 0 && s.binned_rays.peak_bytes <= bins);
    assert!(s.hash_queues.peak_bytes > 0 && s.hash_queues.peak_bytes <= queues);
    assert!(s.binned_rays.mean_bytes <= s.binned_rays.peak_bytes as f64);
    // Unbounded, the bins hold a whole tile's rays: 16x16 points x 16 rays.
    let u = &unbounded.report.reorder_storage;
    assert_eq!(u.binned_rays.capacity_bytes, None);
    assert!(u.binned_rays.peak_bytes > s.binned_rays.peak_bytes);
    assert!(u.binned_rays.peak_bytes <= 256 * 16 * 16);

    // The chip: two tiles in flight share the bins' part.
    let chip = with(&["reorder.storage_kib=16", "tile.size=8"]);
    let sim = crate::chip::simulate_quiet(&scene, &chip).expect("the chip runs");
    let peak = |unit: &str, buffer: &str| {
        sim.report
            .storage
            .iter()
            .filter(|u| u.unit == unit)
            .flat_map(|u| u.buffers.iter())
            .filter(|b| b.name == buffer)
            .map(|b| b.peak_bytes)
            .max()
            .expect("the buffer is reported")
    };
    let (rays, hashed) = (
        peak("controller", "binned_rays"),
        peak("photon_gatherer", "hash_queues"),
    );
    assert!(rays > 0 && hashed > 0);
    assert!(rays + hashed <= budget, "{rays} + {hashed} > {budget}");
}

#[test]
fn a_reorder_budget_below_its_minimum_is_refused_naming_the_minimum() {
    let build = |sets: &[&str]| {
        let mut b = pmsim::ConfigBuilder::new();
        for s in sets {
            b.set(s).unwrap();
        }
        b.build().map_err(|e| e.to_string())
    };
    // Sorted bins: 16 bins x 2 tiles x 16 bytes = 512 bytes is the bins'
    // half, the queues' 4 KiB the other half.
    let sort = "reorder.binning=sort";
    let e = build(&[sort, "reorder.storage_kib=7"]).expect_err("7 KiB is below the minimum");
    assert!(e.contains("reorder.storage_kib"), "{e}");
    assert!(e.contains("minimum of 8 KiB"), "{e}");
    assert!(e.contains("ray per direction bin"), "{e}");
    build(&[sort, "reorder.storage_kib=8"]).expect("8 KiB is the minimum");
    // Regenerated bins (the default) hold no rays: the queues get it all.
    let e = build(&["reorder.storage_kib=3"]).expect_err("below 4");
    assert!(e.contains("minimum of 4 KiB"), "{e}");
    assert!(!e.contains("ray per direction bin"), "{e}");
    build(&["reorder.storage_kib=4"]).expect("4 KiB is the minimum");
    // Only the hashed queues: 64 queues x 64 bytes = 4 KiB.
    let e = build(&["reorder.order=hashed", "reorder.storage_kib=3"]).expect_err("below 4");
    assert!(e.contains("minimum of 4 KiB"), "{e}");
    build(&["reorder.order=hashed", "reorder.storage_kib=4"]).expect("4 KiB is the minimum");
}

/// Jensen's 20-byte photon against the split 16 + 12 bytes: every node
/// visit reads 20 bytes instead of 16 and every returned photon 4 instead
/// of 12 (the visits and returns are the same), the addresses move, and
/// the image is the same. The chip refuses it.
#[test]
fn the_photon_layout_changes_bytes_not_the_image() {
    let scene = load_embedded_cornell().unwrap();
    let run = |layout: &str| {
        memory_run(
            &scene,
            &config(&[
                "image.width=16",
                "image.height=16",
                "photons.global=5000",
                "final_gather.rays=16",
                &format!("memory.photon_layout={layout}"),
            ]),
        )
    };
    let (split, jensen) = (run("split"), run("jensen20"));
    assert_eq!(split.pixels, jensen.pixels, "the layout moves no pixel");
    assert_eq!(split.work, jensen.work);
    let kind = |r: &MemoryRun, k: &str| r.report.demand_bytes_by_kind[k];
    let visits = kind(&split, "kd_node") / 16;
    let returned = kind(&split, "photon_record") / 12;
    assert!(visits > 0 && returned > 0);
    assert_eq!(kind(&jensen, "kd_node"), visits * 20);
    assert_eq!(kind(&jensen, "photon_record"), returned * 4);
    assert_ne!(
        split.report.photon_map_dram_bytes(),
        jensen.report.photon_map_dram_bytes(),
        "other addresses, other misses"
    );
    let c = config(&["memory.photon_layout=jensen20"]);
    let e = pmsim::chip::check_config(
        &c,
        pmsim::limits::SceneSize::of(&pmsim::scene::load_embedded_cornell().unwrap()),
    )
    .expect_err("the chip refuses jensen20");
    assert!(e.to_string().contains("memory.photon_layout"), "{e}");
}

/// Ward's sequential cache over the whole image makes no more records than
/// the seed's per-tile cache (its records reach across tiles), renders the
/// same image in memory mode as in the functional renderer, and the chip
/// refuses it.
#[test]
fn the_sequential_cache_makes_no_more_records_than_the_per_tile_one() {
    let scene = load_embedded_cornell().unwrap();
    let with = |kind: &str| {
        config(&[
            "image.width=32",
            "image.height=32",
            "tile.size=8",
            "photons.global=5000",
            "final_gather.rays=16",
            &format!("irradiance_cache.kind={kind}"),
        ])
    };
    let (tile, seq) = (with("per-tile"), with("sequential"));
    let (per_tile, sequential) = (memory_run(&scene, &tile), memory_run(&scene, &seq));
    let records = |r: &MemoryRun| r.work.irradiance_records;
    assert!(records(&sequential) > 0);
    assert!(
        records(&sequential) <= records(&per_tile),
        "{} > {}",
        records(&sequential),
        records(&per_tile)
    );
    assert_eq!(
        sequential.work.hit_points,
        sequential.work.irradiance_records + sequential.work.interpolated_points
    );
    let functional = crate::common::render_quiet(&scene, &seq);
    assert_eq!(functional.pixels, sequential.pixels);
    assert_eq!(functional.work, sequential.work);
    assert!(sequential.pixels.iter().all(|c| c.is_finite()));
    let e = pmsim::chip::check_config(
        &seq,
        pmsim::limits::SceneSize::of(&pmsim::scene::load_embedded_cornell().unwrap()),
    )
    .expect_err("the chip refuses it");
    assert!(e.to_string().contains("irradiance_cache.kind"), "{e}");
}

/// The chip experiment runs at a tiny size, names the size it ran (not
/// its spec's 512x512) and gives each row's SRAM and its area at the
/// preset's density: per chip, the caches and the units' memories, the
/// same whatever the chip count.
#[test]
fn the_chip_experiment_gives_frames_per_second_and_sram_area() {
    let dir = crate::common::temp_dir("experiment-chip-512");
    let out = dir.join("chip-512");
    let status = crate::common::pmsim_command(&[])
        .args(["experiment", "chip-512", "--out"])
        .arg(&out)
        .args([
            "--jobs",
            "2",
            "--set",
            "image.width=16",
            "--set",
            "image.height=16",
        ])
        .args([
            "--set",
            "photons.global=2000",
            "--set",
            "final_gather.rays=8",
        ])
        .status()
        .unwrap();
    assert!(status.success());
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    assert!(md.contains("Image size run: 16x16."), "{md}");
    assert!(md.contains("SRAM area per chip (mm²)"), "{md}");
    let rows: Vec<Vec<&str>> = md
        .lines()
        .filter(|l| l.starts_with("| 1 |") || l.starts_with("| 16 |"))
        .map(|l| l.split(" | ").collect())
        .collect();
    assert_eq!(rows.len(), 4, "{md}");
    for r in &rows {
        let area: f64 = r[7].trim_end_matches(" |").parse().unwrap();
        // era2007 (90 nm, 1.0 µm² cells): its caches, 128 KiB of tile
        // memory, the hashed queues and the contexts, about 370 KiB here:
        // some 4.6 mm².
        assert!(area > 3.0 && area < 10.0, "{area}");
        let fps: f64 = r[3].parse().unwrap();
        assert!(fps > 0.0);
    }
}

/// Tiles at depth discontinuities (`docs/results.md`, 8): from 4- to
/// 16-pixel tiles both reorderings cut photon-map traffic on the box and
/// on the forest, but less on the forest, whose neighbouring pixels see
/// trunks and leaves at different depths; and the forest's rays miss the
/// ray cache where the box's almost never do (at 32x32: 1.97x against
/// 1.52x; ray cache 99.99% against 97.7%).
#[test]
fn tiles_cut_photon_traffic_less_on_the_forest_than_on_the_box() {
    let run = |scene: &Scene, tile: &str| {
        let tile = format!("tile.size={tile}");
        let r = memory_run(
            scene,
            &config(&[
                "image.width=32",
                "image.height=32",
                "photons.global=5000",
                "photons.caustic=0",
                "final_gather.rays=16",
                "memory.photon_cache_kib=16",
                &tile,
            ]),
        );
        let ray_hits = r
            .report
            .caches
            .iter()
            .find(|c| c.name == "ray_cache")
            .expect("a ray cache")
            .hit_rate;
        (photon_bytes(&r).1, ray_hits)
    };
    let reduction = |scene: &Scene| {
        let ((small, ray_hits), (large, _)) = (run(scene, "4"), run(scene, "16"));
        assert!(large < small, "16-pixel tiles {large} >= 4-pixel {small}");
        (small as f64 / large as f64, ray_hits)
    };
    let (forest, forest_rays) = reduction(&crate::common::committed_scene("forest"));
    let (cornell, cornell_rays) = reduction(&load_embedded_cornell().unwrap());
    assert!(
        cornell > 1.2 * forest,
        "box {cornell:.2}x against forest {forest:.2}x"
    );
    assert!(
        forest_rays < cornell_rays - 0.01,
        "{forest_rays} {cornell_rays}"
    );
}

/// The importance experiment runs on `skylight` by default, every series
/// with its settings, and matches each point's noise with the rays BRDF
/// sampling needs: a second table with a row for every other point.
#[test]
fn the_importance_experiment_gives_the_rays_for_equal_noise() {
    let dir = crate::common::temp_dir("experiment-importance");
    let out = dir.join("importance");
    let o = crate::common::run_experiment(
        "importance",
        &out,
        &crate::common::set_args(crate::common::TINY_EXPERIMENT),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    assert!(md.contains("scene `skylight`"), "{md}");
    // The reference is rendered in functional mode, with the finest table.
    let reference = std::fs::read_to_string(out.join("reference/config.toml")).unwrap();
    assert!(reference.contains("importance_k = 1024"), "{reference}");
    let report = std::fs::read_to_string(out.join("reference/report.json")).unwrap();
    assert!(report.contains("\"mode\": \"functional\""), "{report}");
    let k1024 = out.join(
        "final_gather.rays=8__sampling=photon__gather.importance_k=1024__\
         importance.table_theta=8__importance.table_phi=16__importance.floor=0.02/report.json",
    );
    assert!(k1024.exists(), "{}", k1024.display());
    let (_, table) = md
        .split_once("| rays saved |")
        .unwrap_or_else(|| panic!("no equal-noise table: {md}"));
    let rows: Vec<&str> = table
        .lines()
        .filter(|l| l.starts_with("| sampling="))
        .collect();
    // Six series besides BRDF's, five ray counts each.
    assert_eq!(rows.len(), 30, "{md}");
    assert!(rows.iter().all(|r| !r.contains("sampling=brdf |")), "{md}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Regenerated direction bins (`reorder.binning = regenerate`) against
/// the sort, unbounded: the same rays in the
/// same order, so the same image and the same photon-map traffic, byte
/// for byte; the bins hold nothing (the sort holds a whole tile), and a
/// budget goes to the hashed queues whole.
#[test]
fn generative_binning_gives_the_sorted_image_with_nothing_in_the_bins() {
    let scene = load_embedded_cornell().unwrap();
    let with = |extra: &[&str]| {
        let mut sets = vec!["reorder.binning=regenerate"];
        sets.extend_from_slice(extra);
        small_box(&sets)
    };
    let regenerated = memory_run(&scene, &with(&[]));
    let sorted = memory_run(&scene, &with(&["reorder.binning=sort"]));
    assert_eq!(regenerated.pixels, sorted.pixels);
    assert_eq!(photon_bytes(&regenerated), photon_bytes(&sorted));
    let (r, s) = (
        &regenerated.report.reorder_storage,
        &sorted.report.reorder_storage,
    );
    assert_eq!(r.binned_rays.capacity_bytes, Some(0));
    assert_eq!(r.binned_rays.peak_bytes, 0);
    // Sorted, one tile's 256 points x 16 rays wait at the peak (fewer:
    // a few directions fall below the surface and are dropped).
    assert!(
        s.binned_rays.peak_bytes > 200 * 16 * 16,
        "{}",
        s.binned_rays.peak_bytes
    );
    // 16 KiB: sorted, half to the bins; regenerated, all to the queues.
    let budget = with(&["reorder.storage_kib=16"]);
    assert_eq!(budget.reorder.hash_budget_bytes(), 16 * 1024);
    assert_eq!(budget.reorder.depth(), 4);
    let bounded = memory_run(&scene, &budget);
    assert_eq!(bounded.pixels, sorted.pixels, "the budget moves no pixel");
    assert_eq!(bounded.report.reorder_storage.binned_rays.peak_bytes, 0);
}

/// The chip with regenerated bins renders the functional image, holds no
/// ray in its bins, and holds each record's pdf (32 cells of 4 bytes)
/// from the decision to the tile's last draw instead; the sorted chip's
/// bins hold the tile's rays. Regenerating costs the controller's
/// datapath: more busy cycles than sorting, for the same image.
#[test]
fn generative_binning_on_the_chip_holds_pdfs_not_rays() {
    let scene = load_embedded_cornell().unwrap();
    let run = |extra: &[&str]| {
        let mut sets = vec!["tile.size=8"];
        sets.extend_from_slice(extra);
        let c = small_box(&sets);
        let sim = crate::chip::simulate_quiet(&scene, &c).expect("the chip runs");
        let peak = |buffer: &str| {
            sim.report
                .storage
                .iter()
                .filter(|u| u.unit == "controller")
                .flat_map(|u| u.buffers.iter())
                .find(|b| b.name == buffer)
                .map(|b| b.peak_bytes)
                .expect("the buffer is reported")
        };
        let (rays, records) = (peak("binned_rays"), peak("tile_records"));
        let controller = sim
            .report
            .units
            .iter()
            .find(|u| u.name == "controller")
            .and_then(|u| u.pipeline_utilization)
            .expect("the controller's datapath is reported");
        (
            sim.pixels.clone(),
            rays,
            records,
            controller * sim.cycles as f64,
        )
    };
    let (regenerated, rays_r, records_r, busy_r) = run(&["reorder.binning=regenerate"]);
    let (sorted, rays_s, records_s, busy_s) =
        run(&["reorder.binning=sort", "controller.tile_memory_kib=1280"]);
    assert_eq!(regenerated, sorted, "the same rays in the same order");
    assert_eq!(rays_r, 0, "regenerated bins hold no ray");
    assert!(
        rays_s > 50 * 16 * 16,
        "a sorted 8x8 tile's rays wait: {rays_s}"
    );
    // Both hold the pdfs of a tile's 64 records while they draw (and the
    // hit records); regenerated, they replace the sorted rays.
    assert!(records_r >= 64 * 32 * 4, "{records_r}");
    assert!(
        records_r < records_s + rays_s,
        "{records_r} vs {records_s} + {rays_s}"
    );
    // 16 bins: each direction drawn 16 times instead of once.
    assert!(busy_r > 4.0 * busy_s, "{busy_r} vs {busy_s} busy cycles");
}

/// Bin-first binning (`reorder.binning = bin-first`, the default) on a
/// tile's records drawn on their own: pass `b` sends only rays whose cell
/// lies in bin `b`, the passes come in bin order, every sample is drawn
/// exactly once (those that cannot contribute are dropped, not drawn
/// again), and every ray sent is a distinct sample. The same records and
/// the same draws give the same rays again.
#[test]
fn bin_first_draws_every_ray_once_in_the_pass_of_its_bin() {
    use pmsim::render::final_gather::{BinFirstPasses, RecordDraws};
    use pmsim::render::functional::eye_sample;
    use pmsim::render::gathers::importance_gather;
    use pmsim::render::importance::{BinFirstCells, DirectionSampler};

    let scene = load_embedded_cornell().unwrap();
    let c = config(&[
        "image.width=32",
        "image.height=32",
        "final_gather.rays=24",
        "reorder.direction_bins=7",
    ]);
    assert_eq!(c.reorder.binning, pmsim::config::Binning::BinFirst);
    let maps = trace_photon_maps(&scene, &c.photons, c.seed);
    let resolved = pmsim::render::functional::Resolved::new(&scene, &c);
    let mut records = Vec::new();
    let mut cells = Vec::new();
    for pixel in (0..1024).step_by(37) {
        let h = eye_sample(&scene, &c, pixel, 0, &mut pmsim::memory::NoObserver).state;
        let Some(at) = h.point else { continue };
        let g = importance_gather(
            &maps.global,
            &at,
            c.gather.importance_k as usize,
            resolved.max_radius,
            resolved.ravg_range,
            (c.importance.table_theta, c.importance.table_phi),
            &mut pmsim::photon::KnnScratch::default(),
            &mut pmsim::memory::NoObserver,
        );
        let sampler = DirectionSampler::new(
            &at,
            &g.table,
            c.sampling,
            &c.importance,
            c.final_gather.rays,
        );
        cells.push(BinFirstCells::new(&sampler, 7));
        records.push(RecordDraws::new(&c, records.len() as u32, &h, &g.table));
    }
    assert!(records.len() >= 20, "{} records", records.len());
    let n = records.len();
    let draw_all_into = |records: Vec<RecordDraws>, bins: u32| {
        let mut passes = BinFirstPasses::new(&c, records, bins);
        let mut sent = Vec::new();
        loop {
            match passes.next_ray(&scene) {
                (Some(ray), draws) => {
                    // The pass stays on until it has no ray left.
                    assert!(draws.bin_first >= 1, "a draw a ray sent, and the dropped");
                    sent.push((passes.pass(), ray));
                }
                (None, draws) => {
                    assert_eq!(draws.bin_first, 0);
                    break;
                }
            }
        }
        (sent, passes.drawn)
    };
    let draw_all = |records: Vec<RecordDraws>| draw_all_into(records, 7);
    let (sent, drawn) = draw_all(records.clone());
    // Every sample of every record drawn once, none again.
    assert_eq!(drawn.bin_first, n as u64 * 24);
    assert_eq!(drawn.brdf + drawn.table, 0);
    // A step for each cell's run of samples (32 cells) and a look at each
    // record in each of the 7 passes.
    assert_eq!(drawn.walk_steps, n as u64 * (32 + 7));
    let mut seen = std::collections::HashSet::new();
    let mut last_pass = 0;
    for (pass, ray) in &sent {
        assert!(*pass >= last_pass, "the passes go in bin order");
        last_pass = *pass;
        assert!(seen.insert((ray.point, ray.sample)), "a sample sent twice");
        let bin = cells[ray.point as usize].bin_of(ray.direction, 7);
        assert_eq!(bin, *pass, "ray {} of record {}", ray.sample, ray.point);
    }
    // Almost every draw contributes (a few fall below the geometric normal).
    assert!(
        sent.len() as u64 * 100 >= drawn.bin_first * 95,
        "{}",
        sent.len()
    );
    assert!(last_pass > 0, "the rays spread over several bins");
    // Other bins send the same rays, in another order.
    let mut other: Vec<_> = draw_all_into(records.clone(), 3)
        .0
        .into_iter()
        .map(|(_, r)| r)
        .collect();
    let mut same = sent.iter().map(|(_, r)| *r).collect::<Vec<_>>();
    let order = |v: &mut Vec<pmsim::render::final_gather::FinalGatherRay>| {
        v.sort_by_key(|r| (r.point, r.sample));
        v.iter()
            .map(|r| {
                (
                    r.point,
                    r.sample,
                    r.direction.to_array(),
                    r.weight.to_array(),
                )
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(order(&mut other), order(&mut same));
    let (again, _) = draw_all(records);
    let key = |s: &[(u32, pmsim::render::final_gather::FinalGatherRay)]| {
        s.iter()
            .map(|(p, r)| (*p, r.point, r.sample, r.direction.to_array()))
            .collect::<Vec<_>>()
    };
    assert_eq!(key(&sent), key(&again));
}

/// Bin-first bins hold no ray in any mode: the budget goes to the hashed
/// queues whole (the same minimum as regenerated bins), the bins' peak is
/// 0 in memory mode and on the chip, and the chip's tile records hold each
/// record's cells (32 of a 4-byte cdf, listed by bin with a 1-byte cell
/// index and a 1-byte bin, and a 3-byte cursor: 195 bytes) from the
/// decision to the tile's last draw, within the worst case the tile memory
/// is sized for.
#[test]
fn bin_first_bins_hold_no_rays_and_the_budget_goes_to_the_queues() {
    let scene = load_embedded_cornell().unwrap();
    let budget = small_box(&["reorder.storage_kib=16"]);
    assert_eq!(budget.reorder.binning, pmsim::config::Binning::BinFirst);
    assert_eq!(budget.reorder.hash_budget_bytes(), 16 * 1024);
    assert_eq!(budget.reorder.bin_budget_bytes(), None);
    assert_eq!(budget.reorder.min_storage_kib(2), 4);
    let unbounded = memory_run(&scene, &small_box(&[]));
    let bounded = memory_run(&scene, &budget);
    assert_eq!(
        bounded.pixels, unbounded.pixels,
        "the budget moves no pixel"
    );
    for r in [&bounded, &unbounded] {
        let s = &r.report.reorder_storage;
        assert_eq!(s.binned_rays.capacity_bytes, Some(0));
        assert_eq!(s.binned_rays.peak_bytes, 0);
    }
    assert!(bounded.report.reorder_storage.hash_queues.peak_bytes <= 16 * 1024);

    let chip = small_box(&["reorder.storage_kib=16", "tile.size=8"]);
    let per_record = pmsim::chip::units::controller::record_draw_bytes(&chip);
    assert_eq!(per_record, 32 * (4 + 1 + 1) + 1 + 2);
    let sim = crate::chip::simulate_quiet(&scene, &chip).expect("the chip runs");
    let peak = |unit: &str, buffer: &str| {
        sim.report
            .storage
            .iter()
            .filter(|u| u.unit == unit)
            .flat_map(|u| u.buffers.iter())
            .find(|b| b.name == buffer)
            .map(|b| b.peak_bytes)
            .expect("the buffer is reported")
    };
    assert_eq!(peak("controller", "binned_rays"), 0);
    let hashed = peak("photon_gatherer", "hash_queues");
    assert!(hashed > 0 && hashed <= 16 * 1024, "{hashed}");
    // 8x8 records without the cache: every hit point is a record.
    let records = peak("controller", "tile_records");
    let worst = pmsim::chip::units::controller::tile_record_bytes(&chip)
        * chip.controller.tiles_in_flight as u64;
    assert!(records >= 64 * per_record && records <= worst, "{records}");
    assert_eq!(
        sim.pixels,
        render_pixels(&scene, &chip),
        "the functional image"
    );
}

fn render_pixels(scene: &Scene, c: &Config) -> Vec<pmsim::math::Color> {
    crate::common::render_quiet(scene, c).pixels
}

/// Bin-first bins (the default, so every test of `validation.rs` holds
/// them to the Mitsuba references) against regenerated ones on `cornell`
/// and `glossy` (the tabulated BRDF share matters most on a glossy
/// surface), at the validation tests' 64x64 and 8 samples: regenerated
/// bins hold the bounds too, and the two images differ only by their
/// random streams and densities, measured 0.0031 (cornell) and 0.0053
/// (glossy) of 8x8-block error and at most 0.12% in a channel's mean,
/// held to 0.01 and 0.2%.
#[test]
fn bin_first_holds_the_validation_bounds_near_the_regenerated_image() {
    for scene_name in ["cornell", "glossy"] {
        crate::validation::check_against_reference(scene_name, &["reorder.binning=regenerate"]);
        let scene = crate::common::committed_scene(scene_name);
        let at = |binning: &str| {
            let c = config(&[
                "image.width=64",
                "image.height=64",
                "eye.samples_per_pixel=8",
                binning,
            ]);
            crate::common::render_quiet(&scene, &c).pixels
        };
        let (bin_first, regenerated) = (
            at("reorder.binning=bin-first"),
            at("reorder.binning=regenerate"),
        );
        assert_ne!(bin_first, regenerated, "other streams, another image");
        let apart = pmsim::image_error::compare(64, 64, &bin_first, &regenerated, 8);
        eprintln!("{scene_name}: bin-first against regenerated {apart:?}");
        assert!(apart.block_relative_l1 < 0.01, "{scene_name}: {apart:?}");
        assert!(
            apart.mean_relative_error.iter().all(|&e| e < 0.002),
            "{scene_name}: {apart:?}"
        );
    }
}
