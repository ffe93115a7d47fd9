//! Wiring: builds each chip's units from the configuration and connects
//! them and the host by their FIFOs.
//!
//! Memory channels (request and response FIFOs), by [`Channel`] index:
//! the ray caster to the ray cache, the photon gatherer to the photon
//! cache, the controller's frame-buffer writes to the DRAM, each cache to
//! the level below it, and the L2 to the DRAM.
//!
//! The DRAM is the fixed model ([`Dram`]) or, with `memory.dram_model =
//! "dramsim3"` and the cargo feature `dramsim3`, DRAMsim3
//! (`crate::chip::memory::dramsim`): the same ports and channels either way.

use crate::chip::kernel::answers::AnswerQueue;
use crate::chip::kernel::fifo::{Fifo, Mark, new_mark};
use crate::chip::kernel::links::{UNIT_LINKS, place};
use crate::chip::kernel::scheduler::{HostLink, Touches};
use crate::chip::kernel::unit::{Channel, ChipLinks, Links, Unit};
use crate::chip::memory::cache::{Cache, CacheParams, CachePort};
use crate::chip::memory::dram::{Dram, DramParams, DramPort};
use crate::chip::units::controller::Controller;
use crate::chip::units::gatherer::Gatherer;
use crate::chip::units::ray_caster::RayCaster;
use crate::chip::world::World;
use crate::config::chip::{DramModel, Kernel};
use crate::error::Error;

/// What the wiring makes: the links, each chip's units in tick order, and
/// for the kernels each unit's flag and the FIFOs it touches (the host
/// first, then each chip's units, as [`crate::chip::system::System::units`]
/// lists them).
pub(crate) struct Wiring {
    pub links: Links,
    pub units: Vec<Vec<Box<dyn Unit + Send>>>,
    pub marks: Vec<Mark>,
    pub touches: Vec<Touches>,
    pub units_per_chip: usize,
}

/// Wire the chips of `world.config` and their links to the host: each
/// FIFO's two ends from the link table ([`UNIT_LINKS`]) and the memory
/// channels, so no unit lists the FIFOs it touches.
pub(crate) fn wire(world: &World) -> Result<Wiring, Error> {
    let config = world.config;
    let n = config.chips as usize;
    let depth = config.fifos.depth;
    let mut chip_links = Vec::with_capacity(n);
    let mut units = Vec::with_capacity(n);
    let mut channel_ends = Vec::new();
    for c in 0..n {
        let (links, chip_units, ends) = wire_chip(world, c, depth)?;
        chip_links.push(links);
        channel_ends = ends;
        units.push(chip_units);
    }
    let units_per_chip = units.first().map_or(0, Vec::len);
    let total = 1 + n * units_per_chip;
    let marks: Vec<Mark> = (0..total).map(|_| new_mark()).collect();
    let mut links = Links {
        assign: (0..n)
            .map(|_| Fifo::new("tile_assignments", config.fifos.tile_queue))
            .collect(),
        finished: (0..n).map(|_| Fifo::new("finished_tiles", depth)).collect(),
        chips: chip_links,
        tiles_coming: true,
    };
    // Both ends of every FIFO, as global unit indices (the host is 0).
    let global = |c: usize, place: usize| (1 + c * units_per_chip + place) as u32;
    let ends = |[writer, reader]: [u32; 2]| {
        [
            marks[writer as usize].clone(),
            marks[reader as usize].clone(),
        ]
    };
    let mut touches = vec![Touches::default(); total];
    for c in 0..n {
        let controller = global(c, place::CONTROLLER);
        links.assign[c].connect(ends([0, controller]));
        links.finished[c].connect(ends([controller, 0]));
        for r in [HostLink::Assign(c), HostLink::Finished(c)] {
            touches[0].host_links.push(r);
            touches[controller as usize].host_links.push(r);
        }
        let unit_links = UNIT_LINKS.iter().map(|&(_, from, to)| [from, to]);
        let channels = channel_ends
            .iter()
            .flat_map(|&[requester, server]| [[requester, server], [server, requester]]);
        let fifos = links.chips[c].views_mut().zip(unit_links.chain(channels));
        for (k, (fifo, [from, to])) in fifos.enumerate() {
            let [from, to] = [global(c, from), global(c, to)];
            fifo.connect(ends([from, to]));
            for g in [from, to] {
                touches[g as usize].chip_links.push(k);
                touches[g as usize].chip = Some(c);
                if g == to || fifo.width() > 0 {
                    touches[g as usize].arrival_links.push(k);
                }
            }
        }
    }
    Ok(Wiring {
        links,
        units,
        marks,
        touches,
        units_per_chip,
    })
}

