//! The registry of configuration keys: each key's name, type, default,
//! unit, allowed values and meaning, declared once, in [`KEYS`].
//!
//! Everything else about a key comes from its entry: [`Config::default`]
//! (the entries' defaults, deserialised, so a field of [`Config`] without
//! an entry, or an entry without a field, fails at once), the check of
//! its value alone ([`Key::check`], run by [`Config::validate`]),
//! `pmsim keys` and `docs/config.md` ([`crate::keys`]), the names `--set`,
//! `--config` and the presets may use, and the key an unknown one is
//! taken for ([`nearest`]). Checks that relate several keys are in
//! [`super::validate`].
//!
//! An entry is `key!(table.field = default, unit, allowed, meaning)`; the
//! compiler checks that the field exists, and the default has the field's
//! type. A key whose type gives its values (a `bool`, an enum: see
//! [`super::Choice`]) is `key!(table.field = default, meaning)`. Adding a
//! key is its field in its table's struct and its entry here.
//!
//! The upper bounds keep a typo from exhausting memory or running for
//! days; each is far beyond what a useful run needs.
//!
//! The file is long because it is one table of every key: split by
//! section, the table would no longer be the one place a key is declared.

use std::fmt;
use std::sync::LazyLock;

use serde::Serialize;

use super::chip::{
    ChipConfig, ControllerConfig, DramModel, DramPart, FifoConfig, GathererConfig, Kernel,
    MemoryConfig, Policy, RayCasterConfig, SimConfig,
};
use super::choice::Choice;
use super::types::*;
use crate::error::Error;
use crate::memory::layout::PhotonLayout;
use crate::photon::order::KdLayout;

/// The values a key accepts, as [`Key::check`] checks them.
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
    /// One of these names (an enum's: [`Choice::names`]).
    OneOf(&'static [&'static str]),
}

use Allowed::*;

/// A key's value, as the registry checks and prints it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Value {
    Int(u64),
    F32(f32),
    F64(f64),
    Bool(bool),
    /// An enum's value, by its name.
    Name(&'static str),
}

/// The types a key can have.
pub trait KeyType: Serialize + Copy {
    fn value(self) -> Value;

    /// The values every value of the type is allowed to take, when the
    /// type alone tells them (`bool`, an enum); a number's entry gives its
    /// range instead.
    fn implied() -> Option<Allowed> {
        None
    }
}

/// `KeyType` for the numbers, each its kind of [`Value`].
macro_rules! numbers {
    ($($type:ty => $kind:ident),+ $(,)?) => {
        $(impl KeyType for $type {
            fn value(self) -> Value {
                Value::$kind(self.into())
            }
        })+
    };
}

numbers!(u32 => Int, u64 => Int, f32 => F32, f64 => F64);

impl KeyType for bool {
    fn value(self) -> Value {
        Value::Bool(self)
    }

    fn implied() -> Option<Allowed> {
        Some(Bool)
    }
}

impl<T: Choice> KeyType for T {
    fn value(self) -> Value {
        Value::Name(self.name())
    }

    fn implied() -> Option<Allowed> {
        // Once per key, when the registry is built.
        Some(OneOf(Box::leak(T::names().into_boxed_slice())))
    }
}

/// One configuration key.
#[derive(Clone, Copy, Debug)]
pub struct Key {
    /// Dotted, as `--set` takes it: `memory.photon_cache_kib`.
    pub key: &'static str,
    /// Unit in the style of the field docs (`KiB`, `cycles`), or "" if none.
    pub unit: &'static str,
    pub allowed: Allowed,
    pub meaning: &'static str,
    /// A constraint this key shares with others, or "" if none.
    pub also: &'static str,
    pub default: Value,
    /// The error when the value is not allowed, with `{min}`, `{max}` and
    /// `{got}` filled in; "" for the text of [`Key::allowed`]'s kind.
    refusal: &'static str,
    /// The key's value in a configuration.
    read: fn(&Config) -> Value,
}

/// The dotted name of the key at a field path of [`Config`], which the
/// compiler checks names a key (a leaf of a key's type, not a table):
/// `key_name!(memory.photon_cache_kib)` is `"memory.photon_cache_kib"`.
macro_rules! key_name {
    ($head:ident $(. $tail:ident)*) => {{
        let _: fn(&$crate::config::Config) = |c| {
            let _ = $crate::config::KeyType::value(c.$head$(.$tail)*);
        };
        concat!(stringify!($head) $(, ".", stringify!($tail))*)
    }};
}
pub(crate) use key_name;

