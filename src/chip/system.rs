//! Wiring: builds the host and the chips from the configuration, connects
//! their FIFOs, and runs the clock.
//!
//! Tick order within a cycle (fixed; every FIFO has one cycle of latency,
//! so the order only decides who sees a slot freed in the same cycle):
//! 1. the host;
//! 2. per chip, in index order: DRAM completions (line fills into the
//!    caches, write acknowledgements), the controller, the ray caster, the
//!    photon gatherer, the ray cache, the photon cache, the uncached tile
//!    port, and the DRAM's bus grants.
//!
//! FIFOs account their occupancy lazily, at each push and pop.

use std::collections::VecDeque;

use crate::chip::World;
use crate::chip::controller::{Controller, ControllerPorts};
use crate::chip::fifo::{Fifo, FifoStats};
use crate::chip::gatherer::{Gatherer, GathererPorts};
use crate::chip::host::Host;
use crate::chip::memory::{Cache, CacheParams, Dram, DramRequest};
use crate::chip::messages::*;
use crate::chip::ray_caster::{RayCaster, RayCasterPorts};
use crate::chip::state::{StateCounts, UnitState};
use crate::error::Error;
use crate::render::functional::tiles;

/// DRAM ports, in arbitration order.
pub const PORT_RAY_CACHE: usize = 0;
pub const PORT_PHOTON_CACHE: usize = 1;
pub const PORT_TILE_WRITES: usize = 2;
pub const PORT_NAMES: [&str; 3] = ["ray_cache", "photon_cache", "controller"];

/// A FIFO seen without its message type.
pub trait FifoView {
    fn name(&self) -> &'static str;
    fn occupancy(&self) -> usize;
    fn capacity_messages(&self) -> usize;
    /// Counters over cycles `0..end`.
    fn fifo_stats(&self, end: u64) -> FifoStats;
}

impl<T> FifoView for Fifo<T> {
    fn name(&self) -> &'static str {
        self.name
    }
    fn occupancy(&self) -> usize {
        self.len()
    }
    fn capacity_messages(&self) -> usize {
        self.capacity()
    }
    fn fifo_stats(&self, end: u64) -> FifoStats {
        self.stats_until(end)
    }
}

/// The links of one chip.
pub struct ChipFifos {
    pub eye_requests: Fifo<EyeRayRequest>,
    pub eye_hits: Fifo<EyeHit>,
    pub hit_gathers: Fifo<HitGather>,
    pub gather_results: Fifo<GatherResult>,
    pub final_gather_rays: Fifo<FinalGatherRequest>,
    pub secondary_hits: Fifo<SecondaryHit>,
    pub final_gather_misses: Fifo<FinalGatherMiss>,
    pub indirect_results: Fifo<IndirectResult>,
    pub ray_mem_requests: Fifo<MemRequest>,
    pub ray_mem_responses: Fifo<MemResponse>,
    pub photon_mem_requests: Fifo<MemRequest>,
    pub photon_mem_responses: Fifo<MemResponse>,
    pub tile_mem_requests: Fifo<MemRequest>,
    pub tile_mem_responses: Fifo<MemResponse>,
}

impl ChipFifos {
    fn new(depth: u32, ray_contexts: u32, gather_contexts: u32) -> Self {
        // Response FIFOs hold at least one response per context, so a
        // memory answer never waits on the unit's own backlog forever.
        ChipFifos {
            eye_requests: Fifo::new("eye_requests", depth),
            eye_hits: Fifo::new("eye_hits", depth),
            hit_gathers: Fifo::new("hit_gathers", depth),
            gather_results: Fifo::new("gather_results", depth),
            final_gather_rays: Fifo::new("final_gather_rays", depth),
            secondary_hits: Fifo::new("secondary_hits", depth),
            final_gather_misses: Fifo::new("final_gather_misses", depth),
            indirect_results: Fifo::new("indirect_results", depth),
            ray_mem_requests: Fifo::new("ray_mem_requests", depth),
            ray_mem_responses: Fifo::new("ray_mem_responses", depth.max(ray_contexts)),
            photon_mem_requests: Fifo::new("photon_mem_requests", depth),
            photon_mem_responses: Fifo::new("photon_mem_responses", depth.max(gather_contexts)),
            tile_mem_requests: Fifo::new("tile_mem_requests", depth),
            tile_mem_responses: Fifo::new("tile_mem_responses", depth),
        }
    }

    pub fn views(&self) -> [&dyn FifoView; 14] {
        [
            &self.eye_requests,
            &self.eye_hits,
            &self.hit_gathers,
            &self.gather_results,
            &self.final_gather_rays,
            &self.secondary_hits,
            &self.final_gather_misses,
            &self.indirect_results,
            &self.ray_mem_requests,
            &self.ray_mem_responses,
            &self.photon_mem_requests,
            &self.photon_mem_responses,
            &self.tile_mem_requests,
            &self.tile_mem_responses,
        ]
    }
}

