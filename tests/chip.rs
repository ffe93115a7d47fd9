//! The chip model: image identity with the functional renderer, deadlock
//! detection, conservation of requests, and the physics of the timing.

use pmsim::chip::{Simulation, simulate};
use pmsim::output::image_digest;
use pmsim::photon::trace_photon_maps;
use pmsim::scene::{self, Scene};
use pmsim::{Config, Error};

use crate::common::{SMALL, committed_scene, config, render_quiet};

pub fn small(extra: &[&str]) -> Config {
    let sets: Vec<&str> = SMALL.iter().chain(extra).copied().collect();
    config(&sets)
}

pub fn simulate_quiet(scene: &Scene, config: &Config) -> Result<Simulation, Error> {
    let maps = trace_photon_maps(scene, &config.photons, config.seed);
    simulate(scene, &maps, config, &|_, _| {})
}

fn cornell() -> Scene {
    scene::load_embedded_cornell().unwrap()
}

#[test]
fn image_is_the_functional_image_under_any_timing() {
    let cornell = cornell();
    let caustics = committed_scene("caustics");
    let cases: &[(&Scene, &[&str])] = &[
        (&cornell, &[]),
        (&cornell, &["fifos.depth=1", "fifos.tile_queue=1"]),
        (
            &cornell,
            &[
                "fifos.link_bytes_per_cycle=3",
                "gatherer.arbitration=priority",
            ],
        ),
        (
            &cornell,
            &[
                "memory.photon_cache_kib=1",
                "memory.ray_cache_kib=1",
                "memory.mshrs=1",
            ],
        ),
        (&cornell, &["chips=3", "controller.tiles_in_flight=1"]),
        (
            &cornell,
            &["reorder.direction_bins=1", "reorder.hash_queues=1"],
        ),
        (
            &cornell,
            &["reorder.hash_queues=256", "reorder.queue_depth=1"],
        ),
        (
            &cornell,
            &[
                "ray_caster.pipelines=1",
                "ray_caster.rays_per_pipeline=1",
                "gatherer.engines=1",
                "gatherer.gathers_per_engine=1",
            ],
        ),
        (
            &cornell,
            &["eye.samples_per_pixel=2", "sampling=cis-product"],
        ),
        // The three binnings (bin-first is the default).
        (&cornell, &["sampling=brdf", "reorder.direction_bins=5"]),
        (&cornell, &["reorder.binning=regenerate"]),
        (
            &cornell,
            &["reorder.binning=sort", "controller.tile_memory_kib=4096"],
        ),
        (
            &cornell,
            &["irradiance_cache.enabled=false", "memory.dram_gbps=1"],
        ),
        (&caustics, &["chips=2"]),
        (
            &cornell,
            &[
                "memory.l2_kib=16",
                "memory.arbitration=priority",
                "memory.dram_queue=1",
            ],
        ),
        (
            &caustics,
            &["chips=2", "memory.l2_kib=64", "memory.dram_queue=2"],
        ),
        // Tiles resolve at once and write slowly: several write at the same time.
        (
            &cornell,
            &[
                "controller.tiles_in_flight=4",
                "controller.tile_memory_kib=4096",
                "controller.resolve_cycles_per_point=0",
                "controller.decide_cycles_per_comparison=0",
                "memory.dram_latency_ns=2000",
                "sim.deadlock_cycles=100000",
                "tile.size=4",
            ],
        ),
    ];
    for (scene, extra) in cases {
        let c = small(extra);
        let functional = render_quiet(scene, &c);
        let timed = simulate_quiet(scene, &c).unwrap();
        assert_eq!(
            image_digest(&timed.pixels),
            image_digest(&functional.pixels),
            "{} {extra:?}",
            scene.name
        );
        assert_eq!(timed.work, functional.work, "{} {extra:?}", scene.name);
    }
}

#[test]
fn modern_preset_gives_the_same_image() {
    let scene = cornell();
    let mut b = pmsim::ConfigBuilder::new();
    b.preset("modern").unwrap();
    for s in SMALL {
        b.set(s).unwrap();
    }
    let c = b.build().unwrap();
    assert_eq!(c.chip.clock_ghz, 1.5);
    let functional = render_quiet(&scene, &c);
    let timed = simulate_quiet(&scene, &c).unwrap();
    assert_eq!(
        image_digest(&timed.pixels),
        image_digest(&functional.pixels)
    );
}

