//! The reference of every configuration key: `pmsim keys` and `docs/config.md`.
//!
//! Each key's type and default come from [`Config::default`] serialised, so
//! they cannot drift; [`KEYS`] adds what the code cannot tell: the unit, the
//! allowed range (as [`Config::validate`] enforces it) and a one-line meaning.
//! A test fails if a key of `Config` has no entry here or an entry names no
//! key, and checks each range against the validator at its bounds. Adding a
//! key to `Config` is one more line in [`KEYS`].

use std::fmt::Write;

use crate::config::Config;

/// The values a key accepts, as the validator checks them one key at a time.
#[derive(Clone, Copy, Debug)]
pub enum Allowed {
    /// Integers from `min` to `max`, both included.
    Int(i64, i64),
    /// Integers of at least this.
    IntAtLeast(i64),
    /// Powers of two from `min` to `max`.
    PowerOfTwo(i64, i64),
    /// Finite numbers from `min` to `max`, both included.
    Float(f64, f64),
    /// Finite numbers above this (excluded).
    FloatAbove(f64),
    /// Finite numbers of at least this.
    FloatAtLeast(f64),
    Bool,
    /// One of these strings.
    OneOf(&'static [&'static str]),
}

/// What the code cannot tell about one key.
#[derive(Clone, Copy, Debug)]
pub struct KeyDoc {
    pub key: &'static str,
    /// Unit in the style of the field docs (`KiB`, `cycles`), or "" if none.
    pub unit: &'static str,
    pub allowed: Allowed,
    pub meaning: &'static str,
    /// A constraint this key shares with others, or "" if none.
    pub also: &'static str,
}

const fn key(
    key: &'static str,
    unit: &'static str,
    allowed: Allowed,
    meaning: &'static str,
) -> KeyDoc {
    KeyDoc {
        key,
        unit,
        allowed,
        meaning,
        also: "",
    }
}

impl KeyDoc {
    const fn also(self, also: &'static str) -> KeyDoc {
        KeyDoc { also, ..self }
    }
}

use Allowed::*;

const TILE_RAYS: &str = "tile.size² × eye.samples_per_pixel × final_gather.rays ≤ 16777216";
const TILE_MEMORY: &str = "the worst case of controller.tiles_in_flight tile records must fit in \
                           controller.tile_memory_kib (checked when a timing run starts)";
const RAY_CONTEXTS: &str = "ray_caster.pipelines × ray_caster.rays_per_pipeline ≤ 1048576";
const GATHER_CONTEXTS: &str = "gatherer.engines × gatherer.gathers_per_engine ≤ 1048576";
const CACHE_SET: &str = "at least memory.line_bytes × memory.ways bytes";
const BUS_RATE: &str = "memory.dram_gbps / chip.clock_ghz ≤ 4096 bytes per cycle";
const BUS_RATE_AND_CHANNELS: &str = "memory.dram_gbps / chip.clock_ghz ≤ 4096 bytes per cycle; \
                                     with memory.dram_model = `dramsim3`, a power of two (1 to 64) \
                                     times the channel rate of memory.dramsim3_part";
const TRACE_SIZE: &str =
    "the estimated trace.csv (see docs/trace-format.md) must fit in sim.max_trace_mib";
const WAVEFORM_SIZE: &str = "the estimated waveform of `--waveform` (see docs/trace-format.md) \
                             must fit in sim.max_waveform_mib";
const DEADLOCK_WINDOW: &str = "sim.deadlock_cycles > 2 × (DRAM latency in cycles + memory.hit_cycles) \
                               (checked when a timing run starts)";
const LINK_TIME: &str = "sim.deadlock_cycles > 2 × the cycles of the largest message on its link \
                         (checked when a timing run starts)";
const MEMORY: &str = "the run's estimated memory must fit in limits.max_memory_mib, its image files in \
                      limits.max_output_mib (see limits.max_memory_mib)";
const U16: i64 = 1 << 16;
const U20: i64 = 1 << 20;