/// The memory channels of a chip, as the wiring numbers them.
struct ChannelPlan {
    requests: Vec<Fifo<crate::chip::messages::MemRequest>>,
    responses: Vec<Fifo<crate::chip::messages::MemResponse>>,
    /// Per channel: the requester and the server, by [`place`].
    ends: Vec<[usize; 2]>,
}

impl ChannelPlan {
    fn add(
        &mut self,
        requests: &'static str,
        responses: &'static str,
        depth: u32,
        answers: u32,
        ends: [usize; 2],
    ) -> Channel {
        self.requests.push(Fifo::new(requests, depth));
        self.responses.push(Fifo::new(responses, answers));
        self.ends.push(ends);
        self.requests.len() - 1
    }
}

/// A chip's links, its units in tick order, and each memory channel's
/// requester and server (by [`place`]).
type Wired = (ChipLinks, Vec<Box<dyn Unit + Send>>, Vec<[usize; 2]>);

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
        ends: Vec::new(),
    };
    use place::*;
    let (below_l1, dram) = if m.l2_kib > 0 { (L2, L2 + 1) } else { (L2, L2) };
    let ray_mem = ch.add(
        "ray_mem_requests",
        "ray_mem_responses",
        depth,
        depth.max(ray_contexts),
        [RAY_CASTER, RAY_CACHE],
    );
    let photon_mem = ch.add(
        "photon_mem_requests",
        "photon_mem_responses",
        depth,
        depth.max(gather_contexts),
        [GATHERER, PHOTON_CACHE],
    );
    let tile_mem = ch.add(
        "tile_mem_requests",
        "tile_mem_responses",
        depth,
        depth,
        [CONTROLLER, dram],
    );
    let ray_below = ch.add(
        "ray_cache_misses",
        "ray_cache_fills",
        depth,
        depth,
        [RAY_CACHE, below_l1],
    );
    let photon_below = ch.add(
        "photon_cache_misses",
        "photon_cache_fills",
        depth,
        depth,
        [PHOTON_CACHE, below_l1],
    );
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
        let l2_below = ch.add("l2_misses", "l2_fills", depth, depth, [L2, dram]);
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
    debug_assert_eq!(units.len(), dram + 1, "the DRAM ticks last");
    let width = config.fifos.link_bytes_per_cycle;
    let mut links = ChipLinks::new(depth, width, ch.requests, ch.responses);
    if config.sim.kernel == Kernel::Event {
        // The first-level caches answer their engines on the fused path.
        for l1 in [ray_mem, photon_mem] {
            let f = &links.mem_responses[l1];
            links.answers[l1] = Some(AnswerQueue::new(f.name, f.capacity() as u32));
        }
    }
    Ok((links, units, ch.ends))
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
    let params = crate::chip::memory::dramsim::DramsimParams {
        part,
        channels,
        queue_per_channel: (m.dram_queue / channels).max(1),
        clock_ghz: config.chip.clock_ghz,
    };
    let dram = crate::chip::memory::dramsim::Dramsim::new(c, params, ports, m.arbitration)?;
    Ok(Box::new(dram))
}

/// Without the feature there is no DRAMsim3 (the validation says so first).
#[cfg(not(feature = "dramsim3"))]
fn dramsim3(
    _config: &crate::config::Config,
    _c: usize,
    _ports: Vec<DramPort>,
) -> Result<Box<dyn Unit + Send>, Error> {
    Err(crate::config::chip::dramsim3_unavailable())
}
