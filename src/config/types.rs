//! The configuration's types: plain serde structs, one per table of
//! `config.toml`, and the enums of the functional model's keys.
//!
//! A field's unit, default, allowed values and meaning are not written
//! here but in its entry in [`super::registry`] (`pmsim keys` prints
//! them); the registry builds [`Config::default`], and a field without an
//! entry makes the defaults fail to deserialise. The chip's tables are in
//! [`super::chip`], `limits` in [`crate::limits`].

use serde::{Deserialize, Serialize};

use super::chip::{
    ChipConfig, ControllerConfig, FifoConfig, GathererConfig, MemoryConfig, RayCasterConfig,
    SimConfig,
};

/// Strategy that turns the energy table and the BRDF into final-gather
/// directions (`sampling`).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Sampling {
    /// Pure BRDF sampling (cosine lobe for diffuse, Phong lobe for glossy).
    Brdf,
    /// Pure photon-energy-table sampling.
    Photon,
    /// Mixture `p = (N_B/N) p_B + (N_P/N) p_P` of the two.
    CisMixture,
    /// Tabulated product of the energy table and the BRDF over the table's cells.
    CisProduct,
}

/// Every key, table by table (in the order `config.toml` writes them).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Config {
    pub seed: u64,
    pub sampling: Sampling,
    pub image: ImageConfig,
    pub tile: TileConfig,
    pub eye: EyeConfig,
    pub direct: DirectConfig,
    pub photons: PhotonConfig,
    pub gather: GatherConfig,
    pub final_gather: FinalGatherConfig,
    pub irradiance_cache: IrradianceCacheConfig,
    pub importance: ImportanceConfig,
    pub reorder: ReorderConfig,
    pub chips: u32,
    pub chip: ChipConfig,
    pub controller: ControllerConfig,
    pub ray_caster: RayCasterConfig,
    pub gatherer: GathererConfig,
    pub memory: MemoryConfig,
    pub fifos: FifoConfig,
    pub sim: SimConfig,
    pub limits: crate::limits::LimitsConfig,
}

/// `image.*`: the frame's size (a scene's `[image]` replaces the defaults).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ImageConfig {
    pub width: u32,
    pub height: u32,
}

/// `tile.*`: the square tiles the host hands out.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TileConfig {
    pub size: u32,
}

/// `eye.*`: the eye rays.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct EyeConfig {
    pub samples_per_pixel: u32,
    pub max_specular_depth: u32,
}

/// `direct.*`: direct lighting.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DirectConfig {
    pub shadow_rays: u32,
}

/// `photons.*`: the photon maps' sizes and their emission.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PhotonConfig {
    pub global: u32,
    pub caustic: u32,
    pub max_bounces: u32,
    pub max_emitted_factor: u32,
}

/// `gather.*`: the photon gathers (kNN searches).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct GatherConfig {
    pub k: u32,
    pub importance_k: u32,
    pub caustic_k: u32,
    pub max_radius_rel: f32,
    pub cone_filter_k: f32,
}

/// `final_gather.*`: the final gather of each record hit point.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FinalGatherConfig {
    pub rays: u32,
}

/// `irradiance_cache.*`: which hit points final-gather and which interpolate.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct IrradianceCacheConfig {
    pub enabled: bool,
    pub kind: IrradianceCacheKind,
    pub tolerance: f32,
    pub min_radius_rel: f32,
    pub max_radius_rel: f32,
}

/// Which irradiance cache decides the records (`irradiance_cache.kind`).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum IrradianceCacheKind {
    /// The seed's modified cache: per tile, all decided before any final
    /// gather, so tiles are independent.
    PerTile,
    /// Ward's cache over the whole image, in scanline order: a point
    /// interpolates from the records before it anywhere in the image.
    Sequential,
}

impl IrradianceCacheKind {
    /// Its name in `config.toml` ([`super::Choice`]).
    pub fn name(self) -> &'static str {
        super::Choice::name(self)
    }
}

/// `importance.*`: the energy table of combined importance sampling.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ImportanceConfig {
    pub table_theta: u32,
    pub table_phi: u32,
    pub floor: f32,
    pub brdf_fraction: f32,
}

