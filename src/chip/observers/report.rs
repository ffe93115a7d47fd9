//! The utilization report: counters turned into fractions and rates, once,
//! at the end of a run; and the bottleneck named.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::chip::kernel::state::{StateCounts, UnitState};
use crate::chip::kernel::unit::Role;
use crate::chip::system::System;
use crate::config::key_name;
use crate::memory::DataKind;
use crate::render::functional::Work;
use crate::table::Table;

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

/// What bounds the bottleneck unit, in one word a table can group by.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum BottleneckKind {
    /// Its pipelines are busy: more of them would help.
    Compute,
    /// Its work waits on memory with the DRAM bus at least 60% busy.
    MemoryBandwidth,
    /// Its work waits on memory with the DRAM bus less busy: the time of
    /// each access, not the bandwidth, holds it back.
    MemoryLatency,
}

#[derive(Clone, Debug, Serialize, schemars::JsonSchema)]
pub struct Bottleneck {
    /// The chip of the unit.
    pub chip: Option<u32>,
    /// The compute unit that most often computes or waits on memory.
    pub unit: &'static str,
    /// What bounds it: `compute`, `memory-bandwidth` or `memory-latency`
    /// (the rule is in the summary's last clause).
    pub kind: BottleneckKind,
    /// The state that dominates the unit's non-idle time.
    pub state: &'static str,
    /// [fraction of all cycles] The unit's time in that state.
    pub fraction: f64,
    /// The configuration keys whose change should help most, one of which
    /// `pmsim sensitivity` should rank first; empty when the counters cannot
    /// tell.
    pub levers: Vec<&'static str>,
    /// All of the above as a sentence, with the advice.
    pub summary: String,
    /// The latencies behind it: how long the unit's cache hits and misses
    /// took (p50, p99, max), how the L2 answered the L1s' misses, and the
    /// DRAM queue's share; absent when the unit has no cache or its cache
    /// was never missed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub latency: Option<String>,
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
    pub latencies: Vec<crate::chip::kernel::latency::LatencyReport>,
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
        let mut bottleneck = bottleneck(&candidates, &caches, &dram, config);
        bottleneck.latency = unit_resources(bottleneck.unit).and_then(|(_, cache, _)| {
            crate::chip::kernel::latency::bottleneck_note(&latencies, bottleneck.chip, cache)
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

    /// The report as tables a person reads.
    pub fn to_markdown(&self, scene: &str) -> String {
        let pct = |x: f64| format!("{:.1}%", 100.0 * x);
        let chip = |c: Option<u32>| c.map(|c| c.to_string()).unwrap_or_else(|| "-".into());
        let opt = |x: Option<u64>| x.map(|x| x.to_string()).unwrap_or_else(|| "-".into());
        let mut s = format!("# pmsim timing report: {scene}\n\n");
        s += &format!(
            "{} cycles at {} GHz = **{:.3} ms** per frame on {} chip(s).\n\n",
            self.cycles, self.clock_ghz, self.frame_time_ms, self.chips
        );
        s += &format!("**Bottleneck:** {}\n\n", self.bottleneck.summary);
        if let Some(note) = &self.bottleneck.latency {
            s += &format!("{note}\n\n");
        }

        s += "## Units (fractions of all cycles)\n\n";
        let mut units = Table::new([
            "chip",
            "unit",
            "busy",
            "starved",
            "blocked",
            "mem_wait",
            "idle",
            "pipelines used",
        ]);
        for u in &self.units {
            units.row([
                chip(u.chip),
                u.name.to_string(),
                pct(u.busy),
                pct(u.starved),
                pct(u.blocked),
                pct(u.mem_wait),
                pct(u.idle),
                u.pipeline_utilization
                    .map(pct)
                    .unwrap_or_else(|| "-".into()),
            ]);
        }
        s += &units.markdown();

        s += "\n## Memory\n\n";
        s += &format!(
            "DRAM: {} bytes read, {} written; {:.2} GB/s achieved of {:.2} GB/s peak; bus busy {}.\n\n",
            self.dram.bytes_read,
            self.dram.bytes_written,
            self.dram.achieved_gbps,
            self.dram.peak_gbps,
            pct(self.dram.bus_utilization)
        );
        s += &crate::memory::bytes_by_kind_table(
            &self.demand_bytes_by_kind,
            &self.dram.bytes_by_kind,
        )
        .markdown();
        s += &format!(
            "\nPhoton-map demand per photon gather: {:.0} bytes.\n\n",
            self.demand_bytes_per_gather
        );
        let mut requesters = Table::new(["requester", "bytes"]);
        for (k, b) in &self.dram.bytes_by_unit {
            requesters.row([k.to_string(), b.to_string()]);
        }
        s += &requesters.markdown();
        s += "\n";
        let mut caches = Table::new(["chip", "cache", "KiB", "hits", "misses", "hit rate"]);
        for c in &self.caches {
            caches.row([
                c.chip.to_string(),
                c.name.to_string(),
                c.size_kib.to_string(),
                c.hits.to_string(),
                c.misses.to_string(),
                pct(c.hit_rate),
            ]);
        }
        s += &caches.markdown();

        s += "\n## Latencies\n\n";
        s += "In cycles, from a request's send to its answer (`docs/report-format.md`, `latencies`).\n\n";
        let mut latencies = Table::new([
            "chip", "unit", "what", "count", "mean", "p50", "p90", "p99", "max",
        ]);
        for l in &self.latencies {
            let m = &l.summary;
            latencies.row([
                chip(l.chip),
                l.name.to_string(),
                l.of.to_string(),
                m.count.to_string(),
                format!("{:.1}", m.mean_cycles),
                m.p50_cycles.to_string(),
                m.p90_cycles.to_string(),
                m.p99_cycles.to_string(),
                m.max_cycles.to_string(),
            ]);
        }
        s += &latencies.markdown();

        s += "\n## On-chip storage\n\n";
        s += "Bytes are entries times the entry sizes of `docs/architecture.md`; peak and mean over the run.\n\n";
        let mut storage = Table::new([
            "chip",
            "unit",
            "buffer",
            "entry bytes",
            "capacity bytes",
            "peak bytes",
            "mean bytes",
        ]);
        for u in &self.storage {
            let buffers = u.buffers.iter().map(|b| {
                (
                    b.name,
                    opt(b.entry_bytes),
                    b.capacity_bytes,
                    b.peak_bytes,
                    b.mean_bytes,
                )
            });
            let all = (
                "**all**",
                String::new(),
                u.capacity_bytes,
                u.peak_bytes,
                u.mean_bytes,
            );
            for (name, entry, capacity, peak, mean) in buffers.chain([all]) {
                storage.row([
                    u.chip.to_string(),
                    u.unit.to_string(),
                    name.to_string(),
                    entry,
                    opt(capacity),
                    peak.to_string(),
                    format!("{mean:.0}"),
                ]);
            }
        }
        s += &storage.markdown();

        s += "\n## FIFOs\n\n";
        let mut fifos = Table::new([
            "chip",
            "FIFO",
            "capacity",
            "width [B/cycle]",
            "link busy",
            "pushes",
            "mean occupancy",
            "max",
            "peak bytes",
            "full",
        ]);
        for f in &self.fifos {
            let width = if f.width_bytes == 0 {
                "-".to_string()
            } else {
                f.width_bytes.to_string()
            };
            fifos.row([
                f.chip.to_string(),
                f.name.to_string(),
                f.capacity.to_string(),
                width,
                f.link_busy.map(pct).unwrap_or_else(|| "-".into()),
                f.pushes.to_string(),
                format!("{:.2}", f.mean_occupancy),
                f.max_occupancy.to_string(),
                f.peak_bytes.to_string(),
                pct(f.full_fraction),
            ]);
        }
        s += &fifos.markdown();

        let w = &self.work;
        s += "\n## Work\n\n";
        let mut work = Table::new([
            "eye rays",
            "shadow rays",
            "final-gather rays",
            "caustic gathers",
            "importance gathers",
            "indirect gathers",
            "records",
            "interpolated",
        ]);
        work.row(
            [
                w.eye_rays,
                w.shadow_rays,
                w.final_gather_rays,
                w.caustic_gathers,
                w.importance_gathers,
                w.indirect_gathers,
                w.irradiance_records,
                w.interpolated_points,
            ]
            .map(|n| n.to_string()),
        );
        s += &work.markdown();
        s += &format!(
            "\nHashed reordering: {} full-queue drains, {} partial drains, at most {} gathers queued.\n",
            self.reorder.full_drains, self.reorder.partial_drains, self.reorder.max_hash_entries
        );
        s
    }
}

/// What `pmsim sensitivity` can make larger for each unit: its compute
/// key, and its cache with that cache's size key.
fn unit_resources(unit: &str) -> Option<(&'static str, &'static str, &'static str)> {
    match unit {
        "photon_gatherer" => Some((
            key_name!(gatherer.engines),
            "photon_cache",
            key_name!(memory.photon_cache_kib),
        )),
        "ray_caster" => Some((
            key_name!(ray_caster.pipelines),
            "ray_cache",
            key_name!(memory.ray_cache_kib),
        )),
        _ => None,
    }
}

/// The chip unit that most often computes or waits on memory (a blocked
/// unit waits for the one downstream of it, a starved one for the one
/// upstream), which of the two dominates, and the configuration keys whose
/// change should help most: those `pmsim sensitivity` should rank first.
///
/// The rule. A unit computing with at least 85% of its pipelines used is
/// compute-bound: more pipelines. Otherwise its pipelines idle because its
/// work waits on memory. With the DRAM bus at least 60% busy, that is
/// bandwidth: more of it, or a larger cache for fewer misses. Otherwise, if
/// its misses (miss rate x DRAM latency) cost it more than its hits, it is
/// latency: halving the DRAM latency helps at least as much as doubling the
/// work in flight (Little's law), and a larger cache cuts the misses
/// instead; the counters cannot tell which of those two wins (measured:
/// latency first at 128x128, the cache first by a hair at 64x64 with 25 k
/// photons). If its hits cost more, it cannot tell.
fn bottleneck(
    units: &[&UnitReport],
    caches: &[CacheReport],
    dram: &DramReport,
    config: &crate::Config,
) -> Bottleneck {
    let worked = |u: &UnitReport| u.busy + u.mem_wait;
    let u = *units
        .iter()
        .max_by(|a, b| worked(a).total_cmp(&worked(b)))
        .expect("at least one chip");
    let (state, fraction) = [(UnitState::Busy, u.busy), (UnitState::MemWait, u.mem_wait)]
        .into_iter()
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .expect("three states");
    let pct = |x: f64| format!("{:.0}%", 100.0 * x);
    let resources = unit_resources(u.name);
    let memory_bound =
        state == UnitState::MemWait || u.pipeline_utilization.is_some_and(|p| p < 0.85);
    let m = &config.memory;
    let (kind, why, levers): (BottleneckKind, String, Vec<&'static str>) = if memory_bound {
        let waiting = match (state, u.pipeline_utilization) {
            (UnitState::MemWait, _) | (_, None) => "waiting on memory".to_string(),
            (_, Some(p)) => format!(
                "computing, but its pipelines are only {} used: its work waits on memory",
                pct(p)
            ),
        };
        let cache = resources.and_then(|(_, name, _)| {
            caches
                .iter()
                .find(|c| c.name == name && Some(c.chip) == u.chip)
        });
        let miss_rate = cache.map_or(0.0, |c| 1.0 - c.hit_rate);
        let cache_lever = cache.and(resources).map(|(_, _, key)| key);
        if dram.bus_utilization >= 0.6 {
            (
                BottleneckKind::MemoryBandwidth,
                format!(
                    "{waiting}, with the DRAM bus busy {}: bound by DRAM bandwidth",
                    pct(dram.bus_utilization)
                ),
                std::iter::once(key_name!(memory.dram_gbps))
                    .chain(cache_lever)
                    .collect(),
            )
        } else {
            let miss_cycles = miss_rate * m.dram_latency_cycles(config.chip.clock_ghz) as f64;
            let levers = if miss_cycles > m.hit_cycles as f64 {
                std::iter::once(key_name!(memory.dram_latency_ns))
                    .chain(cache_lever)
                    .collect()
            } else {
                Vec::new()
            };
            (
                BottleneckKind::MemoryLatency,
                format!(
                    "{waiting}, with the DRAM bus busy only {}: bound by memory latency \
                     ({} of its requests miss the cache)",
                    pct(dram.bus_utilization),
                    pct(miss_rate)
                ),
                levers,
            )
        }
    } else {
        match u.pipeline_utilization {
            Some(p) => (
                BottleneckKind::Compute,
                format!(
                    "computing, with its pipelines {} used: bound by its compute",
                    pct(p)
                ),
                resources
                    .map(|(compute, _, _)| compute)
                    .into_iter()
                    .collect(),
            ),
            None => (BottleneckKind::Compute, "computing".to_string(), Vec::new()),
        }
    };
    let quoted: Vec<String> = levers.iter().map(|k| format!("`{k}`")).collect();
    let advice = match quoted.len() {
        0 => " Which resource would help most cannot be told from these counters; `pmsim sensitivity` measures each.".to_string(),
        1 => format!(
            " The largest gain should come from {} (`pmsim sensitivity` measures each resource).",
            quoted[0]
        ),
        _ => format!(
            " The largest gain should come from {}; these counters cannot tell which (`pmsim sensitivity` measures each resource).",
            quoted.join(" or ")
        ),
    };
    Bottleneck {
        chip: u.chip,
        unit: u.name,
        kind,
        state: state.name(),
        fraction,
        levers,
        latency: None,
        summary: format!(
            "chip {} {} is {} {} of the cycles ({} busy, {} mem_wait, {} blocked); it is {}.{}",
            u.chip.unwrap_or(0),
            u.name,
            state.name(),
            pct(fraction),
            pct(u.busy),
            pct(u.mem_wait),
            pct(u.blocked),
            why,
            advice
        ),
    }
}
