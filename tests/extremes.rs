//! Every latency, bandwidth and per-operation key at its extremes (issue
//! 18): on tiny frames, a timing run the pre-run checks accept
//! ([`pmsim::chip::check_config`] and [`pmsim::limits::check_run`], as
//! `pmsim run` makes them) never reports a false deadlock (exit 5), even at
//! the smallest `sim.deadlock_cycles` accepted, and never outgrows its trace
//! estimate ([`pmsim::limits::trace_estimate`]: the cycles, and so the
//! rows of `trace.csv`), nor the size bound of its trace at the cycles it
//! took ([`pmsim::chip::observers::trace::size_bound`]); a run they refuse names a
//! key.
//!
//! `PROPTEST_CASES` and `PROPTEST_RNG_SEED` explore further (see
//! `tests/proptests.rs`).

use std::time::Duration;

use proptest::prelude::*;
use proptest::sample::select;
use proptest::test_runner::Config as ProptestConfig;

use pmsim::ConfigBuilder;
use pmsim::chip::Limits;
use pmsim::limits::{RunMode, SceneSize, quiet_stretch, trace_estimate};

use crate::proptests::cases;
use crate::trace_estimate::CountingSink;

/// A tiny frame: every run is a few thousand records.
const TINY: &[&str] = &[
    "image.width=4",
    "image.height=4",
    "tile.size=2",
    "photons.global=300",
    "photons.caustic=100",
    "final_gather.rays=2",
    "direct.shadow_rays=1",
    "gather.k=4",
    "gather.importance_k=8",
    "gather.caustic_k=4",
    "sim.max_trace_mib=1048576",
];

/// [seconds] Host time a case's run may take.
const BOUND: u64 = 20;

/// An integer key between `lo` and `hi`: either end, or a value drawn on a
/// log scale between them.
fn int(key: &'static str, lo: u64, hi: u64) -> BoxedStrategy<String> {
    let log = ((lo.max(1) as f64).ln()..=(hi as f64).ln()).prop_map(|v| v.exp().round() as u64);
    prop_oneof![
        2 => Just(hi),
        1 => Just(lo),
        2 => log,
    ]
    .prop_map(move |v| format!("{key}={v}"))
    .boxed()
}

/// A float key, the same way.
fn float(key: &'static str, lo: f64, hi: f64) -> BoxedStrategy<String> {
    let log = (lo.max(1e-3).ln()..=hi.ln()).prop_map(f64::exp);
    prop_oneof![
        2 => Just(hi),
        1 => Just(lo),
        2 => log,
    ]
    .prop_map(move |v| format!("{key}={v:?}"))
    .boxed()
}

/// The latency, bandwidth and per-operation keys (all of `pmsim keys`'
/// `*_cycles`, `memory.*` timing and link keys), up to their maxima; the
/// units' parallelism down to one.
fn extreme() -> impl Strategy<Value = String> {
    prop_oneof![
        int("memory.hit_cycles", 1, 65536),
        int("memory.l2_hit_cycles", 1, 65536),
        select(vec![
            "memory.l2_kib=0",
            "memory.l2_kib=1",
            "memory.l2_kib=64"
        ])
        .prop_map(String::from),
        float("memory.dram_latency_ns", 0.0, 1_000_000.0),
        float("memory.dram_gbps", 0.001, 2048.0),
        float("chip.clock_ghz", 0.001, 100.0),
        int("memory.mshrs", 1, 64),
        int("memory.cache_ports", 1, 16),
        int("memory.dram_queue", 1, 64),
        int("fifos.link_bytes_per_cycle", 0, 65536),
        int("fifos.depth", 1, 16),
        int("ray_caster.node_cycles", 1, 65536),
        int("ray_caster.triangle_cycles", 1, 65536),
        int("ray_caster.shade_cycles", 0, 65536),
        int("ray_caster.pipelines", 1, 8),
        int("ray_caster.rays_per_pipeline", 1, 16),
        int("gatherer.node_cycles", 1, 65536),
        int("gatherer.photon_cycles", 1, 65536),
        int("gatherer.setup_cycles", 0, 65536),
        int("gatherer.engines", 1, 8),
        int("gatherer.gathers_per_engine", 1, 16),
        int("controller.decide_cycles_per_comparison", 0, 65536),
        int("controller.pdf_cycles_per_cell", 0, 65536),
        int("controller.ray_cycles", 1, 65536),
        int("controller.cdf_cycles_per_step", 0, 65536),
        int("controller.resolve_cycles_per_point", 0, 65536),
        int("controller.resolve_cycles_per_term", 0, 65536),
        int("controller.tiles_in_flight", 1, 4),
        select(vec!["memory.line_bytes=16", "memory.line_bytes=4096"]).prop_map(String::from),
        select(vec!["chips=1", "chips=3"]).prop_map(String::from),
    ]
}

