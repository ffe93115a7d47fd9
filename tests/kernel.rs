//! The event kernel against the reference kernel (`sim.kernel`): on every
//! configuration here the two give byte-identical `trace.csv`, report,
//! invariants, image, timeline and waveform. The reference loop compares every
//! unit's inputs every cycle; the event kernel ticks a unit only when it is
//! marked or due. An approximate kernel would blur the project's own
//! findings, effects of 0.4-3%, so nothing less than identity passes.

use proptest::prelude::*;
use proptest::sample::select;

use pmsim::ConfigBuilder;
use pmsim::config::Config;
use pmsim::output::image_digest;
use pmsim::photon::trace_photon_maps;
use pmsim::scene::{self, Scene};

use crate::common::committed_scene;

/// Everything a timing run writes that the kernel could change.
#[derive(Debug, PartialEq)]
struct Outputs {
    trace: String,
    report: String,
    invariants: String,
    digest: String,
    cycles: u64,
    perfetto: Option<String>,
    /// `trace.vcd`, written with the timeline.
    waveform: Option<Vec<u8>>,
    error: Option<String>,
}

fn run(scene: &Scene, config: &Config, timeline: bool) -> Outputs {
    let maps = trace_photon_maps(scene, &config.photons, config.seed);
    let mut trace = Vec::new();
    let mut perfetto = Vec::new();
    let mut wave = std::io::Cursor::new(Vec::new());
    let sink = timeline.then_some(&mut perfetto as &mut dyn std::io::Write);
    let waveform = timeline.then_some(pmsim::chip::observers::waveform::WaveformOut {
        format: pmsim::chip::observers::waveform::WaveFormat::Vcd,
        out: &mut wave,
    });
    let result = pmsim::chip::simulate_with(
        scene,
        &maps,
        config,
        &|_, _| {},
        &mut trace,
        sink,
        waveform,
        pmsim::chip::Limits::default(),
    );
    let trace = String::from_utf8(trace).expect("ASCII");
    let perfetto = timeline.then(|| String::from_utf8(perfetto).expect("UTF-8"));
    let waveform = timeline.then(|| wave.into_inner());
    match result {
        Ok(sim) => Outputs {
            trace,
            report: serde_json::to_string(&sim.report).expect("serialisable"),
            invariants: format!("{:?}", sim.invariants),
            digest: image_digest(&sim.pixels),
            cycles: sim.cycles,
            perfetto,
            waveform,
            error: sim.stopped.map(|e| e.to_string()),
        },
        Err(e) => Outputs {
            trace,
            report: String::new(),
            invariants: String::new(),
            digest: String::new(),
            cycles: 0,
            perfetto,
            waveform,
            error: Some(e.to_string()),
        },
    }
}

fn build(sets: &[String], kernel: &str) -> Result<Config, pmsim::Error> {
    let mut b = ConfigBuilder::new();
    for s in sets {
        b.set(s)?;
    }
    b.set(&format!("sim.kernel={kernel}"))?;
    b.build()
}

/// The two kernels on `sets` (a `preset=NAME` entry selects a preset first).
fn same_outputs(scene: &Scene, sets: &[&str], timeline: bool) {
    let (presets, keys): (Vec<&str>, Vec<&str>) =
        sets.iter().partition(|s| s.starts_with("preset="));
    let config = |kernel: &str| {
        let mut c = ConfigBuilder::new();
        for p in &presets {
            c.preset(&p["preset=".len()..]).expect("a preset");
        }
        for s in &keys {
            c.set(s).expect("a valid key");
        }
        c.set(&format!("sim.kernel={kernel}")).expect("the key");
        c.build().expect("a valid configuration")
    };
    let event = run(scene, &config("event"), timeline);
    let reference = run(scene, &config("reference"), timeline);
    assert!(event.error.is_none(), "{sets:?}: {:?}", event.error);
    assert!(event.cycles > 0);
    // Compared field by field so a failure names what differs.
    assert_eq!(event.digest, reference.digest, "image, {sets:?}");
    assert_eq!(event.cycles, reference.cycles, "cycles, {sets:?}");
    assert_eq!(event.report, reference.report, "report, {sets:?}");
    assert_eq!(event.trace, reference.trace, "trace.csv, {sets:?}");
    assert_eq!(
        event.invariants, reference.invariants,
        "invariants, {sets:?}"
    );
    assert_eq!(event.perfetto, reference.perfetto, "timeline, {sets:?}");
    assert!(event.waveform == reference.waveform, "waveform, {sets:?}");
}

