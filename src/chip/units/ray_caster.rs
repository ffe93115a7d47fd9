//! The ray caster: eye rays (with their shadow rays) and final-gather rays.
//!
//! Modelled: `pipelines` traversal/intersection pipelines, each with
//! `rays_per_pipeline` rays in flight; every BVH node and triangle a ray's
//! traversal reads is fetched through the ray cache at the cycle the
//! traversal reaches it, then occupies the pipeline for `node_cycles` or
//! `triangle_cycles`. Shading a hit (the partial BRDF evaluation) and
//! setting up each ray segment and shadow ray cost `shade_cycles`. The two
//! inputs are served round-robin when both have work.
//!
//! Its on-chip storage is its rays in flight, [`RAY_CONTEXT_BYTES`] each.
//!
//! Abstracted away: the traversal stack (its memory is on-chip and free),
//! ray packets, and texture fetches (scenes have none).

use crate::chip::kernel::arbiter::{Arbiter, Policy};
use crate::chip::kernel::storage::Storage;
use crate::chip::kernel::unit::{
    Channel, FlowLog, FlowPhase, Links, Probe, Role, Tick, Unit, UnitCore,
};
use crate::chip::messages::{
    EyeHit, EyeRayRequest, FinalGatherMiss, FinalGatherRequest, SecondaryHit,
};
use crate::chip::steps::StepRecorder;
use crate::chip::units::engine::{Engine, EngineStats};
use crate::chip::world::World;
use crate::memory::DataKind;
use crate::memory::MapRegion;
use crate::render::final_gather::trace_final_gather;
use crate::render::functional::eye_sample;

/// [bytes] One ray in flight: the request it serves (at most a 56-byte
/// final-gather request), its current segment (origin and direction, 24;
/// `t_max`, 4), its throughput through mirrors and glass (12) and the
/// closest hit so far (distance, triangle, two barycentrics: 16). The
/// result is built in the request's place; the traversal stack is not
/// counted (abstracted away).
pub const RAY_CONTEXT_BYTES: u64 = 56 + 28 + 12 + 16;

const CLASS_EYE: usize = 0;
const CLASS_SECONDARY: usize = 1;
const CLASS_MISS: usize = 2;

/// A traced ray's result, sent when its output FIFO has room.
pub enum RayResult {
    Eye(Box<EyeHit>),
    Secondary(SecondaryHit),
    Miss(FinalGatherMiss),
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RayCasterStats {
    pub eye_rays: u64,
    pub final_gather_rays: u64,
    pub shadow_rays: u64,
    pub bounce_rays: u64,
}

/// The two inputs, in arbitration order.
const INPUT_EYE: usize = 0;
const INPUT_FINAL_GATHER: usize = 1;

pub struct RayCaster {
    /// Its states, its rays in flight (in bytes) and the followed pixel's rays.
    core: UnitCore,
    chip: usize,
    /// The memory channel to the ray cache.
    memory: Channel,
    engine: Engine<RayResult>,
    /// Between eye and final-gather rays when both wait (round-robin).
    inputs: Arbiter,
    shade_cycles: u32,
    pub stats: RayCasterStats,
}

/// The buffer of the ray caster's storage.
const RAY_CONTEXTS: usize = 0;

impl RayCaster {
    pub fn new(world: &World, chip: usize, memory: Channel) -> Self {
        let c = &world.config.ray_caster;
        let mut step_cycles = [1; 5];
        step_cycles[DataKind::BvhNode as usize] = c.node_cycles;
        step_cycles[DataKind::Triangle as usize] = c.triangle_cycles;
        let contexts = (c.pipelines * c.rays_per_pipeline) as u64;
        let capacity = contexts * RAY_CONTEXT_BYTES;
        let mut storage = Storage::new(Some(capacity));
        storage.add("ray_contexts", Some(RAY_CONTEXT_BYTES), Some(capacity));
        let flow = FlowLog::following(world.config);
        RayCaster {
            core: UnitCore::new("ray_caster", Role::Compute)
                .with_storage(storage)
                .with_flow(flow),
            chip,
            memory,
            engine: Engine::new(
                c.pipelines,
                c.rays_per_pipeline,
                world.config.memory.line_bytes,
                3,
                step_cycles,
            ),
            inputs: Arbiter::new(Policy::RoundRobin, 2),
            shade_cycles: c.shade_cycles,
            stats: RayCasterStats::default(),
        }
    }

    pub fn engine_stats(&self) -> EngineStats {
        self.engine.stats
    }

