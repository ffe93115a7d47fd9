//! The functional (untimed) renderer: the chip's algorithm, tile by tile.
//!
//! Per tile, as the seed orders it: eye rays and direct light (ray caster);
//! caustic and importance gathers (photon gatherer); irradiance-cache
//! decisions and final-gather directions by combined importance sampling
//! (controller); direction-bin reordering; final-gather rays (ray caster);
//! hashed reordering and indirect gathers (photon gatherer); accumulation
//! into the tile's frame buffer (controller). Every tile's result depends
//! only on its own counter-based random streams, so the frame
//! ([`crate::render::frame`]) runs them in parallel. This file holds the
//! stages and what they pass on; [`crate::render::tile`] runs a whole tile.

use serde::Serialize;

use crate::config::{Binning, Config};
use crate::math::Color;
use crate::memory::MemoryObserver;
use crate::photon::{KnnScratch, PhotonMap, PhotonMaps};
use crate::render::accumulate::{HitPointState, RecordSlots, pixel_averages, resolve_tile};
use crate::render::direct::direct_lighting;
use crate::render::eye::trace_eye;
use crate::render::final_gather::{FinalGatherRay, RecordDraws, SecondaryPoint, TilePasses};
use crate::render::gathers::indirect_radiance;
use crate::render::importance::EnergyTable;
use crate::render::irradiance_cache::{CacheCandidate, CacheDecision, plan_tile};
use crate::render::reorder::binned_order;
use crate::rng::{Domain, Rng};
use crate::scene::Scene;

/// Counts of the work done (the `"work"` object of `report.json`).
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, schemars::JsonSchema)]
pub struct Work {
    pub photon_rays: u64,
    pub global_photons_emitted: u64,
    pub global_photons_stored: u64,
    pub caustic_photons_emitted: u64,
    pub caustic_photons_stored: u64,
    /// Primary eye rays (one per pixel sample).
    pub eye_rays: u64,
    /// Eye-ray segments after mirror/glass bounces.
    pub eye_bounce_rays: u64,
    pub shadow_rays: u64,
    /// Hit points: eye samples that reached a non-specular surface.
    pub hit_points: u64,
    pub caustic_gathers: u64,
    pub importance_gathers: u64,
    /// Hit points that final-gather (all of them with irradiance caching off).
    pub irradiance_records: u64,
    /// Hit points that interpolate from records.
    pub interpolated_points: u64,
    pub final_gather_rays: u64,
    /// Final-gather segments after mirror/glass bounces.
    pub final_gather_bounce_rays: u64,
    /// Gathers at secondary points `y_i`.
    pub indirect_gathers: u64,
}

impl Work {
    pub fn add(&mut self, o: &Work) {
        self.eye_rays += o.eye_rays;
        self.eye_bounce_rays += o.eye_bounce_rays;
        self.shadow_rays += o.shadow_rays;
        self.hit_points += o.hit_points;
        self.caustic_gathers += o.caustic_gathers;
        self.importance_gathers += o.importance_gathers;
        self.irradiance_records += o.irradiance_records;
        self.interpolated_points += o.interpolated_points;
        self.final_gather_rays += o.final_gather_rays;
        self.final_gather_bounce_rays += o.final_gather_bounce_rays;
        self.indirect_gathers += o.indirect_gathers;
    }

    pub(crate) fn add_photons(&mut self, maps: &PhotonMaps) {
        self.photon_rays = maps.rays;
        self.global_photons_emitted = maps.global.emitted;
        self.global_photons_stored = maps.global.len() as u64;
        self.caustic_photons_emitted = maps.caustic.emitted;
        self.caustic_photons_stored = maps.caustic.len() as u64;
    }
}

/// A rectangle of pixels handed out as one unit of work.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Tile {
    pub index: u32,
    pub x0: u32,
    pub y0: u32,
    pub x1: u32,
    pub y1: u32,
}

/// The image's tiles in scanline order.
pub fn tiles(width: u32, height: u32, size: u32) -> Vec<Tile> {
    let mut out = Vec::new();
    for y0 in (0..height).step_by(size as usize) {
        for x0 in (0..width).step_by(size as usize) {
            out.push(Tile {
                index: out.len() as u32,
                x0,
                y0,
                x1: (x0 + size).min(width),
                y1: (y0 + size).min(height),
            });
        }
    }
    out
}

/// Scale-dependent parameters resolved against a scene.
#[derive(Clone, Copy, Debug)]
pub struct Resolved {
    pub max_radius: f32,
    pub ravg_range: (f32, f32),
    pub hash_cell: f32,
}

impl Resolved {
    pub fn new(scene: &Scene, config: &Config) -> Self {
        let d = scene.diagonal();
        Resolved {
            max_radius: config.gather.max_radius_rel * d,
            ravg_range: (
                config.irradiance_cache.min_radius_rel * d,
                config.irradiance_cache.max_radius_rel * d,
            ),
            hash_cell: config.reorder.hash_cell_rel * d,
        }
    }
}

