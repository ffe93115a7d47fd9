//! A whole tile of the functional renderer: its front (eye rays, direct
//! light, the gathers at the hit points and the irradiance-cache decisions)
//! and its back (final-gather rays, indirect gathers and the resolve), run
//! with an observer of the queries they make. The stages they call are in
//! [`crate::render::functional`].

use crate::config::Config;
use crate::math::Color;
use crate::memory::{GatherQuery, MapRegion, NoObserver, Query, QueryObserver, Stage};
use crate::photon::{KnnScratch, PhotonMaps};
use crate::render::accumulate::{HitPointState, RecordSlots};
use crate::render::final_gather::trace_final_gather;
use crate::render::functional::{
    FinalGatherPlan, Resolved, Tile, Work, eye_sample, indirect_contribution, path_id,
    plan_final_gathers, tile_pixels,
};
use crate::render::gathers::{caustic_radiance, importance_gather};
use crate::render::importance::EnergyTable;
use crate::render::reorder::{BufferUse, ReorderStorage, hashed_order_counted};
use crate::scene::Scene;

/// What one tile gave: `(pixel index, radiance)` in scanline order, the
/// work it took and what its reorder buffers held.
pub struct TileOutput {
    pub pixels: Vec<(u32, Color)>,
    pub work: Work,
    pub storage: ReorderStorage,
}

/// Render one tile.
pub fn render_tile(scene: &Scene, maps: &PhotonMaps, config: &Config, tile: &Tile) -> TileOutput {
    render_tile_observed(scene, maps, config, tile, &mut NoObserver)
}

/// A query of hit point `h`'s work.
fn query_of(h: &HitPointState, stage: Stage, ray: u32, gather: Option<GatherQuery>) -> Query {
    Query {
        pixel: h.pixel,
        sample: h.sample,
        stage,
        ray,
        gather,
    }
}

/// The first half of a tile's work, up to the irradiance-cache decision:
/// its hit points (direct light and caustics done) and each one's
/// importance gather (`Ravg` and the energy table; `None` without a hit).
pub struct TileFront {
    pub points: Vec<HitPointState>,
    pub ravg: Vec<f32>,
    pub tables: Vec<Option<EnergyTable>>,
    pub work: Work,
}

/// The ray caster's eye rays and direct light, then the photon gatherer's
/// caustic and importance gathers, of every hit point of `tile`.
pub fn tile_front<O: QueryObserver>(
    scene: &Scene,
    maps: &PhotonMaps,
    config: &Config,
    tile: &Tile,
    obs: &mut O,
) -> TileFront {
    let width = config.image.width;
    let spp = config.eye.samples_per_pixel;
    let resolved = Resolved::new(scene, config);
    let mut work = Work::default();
    let mut scratch = KnnScratch::default();
    let query = query_of;

    // Ray caster: eye rays and direct illumination.
    let mut points: Vec<HitPointState> = Vec::new();
    for py in tile.y0..tile.y1 {
        for px in tile.x0..tile.x1 {
            for s in 0..spp {
                let pixel = py * width + px;
                obs.begin(&Query {
                    pixel,
                    sample: s,
                    stage: Stage::Eye,
                    ray: 0,
                    gather: None,
                });
                let e = eye_sample(scene, config, pixel, s, obs);
                work.eye_rays += 1;
                work.eye_bounce_rays += e.bounce_rays as u64;
                work.shadow_rays += e.shadow_rays as u64;
                work.hit_points += e.state.point.is_some() as u64;
                points.push(e.state);
            }
        }
    }

    // Photon gatherer: caustic and importance gathers at every hit point.
    let mut importance = Vec::with_capacity(points.len());
    for h in points.iter_mut() {
        let Some(p) = &h.point else {
            importance.push(None);
            continue;
        };
        let position = p.position;
        obs.begin(&query(
            h,
            Stage::Caustic,
            0,
            Some(GatherQuery {
                position,
                map: MapRegion::Caustic,
                k: config.gather.caustic_k,
            }),
        ));
        h.caustic = caustic_radiance(
            &maps.caustic,
            p,
            config.gather.caustic_k as usize,
            resolved.max_radius,
            config.gather.cone_filter_k,
            &mut scratch,
            obs,
        );
        work.caustic_gathers += 1;
        obs.begin(&query(
            h,
            Stage::Importance,
            0,
            Some(GatherQuery {
                position,
                map: MapRegion::Global,
                k: config.gather.importance_k,
            }),
        ));
        let p = h.point.as_ref().expect("checked above");
        importance.push(Some(importance_gather(
            &maps.global,
            p,
            config.gather.importance_k as usize,
            resolved.max_radius,
            resolved.ravg_range,
            (config.importance.table_theta, config.importance.table_phi),
            &mut scratch,
            obs,
        )));
        work.importance_gathers += 1;
    }

    let (ravg, tables): (Vec<f32>, Vec<Option<EnergyTable>>) = importance
        .into_iter()
        .map(|g| g.map_or((0.0, None), |g| (g.ravg, Some(g.table))))
        .unzip();
    TileFront {
        points,
        ravg,
        tables,
        work,
    }
}

