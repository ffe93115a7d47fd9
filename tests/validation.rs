//! pmsim's images against Mitsuba 3 references (`scenes/*/reference_64.exr`,
//! made by `scenes/mitsuba_reference.py`). The required bounds are the mean
//! of each channel within 5% and the relative L1 error of 8x8-block mean
//! luminance at most 0.10; the measured block errors are about ten times
//! smaller on the first five scenes, so the tests hold the block error to
//! 0.04 (0.06 for `skylight`), tight enough to notice a missing light path
//! (without the caustic map `caustics` is 4 to 6% dark).

use pmsim::compare::compare;
use pmsim::output::read_exr;

use crate::common::{committed_scene, config, render_quiet, repo};

/// Render `scene` at 64x64 with `sets` and check it against its reference.
pub fn check_against_reference(scene_name: &str, sets: &[&str]) -> pmsim::compare::Comparison {
    check_against_reference_within(scene_name, sets, 0.04)
}

/// [`check_against_reference`] with the block error held to `block_bound`.
fn check_against_reference_within(
    scene_name: &str,
    sets: &[&str],
    block_bound: f64,
) -> pmsim::compare::Comparison {
    let scene = committed_scene(scene_name);
    let mut all = vec![
        "image.width=64",
        "image.height=64",
        "eye.samples_per_pixel=8",
    ];
    all.extend_from_slice(sets);
    let rendered = render_quiet(&scene, &config(&all));
    let (w, h, reference) = read_exr(
        &repo()
            .join("scenes")
            .join(scene_name)
            .join("reference_64.exr"),
    )
    .unwrap();
    assert_eq!((w, h), (64, 64));
    let c = compare(64, 64, &rendered.pixels, &reference, 8);
    eprintln!("{scene_name} {sets:?}: {c:?}");
    for (channel, e) in c.mean_relative_error.iter().enumerate() {
        assert!(
            *e <= 0.05,
            "{scene_name} {sets:?}: channel {channel} mean off by {e:.4}"
        );
    }
    assert!(
        c.block_relative_l1 <= block_bound,
        "{scene_name} {sets:?}: 8x8-block relative L1 {:.4}",
        c.block_relative_l1
    );
    c
}

#[test]
fn cornell_matches_mitsuba() {
    check_against_reference("cornell", &[]);
}

#[test]
fn caustics_matches_mitsuba() {
    check_against_reference("caustics", &[]);
}

#[test]
fn large_matches_mitsuba() {
    check_against_reference("large", &[]);
}

#[test]
fn indirect_matches_mitsuba() {
    check_against_reference("indirect", &[]);
}

#[test]
fn glossy_matches_mitsuba() {
    check_against_reference("glossy", &[]);
}

/// Thin trunks and leaves: the photon map blurs across depth
/// discontinuities, so this is the hardest of the scenes (measured 0.034
/// of block L1, within the 0.04 bound, and a channel mean 2.8% off).
#[test]
fn forest_matches_mitsuba() {
    check_against_reference("forest", &[]);
}

/// Light through a small opening: the room is lit from one bright patch,
/// which the photon map blurs, and pmsim is 3.8 to 4.5% brighter than the
/// reference (channel means) with a block L1 of 0.049: within the required
/// 5% and 0.10, so held to 0.06 rather than the others' 0.04.
#[test]
fn skylight_matches_mitsuba() {
    check_against_reference_within("skylight", &[], 0.06);
}
