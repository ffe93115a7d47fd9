//! The plots every timing run draws from its trace, and the balance across
//! chips of a multi-chip run.

use crate::common::{assert_svg, read, small_run, temp_dir};

#[test]
fn timing_runs_plot_their_trace_and_multi_chip_runs_their_balance() {
    let out = temp_dir("explore-plots");
    small_run(&out, &["--set", "chips=2"]);
    assert_svg(
        &out.join("plots/unit_states.svg"),
        &["chip 1 photon_gatherer", "host", "mem_wait"],
    );
    assert_svg(
        &out.join("plots/fifo_occupancy.svg"),
        &["chip 0", "chip 1", "eye_hits", "tile_assignments"],
    );
    assert_svg(
        &out.join("plots/dram_bandwidth.svg"),
        &["chip 0 dram", "chip 1 dram", "peak per chip (25.6 GB/s)"],
    );
    let md = String::from_utf8(read(out.join("report.md"))).unwrap();
    for link in [
        "(plots/unit_states.svg)",
        "(plots/fifo_occupancy.svg)",
        "(plots/dram_bandwidth.svg)",
    ] {
        assert!(md.contains(link), "{link}");
    }
    assert!(md.contains("## Balance across chips"), "{md}");
    assert!(
        md.contains("| 0 | ") && md.contains("| 1 | ") && md.contains("photon_gatherer busy"),
        "{md}"
    );
    // Functional runs have no trace, so no plots.
    let functional = out.join("functional");
    small_run(&functional, &["--mode", "functional"]);
    assert!(!functional.join("plots").exists());
    std::fs::remove_dir_all(&out).unwrap();
}
