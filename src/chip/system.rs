//! Wiring: builds the host and the chips from the configuration, connects
//! their FIFOs, and runs the clock.
//!
//! Each chip is a list of [`Unit`]s ticked in the order listed: the
//! controller, the ray caster, the photon gatherer, the ray cache, the
//! photon cache, the L2 (when `memory.l2_kib > 0`), then the DRAM. The host
//! ticks first. Every FIFO has one cycle of latency, so the order only
//! decides who sees a slot freed in the same cycle.
//!
//! Memory channels (request and response FIFOs), by [`Channel`] index:
//! the ray caster to the ray cache, the photon gatherer to the photon
//! cache, the controller's frame-buffer writes to the DRAM, each cache to
//! the level below it, and the L2 to the DRAM.
//!
//! The DRAM is the fixed model ([`Dram`]) or, with `memory.dram_model =
//! "dramsim3"` and the cargo feature `dramsim3`, DRAMsim3
//! (`crate::chip::dramsim`): the same ports and channels either way.
//!
//! FIFOs account their occupancy lazily, at each push and pop.

use crate::chip::World;
use crate::chip::config::DramModel;
use crate::chip::controller::Controller;
use crate::chip::fifo::Fifo;
use crate::chip::gatherer::Gatherer;
use crate::chip::host::Host;
use crate::chip::memory::{Cache, CacheParams, CachePort, Dram, DramParams, DramPort};
use crate::chip::ray_caster::RayCaster;
use crate::chip::state::UnitState;
use crate::chip::unit::{Channel, ChipLinks, FifoView, Links, Unit, Watch};
use crate::error::Error;
use crate::render::functional::tiles;

/// One chip: its units, in tick order.
pub struct Chip {
    pub index: u32,
    pub units: Vec<Box<dyn Unit + Send>>,
    /// Per unit: what it watched after a tick in which it did not move, and
    /// the cycle its next timer fires; while both hold, it is not ticked.
    asleep: Vec<Option<(Watch, u64)>>,
}

/// Tick `unit` in cycle `now`, or replay its last cycle if it sleeps (see
/// [`Watch`]); returns `(state, moved)`.
#[inline]
fn tick_or_replay(
    unit: &mut dyn Unit,
    asleep: &mut Option<(Watch, u64)>,
    now: u64,
    links: &mut Links,
    world: &World,
    sleep: bool,
) -> (UnitState, bool) {
    if let Some((watch, wake)) = *asleep
        && now < wake
        && unit.watch(now, links) == Some(watch)
    {
        unit.repeat_last(1);
        return (unit.states().last, false);
    }
    let t = unit.tick(now, links, world);
    *asleep = None;
    if sleep
        && !t.moved
        && let Some(watch) = unit.watch(now, links)
    {
        *asleep = Some((watch, unit.next_event(now).unwrap_or(u64::MAX)));
    }
    (t.state, t.moved)
}

/// The host and its chips.
pub struct System<'w> {
    pub world: &'w World<'w>,
    pub host: Host,
    pub links: Links,
    pub chips: Vec<Chip>,
    pub cycle: u64,
    stalled_cycles: u64,
    host_asleep: Option<(Watch, u64)>,
    /// [cycles] The run stops with [`Error::Stopped`] on reaching this cycle
    /// (`--max-cycles`; `u64::MAX` for none).
    pub stop_at: u64,
}

/// The memory channels of a chip, as the wiring numbers them.
struct ChannelPlan {
    requests: Vec<Fifo<crate::chip::messages::MemRequest>>,
    responses: Vec<Fifo<crate::chip::messages::MemResponse>>,
}

impl ChannelPlan {
    fn add(
        &mut self,
        requests: &'static str,
        responses: &'static str,
        depth: u32,
        answers: u32,
    ) -> Channel {
        self.requests.push(Fifo::new(requests, depth));
        self.responses.push(Fifo::new(responses, answers));
        self.requests.len() - 1
    }
}

