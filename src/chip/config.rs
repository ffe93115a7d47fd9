//! Configuration of the chip model: unit widths, latencies, FIFO depths,
//! caches and DRAM. The defaults are the `era2007` preset; every number and
//! its source is in `docs/architecture.md`.

use serde::{Deserialize, Serialize};

use crate::chip::arbiter::Policy;

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ChipConfig {
    /// [GHz] Clock of every unit of a chip. Default 0.5.
    pub clock_ghz: f64,
}

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    /// [tiles] Tiles worked on at once. Default 2 (the seed's "two tiles").
    pub tiles_in_flight: u32,
    /// [KiB] On-chip memory for the tile records of all tiles in flight;
    /// a tile whose worst case does not fit is an error at start-up. Default 1280.
    pub tile_memory_kib: u32,
    /// [cycles/comparison] Irradiance-cache decision: one comparison of a
    /// hit point with a record (Ward's weight against `1/a`), as many as
    /// the decision makes (`plan_tile` counts them). Default 2.
    pub decide_cycles_per_comparison: u32,
    /// [cycles/cell] Building a record's pdf/cdf: per energy-table cell of
    /// each distribution built (one per record; two under `cis-product`;
    /// none under `brdf`). Default 2.
    pub pdf_cycles_per_cell: u32,
    /// [cycles/ray] Drawing one final-gather direction: the random numbers,
    /// the direction and its weights. Default 1.
    pub ray_cycles: u32,
    /// [cycles/step] One step of the binary search of the cdf, `ceil(log2
    /// cells)` for each ray drawn from the table. Default 1.
    pub cdf_cycles_per_step: u32,
    /// [cycles/hit point] Resolving one hit point of a finished tile. Default 4.
    pub resolve_cycles_per_point: u32,
    /// [cycles/term] Resolving: one record's irradiance added, weighted,
    /// into a point that interpolates. Default 1.
    pub resolve_cycles_per_term: u32,
}

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct RayCasterConfig {
    /// [pipelines] Ray pipelines (each with one traversal/intersection datapath). Default 4.
    pub pipelines: u32,
    /// [rays] Rays in flight per pipeline, to hide memory latency. Default 16.
    pub rays_per_pipeline: u32,
    /// [cycles] Pipeline occupancy of one 8-wide BVH node test. Default 2.
    pub node_cycles: u32,
    /// [cycles] Pipeline occupancy of one ray-triangle test. Default 1.
    pub triangle_cycles: u32,
    /// [cycles] Setting up a ray, or partially evaluating the BRDF at a hit. Default 4.
    pub shade_cycles: u32,
}

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct GathererConfig {
    /// [engines] kNN engines. Default 4.
    pub engines: u32,
    /// [gathers] Gathers in flight per engine, to hide memory latency. Default 8.
    pub gathers_per_engine: u32,
    /// [cycles] Engine occupancy of one kd-tree node visit. Default 1.
    pub node_cycles: u32,
    /// [cycles] Engine occupancy of one photon record (decode and accumulate). Default 1.
    pub photon_cycles: u32,
    /// [cycles] Setting up a gather and finishing its estimate. Default 4.
    pub setup_cycles: u32,
    /// Which of its three queues (importance gathers, caustic gathers, the
    /// hashed queues of indirect gathers) an engine serves next when more
    /// than one has work: `round-robin` or `priority` (in that order).
    /// Default `round-robin` (docs/architecture.md has the measurement).
    pub arbitration: Policy,
}

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct MemoryConfig {
    /// [KiB] Ray caster's cache (BVH nodes and triangles). Default 64.
    pub ray_cache_kib: u32,
    /// [KiB] Photon gatherer's cache (kd-tree nodes and photon records). Default 128.
    pub photon_cache_kib: u32,
    /// [bytes] Line size of both caches and the DRAM burst. Default 64.
    pub line_bytes: u32,
    /// [ways] Associativity of both caches. Default 4.
    pub ways: u32,
    /// [cycles] Tag check and data return of a hit. Default 2.
    pub hit_cycles: u32,
    /// [misses] Outstanding line fills per cache (MSHRs). Default 16.
    pub mshrs: u32,
    /// [requests/cycle] Requests each cache accepts per cycle (its banks). Default 4.
    pub cache_ports: u32,
    /// [GB/s] Peak DRAM bandwidth of one chip. Default 25.6.
    pub dram_gbps: f64,
    /// [ns] DRAM access latency (request to first data). Default 80.
    pub dram_latency_ns: f64,
    /// [requests] DRAM request queue, all requesters together; a full queue
    /// refuses requests, which wait in their channels. Default 64.
    pub dram_queue: u32,
    /// Which model times the DRAM: `fixed` (the bus, latency and queue
    /// above) or `dramsim3` (DRAMsim3 with `dramsim3_part`; needs the cargo
    /// feature `dramsim3`). Default `fixed`.
    pub dram_model: DramModel,
    /// The DRAM part DRAMsim3 simulates; `dram_gbps` sets its channel count.
    /// Default `DDR3_1600`.
    pub dramsim3_part: DramPart,
    /// Arbitration among the requesters of the DRAM and of the L2:
    /// `round-robin` or `priority` (ray cache, then photon cache, then the
    /// controller's writes). Default `round-robin`.
    pub arbitration: Policy,
    /// [KiB] A second-level cache shared by the chip's caches, in front of
    /// the DRAM; 0 = none. Default 0.
    pub l2_kib: u32,
    /// [cycles] Tag check and data return of an L2 hit. Default 8.
    pub l2_hit_cycles: u32,
    /// The order of the photon maps' nodes (and records) in DRAM: `heap`
    /// (level by level), `depth-first` or `veb` (van Emde Boas); see
    /// [`crate::photon::order`]. Default `heap`.
    pub kd_layout: crate::photon::order::KdLayout,
    /// The photon maps' record layout: `split` (16-byte kd node + 12-byte
    /// record) or `jensen20` (Jensen's 20-byte photon + a 4-byte flight
    /// length); see [`crate::memory::layout::PhotonLayout`]. Default `split`.
    pub photon_layout: crate::memory::layout::PhotonLayout,
}