/// The order in which a frame's queries reach memory (`reorder.order`).
///
/// The queries are the same in every order (irradiance-cache decisions are
/// made per tile in all of them); only the order they are issued in
/// changes. `naive` and `hilbert` have no chip counterpart (the chip works
/// tile by tile, with bounded storage): they exist in memory mode only.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Order {
    /// One pixel after another in scanline order over the whole image, each
    /// pixel's rays and gathers in generation order.
    Naive,
    /// Tile by tile, each tile's stages in generation order: no reordering.
    Tiled,
    /// Tiled, with the final-gather rays sorted into direction bins.
    Bins,
    /// Tiled, with the indirect gathers through the hashed queues.
    Hashed,
    /// Tiled, with both reorderings (the seed's design).
    Both,
    /// Every photon gather of the frame sorted along a 3-D Hilbert curve of
    /// its position (unbounded storage: the approximate lower bound).
    Hilbert,
}

impl Order {
    /// Every order (also [`super::Choice::ALL`], which a test holds equal).
    pub const ALL: [Order; 6] = [
        Order::Naive,
        Order::Tiled,
        Order::Bins,
        Order::Hashed,
        Order::Both,
        Order::Hilbert,
    ];

    /// Its name in `config.toml` ([`super::Choice`]).
    pub fn name(self) -> &'static str {
        super::Choice::name(self)
    }

    /// Whether a tile's final-gather rays go through the direction bins.
    /// Hilbert order keeps the default order of the rays.
    pub const fn uses_bins(self) -> bool {
        matches!(self, Order::Bins | Order::Both | Order::Hilbert)
    }

    /// Whether a tile's indirect gathers go through the hashed queues.
    pub const fn uses_hashing(self) -> bool {
        matches!(self, Order::Hashed | Order::Both | Order::Hilbert)
    }

    /// Whether the chip model can issue queries in this order.
    pub const fn on_chip(self) -> bool {
        !matches!(self, Order::Naive | Order::Hilbert)
    }
}

/// How a tile's final-gather rays reach their direction bins
/// (`reorder.binning`).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Binning {
    /// The seed's generative binning: one pass per bin over the tile's
    /// records, each record's directions drawn again from its
    /// counter-based streams and only those in the pass's bin sent. No
    /// ray waits; the draws repeat once per bin.
    Regenerate,
    /// Drawn once in generation order and appended to their bins, which
    /// are sent when full (bounded by the bins' share of
    /// `reorder.storage_kib`) or at the end of the tile.
    Sort,
    /// Each ray draws its bin first, from the bins' marginal of its
    /// record's distribution tabulated over the energy table's cells, then
    /// its cell within the bin and its direction within the cell; one pass
    /// per bin sends the rays of that bin, each drawn once. No ray waits.
    BinFirst,
}

impl Binning {
    /// Its name in `config.toml` ([`super::Choice`]).
    pub fn name(self) -> &'static str {
        super::Choice::name(self)
    }
}

/// `reorder.*`: the reorderings of the queries and their on-chip storage
/// (see [`Order`] and the budget methods below).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ReorderConfig {
    pub order: Order,
    pub direction_bins: u32,
    pub binning: Binning,
    pub hash_queues: u32,
    pub queue_depth: u32,
    /// [KiB] The budget of the direction bins' rays
    /// ([`crate::render::reorder::BINNED_RAY_BYTES`] a ray) and the hashed
    /// queues' entries ([`crate::render::reorder::HASH_ENTRY_BYTES`] an
    /// entry), split by [`ReorderConfig::bin_budget_bytes`] and
    /// [`ReorderConfig::hash_budget_bytes`].
    pub storage_kib: u32,
    pub bin_storage_share: f32,
    pub hash_cell_rel: f32,
}

impl IrradianceCacheConfig {
    /// Whether Ward's sequential cache decides (caching on, `kind = sequential`).
    pub fn sequential(&self) -> bool {
        self.enabled && self.kind == IrradianceCacheKind::Sequential
    }
}

impl ReorderConfig {
    /// [bins] Direction bins in effect (1 when the order sorts no rays).
    pub fn bins(&self) -> u32 {
        if self.order.uses_bins() {
            self.direction_bins
        } else {
            1
        }
    }

    /// [queues] Hashed-reordering queues in effect (1 when the order hashes nothing).
    pub fn queues(&self) -> u32 {
        if self.order.uses_hashing() {
            self.hash_queues
        } else {
            1
        }
    }

    /// Whether the bins hold rays: the order bins them and they are sorted
    /// into the bins (regenerated bins hold none).
    pub fn bins_hold_rays(&self) -> bool {
        self.order.uses_bins() && self.binning == Binning::Sort
    }