/// The second half of a tile's work, once its points are decided and its
/// rays planned: the final-gather rays (ray caster), the hashed
/// reordering and the indirect gathers (photon gatherer), each result in
/// its record's slot. Returns the filled slots and the buffers' use.
pub fn tile_back<O: QueryObserver>(
    scene: &Scene,
    maps: &PhotonMaps,
    config: &Config,
    points: &[HitPointState],
    plan: FinalGatherPlan,
    work: &mut Work,
    obs: &mut O,
) -> (Vec<RecordSlots>, ReorderStorage) {
    let spp = config.eye.samples_per_pixel;
    let resolved = Resolved::new(scene, config);
    let mut scratch = KnnScratch::default();
    let query = query_of;
    let FinalGatherPlan {
        rays,
        binned,
        mut slots,
        ..
    } = plan;
    let mut storage = ReorderStorage::new(config);
    if config.reorder.bins_hold_rays() {
        for &held in &binned {
            storage.binned_rays.step(held as u64);
        }
    }

    // Ray caster: the final-gather rays.
    let mut secondary = Vec::new(); // (ray index, point)
    for (r, ray) in rays.iter().enumerate() {
        let h = &points[ray.point as usize];
        obs.begin(&query(h, Stage::FinalGather, ray.sample, None));
        let (y, segments) = trace_final_gather(
            scene,
            ray,
            path_id(h, spp),
            config.eye.max_specular_depth,
            config.seed,
            obs,
        );
        work.final_gather_rays += 1;
        work.final_gather_bounce_rays += segments as u64 - 1;
        if let Some(y) = y {
            secondary.push((r, y));
        }
    }

    // Hashed reordering, then the indirect gathers at the secondary points.
    let positions: Vec<glam::Vec3> = secondary.iter().map(|(_, y)| y.point.position).collect();
    // Without hashing the gathers go in arrival order and nothing waits.
    let mut unhashed = BufferUse::default();
    let gather_order = hashed_order_counted(
        &positions,
        resolved.hash_cell,
        config.reorder.queues(),
        config.reorder.depth(),
        if config.reorder.order.uses_hashing() {
            &mut storage.hash_queues
        } else {
            &mut unhashed
        },
    );
    for &g in &gather_order {
        let (r, y) = &secondary[g as usize];
        let ray = &rays[*r];
        obs.begin(&query(
            &points[ray.point as usize],
            Stage::Indirect,
            ray.sample,
            Some(GatherQuery {
                position: y.point.position,
                map: MapRegion::Global,
                k: config.gather.k,
            }),
        ));
        let (radiance, irradiance) = indirect_contribution(
            &maps.global,
            y,
            ray.weight,
            ray.irradiance_weight,
            config.gather.k as usize,
            resolved.max_radius,
            &mut scratch,
            obs,
        );
        work.indirect_gathers += 1;
        slots[ray.point as usize].store(ray.sample, radiance, irradiance);
    }

    storage.binned_rays.finish();
    storage.hash_queues.finish();
    (slots, storage)
}

/// [`render_tile`], telling `obs` where each query begins and every record
/// it reads, in the order the tile issues them.
pub fn render_tile_observed<O: QueryObserver>(
    scene: &Scene,
    maps: &PhotonMaps,
    config: &Config,
    tile: &Tile,
    obs: &mut O,
) -> TileOutput {
    let TileFront {
        mut points,
        ravg,
        tables,
        mut work,
    } = tile_front(scene, maps, config, tile, obs);
    // Controller: irradiance-cache decisions, then the final-gather
    // directions of the records (combined importance sampling), in
    // direction-bin order.
    let plan = plan_final_gathers(scene, config, &mut points, &ravg, &tables, &mut work);
    let (slots, storage) = tile_back(scene, maps, config, &points, plan, &mut work, obs);
    // Controller: accumulate into the tile's frame buffer.
    TileOutput {
        pixels: tile_pixels(&points, &slots, config.eye.samples_per_pixel),
        work,
        storage,
    }
}
