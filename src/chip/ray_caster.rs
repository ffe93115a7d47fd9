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
//! Abstracted away: the traversal stack (its memory is on-chip and free),
//! ray packets, and texture fetches (scenes have none).

use crate::chip::World;
use crate::chip::engine::{Engine, EngineStats, StepRecorder};
use crate::chip::fifo::Fifo;
use crate::chip::memory::MapRegion;
use crate::chip::messages::{
    EyeHit, EyeRayRequest, FinalGatherMiss, FinalGatherRequest, MemRequest, MemResponse,
    SecondaryHit,
};
use crate::chip::state::{StateRecord, UnitState};
use crate::memory::DataKind;
use crate::render::final_gather::trace_final_gather;
use crate::render::functional::eye_sample;

/// The FIFOs the ray caster reads and writes.
pub struct RayCasterPorts<'a> {
    pub eye_requests: &'a mut Fifo<EyeRayRequest>,
    pub final_gather_rays: &'a mut Fifo<FinalGatherRequest>,
    pub eye_hits: &'a mut Fifo<EyeHit>,
    pub secondary_hits: &'a mut Fifo<SecondaryHit>,
    pub final_gather_misses: &'a mut Fifo<FinalGatherMiss>,
    pub mem_requests: &'a mut Fifo<MemRequest>,
    pub mem_responses: &'a mut Fifo<MemResponse>,
}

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
    pub states: StateRecord,
    pub eye_rays: u64,
    pub final_gather_rays: u64,
    pub shadow_rays: u64,
    pub bounce_rays: u64,
}

pub struct RayCaster {
    engine: Engine<RayResult>,
    /// Serve final-gather rays first on the next tie (alternates).
    prefer_final_gather: bool,
    step_cycles: [u32; 5],
    shade_cycles: u32,
    /// Whether a message or memory request moved in the last cycle.
    pub moved: bool,
    pub stats: RayCasterStats,
}

impl RayCaster {
    pub fn new(world: &World) -> Self {
        let c = &world.config.ray_caster;
        let mut step_cycles = [1; 5];
        step_cycles[DataKind::BvhNode as usize] = c.node_cycles;
        step_cycles[DataKind::Triangle as usize] = c.triangle_cycles;
        RayCaster {
            engine: Engine::new(
                c.pipelines,
                c.rays_per_pipeline,
                world.config.memory.line_bytes,
                3,
            ),
            prefer_final_gather: false,
            step_cycles,
            shade_cycles: c.shade_cycles,
            moved: false,
            stats: RayCasterStats::default(),
        }
    }

    pub fn engine_stats(&self) -> EngineStats {
        self.engine.stats
    }

    pub fn pipelines(&self) -> usize {
        self.engine.pipelines()
    }

    /// Rays in flight (started and not yet sent on).
    pub fn rays_in_flight(&self) -> usize {
        self.engine.busy_contexts()
    }

    /// One cycle; `chip_active` says whether the chip has tiles in flight.
    pub fn tick(
        &mut self,
        now: u64,
        world: &World,
        ports: RayCasterPorts,
        chip_active: bool,
    ) -> UnitState {
        let mut moved = false;
        let activity = self
            .engine
            .tick(now, ports.mem_requests, ports.mem_responses);
        moved |= activity.moved;
        // Send finished rays, at most one per output FIFO per cycle.
        moved |= self
            .engine
            .send_done(now, CLASS_EYE, ports.eye_hits, |r| match r {
                RayResult::Eye(hit) => *hit,
                _ => unreachable!("class of eye hits"),
            });
        moved |= self
            .engine
            .send_done(now, CLASS_SECONDARY, ports.secondary_hits, |r| match r {
                RayResult::Secondary(hit) => hit,
                _ => unreachable!("class of secondary hits"),
            });
        moved |= self
            .engine
            .send_done(now, CLASS_MISS, ports.final_gather_misses, |r| match r {
                RayResult::Miss(miss) => miss,
                _ => unreachable!("class of misses"),
            });

        if self.engine.has_free_context() {
            let fg_ready = ports.final_gather_rays.peek(now).is_some();
            let eye_ready = ports.eye_requests.peek(now).is_some();
            if fg_ready && (self.prefer_final_gather || !eye_ready) {
                let r = ports.final_gather_rays.pop(now).expect("peeked");
                self.start_final_gather(world, r);
                self.prefer_final_gather = false;
                moved = true;
            } else if eye_ready {
                let r = ports.eye_requests.pop(now).expect("peeked");
                self.start_eye(world, r);
                self.prefer_final_gather = true;
                moved = true;
            }
        }

        self.moved = moved;
        let full = [
            ports.eye_hits.is_full(),
            ports.secondary_hits.is_full(),
            ports.final_gather_misses.is_full(),
        ];
        let state = self.engine.state(activity, &full, chip_active);
        self.stats.states.record(state)
    }

    fn start_eye(&mut self, world: &World, r: EyeRayRequest) {
        let config = world.config;
        let mut steps = self.engine.step_buffer();
        let mut recorder = StepRecorder::new(
            &mut steps,
            &world.layout,
            MapRegion::Global,
            self.step_cycles,
        );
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
        let mut recorder = StepRecorder::new(
            &mut steps,
            &world.layout,
            MapRegion::Global,
            self.step_cycles,
        );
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
