//! The photon gatherer: caustic and importance gathers at `x`, and the
//! indirect gathers at the secondary points `y_i`.
//!
//! Modelled: the seed's two input queues (the controller's gathers at `x`,
//! the ray caster's secondary hits); the hashed-reordering queues in on-chip
//! memory (`reorder.hash_queues` of `reorder.queue_depth` entries, or as many
//! as `reorder.storage_kib` holds; a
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

use crate::chip::World;
use crate::chip::arbiter::{Arbiter, Policy};
use crate::chip::engine::{Engine, EngineStats, StepRecorder};
use crate::chip::memory::MapRegion;
use crate::chip::messages::{
    GatherResult, GatherValue, HitGather, HitGatherKind, IndirectResult, SecondaryHit,
};
use crate::chip::state::StateRecord;
use crate::chip::unit::{
    Channel, FlowLog, FlowMark, FlowPhase, Links, Probe, ReorderStats, Role, Tick, Unit, Watch,
    record,
};
use crate::memory::DataKind;
use crate::photon::KnnScratch;
use crate::render::functional::indirect_contribution;
use crate::render::gathers::{caustic_radiance, importance_gather};
use crate::render::reorder::{HashQueues, hash_queue};

const CLASS_HIT: usize = 0;
const CLASS_INDIRECT: usize = 1;

/// The two kinds of work an engine may start, in arbitration order.
const INPUT_HIT: usize = 0;
const INPUT_INDIRECT: usize = 1;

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
    /// [cycles] Cycles a secondary hit waited because its hash queue was full.
    pub hash_full_cycles: u64,
}

pub struct Gatherer {
    chip: usize,
    /// The memory channel to the photon cache.
    memory: Channel,
    engine: Engine<GatherOut>,
    hash: HashQueues<SecondaryHit>,
    /// The hash queue of the secondary hit at the head of the input (by id),
    /// kept while it waits for room.
    head_queue: Option<(u64, usize)>,
    /// Between gathers at `x` and indirect gathers when both wait (round-robin).
    inputs: Arbiter,
    /// Whether the last tick's head secondary hit waited for room.
    last_hash_full: bool,
    step_cycles: [u32; 5],
    setup_cycles: u32,
    scratch: KnnScratch,
    flow: FlowLog,
    pub stats: GathererStats,
}

impl Gatherer {
    pub fn new(world: &World, chip: usize, memory: Channel) -> Self {
        let c = &world.config.gatherer;
        let mut step_cycles = [1; 5];
        step_cycles[DataKind::KdNode as usize] = c.node_cycles;
        step_cycles[DataKind::PhotonRecord as usize] = c.photon_cycles;
        let r = &world.config.reorder;
        Gatherer {
            chip,
            memory,
            engine: Engine::new(
                c.engines,
                c.gathers_per_engine,
                world.config.memory.line_bytes,
                2,
            ),
            hash: HashQueues::new(r.queues(), r.depth()),
            head_queue: None,
            inputs: Arbiter::new(Policy::RoundRobin, 2),
            last_hash_full: false,
            step_cycles,
            setup_cycles: c.setup_cycles,
            scratch: KnnScratch::default(),
            flow: FlowLog::new(
                world
                    .config
                    .sim
                    .perfetto_flow_pixel(world.config.image.width),
            ),
            stats: GathererStats::default(),
        }
    }