#[test]
fn the_kernels_agree_on_the_snapshot_configurations() {
    let cornell = scene::load_embedded_cornell().unwrap();
    let caustics = committed_scene("caustics");
    // The configurations behind `traces/*.snap` (see `tests/snapshots.rs`).
    let with = |extra: &[&'static str]| -> Vec<&'static str> {
        crate::common::TINY
            .iter()
            .chain(extra)
            .chain(&["sim.trace_interval_cycles=2000"])
            .copied()
            .collect()
    };
    same_outputs(&cornell, &with(&["preset=era2007"]), true);
    same_outputs(&cornell, &with(&["preset=modern"]), true);
    same_outputs(&caustics, &with(&["preset=era2007", "chips=2"]), true);
}

/// A run short enough for a trace row in every cycle.
const CYCLE_BY_CYCLE: &[&str] = &[
    "image.width=4",
    "image.height=4",
    "tile.size=2",
    "photons.global=2000",
    "photons.caustic=1000",
    "direct.shadow_rays=2",
    "gather.k=8",
    "gather.importance_k=16",
    "gather.caustic_k=8",
    "final_gather.rays=8",
    "sim.trace_interval_cycles=1",
    // The estimate bounds the regenerating controller's 16 passes a tile
    // at its worst (the runs' traces are far smaller).
    "sim.max_trace_mib=2048",
];

/// The skip-versus-tick cases of `tests/chip.rs`, with a trace row every
/// cycle, and each also without skipping.
#[test]
fn the_kernels_agree_cycle_by_cycle() {
    let cornell = scene::load_embedded_cornell().unwrap();
    // A trace row every cycle, whatever interval a case sets.
    let cases = crate::chip::SKIP_CASES;
    for extra in cases {
        for skip in ["true", "false"] {
            let skip = format!("sim.skip_idle_cycles={skip}");
            let mut sets: Vec<&str> = CYCLE_BY_CYCLE.to_vec();
            sets.extend_from_slice(extra);
            sets.push("sim.trace_interval_cycles=1");
            sets.push(&skip);
            same_outputs(&cornell, &sets, false);
        }
    }
}

/// The hostile configurations of `tests/hostile.rs` (DRAMsim3's among them
/// in a build with the feature).
#[test]
fn the_kernels_agree_on_hostile_configurations() {
    let cornell = scene::load_embedded_cornell().unwrap();
    for (what, sets) in crate::hostile::hostile() {
        let mut all: Vec<&str> = crate::common::SMALL.to_vec();
        all.extend(sets.iter().copied());
        println!("{what}");
        same_outputs(&cornell, &all, false);
    }
}

/// One chip key in a range that keeps a run of a few pixels short.
fn chip_key() -> impl Strategy<Value = String> {
    let int =
        |key: &'static str, lo: i64, hi: i64| (lo..=hi).prop_map(move |v| format!("{key}={v}"));
    let float =
        |key: &'static str, lo: f64, hi: f64| (lo..=hi).prop_map(move |v| format!("{key}={v:?}"));
    let one_of = |key: &'static str, values: Vec<&'static str>| {
        select(values).prop_map(move |v| format!("{key}={v}"))
    };
    prop_oneof![
        int("fifos.depth", 1, 32),
        int("fifos.tile_queue", 1, 4),
        int("fifos.link_bytes_per_cycle", 0, 64),
        int("ray_caster.pipelines", 1, 8),
        int("ray_caster.rays_per_pipeline", 1, 16),
        int("ray_caster.node_cycles", 0, 16),
        int("gatherer.engines", 1, 8),
        int("gatherer.gathers_per_engine", 1, 16),
        int("gatherer.photon_cycles", 1, 16),
        int("gatherer.setup_cycles", 0, 16),
        one_of("gatherer.arbitration", vec!["round-robin", "priority"]),
        int("memory.ray_cache_kib", 1, 64),
        int("memory.photon_cache_kib", 1, 64),
        one_of("memory.line_bytes", vec!["16", "32", "64", "128", "1024"]),
        int("memory.ways", 1, 16),
        int("memory.hit_cycles", 1, 16),
        int("memory.mshrs", 1, 32),
        int("memory.cache_ports", 1, 8),
        float("memory.dram_gbps", 1.0, 100.0),
        float("memory.dram_latency_ns", 0.0, 300.0),
        int("memory.dram_queue", 1, 64),
        one_of("memory.arbitration", vec!["round-robin", "priority"]),
        int("memory.l2_kib", 0, 128),
        int("memory.l2_hit_cycles", 1, 32),
        int("chips", 1, 4),
        int("controller.tiles_in_flight", 1, 4),
        int("controller.ray_cycles", 0, 16),
        int("controller.resolve_cycles_per_point", 0, 32),
        int("tile.size", 1, 8),
        one_of("reorder.order", vec!["tiled", "bins", "hashed", "both"]),
        int("reorder.hash_queues", 1, 16),
        int("reorder.queue_depth", 1, 16),
        int("sim.trace_interval_cycles", 1, 5_000),
        any::<bool>().prop_map(|v| format!("sim.skip_idle_cycles={v}")),
    ]
}

const PROP_BASE: &[&str] = &[
    "image.width=6",
    "image.height=6",
    "photons.global=500",
    "photons.caustic=200",
    "final_gather.rays=6",
    "direct.shadow_rays=2",
    "gather.k=8",
    "gather.importance_k=16",
    "gather.caustic_k=8",
    "sim.max_trace_mib=64",
];

proptest! {
    #![proptest_config(crate::proptests::cases(64))]

    #[test]
    fn the_kernels_agree_on_random_chips(
        sets in prop::collection::vec(chip_key(), 0..16),
        scene in 0..3usize,
        timeline in any::<bool>(),
    ) {
        let sets: Vec<String> = PROP_BASE.iter().map(|s| s.to_string()).chain(sets).collect();
        let (Ok(event), Ok(reference)) = (build(&sets, "event"), build(&sets, "reference")) else {
            // A refused configuration is refused by both.
            prop_assert!(build(&sets, "event").is_err() && build(&sets, "reference").is_err());
            return Ok(());
        };
        let scene = match scene {
            0 => scene::load_embedded_cornell().unwrap(),
            1 => committed_scene("caustics"),
            _ => committed_scene("glossy"),
        };
        let a = run(&scene, &event, timeline);
        let b = run(&scene, &reference, timeline);
        prop_assert_eq!(&a.error, &b.error);
        prop_assert_eq!(a.cycles, b.cycles);
        prop_assert!(a == b, "the kernels differ on {:?}", sets);
    }
}
