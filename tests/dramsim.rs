//! The DRAMsim3 DRAM model (`memory.dram_model = "dramsim3"`). Built with
//! the cargo feature `dramsim3` (`cargo test --release --features dramsim3
//! --test integration dramsim`), it times the same image as the fixed
//! model, balances its bytes with the caches and skips idle cycles exactly;
//! without the feature the key is a configuration error.

#[cfg(feature = "dramsim3")]
mod with_the_feature {
    use pmsim::chip::Simulation;
    use pmsim::output::image_digest;
    use pmsim::scene::{Scene, load_embedded_cornell};

    use crate::chip::simulate_quiet;
    use crate::common::{SMALL, committed_scene};

    fn run(scene: &Scene, preset: &str, extra: &[&str]) -> Simulation {
        let mut b = pmsim::ConfigBuilder::new();
        b.preset(preset).unwrap();
        for s in SMALL.iter().chain(extra) {
            b.set(s).unwrap_or_else(|e| panic!("{s}: {e}"));
        }
        simulate_quiet(scene, &b.build().unwrap()).unwrap()
    }

    const DRAMSIM3: &str = "memory.dram_model=dramsim3";

    #[test]
    fn dramsim3_gives_the_fixed_models_image_and_balances_its_bytes() {
        let cornell = load_embedded_cornell().unwrap();
        let caustics = committed_scene("caustics");
        let cases: &[(&Scene, &str, &[&str])] = &[
            (&cornell, "era2007", &[]),
            (&cornell, "modern", &[]),
            (&caustics, "era2007", &["chips=2"]),
            (
                &cornell,
                "era2007",
                &["memory.l2_kib=16", "memory.photon_cache_kib=2"],
            ),
            (
                &cornell,
                "era2007",
                &["memory.line_bytes=256", "memory.arbitration=priority"],
            ),
            (
                &cornell,
                "modern",
                &["memory.line_bytes=32", "memory.dram_queue=8"],
            ),
        ];
        for &(scene, preset, extra) in cases {
            let fixed = run(scene, preset, extra);
            let with: Vec<&str> = extra.iter().copied().chain([DRAMSIM3]).collect();
            let sim = run(scene, preset, &with);
            let what = format!("{preset} {extra:?}");
            assert_eq!(
                image_digest(&sim.pixels),
                image_digest(&fixed.pixels),
                "{what}"
            );
            assert_eq!(sim.work, fixed.work, "{what}");
            let r = &sim.report;
            assert_ne!(r.cycles, fixed.report.cycles, "{what}: another timing");
            // Every line a cache fetched was read from the DRAM, once; every
            // byte of the frame buffer was written.
            let below: u64 = match r.caches.iter().find(|c| c.name == "l2") {
                Some(l2) => l2.bytes_below,
                None => r.caches.iter().map(|c| c.bytes_below).sum(),
            };
            assert_eq!(r.dram.bytes_read, below, "{what}");
            assert_eq!(r.dram.bytes_written, fixed.report.dram.bytes_written);
            let by_unit: u64 = r.dram.bytes_by_unit.values().sum();
            assert_eq!(by_unit, r.dram.bytes_read + r.dram.bytes_written);
            assert!(r.dram.bus_utilization > 0.0 && r.dram.bus_utilization < 1.0);
            assert!(sim.trace_csv.lines().any(|l| l.contains(",dram,dram,")));
            // The invariants hold with DRAMsim3 as the DRAM, too.
            for c in &sim.invariants {
                assert_eq!(c.status, pmsim::invariants::Status::Holds, "{what}: {c:?}");
            }
            assert!(sim.invariants.len() > 4, "{what}");
        }
    }

    #[test]
    fn dramsim3_runs_skip_idle_cycles_exactly_and_repeat() {
        let cornell = load_embedded_cornell().unwrap();
        let outputs = |extra: &[&str]| {
            let mut sets = vec![DRAMSIM3, "sim.trace_interval_cycles=997"];
            sets.extend(extra);
            let sim = run(&cornell, "era2007", &sets);
            (serde_json::to_string(&sim.report).unwrap(), sim.trace_csv)
        };
        let skipped = outputs(&[]);
        assert_eq!(skipped, outputs(&["sim.skip_idle_cycles=false"]));
        assert_eq!(skipped, outputs(&[]), "DRAMsim3 is deterministic");
    }

    #[test]
    fn a_bandwidth_that_is_no_power_of_two_of_channels_is_refused() {
        let mut b = pmsim::ConfigBuilder::new();
        b.set(DRAMSIM3).unwrap();
        b.set("memory.dram_gbps=6.4").unwrap();
        let e = b.build().unwrap_err();
        assert_eq!(e.exit_code(), 2);
        let e = e.to_string();
        assert!(e.contains("memory.dram_gbps"), "{e}");
        assert!(e.contains("12.8, 25.6, 51.2"), "{e}");
    }
}

#[cfg(not(feature = "dramsim3"))]
#[test]
fn dramsim3_without_the_feature_is_a_configuration_error() {
    let out = crate::common::temp_dir("dramsim3-missing");
    let r = crate::common::pmsim_command(&[])
        .args([
            "run",
            "--quiet",
            "--set",
            "memory.dram_model=dramsim3",
            "--out",
        ])
        .arg(&out)
        .output()
        .expect("pmsim runs");
    assert_eq!(r.status.code(), Some(2));
    let e = String::from_utf8_lossy(&r.stderr);
    assert!(e.contains("memory.dram_model"), "{e}");
    assert!(e.contains("--features dramsim3"), "{e}");
    assert!(!out.join("report.json").exists());
}