impl<'w> System<'w> {
    pub fn new(world: &'w World<'w>) -> Result<Self, Error> {
        let config = world.config;
        let n = config.chips as usize;
        let all = tiles(config.image.width, config.image.height, config.tile.size);
        let pixels = (config.image.width * config.image.height) as usize;
        let depth = config.fifos.depth;
        let mut chip_links = Vec::with_capacity(n);
        let mut chips = Vec::with_capacity(n);
        for c in 0..n {
            let (links, units) = wire_chip(world, c, depth)?;
            chip_links.push(links);
            chips.push(Chip {
                index: c as u32,
                asleep: vec![None; units.len()],
                units,
            });
        }
        Ok(System {
            world,
            host: Host::new(all, pixels, n),
            links: Links {
                assign: (0..n)
                    .map(|_| Fifo::new("tile_assignments", config.fifos.tile_queue))
                    .collect(),
                finished: (0..n).map(|_| Fifo::new("finished_tiles", depth)).collect(),
                chips: chip_links,
                tiles_coming: true,
            },
            chips,
            cycle: 0,
            stalled_cycles: 0,
            stop_at: u64::MAX,
            host_asleep: None,
        })
    }

    /// Every unit with its chip (`None` for the host), in tick order.
    pub fn units(&self) -> impl Iterator<Item = (Option<u32>, &dyn Unit)> {
        std::iter::once((None, &self.host as &dyn Unit)).chain(self.chips.iter().flat_map(|c| {
            c.units
                .iter()
                .map(move |u| (Some(c.index), u.as_ref() as &dyn Unit))
        }))
    }

    /// Every FIFO of chip `c`: its two host links, then its own.
    pub fn fifo_views(&self, c: usize) -> impl Iterator<Item = &dyn FifoView> {
        [
            &self.links.assign[c] as &dyn FifoView,
            &self.links.finished[c],
        ]
        .into_iter()
        .chain(self.links.chips[c].views())
    }

    /// Run until the host has every tile. `observe` is called after every
    /// cycle ticked and after every run of skipped cycles (the trace, the
    /// timeline and the progress bar hang on it); skips never cross a
    /// multiple of `interval`. An error from `observe` stops the run. With
    /// `sim.skip_idle_cycles`, runs of cycles in which nothing moves are
    /// accounted at once.
    pub fn run(
        &mut self,
        interval: u64,
        mut observe: impl FnMut(&System) -> Result<(), Error>,
    ) -> Result<(), Error> {
        let window = self.world.config.sim.deadlock_cycles;
        let skip = self.world.config.sim.skip_idle_cycles;
        while !self.host.done() {
            if self.cycle >= self.stop_at {
                return Err(Error::Stopped {
                    cycle: self.cycle,
                    limit: format!("--max-cycles {}", self.stop_at),
                    what: String::new(),
                });
            }
            let now = self.cycle;
            let (progress, moved) = self.tick();
            self.cycle += 1;
            observe(self)?;
            if progress {
                self.stalled_cycles = 0;
            } else {
                self.stalled_cycles += 1;
                if self.stalled_cycles >= window {
                    return Err(self.deadlock());
                }
            }
            if moved || !skip {
                continue;
            }
            // Cycles `now + 1 ..` repeat cycle `now` until the next event,
            // the next trace row, or the end of the deadlock window.
            // A message still crossing a wide link arrives at its own time.
            let event = self
                .units()
                .filter_map(|(_, u)| u.next_event(now))
                .chain(self.links.next_arrival(now))
                .min()
                .unwrap_or(u64::MAX);
            let boundary = (self.cycle / interval + 1) * interval;
            let mut until = event.min(boundary).min(self.stop_at);
            if !progress {
                until = until.min(self.cycle + (window - self.stalled_cycles));
            }
            if until <= self.cycle {
                continue;
            }
            let cycles = until - self.cycle;
            self.host.repeat_last(cycles);
            for chip in &mut self.chips {
                for u in &mut chip.units {
                    u.repeat_last(cycles);
                }
            }
            self.cycle = until;
            observe(self)?;
            if !progress {
                self.stalled_cycles += cycles;
                if self.stalled_cycles >= window {
                    return Err(self.deadlock());
                }
            }
        }
        Ok(())
    }