/// One entry of [`KEYS`]: `key!(path = default, unit, allowed, meaning)`,
/// or `key!(path = default, meaning)` for a key whose type tells its values.
macro_rules! key {
    ($head:ident $(. $tail:ident)* = $default:expr, $unit:expr, $allowed:expr, $meaning:expr $(,)?) => {
        Key::new(
            key_name!($head $(. $tail)*),
            |c| &c.$head$(.$tail)*,
            |c| KeyType::value(c.$head$(.$tail)*),
            $default,
            $unit,
            Some($allowed),
            $meaning,
        )
    };
    ($head:ident $(. $tail:ident)* = $default:expr, $meaning:expr $(,)?) => {
        Key::new(
            key_name!($head $(. $tail)*),
            |c| &c.$head$(.$tail)*,
            |c| KeyType::value(c.$head$(.$tail)*),
            $default,
            "",
            None,
            $meaning,
        )
    };
}

impl Key {
    /// An entry; `field` gives the default its type.
    fn new<T: KeyType>(
        key: &'static str,
        _field: fn(&Config) -> &T,
        read: fn(&Config) -> Value,
        default: T,
        unit: &'static str,
        allowed: Option<Allowed>,
        meaning: &'static str,
    ) -> Key {
        let allowed = match (allowed, T::implied()) {
            (Some(a), None) | (None, Some(a)) => a,
            (None, None) => panic!("registry: {key} is a number; its entry gives its range"),
            (Some(_), Some(_)) => panic!("registry: {key}'s type gives its values, not its entry"),
        };
        Key {
            key,
            unit,
            allowed,
            meaning,
            also: "",
            default: default.value(),
            refusal: "",
            read,
        }
    }

    fn also(self, also: &'static str) -> Key {
        Key { also, ..self }
    }

    /// A text of its own for the error (`{min}`, `{max}`, `{got}` are filled in).
    fn refusal(self, refusal: &'static str) -> Key {
        Key { refusal, ..self }
    }

    /// The key's value in `config`.
    pub fn value(&self, config: &Config) -> Value {
        (self.read)(config)
    }

    /// Refuse a value of this key that is not allowed, whatever the others'.
    pub fn check(&self, config: &Config) -> Result<(), Error> {
        let got = self.value(config);
        if self.allowed.admits(got) {
            return Ok(());
        }
        let (min, max) = self.allowed.bounds();
        let text = if self.refusal.is_empty() {
            self.allowed.refusal()
        } else {
            self.refusal
        };
        Err(Error::Config {
            key: self.key.into(),
            message: text
                .replace("{min}", &min)
                .replace("{max}", &max)
                .replace("{got}", &got.to_string()),
        })
    }
}

impl Allowed {
    /// Whether `value` is allowed; a value of another kind never is. An
    /// `f32` is compared with the bounds as `f32`s, so that the bounds
    /// themselves are allowed.
    pub fn admits(&self, value: Value) -> bool {
        match (*self, value) {
            (Int(min, max), Value::Int(v)) => (min as i128..=max as i128).contains(&(v as i128)),
            (IntAtLeast(min), Value::Int(v)) => v as i128 >= min as i128,
            (PowerOfTwo(min, max), Value::Int(v)) => {
                v.is_power_of_two() && (min as i128..=max as i128).contains(&(v as i128))
            }
            (Float(..) | FloatAbove(_) | FloatAtLeast(_), Value::F32(v)) => {
                self.admits_float(v as f64, |b| b as f32 as f64)
            }
            (Float(..) | FloatAbove(_) | FloatAtLeast(_), Value::F64(v)) => {
                self.admits_float(v, |b| b)
            }
            (Bool, Value::Bool(_)) => true,
            (OneOf(names), Value::Name(n)) => names.contains(&n),
            _ => false,
        }
    }

    fn admits_float(&self, v: f64, bound: impl Fn(f64) -> f64) -> bool {
        v.is_finite()
            && match *self {
                Float(min, max) => bound(min) <= v && v <= bound(max),
                FloatAbove(min) => v > bound(min),
                FloatAtLeast(min) => v >= bound(min),
                _ => false,
            }
    }

    /// The error of a value out of range, by kind.
    fn refusal(&self) -> &'static str {
        match self {
            Int(..) => "must be between {min} and {max} (got {got})",
            IntAtLeast(_) => "must be at least {min}",
            PowerOfTwo(..) => "must be a power of two from {min} to {max} (got {got})",
            Float(..) => "must be a finite number from {min} to {max} (got {got})",
            FloatAbove(_) => "must be a finite number above {min} (got {got})",
            FloatAtLeast(_) => "must be at least {min} (got {got})",
            Bool | OneOf(_) => "must be one of {min} (got {got})",
        }
    }

    /// The bounds as the errors print them (`{min}`, `{max}`).
    fn bounds(&self) -> (String, String) {
        match *self {
            Int(min, max) | PowerOfTwo(min, max) => (min.to_string(), max.to_string()),
            IntAtLeast(min) => (min.to_string(), String::new()),
            Float(min, max) => (min.to_string(), max.to_string()),
            FloatAbove(min) | FloatAtLeast(min) => (min.to_string(), String::new()),
            Bool | OneOf(_) => (self.describe(), String::new()),
        }
    }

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

