//! The photon gatherer: caustic and importance gathers at `x`, and the
//! indirect gathers at the secondary points `y_i`.
//!
//! Modelled: the seed's two input queues (the controller's gathers at `x`,
//! the ray caster's secondary hits); the hashed-reordering queues in on-chip
//! memory (`reorder.hash_queues` of `reorder.queue_depth` entries; a
//! secondary hit whose queue is full waits in the input FIFO); `engines` kNN
//! engines with `gathers_per_engine` gathers in flight each, whose every
//! kd-tree node and photon record is fetched through the photon cache when
//! the search reaches it. Queues are drained one at a time: a queue that
//! fills is drained whole, in the order queues filled; when no queue is full
//! and no secondary hit is waiting, the fullest queue is drained so the
//! tail of a tile is not stranded. Gathers at `x` and indirect gathers are
//! started round-robin when both are ready.
//!
//! Abstracted away: the kNN heap and stack (on-chip, free).

use std::collections::VecDeque;

use crate::chip::World;
use crate::chip::engine::{Engine, EngineStats, StepRecorder};
use crate::chip::fifo::Fifo;
use crate::chip::memory::MapRegion;
use crate::chip::messages::{
    GatherResult, GatherValue, HitGather, HitGatherKind, IndirectResult, MemRequest, MemResponse,
    SecondaryHit,
};
use crate::chip::state::{StateRecord, UnitState};
use crate::memory::DataKind;
use crate::photon::KnnScratch;
use crate::render::gathers::{caustic_radiance, importance_gather, indirect_radiance};
use crate::render::reorder::hash_queue;

/// The FIFOs the photon gatherer reads and writes.
pub struct GathererPorts<'a> {
    pub hit_gathers: &'a mut Fifo<HitGather>,
    pub secondary_hits: &'a mut Fifo<SecondaryHit>,
    pub gather_results: &'a mut Fifo<GatherResult>,
    pub indirect_results: &'a mut Fifo<IndirectResult>,
    pub mem_requests: &'a mut Fifo<MemRequest>,
    pub mem_responses: &'a mut Fifo<MemResponse>,
}

const CLASS_HIT: usize = 0;
const CLASS_INDIRECT: usize = 1;

pub enum GatherOut {
    Hit(Box<GatherResult>),
    Indirect(IndirectResult),
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct GathererStats {
    pub states: StateRecord,
    pub caustic_gathers: u64,
    pub importance_gathers: u64,
    pub indirect_gathers: u64,
    /// Queues drained because they filled, and drained while partly full.
    pub full_drains: u64,
    pub partial_drains: u64,
    /// [cycles] Cycles a secondary hit waited because its hash queue was full.
    pub hash_full_cycles: u64,
    /// [entries] Most entries held in all hash queues at once.
    pub max_hash_entries: u64,
}

pub struct Gatherer {
    engine: Engine<GatherOut>,
    queues: Vec<VecDeque<SecondaryHit>>,
    queue_depth: usize,
    entries: usize,
    /// Queues that filled, in the order they did (each listed once).
    full: VecDeque<usize>,
    draining: Option<usize>,
    /// The hash queue of the secondary hit at the head of the input (by id),
    /// kept while it waits for room.
    head_queue: Option<(u64, usize)>,
    prefer_indirect: bool,
    step_cycles: [u32; 5],
    setup_cycles: u32,
    scratch: KnnScratch,
    /// Whether a message or memory request moved in the last cycle.
    pub moved: bool,
    pub stats: GathererStats,
}

impl Gatherer {
    pub fn new(world: &World) -> Self {
        let c = &world.config.gatherer;
        let mut step_cycles = [1; 5];
        step_cycles[DataKind::KdNode as usize] = c.node_cycles;
        step_cycles[DataKind::PhotonRecord as usize] = c.photon_cycles;
        Gatherer {
            engine: Engine::new(
                c.engines,
                c.gathers_per_engine,
                world.config.memory.line_bytes,
                2,
            ),
            queues: vec![VecDeque::new(); world.config.reorder.hash_queues as usize],
            queue_depth: world.config.reorder.queue_depth as usize,
            entries: 0,
            full: VecDeque::new(),
            draining: None,
            head_queue: None,
            prefer_indirect: false,
            step_cycles,
            setup_cycles: c.setup_cycles,
            scratch: KnnScratch::default(),
            moved: false,
            stats: GathererStats::default(),
        }
    }

    pub fn engine_stats(&self) -> EngineStats {
        self.engine.stats
    }

    pub fn engines(&self) -> usize {
        self.engine.pipelines()
    }

    /// Gathers queued in the hash queues or in flight.
    pub fn outstanding(&self) -> usize {
        self.entries + self.engine.busy_contexts()
    }

