//! The trace estimate against the measured run (issue 18): over a spread of
//! chips — the default, chips starved of MSHRs, contexts, pipelines or
//! DRAM bandwidth, slow caches and DRAM, costly operations, narrow links,
//! many chips — a timing run's cycles and `trace.csv` bytes are at most
//! [`pmsim::limits::trace_estimate`]'s and at least 1/[`FACTOR`] of them.
//!
//! `cargo test --release --test integration trace_estimate -- --nocapture`
//! prints the table.

use std::io::Write;
use std::time::Instant;

use pmsim::chip::observers::trace::size_bound;
use pmsim::limits::{SceneSize, trace_estimate};

use crate::chip::small;

/// The estimate may be at most this many times the measured cycles.
pub const FACTOR: f64 = 10.0;

/// The trace's size bound at the cycles a run took may be at most this
/// many times its `trace.csv` (every field at its widest; measured 1.15
/// to 1.17 over [`CASES`]).
pub const ROW_FACTOR: f64 = 1.25;

/// A trace writer that keeps only the count of its bytes.
#[derive(Default)]
pub struct CountingSink(pub u64);

impl Write for CountingSink {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0 += buf.len() as u64;
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// `(cycles, trace bytes)` of a timing run of `config` on `scene`.
pub fn measure(
    scene: &pmsim::scene::Scene,
    config: &pmsim::Config,
) -> Result<(u64, u64), pmsim::Error> {
    let maps = pmsim::photon::trace_photon_maps(scene, &config.photons, config.seed);
    let mut sink = CountingSink::default();
    let sim = pmsim::chip::simulate_to(scene, &maps, config, &|_, _| {}, &mut sink, None)?;
    Ok((sim.cycles, sink.0))
}

/// Keys of every case besides [`small`]'s: a trace row every 1000 cycles,
/// so that a short run has rows enough to compare.
const BASE: &[&str] = &[
    "sim.trace_interval_cycles=1000",
    "sim.max_trace_mib=1048576",
];

const STARVED: &[&str] = &[
    "memory.mshrs=1",
    "memory.dram_gbps=0.5",
    "ray_caster.pipelines=1",
    "ray_caster.rays_per_pipeline=1",
    "gatherer.engines=1",
    "gatherer.gathers_per_engine=1",
];

pub const CASES: &[(&str, &[&str])] = &[
    ("small", &[]),
    (
        "the default photons and rays, 8x8",
        &[
            "image.width=8",
            "image.height=8",
            "photons.global=100000",
            "photons.caustic=50000",
            "final_gather.rays=128",
            "gather.k=64",
            "gather.importance_k=128",
            "gather.caustic_k=64",
            "direct.shadow_rays=16",
        ],
    ),
    ("one MSHR", &["memory.mshrs=1"]),
    ("DRAM at 0.5 GB/s", &["memory.dram_gbps=0.5"]),
    ("DRAM at 0.05 GB/s", &["memory.dram_gbps=0.05"]),
    (
        "one context",
        &[
            "ray_caster.rays_per_pipeline=1",
            "gatherer.gathers_per_engine=1",
        ],
    ),
    (
        "one pipeline, one engine",
        &["ray_caster.pipelines=1", "gatherer.engines=1"],
    ),
    ("starved of everything", STARVED),
    ("DRAM latency 20 us", &["memory.dram_latency_ns=20000"]),
    (
        "an L2 of 65536-cycle hits",
        &[
            "memory.l2_kib=64",
            "memory.l2_hit_cycles=65536",
            "sim.deadlock_cycles=1000000",
        ],
    ),
    ("1024-cycle cache hits", &["memory.hit_cycles=1024"]),
    (
        "256-cycle records",
        &[
            "gatherer.photon_cycles=256",
            "gatherer.node_cycles=256",
            "ray_caster.node_cycles=256",
            "ray_caster.triangle_cycles=256",
        ],
    ),
    (
        "a slow controller",
        &[
            "controller.decide_cycles_per_comparison=4096",
            "controller.pdf_cycles_per_cell=4096",
            "controller.ray_cycles=4096",
            "controller.resolve_cycles_per_point=65536",
        ],
    ),
    (
        "caches of one 1 KiB line",
        &[
            "memory.line_bytes=1024",
            "memory.ways=1",
            "memory.ray_cache_kib=1",
            "memory.photon_cache_kib=1",
        ],
    ),
    ("links one byte wide", &["fifos.link_bytes_per_cycle=1"]),
    ("4 chips", &["chips=4", "tile.size=4"]),
];

#[test]
fn the_trace_estimate_covers_the_run_within_its_factor() {
    let cornell = pmsim::scene::load_embedded_cornell().unwrap();
    let mut table = String::from(
        "case | estimated cycles | cycles | ratio | estimated trace KiB | trace KiB | \
         bound at the cycles run / trace | seconds\n",
    );
    let mut failures = Vec::new();
    for (what, sets) in CASES {
        let sets: Vec<&str> = BASE.iter().chain(sets.iter()).copied().collect();
        let config = small(&sets);
        let estimate = trace_estimate(&config, SceneSize::of(&cornell));
        let started = Instant::now();
        let (cycles, bytes) = measure(&cornell, &config).unwrap_or_else(|e| panic!("{what}: {e}"));
        let ratio = estimate.cycles as f64 / cycles as f64;
        // The size bound at the cycles the run took: the rows' bytes alone.
        let rows = size_bound(&config, cycles) as f64 / bytes as f64;
        let line = format!(
            "{what} | {} | {cycles} | {ratio:.2} | {} | {} | {rows:.3} | {:.1}\n",
            estimate.cycles,
            estimate.bytes / 1024,
            bytes / 1024,
            started.elapsed().as_secs_f64()
        );
        print!("{line}");
        if std::env::var("PMSIM_TRACE_ESTIMATE_PARTS").is_ok() {
            println!("    {:?}", estimate.parts);
        }
        table.push_str(&line);
        if !(1.0..=FACTOR).contains(&ratio)
            || bytes > estimate.bytes
            || !(1.0..=ROW_FACTOR).contains(&rows)
        {
            failures.push(*what);
        }
    }
    assert!(
        failures.is_empty(),
        "estimate outside 1..{FACTOR} x the run, or the size bound outside \
         1..{ROW_FACTOR} x the trace, for {failures:?}:\n{table}"
    );
}

/// The default frame, and a 256x256 one, are not refused for their trace.
#[test]
fn default_frames_fit_the_default_trace_limit() {
    let cornell = pmsim::scene::load_embedded_cornell().unwrap();
    for side in ["128", "256"] {
        let config = crate::common::config(&[
            &format!("image.width={side}"),
            &format!("image.height={side}"),
        ]);
        let estimate = trace_estimate(&config, SceneSize::of(&cornell));
        println!(
            "{side}x{side}: {} cycles, trace {} MiB: {:?}",
            estimate.cycles,
            estimate.bytes >> 20,
            estimate.parts
        );
        pmsim::limits::check_trace(&config, SceneSize::of(&cornell))
            .unwrap_or_else(|e| panic!("{side}x{side}: {e}"));
    }
}

/// A sweep whose point would outgrow the trace or memory limit is refused
/// before any point runs (or its folder is made), naming the point and key.
#[test]
fn a_sweep_with_a_point_over_the_limits_is_refused_before_it_starts() {
    let dir = crate::common::temp_dir("sweep-limits");
    let cases: [(&[&str], &str, &str); 2] = [
        (
            &[
                "--grid",
                "sim.trace_interval_cycles=10000,1",
                "--set",
                "image.width=32",
                "--set",
                "image.height=32",
            ],
            "sim.trace_interval_cycles",
            "sim.trace_interval_cycles=1",
        ),
        (
            &["--mode", "memory", "--grid", "photons.global=1000,60000000"],
            "photons.global",
            "photons.global=60000000",
        ),
    ];
    for (i, (args, key, point)) in cases.iter().enumerate() {
        let out = dir.join(i.to_string());
        let run = crate::common::pmsim_command(&["sweep"])
            .args(*args)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(2), "{stderr}");
        assert!(
            stderr.contains(&format!("configuration key `{key}`"))
                && stderr.contains(&format!("at sweep point `{point}`")),
            "{stderr}"
        );
        assert!(
            !out.exists(),
            "{}: the sweep made its folder",
            out.display()
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The rows the size bound counts are the rows a run writes: the host,
/// then each chip's components in order, without and with an L2, on one
/// chip and two.
#[test]
fn the_size_bound_counts_the_rows_a_trace_has() {
    let cornell = pmsim::scene::load_embedded_cornell().unwrap();
    for sets in [&[][..], &["memory.l2_kib=64"], &["chips=2", "tile.size=4"]] {
        let config = small(sets);
        let maps = pmsim::photon::trace_photon_maps(&cornell, &config.photons, config.seed);
        let mut trace = Vec::new();
        pmsim::chip::simulate_to(&cornell, &maps, &config, &|_, _| {}, &mut trace, None).unwrap();
        let text = String::from_utf8(trace).unwrap();
        let first = text.lines().nth(1).unwrap().split(',').next().unwrap();
        let rows: Vec<(String, String, String)> = text
            .lines()
            .skip(1)
            .take_while(|l| l.split(',').next() == Some(first))
            .map(|l| {
                let f: Vec<&str> = l.split(',').collect();
                (f[1].to_string(), f[2].to_string(), f[3].to_string())
            })
            .collect();
        let mut want = vec![(String::new(), "host".to_string(), "unit".to_string())];
        for chip in 0..config.chips {
            want.extend(
                pmsim::chip::observers::trace::chip_components(&config)
                    .into_iter()
                    .map(|(c, k)| (chip.to_string(), c.to_string(), k.to_string())),
            );
        }
        assert_eq!(rows, want, "{sets:?}");
    }
}
