//! The controller's unit tests.

use super::*;
use crate::chip::testing::Bench;
use crate::math::Color;

/// A one-pixel tile whose eye ray (answered by a mock ray caster) leaves
/// the scene, and a mock memory that acknowledges writes at once: every
/// phase of the controller in its exact cycles.
#[test]
fn a_one_pixel_tile_passes_every_phase_in_exact_cycles() {
    let bench = Bench::new(&["image.width=1", "image.height=1", "tile.size=1"]);
    let world = bench.world();
    let mut controller = Controller::new(&world, 0, 0);
    let mut links = Links::single_chip(4, 1);
    links.tiles_coming = false;
    let tile = Tile {
        index: 0,
        x0: 0,
        y0: 0,
        x1: 1,
        y1: 1,
    };
    links.assign[0]
        .push(0, TileAssignment { id: 0, tile })
        .unwrap();
    let mut states = Vec::new();
    let mut finished_at = None;
    for now in 1..30 {
        states.push(controller.tick(now, &mut links, &world).state);
        let ch = &mut links.chips[0];
        if let Some(r) = ch.eye_requests.pop(now) {
            let miss = EyeHit {
                id: r.id,
                slot: r.slot,
                point: r.point,
                state: HitPointState {
                    pixel: r.pixel,
                    sample: r.sample,
                    emitted: Color::ZERO,
                    throughput: Color::ZERO,
                    point: None,
                    direct: Color::ZERO,
                    caustic: Color::ZERO,
                    decision: CacheDecision::Record,
                },
                bounce_rays: 0,
                shadow_rays: 0,
            };
            ch.eye_hits.push(now, miss).unwrap();
        }
        if let Some(w) = ch.mem_requests[0].pop(now) {
            assert!(w.write && w.bytes == 12 && w.kind == DataKind::TileData);
            ch.mem_responses[0]
                .push(now, MemResponse { id: w.id })
                .unwrap();
        }
        if finished_at.is_none() && links.finished[0].pop(now).is_some() {
            finished_at = Some(now);
        }
    }
    use UnitState::*;
    // 1 accept; 2 send the eye ray; 3 wait for it; 4 take the hit; 5
    // decide (no hit point: no comparison, at least one cycle); 6 draw
    // (no records, no rays); 7..=10 resolve (4 cycles for the point); 11
    // write the frame buffer; 12 wait for the acknowledgement; 13 take
    // it; 14 send the tile; then idle.
    let mut want = vec![Busy, Busy, Starved];
    want.extend([Busy; 11]);
    want[11] = MemWait;
    want.extend([Idle; 15]);
    assert_eq!(states, want);
    assert_eq!(finished_at, Some(15));
    // The datapath: deciding 5, drawing 6, resolving 7..=10.
    assert_eq!(controller.stats.datapath_busy_cycles, 6);
    assert_eq!(controller.stats.tiles, 1);
}

/// A 4x1 tile of real hit points, answered by mock neighbours (the ray
/// caster and the photon gatherer compute the functional results at
/// once, every final-gather ray misses): the datapath's cycles are the
/// cost formula, term by term, with a distinct cost for each operation,
/// under both binnings. Regenerated, every pass draws every record's
/// directions again, so the draws are `bins` times the sorted ones and
/// a ray goes when the draws of its pass up to it are done. Bin first,
/// each direction is drawn once, in its bin's pass, and each cell's run
/// of samples and each look at a record in a pass is a step.
#[test]
fn the_datapath_costs_follow_the_work() {
    for binning in ["sort", "regenerate", "bin-first"] {
        datapath_costs_follow_the_work(binning);
    }
}