    fn start_eye(&mut self, world: &World, r: EyeRayRequest) {
        let config = world.config;
        let mut steps = self.engine.step_buffer();
        let mut recorder = StepRecorder::new(&mut steps, &world.layout, MapRegion::Global);
        let e = eye_sample(world.scene, config, r.pixel, r.sample, &mut recorder);
        self.stats.eye_rays += 1;
        self.stats.shadow_rays += e.shadow_rays as u64;
        self.stats.bounce_rays += e.bounce_rays as u64;
        let rays = 1 + e.bounce_rays + e.shadow_rays;
        let hit = EyeHit {
            id: r.id,
            slot: r.slot,
            point: r.point,
            state: e.state,
            bounce_rays: e.bounce_rays,
            shadow_rays: e.shadow_rays,
        };
        self.engine.start(
            steps,
            self.shade_cycles * rays,
            CLASS_EYE,
            RayResult::Eye(Box::new(hit)),
        );
    }

    fn start_final_gather(&mut self, world: &World, r: FinalGatherRequest) {
        let config = world.config;
        let mut steps = self.engine.step_buffer();
        let mut recorder = StepRecorder::new(&mut steps, &world.layout, MapRegion::Global);
        let (y, segments) = trace_final_gather(
            world.scene,
            &r.ray,
            r.path_id,
            config.eye.max_specular_depth,
            config.seed,
            &mut recorder,
        );
        self.stats.final_gather_rays += 1;
        self.stats.bounce_rays += segments as u64 - 1;
        let class = if y.is_some() {
            CLASS_SECONDARY
        } else {
            CLASS_MISS
        };
        let result = match y {
            Some(y) => RayResult::Secondary(SecondaryHit {
                id: r.id,
                slot: r.slot,
                pixel: (r.path_id / config.eye.samples_per_pixel as u64) as u32,
                point: r.ray.point,
                sample: r.ray.sample,
                weight: r.ray.weight,
                irradiance_weight: r.ray.irradiance_weight,
                y,
                bounce_rays: segments - 1,
            }),
            None => RayResult::Miss(FinalGatherMiss {
                id: r.id,
                slot: r.slot,
                point: r.ray.point,
                sample: r.ray.sample,
                bounce_rays: segments - 1,
            }),
        };
        self.engine
            .start(steps, self.shade_cycles * segments, class, result);
    }
}

impl Unit for RayCaster {
    fn core(&self) -> &UnitCore {
        &self.core
    }

    fn core_mut(&mut self) -> &mut UnitCore {
        &mut self.core
    }

    /// Memory responses and the pipelines, then at most one finished ray
    /// out per output FIFO, then at most one new ray in.
    fn tick(&mut self, now: u64, links: &mut Links, world: &World) -> Tick {
        let active = links.chip_active(self.chip);
        let ch = &mut links.chips[self.chip];
        let activity = self.engine.tick_on(now, ch, self.memory);
        let mut sent = self
            .engine
            .send_done(now, CLASS_EYE, &mut ch.eye_hits, |r| match r {
                RayResult::Eye(hit) => *hit,
                _ => unreachable!("class of eye hits"),
            });
        sent |= self
            .engine
            .send_done(now, CLASS_SECONDARY, &mut ch.secondary_hits, |r| match r {
                RayResult::Secondary(hit) => hit,
                _ => unreachable!("class of secondary hits"),
            });
        sent |= self
            .engine
            .send_done(now, CLASS_MISS, &mut ch.final_gather_misses, |r| match r {
                RayResult::Miss(miss) => miss,
                _ => unreachable!("class of misses"),
            });
        let mut accepted = false;
        if self.engine.has_free_context() {
            let ready = [
                ch.eye_requests.peek(now).is_some(),
                ch.final_gather_rays.peek(now).is_some(),
            ];
            match self.inputs.grant(|i| ready[i]) {
                Some(INPUT_EYE) => {
                    let r = ch.eye_requests.pop(now).expect("peeked");
                    self.core
                        .flow
                        .mark(now, r.pixel, r.id, FlowPhase::Step, "eye ray");
                    self.start_eye(world, r);
                    accepted = true;
                }
                Some(INPUT_FINAL_GATHER) => {
                    let r = ch.final_gather_rays.pop(now).expect("peeked");
                    let pixel = (r.path_id / world.config.eye.samples_per_pixel as u64) as u32;
                    self.core
                        .flow
                        .mark(now, pixel, r.id, FlowPhase::Step, "final-gather ray");
                    self.start_final_gather(world, r);
                    accepted = true;
                }
                _ => {}
            }
        }
        let full = [
            ch.eye_hits.blocks(now),
            ch.secondary_hits.blocks(now),
            ch.final_gather_misses.blocks(now),
        ];
        let in_flight = self.engine.busy_contexts() as u64;
        self.core
            .storage
            .set(RAY_CONTEXTS, now, in_flight * RAY_CONTEXT_BYTES);
        let state = self.engine.state(activity, sent || accepted, &full, active);
        self.core.record(state, activity.moved || sent || accepted)
    }