/// One chip: its units, its memory and its links.
pub struct Chip {
    pub index: u32,
    pub controller: Controller,
    pub ray_caster: RayCaster,
    pub gatherer: Gatherer,
    pub ray_cache: Cache,
    pub photon_cache: Cache,
    pub dram: Dram,
    /// Write acknowledgements waiting for room in `tile_mem_responses`.
    write_acks: VecDeque<u64>,
    pub dram_states: StateCounts,
    pub fifos: ChipFifos,
}

/// The host and its chips.
pub struct System<'w> {
    pub world: &'w World<'w>,
    pub host: Host,
    /// Host -> chip and chip -> host links, one per chip.
    pub assign: Vec<Fifo<TileAssignment>>,
    pub finished: Vec<Fifo<FinishedTile>>,
    pub chips: Vec<Chip>,
    pub cycle: u64,
    stalled_cycles: u64,
}

impl<'w> System<'w> {
    pub fn new(world: &'w World<'w>) -> Self {
        let config = world.config;
        let n = config.chips as usize;
        let all = tiles(config.image.width, config.image.height, config.tile.size);
        let pixels = (config.image.width * config.image.height) as usize;
        let m = &config.memory;
        let cache = |kib: u32| CacheParams {
            size_bytes: kib as u64 * 1024,
            line_bytes: m.line_bytes,
            ways: m.ways,
            hit_cycles: m.hit_cycles,
            mshrs: m.mshrs,
            ports: m.cache_ports,
        };
        let rc = &config.ray_caster;
        let g = &config.gatherer;
        let chips = (0..n as u32)
            .map(|index| Chip {
                index,
                controller: Controller::new(world),
                ray_caster: RayCaster::new(world),
                gatherer: Gatherer::new(world),
                ray_cache: Cache::new("ray_cache", cache(m.ray_cache_kib)),
                photon_cache: Cache::new("photon_cache", cache(m.photon_cache_kib)),
                dram: Dram::new(
                    m.dram_bytes_per_cycle(config.chip.clock_ghz),
                    m.dram_latency_cycles(config.chip.clock_ghz),
                    PORT_NAMES.len(),
                ),
                write_acks: VecDeque::new(),
                dram_states: StateCounts::default(),
                fifos: ChipFifos::new(
                    config.fifos.depth,
                    rc.pipelines * rc.rays_per_pipeline,
                    g.engines * g.gathers_per_engine,
                ),
            })
            .collect();
        System {
            world,
            host: Host::new(all, pixels, n),
            assign: (0..n)
                .map(|_| Fifo::new("tile_assignments", config.fifos.tile_queue))
                .collect(),
            finished: (0..n)
                .map(|_| Fifo::new("finished_tiles", config.fifos.depth))
                .collect(),
            chips,
            cycle: 0,
            stalled_cycles: 0,
        }
    }

    /// Run until the host has every tile; `observe` is called after every
    /// cycle (the trace recorder and the progress bar hang on it).
    pub fn run(&mut self, mut observe: impl FnMut(&System)) -> Result<(), Error> {
        while !self.host.done() {
            let progress = self.tick();
            self.cycle += 1;
            observe(self);
            if progress {
                self.stalled_cycles = 0;
            } else {
                self.stalled_cycles += 1;
                if self.stalled_cycles >= self.world.config.sim.deadlock_cycles {
                    return Err(self.deadlock());
                }
            }
        }
        Ok(())
    }

    /// One cycle; returns whether anything moved.
    pub fn tick(&mut self) -> bool {
        let now = self.cycle;
        let world = self.world;
        let host_state = self.host.tick(now, &mut self.assign, &mut self.finished);
        self.host.stats.states.record(host_state);
        let mut progress = host_state == UnitState::Busy;
        let tiles_coming = self.host.tiles_left() > 0;
        for (c, chip) in self.chips.iter_mut().enumerate() {
            progress |= chip.tick(
                now,
                world,
                &mut self.assign[c],
                &mut self.finished[c],
                tiles_coming,
            );
        }
        progress
    }

    /// Every FIFO of chip `c`, in the trace's order: its two host links,
    /// then its own.
    pub fn fifo_views(&self, c: usize) -> impl Iterator<Item = &dyn FifoView> {
        [&self.assign[c] as &dyn FifoView, &self.finished[c]]
            .into_iter()
            .chain(self.chips[c].fifos.views())
    }