/// Every configuration key, in the order of `config.toml`.
pub const KEYS: &[KeyDoc] = &[
    key("seed", "", Int(0, i64::MAX), "Master seed of every random stream."),
    key(
        "sampling",
        "",
        OneOf(&["brdf", "photon", "cis-mixture", "cis-product"]),
        "Final-gather direction sampling: BRDF, photon energy table, their mixture, or their tabulated product.",
    ),
    key("chips", "chips", Int(1, 1024), "Chips fed by the host, each with its own memory (timing mode)."),
    key("image.width", "pixels", Int(1, 16_384), "Image width (a scene's `[image]` replaces the default).").also(MEMORY),
    key("image.height", "pixels", Int(1, 16_384), "Image height (a scene's `[image]` replaces the default).").also(MEMORY),
    key("tile.size", "pixels", Int(1, 16_384), "Side of the square tiles the host hands out; irradiance caching and both reorderings work within a tile.").also(TILE_RAYS),
    key("eye.samples_per_pixel", "rays/pixel", Int(1, 4096), "Eye rays per pixel: 1 through the pixel centre, more stratified jittered.").also(TILE_RAYS),
    key("eye.max_specular_depth", "bounces", Int(0, 1024), "Mirror/glass bounces an eye or final-gather ray may follow before it is dropped."),
    key("direct.shadow_rays", "rays/hit point", Int(1, 65_536), "Shadow rays to the area lights per hit point."),
    key("photons.global", "photons", Int(1, 100_000_000), "Records stored in the global (indirect) photon map.").also(MEMORY),
    key("photons.caustic", "photons", Int(0, 100_000_000), "Records stored in the caustic map (scenes with mirrors or glass only).").also(MEMORY),
    key("photons.max_bounces", "bounces", Int(1, 1024), "Longest photon path."),
    key("photons.max_emitted_factor", "", Int(1, 1_000_000), "Emission gives up after this many times the target number of photons were shot."),
    key("gather.k", "photons", Int(1, 65_536), "k of the indirect gathers at the secondary points y_i."),
    key("gather.importance_k", "photons", Int(1, 65_536), "k of the importance gather at x (Ravg and the energy table)."),
    key("gather.caustic_k", "photons", Int(1, 65_536), "k of the caustic gather at x."),
    key("gather.max_radius_rel", "fraction of the scene's diagonal", Float(1e-6, 1e6), "Largest gather radius (below 1e-6 its square underflows 32-bit floats in a scene of the smallest size pmsim renders)."),
    key("gather.cone_filter_k", "", FloatAtLeast(1.0), "Cone-filter constant of the caustic estimate (Jensen's k)."),
    key("final_gather.rays", "rays/record", Int(1, 65_536), "N_FG, final-gather rays per record hit point.").also(TILE_RAYS),
    key("irradiance_cache.enabled", "", Bool, "Decide per tile which hit points interpolate; off, every hit point final-gathers."),
    key("irradiance_cache.kind", "", OneOf(&["per-tile", "sequential"]), "per-tile: the seed's cache, records shared within a tile and decided before any final gather; sequential: Ward's cache over the whole image in scanline order, a point interpolating from every earlier record (functional and memory modes only)."),
    key("irradiance_cache.tolerance", "", FloatAbove(0.0), "Ward's error tolerance a: records with weight w > 1/a are used."),
    key("irradiance_cache.min_radius_rel", "fraction of the scene's diagonal", FloatAbove(0.0), "Lower clamp of Ravg.").also("at most irradiance_cache.max_radius_rel"),
    key("irradiance_cache.max_radius_rel", "fraction of the scene's diagonal", FloatAbove(0.0), "Upper clamp of Ravg.").also("at least irradiance_cache.min_radius_rel"),
    key("importance.table_theta", "cells", Int(1, 256), "Polar resolution of the energy table (uniform in cos theta)."),
    key("importance.table_phi", "cells", Int(1, 256), "Azimuthal resolution of the energy table."),
    key("importance.floor", "fraction of the mean cell energy", FloatAbove(0.0), "Floor added to every cell of the energy table."),
    key("importance.brdf_fraction", "", Float(0.0, 1.0), "N_B/N, the BRDF share of `cis-mixture` sampling."),
    key("reorder.order", "", OneOf(&["naive", "tiled", "bins", "hashed", "both", "hilbert"]), "Order of the frame's queries: scanline over the image, tiles, tiles with direction bins, with hashed queues, with both, or all photon gathers along a Hilbert curve (naive and hilbert: memory mode only)."),
    key("reorder.direction_bins", "bins", Int(1, 65_536), "Direction bins of a tile's final-gather rays (orders bins, both); 1 = off."),
    key("reorder.hash_queues", "queues", Int(1, U20), "Hashed-reordering queues of the indirect gathers (orders hashed, both); 1 = off."),
    key("reorder.queue_depth", "requests", Int(1, U20), "Depth of each hashed-reordering queue."),
    key("reorder.storage_kib", "KiB", Int(0, 1 << 22), "One budget for all on-chip reorder storage: the direction bins' rays waiting to be cast (16 bytes each; shared by the tiles in flight) and the hashed queues (64-byte entries), split by reorder.bin_storage_share when the order uses both; above 0 it bounds the bins and sets the queues' depth (replacing reorder.queue_depth); 0: a tile's rays unbounded, queue_depth decides.").also("at least the order's minimum when above 0: one ray per bin per tile in flight and one entry per queue (the error names it)"),
    key("reorder.bin_storage_share", "", Float(0.01, 0.99), "Share of reorder.storage_kib that goes to the direction bins when the order uses both reorderings; the rest is the hashed queues'."),
    key("reorder.hash_cell_rel", "fraction of the scene's diagonal", FloatAbove(0.0), "Side of the hash grid's cells."),
    key("chip.clock_ghz", "GHz", Float(0.001, 100.0), "Clock of every unit of a chip.").also(BUS_RATE),
    key("controller.tiles_in_flight", "tiles", Int(1, 64), "Tiles the controller works on at once.").also(TILE_MEMORY),
    key("controller.tile_memory_kib", "KiB", Int(1, 1 << 22), "On-chip memory for the tile records of all tiles in flight.").also(TILE_MEMORY),
    key("controller.decide_cycles_per_comparison", "cycles/comparison", Int(0, U16), "Irradiance-cache decision: one comparison of a hit point with a record (Ward's weight against 1/a), as many as the decision makes."),
    key("controller.pdf_cycles_per_cell", "cycles/cell", Int(0, U16), "Building a record's pdf/cdf, per energy-table cell of each distribution built (one per record, two under cis-product, none under brdf)."),
    key("controller.ray_cycles", "cycles/ray", Int(1, U16), "Drawing one final-gather direction: its random numbers, direction and weights."),
    key("controller.cdf_cycles_per_step", "cycles/step", Int(0, U16), "One step of the binary search of the cdf: ceil(log2 cells) steps for each ray drawn from the table."),
    key("controller.resolve_cycles_per_point", "cycles/hit point", Int(0, U16), "Resolving one hit point of a finished tile."),
    key("controller.resolve_cycles_per_term", "cycles/term", Int(0, U16), "Resolving: one record's irradiance added, weighted, into a point that interpolates from it."),
    key("ray_caster.pipelines", "pipelines", Int(1, 1024), "Ray pipelines, each with one traversal/intersection datapath.").also(RAY_CONTEXTS),
    key("ray_caster.rays_per_pipeline", "rays", Int(1, 1024), "Rays in flight per pipeline, to hide memory latency.").also(RAY_CONTEXTS),
    key("ray_caster.node_cycles", "cycles", Int(1, U16), "Pipeline occupancy of one 8-wide BVH node test."),
    key("ray_caster.triangle_cycles", "cycles", Int(1, U16), "Pipeline occupancy of one ray-triangle test."),
    key("ray_caster.shade_cycles", "cycles", Int(0, U16), "Setting up a ray, or partially evaluating the BRDF at a hit."),
    key("gatherer.engines", "engines", Int(1, 1024), "kNN engines of the photon gatherer.").also(GATHER_CONTEXTS),
    key("gatherer.gathers_per_engine", "gathers", Int(1, 1024), "Gathers in flight per engine, to hide memory latency.").also(GATHER_CONTEXTS),
    key("gatherer.node_cycles", "cycles", Int(1, U16), "Engine occupancy of one kd-tree node visit."),
    key("gatherer.photon_cycles", "cycles", Int(1, U16), "Engine occupancy of one photon record (decode and accumulate)."),
    key("gatherer.setup_cycles", "cycles", Int(0, U16), "Setting up a gather and finishing its estimate."),
    key("gatherer.arbitration", "", OneOf(&["round-robin", "priority"]), "Which queue a free engine serves when several have work: importance gathers, caustic gathers, the hashed queues of indirect gathers; priority in that order, or round-robin."),
    key("memory.ray_cache_kib", "KiB", Int(1, U20), "Ray caster's cache (BVH nodes and triangles).").also(CACHE_SET),
    key("memory.photon_cache_kib", "KiB", Int(1, U20), "Photon gatherer's cache (kd-tree nodes and photon records).").also(CACHE_SET),
    key("memory.line_bytes", "bytes", PowerOfTwo(16, 4096), "Line size of both caches and the DRAM burst."),
    key("memory.ways", "ways", Int(1, 64), "Associativity of both caches."),
    key("memory.hit_cycles", "cycles", Int(1, U16), "Tag check and data return of a cache hit."),
    key("memory.mshrs", "misses", Int(1, U16), "Outstanding line fills per cache (MSHRs)."),
    key("memory.cache_ports", "requests/cycle", Int(1, 1024), "Requests each cache accepts per cycle (its banks)."),
    key("memory.dram_gbps", "GB/s", Float(0.001, 1.0e6), "Peak DRAM bandwidth of one chip; with `dramsim3`, it sets the part's channel count.").also(BUS_RATE_AND_CHANNELS),
    key("memory.dram_latency_ns", "ns", Float(0.0, 1.0e6), "DRAM access latency, request to first data (the `fixed` model).").also(DEADLOCK_WINDOW),
    key("memory.dram_queue", "requests", Int(1, U20), "DRAM request queue, all requesters together; a full queue refuses requests, which wait in their channels. With `dramsim3`, each channel's transaction queue holds dram_queue / channels."),
    key("memory.kd_layout", "", OneOf(&["heap", "depth-first", "veb"]), "Order of the photon maps' kd-tree nodes and records in DRAM: heap (level by level, node i's children at 2i+1 and 2i+2), depth-first (a node, then its left and right subtrees) or veb (van Emde Boas: the top half of the levels, then each subtree below, recursively). Changes addresses only, never the image."),
    key("memory.photon_layout", "", OneOf(&["split", "jensen20"]), "Photon maps' record layout: split (16-byte kd node read at every visit + 12-byte record per returned photon) or jensen20 (Jensen's 20-byte photon at every visit + a 4-byte flight length per returned photon; memory mode only). Moves addresses and bytes, not the image."),
    key("memory.dram_model", "", OneOf(&["fixed", "dramsim3"]), "The DRAM's timing: `fixed` (a serial bus of dram_gbps, a fixed dram_latency_ns) or `dramsim3` (DRAMsim3 simulating memory.dramsim3_part: banks, rows, open-page scheduling, refresh).").also("`dramsim3` needs pmsim built with `--features dramsim3`"),
    key("memory.dramsim3_part", "", OneOf(&["DDR3_1600", "HBM2"]), "The part DRAMsim3 simulates: 64-bit DDR3-1600 channels (12.8 GB/s each) or 128-bit HBM2 channels at 2 Gb/s per pin (32 GB/s each); pmsim writes its configuration (docs/architecture.md, DRAM models)."),
    key("memory.arbitration", "", OneOf(&["round-robin", "priority"]), "Arbitration among the requesters of the DRAM and the L2 (priority: ray cache, photon cache, then the controller's writes)."),
    key("memory.l2_kib", "KiB", Int(0, 1 << 22), "A second-level cache shared by the chip's caches, in front of the DRAM; 0 = none.").also(CACHE_SET),
    key("memory.l2_hit_cycles", "cycles", Int(1, U16), "Tag check and data return of an L2 hit."),
    key("fifos.depth", "messages", Int(1, U20), "Depth of every link between units."),
    key("fifos.tile_queue", "tiles", Int(1, U20), "Host's queue of tiles assigned to each chip."),
    key("fifos.link_bytes_per_cycle", "bytes/cycle", Int(0, U16), "Width of every link between units: a message of b bytes occupies its link ceil(b / width) cycles and arrives at their end; 0 = one cycle a message. Memory channels and the host's links have none.").also(LINK_TIME),
    key("sim.trace_interval_cycles", "cycles", IntAtLeast(1), "trace.csv gets one row per component every this many cycles."),
    key("sim.deadlock_cycles", "cycles", IntAtLeast(1), "A run in which nothing moves this long with work outstanding stops with a deadlock error.").also(DEADLOCK_WINDOW),
    key("sim.kernel", "", OneOf(&["event", "reference"]), "The loop that runs the clock: `event` ticks a unit only when one of its FIFOs changed, its chip's activity changed or its own timer fires; `reference` compares every unit's inputs every cycle (the test oracle). The outputs are the same either way."),
    key("sim.skip_idle_cycles", "", Bool, "Account runs of cycles in which nothing moves at once instead of ticking each; the outputs are the same either way."),
    key("sim.max_trace_mib", "MiB", Int(1, U20), "Largest trace.csv a run may write; a run whose trace would be larger is refused before it starts.").also(TRACE_SIZE),
    key("sim.perfetto_start_cycle", "cycles", IntAtLeast(0), "First cycle `--perfetto` records in trace.perfetto.json."),
    key("sim.perfetto_cycles", "cycles", IntAtLeast(1), "Cycles `--perfetto` records from sim.perfetto_start_cycle."),
    key("sim.perfetto_max_events", "events", Int(1, 50_000_000), "Most events in trace.perfetto.json (about 100 bytes each); the timeline stops there and says so."),
    key("sim.perfetto_sample_cycles", "cycles", IntAtLeast(1), "Interval of the FIFO-occupancy and DRAM-bandwidth counters in trace.perfetto.json."),
    key("sim.perfetto_flow_x", "pixels", IntAtLeast(0), "Column of the pixel whose requests trace.perfetto.json follows with flow arrows (outside the image: none)."),
    key("sim.perfetto_flow_y", "pixels", IntAtLeast(0), "Row of that pixel, from the top."),
    key("sim.waveform_start_cycle", "cycles", IntAtLeast(0), "First cycle `--waveform` records in trace.fst (or trace.vcd)."),
    key("sim.waveform_cycles", "cycles", IntAtLeast(1), "Cycles `--waveform` records from sim.waveform_start_cycle.").also(WAVEFORM_SIZE),
    key("sim.max_waveform_mib", "MiB", Int(1, U20), "Largest waveform `--waveform` may write: a run whose waveform is estimated larger is refused before it starts, and one that outgrows it stops.").also(WAVEFORM_SIZE),
    key("limits.max_memory_mib", "MiB", Int(1, 1 << 24), "Largest memory a run may be estimated to need; a larger run is refused before anything is allocated, with the estimate. The estimate (src/limits.rs), made for the run's mode, threads and scene: 10 MiB and 512 B per triangle, 44/32/72 B per pixel (functional/memory/timing), 80 B per photon of both maps, the tiles at once (hit points of 256 B + 4 B per energy-table cell, 240 B per final-gather ray per thread; on the chip 160 B per ray of the tile being decided and 76 B per ray of each tile in flight), the tag arrays (16 B a line, as far as the data can touch; their allocation is refused above the limit too), memory mode's read logs and Hilbert's held gathers; on the chip with more than one thread, the indirect gathers computed ahead (up to 4096 a chip, 4 B per read).").also("at least the run's estimate"),
    key("limits.max_points", "points", Int(1, 1_000_000), "Most points a sweep may have (the product of its --grid value counts), checked before any is planned; a larger sweep is refused with its count.").also("at least the sweep's points"),
    key("limits.max_output_mib", "MiB", Int(1, 1 << 24), "Largest image.exr plus image.png a run may be estimated to write (15 B per pixel); a larger run is refused before it starts (trace.csv has sim.max_trace_mib).").also("at least the run's estimate"),
];

