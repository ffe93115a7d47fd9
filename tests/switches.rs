//! Each part of the algorithm can be switched, and the switch takes effect.

use pmsim::output::image_digest;
use pmsim::scene::load_embedded_cornell;

use crate::common::{config, render_quiet};
use crate::validation::check_against_reference;

#[test]
fn irradiance_caching_off_makes_every_hit_point_a_record() {
    let scene = load_embedded_cornell().unwrap();
    let base = ["image.width=64", "image.height=64", "photons.global=20000"];
    let on = render_quiet(&scene, &config(&base));
    let mut off_sets = base.to_vec();
    off_sets.push("irradiance_cache.enabled=false");
    let off = render_quiet(&scene, &config(&off_sets));
    assert_eq!(off.work.irradiance_records, off.work.hit_points);
    assert_eq!(off.work.interpolated_points, 0);
    assert_eq!(
        on.work.irradiance_records + on.work.interpolated_points,
        on.work.hit_points
    );
    assert!(
        on.work.irradiance_records * 2 < on.work.hit_points,
        "{:?}",
        on.work
    );
    assert!(on.work.final_gather_rays * 2 < off.work.final_gather_rays);
    // A looser tolerance interpolates more.
    let mut loose = base.to_vec();
    loose.push("irradiance_cache.tolerance=0.5");
    assert!(
        render_quiet(&scene, &config(&loose))
            .work
            .irradiance_records
            < on.work.irradiance_records
    );
}

#[test]
fn every_configuration_of_the_algorithm_matches_mitsuba() {
    check_against_reference(
        "cornell",
        &["irradiance_cache.enabled=false", "final_gather.rays=32"],
    );
    for sampling in ["brdf", "photon", "cis-product"] {
        let s = format!("sampling={sampling}");
        check_against_reference("cornell", &[&s]);
    }
}

#[test]
fn sampling_strategies_are_different_estimators() {
    let scene = load_embedded_cornell().unwrap();
    let digests: Vec<String> = ["brdf", "photon", "cis-mixture", "cis-product"]
        .iter()
        .map(|s| {
            let set = format!("sampling={s}");
            let c = config(&[
                "image.width=16",
                "image.height=16",
                "photons.global=20000",
                &set,
            ]);
            image_digest(&render_quiet(&scene, &c).pixels)
        })
        .collect();
    for i in 0..digests.len() {
        for j in i + 1..digests.len() {
            assert_ne!(digests[i], digests[j]);
        }
    }
}

#[test]
fn work_counts_balance() {
    let scene = load_embedded_cornell().unwrap();
    let r = render_quiet(
        &scene,
        &config(&[
            "image.width=32",
            "image.height=32",
            "eye.samples_per_pixel=2",
        ]),
    );
    let w = &r.work;
    assert_eq!(w.eye_rays, 32 * 32 * 2);
    assert_eq!(w.caustic_gathers, w.hit_points);
    assert_eq!(w.importance_gathers, w.hit_points);
    assert!(w.final_gather_rays <= w.irradiance_records * 128);
    assert!(w.indirect_gathers <= w.final_gather_rays);
    assert!(w.shadow_rays <= w.hit_points * 16);
    assert_eq!(
        w.caustic_photons_stored, 0,
        "the Cornell box has no mirrors or glass"
    );
    assert!(w.global_photons_stored >= 100_000);
}