/// Which loop runs the chip's clock (`sim.kernel`); both give the same
/// outputs, byte for byte (see [`crate::chip::system`]).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(rename_all = "lowercase")]
pub enum Kernel {
    /// Units wake on a change of their FIFOs, of their chip's activity, or
    /// at their own timers; a sleeping unit costs nothing.
    #[default]
    Event,
    /// Every unit's watched inputs are compared every cycle (the test oracle).
    Reference,
}

/// Which model times a chip's DRAM (`memory.dram_model`).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(rename_all = "lowercase")]
pub enum DramModel {
    /// A bounded queue in front of a serial bus of `dram_gbps` and a fixed
    /// `dram_latency_ns` ([`crate::chip::memory::Dram`]).
    #[default]
    Fixed,
    /// DRAMsim3: banks, rows, open-page scheduling and refresh of a real
    /// part (`crate::chip::dramsim`, cargo feature `dramsim3`).
    Dramsim3,
}

/// A DRAM part DRAMsim3 can simulate (`memory.dramsim3_part`); its numbers
/// are in [`crate::chip::dram_parts`].
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum DramPart {
    /// 64-bit DDR3-1600 (11-11-11) channels of 4 Gb x8 devices.
    #[default]
    #[serde(rename = "DDR3_1600")]
    Ddr3_1600,
    /// 128-bit HBM2 channels at 2 Gb/s per pin (8 make one stack).
    #[serde(rename = "HBM2")]
    Hbm2,
}

/// The error for `memory.dram_model = "dramsim3"` in a build without it.
pub fn dramsim3_unavailable() -> crate::error::Error {
    crate::error::Error::Config {
        key: "memory.dram_model".into(),
        message: "\"dramsim3\" needs pmsim built with the cargo feature of that name: \
                  cargo build --release --features dramsim3 (or cargo run --release \
                  --features dramsim3 -- run ...); the build compiles DRAMsim3 from \
                  source, which needs cmake and a C++ compiler"
            .into(),
    }
}

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct FifoConfig {
    /// [messages] Depth of every link between units. Default 16.
    pub depth: u32,
    /// [tiles] Host's queue of tiles assigned to each chip. Default 2.
    pub tile_queue: u32,
    /// [bytes/cycle] Width of every link between units: a message of `b`
    /// bytes occupies its link `ceil(b / width)` cycles and arrives at the
    /// end of them; 0 = no width (one cycle a message). The memory channels
    /// and the host's links have none. Default 16.
    pub link_bytes_per_cycle: u32,
}

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// [cycles] Rows of `trace.csv` are written every this many cycles. Default 10000.
    pub trace_interval_cycles: u64,
    /// [cycles] A run in which nothing moves for this long with work
    /// outstanding stops with a deadlock error. Default 100000.
    pub deadlock_cycles: u64,
    /// Account runs of cycles in which nothing moves at once instead of
    /// ticking each (the outputs are the same either way). Default true.
    pub skip_idle_cycles: bool,
    /// Which loop runs the clock: `event` (a unit is ticked only when one of
    /// its FIFOs changed, its chip's activity changed or a timer of its own
    /// fires; the default) or `reference` (every unit's inputs are compared
    /// every cycle: the simpler loop, kept as the test oracle the event
    /// kernel is held to byte for byte). Default `event`.
    pub kernel: Kernel,
    /// [MiB] Largest `trace.csv` a run may write; a run whose trace would be
    /// larger is refused before it starts. Default 256.
    pub max_trace_mib: u32,
    /// [cycles] First cycle `--perfetto` records. Default 0.
    pub perfetto_start_cycle: u64,
    /// [cycles] Cycles `--perfetto` records from there. Default 200000.
    pub perfetto_cycles: u64,
    /// [events] Most events in `trace.perfetto.json` (about 100 bytes each);
    /// the timeline stops there and says so. Default 1000000.
    pub perfetto_max_events: u64,
    /// [cycles] Interval of the FIFO and DRAM-bandwidth counters of `--perfetto`. Default 100.
    pub perfetto_sample_cycles: u64,
    /// [pixels] Column of the pixel whose requests `--perfetto` follows with
    /// flow arrows. Default 8 (in the first tile, so in the default window).
    pub perfetto_flow_x: u32,
    /// [pixels] Row of that pixel, from the top. Default 8.
    pub perfetto_flow_y: u32,
    /// [cycles] First cycle `--waveform` records in `trace.fst` or
    /// `trace.vcd`. Default 0.
    pub waveform_start_cycle: u64,
    /// [cycles] Cycles `--waveform` records from there. Default 200000.
    pub waveform_cycles: u64,
    /// [MiB] Largest waveform a run may write: a run whose waveform is
    /// estimated larger is refused before it starts, and one that outgrows
    /// it stops. Default 256.
    pub max_waveform_mib: u32,
}