/// Every leaf key of `table`, dotted, with its value, in the table's order.
pub fn flatten_toml(table: &toml::Table) -> Vec<(String, toml::Value)> {
    fn walk(prefix: &str, table: &toml::Table, out: &mut Vec<(String, toml::Value)>) {
        for (k, v) in table {
            let key = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            match v {
                toml::Value::Table(t) => walk(&key, t, out),
                other => out.push((key, other.clone())),
            }
        }
    }
    let mut out = Vec::new();
    walk("", table, &mut out);
    out
}

/// The keys and values of `Config::default()`, sorted by key.
pub fn default_keys() -> Vec<(String, toml::Value)> {
    flatten_toml(&toml::Table::try_from(Config::default()).expect("defaults serialise"))
}

/// The known key closest to `unknown`, if one is close enough to be a typo,
/// or is the same key with its table left out (`photon_cache_kib`).
pub fn nearest<'a>(unknown: &str, known: impl IntoIterator<Item = &'a str>) -> Option<&'a str> {
    let mut best: Option<(usize, &str)> = None;
    for candidate in known {
        if candidate.rsplit('.').next() == Some(unknown) {
            return Some(candidate);
        }
        let distance = strsim::damerau_levenshtein(unknown, candidate);
        if best.is_none_or(|(d, _)| distance < d) {
            best = Some((distance, candidate));
        }
    }
    // A third of the key's length, at least 2: a typo, not another key.
    let limit = (unknown.chars().count() / 3).max(2);
    best.filter(|(d, _)| *d <= limit).map(|(_, k)| k)
}

