//! Hostile but valid configurations: each finishes with the functional
//! image and its invariants holding, or stops with a deadlock error naming
//! units and FIFOs, within a bounded host time.

use std::time::{Duration, Instant};

use pmsim::chip::{Limits, simulate_limited};
use pmsim::invariants::{Invariants, Status};
use pmsim::output::image_digest;
use pmsim::photon::trace_photon_maps;
use pmsim::scene;

use crate::chip::small;
use crate::common::render_quiet;

/// One line of 1 KiB in each cache.
const ONE_LINE: [&str; 4] = [
    "memory.line_bytes=1024",
    "memory.ways=1",
    "memory.ray_cache_kib=1",
    "memory.photon_cache_kib=1",
];

const DEPTH_ONE: [&str; 4] = [
    "fifos.depth=1",
    "fifos.tile_queue=1",
    "reorder.hash_queues=1",
    "reorder.queue_depth=1",
];

/// [seconds] Host time each configuration may take.
const BOUND: u64 = 60;

pub fn hostile() -> Vec<(&'static str, Vec<&'static str>)> {
    let all: Vec<&str> = DEPTH_ONE
        .iter()
        .chain(&ONE_LINE)
        .copied()
        .chain([
            "ray_caster.pipelines=1",
            "ray_caster.rays_per_pipeline=1",
            "gatherer.engines=1",
            "gatherer.gathers_per_engine=1",
            "memory.dram_gbps=0.5",
            "memory.dram_queue=1",
            "memory.mshrs=1",
            "memory.cache_ports=1",
            "controller.tiles_in_flight=1",
            "fifos.link_bytes_per_cycle=1",
            "tile.size=1",
        ])
        .collect();
    #[allow(unused_mut)]
    let mut cases = vec![
        ("FIFO depth 1 everywhere", DEPTH_ONE.to_vec()),
        (
            "one ray pipeline of one ray",
            vec!["ray_caster.pipelines=1", "ray_caster.rays_per_pipeline=1"],
        ),
        (
            "one kNN engine of one gather",
            vec!["gatherer.engines=1", "gatherer.gathers_per_engine=1"],
        ),
        ("caches of one line", ONE_LINE.to_vec()),
        (
            "one line, one MSHR, one port, and an L2 of one line",
            ONE_LINE
                .iter()
                .copied()
                .chain(["memory.mshrs=1", "memory.cache_ports=1", "memory.l2_kib=1"])
                .collect(),
        ),
        (
            "DRAM at a trickle (0.05 GB/s)",
            vec!["memory.dram_gbps=0.05"],
        ),
        ("the smallest DRAM queue", vec!["memory.dram_queue=1"]),
        ("64 chips on a 16x16 image", vec!["chips=64", "tile.size=2"]),
        ("tiles of one pixel", vec!["tile.size=1"]),
        (
            "one tile in flight, one in the host's queue",
            vec!["controller.tiles_in_flight=1", "fifos.tile_queue=1"],
        ),
        ("links one byte wide", vec!["fifos.link_bytes_per_cycle=1"]),
        ("all of them at once", all.clone()),
    ];
    #[cfg(feature = "dramsim3")]
    cases.extend([
        (
            "DRAMsim3 with a DRAM queue of 1",
            vec!["memory.dram_model=dramsim3", "memory.dram_queue=1"],
        ),
        (
            "DRAMsim3 under all of them at once",
            all.into_iter()
                .filter(|s| !s.starts_with("memory.dram_gbps"))
                .chain(["memory.dram_model=dramsim3"])
                .collect(),
        ),
    ]);
    cases
}

