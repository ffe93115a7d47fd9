//! Configuration of the chip model: unit widths, latencies, FIFO depths,
//! caches and DRAM, and the presets. Each key's unit, default, allowed
//! values and meaning are its entry in [`crate::config::registry`]
//! (`pmsim keys`); the defaults are the `era2007` preset, and every number
//! and its source is in `docs/architecture.md`.

use serde::{Deserialize, Serialize};

/// `chip.*`: the clock.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ChipConfig {
    pub clock_ghz: f64,
}

/// `controller.*`: the tiles in flight and the controller's cycles.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ControllerConfig {
    pub tiles_in_flight: u32,
    pub tile_memory_kib: u32,
    pub decide_cycles_per_comparison: u32,
    pub pdf_cycles_per_cell: u32,
    pub ray_cycles: u32,
    pub cdf_cycles_per_step: u32,
    pub resolve_cycles_per_point: u32,
    pub resolve_cycles_per_term: u32,
}

/// `ray_caster.*`: the ray pipelines.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RayCasterConfig {
    pub pipelines: u32,
    pub rays_per_pipeline: u32,
    pub node_cycles: u32,
    pub triangle_cycles: u32,
    pub shade_cycles: u32,
}

/// `gatherer.*`: the kNN engines of the photon gatherer.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct GathererConfig {
    pub engines: u32,
    pub gathers_per_engine: u32,
    pub node_cycles: u32,
    pub photon_cycles: u32,
    pub setup_cycles: u32,
    pub arbitration: Policy,
}

/// `memory.*`: the caches, the L2 and the DRAM, and the photon maps' layout in it.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MemoryConfig {
    pub ray_cache_kib: u32,
    pub photon_cache_kib: u32,
    pub line_bytes: u32,
    pub ways: u32,
    pub hit_cycles: u32,
    pub mshrs: u32,
    pub cache_ports: u32,
    pub dram_gbps: f64,
    pub dram_latency_ns: f64,
    pub dram_queue: u32,
    pub dram_model: DramModel,
    pub dramsim3_part: DramPart,
    pub arbitration: Policy,
    pub l2_kib: u32,
    pub l2_hit_cycles: u32,
    pub kd_layout: crate::photon::order::KdLayout,
    pub photon_layout: crate::memory::layout::PhotonLayout,
}

/// How an arbiter ([`crate::chip::kernel::arbiter::Arbiter`]) chooses
/// among the requesters that are ready (`gatherer.arbitration`,
/// `memory.arbitration`).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Policy {
    /// The first ready requester after the one served last (fair).
    #[default]
    RoundRobin,
    /// The ready requester with the lowest index (fixed priority).
    Priority,
}

/// Which loop runs the chip's clock (`sim.kernel`); both give the same
/// outputs, byte for byte (see [`crate::chip::system`]).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Kernel {
    /// Units wake on a change of their FIFOs, of their chip's activity, or
    /// at their own timers; a sleeping unit costs nothing.
    Event,
    /// Every unit's watched inputs are compared every cycle (the test oracle).
    Reference,
}

/// Which model times a chip's DRAM (`memory.dram_model`).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum DramModel {
    /// A bounded queue in front of a serial bus of `dram_gbps` and a fixed
    /// `dram_latency_ns` ([`crate::chip::memory::dram::Dram`]).
    Fixed,
    /// DRAMsim3: banks, rows, open-page scheduling and refresh of a real
    /// part (`crate::chip::memory::dramsim`, cargo feature `dramsim3`).
    Dramsim3,
}

/// A DRAM part DRAMsim3 can simulate (`memory.dramsim3_part`); its numbers
/// are in [`crate::chip::memory::dram_parts`].
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
pub enum DramPart {
    /// 64-bit DDR3-1600 (11-11-11) channels of 4 Gb x8 devices.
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

/// `fifos.*`: the links between units.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FifoConfig {
    pub depth: u32,
    pub tile_queue: u32,
    pub link_bytes_per_cycle: u32,
}

/// `sim.*`: the run: traces, the deadlock watchdog, the kernel.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SimConfig {
    pub trace_interval_cycles: u64,
    pub deadlock_cycles: u64,
    pub skip_idle_cycles: bool,
    pub kernel: Kernel,
    pub max_trace_mib: u32,
    pub perfetto_start_cycle: u64,
    pub perfetto_cycles: u64,
    pub perfetto_max_events: u64,
    pub perfetto_sample_cycles: u64,
    pub perfetto_flow_x: u32,
    pub perfetto_flow_y: u32,
    pub waveform_start_cycle: u64,
    pub waveform_cycles: u64,
    pub max_waveform_mib: u32,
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
