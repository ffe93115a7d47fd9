//! What the controller reads each cycle: a tile from the host, eye hits,
//! gather results, indirect results and misses, and the DRAM's write acks.

use super::*;

impl Controller {
    /// Read at most one message from each input (and every write ack).
    pub(super) fn read_inputs(&mut self, now: u64, ports: &mut ControllerPorts) -> bool {
        let mut busy = false;
        if self.records.iter().any(Option::is_none)
            && let Some(a) = ports.tiles.pop(now)
        {
            self.accept(a);
            busy = true;
        }
        if let Some(hit) = ports.eye_hits.pop(now) {
            self.core
                .flow
                .mark(now, hit.state.pixel, hit.id, FlowPhase::End, "eye ray");
            let id = self.id();
            let id2 = self.id();
            let r = self.record(hit.slot);
            r.eye_outstanding -= 1;
            r.work.eye_rays += 1;
            r.work.eye_bounce_rays += hit.bounce_rays as u64;
            r.work.shadow_rays += hit.shadow_rays as u64;
            if let Some(at) = hit.state.point {
                r.work.hit_points += 1;
                r.gathers_outstanding += 2;
                for (id, kind, link) in [
                    (id, HitGatherKind::Caustic, PENDING_CAUSTIC),
                    (id2, HitGatherKind::Importance, PENDING_IMPORTANCE),
                ] {
                    self.pending_gathers[link].push_back(HitGather {
                        id,
                        slot: hit.slot,
                        point: hit.point,
                        pixel: hit.state.pixel,
                        kind,
                        at,
                    });
                }
            }
            self.record(hit.slot).points[hit.point as usize] = hit.state;
            busy = true;
        }
        if let Some(g) = ports.gather_results.pop(now) {
            let pixel = self.record(g.slot).points[g.point as usize].pixel;
            let what = match g.value {
                GatherValue::Caustic(_) => "caustic gather",
                GatherValue::Importance(_) => "importance gather",
            };
            self.core.flow.mark(now, pixel, g.id, FlowPhase::End, what);
            let r = self.record(g.slot);
            r.gathers_outstanding -= 1;
            match g.value {
                GatherValue::Caustic(c) => {
                    r.work.caustic_gathers += 1;
                    r.points[g.point as usize].caustic = c;
                }
                GatherValue::Importance(imp) => {
                    r.work.importance_gathers += 1;
                    r.ravg[g.point as usize] = imp.ravg;
                    r.tables[g.point as usize] = Some(imp.table);
                    r.tables_held += 1;
                }
            }
            busy = true;
        }
        if let Some(m) = ports.indirect_results.pop(now) {
            let r = self.ray_answered(now, m.slot, m.point, m.id, m.bounce_rays);
            r.work.indirect_gathers += 1;
            r.slots[m.point as usize].store(m.sample, m.radiance, m.irradiance);
            busy = true;
        }
        if let Some(m) = ports.final_gather_misses.pop(now) {
            self.ray_answered(now, m.slot, m.point, m.id, m.bounce_rays);
            busy = true;
        }
        while let Some(ack) = ports.mem_responses.pop(now) {
            let slot = (ack.id & ((1 << SLOT_BITS) - 1)) as Slot;
            self.record(slot).writes_outstanding -= 1;
            busy = true;
        }
        busy
    }

    pub(super) fn accept(&mut self, a: TileAssignment) {
        let slot = self
            .records
            .iter()
            .position(Option::is_none)
            .expect("checked a free record");
        self.records[slot] = Some(TileRecord::new(a, self.spp, self.width));
        self.tiles_in_flight += 1;
    }

    /// Phase changes that need no datapath.
    pub(super) fn advance_phases(&mut self) {
        for r in self.records.iter_mut().flatten() {
            match r.phase {
                Phase::Tracing
                    if r.eye_sent as usize == r.points.len()
                        && r.eye_outstanding == 0
                        && r.gathers_outstanding == 0 =>
                {
                    r.phase = Phase::ReadyToDecide;
                }
                Phase::Gathering if r.rays_outstanding == 0 => r.phase = Phase::ReadyToResolve,
                Phase::Writing if r.write_bytes_left == 0 && r.writes_outstanding == 0 => {
                    r.phase = Phase::Sending;
                }
                _ => {}
            }
        }
    }

    /// The answer to final-gather ray `id` of point `point` of the tile in
    /// `slot` came back (its indirect result or its miss); returns the
    /// tile's record.
    fn ray_answered(
        &mut self,
        now: u64,
        slot: Slot,
        point: u32,
        id: u64,
        bounce_rays: u32,
    ) -> &mut TileRecord {
        let pixel = self.record(slot).points[point as usize].pixel;
        self.core
            .flow
            .mark(now, pixel, id, FlowPhase::End, "final-gather ray");
        let r = self.record(slot);
        r.rays_outstanding -= 1;
        r.work.final_gather_rays += 1;
        r.work.final_gather_bounce_rays += bounce_rays as u64;
        r
    }
}