impl Value {
    /// Its type in the reference.
    pub fn type_name(self) -> &'static str {
        match self {
            Value::Int(_) => "integer",
            Value::F32(_) | Value::F64(_) => "float",
            Value::Bool(_) => "bool",
            Value::Name(_) => "string",
        }
    }

    /// As `config.toml` holds it.
    pub fn to_toml(self) -> toml::Value {
        match self {
            Value::Int(v) => toml::Value::Integer(v as i64),
            Value::F32(v) => toml::Value::Float(v as f64),
            Value::F64(v) => toml::Value::Float(v),
            Value::Bool(v) => toml::Value::Boolean(v),
            Value::Name(v) => toml::Value::String(v.into()),
        }
    }

    /// As the reference shows a default: a float keeps its point (`1.0`),
    /// an `f32` is its own shortest decimal (`0.05`).
    pub fn to_default_text(self) -> String {
        let float = |text: String| {
            if text.contains(['.', 'e', 'i', 'N']) {
                text
            } else {
                text + ".0"
            }
        };
        match self {
            Value::F32(v) => float(v.to_string()),
            Value::F64(v) => float(v.to_string()),
            other => other.to_string(),
        }
    }
}

impl fmt::Display for Value {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Value::Int(v) => write!(f, "{v}"),
            Value::F32(v) => write!(f, "{v}"),
            Value::F64(v) => write!(f, "{v}"),
            Value::Bool(v) => write!(f, "{v}"),
            Value::Name(v) => write!(f, "{v}"),
        }
    }
}

/// Largest image side accepted (a 16k x 16k frame buffer is already 3 GiB of hit points).
pub const MAX_IMAGE_SIDE: u32 = 16_384;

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
const DEADLOCK_WINDOW: &str = "sim.deadlock_cycles > 2 × a memory request's longest wait: its \
                               channels, memory.hit_cycles, the L2's, the DRAM latency (with \
                               `dramsim3`, a bound from its part's timings) and a line's transfer \
                               (checked when a timing run starts)";
const LINK_TIME: &str = "sim.deadlock_cycles > 2 × the cycles of the largest message on its link \
                         (checked when a timing run starts)";
const MEMORY: &str = "the run's estimated memory must fit in limits.max_memory_mib, its image files in \
                      limits.max_output_mib (see limits.max_memory_mib)";
const PIXELS: &str = "must be between {min} and {max} pixels (got {got})";
const U16: i64 = 1 << 16;
const U20: i64 = 1 << 20;

/// Every configuration key, in the order of `pmsim keys`.
pub static KEYS: LazyLock<Vec<Key>> = LazyLock::new(table);

