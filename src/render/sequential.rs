//! Ward's sequential irradiance cache over the whole image
//! (`irradiance_cache.kind = sequential`): the baseline whose sequential
//! dependency the seed's per-tile cache removes.
//!
//! Hit points are visited in scanline order over the whole image (pixel,
//! then sample). A point becomes a record unless some record before it,
//! anywhere in the image, has Ward's weight `w > 1/a`; otherwise it
//! interpolates from every such earlier record, weighted by `w` (Ward
//! 1988: a point sees only the records that exist when it is reached).
//! Glossy points are always records, as in the per-tile cache. `Ravg`
//! stands in for Ward's `R_i` in both kinds, so the decisions need no
//! final gather and can be made before any, for the whole frame.
//!
//! The frame is rendered in three steps: every tile's first half (eye rays,
//! direct light, the gathers at `x`), the decisions over the frame, then
//! every tile's final gathers; the points that interpolate are resolved
//! once all records are known, since a record may lie in a later tile.
//! The chip cannot do this (its tiles run independently), so timing mode
//! refuses it.
//!
//! Records are found through a uniform grid of cell `a x` the largest
//! `Ravg`: a record can only be used within `a R_i` of its position (the
//! angular term of `w` is never negative), so the 27 cells around a point
//! hold every record it can use.

use std::collections::HashMap;

use glam::Vec3;
use rayon::prelude::*;

use crate::config::Config;
use crate::math::Color;
use crate::memory::{NoObserver, QueryObserver};
use crate::photon::PhotonMaps;
use crate::render::accumulate::{HitPointState, RecordSlots, pixel_averages};
use crate::render::functional::{Tile, Work, plan_rays};
use crate::render::irradiance_cache::{CacheDecision, ward_weight};
use crate::render::reorder::ReorderStorage;
use crate::render::tile::{TileFront, tile_back, tile_front};
use crate::scene::Scene;

/// The frame-wide decision of one hit point.
#[derive(Clone, Debug, PartialEq)]
pub enum FrameDecision {
    /// No surface hit: nothing to decide.
    NoHit,
    /// Record number `id` of the frame.
    Record(u32),
    /// Interpolates from records `(id, w)`, in id order.
    Interpolate(Vec<(u32, f32)>),
}

/// The decisions of a whole frame, by tile and hit point.
pub struct FrameCache {
    pub decisions: Vec<Vec<FrameDecision>>,
    pub records: u32,
    /// Ward's weights computed.
    pub comparisons: u64,
}

impl FrameCache {
    /// Decide every hit point of `tiles` (the first halves are computed
    /// here, in parallel, and dropped).
    pub fn new(scene: &Scene, maps: &PhotonMaps, config: &Config, tiles: &[Tile]) -> Self {
        let fronts: Vec<TileFront> = tiles
            .par_iter()
            .map(|t| tile_front(scene, maps, config, t, &mut NoObserver))
            .collect();
        decide_frame(&fronts, config, scene.diagonal())
    }
}

fn cell_of(p: Vec3, cell: f32) -> (i32, i32, i32) {
    let c = (p / cell).floor();
    (c.x as i32, c.y as i32, c.z as i32)
}

/// Ward's sequential decisions over the hit points of `fronts`, in
/// scanline order of the image.
pub fn decide_frame(fronts: &[TileFront], config: &Config, diagonal: f32) -> FrameCache {
    let ic = &config.irradiance_cache;
    let mut decisions: Vec<Vec<FrameDecision>> = fronts
        .iter()
        .map(|f| {
            f.points
                .iter()
                .map(|h| {
                    if h.point.is_some() {
                        FrameDecision::Record(0)
                    } else {
                        FrameDecision::NoHit
                    }
                })
                .collect()
        })
        .collect();
    // Every hit point, in scanline order of the image.
    let mut order: Vec<(u32, u32, u32, u32)> = Vec::new(); // pixel, sample, tile, point
    for (t, f) in fronts.iter().enumerate() {
        for (i, h) in f.points.iter().enumerate() {
            if h.point.is_some() {
                order.push((h.pixel, h.sample, t as u32, i as u32));
            }
        }
    }
    order.sort_unstable();
    let threshold = 1.0 / ic.tolerance;
    let cell = (ic.tolerance * ic.max_radius_rel * diagonal).max(f32::MIN_POSITIVE);
    let mut grid: HashMap<(i32, i32, i32), Vec<u32>> = HashMap::new();
    let mut records: Vec<(Vec3, Vec3, f32)> = Vec::new();
    let mut comparisons = 0u64;
    for &(_, _, t, i) in &order {
        let front = &fronts[t as usize];
        let p = front.points[i as usize].point.as_ref().expect("a hit");
        let (x, n) = (p.position, p.normal);
        let mut used: Vec<(u32, f32)> = Vec::new();
        if ic.enabled && !p.bsdf.is_glossy() {
            let (cx, cy, cz) = cell_of(x, cell);
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        let Some(ids) = grid.get(&(cx + dx, cy + dy, cz + dz)) else {
                            continue;
                        };
                        for &id in ids {
                            let (xi, ni, ri) = records[id as usize];
                            comparisons += 1;
                            let w = ward_weight(x, n, xi, ni, ri);
                            if w > threshold {
                                used.push((id, w.min(1e6)));
                            }
                        }
                    }
                }
            }
        }
        decisions[t as usize][i as usize] = if used.is_empty() {
            let id = records.len() as u32;
            let ravg = front.ravg[i as usize];
            records.push((x, n, ravg));
            grid.entry(cell_of(x, cell)).or_default().push(id);
            FrameDecision::Record(id)
        } else {
            used.sort_unstable_by_key(|u| u.0);
            FrameDecision::Interpolate(used)
        };
    }
    FrameCache {
        decisions,
        records: records.len() as u32,
        comparisons,
    }
}

