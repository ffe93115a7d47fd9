//! The utilization report: counters turned into fractions and rates, once,
//! at the end of a run; and the bottleneck named.

mod bottleneck;
mod markdown;
mod numbers;

use std::collections::BTreeMap;

use crate::chip::kernel::state::StateCounts;
use crate::chip::kernel::unit::Role;
use crate::chip::system::System;
use crate::memory::DataKind;
use crate::render::functional::Work;
use bottleneck::{bottleneck, unit_levers};
pub use numbers::{
    Bottleneck, BottleneckKind, BufferReport, CacheReport, DramReport, FifoReport, ReorderReport,
    Report, StorageReport, UnitReport,
};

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
        let latencies = crate::chip::observers::distributions::reports(system);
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
        let levers = unit_levers(&system.chips[0].units);
        let mut bottleneck = bottleneck(&candidates, &caches, &dram, &levers, config);
        bottleneck.latency = levers.of(bottleneck.unit).and_then(|r| {
            crate::chip::observers::distributions::bottleneck_note(
                &latencies,
                bottleneck.chip,
                r.cache,
            )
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