fn table() -> Vec<Key> {
    vec![
        key!(seed = 1, "", Int(0, i64::MAX), "Master seed of every random stream."),
        key!(sampling = Sampling::CisMixture, "Final-gather direction sampling: BRDF, photon energy table, their mixture, or their tabulated product."),
        key!(chips = 1, "chips", Int(1, 1024), "Chips fed by the host, each with its own memory (timing mode)."),
        key!(image.width = 128, "pixels", Int(1, MAX_IMAGE_SIDE as i64), "Image width (a scene's `[image]` replaces the default).").also(MEMORY).refusal(PIXELS),
        key!(image.height = 128, "pixels", Int(1, MAX_IMAGE_SIDE as i64), "Image height (a scene's `[image]` replaces the default).").also(MEMORY).refusal(PIXELS),
        key!(tile.size = 16, "pixels", Int(1, MAX_IMAGE_SIDE as i64), "Side of the square tiles the host hands out; irradiance caching and both reorderings work within a tile.").also(TILE_RAYS),
        key!(eye.samples_per_pixel = 1, "rays/pixel", Int(1, 4096), "Eye rays per pixel: 1 through the pixel centre, more stratified jittered.").also(TILE_RAYS),
        key!(eye.max_specular_depth = 8, "bounces", Int(0, 1024), "Mirror/glass bounces an eye or final-gather ray may follow before it is dropped."),
        key!(direct.shadow_rays = 16, "rays/hit point", Int(1, 65_536), "Shadow rays to the area lights per hit point."),
        key!(photons.global = 100_000, "photons", Int(1, 100_000_000), "Records stored in the global (indirect) photon map.").also(MEMORY),
        key!(photons.caustic = 50_000, "photons", Int(0, 100_000_000), "Records stored in the caustic map (scenes with mirrors or glass only).").also(MEMORY),
        key!(photons.max_bounces = 16, "bounces", Int(1, 1024), "Longest photon path."),
        // So that a map whose paths are rare stays short instead of looping.
        key!(photons.max_emitted_factor = 200, "", Int(1, 1_000_000), "Emission gives up after this many times the target number of photons were shot."),
        key!(gather.k = 64, "photons", Int(1, 65_536), "k of the indirect gathers at the secondary points y_i."),
        key!(gather.importance_k = 128, "photons", Int(1, 65_536), "k of the importance gather at x (Ravg and the energy table)."),
        key!(gather.caustic_k = 64, "photons", Int(1, 65_536), "k of the caustic gather at x."),
        key!(gather.max_radius_rel = 0.05, "fraction of the scene's diagonal", Float(1e-6, 1e6), "Largest gather radius (below 1e-6 its square underflows 32-bit floats in a scene of the smallest size pmsim renders)."),
        key!(gather.cone_filter_k = 1.1, "", FloatAtLeast(1.0), "Cone-filter constant of the caustic estimate (Jensen's k)."),
        key!(final_gather.rays = 128, "rays/record", Int(1, 65_536), "N_FG, final-gather rays per record hit point.").also(TILE_RAYS),
        key!(irradiance_cache.enabled = true, "Decide per tile which hit points interpolate; off, every hit point final-gathers."),
        key!(irradiance_cache.kind = IrradianceCacheKind::PerTile, "per-tile: the seed's cache, records shared within a tile and decided before any final gather; sequential: Ward's cache over the whole image in scanline order, a point interpolating from every earlier record (functional and memory modes only)."),
        key!(irradiance_cache.tolerance = 0.1, "", FloatAbove(0.0), "Ward's error tolerance a: records with weight w > 1/a are used."),
        key!(irradiance_cache.min_radius_rel = 0.01, "fraction of the scene's diagonal", FloatAbove(0.0), "Lower clamp of Ravg.").also("at most irradiance_cache.max_radius_rel"),
        key!(irradiance_cache.max_radius_rel = 0.25, "fraction of the scene's diagonal", FloatAbove(0.0), "Upper clamp of Ravg.").also("at least irradiance_cache.min_radius_rel"),
        key!(importance.table_theta = 4, "cells", Int(1, 256), "Polar resolution of the energy table (uniform in cos theta)."),
        key!(importance.table_phi = 8, "cells", Int(1, 256), "Azimuthal resolution of the energy table."),
        key!(importance.floor = 0.5, "fraction of the mean cell energy", FloatAbove(0.0), "Floor added to every cell of the energy table.")
            .refusal("must be above {min}, or empty cells could never be sampled (got {got})"),
        key!(importance.brdf_fraction = 0.5, "", Float(0.0, 1.0), "N_B/N, the BRDF share of `cis-mixture` sampling.")
            .refusal("must be between {min} and {max} (got {got})"),
        key!(reorder.order = Order::Both, "Order of the frame's queries: scanline over the image, tiles, tiles with direction bins, with hashed queues, with both, or all photon gathers along a Hilbert curve (naive and hilbert: memory mode only)."),
        // More bins than the 65,536 quantised directions would leave bins empty.
        key!(reorder.direction_bins = 16, "bins", Int(1, 65_536), "Direction bins of a tile's final-gather rays (orders bins, both); 1 = off."),
        // bin-first: the seed's "generated using the bins" (docs/algorithm.md, section 7).
        key!(reorder.binning = Binning::BinFirst, "How the final-gather rays reach their direction bins. bin-first (the seed's): each ray draws its bin first, from the bins' marginal of its record's distribution tabulated over the energy table's cells (each cell in the bin of its centre), then its cell within that bin and its direction uniformly within the cell; the controller makes one pass per bin over the tile's records and sends that bin's rays, each drawn once, so no ray waits (its own random streams, and for the BRDF's share a tabulated density: an image within the validation bounds, not the sorted one). regenerate: one pass per bin, every record's directions drawn again from their random streams in each and those in the pass's bin sent, so no ray waits and the draws repeat once per bin (charged in timing mode). sort (the baseline): each ray is drawn once and waits in its bin, which is sent when full (the bins' share of reorder.storage_kib) or at the end of the tile. regenerate and sort give the same rays; unbounded, in the same order."),
        key!(reorder.hash_queues = 64, "queues", Int(1, U20), "Hashed-reordering queues of the indirect gathers (orders hashed, both); 1 = off."),
        key!(reorder.queue_depth = 64, "requests", Int(1, U20), "Depth of each hashed-reordering queue."),
        key!(reorder.storage_kib = 0, "KiB", Int(0, 1 << 22), "One budget for all on-chip reorder storage: the direction bins' rays waiting to be cast (16 bytes each; shared by the tiles in flight; none under reorder.binning = regenerate or bin-first) and the hashed queues (64-byte entries), split by reorder.bin_storage_share when the order uses both and the bins hold rays; above 0 it bounds the bins and sets the queues' depth (replacing reorder.queue_depth); 0: a tile's rays unbounded, queue_depth decides.").also("at least the order's minimum when above 0: one ray per bin per tile in flight and one entry per queue (the error names it)"),
        key!(reorder.bin_storage_share = 0.5, "", Float(0.01, 0.99), "Share of reorder.storage_kib that goes to the direction bins when the order uses both reorderings and reorder.binning = sort; the rest is the hashed queues' (regenerated and bin-first bins hold no rays: the queues get it all)."),
        // 0.1: cells of about a hash queue's worth of photon-map working set;
        // 0.02 spread each queue over hundreds of aliased cells and made
        // hashing on top of direction bins raise traffic (docs/results.md,
        // experiment 2).
        key!(reorder.hash_cell_rel = 0.1, "fraction of the scene's diagonal", FloatAbove(0.0), "Side of the hash grid's cells."),
        key!(chip.clock_ghz = 0.5, "GHz", Float(0.001, 100.0), "Clock of every unit of a chip.").also(BUS_RATE),
        // 2: the seed's "two tiles".
        key!(controller.tiles_in_flight = 2, "tiles", Int(1, 64), "Tiles the controller works on at once.").also(TILE_MEMORY),
        key!(controller.tile_memory_kib = 160, "KiB", Int(1, 1 << 22), "On-chip memory for the tile records of all tiles in flight.").also(TILE_MEMORY),
        key!(controller.decide_cycles_per_comparison = 2, "cycles/comparison", Int(0, U16), "Irradiance-cache decision: one comparison of a hit point with a record (Ward's weight against 1/a), as many as the decision makes."),
        key!(controller.pdf_cycles_per_cell = 2, "cycles/cell", Int(0, U16), "Building a record's pdf/cdf, per energy-table cell of each distribution built (one per record, two under cis-product, none under brdf)."),
        key!(controller.ray_cycles = 1, "cycles/ray", Int(1, U16), "Drawing one final-gather direction: its random numbers, direction and weights."),
        key!(controller.cdf_cycles_per_step = 1, "cycles/step", Int(0, U16), "One step of the binary search of the cdf: ceil(log2 cells) steps for each ray drawn from the table."),
        key!(controller.resolve_cycles_per_point = 4, "cycles/hit point", Int(0, U16), "Resolving one hit point of a finished tile."),
        key!(controller.resolve_cycles_per_term = 1, "cycles/term", Int(0, U16), "Resolving: one record's irradiance added, weighted, into a point that interpolates from it."),
        key!(ray_caster.pipelines = 4, "pipelines", Int(1, 1024), "Ray pipelines, each with one traversal/intersection datapath.").also(RAY_CONTEXTS),
        key!(ray_caster.rays_per_pipeline = 16, "rays", Int(1, 1024), "Rays in flight per pipeline, to hide memory latency.").also(RAY_CONTEXTS),
        key!(ray_caster.node_cycles = 2, "cycles", Int(1, U16), "Pipeline occupancy of one 8-wide BVH node test."),
        key!(ray_caster.triangle_cycles = 1, "cycles", Int(1, U16), "Pipeline occupancy of one ray-triangle test."),
        key!(ray_caster.shade_cycles = 4, "cycles", Int(0, U16), "Setting up a ray, or partially evaluating the BRDF at a hit."),
        key!(gatherer.engines = 4, "engines", Int(1, 1024), "kNN engines of the photon gatherer.").also(GATHER_CONTEXTS),
        key!(gatherer.gathers_per_engine = 8, "gathers", Int(1, 1024), "Gathers in flight per engine, to hide memory latency.").also(GATHER_CONTEXTS),
        key!(gatherer.node_cycles = 1, "cycles", Int(1, U16), "Engine occupancy of one kd-tree node visit."),
        key!(gatherer.photon_cycles = 1, "cycles", Int(1, U16), "Engine occupancy of one photon record (decode and accumulate)."),
        key!(gatherer.setup_cycles = 4, "cycles", Int(0, U16), "Setting up a gather and finishing its estimate."),
        // round-robin: docs/architecture.md has the measurement.
        key!(gatherer.arbitration = Policy::RoundRobin, "Which queue a free engine serves when several have work: importance gathers, caustic gathers, the hashed queues of indirect gathers; priority in that order, or round-robin."),
        key!(memory.ray_cache_kib = 64, "KiB", Int(1, U20), "Ray caster's cache (BVH nodes and triangles).").also(CACHE_SET),
        key!(memory.photon_cache_kib = 128, "KiB", Int(1, U20), "Photon gatherer's cache (kd-tree nodes and photon records).").also(CACHE_SET),
        key!(memory.line_bytes = 64, "bytes", PowerOfTwo(16, 4096), "Line size of both caches and the DRAM burst."),
        key!(memory.ways = 4, "ways", Int(1, 64), "Associativity of both caches."),
        key!(memory.hit_cycles = 2, "cycles", Int(1, U16), "Tag check and data return of a cache hit."),
        key!(memory.mshrs = 16, "misses", Int(1, U16), "Outstanding line fills per cache (MSHRs)."),
        key!(memory.cache_ports = 4, "requests/cycle", Int(1, 1024), "Requests each cache accepts per cycle (its banks)."),
        key!(memory.dram_gbps = 25.6, "GB/s", Float(0.001, 1.0e6), "Peak DRAM bandwidth of one chip; with `dramsim3`, it sets the part's channel count.").also(BUS_RATE_AND_CHANNELS),
        key!(memory.dram_latency_ns = 80.0, "ns", Float(0.0, 1.0e6), "DRAM access latency, request to first data (the `fixed` model).").also(DEADLOCK_WINDOW),
        key!(memory.dram_queue = 64, "requests", Int(1, U20), "DRAM request queue, all requesters together; a full queue refuses requests, which wait in their channels. With `dramsim3`, each channel's transaction queue holds dram_queue / channels."),
        key!(memory.kd_layout = KdLayout::Heap, "Order of the photon maps' kd-tree nodes and records in DRAM: heap (level by level, node i's children at 2i+1 and 2i+2), depth-first (a node, then its left and right subtrees) or veb (van Emde Boas: the top half of the levels, then each subtree below, recursively). Changes addresses only, never the image."),
        key!(memory.photon_layout = PhotonLayout::Split, "Photon maps' record layout: split (16-byte kd node read at every visit + 12-byte record per returned photon) or jensen20 (Jensen's 20-byte photon at every visit + a 4-byte flight length per returned photon; memory mode only). Moves addresses and bytes, not the image."),
        key!(memory.dram_model = DramModel::Fixed, "The DRAM's timing: `fixed` (a serial bus of dram_gbps, a fixed dram_latency_ns) or `dramsim3` (DRAMsim3 simulating memory.dramsim3_part: banks, rows, open-page scheduling, refresh).").also("`dramsim3` needs pmsim built with `--features dramsim3`"),
        key!(memory.dramsim3_part = DramPart::Ddr3_1600, "The part DRAMsim3 simulates: 64-bit DDR3-1600 channels (12.8 GB/s each) or 128-bit HBM2 channels at 2 Gb/s per pin (32 GB/s each); pmsim writes its configuration (docs/architecture.md, DRAM models)."),
        key!(memory.arbitration = Policy::RoundRobin, "Arbitration among the requesters of the DRAM and the L2 (priority: ray cache, photon cache, then the controller's writes)."),
        key!(memory.l2_kib = 0, "KiB", Int(0, 1 << 22), "A second-level cache shared by the chip's caches, in front of the DRAM; 0 = none.").also(CACHE_SET),
        key!(memory.l2_hit_cycles = 8, "cycles", Int(1, U16), "Tag check and data return of an L2 hit."),
        key!(fifos.depth = 16, "messages", Int(1, U20), "Depth of every link between units."),
        key!(fifos.tile_queue = 2, "tiles", Int(1, U20), "Host's queue of tiles assigned to each chip."),
        key!(fifos.link_bytes_per_cycle = 16, "bytes/cycle", Int(0, U16), "Width of every link between units: a message of b bytes occupies its link ceil(b / width) cycles and arrives at their end; 0 = one cycle a message. Memory channels and the host's links have none.").also(LINK_TIME),
        key!(sim.trace_interval_cycles = 10_000, "cycles", IntAtLeast(1), "trace.csv gets one row per component every this many cycles."),
        key!(sim.deadlock_cycles = 100_000, "cycles", IntAtLeast(1), "A run in which nothing moves this long with work outstanding stops with a deadlock error.").also(DEADLOCK_WINDOW),
        key!(sim.kernel = Kernel::Event, "The loop that runs the clock: `event` ticks a unit only when one of its FIFOs changed, its chip's activity changed or its own timer fires; `reference` compares every unit's inputs every cycle (the test oracle). The outputs are the same either way."),
        key!(sim.skip_idle_cycles = true, "Account runs of cycles in which nothing moves at once instead of ticking each; the outputs are the same either way."),
        key!(sim.max_trace_mib = 256, "MiB", Int(1, U20), "Largest trace.csv a run may write; a run whose trace would be larger is refused before it starts.").also(TRACE_SIZE),
        key!(sim.perfetto_start_cycle = 0, "cycles", IntAtLeast(0), "First cycle `--perfetto` records in trace.perfetto.json."),
        key!(sim.perfetto_cycles = 200_000, "cycles", IntAtLeast(1), "Cycles `--perfetto` records from sim.perfetto_start_cycle."),
        key!(sim.perfetto_max_events = 1_000_000, "events", Int(1, 50_000_000), "Most events in trace.perfetto.json (about 100 bytes each); the timeline stops there and says so.")
            .refusal("must be from {min} to {max} (about 100 bytes each; got {got})"),
        key!(sim.perfetto_sample_cycles = 100, "cycles", IntAtLeast(1), "Interval of the FIFO-occupancy and DRAM-bandwidth counters in trace.perfetto.json."),
        // 8: in the first tile, so in the default window.
        key!(sim.perfetto_flow_x = 8, "pixels", IntAtLeast(0), "Column of the pixel whose requests trace.perfetto.json follows with flow arrows (outside the image: none)."),
        key!(sim.perfetto_flow_y = 8, "pixels", IntAtLeast(0), "Row of that pixel, from the top."),
        key!(sim.waveform_start_cycle = 0, "cycles", IntAtLeast(0), "First cycle `--waveform` records in trace.fst (or trace.vcd)."),
        key!(sim.waveform_cycles = 200_000, "cycles", IntAtLeast(1), "Cycles `--waveform` records from sim.waveform_start_cycle.").also(WAVEFORM_SIZE),
        key!(sim.max_waveform_mib = 256, "MiB", Int(1, U20), "Largest waveform `--waveform` may write: a run whose waveform is estimated larger is refused before it starts, and one that outgrows it stops.").also(WAVEFORM_SIZE),
        // The limits' defaults are also [`crate::limits::LimitsConfig`]'s own
        // (a test holds them equal); their reasons are there.
        key!(limits.max_memory_mib = 4096, "MiB", Int(1, 1 << 24), "Largest memory a run may be estimated to need; a larger run is refused before anything is allocated, with the estimate. The estimate (src/limits/memory_estimate.rs), made for the run's mode, threads and scene: 10 MiB and 576 B per triangle, 44/32/72 B per pixel (functional/memory/timing), 80 B per photon of both maps, the tiles at once (hit points of 256 B + 4 B per energy-table cell, 240 B per final-gather ray per thread; on the chip 160 B per ray of the tile being decided and 76 B per ray of each tile in flight), the tag arrays (16 B a line, as far as the data can touch; their allocation is refused above the limit too), memory mode's read logs and Hilbert's held gathers; on the chip with more than one thread, the indirect gathers computed ahead (up to 4096 a chip, 4 B per read).").also("at least the run's estimate"),
        key!(limits.max_points = 10_000, "points", Int(1, 1_000_000), "Most points a sweep may have (the product of its --grid value counts), checked before any is planned; a larger sweep is refused with its count.").also("at least the sweep's points"),
        key!(limits.max_output_mib = 1024, "MiB", Int(1, 1 << 24), "Largest image.exr plus image.png a run may be estimated to write (15 B per pixel); a larger run is refused before it starts (trace.csv has sim.max_trace_mib).").also("at least the run's estimate"),
    ]
}