    /// One cycle; returns `(progress, moved)`: whether some unit was busy or
    /// moved (the deadlock detector's progress), and whether anything moved.
    pub fn tick(&mut self) -> (bool, bool) {
        let now = self.cycle;
        let world = self.world;
        let sleep = world.config.sim.skip_idle_cycles;
        let (state, moved) = tick_or_replay(
            &mut self.host,
            &mut self.host_asleep,
            now,
            &mut self.links,
            world,
            sleep,
        );
        let (mut progress, mut any_moved) = (state == UnitState::Busy || moved, moved);
        for chip in &mut self.chips {
            for (u, asleep) in chip.units.iter_mut().zip(&mut chip.asleep) {
                let (state, moved) =
                    tick_or_replay(u.as_mut(), asleep, now, &mut self.links, world, sleep);
                progress |= state == UnitState::Busy || moved;
                any_moved |= moved;
            }
        }
        (progress, any_moved)
    }

    fn deadlock(&self) -> Error {
        let mut waiting = Vec::new();
        let mut full = Vec::new();
        for (chip, u) in self.units() {
            if let Some(c) = chip
                && u.states().last != UnitState::Idle
            {
                waiting.push(format!("chip{c}.{}", u.describe()));
            }
        }
        for c in 0..self.chips.len() {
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
        let list = |v: Vec<String>| {
            if v.is_empty() {
                "none".to_string()
            } else {
                v.join(", ")
            }
        };
        // The one way known to deadlock the chip says so.
        let cause = if crate::fault::injected("stalling-controller") {
            "; cause: the injected fault stalling-controller stops the controller reading \
             its inputs while a send is blocked, which closes the loop controller -> ray caster \
             -> photon gatherer -> controller (docs/architecture.md, \"Deadlock\")"
        } else {
            ""
        };
        Error::Deadlock {
            cycle: self.cycle,
            message: format!(
                "nothing moved for {} cycles with {} of {} tiles unfinished; units waiting: {}; full FIFOs: {}{cause}",
                self.stalled_cycles,
                self.host.tiles_total() - self.host.stats.tiles_finished as usize,
                self.host.tiles_total(),
                list(waiting),
                list(full),
            ),
        }
    }
}

/// A chip's links and its units in tick order.
type Wired = (ChipLinks, Vec<Box<dyn Unit + Send>>);

/// The links and units of chip `c`; the DRAM is the model
/// `memory.dram_model` names.
fn wire_chip(world: &World, c: usize, depth: u32) -> Result<Wired, Error> {
    let config = world.config;
    let m = &config.memory;
    let rc = &config.ray_caster;
    let g = &config.gatherer;
    // Response FIFOs of the units hold at least one response per context,
    // so a memory answer never waits on the unit's own backlog forever.
    let ray_contexts = rc.pipelines * rc.rays_per_pipeline;
    let gather_contexts = g.engines * g.gathers_per_engine;
    let mut ch = ChannelPlan {
        requests: Vec::new(),
        responses: Vec::new(),
    };
    let ray_mem = ch.add(
        "ray_mem_requests",
        "ray_mem_responses",
        depth,
        depth.max(ray_contexts),
    );
    let photon_mem = ch.add(
        "photon_mem_requests",
        "photon_mem_responses",
        depth,
        depth.max(gather_contexts),
    );
    let tile_mem = ch.add("tile_mem_requests", "tile_mem_responses", depth, depth);
    let ray_below = ch.add("ray_cache_misses", "ray_cache_fills", depth, depth);
    let photon_below = ch.add("photon_cache_misses", "photon_cache_fills", depth, depth);
    let cache = |kib: u32, hit_cycles: u32, mshrs: u32| CacheParams {
        size_bytes: kib as u64 * 1024,
        line_bytes: m.line_bytes,
        ways: m.ways,
        hit_cycles,
        mshrs,
        ports: m.cache_ports,
    };
    let policy = m.arbitration;
    let mut units: Vec<Box<dyn Unit + Send>> = vec![
        Box::new(Controller::new(world, c, tile_mem)),
        Box::new(RayCaster::new(world, c, ray_mem)),
        Box::new(Gatherer::new(world, c, photon_mem)),
        Box::new(Cache::new(
            "ray_cache",
            c,
            cache(m.ray_cache_kib, m.hit_cycles, m.mshrs),
            vec![CachePort { channel: ray_mem }],
            ray_below,
            policy,
        )),
        Box::new(Cache::new(
            "photon_cache",
            c,
            cache(m.photon_cache_kib, m.hit_cycles, m.mshrs),
            vec![CachePort {
                channel: photon_mem,
            }],
            photon_below,
            policy,
        )),
    ];
    let tile_port = DramPort {
        name: "controller",
        channel: tile_mem,
    };
    let dram_ports = if m.l2_kib > 0 {
        let l2_below = ch.add("l2_misses", "l2_fills", depth, depth);
        let above = [ray_below, photon_below];
        units.push(Box::new(Cache::new(
            "l2",
            c,
            cache(m.l2_kib, m.l2_hit_cycles, m.mshrs * above.len() as u32),
            above.iter().map(|&channel| CachePort { channel }).collect(),
            l2_below,
            policy,
        )));
        vec![
            DramPort {
                name: "l2",
                channel: l2_below,
            },
            tile_port,
        ]
    } else {
        vec![
            DramPort {
                name: "ray_cache",
                channel: ray_below,
            },
            DramPort {
                name: "photon_cache",
                channel: photon_below,
            },
            tile_port,
        ]
    };
    units.push(match m.dram_model {
        DramModel::Fixed => Box::new(Dram::new(
            c,
            DramParams {
                bytes_per_cycle: m.dram_bytes_per_cycle(config.chip.clock_ghz),
                latency_cycles: m.dram_latency_cycles(config.chip.clock_ghz),
                queue: m.dram_queue,
            },
            dram_ports,
            policy,
        )),
        DramModel::Dramsim3 => dramsim3(config, c, dram_ports)?,
    });
    let width = config.fifos.link_bytes_per_cycle;
    let links = ChipLinks::new(depth, width, ch.requests, ch.responses);
    Ok((links, units))
}

/// DRAMsim3 as chip `c`'s DRAM: the part of `memory.dramsim3_part` with the
/// channels that give `memory.dram_gbps`.
#[cfg(feature = "dramsim3")]
fn dramsim3(
    config: &crate::config::Config,
    c: usize,
    ports: Vec<DramPort>,
) -> Result<Box<dyn Unit + Send>, Error> {
    let m = &config.memory;
    let part = m.dramsim3_part.spec();
    let channels = part
        .channels(m.dram_gbps)
        .map_err(|message| Error::Config {
            key: "memory.dram_gbps".into(),
            message,
        })?;
    let params = crate::chip::dramsim::DramsimParams {
        part,
        channels,
        queue_per_channel: (m.dram_queue / channels).max(1),
        clock_ghz: config.chip.clock_ghz,
    };
    let dram = crate::chip::dramsim::Dramsim::new(c, params, ports, m.arbitration)?;
    Ok(Box::new(dram))
}

/// Without the feature there is no DRAMsim3 (the validation says so first).
#[cfg(not(feature = "dramsim3"))]
fn dramsim3(
    _config: &crate::config::Config,
    _c: usize,
    _ports: Vec<DramPort>,
) -> Result<Box<dyn Unit + Send>, Error> {
    Err(crate::chip::config::dramsim3_unavailable())
}
