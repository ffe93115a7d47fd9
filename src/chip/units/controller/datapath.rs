//! The controller's tile datapath: irradiance-cache decisions, the draws
//! of a tile's final-gather rays (one pass per direction bin when
//! regenerating), the resolve of a finished tile, and the storage its tiles
//! hold.

use super::*;

impl Controller {
    /// The tile datapath.
    pub(super) fn datapath_tick(
        &mut self,
        now: u64,
        world: &World,
        ports: &mut ControllerPorts,
    ) -> DatapathStep {
        let config = world.config;
        let c = &config.controller;
        let mut started = false;
        if let Datapath::Free = self.datapath {
            if let Some(slot) = self.oldest(Phase::ReadyToResolve) {
                let r = self.record(slot);
                r.phase = Phase::Resolving;
                let cycles = r.points.len() as u64 * c.resolve_cycles_per_point as u64
                    + r.interpolation_terms * c.resolve_cycles_per_term as u64;
                self.datapath = Datapath::Resolving(slot, now + cycles.max(1));
            } else if let Some(slot) = self.oldest(Phase::ReadyToDecide) {
                let (comparisons, records) = self.decide(slot, world);
                self.record(slot).phase = Phase::Sampling;
                let cycles = comparisons * c.decide_cycles_per_comparison as u64
                    + records * self.pdf_cells * c.pdf_cycles_per_cell as u64;
                self.datapath = Datapath::Deciding(slot, now + cycles.max(1));
            } else {
                return DatapathStep::Nothing;
            }
            started = true;
        }
        self.stats.datapath_busy_cycles += 1;
        let waiting = if started {
            DatapathStep::Moved
        } else {
            DatapathStep::Working
        };
        match self.datapath {
            Datapath::Free => unreachable!("started above"),
            Datapath::Deciding(slot, until) => {
                if until > now + 1 {
                    return waiting;
                }
                let draw = self.next_draw(slot, world).max(1);
                self.datapath = Datapath::Drawing(slot, now + draw);
                DatapathStep::Moved
            }
            Datapath::Resolving(slot, until) => {
                if until > now + 1 {
                    return waiting;
                }
                self.resolve(slot, config);
                self.datapath = Datapath::Free;
                DatapathStep::Moved
            }
            Datapath::Drawing(slot, next) => {
                if next > now {
                    return waiting;
                }
                let spp = config.eye.samples_per_pixel;
                let Some(ray) = self.record(slot).rays.waiting() else {
                    self.finish_drawing(slot);
                    return DatapathStep::Moved;
                };
                if !ports.final_gather_rays.can_push(now) {
                    self.stats.datapath_busy_cycles -= 1;
                    return DatapathStep::Blocked;
                }
                let id = self.id();
                let r = self.records[slot as usize].as_mut().expect("a live record");
                let pixel = r.points[ray.point as usize].pixel;
                let request = FinalGatherRequest {
                    id,
                    slot,
                    path_id: path_id(&r.points[ray.point as usize], spp),
                    ray,
                };
                self.core
                    .flow
                    .mark(now, pixel, id, FlowPhase::Start, "final-gather ray");
                ports
                    .final_gather_rays
                    .push(now, request)
                    .expect("checked not full");
                r.rays_outstanding += 1;
                r.rays.sent();
                let draw = self.next_draw(slot, world);
                if draw == 0 {
                    // Nothing left to draw: the last ray is out.
                    self.finish_drawing(slot);
                } else {
                    self.datapath = Datapath::Drawing(slot, now + draw);
                }
                DatapathStep::Moved
            }
        }
    }

    /// All of `slot`'s rays are drawn and sent: its pdfs are freed.
    pub(super) fn finish_drawing(&mut self, slot: Slot) {
        let r = self.record(slot);
        r.phase = Phase::Gathering;
        r.drawing_records = 0;
        self.datapath = Datapath::Free;
    }

    /// [cycles] Draw `slot`'s next ray: the cycles until it may be sent
    /// (the draws the passes drop on the way included), or, with no ray
    /// left, those of the draws after the last one (0: none).
    pub(super) fn next_draw(&mut self, slot: Slot, world: &World) -> u64 {
        let c = &world.config.controller;
        let r = self.records[slot as usize].as_mut().expect("a live record");
        let (cycles, drawn) = match &mut r.rays {
            TileRays::Undecided => unreachable!("drawing follows the decision"),
            TileRays::Sorted { rays, sent, .. } => match rays.get(*sent) {
                Some(ray) => {
                    let draw = Draws::of_sample(ray.sample, self.brdf_samples);
                    (self.draws_cycles(draw, c), 1)
                }
                None => (0, 0),
            },
            TileRays::Passes { passes, next } => {
                let (ray, draws) = passes.next_ray(world.scene);
                *next = ray;
                (self.draws_cycles(draws, c), draws.total())
            }
        };
        self.stats.directions_drawn += drawn;
        self.stats.draw_cycles += cycles;
        cycles
    }