/// The defaults: the entries' defaults, deserialised once.
static DEFAULTS: LazyLock<Config> = LazyLock::new(|| {
    let mut root = toml::Table::new();
    for key in KEYS.iter() {
        let (tables, leaf) = match key.key.rsplit_once('.') {
            Some((tables, leaf)) => (Some(tables), leaf),
            None => (None, key.key),
        };
        let mut table = &mut root;
        for part in tables.into_iter().flat_map(|t| t.split('.')) {
            table = match table
                .entry(part)
                .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            {
                toml::Value::Table(t) => t,
                _ => panic!("registry: {} is inside the key {part}", key.key),
            };
        }
        table.insert(leaf.into(), key.default.to_toml());
    }
    serde_path_to_error::deserialize(toml::Value::Table(root)).unwrap_or_else(|e| {
        panic!(
            "the key registry (src/config/registry.rs) disagrees with Config at `{}`: {}",
            e.path(),
            e.inner()
        )
    })
});

impl Default for Config {
    fn default() -> Self {
        DEFAULTS.clone()
    }
}

/// Each table's `Default`: its part of [`Config::default`].
macro_rules! table_defaults {
    ($($table:ident: $type:ty),+ $(,)?) => {
        $(impl Default for $type {
            fn default() -> Self {
                DEFAULTS.$table.clone()
            }
        })+
    };
}