    /// [draws] Times the controller draws each final-gather direction:
    /// once per bin when the bins are regenerated, else once.
    pub fn draws_per_direction(&self) -> u32 {
        match self.binning {
            Binning::Regenerate => self.bins(),
            Binning::Sort | Binning::BinFirst => 1,
        }
    }

    /// [bytes] The part of `storage_kib` the direction bins get: `None`
    /// when the bins are unbounded (`storage_kib` = 0), regenerated (they
    /// hold no rays) or the order sorts no rays.
    pub fn bin_budget_bytes(&self) -> Option<u64> {
        if self.storage_kib == 0 || !self.bins_hold_rays() {
            return None;
        }
        let total = self.storage_kib as u64 * 1024;
        Some(if self.order.uses_hashing() {
            (total as f64 * self.bin_storage_share as f64) as u64
        } else {
            total
        })
    }

    /// [bytes] The part of `storage_kib` the hashed queues get (0 when
    /// the budget is unset or the order hashes nothing).
    pub fn hash_budget_bytes(&self) -> u64 {
        if self.storage_kib == 0 || !self.order.uses_hashing() {
            return 0;
        }
        let total = self.storage_kib as u64 * 1024;
        total - self.bin_budget_bytes().unwrap_or(0)
    }

    /// [rays] What each direction bin of one tile holds, with `tiles`
    /// tiles in flight sharing the bins' budget: `None` for unbounded
    /// bins (a whole tile's rays, sorted).
    pub fn bin_depth(&self, tiles: u32) -> Option<u32> {
        use crate::render::reorder::BINNED_RAY_BYTES;
        let budget = self.bin_budget_bytes()?;
        let per_bin = budget / (BINNED_RAY_BYTES * self.bins() as u64 * tiles.max(1) as u64);
        Some(per_bin.min(u32::MAX as u64) as u32)
    }

    /// [entries] Depth of each hashed-reordering queue: from the queues'
    /// part of `storage_kib` when it is set and the order hashes, else
    /// `queue_depth`.
    pub fn depth(&self) -> u32 {
        use crate::render::reorder::HASH_ENTRY_BYTES;
        if self.storage_kib == 0 || !self.order.uses_hashing() {
            return self.queue_depth;
        }
        let entries = self.hash_budget_bytes() / HASH_ENTRY_BYTES / self.queues() as u64;
        entries.min(u32::MAX as u64) as u32
    }

    /// [bytes] On-chip storage the hashed-reordering queues take.
    pub fn storage_bytes(&self) -> u64 {
        self.queues() as u64 * self.depth() as u64 * crate::render::reorder::HASH_ENTRY_BYTES
    }

    /// [KiB] The smallest `storage_kib` that gives every direction bin of
    /// each of `tiles` tiles one ray and every hashed queue one entry,
    /// under this order and `bin_storage_share` (0 when the order uses
    /// neither reordering).
    pub fn min_storage_kib(&self, tiles: u32) -> u64 {
        use crate::render::reorder::{BINNED_RAY_BYTES, HASH_ENTRY_BYTES};
        let bins = self.bins() as u64 * BINNED_RAY_BYTES * tiles.max(1) as u64;
        let hash = self.queues() as u64 * HASH_ENTRY_BYTES;
        let share = self.bin_storage_share as f64;
        let bytes = match (self.bins_hold_rays(), self.order.uses_hashing()) {
            (true, true) => (bins as f64 / share).max(hash as f64 / (1.0 - share)),
            (true, false) => bins as f64,
            (false, true) => hash as f64,
            (false, false) => 0.0,
        };
        if bytes == 0.0 {
            return 0;
        }
        // The smallest whole KiB whose split gives both parts their minimum
        // (the estimate, or a KiB or two above it after rounding down).
        let mut kib = (bytes / 1024.0).ceil().min((1u64 << 32) as f64) as u64;
        while kib < 1 << 32 {
            let mut c = self.clone();
            c.storage_kib = kib as u32;
            let bins_ok = !c.bins_hold_rays() || c.bin_depth(tiles).is_some_and(|d| d > 0);
            let hash_ok = !c.order.uses_hashing() || c.depth() > 0;
            if bins_ok && hash_ok {
                break;
            }
            kib += 1;
        }
        kib
    }
}
