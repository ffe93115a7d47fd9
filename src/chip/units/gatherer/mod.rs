//! The photon gatherer: caustic and importance gathers at `x`, and the
//! indirect gathers at the secondary points `y_i`.
//!
//! Modelled: three input queues. The controller's requests arrive already
//! separated into two queues, as the seed has them ("separated into two
//! queues until processed"): `caustic_gathers` and `importance_gathers`,
//! FIFOs of `fifos.depth` requests each. The ray caster's secondary hits
//! (`secondary_hits`) enter the hashed-reordering queues in on-chip memory
//! (`reorder.hash_queues` of `reorder.queue_depth` entries, or as many as
//! `reorder.storage_kib` holds; a secondary hit whose queue is full waits in
//! its FIFO). `engines` kNN engines with `gathers_per_engine` gathers in
//! flight each fetch every kd-tree node and photon record through the
//! photon cache when the search reaches it.
//!
//! **Which queue an engine serves next** (one gather started per cycle,
//! when a context is free), `gatherer.arbitration`:
//! * `round-robin` (the default): the first of importance, caustic, hashed
//!   that has work, after the one served last.
//! * `priority`: importance gathers, then caustic gathers, then the hashed
//!   queues. The case for it: an importance result gates its tile's
//!   irradiance-cache decision and pdfs, a caustic result the decision,
//!   an indirect gather only its own pixel's resolve.
//!
//! Round-robin is the faster on the default scene: priority leaves the
//! engines starved more often, since a tile's gathers at `x` take the free
//! contexts in a burst and pause the other tile's indirect gathers
//! (`docs/results.md`, "The photon gatherer's arbitration", has the
//! measurement).
//!
//! The hashed queues are drained one at a time: a queue that fills is
//! drained whole, in the order queues filled; when no queue is full and
//! nothing else waits (no secondary hit and no gather at `x`), the fullest
//! queue is drained so the tail of a tile is not stranded.
//!
//! Its on-chip storage: the hashed queues ([`HASH_ENTRY_BYTES`] an entry)
//! and the contexts of the gathers in flight ([`GATHER_QUERY_BYTES`] or a
//! hash entry, plus [`KNN_ENTRY_BYTES`] per photon of the kNN heap, plus
//! the energy table and `Ravg` of an importance gather).
//!
//! Abstracted away: the kd-tree traversal stack (on-chip, free).

use crate::chip::ahead::{AheadPort, indirect_work};
use crate::chip::kernel::arbiter::Arbiter;
use crate::chip::kernel::storage::Storage;
use crate::chip::kernel::unit::{
    Channel, FlowLog, FlowPhase, Links, Probe, ReorderStats, Role, Tick, Unit, UnitCore,
};
use crate::chip::messages::{
    GatherResult, GatherValue, HitGather, HitGatherKind, IndirectResult, SecondaryHit,
};
use crate::chip::steps::StepRecorder;
use crate::chip::units::engine::{Engine, EngineStats};
use crate::chip::world::World;
use crate::memory::DataKind;
use crate::memory::MapRegion;
use crate::photon::KnnScratch;
use crate::render::gathers::{caustic_radiance, importance_gather};
use crate::render::reorder::{HASH_ENTRY_BYTES, HashQueues, hash_queue};

const CLASS_HIT: usize = 0;
const CLASS_INDIRECT: usize = 1;

/// The three queues an engine may start a gather from, in arbitration
/// order (the priority order of `gatherer.arbitration = priority`); also
/// the kinds of gather a context holds.
const INPUT_IMPORTANCE: usize = 0;
const INPUT_CAUSTIC: usize = 1;
const INPUT_INDIRECT: usize = 2;

/// [bytes] A gather at `x` as a context keeps it: the request's header (8),
/// position and normal (12 each).
pub const GATHER_QUERY_BYTES: u64 = 32;
/// [bytes] One entry of a gather's kNN heap: photon index (4) and squared
/// distance (4).
pub const KNN_ENTRY_BYTES: u64 = 8;

/// The buffers of [`Gatherer::storage`].
const HASH_BUFFER: usize = 0;
const CONTEXT_BUFFER: usize = 1;