    pub fn engine_stats(&self) -> EngineStats {
        self.engine.stats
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
        let (radiance, irradiance) = indirect_contribution(
            &world.maps.global,
            &hit.y,
            hit.weight,
            hit.irradiance_weight,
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
            radiance,
            irradiance,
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

impl Unit for Gatherer {
    fn name(&self) -> &'static str {
        "photon_gatherer"
    }

    fn role(&self) -> Role {
        Role::Compute
    }

    /// Memory responses and the engines; at most one result out per output
    /// FIFO; one secondary hit into its hash queue; then at most one gather
    /// started.
    fn tick(&mut self, now: u64, links: &mut Links, world: &World) -> Tick {
        let active = links.chip_active(self.chip);
        let ch = &mut links.chips[self.chip];
        let activity = self.engine.tick(
            now,
            &mut ch.mem_requests[self.memory],
            &mut ch.mem_responses[self.memory],
        );
        let mut moved =
            self.engine
                .send_done(now, CLASS_HIT, &mut ch.gather_results, |o| match o {
                    GatherOut::Hit(r) => *r,
                    GatherOut::Indirect(_) => unreachable!("class of gather results"),
                });
        moved |=
            self.engine
                .send_done(now, CLASS_INDIRECT, &mut ch.indirect_results, |o| match o {
                    GatherOut::Indirect(r) => r,
                    GatherOut::Hit(_) => unreachable!("class of indirect results"),
                });

        // Hashed reordering: one secondary hit into its queue per cycle.
        let mut hash_full = false;
        if let Some(hit) = ch.secondary_hits.peek(now) {
            let q = match self.head_queue {
                Some((id, q)) if id == hit.id => q,
                _ => {
                    let cell = world.resolved.hash_cell;
                    let q = hash_queue(hit.y.point.position, cell, self.hash.queue_count());
                    self.head_queue = Some((hit.id, q as usize));
                    q as usize
                }
            };
            if self.hash.has_room(q) {
                let hit = ch.secondary_hits.pop(now).expect("peeked");
                self.hash.push(q, hit);
                moved = true;
            } else {
                hash_full = true;
            }
        }
        self.stats.hash_full_cycles += hash_full as u64;
        self.last_hash_full = hash_full;

        if self.engine.has_free_context() {
            let hit_ready = ch.hit_gathers.peek(now).is_some();
            let quiet = ch.secondary_hits.peek(now).is_none() && !hit_ready;
            let indirect_ready = self.hash.select(quiet);
            let ready = [hit_ready, indirect_ready];
            match self.inputs.grant(|i| ready[i]) {
                Some(INPUT_INDIRECT) => {
                    let hit = self.hash.pop();
                    self.flow
                        .mark(now, hit.pixel, hit.id, FlowPhase::Step, "final-gather ray");
                    self.start_indirect(world, hit);
                    moved = true;
                }
                Some(INPUT_HIT) => {
                    let g = ch.hit_gathers.pop(now).expect("peeked");
                    let what = match g.kind {
                        HitGatherKind::Caustic => "caustic gather",
                        HitGatherKind::Importance => "importance gather",
                    };
                    self.flow.mark(now, g.pixel, g.id, FlowPhase::Step, what);
                    self.start_hit(world, g);
                    moved = true;
                }
                _ => {}
            }
        }

        let full = [ch.gather_results.is_full(), ch.indirect_results.is_full()];
        let state = self
            .engine
            .state(activity, moved, &full, active || !self.hash.is_empty());
        record(&mut self.stats.states, state, moved || activity.moved)
    }

    fn repeat_last(&mut self, cycles: u64) {
        self.stats.states.repeat(cycles);
        self.stats.hash_full_cycles += self.last_hash_full as u64 * cycles;
        self.engine.repeat_last(cycles);
    }

    fn next_event(&self, now: u64) -> Option<u64> {
        self.engine.next_event(now)
    }

    fn states(&self) -> &StateRecord {
        &self.stats.states
    }

    fn watch(&self, now: u64, links: &Links) -> Option<Watch> {
        let ch = &links.chips[self.chip];
        Some(
            Watch::new(links.chip_active(self.chip))
                .fifo(&ch.hit_gathers, now)
                .fifo(&ch.secondary_hits, now)
                .fifo(&ch.gather_results, now)
                .fifo(&ch.indirect_results, now)
                .channel(ch, self.memory, now),
        )
    }

    fn probe(&self) -> Probe {
        Probe {
            reorder: Some(ReorderStats {
                full_drains: self.hash.full_drains,
                partial_drains: self.hash.partial_drains,
                hash_full_cycles: self.stats.hash_full_cycles,
                max_hash_entries: self.hash.max_entries,
            }),
            ..self.engine.probe(self.stats.states.counts)
        }
    }

    fn flow_marks(&self) -> &[FlowMark] {
        &self.flow.marks
    }

    fn describe(&self) -> String {
        format!(
            "photon_gatherer ({}, {} gathers in flight, {} in hash queues)",
            self.stats.states.last.name(),
            self.engine.busy_contexts(),
            self.hash.len()
        )
    }
}

#[cfg(test)]
mod tests {
    use std::collections::VecDeque;

    use super::*;
    use crate::chip::messages::MemResponse;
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

        let mut g = Gatherer::new(&world, 0, 0);
        let mut links = Links::single_chip(4, 1);
        let mut pending: VecDeque<(u64, u64)> = VecDeque::new();
        links.chips[0]
            .hit_gathers
            .push(
                0,
                HitGather {
                    id: 1,
                    slot: 0,
                    point: 0,
                    pixel: 0,
                    kind: HitGatherKind::Importance,
                    at,
                },
            )
            .unwrap();
        let mut sent_at = None;
        for now in 1..100_000 {
            let ch = &mut links.chips[0];
            while pending.front().is_some_and(|p| p.0 <= now) {
                let (_, id) = pending.pop_front().unwrap();
                ch.mem_responses[0].push(now, MemResponse { id }).unwrap();
            }
            g.tick(now, &mut links, &world);
            let ch = &mut links.chips[0];
            while let Some(r) = ch.mem_requests[0].pop(now) {
                pending.push_back((now + LATENCY, r.id));
            }
            if ch.gather_results.pop(now).is_some() {
                sent_at = Some(now);
                break;
            }
        }
        let sent_at = sent_at.expect("the gather finished");
        let s = g.stats.states.counts;
        // Busy: the work, the cycle it accepted the gather (cycle 1, which
        // would otherwise wait on its first request) and the cycle it sent
        // the result. Starved: the next one, in which the mock reads it
        // after the gatherer ticked. Never blocked or idle.
        assert_eq!(s.mem_wait, wait - 1);
        assert_eq!(s.busy, work + 2);
        assert_eq!(s.starved, 1);
        assert_eq!((s.blocked, s.idle), (0, 0));
        assert_eq!(s.total(), sent_at, "ticked in cycles 1..=sent_at");
        assert_eq!(g.stats.importance_gathers, 1);
        assert_eq!(g.engine_stats().steps, log.touches.len() as u64);
    }
}