table_defaults!(
    image: ImageConfig,
    tile: TileConfig,
    eye: EyeConfig,
    direct: DirectConfig,
    photons: PhotonConfig,
    gather: GatherConfig,
    final_gather: FinalGatherConfig,
    irradiance_cache: IrradianceCacheConfig,
    importance: ImportanceConfig,
    reorder: ReorderConfig,
    chip: ChipConfig,
    controller: ControllerConfig,
    ray_caster: RayCasterConfig,
    gatherer: GathererConfig,
    memory: MemoryConfig,
    fifos: FifoConfig,
    sim: SimConfig,
);

/// Refuse the first key, in the registry's order, whose value is not
/// allowed whatever the others are.
pub fn check_each(config: &Config) -> Result<(), Error> {
    KEYS.iter().try_for_each(|key| key.check(config))
}

/// The entry of a key, if it is one.
pub fn find(key: &str) -> Option<&'static Key> {
    KEYS.iter().find(|k| k.key == key)
}

/// Every key's name, sorted: the candidates of [`nearest`].
pub fn names() -> Vec<&'static str> {
    let mut names: Vec<&'static str> = KEYS.iter().map(|k| k.key).collect();
    names.sort_unstable();
    names
}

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

#[cfg(test)]
mod tests {
    use super::*;

