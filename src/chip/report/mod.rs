//! The utilization report: counters turned into fractions and rates, once,
//! at the end of a run; and the bottleneck named.

use std::collections::BTreeMap;

use serde::Serialize;

mod bottleneck;
mod markdown;

use crate::chip::state::StateCounts;
use crate::chip::system::System;
use crate::chip::unit::Role;
use crate::memory::DataKind;
use crate::render::functional::Work;
pub use bottleneck::{Bottleneck, BottleneckKind};
use bottleneck::{bottleneck, unit_resources};

#[derive(Clone, Debug, Serialize, schemars::JsonSchema)]
pub struct UnitReport {
    /// `None` for the host.
    pub chip: Option<u32>,
    /// The unit's name (`host`, `controller`, `ray_caster`, `photon_gatherer`,
    /// `ray_cache`, `photon_cache`, `l2`, `dram`).
    pub name: &'static str,
    /// `unit`, `cache` or `dram`.
    pub kind: &'static str,
    /// [fraction of all cycles] Cycles it did its own work; the five states
    /// sum to 1 (their definitions are in `docs/architecture.md`).
    pub busy: f64,
    /// [fraction of all cycles] Work on the chip, none for this unit.
    pub starved: f64,
    /// [fraction of all cycles] A message waited for room in a full FIFO.
    pub blocked: f64,
    /// [fraction of all cycles] Waiting for the memory below.
    pub mem_wait: f64,
    /// [fraction of all cycles] No tile on the chip and none coming.
    pub idle: f64,
    /// Fraction of pipeline-cycles (or engine-cycles) that computed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pipeline_utilization: Option<f64>,
    /// Records (BVH nodes, triangles, kd nodes, photons) the unit read.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub records_read: Option<u64>,
    /// [bytes] Bytes of the records the unit read or wrote, before any cache.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub demand_bytes: Option<u64>,
}

#[derive(Clone, Debug, Serialize, schemars::JsonSchema)]
pub struct FifoReport {
    pub chip: u32,
    /// The FIFO's name (see `docs/architecture.md`).
    pub name: &'static str,
    /// [messages]
    pub capacity: u64,
    /// [bytes/cycle] The link's width; 0 = none.
    pub width_bytes: u32,
    /// [messages] Messages pushed over the run.
    pub pushes: u64,
    /// [messages] Mean over all cycles, and the most at once.
    pub mean_occupancy: f64,
    pub max_occupancy: u64,
    /// [bytes] Mean and most bytes held.
    pub mean_bytes: f64,
    pub peak_bytes: u64,
    /// [fraction of all cycles] Cycles that ended with the FIFO full.
    pub full_fraction: f64,
    /// Fraction of the cycles in which the link carried a message (links
    /// with a width only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub link_busy: Option<f64>,
}

/// One buffer of a unit's on-chip storage.
#[derive(Clone, Debug, Serialize, schemars::JsonSchema)]
pub struct BufferReport {
    pub name: &'static str,
    /// [bytes] Size of one entry, when all have one size.
    pub entry_bytes: Option<u64>,
    /// [bytes] What it can hold, when it has a bound of its own.
    pub capacity_bytes: Option<u64>,
    /// [bytes] Most held at the end of a cycle, and the mean over all cycles.
    pub peak_bytes: u64,
    pub mean_bytes: f64,
}

/// A unit's on-chip storage: its buffers and their total.
#[derive(Clone, Debug, Serialize, schemars::JsonSchema)]
pub struct StorageReport {
    pub chip: u32,
    pub unit: &'static str,
    /// [bytes] The unit's on-chip memory for these buffers, when known.
    pub capacity_bytes: Option<u64>,
    /// [bytes] Most the buffers held together at the end of a cycle, and the mean.
    pub peak_bytes: u64,
    pub mean_bytes: f64,
    pub buffers: Vec<BufferReport>,
}

#[derive(Clone, Debug, Serialize, schemars::JsonSchema)]
pub struct CacheReport {
    pub chip: u32,
    /// `ray_cache`, `photon_cache` or `l2`.
    pub name: &'static str,
    /// [KiB]
    pub size_kib: u64,
    /// [requests]
    pub hits: u64,
    /// Misses that started a line fill, plus those merged into one in flight.
    pub misses: u64,
    /// [requests] Misses merged into a line fill already in flight.
    pub merged_misses: u64,
    /// hits / (hits + misses).
    pub hit_rate: f64,
    /// [bytes] Bytes asked of the level below (fills times the line).
    pub bytes_below: u64,
}

