//! pmsim's images against Mitsuba 3 references (`scenes/*/reference_64.exr`,
//! made by `scenes/mitsuba_reference.py`). The required bounds are the mean
//! of each channel within 5% and the relative L1 error of 8x8-block mean
//! luminance at most 0.10. The tests hold the images to what is measured,
//! with a small margin: each channel's mean within 2% and the block error
//! within 0.04 ([`MEAN_BOUND`], [`BLOCK_BOUND`]; measured at most 0.7% and
//! 0.012 on `cornell`, `caustics`, `large`, `indirect` and `glossy`), except
//! the two scenes the photon map blurs, whose measured errors are above 2%:
//! `forest` (2.8%, 0.034) within 3% and 0.04, and `skylight` (4.5%, 0.049)
//! within 4.7% and 0.052. That is tight enough to notice a missing light
//! path (without the caustic map `caustics` is 4 to 6% dark).

use pmsim::image_error::compare;
use pmsim::output::read_exr;

use crate::common::{committed_scene, config, render_quiet, repo};

/// Each channel's mean relative error, at most.
const MEAN_BOUND: f64 = 0.02;
/// The 8x8-block relative L1 error of the mean luminance, at most.
const BLOCK_BOUND: f64 = 0.04;

/// Render `scene` at 64x64 with `sets` and check it against its reference,
/// to [`MEAN_BOUND`] and [`BLOCK_BOUND`].
pub fn check_against_reference(scene_name: &str, sets: &[&str]) -> pmsim::image_error::Comparison {
    check_against_reference_within(scene_name, sets, MEAN_BOUND, BLOCK_BOUND)
}

/// [`check_against_reference`] with each channel's mean held to
/// `mean_bound` and the block error to `block_bound`.
fn check_against_reference_within(
    scene_name: &str,
    sets: &[&str],
    mean_bound: f64,
    block_bound: f64,
) -> pmsim::image_error::Comparison {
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
            *e <= mean_bound,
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
/// discontinuities, so this is the hardest of the scenes: measured 0.034
/// of block L1 and channel means 1.5%, 2.8% and 0.3% off, so the means are
/// held to 3% rather than the others' 2%.
#[test]
fn forest_matches_mitsuba() {
    check_against_reference_within("forest", &[], 0.03, BLOCK_BOUND);
}

/// Light through a small opening: the room is lit from one bright patch,
/// which the photon map blurs, and pmsim is 4.5%, 4.2% and 3.8% brighter
/// than the reference (channel means) with a block L1 of 0.049: within the
/// required 5% and 0.10, and held to 4.7% and 0.052.
#[test]
fn skylight_matches_mitsuba() {
    check_against_reference_within("skylight", &[], 0.047, 0.052);
}