/// The one known way to deadlock the chip is an injected fault (no setting
/// can): a controller that stops reading its inputs while a send is
/// blocked. The detector stops it quickly, names the units, the full FIFOs
/// and the cause, exits 5 and writes nothing.
#[test]
fn a_controller_that_stops_reading_when_blocked_deadlocks_and_is_named() {
    let out = crate::common::temp_dir("chip-deadlock");
    let mut args = vec!["run", "--quiet", "--out", out.to_str().unwrap()];
    let tight = [
        "fifos.depth=1",
        "reorder.hash_queues=1",
        "reorder.queue_depth=1",
    ];
    for s in SMALL
        .iter()
        .chain(&tight)
        .chain(&["sim.deadlock_cycles=2000"])
    {
        args.extend(["--set", s]);
    }
    let t = std::time::Instant::now();
    let o = crate::common::pmsim_command(&[])
        .args(&args)
        .env("PMSIM_INJECT_FAULT", "stalling-controller")
        .output()
        .unwrap();
    assert!(t.elapsed().as_secs() < 30, "reported quickly");
    let msg = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(5), "{msg}");
    assert!(msg.contains("deadlock at cycle"), "{msg}");
    assert!(msg.contains("nothing moved for 2000 cycles"), "{msg}");
    assert!(msg.contains("chip0.controller (blocked,"), "{msg}");
    assert!(msg.contains("full FIFOs: chip0."), "{msg}");
    assert!(
        msg.contains("cause: the injected fault stalling-controller"),
        "{msg}"
    );
    assert!(
        std::fs::read_dir(&out).unwrap().next().is_none(),
        "wrote output"
    );
    std::fs::remove_dir_all(&out).unwrap();
    // The same chip with a controller that keeps reading finishes.
    assert!(simulate_quiet(&cornell(), &small(&tight)).is_ok());
}

fn fifo_pushes(sim: &Simulation, chip: u32, name: &str) -> u64 {
    sim.report
        .fifos
        .iter()
        .find(|f| f.chip == chip && f.name == name)
        .unwrap_or_else(|| panic!("no FIFO {name}"))
        .pushes
}

#[test]
fn every_request_is_answered_exactly_once() {
    for extra in [&[][..], &["chips=2", "fifos.depth=2"][..]] {
        let c = small(extra);
        let sim = simulate_quiet(&cornell(), &c).unwrap();
        let w = &sim.work;
        for chip in 0..c.chips {
            let p = |name: &str| fifo_pushes(&sim, chip, name);
            assert_eq!(p("eye_requests"), p("eye_hits"));
            assert_eq!(
                p("caustic_gathers") + p("importance_gathers"),
                p("gather_results")
            );
            assert_eq!(
                p("final_gather_rays"),
                p("secondary_hits") + p("final_gather_misses")
            );
            assert_eq!(p("secondary_hits"), p("indirect_results"));
            assert_eq!(p("ray_mem_requests"), p("ray_mem_responses"));
            assert_eq!(p("photon_mem_requests"), p("photon_mem_responses"));
            assert_eq!(p("tile_mem_requests"), p("tile_mem_responses"));
            assert_eq!(p("ray_cache_misses"), p("ray_cache_fills"));
            assert_eq!(p("photon_cache_misses"), p("photon_cache_fills"));
            assert_eq!(p("tile_assignments"), p("finished_tiles"));
        }
        let total = |name: &str| {
            (0..c.chips)
                .map(|chip| fifo_pushes(&sim, chip, name))
                .sum::<u64>()
        };
        assert_eq!(total("eye_requests"), w.eye_rays);
        assert_eq!(total("caustic_gathers"), w.caustic_gathers);
        assert_eq!(total("importance_gathers"), w.importance_gathers);
        assert_eq!(total("final_gather_rays"), w.final_gather_rays);
        assert_eq!(total("indirect_results"), w.indirect_gathers);
        assert_eq!(total("finished_tiles"), 4);
        for u in &sim.report.units {
            let sum = u.busy + u.starved + u.blocked + u.mem_wait + u.idle;
            assert!((sum - 1.0).abs() < 1e-9, "{} sums to {sum}", u.name);
        }
        // Every frame-buffer byte is written once.
        assert_eq!(sim.report.dram.bytes_written, 16 * 16 * 12);
    }
}