    /// [cycles] Drawing `draws`: each direction and its weights, the
    /// binary search of the cdf for those from the table, and the steps
    /// of the bin-first walks.
    pub(super) fn draws_cycles(
        &self,
        draws: Draws,
        c: &crate::config::chip::ControllerConfig,
    ) -> u64 {
        draws.total() * c.ray_cycles as u64
            + (draws.table * self.cdf_steps + draws.walk_steps) * c.cdf_cycles_per_step as u64
    }

    /// Irradiance-cache decisions and the records of a tile, then where
    /// its rays come from: the passes over the records (`regenerate`), or
    /// the rays drawn and sorted (`sort`; the functional renderer's glue).
    /// Returns the comparisons the decision made and the record count.
    pub(super) fn decide(&mut self, slot: Slot, world: &World) -> (u64, u64) {
        let (scene, config) = (world.scene, world.config);
        let r = self.record(slot);
        let comparisons = decide_tile(&mut r.points, &r.ravg, config);
        let TileRecords { draws, slots } = tile_records(config, &r.points, &r.tables, &mut r.work);
        let records = draws.len() as u64;
        r.rays = if config.reorder.binning == Binning::Sort {
            let (rays, binned) = order_rays(scene, config, draws);
            TileRays::Sorted {
                rays,
                binned,
                sent: 0,
            }
        } else {
            let passes = TilePasses::new(config, draws, config.reorder.bins());
            TileRays::Passes {
                passes: Box::new(passes.expect("the binning makes passes")),
                next: None,
            }
        };
        r.slots = slots;
        // The energy tables are consumed by the pdfs, held until the
        // tile's directions are all drawn.
        r.tables = Vec::new();
        r.tables_held = 0;
        r.drawing_records = records;
        r.interpolation_terms = r
            .points
            .iter()
            .map(|h| match &h.decision {
                CacheDecision::Interpolate(used) => used.len() as u64,
                CacheDecision::Record => 0,
            })
            .sum();
        (comparisons, records)
    }

    /// Set the bytes of the tile memory's buffers at the end of cycle `now`.
    pub(super) fn account_storage(&mut self, now: u64, config: &Config) {
        let cells = config.importance.table_theta as u64 * config.importance.table_phi as u64;
        let pixel_bytes = DataKind::TileData.record_bytes() as u64;
        let draw_bytes = record_draw_bytes(config);
        let (mut records, mut rays) = (0, 0);
        for r in self.records.iter().flatten() {
            records += match r.phase {
                Phase::Writing | Phase::Sending => r.pixels.len() as u64 * pixel_bytes,
                _ => {
                    let received = (r.eye_sent - r.eye_outstanding) as u64;
                    received * (HIT_RECORD_BYTES + POINT_RESULT_BYTES)
                        + r.tables_held * cells * TABLE_CELL_BYTES
                        + r.drawing_records * draw_bytes
                        + r.interpolation_terms * INTERPOLATION_ENTRY_BYTES
                }
            };
            rays += r.rays.binned() as u64 * BINNED_RAY_BYTES;
        }
        let pending = self
            .pending_gathers
            .iter()
            .map(VecDeque::len)
            .sum::<usize>() as u64;
        self.core.storage.set(TILE_RECORDS, now, records);
        self.core.storage.set(BINNED_RAYS, now, rays);
        self.core
            .storage
            .set(PENDING_GATHERS, now, pending * PENDING_GATHER_BYTES);
    }

    pub(super) fn resolve(&mut self, slot: Slot, config: &Config) {
        let base = self.frame_buffer_base;
        let width = config.image.width as u64;
        let spp = config.eye.samples_per_pixel;
        let r = self.record(slot);
        r.pixels = tile_pixels(&r.points, &r.slots, spp);
        r.slots = Vec::new();
        r.interpolation_terms = 0;
        r.phase = Phase::Writing;
        // The tile's rows are contiguous in the frame buffer only per row;
        // the model writes the tile as one block at its first pixel.
        let first = r.tile.y0 as u64 * width + r.tile.x0 as u64;
        r.write_address = base + first * DataKind::TileData.record_bytes() as u64;
        let bytes = r.pixels.len() as u64 * DataKind::TileData.record_bytes() as u64;
        r.write_bytes_left = bytes;
        self.stats.tile_bytes_written += bytes;
    }
}