    fn repeat_counters(&mut self, cycles: u64) {
        self.engine.repeat_last(cycles);
    }

    fn next_event(&self, now: u64) -> Option<u64> {
        self.engine.next_event(now)
    }

    fn probe(&self) -> Probe {
        self.engine.probe(self.core.states.counts)
    }

    /// Its line requests, as the ray cache answered them.
    fn latencies(&self) -> crate::chip::kernel::latency::UnitLatencies<'_> {
        let l = &self.engine.latency;
        vec![
            ("ray_cache", "hits", &l.hits),
            ("ray_cache", "misses", &l.misses),
        ]
    }

    fn describe(&self) -> String {
        format!(
            "ray_caster ({}, {} rays in flight)",
            self.core.states.last.name(),
            self.engine.busy_contexts()
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::chip::testing::Bench;
    use crate::chip::testing::MockMemory;
    use crate::memory::TouchLog;

    const LATENCY: u64 = 5;

    /// One eye ray (with its shadow rays) through a ray caster with one
    /// pipeline of one context, wired to a mock memory that answers every
    /// request `LATENCY` cycles after it sees it: the state counts are exact.
    #[test]
    fn one_eye_ray_has_exact_state_counts() {
        let bench = Bench::new(&[
            "image.width=8",
            "image.height=8",
            "direct.shadow_rays=2",
            "ray_caster.pipelines=1",
            "ray_caster.rays_per_pipeline=1",
            "ray_caster.node_cycles=3",
            "ray_caster.triangle_cycles=2",
            "ray_caster.shade_cycles=4",
        ]);
        let world = bench.world();
        let config = world.config;
        let pixel = 4 * 8 + 4;

        // What the ray reads, and so the exact timeline (see engine.rs): a
        // step of `l` lines waits `l + LATENCY + 1` cycles, then computes.
        let mut log = TouchLog::default();
        let e = eye_sample(world.scene, config, pixel, 0, &mut log);
        let rays = 1 + e.bounce_rays + e.shadow_rays;
        let line = config.memory.line_bytes as u64;
        let (mut wait, mut work) = (1u64, 4 * rays as u64);
        for &(kind, index) in &log.touches {
            let a = world.layout.address(kind, index, MapRegion::Global);
            let lines = (a + kind.record_bytes() as u64 - 1) / line - a / line + 1;
            wait += lines + LATENCY + 1;
            work += if kind == DataKind::BvhNode { 3 } else { 2 };
        }

        let mut rc = RayCaster::new(&world, 0, 0);
        let mut links = Links::single_chip(4, 1);
        links.chips[0]
            .eye_requests
            .push(
                0,
                EyeRayRequest {
                    id: 1,
                    slot: 0,
                    point: 0,
                    pixel,
                    sample: 0,
                },
            )
            .unwrap();
        let mut memory = MockMemory::new(LATENCY);
        let mut sent_at = None;
        for now in 1..100_000 {
            memory.tick(&mut rc, now, &mut links, &world);
            let ch = &mut links.chips[0];
            if let Some(hit) = ch.eye_hits.pop(now) {
                assert_eq!(hit.shadow_rays, e.shadow_rays);
                sent_at = Some(now);
                break;
            }
        }
        let sent_at = sent_at.expect("the ray finished");
        let s = rc.core().states.counts;
        // As for the photon gatherer: busy for the work, the cycle it took
        // the ray and the cycle it sent the hit; starved in the cycle the
        // mock reads the hit.
        assert_eq!(s.mem_wait, wait - 1);
        assert_eq!(s.busy, work + 2);
        assert_eq!(s.starved, 1);
        assert_eq!((s.blocked, s.idle), (0, 0));
        assert_eq!(s.total(), sent_at, "ticked in cycles 1..=sent_at");
        assert_eq!(rc.engine_stats().steps, log.touches.len() as u64);
        assert!(e.shadow_rays == 2 && log.touches.len() > 4);
    }
}