    pub fn tick(
        &mut self,
        now: u64,
        world: &World,
        ports: GathererPorts,
        chip_active: bool,
    ) -> UnitState {
        let mut moved = false;
        let activity = self
            .engine
            .tick(now, ports.mem_requests, ports.mem_responses);
        moved |= activity.moved;
        moved |= self
            .engine
            .send_done(now, CLASS_HIT, ports.gather_results, |o| match o {
                GatherOut::Hit(r) => *r,
                GatherOut::Indirect(_) => unreachable!("class of gather results"),
            });
        moved |= self
            .engine
            .send_done(now, CLASS_INDIRECT, ports.indirect_results, |o| match o {
                GatherOut::Indirect(r) => r,
                GatherOut::Hit(_) => unreachable!("class of indirect results"),
            });

        // Hashed reordering: one secondary hit into its queue per cycle.
        if let Some(hit) = ports.secondary_hits.peek(now) {
            let q = match self.head_queue {
                Some((id, q)) if id == hit.id => q,
                _ => {
                    let cell = world.resolved.hash_cell;
                    let q = hash_queue(hit.y.point.position, cell, self.queues.len() as u32);
                    self.head_queue = Some((hit.id, q as usize));
                    q as usize
                }
            };
            if self.queues[q].len() < self.queue_depth {
                let hit = ports.secondary_hits.pop(now).expect("peeked");
                self.queues[q].push_back(hit);
                self.entries += 1;
                self.stats.max_hash_entries = self.stats.max_hash_entries.max(self.entries as u64);
                if self.queues[q].len() == self.queue_depth
                    && self.draining != Some(q)
                    && !self.full.contains(&q)
                {
                    self.full.push_back(q);
                }
                moved = true;
            } else {
                self.stats.hash_full_cycles += 1;
            }
        }

        if self.engine.has_free_context() {
            let hit_ready = ports.hit_gathers.peek(now).is_some();
            let indirect_ready =
                self.choose_queue(ports.secondary_hits.peek(now).is_none() && !hit_ready);
            if indirect_ready && (self.prefer_indirect || !hit_ready) {
                let q = self.draining.expect("chosen");
                let hit = self.queues[q].pop_front().expect("non-empty");
                self.entries -= 1;
                if self.queues[q].is_empty() {
                    self.draining = None;
                }
                self.start_indirect(world, hit);
                self.prefer_indirect = false;
                moved = true;
            } else if hit_ready {
                let g = ports.hit_gathers.pop(now).expect("peeked");
                self.start_hit(world, g);
                self.prefer_indirect = true;
                moved = true;
            }
        }

        self.moved = moved;
        let full = [
            ports.gather_results.is_full(),
            ports.indirect_results.is_full(),
        ];
        let state = self
            .engine
            .state(activity, &full, chip_active || self.entries > 0);
        self.stats.states.record(state)
    }

    /// Make sure a queue is being drained if one should be; `quiet` says no
    /// other work is waiting. Returns whether an indirect gather is ready.
    fn choose_queue(&mut self, quiet: bool) -> bool {
        if self.draining.is_some() {
            return true;
        }
        if let Some(q) = self.full.pop_front() {
            self.draining = Some(q);
            self.stats.full_drains += 1;
            return true;
        }
        if quiet && self.entries > 0 {
            // The fullest queue; the lowest index on ties.
            let q = (0..self.queues.len())
                .max_by_key(|&q| (self.queues[q].len(), std::cmp::Reverse(q)))
                .expect("at least one queue");
            self.draining = Some(q);
            self.stats.partial_drains += 1;
            return true;
        }
        false
    }

    fn start_hit(&mut self, world: &World, g: HitGather) {
        let (config, resolved) = (world.config, &world.resolved);
        let mut steps = self.engine.step_buffer();
        let (map, region) = match g.kind {
            HitGatherKind::Caustic => (&world.maps.caustic, MapRegion::Caustic),
            HitGatherKind::Importance => (&world.maps.global, MapRegion::Global),
        };
        let mut recorder = StepRecorder::new(&mut steps, &world.layout, region, self.step_cycles);
        let value = match g.kind {
            HitGatherKind::Caustic => {
                self.stats.caustic_gathers += 1;
                GatherValue::Caustic(caustic_radiance(
                    map,
                    &g.at,
                    config.gather.caustic_k as usize,
                    resolved.max_radius,
                    config.gather.cone_filter_k,
                    &mut self.scratch,
                    &mut recorder,
                ))
            }
            HitGatherKind::Importance => {
                self.stats.importance_gathers += 1;
                GatherValue::Importance(importance_gather(
                    map,
                    &g.at,
                    config.gather.importance_k as usize,
                    resolved.max_radius,
                    resolved.ravg_range,
                    (config.importance.table_theta, config.importance.table_phi),
                    &mut self.scratch,
                    &mut recorder,
                ))
            }
        };
        let result = GatherResult {
            id: g.id,
            slot: g.slot,
            point: g.point,
            value,
        };
        self.engine.start(
            steps,
            self.setup_cycles,
            CLASS_HIT,
            GatherOut::Hit(Box::new(result)),
        );
    }