#[test]
fn hostile_configurations_finish_with_the_functional_image() {
    let cornell = scene::load_embedded_cornell().unwrap();
    for (what, sets) in hostile() {
        let config = small(&sets);
        let started = Instant::now();
        let maps = trace_photon_maps(&cornell, &config.photons, config.seed);
        let limits = Limits {
            max_cycles: None,
            timeout: Some(Duration::from_secs(BOUND)),
            threads: None,
        };
        let result = simulate_limited(
            &cornell,
            &maps,
            &config,
            &|_, _| {},
            &mut std::io::sink(),
            None,
            limits,
        );
        let seconds = started.elapsed().as_secs_f64();
        let sim = match result {
            Ok(sim) => sim,
            Err(e @ pmsim::Error::Deadlock { .. }) => {
                // Allowed by the issue, but none is known: say which.
                let msg = e.to_string();
                assert!(
                    msg.contains("units waiting: chip") && msg.contains("full FIFOs:"),
                    "{what}: {msg}"
                );
                panic!("{what}: deadlocked ({msg}); document it or close it");
            }
            Err(e) => panic!("{what}: {e}"),
        };
        assert!(
            sim.stopped.is_none(),
            "{what}: not done in {BOUND} s ({} cycles)",
            sim.cycles
        );
        let functional = render_quiet(&cornell, &config);
        assert_eq!(
            image_digest(&sim.pixels),
            image_digest(&functional.pixels),
            "{what}: the image differs"
        );
        let tiles = pmsim::render::functional::tiles(16, 16, config.tile.size).len();
        let invariants = Invariants::of_run(&sim.pixel_writes, tiles, true, sim.invariants);
        for c in &invariants.checks {
            assert_eq!(c.status, Status::Holds, "{what}: {c:?}");
        }
        println!("{what}: {} cycles in {seconds:.1} s", sim.cycles);
    }
}

/// With DRAMsim3 as the DRAM (its latency varies with rows, banks and
/// refresh, so the checks take a bound from its part's timings), a run at
/// the tightest deadlock window the checks accept reports no deadlock, and
/// its cycles and trace stay within their estimate: DRAM-bound chips of
/// both parts, long and short lines, one queue slot, a fast clock.
#[cfg(feature = "dramsim3")]
#[test]
fn dramsim3_runs_stay_within_the_deadlock_window_and_the_trace_estimate() {
    use pmsim::limits::{SceneSize, quiet_stretch, trace_estimate};

    let tiny_caches = ["memory.ray_cache_kib=1", "memory.photon_cache_kib=1"];
    let cases: &[(&str, &[&str])] = &[
        ("era2007", &[]),
        ("modern", &[]),
        ("era2007", &tiny_caches),
        ("modern", &tiny_caches),
        (
            "era2007",
            &["memory.line_bytes=4096", "memory.photon_cache_kib=16"],
        ),
        ("modern", &["memory.line_bytes=16", "memory.dram_queue=1"]),
        (
            "era2007",
            &["chip.clock_ghz=8", "memory.photon_cache_kib=1"],
        ),
        ("era2007", &["memory.l2_kib=4", "memory.photon_cache_kib=1"]),
    ];
    let cornell = scene::load_embedded_cornell().unwrap();
    let size = SceneSize::of(&cornell);
    for &(preset, extra) in cases {
        let mut b = pmsim::ConfigBuilder::new();
        b.preset(preset).unwrap();
        let dramsim = [
            "memory.dram_model=dramsim3",
            "sim.trace_interval_cycles=1000",
            "sim.max_trace_mib=1048576",
        ];
        for s in crate::common::SMALL.iter().chain(extra).chain(&dramsim) {
            b.set(s).unwrap_or_else(|e| panic!("{s}: {e}"));
        }
        let mut config = b.build().unwrap();
        config.sim.deadlock_cycles = 2 * quiet_stretch(&config).0 + 1;
        let what = format!("{preset} {extra:?}");
        pmsim::chip::check_config(&config, size).unwrap_or_else(|e| panic!("{what}: {e}"));
        let estimate = trace_estimate(&config, size);
        let maps = trace_photon_maps(&cornell, &config.photons, config.seed);
        let mut sink = crate::trace_estimate::CountingSink::default();
        let sim = pmsim::chip::simulate_to(&cornell, &maps, &config, &|_, _| {}, &mut sink, None)
            .unwrap_or_else(|e| panic!("{what} (window {}): {e}", config.sim.deadlock_cycles));
        // What the fixed DRAM's latency and bus would have estimated.
        let mut fixed = config.clone();
        fixed.memory.dram_model = pmsim::config::chip::DramModel::Fixed;
        println!(
            "{what}: window {} (fixed DRAM {}), {} cycles of {} estimated ({:.2}x; \
             with the fixed DRAM's timing {:.2}x)",
            config.sim.deadlock_cycles,
            2 * quiet_stretch(&fixed).0 + 1,
            sim.cycles,
            estimate.cycles,
            estimate.cycles as f64 / sim.cycles as f64,
            trace_estimate(&fixed, size).cycles as f64 / sim.cycles as f64
        );
        assert!(
            sim.cycles <= estimate.cycles && sink.0 <= estimate.bytes,
            "{what}: {} cycles and {} trace bytes, estimated {} and {} ({:?})",
            sim.cycles,
            sink.0,
            estimate.cycles,
            estimate.bytes,
            estimate.parts
        );
    }
}
