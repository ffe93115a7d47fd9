//! The whole frame in the functional renderer: the photon maps, then every
//! tile in parallel ([`crate::render::functional`]), or the frame-wide steps
//! of Ward's sequential cache ([`crate::render::sequential`]), gathered into
//! one image with the work it took.

use std::sync::atomic::{AtomicU64, Ordering};

use rayon::prelude::*;

use crate::config::Config;
use crate::math::Color;
use crate::photon::{PhotonMaps, trace_photon_maps};
use crate::render::functional::{Tile, Work, tiles};
use crate::render::reorder::ReorderStorage;
use crate::render::tile::{TileOutput, render_tile};
use crate::scene::Scene;

/// A rendered image and the work it took.
pub struct Rendered {
    pub width: u32,
    pub height: u32,
    /// Linear RGB, row 0 at the top.
    pub pixels: Vec<Color>,
    pub pixel_writes: crate::invariants::PixelWrites,
    pub work: Work,
    /// The reorder buffers' peak and mean bytes over the frame.
    pub storage: ReorderStorage,
}

/// Render the whole image: photon maps, then every tile.
/// `progress` is called with `(tiles done, tiles total)`.
pub fn render(scene: &Scene, config: &Config, progress: &(dyn Fn(u64, u64) + Sync)) -> Rendered {
    let maps = trace_photon_maps(scene, &config.photons, config.seed);
    render_with_maps(scene, &maps, config, progress)
}

pub fn render_with_maps(
    scene: &Scene,
    maps: &PhotonMaps,
    config: &Config,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Rendered {
    let (width, height) = (config.image.width, config.image.height);
    let all = tiles(width, height, config.tile.size);
    if config.irradiance_cache.sequential() {
        return render_sequential(scene, maps, config, &all, progress);
    }
    let total = all.len() as u64;
    let done = AtomicU64::new(0);
    let results: Vec<TileOutput> = all
        .par_iter()
        .map(|tile| {
            // Interrupted: the caller discards the image; finish quickly.
            if crate::interrupt::interrupted() {
                return TileOutput {
                    pixels: Vec::new(),
                    work: Work::default(),
                    storage: ReorderStorage::new(config),
                };
            }
            let r = render_tile(scene, maps, config, tile);
            progress(done.fetch_add(1, Ordering::Relaxed) + 1, total);
            r
        })
        .collect();
    let pixels = results.iter().flat_map(|t| t.pixels.iter().copied());
    let tiles = results.iter().map(|t| (&t.work, &t.storage));
    assemble(config, maps, pixels, tiles)
}

/// [`render_with_maps`] under Ward's sequential cache
/// ([`crate::render::sequential`]).
fn render_sequential(
    scene: &Scene,
    maps: &PhotonMaps,
    config: &Config,
    all: &[Tile],
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Rendered {
    let (resolved, decided) = crate::render::sequential::render_frame(scene, maps, config, all);
    progress(all.len() as u64, all.len() as u64);
    let tiles = decided.iter().map(|t| (&t.work, &t.storage));
    assemble(config, maps, resolved, tiles)
}

/// The image from its `(pixel index, radiance)`s, and the work and reorder
/// storage of its tiles (one item per tile put into the image), with the
/// photon maps' work.
fn assemble<'t>(
    config: &Config,
    maps: &PhotonMaps,
    pixels: impl IntoIterator<Item = (u32, Color)>,
    tiles: impl Iterator<Item = (&'t Work, &'t ReorderStorage)>,
) -> Rendered {
    let (width, height) = (config.image.width, config.image.height);
    let mut image = vec![Color::ZERO; (width * height) as usize];
    let mut pixel_writes = crate::invariants::PixelWrites::new(image.len());
    let mut work = Work::default();
    let mut storage = ReorderStorage::new(config);
    work.add_photons(maps);
    for (p, c) in pixels {
        image[p as usize] = c;
        pixel_writes.record(p);
    }
    for (w, s) in tiles {
        pixel_writes.record_tile();
        work.add(w);
        storage.add(s);
    }
    Rendered {
        width,
        height,
        pixels: image,
        pixel_writes,
        work,
        storage,
    }
}