fn cycles(extra: &[&str]) -> u64 {
    simulate_quiet(&cornell(), &small(extra)).unwrap().cycles
}

#[test]
fn halving_dram_bandwidth_slows_a_memory_bound_run() {
    let bound = ["memory.photon_cache_kib=1", "memory.dram_gbps=2"];
    let sim = simulate_quiet(&cornell(), &small(&bound)).unwrap();
    assert!(
        sim.report.dram.bus_utilization > 0.8,
        "the configuration is memory-bound: {}",
        sim.report.bottleneck.summary
    );
    let half = cycles(&["memory.photon_cache_kib=1", "memory.dram_gbps=1"]);
    assert!(
        half as f64 > 1.5 * sim.cycles as f64,
        "{} -> {half}",
        sim.cycles
    );
}

#[test]
fn a_larger_photon_cache_never_reads_more_photon_data() {
    let mut last = u64::MAX;
    for kib in [1, 4, 16, 64, 256] {
        let key = format!("memory.photon_cache_kib={kib}");
        let sim = simulate_quiet(&cornell(), &small(&[&key])).unwrap();
        let b = &sim.report.dram.bytes_by_kind;
        let photon_bytes = b["kd_node"] + b["photon_record"];
        assert!(photon_bytes <= last, "{kib} KiB: {photon_bytes} > {last}");
        last = photon_bytes;
    }
}

#[test]
fn more_ray_pipelines_never_slow_a_ray_bound_run() {
    let slow_rays = [
        "ray_caster.node_cycles=64",
        "ray_caster.triangle_cycles=32",
        "ray_caster.rays_per_pipeline=2",
    ];
    let mut last = u64::MAX;
    for pipelines in [1, 2, 4, 8] {
        let key = format!("ray_caster.pipelines={pipelines}");
        let mut sets: Vec<&str> = slow_rays.to_vec();
        sets.push(&key);
        let sim = simulate_quiet(&cornell(), &small(&sets)).unwrap();
        if pipelines == 1 {
            assert_eq!(
                sim.report.bottleneck.unit, "ray_caster",
                "{}",
                sim.report.bottleneck.summary
            );
        }
        assert!(
            sim.cycles <= last,
            "{pipelines} pipelines: {} > {last}",
            sim.cycles
        );
        last = sim.cycles;
    }
}

#[test]
fn a_tile_that_does_not_fit_is_refused_before_the_first_cycle() {
    let c = small(&["controller.tile_memory_kib=16"]);
    let err = match simulate_quiet(&cornell(), &c) {
        Err(e) => e.to_string(),
        Ok(_) => panic!("must not fit"),
    };
    assert!(err.contains("controller.tile_memory_kib"), "{err}");
    assert!(err.contains("need"), "{err}");
    let c = small(&["memory.dram_latency_ns=100000"]);
    let err = simulate_quiet(&cornell(), &c)
        .err()
        .expect("refused")
        .to_string();
    assert!(err.contains("sim.deadlock_cycles"), "{err}");
}

/// The report and the trace of a small run, as bytes.
fn outputs(scene: &Scene, extra: &[&str]) -> (String, String) {
    let sim = simulate_quiet(scene, &small(extra)).unwrap();
    (serde_json::to_string(&sim.report).unwrap(), sim.trace_csv)
}