/// The irradiance-cache decision of every hit point of a tile (in place);
/// `ravg[i]` is hit point `i`'s `Ravg` (ignored for points without a hit).
/// Returns the comparisons the decision made.
pub fn decide_tile(points: &mut [HitPointState], ravg: &[f32], config: &Config) -> u64 {
    let with_point: Vec<u32> = (0..points.len() as u32)
        .filter(|&i| points[i as usize].point.is_some())
        .collect();
    let candidates: Vec<CacheCandidate> = with_point
        .iter()
        .map(|&i| {
            let p = points[i as usize].point.as_ref().expect("filtered");
            CacheCandidate {
                position: p.position,
                normal: p.normal,
                ravg: ravg[i as usize],
                must_record: p.bsdf.is_glossy(),
            }
        })
        .collect();
    let plan = plan_tile(
        &candidates,
        config.irradiance_cache.enabled,
        config.irradiance_cache.tolerance,
    );
    // The plan indexes candidates; translate to hit-point indices.
    for (slot, decision) in plan.decisions.into_iter().enumerate() {
        points[with_point[slot] as usize].decision = match decision {
            CacheDecision::Record => CacheDecision::Record,
            CacheDecision::Interpolate(used) => CacheDecision::Interpolate(
                used.into_iter()
                    .map(|(r, w)| (with_point[r as usize], w))
                    .collect(),
            ),
        };
    }
    plan.comparisons
}

/// What one eye sample gave: the hit point (with its direct light) and
/// the rays beyond the primary one it took.
pub struct EyeSample {
    pub state: HitPointState,
    /// Ray segments after the first (mirror and glass bounces).
    pub bounce_rays: u32,
    pub shadow_rays: u32,
}

/// The ray caster's stage for sample `sample` of pixel `pixel`: the eye
/// ray through mirrors and glass, then the shadow rays at its hit point.
pub fn eye_sample<O: MemoryObserver>(
    scene: &Scene,
    config: &Config,
    pixel: u32,
    sample: u32,
    observer: &mut O,
) -> EyeSample {
    let (width, height) = (config.image.width, config.image.height);
    let eye = trace_eye(
        scene,
        width,
        height,
        pixel % width,
        pixel / width,
        sample,
        config.eye.samples_per_pixel,
        config.eye.max_specular_depth,
        config.seed,
        observer,
    );
    let mut direct = Color::ZERO;
    let mut shadow_rays = 0;
    if let Some(p) = &eye.point {
        let mut rng = Rng::new(config.seed, Domain::Direct, pixel as u64, sample as u64);
        (direct, shadow_rays) =
            direct_lighting(scene, p, config.direct.shadow_rays, &mut rng, observer);
    }
    EyeSample {
        state: HitPointState {
            pixel,
            sample,
            emitted: eye.emitted,
            throughput: eye.throughput,
            point: eye.point,
            direct,
            caustic: Color::ZERO,
            decision: CacheDecision::Record,
        },
        bounce_rays: eye.segments - 1,
        shadow_rays,
    }
}

/// The final-gather work of a tile, decided: its rays in emission
/// (direction-bin) order, and an empty result slot per record.
pub struct FinalGatherPlan {
    pub rays: Vec<FinalGatherRay>,
    /// [rays] Rays in the direction bins when each ray of `rays` is sent
    /// (itself included): what the chip's bins hold (none when the bins
    /// are regenerated).
    pub binned: Vec<u32>,
    pub slots: Vec<RecordSlots>,
    /// Hit points that are irradiance records.
    pub records: u64,
    /// Comparisons the irradiance-cache decision made.
    pub comparisons: u64,
}

/// The controller's glue between the gathers at `x` and the final gathers:
/// irradiance-cache decisions over the tile (in place), then the rays of
/// every record by combined importance sampling, in direction-bin order
/// (see [`order_rays`]).
/// `ravg[i]` and `tables[i]` are hit point `i`'s importance gather (`None`
/// without a hit). Counts records and interpolated points into `work`.
pub fn plan_final_gathers(
    scene: &Scene,
    config: &Config,
    points: &mut [HitPointState],
    ravg: &[f32],
    tables: &[Option<EnergyTable>],
    work: &mut Work,
) -> FinalGatherPlan {
    let comparisons = decide_tile(points, ravg, config);
    let mut plan = plan_rays(scene, config, points, tables, work);
    plan.comparisons = comparisons;
    plan
}

/// The records of a tile whose points are decided: each one's draws (its
/// pdf and stream), in hit-point order, and an empty result slot per
/// record (a default slot elsewhere).
pub struct TileRecords {
    pub draws: Vec<RecordDraws>,
    pub slots: Vec<RecordSlots>,
}