impl Allowed {
    /// As the reference shows it.
    pub fn describe(&self) -> String {
        let n = |x: i64| {
            if x == i64::MAX {
                "2^63-1".to_string()
            } else {
                x.to_string()
            }
        };
        match *self {
            Int(min, max) => format!("{} to {}", n(min), n(max)),
            IntAtLeast(min) => format!("at least {min}"),
            PowerOfTwo(min, max) => format!("a power of two, {min} to {max}"),
            Float(min, max) => format!("{min} to {max}"),
            FloatAbove(min) => format!("above {min}"),
            FloatAtLeast(min) => format!("at least {min}"),
            Bool => "true or false".into(),
            OneOf(values) => values
                .iter()
                .map(|v| format!("`{v}`"))
                .collect::<Vec<_>>()
                .join(", "),
        }
    }
}

/// One row of the reference: a [`KeyDoc`] with its type and default.
pub struct KeyRow {
    pub doc: &'static KeyDoc,
    pub type_name: &'static str,
    pub default: String,
}

/// The reference rows in the order of [`KEYS`]; `Err` lists keys of `Config`
/// without an entry in [`KEYS`] and entries that name no key.
pub fn reference() -> Result<Vec<KeyRow>, String> {
    let defaults = default_keys();
    let missing: Vec<&str> = defaults
        .iter()
        .map(|(k, _)| k.as_str())
        .filter(|k| !KEYS.iter().any(|d| d.key == *k))
        .collect();
    let stale: Vec<&str> = KEYS
        .iter()
        .map(|d| d.key)
        .filter(|k| !defaults.iter().any(|(d, _)| d == k))
        .collect();
    if !missing.is_empty() || !stale.is_empty() {
        return Err(format!(
            "the key registry (src/keys.rs) disagrees with Config: no entry for [{}]; entries for unknown keys [{}]",
            missing.join(", "),
            stale.join(", ")
        ));
    }
    Ok(KEYS
        .iter()
        .map(|doc| {
            let (_, v) = defaults
                .iter()
                .find(|(k, _)| k == doc.key)
                .expect("checked above");
            KeyRow {
                doc,
                type_name: type_name(v),
                default: match v {
                    toml::Value::String(s) => s.clone(),
                    toml::Value::Float(x) => shortest_float(*x),
                    other => other.to_string(),
                },
            }
        })
        .collect())
}

