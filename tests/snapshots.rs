//! Snapshots of the work counts and image digests of tiny runs. A change in
//! the algorithm shows up here as a reviewed snapshot diff (see
//! `traces/README.md`).

use pmsim::output::image_digest;
use pmsim::scene::load_embedded_cornell;

use crate::chip::simulate_quiet;
use crate::common::{TINY, committed_scene, config, render_quiet};

fn tiny(scene: &pmsim::scene::Scene) -> serde_json::Value {
    let c = config(TINY);
    let r = render_quiet(scene, &c);
    serde_json::json!({ "work": r.work, "digest": image_digest(&r.pixels) })
}

/// Snapshots live in `traces/`, named after the run.
fn snapshot(name: &str, value: serde_json::Value) {
    let mut settings = insta::Settings::clone_current();
    settings.set_snapshot_path("../traces");
    settings.set_prepend_module_to_snapshot(false);
    settings.bind(|| insta::assert_json_snapshot!(name, value));
}

#[test]
fn tiny_cornell_functional() {
    snapshot(
        "functional_cornell_8x8",
        tiny(&load_embedded_cornell().unwrap()),
    );
}

#[test]
fn tiny_caustics_functional() {
    snapshot(
        "functional_caustics_8x8",
        tiny(&committed_scene("caustics")),
    );
}

/// A tiny timing run under `preset`: its report (with the image digest) and
/// its cycle trace, sampled every `interval` cycles.
fn tiny_timing(
    name: &str,
    scene: &pmsim::scene::Scene,
    preset: &str,
    extra: &[&str],
    interval: u64,
) {
    let mut b = pmsim::ConfigBuilder::new();
    b.preset(preset).unwrap();
    for s in TINY.iter().chain(extra) {
        b.set(s).unwrap();
    }
    b.set(&format!("sim.trace_interval_cycles={interval}"))
        .unwrap();
    let c = b.build().unwrap();
    let sim = simulate_quiet(scene, &c).unwrap();
    snapshot(
        &format!("{name}_report"),
        serde_json::json!({ "digest": image_digest(&sim.pixels), "report": sim.report }),
    );
    let mut settings = insta::Settings::clone_current();
    settings.set_snapshot_path("../traces");
    settings.set_prepend_module_to_snapshot(false);
    settings.bind(|| insta::assert_snapshot!(format!("{name}_trace"), sim.trace_csv));
}

#[test]
fn tiny_cornell_era2007() {
    tiny_timing(
        "timing_era2007_cornell_8x8",
        &load_embedded_cornell().unwrap(),
        "era2007",
        &[],
        2_000,
    );
}

#[test]
fn tiny_cornell_modern() {
    tiny_timing(
        "timing_modern_cornell_8x8",
        &load_embedded_cornell().unwrap(),
        "modern",
        &[],
        2_000,
    );
}

#[test]
fn tiny_caustics_two_chips() {
    tiny_timing(
        "timing_era2007_caustics_8x8_2chips",
        &committed_scene("caustics"),
        "era2007",
        &["chips=2"],
        2_000,
    );
}