/// Configurations that skip idle cycles in every way the kernel can: the
/// default, memory-bound, multi-cycle steps, narrow links, an L2 and two chips.
pub const SKIP_CASES: &[&[&str]] = &[
    &[],
    // Memory-bound: long waits on a slow, distant DRAM.
    &[
        "memory.photon_cache_kib=1",
        "memory.dram_gbps=0.5",
        "memory.dram_latency_ns=400",
    ],
    // Multi-cycle pipeline steps and datapath phases.
    &[
        "ray_caster.node_cycles=7",
        "gatherer.photon_cycles=5",
        "controller.ray_cycles=3",
        "controller.pdf_cycles_per_cell=10",
        "controller.cdf_cycles_per_step=4",
    ],
    // Narrow links: messages cross them in up to 140 cycles.
    &[
        "fifos.link_bytes_per_cycle=1",
        "gatherer.arbitration=priority",
    ],
    &[
        "memory.l2_kib=8",
        "chips=2",
        "sim.trace_interval_cycles=777",
    ],
];

#[test]
fn skipping_idle_cycles_gives_the_trace_and_report_of_ticking_every_cycle() {
    let cornell = cornell();
    let cases = SKIP_CASES;
    for extra in cases {
        let mut ticked: Vec<&str> = extra.to_vec();
        ticked.push("sim.skip_idle_cycles=false");
        let (report, trace) = outputs(&cornell, extra);
        let (report_ticked, trace_ticked) = outputs(&cornell, &ticked);
        assert_eq!(report, report_ticked, "{extra:?}");
        assert_eq!(trace, trace_ticked, "{extra:?}");
    }
}

#[test]
fn an_l2_appears_in_the_report_and_trace_and_its_bytes_balance() {
    // L1s too small for the working set, so the L2 both hits and misses.
    let sets = [
        "memory.l2_kib=32",
        "memory.photon_cache_kib=2",
        "memory.ray_cache_kib=2",
    ];
    let sim = simulate_quiet(&cornell(), &small(&sets)).unwrap();
    let r = &sim.report;
    let cache = |name: &str| {
        r.caches
            .iter()
            .find(|c| c.name == name)
            .unwrap_or_else(|| panic!("no cache {name}"))
    };
    let l2 = cache("l2");
    assert_eq!(l2.size_kib, 32);
    assert!(l2.hits > 0 && l2.misses > 0, "{l2:?}");
    assert!(r.units.iter().any(|u| u.name == "l2" && u.kind == "cache"));
    assert!(sim.trace_csv.lines().any(|l| l.contains(",l2,cache,")));
    // Everything the L1 caches fetch is asked of the L2, one line per fill;
    // everything the L2 fetches is what the DRAM reads.
    let line = 64;
    let below_l1 = cache("ray_cache").bytes_below + cache("photon_cache").bytes_below;
    assert_eq!(below_l1, (l2.hits + l2.misses) * line);
    assert_eq!(l2.bytes_below, r.dram.bytes_read);
    assert_eq!(r.dram.bytes_by_unit["l2"], r.dram.bytes_read);
    assert_eq!(r.dram.bytes_by_unit["controller"], r.dram.bytes_written);
    // Without an L2 there is no such cache, and the L1s read the DRAM.
    let plain = simulate_quiet(&cornell(), &small(&[])).unwrap();
    assert!(plain.report.caches.iter().all(|c| c.name != "l2"));
    assert!(plain.report.dram.bytes_by_unit.contains_key("photon_cache"));
}

#[test]
fn a_trace_that_would_be_too_large_is_refused_before_the_run() {
    let size = pmsim::limits::SceneSize::of(&cornell());
    let c = config(&["sim.trace_interval_cycles=1"]);
    let err = pmsim::chip::check_config(&c, size)
        .expect_err("refused")
        .to_string();
    assert!(err.contains("sim.trace_interval_cycles"), "{err}");
    assert!(err.contains("MiB"), "{err}");
    assert!(err.contains("sim.max_trace_mib"), "{err}");
    // The default interval fits the default limit.
    assert!(pmsim::chip::check_config(&config(&[]), size).is_ok());
    // So is 200 cycles a photon at 1 MiB, which the trace estimate scales
    // with (the run stops mid-way only if the estimate is exceeded:
    // `chip::trace`'s unit test of that backstop).
    let slow = small(&["gatherer.photon_cycles=200", "sim.max_trace_mib=1"]);
    assert!(pmsim::chip::check_config(&slow, size).is_err());
}