    fn deadlock(&self) -> Error {
        let mut waiting = Vec::new();
        let mut full = Vec::new();
        for (c, chip) in self.chips.iter().enumerate() {
            for (name, state) in chip.last_states() {
                if state != UnitState::Idle {
                    waiting.push(format!("chip{c}.{name} ({})", state.name()));
                }
            }
            for f in self.fifo_views(c) {
                if f.occupancy() >= f.capacity_messages() {
                    full.push(format!(
                        "chip{c}.{} ({}/{})",
                        f.name(),
                        f.occupancy(),
                        f.capacity_messages()
                    ));
                }
            }
        }
        Error::Deadlock {
            cycle: self.cycle,
            message: format!(
                "nothing moved for {} cycles with {} of {} tiles unfinished; units waiting: {}; full FIFOs: {}",
                self.stalled_cycles,
                self.host.tiles_total() - self.host.stats.tiles_finished as usize,
                self.host.tiles_total(),
                if waiting.is_empty() {
                    "none".into()
                } else {
                    waiting.join(", ")
                },
                if full.is_empty() {
                    "none".into()
                } else {
                    full.join(", ")
                },
            ),
        }
    }
}

impl Chip {
    /// The state of each unit in the last cycle.
    pub fn last_states(&self) -> [(&'static str, UnitState); 3] {
        [
            ("controller", self.controller.stats.states.last),
            ("ray_caster", self.ray_caster.stats.states.last),
            ("photon_gatherer", self.gatherer.stats.states.last),
        ]
    }

    fn tick(
        &mut self,
        now: u64,
        world: &World,
        tiles: &mut Fifo<TileAssignment>,
        finished: &mut Fifo<FinishedTile>,
        tiles_coming: bool,
    ) -> bool {
        let mut progress = false;
        while let Some((port, tag)) = self.dram.pop_done(now) {
            progress = true;
            match port {
                PORT_RAY_CACHE => self.ray_cache.fill(now, tag),
                PORT_PHOTON_CACHE => self.photon_cache.fill(now, tag),
                _ => self.write_acks.push_back(tag),
            }
        }
        let f = &mut self.fifos;
        let state = self.controller.tick(
            now,
            world,
            ControllerPorts {
                tiles,
                finished,
                eye_requests: &mut f.eye_requests,
                eye_hits: &mut f.eye_hits,
                hit_gathers: &mut f.hit_gathers,
                gather_results: &mut f.gather_results,
                final_gather_rays: &mut f.final_gather_rays,
                final_gather_misses: &mut f.final_gather_misses,
                indirect_results: &mut f.indirect_results,
                mem_requests: &mut f.tile_mem_requests,
                mem_responses: &mut f.tile_mem_responses,
            },
            tiles_coming,
        );
        progress |= state == UnitState::Busy;
        let active = self.controller.tiles_in_flight() > 0 || !tiles.is_empty() || tiles_coming;
        let state = self.ray_caster.tick(
            now,
            world,
            RayCasterPorts {
                eye_requests: &mut f.eye_requests,
                final_gather_rays: &mut f.final_gather_rays,
                eye_hits: &mut f.eye_hits,
                secondary_hits: &mut f.secondary_hits,
                final_gather_misses: &mut f.final_gather_misses,
                mem_requests: &mut f.ray_mem_requests,
                mem_responses: &mut f.ray_mem_responses,
            },
            active,
        );
        progress |= state == UnitState::Busy || self.ray_caster.moved;
        let state = self.gatherer.tick(
            now,
            world,
            GathererPorts {
                hit_gathers: &mut f.hit_gathers,
                secondary_hits: &mut f.secondary_hits,
                gather_results: &mut f.gather_results,
                indirect_results: &mut f.indirect_results,
                mem_requests: &mut f.photon_mem_requests,
                mem_responses: &mut f.photon_mem_responses,
            },
            active,
        );
        progress |= state == UnitState::Busy || self.gatherer.moved;
        progress |= self.ray_cache.tick(
            now,
            &mut f.ray_mem_requests,
            &mut f.ray_mem_responses,
            &mut self.dram,
            PORT_RAY_CACHE,
        );
        progress |= self.photon_cache.tick(
            now,
            &mut f.photon_mem_requests,
            &mut f.photon_mem_responses,
            &mut self.dram,
            PORT_PHOTON_CACHE,
        );
        while let Some(&id) = self.write_acks.front() {
            if f.tile_mem_responses.push(now, MemResponse { id }).is_err() {
                break;
            }
            self.write_acks.pop_front();
            progress = true;
        }
        if let Some(w) = f.tile_mem_requests.pop(now) {
            self.dram.enqueue(
                PORT_TILE_WRITES,
                DramRequest {
                    tag: w.id,
                    address: w.address,
                    bytes: w.bytes,
                    kind: w.kind,
                    write: true,
                },
            );
            progress = true;
        }
        let bus_busy = self.dram.tick(now);
        progress |= bus_busy;
        let dram_state = if bus_busy {
            UnitState::Busy
        } else if active {
            UnitState::Starved
        } else {
            UnitState::Idle
        };
        self.dram_states.add(dram_state, 1);
        progress
    }
}