/// A default as the decimal its key was written with: the shortest that
/// gives the same f32 when the value is an f32's (`0.05`, not the
/// `0.05000000074505806` its widening to f64 prints), else the f64's.
/// An f64 key whose value happens to be an f32 prints the same either way
/// unless its own shortest decimal is longer, which defaults never are.
fn shortest_float(x: f64) -> String {
    let narrow = x as f32;
    let text = if narrow as f64 == x {
        narrow.to_string()
    } else {
        x.to_string()
    };
    // A TOML float keeps its point: `1.0`, not `1`.
    if text.contains(['.', 'e', 'i', 'N']) {
        text
    } else {
        text + ".0"
    }
}

fn type_name(value: &toml::Value) -> &'static str {
    match value {
        toml::Value::Integer(_) => "integer",
        toml::Value::Float(_) => "float",
        toml::Value::Boolean(_) => "bool",
        toml::Value::String(_) => "string",
        _ => "other",
    }
}

fn allowed_text(d: &KeyDoc) -> String {
    if d.also.is_empty() {
        d.allowed.describe()
    } else {
        format!("{}; {}", d.allowed.describe(), d.also)
    }
}

/// `pmsim keys --markdown`, which is `docs/config.md`.
pub fn to_markdown(rows: &[KeyRow]) -> String {
    let mut s = String::from(
        "# Configuration keys\n\n\
         Generated by `pmsim keys --markdown`; a test fails if this file differs from its output.\n\n\
         Set keys with `--set KEY=VALUE` (repeatable) or in a TOML file given to `--config`\n\
         (tables for the part before the dot: `[memory]` then `photon_cache_kib = 256`).\n\
         Precedence, lowest first: these defaults, `--preset`, the scene's `[image]`,\n\
         `--config`, then each `--set` in order. `pmsim presets show NAME` prints a\n\
         preset's full configuration; `docs/architecture.md` gives the sources of the\n\
         chip's numbers.\n\n\
         | key | type | default | unit | allowed | meaning |\n\
         |---|---|---|---|---|---|\n",
    );
    for r in rows {
        let _ = writeln!(
            s,
            "| `{}` | {} | `{}` | {} | {} | {} |",
            r.doc.key,
            r.type_name,
            r.default,
            r.doc.unit,
            allowed_text(r.doc),
            r.doc.meaning
        );
    }
    s
}