fn datapath_costs_follow_the_work(binning: &str) {
    let binning_key = format!("reorder.binning={binning}");
    let bench = Bench::new(&[
        &binning_key,
        "reorder.direction_bins=3",
        "image.width=32",
        "image.height=32",
        "tile.size=4",
        "final_gather.rays=4",
        "irradiance_cache.tolerance=1",
        "importance.table_theta=2",
        "importance.table_phi=4",
        "controller.decide_cycles_per_comparison=3",
        "controller.pdf_cycles_per_cell=5",
        "controller.ray_cycles=2",
        "controller.cdf_cycles_per_step=7",
        "controller.resolve_cycles_per_point=11",
        "controller.resolve_cycles_per_term=13",
    ]);
    let world = bench.world();
    let config = world.config;
    let r = &world.resolved;
    let gather = |at: &crate::render::ShadingPoint| {
        crate::render::gathers::importance_gather(
            &world.maps.global,
            at,
            config.gather.importance_k as usize,
            r.max_radius,
            r.ravg_range,
            (2, 4),
            &mut crate::photon::KnnScratch::default(),
            &mut crate::memory::NoObserver,
        )
    };
    let tile = Tile {
        index: 0,
        x0: 14,
        y0: 16,
        x1: 18,
        y1: 17,
    };

    // The work, computed as the functional renderer does.
    let mut points: Vec<HitPointState> = (14..18)
        .map(|x| {
            let e = crate::render::functional::eye_sample(
                world.scene,
                config,
                16 * 32 + x,
                0,
                &mut crate::memory::NoObserver,
            );
            e.state
        })
        .collect();
    let (ravg, tables): (Vec<f32>, Vec<Option<EnergyTable>>) = points
        .iter()
        .map(|h| {
            let g = gather(h.point.as_ref().expect("the back wall"));
            (g.ravg, Some(g.table))
        })
        .unzip();
    // The rays and their order, as the sorting renderer gives them.
    let mut sorting = config.clone();
    sorting.reorder.binning = Binning::Sort;
    let plan = crate::render::functional::plan_final_gathers(
        world.scene,
        &sorting,
        &mut points,
        &ravg,
        &tables,
        &mut Work::default(),
    );
    let terms: u64 = points
        .iter()
        .map(|h| match &h.decision {
            CacheDecision::Interpolate(used) => used.len() as u64,
            CacheDecision::Record => 0,
        })
        .sum();
    assert!(plan.comparisons > 0 && terms > 0 && !plan.rays.is_empty());
    // 8 cells, one distribution (cis-mixture); the first 2 of a point's
    // 4 rays come from the BRDF, the others search the 8-cell cdf in 3 steps.
    let decide = 3 * plan.comparisons + 5 * 8 * plan.records;
    let draw = |sample: u32| if sample < 2 { 2 } else { 2 + 7 * 3 };
    let resolve = 11 * 4 + 13 * terms;

    let mut controller = Controller::new(&world, 0, 0);
    let mut links = Links::single_chip(64, 1);
    links.tiles_coming = false;
    links.assign[0]
        .push(0, TileAssignment { id: 0, tile })
        .unwrap();
    let mut results = 0;
    let mut last_gather_read = None;
    let mut sent: Vec<(u64, u32)> = Vec::new();
    let mut finished = false;
    for now in 1..100_000 {
        controller.tick(now, &mut links, &world);
        let ch = &mut links.chips[0];
        if results == 8 && last_gather_read.is_none() && ch.gather_results.is_empty() {
            last_gather_read = Some(now);
        }
        if let Some(q) = ch.eye_requests.pop(now) {
            let e = crate::render::functional::eye_sample(
                world.scene,
                config,
                q.pixel,
                q.sample,
                &mut crate::memory::NoObserver,
            );
            let hit = EyeHit {
                id: q.id,
                slot: q.slot,
                point: q.point,
                state: e.state,
                bounce_rays: e.bounce_rays,
                shadow_rays: e.shadow_rays,
            };
            ch.eye_hits.push(now, hit).unwrap();
        }
        for queue in [&mut ch.caustic_gathers, &mut ch.importance_gathers] {
            if let Some(g) = queue.pop(now) {
                let value = match g.kind {
                    HitGatherKind::Caustic => GatherValue::Caustic(Color::ZERO),
                    HitGatherKind::Importance => GatherValue::Importance(gather(&g.at)),
                };
                let result = GatherResult {
                    id: g.id,
                    slot: g.slot,
                    point: g.point,
                    value,
                };
                ch.gather_results.push(now, result).unwrap();
                results += 1;
            }
        }
        if let Some(f) = ch.final_gather_rays.pop(now) {
            sent.push((now, f.ray.sample));
            let miss = FinalGatherMiss {
                id: f.id,
                slot: f.slot,
                point: f.ray.point,
                sample: f.ray.sample,
                bounce_rays: 0,
            };
            ch.final_gather_misses.push(now, miss).unwrap();
        }
        if let Some(w) = ch.mem_requests[0].pop(now) {
            ch.mem_responses[0]
                .push(now, MemResponse { id: w.id })
                .unwrap();
        }
        if links.finished[0].pop(now).is_some() {
            finished = true;
            break;
        }
    }
    assert!(finished);
    // When each ray may go, counted from the decision's end: sorted,
    // its own draw after the one before; regenerated, pass by pass (a
    // pass per bin over the records in order, each drawing all of a
    // record's samples), the draws since the last ray sent.
    let bins = 3;
    let mut gaps: Vec<u64> = Vec::new();
    if binning == "bin-first" {
        // The rays as the functional renderer draws them bin first.
        let plan = crate::render::functional::plan_final_gathers(
            world.scene,
            config,
            &mut points.clone(),
            &ravg,
            &tables,
            &mut Work::default(),
        );
        let samples: Vec<(u32, u32)> = plan.rays.iter().map(|r| (r.point, r.sample)).collect();
        let got: Vec<u32> = sent.iter().map(|s| s.1).collect();
        assert_eq!(got, samples.iter().map(|s| s.1).collect::<Vec<_>>());
        // One draw a sample, none again.
        assert_eq!(controller.stats.directions_drawn, plan.records * 4);
        // Each record: a draw of each of its 4 samples, a step for each of
        // its 8 cells' runs of samples and a look in each of the 3 passes.
        assert_eq!(
            controller.stats.draw_cycles,
            2 * plan.records * 4 + 7 * plan.records * (8 + 3)
        );
        // 8 cells: the photon distribution, the BRDF's tabulation and the
        // ordering by bin, each a pass over the cells.
        let decide = 3 * plan.comparisons + 5 * 8 * 3 * plan.records;
        assert_eq!(
            controller.stats.datapath_busy_cycles,
            decide + controller.stats.draw_cycles + resolve
        );
        return;
    }
    let ray_cycles: u64 = if binning == "sort" {
        gaps.extend(plan.rays.iter().map(|r| draw(r.sample)));
        gaps.iter().sum()
    } else {
        let mut record_points: Vec<u32> = plan.rays.iter().map(|r| r.point).collect();
        record_points.sort();
        record_points.dedup();
        assert_eq!(record_points.len() as u64, plan.records);
        let mut since = 0;
        let mut total = 0;
        for bin in 0..bins {
            for &point in &record_points {
                for sample in 0..4 {
                    since += draw(sample);
                    total += draw(sample);
                    let ray = plan
                        .rays
                        .iter()
                        .find(|r| r.point == point && r.sample == sample);
                    if ray.is_some_and(|r| {
                        crate::render::reorder::direction_bin(r.direction, bins) == bin
                    }) {
                        gaps.push(since);
                        since = 0;
                    }
                }
            }
        }
        assert_eq!(
            controller.stats.directions_drawn,
            bins as u64 * plan.records * 4
        );
        total
    };
    assert_eq!(controller.stats.draw_cycles, ray_cycles);
    assert_eq!(
        controller.stats.datapath_busy_cycles,
        decide + ray_cycles + resolve
    );
    // The rays left in the plan's (direction-bin) order; the decision
    // started the cycle after the last gather result was read, and each
    // ray went its draw cost after the one before (the first, after the
    // decision's last cycle). The mock read each in the cycle it was sent.
    let samples: Vec<u32> = plan.rays.iter().map(|r| r.sample).collect();
    assert_eq!(sent.iter().map(|s| s.1).collect::<Vec<_>>(), samples);
    let start = last_gather_read.expect("all gathers answered") + 1;
    let mut at = start + decide - 1;
    assert_eq!(gaps.len(), sent.len());
    for (&(cycle, sample), gap) in sent.iter().zip(gaps) {
        at += gap;
        assert_eq!(
            cycle,
            at + 1,
            "ray {sample}: sent at {at}, read a cycle later"
        );
    }
}