pub enum GatherOut {
    Hit(Box<GatherResult>),
    Indirect(IndirectResult),
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct GathererStats {
    pub caustic_gathers: u64,
    pub importance_gathers: u64,
    pub indirect_gathers: u64,
    /// [cycles] Cycles a secondary hit waited because its hash queue was full.
    pub hash_full_cycles: u64,
}

pub struct Gatherer {
    /// Its states, its hash queues and contexts, and the followed pixel's
    /// gathers.
    core: UnitCore,
    chip: usize,
    /// The memory channel to the photon cache.
    memory: Channel,
    engine: Engine<GatherOut>,
    hash: HashQueues<SecondaryHit>,
    /// The hash queue of the secondary hit at the head of the input (by id),
    /// kept while it waits for room.
    head_queue: Option<(u64, usize)>,
    /// Among the three queues when more than one has work.
    inputs: Arbiter,
    /// Gathers in flight (started, result not yet sent), by input.
    live: [u64; 3],
    /// [bytes] One context of each input (see the file comment).
    context_bytes: [u64; 3],
    /// Whether the last tick's head secondary hit waited for room.
    last_hash_full: bool,
    setup_cycles: u32,
    scratch: KnnScratch,
    pub stats: GathererStats,
    /// Workers computing indirect gathers ahead ([`crate::chip::ahead`]).
    ahead: Option<AheadPort>,
    indirect_latency: crate::chip::kernel::latency::IndirectLatency, // latency hook
}

impl Gatherer {
    pub fn new(world: &World, chip: usize, memory: Channel) -> Self {
        let c = &world.config.gatherer;
        let mut step_cycles = [1; 5];
        step_cycles[DataKind::KdNode as usize] = c.node_cycles;
        step_cycles[DataKind::PhotonRecord as usize] = c.photon_cycles;
        let r = &world.config.reorder;
        let k = &world.config.gather;
        let i = &world.config.importance;
        let cells = i.table_theta as u64 * i.table_phi as u64;
        let context_bytes = [
            GATHER_QUERY_BYTES + k.importance_k as u64 * KNN_ENTRY_BYTES + cells * 4 + 4,
            GATHER_QUERY_BYTES + k.caustic_k as u64 * KNN_ENTRY_BYTES,
            HASH_ENTRY_BYTES + k.k as u64 * KNN_ENTRY_BYTES,
        ];
        let contexts = (c.engines * c.gathers_per_engine) as u64;
        let context_capacity = contexts * context_bytes.iter().max().expect("three");
        let hash_capacity = r.storage_bytes();
        let mut storage = Storage::new(Some(hash_capacity + context_capacity));
        storage.add("hash_queues", Some(HASH_ENTRY_BYTES), Some(hash_capacity));
        storage.add("gather_contexts", None, Some(context_capacity));
        let flow = FlowLog::following(world.config);
        Gatherer {
            core: UnitCore::new("photon_gatherer", Role::Compute)
                .with_storage(storage)
                .with_flow(flow),
            chip,
            memory,
            engine: Engine::new(
                c.engines,
                c.gathers_per_engine,
                world.config.memory.line_bytes,
                2,
                step_cycles,
            ),
            hash: HashQueues::new(r.queues(), r.depth()),
            head_queue: None,
            inputs: Arbiter::new(c.arbitration, 3),
            live: [0; 3],
            context_bytes,
            last_hash_full: false,
            setup_cycles: c.setup_cycles,
            scratch: KnnScratch::default(),
            stats: GathererStats::default(),
            ahead: None,
            indirect_latency: Default::default(), // latency hook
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
        let mut recorder = StepRecorder::new(&mut steps, &world.layout, region);
        let value = match g.kind {
            HitGatherKind::Caustic => {
                self.stats.caustic_gathers += 1;
                self.live[INPUT_CAUSTIC] += 1;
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
                self.live[INPUT_IMPORTANCE] += 1;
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
        let steps = self.engine.step_buffer();
        let work = match self.ahead.as_mut() {
            Some(ahead) => ahead.take(hit.id, steps),
            None => Some(indirect_work(world, &hit, &mut self.scratch, steps)),
        };
        let work = work.unwrap_or_else(|| {
            let steps = self.engine.step_buffer();
            indirect_work(world, &hit, &mut self.scratch, steps)
        });
        let (steps, radiance, irradiance) = (work.steps, work.radiance, work.irradiance);
        self.stats.indirect_gathers += 1;
        self.live[INPUT_INDIRECT] += 1;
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
    fn core(&self) -> &UnitCore {
        &self.core
    }

    fn core_mut(&mut self) -> &mut UnitCore {
        &mut self.core
    }

    fn attach_ahead(&mut self, port: Option<AheadPort>) {
        self.ahead = port;
    }

    /// Memory responses and the engines; at most one result out per output
    /// FIFO; one secondary hit into its hash queue; then at most one gather
    /// started, from the queue the arbiter picks.
    fn tick(&mut self, now: u64, links: &mut Links, world: &World) -> Tick {
        let active = links.chip_active(self.chip);
        let ch = &mut links.chips[self.chip];
        let activity = self.engine.tick_on(now, ch, self.memory);
        let mut sent_hit = None;
        let mut moved =
            self.engine
                .send_done(now, CLASS_HIT, &mut ch.gather_results, |o| match o {
                    GatherOut::Hit(r) => {
                        sent_hit = Some(match r.value {
                            GatherValue::Caustic(_) => INPUT_CAUSTIC,
                            GatherValue::Importance(_) => INPUT_IMPORTANCE,
                        });
                        *r
                    }
                    GatherOut::Indirect(_) => unreachable!("class of gather results"),
                });
        if let Some(input) = sent_hit {
            self.live[input] -= 1;
        }
        let sent_indirect =
            self.engine
                .send_done(now, CLASS_INDIRECT, &mut ch.indirect_results, |o| match o {
                    GatherOut::Indirect(r) => {
                        self.indirect_latency.finish(r.id, now); // latency hook
                        r
                    }
                    GatherOut::Hit(_) => unreachable!("class of indirect results"),
                });
        self.live[INPUT_INDIRECT] -= sent_indirect as u64;
        moved |= sent_indirect;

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
                if let Some(ahead) = &mut self.ahead {
                    ahead.submit(hit);
                }
                self.indirect_latency.enter(hit.id, now); // latency hook
                self.hash.push(q, hit);
                moved = true;
            } else {
                hash_full = true;
            }
        }
        self.stats.hash_full_cycles += hash_full as u64;
        self.last_hash_full = hash_full;

        if self.engine.has_free_context() {
            let importance_ready = ch.importance_gathers.peek(now).is_some();
            let caustic_ready = ch.caustic_gathers.peek(now).is_some();
            let quiet =
                ch.secondary_hits.peek(now).is_none() && !importance_ready && !caustic_ready;
            let indirect_ready = self.hash.select(quiet);
            let ready = [importance_ready, caustic_ready, indirect_ready];
            match self.inputs.grant(|i| ready[i]) {
                Some(INPUT_INDIRECT) => {
                    let hit = self.hash.pop();
                    self.core.flow.mark(
                        now,
                        hit.pixel,
                        hit.id,
                        FlowPhase::Step,
                        "final-gather ray",
                    );
                    self.indirect_latency.start(hit.id, now); // latency hook
                    self.start_indirect(world, hit);
                    moved = true;
                }
                Some(input) => {
                    let (queue, what) = if input == INPUT_IMPORTANCE {
                        (&mut ch.importance_gathers, "importance gather")
                    } else {
                        (&mut ch.caustic_gathers, "caustic gather")
                    };
                    let g = queue.pop(now).expect("peeked");
                    debug_assert_eq!(
                        g.kind == HitGatherKind::Importance,
                        input == INPUT_IMPORTANCE,
                        "a gather in the queue of its kind"
                    );
                    self.core
                        .flow
                        .mark(now, g.pixel, g.id, FlowPhase::Step, what);
                    self.start_hit(world, g);
                    moved = true;
                }
                None => {}
            }
        }

        self.core
            .storage
            .set(HASH_BUFFER, now, self.hash.len() as u64 * HASH_ENTRY_BYTES);
        let contexts = self
            .live
            .iter()
            .zip(&self.context_bytes)
            .map(|(n, b)| n * b)
            .sum();
        self.core.storage.set(CONTEXT_BUFFER, now, contexts);

        let full = [
            ch.gather_results.blocks(now),
            ch.indirect_results.blocks(now),
        ];
        let state = self
            .engine
            .state(activity, moved, &full, active || !self.hash.is_empty());
        self.core.record(state, moved || activity.moved)
    }

    fn repeat_counters(&mut self, cycles: u64) {
        self.stats.hash_full_cycles += self.last_hash_full as u64 * cycles;
        self.engine.repeat_last(cycles);
    }

    fn next_event(&self, now: u64) -> Option<u64> {
        self.engine.next_event(now)
    }

    fn probe(&self) -> Probe {
        Probe {
            reorder: Some(ReorderStats {
                full_drains: self.hash.full_drains,
                partial_drains: self.hash.partial_drains,
                hash_full_cycles: self.stats.hash_full_cycles,
                max_hash_entries: self.hash.max_entries,
            }),
            ..self.engine.probe(self.core.states.counts)
        }
    }

    /// Its line requests, as the photon cache answered them, and its
    /// indirect gathers.
    fn latencies(&self) -> crate::chip::kernel::latency::UnitLatencies<'_> {
        let (l, i) = (&self.engine.latency, &self.indirect_latency);
        vec![
            ("photon_cache", "hits", &l.hits),
            ("photon_cache", "misses", &l.misses),
            ("photon_gatherer", "hash_queue", &i.hash_queue),
            ("photon_gatherer", "indirect_gathers", &i.gathers),
        ]
    }

    fn describe(&self) -> String {
        format!(
            "photon_gatherer ({}, {} gathers in flight, {} in hash queues)",
            self.core.states.last.name(),
            self.engine.busy_contexts(),
            self.hash.len()
        )
    }
}

#[cfg(test)]
mod tests;