    fn start_indirect(&mut self, world: &World, hit: SecondaryHit) {
        let (config, resolved) = (world.config, &world.resolved);
        let mut steps = self.engine.step_buffer();
        let mut recorder = StepRecorder::new(
            &mut steps,
            &world.layout,
            MapRegion::Global,
            self.step_cycles,
        );
        // The same arithmetic as the functional renderer, so the image matches.
        let l = hit.y.throughput
            * indirect_radiance(
                &world.maps.global,
                &hit.y.point,
                config.gather.k as usize,
                resolved.max_radius,
                &mut self.scratch,
                &mut recorder,
            );
        self.stats.indirect_gathers += 1;
        let result = IndirectResult {
            id: hit.id,
            slot: hit.slot,
            point: hit.point,
            sample: hit.sample,
            radiance: hit.weight * l,
            irradiance: l * hit.irradiance_weight,
            bounce_rays: hit.bounce_rays,
        };
        self.engine.start(
            steps,
            self.setup_cycles,
            CLASS_INDIRECT,
            GatherOut::Indirect(result),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::ConfigBuilder;
    use crate::memory::TouchLog;
    use crate::photon::trace_photon_maps;
    use crate::render::eye::trace_eye;
    use crate::scene::load_embedded_cornell;

    const LATENCY: u64 = 7;

    /// One importance gather through a gatherer with one engine and one
    /// context, wired to mock FIFOs and a memory that answers every request
    /// `LATENCY` cycles after it sees it: the state counts are exact.
    #[test]
    fn one_gather_has_exact_state_counts() {
        let scene = load_embedded_cornell().unwrap();
        let mut b = ConfigBuilder::new();
        for s in [
            "photons.global=500",
            "photons.caustic=0",
            "gather.importance_k=16",
            "gatherer.engines=1",
            "gatherer.gathers_per_engine=1",
            "gatherer.node_cycles=1",
            "gatherer.photon_cycles=2",
            "gatherer.setup_cycles=3",
        ] {
            b.set(s).unwrap();
        }
        let config = b.build().unwrap();
        let maps = trace_photon_maps(&scene, &config.photons, config.seed);
        let world = World::new(&scene, &maps, &config);
        let at = trace_eye(
            &scene,
            8,
            8,
            4,
            4,
            0,
            1,
            8,
            1,
            &mut crate::memory::NoObserver,
        )
        .point
        .expect("the centre of the Cornell box hits the back wall");

        // What the gather reads, and so the exact timeline (see engine.rs):
        // a step of `l` lines waits `l + LATENCY + 1` cycles, then computes.
        let mut log = TouchLog::default();
        let r = &world.resolved;
        importance_gather(
            &maps.global,
            &at,
            16,
            r.max_radius,
            r.ravg_range,
            (4, 8),
            &mut KnnScratch::default(),
            &mut log,
        );
        let line = config.memory.line_bytes as u64;
        let (mut wait, mut work) = (1u64, 3u64); // the cycle it starts; the setup
        for &(kind, index) in &log.touches {
            let a = world.layout.address(kind, index, MapRegion::Global);
            let lines = (a + kind.record_bytes() as u64 - 1) / line - a / line + 1;
            wait += lines + LATENCY + 1;
            work += if kind == DataKind::KdNode { 1 } else { 2 };
        }

        let mut g = Gatherer::new(&world);
        let mut hit_gathers = Fifo::new("hit_gathers", 4);
        let mut secondary_hits = Fifo::new("secondary_hits", 4);
        let mut gather_results = Fifo::new("gather_results", 4);
        let mut indirect_results = Fifo::new("indirect_results", 4);
        let mut mem_requests = Fifo::new("mem_requests", 4);
        let mut mem_responses = Fifo::new("mem_responses", 4);
        let mut pending: VecDeque<(u64, u64)> = VecDeque::new();
        hit_gathers
            .push(
                0,
                HitGather {
                    id: 1,
                    slot: 0,
                    point: 0,
                    kind: HitGatherKind::Importance,
                    at,
                },
            )
            .unwrap();
        let mut sent_at = None;
        for now in 1..100_000 {
            while pending.front().is_some_and(|p| p.0 <= now) {
                let (_, id) = pending.pop_front().unwrap();
                mem_responses.push(now, MemResponse { id }).unwrap();
            }
            g.tick(
                now,
                &world,
                GathererPorts {
                    hit_gathers: &mut hit_gathers,
                    secondary_hits: &mut secondary_hits,
                    gather_results: &mut gather_results,
                    indirect_results: &mut indirect_results,
                    mem_requests: &mut mem_requests,
                    mem_responses: &mut mem_responses,
                },
                true,
            );
            while let Some(r) = mem_requests.pop(now) {
                pending.push_back((now + LATENCY, r.id));
            }
            if gather_results.pop(now).is_some() {
                sent_at = Some(now);
                break;
            }
        }
        let sent_at = sent_at.expect("the gather finished");
        let s = g.stats.states.counts;
        assert_eq!(s.mem_wait, wait);
        assert_eq!(s.busy, work);
        // Starved: the cycle it sent the result, and the next one (in which
        // the mock reads it, after the gatherer ticked). Never blocked or idle.
        assert_eq!(s.starved, 2);
        assert_eq!((s.blocked, s.idle), (0, 0));
        assert_eq!(s.total(), sent_at, "ticked in cycles 1..=sent_at");
        assert_eq!(g.stats.importance_gathers, 1);
        assert_eq!(g.engine_stats().steps, log.touches.len() as u64);
    }
}