impl Default for ChipConfig {
    fn default() -> Self {
        ChipConfig { clock_ghz: 0.5 }
    }
}

impl Default for ControllerConfig {
    fn default() -> Self {
        ControllerConfig {
            tiles_in_flight: 2,
            tile_memory_kib: 1280,
            decide_cycles_per_comparison: 2,
            pdf_cycles_per_cell: 2,
            ray_cycles: 1,
            cdf_cycles_per_step: 1,
            resolve_cycles_per_point: 4,
            resolve_cycles_per_term: 1,
        }
    }
}

impl Default for RayCasterConfig {
    fn default() -> Self {
        RayCasterConfig {
            pipelines: 4,
            rays_per_pipeline: 16,
            node_cycles: 2,
            triangle_cycles: 1,
            shade_cycles: 4,
        }
    }
}

impl Default for GathererConfig {
    fn default() -> Self {
        GathererConfig {
            engines: 4,
            gathers_per_engine: 8,
            node_cycles: 1,
            photon_cycles: 1,
            setup_cycles: 4,
            arbitration: Policy::RoundRobin,
        }
    }
}

impl Default for MemoryConfig {
    fn default() -> Self {
        MemoryConfig {
            ray_cache_kib: 64,
            photon_cache_kib: 128,
            line_bytes: 64,
            ways: 4,
            hit_cycles: 2,
            mshrs: 16,
            cache_ports: 4,
            dram_gbps: 25.6,
            dram_latency_ns: 80.0,
            dram_queue: 64,
            dram_model: DramModel::Fixed,
            kd_layout: crate::photon::order::KdLayout::Heap,
            photon_layout: crate::memory::layout::PhotonLayout::Split,
            dramsim3_part: DramPart::Ddr3_1600,
            arbitration: Policy::RoundRobin,
            l2_kib: 0,
            l2_hit_cycles: 8,
        }
    }
}

impl Default for FifoConfig {
    fn default() -> Self {
        FifoConfig {
            depth: 16,
            tile_queue: 2,
            link_bytes_per_cycle: 16,
        }
    }
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            trace_interval_cycles: 10_000,
            deadlock_cycles: 100_000,
            skip_idle_cycles: true,
            kernel: Kernel::Event,
            max_trace_mib: 256,
            perfetto_start_cycle: 0,
            perfetto_cycles: 200_000,
            perfetto_max_events: 1_000_000,
            perfetto_sample_cycles: 100,
            perfetto_flow_x: 8,
            perfetto_flow_y: 8,
            waveform_start_cycle: 0,
            waveform_cycles: 200_000,
            max_waveform_mib: 256,
        }
    }
}

impl SimConfig {
    /// The index of the pixel `--perfetto` follows in an image `width` wide.
    pub fn perfetto_flow_pixel(&self, width: u32) -> u32 {
        self.perfetto_flow_y
            .saturating_mul(width)
            .saturating_add(self.perfetto_flow_x)
    }
}

impl MemoryConfig {
    /// [bytes/cycle] Peak DRAM bandwidth at the chip clock.
    pub fn dram_bytes_per_cycle(&self, clock_ghz: f64) -> f64 {
        self.dram_gbps / clock_ghz
    }

    /// [cycles] DRAM latency at the chip clock, rounded up.
    pub fn dram_latency_cycles(&self, clock_ghz: f64) -> u64 {
        (self.dram_latency_ns * clock_ghz).ceil() as u64
    }
}

/// A named set of configuration keys, embedded in the binary.
pub struct Preset {
    pub name: &'static str,
    pub summary: &'static str,
    pub toml: &'static str,
}

/// The presets `--preset` accepts; the first is the defaults.
pub const PRESETS: &[Preset] = &[
    Preset {
        name: "era2007",
        summary: "the dissertation's era: 90 nm ASIC at 500 MHz, 25.6 GB/s GDDR3 (the defaults)",
        toml: include_str!("presets/era2007.toml"),
    },
    Preset {
        name: "modern",
        summary: "a 2025-class accelerator tile: 1.5 GHz, wider units, 256 GB/s GDDR6",
        toml: include_str!("presets/modern.toml"),
    },
];

pub fn preset(name: &str) -> Option<&'static Preset> {
    PRESETS.iter().find(|p| p.name == name)
}