/// `pmsim keys`: one block per key, for a terminal.
pub fn to_text(rows: &[KeyRow]) -> String {
    let mut s = String::new();
    for r in rows {
        let unit = if r.doc.unit.is_empty() {
            String::new()
        } else {
            format!(" [{}]", r.doc.unit)
        };
        let _ = writeln!(
            s,
            "{} = {}  ({}{unit}; {})\n    {}",
            r.doc.key,
            r.default,
            r.type_name,
            allowed_text(r.doc),
            r.doc.meaning
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floats_print_as_their_shortest_decimal() {
        assert_eq!(shortest_float(0.05f32 as f64), "0.05");
        assert_eq!(shortest_float(0.1f32 as f64), "0.1");
        assert_eq!(shortest_float(12.8), "12.8");
        assert_eq!(shortest_float(1.0), "1.0");
        assert_eq!(shortest_float(25.6), "25.6");
        assert_eq!(shortest_float(1e-7), "0.0000001");
    }

    #[test]
    fn nearest_finds_typos_and_missing_tables_only() {
        let known = [
            "memory.photon_cache_kib",
            "memory.ray_cache_kib",
            "gather.k",
        ];
        assert_eq!(
            nearest("memory.photon_cach_kib", known),
            Some("memory.photon_cache_kib")
        );
        assert_eq!(
            nearest("photon_cache_kib", known),
            Some("memory.photon_cache_kib")
        );
        assert_eq!(nearest("gather.kk", known), Some("gather.k"));
        assert_eq!(nearest("completely.different", known), None);
    }
}