/// A tile rendered under the frame's decisions, not yet resolved.
pub struct DecidedTile {
    pub index: usize,
    pub points: Vec<HitPointState>,
    pub slots: Vec<RecordSlots>,
    pub work: Work,
    pub storage: ReorderStorage,
}

/// Tile `tiles[index]`'s work under the frame's decisions: its first half
/// again (telling `obs`), then the final gathers of its records.
pub fn tile_sequential<O: QueryObserver>(
    scene: &Scene,
    maps: &PhotonMaps,
    config: &Config,
    tile: &Tile,
    index: usize,
    frame: &FrameCache,
    obs: &mut O,
) -> DecidedTile {
    let TileFront {
        mut points,
        tables,
        mut work,
        ..
    } = tile_front(scene, maps, config, tile, obs);
    for (h, d) in points.iter_mut().zip(&frame.decisions[index]) {
        h.decision = match d {
            FrameDecision::Interpolate(_) => CacheDecision::Interpolate(Vec::new()),
            _ => CacheDecision::Record,
        };
    }
    let plan = plan_rays(scene, config, &points, &tables, &mut work);
    let (slots, storage) = tile_back(scene, maps, config, &points, plan, &mut work, obs);
    DecidedTile {
        index,
        points,
        slots,
        work,
        storage,
    }
}

/// The pixels `(index, radiance)` of every decided tile, once every
/// record's irradiance is known.
pub fn resolve_frame(
    frame: &FrameCache,
    tiles: &[DecidedTile],
    samples_per_pixel: u32,
) -> Vec<(u32, Color)> {
    let mut irradiance = vec![Color::ZERO; frame.records as usize];
    for t in tiles {
        for (i, d) in frame.decisions[t.index].iter().enumerate() {
            if let FrameDecision::Record(id) = d {
                irradiance[*id as usize] = t.slots[i].sums().1;
            }
        }
    }
    let mut out = Vec::new();
    for t in tiles {
        let radiance: Vec<Color> = t
            .points
            .iter()
            .zip(&frame.decisions[t.index])
            .enumerate()
            .map(|(i, (h, d))| {
                let Some(point) = &h.point else {
                    return h.emitted;
                };
                let indirect = match d {
                    FrameDecision::Interpolate(used) => {
                        let mut e = Color::ZERO;
                        let mut w_sum = 0.0;
                        for &(id, w) in used {
                            e += irradiance[id as usize] * w;
                            w_sum += w;
                        }
                        point.bsdf.diffuse_albedo() * std::f32::consts::FRAC_1_PI * (e / w_sum)
                    }
                    _ => t.slots[i].sums().0,
                };
                h.emitted + h.throughput * (h.direct + h.caustic + indirect)
            })
            .collect();
        let averages = pixel_averages(&radiance, samples_per_pixel);
        out.extend(
            t.points
                .chunks(samples_per_pixel as usize)
                .zip(averages)
                .map(|(c, color)| (c[0].pixel, color)),
        );
    }
    out
}

/// The whole frame under the sequential cache, in the functional renderer.
pub fn render_frame(
    scene: &Scene,
    maps: &PhotonMaps,
    config: &Config,
    tiles: &[Tile],
) -> (Vec<(u32, Color)>, Vec<DecidedTile>) {
    let frame = FrameCache::new(scene, maps, config, tiles);
    let decided: Vec<DecidedTile> = tiles
        .par_iter()
        .enumerate()
        .map(|(i, t)| tile_sequential(scene, maps, config, t, i, &frame, &mut NoObserver))
        .collect();
    (
        resolve_frame(&frame, &decided, config.eye.samples_per_pixel),
        decided,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// On a small box with small tiles and four samples per pixel, both
    /// caches reuse records (fewer records than hit points), and the
    /// sequential cache makes strictly fewer than the per-tile one: its
    /// records reach across tiles (measured: 733 against 756 of 954 hit
    /// points). With caching off every hit point is a record.
    #[test]
    fn sequential_records_are_fewer_than_per_tile_ones() {
        let scene = crate::scene::load_embedded_cornell().unwrap();
        let mut b = crate::ConfigBuilder::new();
        for s in [
            "image.width=16",
            "image.height=16",
            "tile.size=4",
            "eye.samples_per_pixel=4",
            "photons.global=3000",
        ] {
            b.set(s).unwrap();
        }
        let config = b.build().unwrap();
        let maps = crate::photon::trace_photon_maps(&scene, &config.photons, config.seed);
        let tiles = crate::render::functional::tiles(16, 16, 4);
        let frame = FrameCache::new(&scene, &maps, &config, &tiles);
        let per_tile: u64 = tiles
            .iter()
            .map(|t| {
                crate::render::tile::render_tile(&scene, &maps, &config, t)
                    .work
                    .irradiance_records
            })
            .sum();
        // Jittered samples at the border may miss the box.
        let hit_points = frame
            .decisions
            .iter()
            .flatten()
            .filter(|d| **d != FrameDecision::NoHit)
            .count() as u64;
        eprintln!(
            "records: sequential {}, per-tile {per_tile}, of {hit_points}",
            frame.records
        );
        assert!(
            frame.records > 0 && (frame.records as u64) < per_tile && per_tile < hit_points,
            "sequential {} against per-tile {per_tile}, of {hit_points} hit points",
            frame.records
        );
        let mut off = config.clone();
        off.irradiance_cache.enabled = false;
        let all = FrameCache::new(&scene, &maps, &off, &tiles);
        assert_eq!(all.records as u64, hit_points);
    }
}