#[derive(Clone, Debug, Serialize, schemars::JsonSchema)]
pub struct DramReport {
    /// [bytes] Read from DRAM, all chips.
    pub bytes_read: u64,
    /// [bytes] Written to DRAM (finished tiles' frame buffers), all chips.
    pub bytes_written: u64,
    /// [GB/s] Peak of all chips together.
    pub peak_gbps: f64,
    /// [GB/s] Bytes read and written over the frame time.
    pub achieved_gbps: f64,
    /// Fraction of chip-cycles in which a DRAM bus carried data.
    pub bus_utilization: f64,
    /// [bytes] By kind of data (`bvh_node`, `triangle`, `kd_node`,
    /// `photon_record`, `tile_data`).
    pub bytes_by_kind: BTreeMap<&'static str, u64>,
    /// [bytes] By requesting unit (the cache or port that asked).
    pub bytes_by_unit: BTreeMap<&'static str, u64>,
    /// [cycles] Chip-cycles in which a request waited for room in a full DRAM queue.
    pub queue_full_cycles: u64,
    /// [requests] Most requests in one chip's DRAM queue at once.
    pub max_queued: u64,
}

#[derive(Clone, Debug, Serialize, schemars::JsonSchema)]
pub struct ReorderReport {
    /// [drains] Hash queues drained because they filled, and drained partly full.
    pub full_drains: u64,
    pub partial_drains: u64,
    /// [entries] Most gathers held in one chip's hash queues at once.
    pub max_hash_entries: u64,
    /// [cycles] Cycles secondary hits waited for room in a full hash queue.
    pub hash_full_cycles: u64,
}

#[derive(Clone, Debug, Serialize, schemars::JsonSchema)]
pub struct Report {
    pub chips: u32,
    /// [cycles] Cycles simulated: the frame's length on the chip.
    pub cycles: u64,
    /// [GHz] `chip.clock_ghz`.
    pub clock_ghz: f64,
    /// [ms] cycles / clock.
    pub frame_time_ms: f64,
    pub units: Vec<UnitReport>,
    pub fifos: Vec<FifoReport>,
    pub caches: Vec<CacheReport>,
    pub dram: DramReport,
    pub reorder: ReorderReport,
    /// On-chip storage of each unit that has buffers, per chip.
    pub storage: Vec<StorageReport>,
    /// [bytes] What the algorithm asked of memory, by kind, before any
    /// cache (the papers' "raw bandwidth"); keyed like `dram.bytes_by_kind`.
    pub demand_bytes_by_kind: BTreeMap<&'static str, u64>,
    /// [bytes/gather] Photon-map demand bytes per photon gather.
    pub demand_bytes_per_gather: f64,
    pub work: Work,
    pub bottleneck: Bottleneck,
    /// Latency distributions (see `docs/report-format.md`): each cache's
    /// line requests (hits and misses apart, the L2's too), the DRAM's
    /// queueing delay, the controller's requests by kind, the indirect
    /// gathers, and the tiles.
    pub latencies: Vec<crate::chip::latency::LatencyReport>,
}

fn ratio(a: u64, b: u64) -> f64 {
    if b == 0 { 0.0 } else { a as f64 / b as f64 }
}

fn unit_report(
    chip: Option<u32>,
    name: &'static str,
    kind: &'static str,
    s: &StateCounts,
    pipeline: Option<(u64, u64)>,
) -> UnitReport {
    let t = s.total();
    UnitReport {
        chip,
        name,
        kind,
        busy: ratio(s.busy, t),
        starved: ratio(s.starved, t),
        blocked: ratio(s.blocked, t),
        mem_wait: ratio(s.mem_wait, t),
        idle: ratio(s.idle, t),
        pipeline_utilization: pipeline.map(|(busy, pipes)| ratio(busy, t * pipes)),
        records_read: None,
        demand_bytes: None,
    }
}