    /// Each field of `Config` has one entry, and each entry one field
    /// (`limits`, whose table has serde defaults of its own, is counted too).
    #[test]
    fn the_registry_names_every_field_once() {
        let fields: Vec<String> = default_keys().into_iter().map(|(k, _)| k).collect();
        assert_eq!(names(), fields);
        assert_eq!(
            Config::default().limits,
            crate::limits::LimitsConfig::default()
        );
    }

    /// The defaults read back as the registry's values.
    #[test]
    fn each_default_is_its_entry() {
        let config = Config::default();
        for key in KEYS.iter() {
            assert_eq!(key.value(&config), key.default, "{}", key.key);
            assert!(key.allowed.admits(key.default), "{}", key.key);
            assert!(
                key.check(&config).is_ok(),
                "{}'s default is refused",
                key.key
            );
        }
    }

    /// A text of its own names the entry's bounds and the value.
    #[test]
    fn own_refusals_use_the_bounds() {
        for key in KEYS.iter().filter(|k| !k.refusal.is_empty()) {
            assert!(key.refusal.contains("{min}"), "{}", key.key);
            assert!(key.refusal.contains("{got}"), "{}", key.key);
        }
    }

    #[test]
    fn key_name_is_the_field_path() {
        assert_eq!(
            key_name!(memory.photon_cache_kib),
            "memory.photon_cache_kib"
        );
        assert_eq!(key_name!(seed), "seed");
        assert!(find(key_name!(reorder.order)).is_some());
    }

