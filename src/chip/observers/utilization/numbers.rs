//! The report's numbers: plain structs, filled once at the end of a run
//! ([`super::Report::new`]) and serialised into `report.json`.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::render::functional::Work;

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
    pub latencies: Vec<crate::chip::observers::distributions::LatencyReport>,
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
    /// The unit that bounds the frame: the compute unit that most often
    /// computes or waits on memory, or the controller when that unit
    /// starves for the controller's work (the rule is in the summary).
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