impl Report {
    pub fn new(system: &System, work: &Work) -> Self {
        let config = system.world.config;
        let cycles = system.cycle;
        let clock = config.chip.clock_ghz;
        let mut units = Vec::new();
        let mut compute = Vec::new();
        let mut caches = Vec::new();
        let mut bytes_by_kind: BTreeMap<&'static str, u64> = BTreeMap::new();
        let mut bytes_by_unit: BTreeMap<&'static str, u64> = BTreeMap::new();
        let (mut read, mut written, mut bus_busy) = (0, 0, 0);
        let (mut queue_full_cycles, mut max_queued) = (0, 0);
        let mut demand = [0u64; 5];
        let mut reorder = ReorderReport {
            full_drains: 0,
            partial_drains: 0,
            max_hash_entries: 0,
            hash_full_cycles: 0,
        };
        let mut storage = Vec::new();
        let latencies = crate::chip::latency::reports(system);
        for (chip, u) in system.units() {
            if let Some(st) = u.storage() {
                let mean = |sum: u64| ratio(sum, cycles);
                let (peak, sum) = st.total.until(cycles);
                storage.push(StorageReport {
                    chip: chip.unwrap_or(0),
                    unit: u.name(),
                    capacity_bytes: st.capacity_bytes,
                    peak_bytes: peak,
                    mean_bytes: mean(sum),
                    buffers: st
                        .buffers
                        .iter()
                        .map(|b| {
                            let (peak, sum) = b.meter.until(cycles);
                            BufferReport {
                                name: b.name,
                                entry_bytes: b.entry_bytes,
                                capacity_bytes: b.capacity_bytes,
                                peak_bytes: peak,
                                mean_bytes: mean(sum),
                            }
                        })
                        .collect(),
                });
            }
            let p = u.probe();
            let mut report = unit_report(chip, u.name(), u.role().name(), &p.states, p.pipeline);
            report.records_read = p.records_read;
            if let Some(d) = p.demand_bytes {
                report.demand_bytes = Some(d.iter().sum());
                for (total, b) in demand.iter_mut().zip(d) {
                    *total += b;
                }
            }
            if u.role() == Role::Compute {
                compute.push(units.len());
            }
            units.push(report);
            if let Some((s, size_bytes)) = p.cache {
                let misses = s.misses + s.merged_misses;
                caches.push(CacheReport {
                    chip: chip.unwrap_or(0),
                    name: u.name(),
                    size_kib: size_bytes / 1024,
                    hits: s.hits,
                    misses,
                    merged_misses: s.merged_misses,
                    hit_rate: ratio(s.hits, s.hits + misses),
                    bytes_below: s.misses * config.memory.line_bytes as u64,
                });
            }
            if let Some((d, ports)) = &p.dram {
                read += d.bytes_read;
                written += d.bytes_written;
                bus_busy += d.busy_cycles;
                queue_full_cycles += d.queue_full_cycles;
                max_queued = max_queued.max(d.max_queued);
                for (port, kinds) in d.bytes_by_port_kind.iter().enumerate() {
                    for kind in DataKind::ALL {
                        let b = kinds[kind as usize];
                        *bytes_by_kind.entry(kind.name()).or_default() += b;
                        *bytes_by_unit.entry(ports[port].name).or_default() += b;
                    }
                }
            }
            if let Some(r) = p.reorder {
                reorder.full_drains += r.full_drains;
                reorder.partial_drains += r.partial_drains;
                reorder.max_hash_entries = reorder.max_hash_entries.max(r.max_hash_entries);
                reorder.hash_full_cycles += r.hash_full_cycles;
            }
        }
        let mut fifos = Vec::new();
        for chip in &system.chips {
            for f in system.fifo_views(chip.index as usize) {
                let stats = f.fifo_stats(cycles);
                fifos.push(FifoReport {
                    chip: chip.index,
                    name: f.name(),
                    capacity: f.capacity_messages() as u64,
                    width_bytes: f.width(),
                    pushes: stats.pushes,
                    mean_occupancy: ratio(stats.occupancy_sum, cycles),
                    max_occupancy: stats.max_occupancy,
                    mean_bytes: ratio(stats.bytes_sum, cycles),
                    peak_bytes: stats.max_bytes,
                    link_busy: (f.width() > 0).then(|| ratio(stats.link_busy_cycles, cycles)),
                    full_fraction: ratio(stats.full_cycles, cycles),
                });
            }
        }
        let seconds = cycles as f64 / (clock * 1e9);
        let dram = DramReport {
            bytes_read: read,
            bytes_written: written,
            peak_gbps: config.memory.dram_gbps * config.chips as f64,
            achieved_gbps: if seconds > 0.0 {
                (read + written) as f64 / seconds / 1e9
            } else {
                0.0
            },
            bus_utilization: ratio(bus_busy, cycles * config.chips as u64),
            bytes_by_kind,
            bytes_by_unit,
            queue_full_cycles,
            max_queued,
        };
        let candidates: Vec<&UnitReport> = compute.iter().map(|&i| &units[i]).collect();
        let mut bottleneck = bottleneck(&candidates, &caches, &dram, config);
        bottleneck.latency = unit_resources(bottleneck.unit).and_then(|(_, cache, _)| {
            crate::chip::latency::bottleneck_note(&latencies, bottleneck.chip, cache)
        });
        Report {
            chips: config.chips,
            cycles,
            clock_ghz: clock,
            frame_time_ms: seconds * 1e3,
            units,
            fifos,
            caches,
            dram,
            reorder,
            storage,
            demand_bytes_by_kind: crate::memory::bytes_by_kind(&demand),
            demand_bytes_per_gather: crate::memory::photon_bytes_per_gather(
                &demand,
                work.caustic_gathers + work.importance_gathers + work.indirect_gathers,
            ),
            work: work.clone(),
            bottleneck,
            latencies,
        }
    }
}