/// The records of a tile whose points are decided ([`TileRecords`]).
/// Counts records and interpolated points into `work`.
pub fn tile_records(
    config: &Config,
    points: &[HitPointState],
    tables: &[Option<EnergyTable>],
    work: &mut Work,
) -> TileRecords {
    let mut draws = Vec::new();
    let mut slots: Vec<RecordSlots> = vec![RecordSlots::default(); points.len()];
    for (i, h) in points.iter().enumerate() {
        if h.point.is_none() {
            continue;
        }
        match h.decision {
            CacheDecision::Record => {
                work.irradiance_records += 1;
                slots[i] = RecordSlots::new(config.final_gather.rays);
                let table = tables[i].as_ref().expect("a hit point has its gather");
                draws.push(RecordDraws::new(config, i as u32, h, table));
            }
            CacheDecision::Interpolate(_) => work.interpolated_points += 1,
        }
    }
    TileRecords { draws, slots }
}

/// The rays of `draws` in emission order, and what the direction bins
/// hold as each leaves (see [`FinalGatherPlan::binned`]).
///
/// `reorder.binning = regenerate` and `bin-first`: one pass per bin
/// ([`TilePasses`]), regenerated ones drawing every record's directions
/// again and keeping those in the pass's bin, bin-first ones drawing
/// once the directions whose bin is the pass's; nothing waits. `sort`:
/// each ray drawn once, in generation order, and appended to its bin,
/// which is sent when full (`reorder.bin_depth` rays, the bins' share of
/// `reorder.storage_kib` for one of the tiles in flight) or at the end.
/// Unbounded, `sort` and `regenerate` give the same order.
pub fn order_rays(
    scene: &Scene,
    config: &Config,
    draws: Vec<RecordDraws>,
) -> (Vec<FinalGatherRay>, Vec<u32>) {
    let bins = config.reorder.bins();
    if config.reorder.binning != Binning::Sort {
        let mut passes = TilePasses::new(config, draws, bins).expect("the binning makes passes");
        let rays = passes.drain(scene);
        let held = vec![0; rays.len()];
        return (rays, held);
    }
    let rays: Vec<FinalGatherRay> = draws.iter().flat_map(|d| d.all(scene, config)).collect();
    let dirs: Vec<glam::Vec3> = rays.iter().map(|r| r.direction).collect();
    let binned = binned_order(
        &dirs,
        bins,
        config.reorder.bin_depth(config.controller.tiles_in_flight),
    );
    let held = if config.reorder.order.uses_bins() {
        binned.held
    } else {
        // Without bins a ray is cast as it is drawn: nothing waits.
        vec![0; rays.len()]
    };
    (
        binned.order.iter().map(|&i| rays[i as usize]).collect(),
        held,
    )
}

/// The rays of every record of a tile whose points are decided, ordered
/// by direction bins (see [`plan_final_gathers`]); `comparisons` is 0.
pub fn plan_rays(
    scene: &Scene,
    config: &Config,
    points: &[HitPointState],
    tables: &[Option<EnergyTable>],
    work: &mut Work,
) -> FinalGatherPlan {
    let TileRecords { draws, slots } = tile_records(config, points, tables, work);
    let records = draws.len() as u64;
    let (rays, binned) = order_rays(scene, config, draws);
    FinalGatherPlan {
        rays,
        binned,
        slots,
        records,
        comparisons: 0,
    }
}

/// The key of the random stream of glass choices along the final-gather
/// rays of hit point `h`.
pub fn path_id(h: &HitPointState, samples_per_pixel: u32) -> u64 {
    h.pixel as u64 * samples_per_pixel as u64 + h.sample as u64
}

/// The indirect gather at the secondary point `y` of a final-gather ray of
/// BRDF weight `weight`: `(contribution to the pixel, contribution to the
/// record's irradiance)`.
#[allow(clippy::too_many_arguments)]
pub fn indirect_contribution<O: MemoryObserver>(
    map: &PhotonMap,
    y: &SecondaryPoint,
    weight: Color,
    irradiance_weight: f32,
    k: usize,
    max_radius: f32,
    scratch: &mut KnnScratch,
    observer: &mut O,
) -> (Color, Color) {
    let l = y.throughput * indirect_radiance(map, &y.point, k, max_radius, scratch, observer);
    (weight * l, l * irradiance_weight)
}

/// A resolved tile's pixels: `(pixel index, radiance)` in scanline order,
/// from its hit points and the final-gather results in `slots`.
pub fn tile_pixels(
    points: &[HitPointState],
    slots: &[RecordSlots],
    samples_per_pixel: u32,
) -> Vec<(u32, Color)> {
    let radiance = resolve_tile(points, slots);
    let averages = pixel_averages(&radiance, samples_per_pixel);
    points
        .chunks(samples_per_pixel as usize)
        .zip(averages)
        .map(|(c, color)| (c[0].pixel, color))
        .collect()
}