    #[test]
    fn values_out_of_range_get_the_texts_of_their_kind() {
        type Set = dyn Fn(&mut Config);
        let cases: [(&Set, &str, &str); 6] = [
            (
                &|c| c.gather.k = 0,
                "gather.k",
                "must be between 1 and 65536 (got 0)",
            ),
            (
                &|c| c.image.width = 0,
                "image.width",
                "must be between 1 and 16384 pixels (got 0)",
            ),
            (
                &|c| c.gather.max_radius_rel = 1e-7,
                "gather.max_radius_rel",
                "must be a finite number from 0.000001 to 1000000 (got 0.0000001)",
            ),
            (
                &|c| c.reorder.bin_storage_share = 0.995,
                "reorder.bin_storage_share",
                "must be a finite number from 0.01 to 0.99 (got 0.995)",
            ),
            (
                &|c| c.sim.deadlock_cycles = 0,
                "sim.deadlock_cycles",
                "must be at least 1",
            ),
            (
                &|c| c.memory.line_bytes = 48,
                "memory.line_bytes",
                "must be a power of two from 16 to 4096 (got 48)",
            ),
        ];
        for (set, key, message) in cases {
            let mut c = Config::default();
            set(&mut c);
            assert_eq!(
                find(key).unwrap().check(&c).unwrap_err().to_string(),
                format!("configuration key `{key}`: {message}")
            );
        }
    }

    /// The bounds of an `f32` key are allowed although they are not `f32`s.
    #[test]
    fn f32_bounds_are_allowed() {
        let share = find("reorder.bin_storage_share").unwrap();
        assert!(share.allowed.admits(Value::F32(0.01)));
        assert!(share.allowed.admits(Value::F32(0.99)));
        assert!(!share.allowed.admits(Value::F32(0.0099)));
        assert!(!share.allowed.admits(Value::F32(f32::NAN)));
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

    #[test]
    fn defaults_print_as_written() {
        assert_eq!(Value::F32(0.05).to_default_text(), "0.05");
        assert_eq!(Value::F32(0.1).to_default_text(), "0.1");
        assert_eq!(Value::F64(12.8).to_default_text(), "12.8");
        assert_eq!(Value::F64(1.0).to_default_text(), "1.0");
        assert_eq!(Value::F64(80.0).to_default_text(), "80.0");
        assert_eq!(Value::F64(1e-7).to_default_text(), "0.0000001");
    }
}
