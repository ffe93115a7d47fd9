//! Snapshots of the work counts and image digests of tiny runs. A change in
//! the algorithm shows up here as a reviewed snapshot diff (see
//! `traces/README.md`).

use pmsim::output::image_digest;
use pmsim::scene::load_embedded_cornell;

use crate::common::{committed_scene, config, render_quiet};

fn tiny(scene: &pmsim::scene::Scene) -> serde_json::Value {
    let c = config(&[
        "image.width=8",
        "image.height=8",
        "photons.global=3000",
        "photons.caustic=2000",
        "final_gather.rays=8",
        "tile.size=4",
    ]);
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
