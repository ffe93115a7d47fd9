//! The image depends on the inputs and the seed only: not on threads, the
//! reorderings, or (with irradiance caching off) the tile size.

use pmsim::output::image_digest;
use pmsim::scene::load_embedded_cornell;

use crate::common::{config, render_quiet};

const SMALL: &[&str] = &[
    "image.width=32",
    "image.height=24",
    "photons.global=20000",
    "final_gather.rays=16",
];

fn digest(sets: &[&str], threads: usize) -> String {
    let scene = load_embedded_cornell().unwrap();
    let mut all = SMALL.to_vec();
    all.extend_from_slice(sets);
    let c = config(&all);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    image_digest(&pool.install(|| render_quiet(&scene, &c)).pixels)
}

#[test]
fn same_image_whatever_the_thread_count() {
    assert_eq!(digest(&[], 1), digest(&[], 2));
    assert_eq!(digest(&[], 1), digest(&[], 5));
}

#[test]
fn reorderings_change_the_order_of_work_not_the_image() {
    let reference = digest(&["reorder.direction_bins=1", "reorder.hash_queues=1"], 2);
    for sets in [
        &["reorder.direction_bins=64", "reorder.hash_queues=1"][..],
        &[
            "reorder.direction_bins=1",
            "reorder.hash_queues=256",
            "reorder.queue_depth=4",
        ],
        &[
            "reorder.direction_bins=7",
            "reorder.hash_queues=13",
            "reorder.queue_depth=1000",
        ],
    ] {
        assert_eq!(digest(sets, 2), reference, "{sets:?}");
    }
}

#[test]
fn without_irradiance_caching_the_tile_size_does_not_matter() {
    let off = "irradiance_cache.enabled=false";
    assert_eq!(
        digest(&[off, "tile.size=8"], 2),
        digest(&[off, "tile.size=13"], 2)
    );
}

#[test]
fn the_seed_changes_the_image() {
    assert_ne!(digest(&["seed=1"], 2), digest(&["seed=2"], 2));
}