/// With `PMSIM_EXTREMES_VERBOSE` set, say how each case ended.
fn say(what: std::fmt::Arguments) {
    if std::env::var_os("PMSIM_EXTREMES_VERBOSE").is_some() {
        eprintln!("{what}");
    }
}

/// A refusal names a key of the registry, with exit code 2.
fn names_a_key(e: &pmsim::Error) -> Result<(), TestCaseError> {
    let text = e.to_string();
    prop_assert_eq!(e.exit_code(), 2, "{}", text);
    let key = text
        .split("configuration key `")
        .nth(1)
        .and_then(|rest| rest.split('`').next());
    prop_assert!(
        key.is_some_and(|k| pmsim::keys::KEYS.iter().any(|d| d.key == k)),
        "names no key: {}",
        text
    );
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { timeout: 60_000, ..cases(40) })]

    #[test]
    fn extreme_timing_keys_never_deadlock_falsely_nor_outgrow_the_trace_estimate(
        sets in prop::collection::vec(extreme(), 1..7),
        tightest_window in any::<bool>(),
        fine_rows in any::<bool>(),
    ) {
        let mut b = ConfigBuilder::new();
        for s in TINY.iter().copied().map(String::from).chain(sets.iter().cloned()) {
            b.set(&s).expect("the drawn keys exist and have the right type");
        }
        let config = match b.build() {
            Ok(c) => c,
            Err(e) => {
                say(format_args!("invalid {sets:?}: {e}"));
                return names_a_key(&e);
            }
        };
        let cornell = pmsim::scene::load_embedded_cornell().unwrap();
        let scene = SceneSize::of(&cornell);
        // The smallest window the checks accept, or the default; a trace
        // row a thousandth of the estimate apart (the rows' count is what
        // is checked, and few rows keep the case fast), or, for the rows'
        // widths, a twenty-thousandth.
        let mut config = config;
        if tightest_window {
            config.sim.deadlock_cycles = 2 * quiet_stretch(&config).0 + 1;
        }
        let estimate = trace_estimate(&config, scene);
        config.sim.trace_interval_cycles = if fine_rows {
            (estimate.cycles / 20_000).max(1)
        } else {
            (estimate.cycles / 1000).max(1000)
        };
        let estimate = trace_estimate(&config, scene);
        let checked = pmsim::chip::check_config(&config, scene)
            .and_then(|()| pmsim::limits::check_run(&config, RunMode::Timing, 2, scene));
        if let Err(e) = checked {
            say(format_args!("refused {sets:?}: {e}"));
            return names_a_key(&e);
        }
        let maps = pmsim::photon::trace_photon_maps(&cornell, &config.photons, config.seed);
        let mut sink = CountingSink::default();
        let limits = Limits {
            max_cycles: None,
            timeout: Some(Duration::from_secs(BOUND)),
            threads: Some(2),
        };
        let sim = pmsim::chip::simulate_limited(
            &cornell, &maps, &config, &|_, _| {}, &mut sink, None, limits,
        );
        let sim = match sim {
            Ok(sim) => sim,
            Err(e) => {
                prop_assert!(e.exit_code() != 5, "a false deadlock under {:?}: {}", sets, e);
                return Err(TestCaseError::fail(format!("{sets:?}: {e}")));
            }
        };
        say(format_args!(
            "ran {sets:?}: {} cycles of {} estimated ({:.2}x)",
            sim.cycles,
            estimate.cycles,
            estimate.cycles as f64 / sim.cycles as f64
        ));
        prop_assert!(
            sim.stopped.is_none(),
            "{:?}: not done in {} s ({} cycles)", sets, BOUND, sim.cycles
        );
        // The size bound holds at the cycles the run took, not only at
        // the estimated ones: no row is wider than its fields can be.
        let rows = pmsim::chip::observers::trace::size_bound(&config, sim.cycles);
        prop_assert!(
            sink.0 <= rows,
            "{:?}: {} trace bytes in {} cycles, bound {}", sets, sink.0, sim.cycles, rows
        );
        prop_assert!(
            sim.cycles <= estimate.cycles && sink.0 <= estimate.bytes,
            "{:?}: {} cycles and {} trace bytes, estimated {} and {} ({:?})",
            sets, sim.cycles, sink.0, estimate.cycles, estimate.bytes, estimate.parts
        );
    }
}
