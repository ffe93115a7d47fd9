//! Run configuration: typed, with a documented default on every field.
//!
//! Precedence, lowest first: the defaults below, the scene's `[image]`
//! table, a `--config FILE`, then each `--set KEY=VALUE` in order. Unknown
//! keys and invalid values are errors that name the key.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::chip::config::{
    ChipConfig, ControllerConfig, DramModel, FifoConfig, GathererConfig, MemoryConfig,
    RayCasterConfig, SimConfig, dramsim3_unavailable,
};
use crate::error::Error;
use crate::input::line_of;

/// Strategy that turns the energy table and the BRDF into final-gather directions.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum Sampling {
    /// Pure BRDF sampling (cosine lobe for diffuse, Phong lobe for glossy).
    Brdf,
    /// Pure photon-energy-table sampling.
    Photon,
    /// Mixture `p = (N_B/N) p_B + (N_P/N) p_P` of the two (the default).
    CisMixture,
    /// Tabulated product of the energy table and the BRDF over the table's cells.
    CisProduct,
}

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Master seed of every random stream. Default 1.
    pub seed: u64,
    /// Final-gather direction sampling. Default `cis-mixture`.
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
    /// [chips] Chips fed by the host, each with its own memory (timing mode). Default 1.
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

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ImageConfig {
    /// [pixels] Image width. Default 128 (or the scene's `[image]`).
    pub width: u32,
    /// [pixels] Image height. Default 128 (or the scene's `[image]`).
    pub height: u32,
}

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct TileConfig {
    /// [pixels] Side of the square tiles the host hands out; irradiance
    /// caching and both reorderings work within one tile. Default 16.
    pub size: u32,
}

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct EyeConfig {
    /// [rays/pixel] Eye rays per pixel; 1 goes through the pixel centre,
    /// more are stratified jittered. Default 1.
    pub samples_per_pixel: u32,
    /// [bounces] Mirror/glass bounces an eye or final-gather ray may follow
    /// before it is dropped. Default 8.
    pub max_specular_depth: u32,
}

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct DirectConfig {
    /// [rays/hit point] Shadow rays to the area lights. Default 16.
    pub shadow_rays: u32,
}

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct PhotonConfig {
    /// [photons] Records to store in the global (indirect) map. Default 100000.
    pub global: u32,
    /// [photons] Records to store in the caustic map (scenes with mirrors or
    /// glass only). Default 50000.
    pub caustic: u32,
    /// [bounces] Longest photon path. Default 16.
    pub max_bounces: u32,
    /// Give up emitting once `max_emitted_factor * target` photons were shot
    /// (a map whose paths are rare stays short instead of looping). Default 200.
    pub max_emitted_factor: u32,
}

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct GatherConfig {
    /// [photons] k of the indirect gathers at `y_i`. Default 64.
    pub k: u32,
    /// [photons] k of the importance gather at `x` (`Ravg` and the energy table). Default 128.
    pub importance_k: u32,
    /// [photons] k of the caustic gather at `x`. Default 64.
    pub caustic_k: u32,
    /// [fraction of the scene's diagonal] Largest gather radius. Default 0.05.
    pub max_radius_rel: f32,
    /// Cone-filter constant of the caustic estimate (Jensen's k >= 1). Default 1.1.
    pub cone_filter_k: f32,
}

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct FinalGatherConfig {
    /// [rays/record] `N_FG`, final-gather rays per record hit point. Default 128.
    pub rays: u32,
}

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct IrradianceCacheConfig {
    /// Decide per tile which hit points interpolate. Off: every hit point final-gathers. Default true.
    pub enabled: bool,
    /// `per-tile` (the seed's: records shared within a tile only, decided
    /// before any final gather) or `sequential` (Ward's: one cache over the
    /// whole image in scanline order, each record visible to every later
    /// point; functional and memory modes only). Default `per-tile`.
    pub kind: IrradianceCacheKind,
    /// Ward's error tolerance `a`: records with weight `w > 1/a` are used. Default 0.1.
    pub tolerance: f32,
    /// [fraction of the scene's diagonal] Lower clamp of `Ravg`. Default 0.01.
    pub min_radius_rel: f32,
    /// [fraction of the scene's diagonal] Upper clamp of `Ravg`. Default 0.25.
    pub max_radius_rel: f32,
}

/// Which irradiance cache decides the records (`irradiance_cache.kind`).
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum IrradianceCacheKind {
    /// The seed's modified cache: per tile, all decided before any final
    /// gather, so tiles are independent.
    #[default]
    PerTile,
    /// Ward's cache over the whole image, in scanline order: a point
    /// interpolates from the records before it anywhere in the image.
    Sequential,
}

impl IrradianceCacheKind {
    pub const fn name(self) -> &'static str {
        match self {
            IrradianceCacheKind::PerTile => "per-tile",
            IrradianceCacheKind::Sequential => "sequential",
        }
    }
}

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ImportanceConfig {
    /// [cells] Polar resolution of the energy table (uniform in cos theta). Default 4.
    pub table_theta: u32,
    /// [cells] Azimuthal resolution of the energy table. Default 8.
    pub table_phi: u32,
    /// Floor added to every cell, as a fraction of the mean cell energy. Default 0.5.
    pub floor: f32,
    /// `N_B/N`, the BRDF share of the mixture (`cis-mixture` only). Default 0.5.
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
    /// Tiled, with both reorderings (the seed's design; the default).
    Both,
    /// Every photon gather of the frame sorted along a 3-D Hilbert curve of
    /// its position (unbounded storage: the approximate lower bound).
    Hilbert,
}

impl Order {
    pub const ALL: [Order; 6] = [
        Order::Naive,
        Order::Tiled,
        Order::Bins,
        Order::Hashed,
        Order::Both,
        Order::Hilbert,
    ];

    pub const fn name(self) -> &'static str {
        match self {
            Order::Naive => "naive",
            Order::Tiled => "tiled",
            Order::Bins => "bins",
            Order::Hashed => "hashed",
            Order::Both => "both",
            Order::Hilbert => "hilbert",
        }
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

#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct ReorderConfig {
    /// Which reorderings run: `naive`, `tiled`, `bins`, `hashed`, `both`
    /// or `hilbert` (see [`Order`]); `direction_bins` and `hash_queues`
    /// size the reorderings the order uses and are ignored otherwise.
    /// Default `both`.
    pub order: Order,
    /// [bins] Direction bins of the final-gather rays of a tile; 1 = off. Default 16.
    pub direction_bins: u32,
    /// [queues] Hashed-reordering queues of the indirect gathers; 1 = off. Default 64.
    pub hash_queues: u32,
    /// [requests] Depth of each hashed-reordering queue. Default 64.
    pub queue_depth: u32,
    /// [KiB] One budget for all on-chip reorder storage: the direction
    /// bins' final-gather rays waiting to be cast
    /// ([`crate::render::reorder::BINNED_RAY_BYTES`] a ray) and the hashed
    /// queues' gathers ([`crate::render::reorder::HASH_ENTRY_BYTES`] an
    /// entry). When above 0 it goes to the reorderings the order uses
    /// (`bin_storage_share` of it to the bins when both are used), the bins'
    /// part split evenly among `controller.tiles_in_flight` tiles and
    /// `direction_bins` bins, the queues' part among `hash_queues` queues
    /// (`queue_depth` is then ignored). Default 0: the bins hold a whole
    /// tile's rays (unbounded) and `queue_depth` sizes the queues.
    pub storage_kib: u32,
    /// Share of `storage_kib` given to the direction bins when the order
    /// uses both reorderings (0.01 to 0.99); the rest goes to the hashed
    /// queues. Default 0.5.
    pub bin_storage_share: f32,
    /// [fraction of the scene's diagonal] Side of the hash grid's cells.
    /// Default 0.1: cells of about a hash queue's worth of photon-map
    /// working set; 0.02 spread each queue over hundreds of aliased cells
    /// and made hashing on top of direction bins raise traffic
    /// (`docs/results.md`, experiment 2).
    pub hash_cell_rel: f32,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            seed: 1,
            sampling: Sampling::CisMixture,
            image: ImageConfig::default(),
            tile: TileConfig::default(),
            eye: EyeConfig::default(),
            direct: DirectConfig::default(),
            photons: PhotonConfig::default(),
            gather: GatherConfig::default(),
            final_gather: FinalGatherConfig::default(),
            irradiance_cache: IrradianceCacheConfig::default(),
            importance: ImportanceConfig::default(),
            reorder: ReorderConfig::default(),
            chips: 1,
            chip: ChipConfig::default(),
            controller: ControllerConfig::default(),
            ray_caster: RayCasterConfig::default(),
            gatherer: GathererConfig::default(),
            memory: MemoryConfig::default(),
            fifos: FifoConfig::default(),
            sim: SimConfig::default(),
            limits: crate::limits::LimitsConfig::default(),
        }
    }
}

impl Default for ImageConfig {
    fn default() -> Self {
        ImageConfig {
            width: 128,
            height: 128,
        }
    }
}

impl Default for TileConfig {
    fn default() -> Self {
        TileConfig { size: 16 }
    }
}

impl Default for EyeConfig {
    fn default() -> Self {
        EyeConfig {
            samples_per_pixel: 1,
            max_specular_depth: 8,
        }
    }
}

impl Default for DirectConfig {
    fn default() -> Self {
        DirectConfig { shadow_rays: 16 }
    }
}

impl Default for PhotonConfig {
    fn default() -> Self {
        PhotonConfig {
            global: 100_000,
            caustic: 50_000,
            max_bounces: 16,
            max_emitted_factor: 200,
        }
    }
}

impl Default for GatherConfig {
    fn default() -> Self {
        GatherConfig {
            k: 64,
            importance_k: 128,
            caustic_k: 64,
            max_radius_rel: 0.05,
            cone_filter_k: 1.1,
        }
    }
}

impl Default for FinalGatherConfig {
    fn default() -> Self {
        FinalGatherConfig { rays: 128 }
    }
}

impl Default for IrradianceCacheConfig {
    fn default() -> Self {
        IrradianceCacheConfig {
            enabled: true,
            kind: IrradianceCacheKind::PerTile,
            tolerance: 0.1,
            min_radius_rel: 0.01,
            max_radius_rel: 0.25,
        }
    }
}

impl Default for ImportanceConfig {
    fn default() -> Self {
        ImportanceConfig {
            table_theta: 4,
            table_phi: 8,
            floor: 0.5,
            brdf_fraction: 0.5,
        }
    }
}

impl Default for ReorderConfig {
    fn default() -> Self {
        ReorderConfig {
            order: Order::Both,
            direction_bins: 16,
            hash_queues: 64,
            queue_depth: 64,
            storage_kib: 0,
            bin_storage_share: 0.5,
            hash_cell_rel: 0.1,
        }
    }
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

    /// [bytes] The part of `storage_kib` the direction bins get: `None`
    /// when the bins are unbounded (`storage_kib` = 0) or the order sorts
    /// no rays.
    pub fn bin_budget_bytes(&self) -> Option<u64> {
        if self.storage_kib == 0 || !self.order.uses_bins() {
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
        let bytes = match (self.order.uses_bins(), self.order.uses_hashing()) {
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
            let bins_ok = !c.order.uses_bins() || c.bin_depth(tiles).is_some_and(|d| d > 0);
            let hash_ok = !c.order.uses_hashing() || c.depth() > 0;
            if bins_ok && hash_ok {
                break;
            }
            kib += 1;
        }
        kib
    }
}

/// Largest image side accepted (a 16k x 16k frame buffer is already 3 GiB of hit points).
pub const MAX_IMAGE_SIDE: u32 = 16_384;

/// Most final-gather rays one tile may hold (about 800 MB of rays).
pub const MAX_TILE_FINAL_GATHER_RAYS: u64 = 1 << 24;

/// Builds a [`Config`] layer by layer, checking every key against the defaults.
pub struct ConfigBuilder {
    value: toml::Table,
    /// The file and line of each key a `--config` file set (and nothing set
    /// since), so that a value the validator refuses is traced to its line.
    file_origins: BTreeMap<String, (PathBuf, usize)>,
}

impl Default for ConfigBuilder {
    fn default() -> Self {
        Self::new()
    }
}

impl ConfigBuilder {
    pub fn new() -> Self {
        let value = toml::Table::try_from(Config::default()).expect("defaults serialise");
        ConfigBuilder {
            value,
            file_origins: BTreeMap::new(),
        }
    }

    /// Overlay a TOML document (a `--config` file); `origin` names it in errors.
    pub fn merge_toml(&mut self, text: &str, origin: &str) -> Result<(), Error> {
        let table: toml::Table = text.parse().map_err(|e: toml::de::Error| Error::Config {
            key: origin.to_string(),
            message: e.to_string(),
        })?;
        for (key, value) in crate::keys::flatten_toml(&table) {
            self.set_value(&key, value)?;
        }
        Ok(())
    }

    /// Overlay a `--config` file; its errors name the file and the line.
    pub fn merge_toml_file(&mut self, path: &Path) -> Result<(), Error> {
        let file_error =
            |line: Option<usize>, key: Option<String>, message: String| Error::ConfigFile {
                path: path.to_path_buf(),
                line,
                key,
                message,
            };
        let text = crate::input::read_text(path).map_err(|e| match e {
            crate::input::ReadError::NotText { line, .. } => {
                file_error(Some(line), None, e.to_string())
            }
            crate::input::ReadError::Io(m) => file_error(None, None, format!("cannot read: {m}")),
        })?;
        let table: toml::Table = text.parse().map_err(|e: toml::de::Error| {
            let (line, message) = crate::input::toml_error(&text, &e);
            file_error(line, None, message)
        })?;
        let lines = key_lines(&text);
        for (key, value) in crate::keys::flatten_toml(&table) {
            let line = lines.get(&key).copied();
            self.set_value(&key, value).map_err(|e| match e {
                Error::Config { key, message } => file_error(line, Some(key), message),
                other => other,
            })?;
            if let Some(line) = line {
                self.file_origins.insert(key, (path.to_path_buf(), line));
            }
        }
        Ok(())
    }

    /// Overlay one of the embedded chip presets ([`crate::chip::config::PRESETS`]).
    pub fn preset(&mut self, name: &str) -> Result<(), Error> {
        let known: Vec<&str> = crate::chip::config::PRESETS
            .iter()
            .map(|p| p.name)
            .collect();
        let preset = crate::chip::config::preset(name).ok_or_else(|| Error::Config {
            key: "--preset".into(),
            message: match crate::keys::nearest(name, known.iter().copied()) {
                Some(near) => format!(
                    "unknown preset `{name}`; did you mean `{near}`? (known: {})",
                    known.join(", ")
                ),
                None => format!("unknown preset `{name}` (known: {})", known.join(", ")),
            },
        })?;
        self.merge_toml(preset.toml, &format!("preset {name}"))
    }

    /// Apply one `KEY=VALUE`; VALUE is a TOML value, or a bare string.
    pub fn set(&mut self, assignment: &str) -> Result<(), Error> {
        let Some((key, raw)) = assignment.split_once('=') else {
            return Err(Error::Config {
                key: assignment.to_string(),
                message: "expected KEY=VALUE".into(),
            });
        };
        let key = key.trim();
        let raw = raw.trim();
        let value = match format!("v = {raw}").parse::<toml::Table>() {
            Ok(mut t) => t.remove("v").expect("parsed key"),
            Err(_) => toml::Value::String(raw.to_string()),
        };
        self.set_value(key, value)
    }

    /// Set a dotted key that must exist in the defaults and keep its type.
    pub fn set_value(&mut self, key: &str, value: toml::Value) -> Result<(), Error> {
        self.file_origins.remove(key);
        let mut table = &mut self.value;
        let parts: Vec<&str> = key.split('.').collect();
        let (last, tables) = parts.split_last().expect("split yields a part");
        for part in tables {
            table = match table.get_mut(*part) {
                Some(toml::Value::Table(t)) => t,
                _ => return Err(unknown_key(key)),
            };
        }
        let slot = table.get_mut(*last).ok_or_else(|| unknown_key(key))?;
        let value = match (&*slot, value) {
            (toml::Value::Float(_), toml::Value::Integer(i)) => toml::Value::Float(i as f64),
            (toml::Value::Table(_), _) => {
                return Err(Error::Config {
                    key: key.to_string(),
                    message: "is a table; set one of its keys".into(),
                });
            }
            (old, new) if old.type_str() != new.type_str() => {
                return Err(Error::Config {
                    key: key.to_string(),
                    message: format!("expected {}, got {}", with_article(old.type_str()), new),
                });
            }
            (_, new) => new,
        };
        *slot = value;
        Ok(())
    }

    /// Deserialise and validate.
    pub fn build(self) -> Result<Config, Error> {
        let origins = self.file_origins;
        let in_file = |e: Error| match e {
            Error::Config { key, message } => match origins.get(&key) {
                Some((path, line)) => Error::ConfigFile {
                    path: path.clone(),
                    line: Some(*line),
                    key: Some(key),
                    message,
                },
                None => Error::Config { key, message },
            },
            other => other,
        };
        let config: Config = serde_path_to_error::deserialize(toml::Value::Table(self.value))
            .map_err(|e| {
                in_file(Error::Config {
                    key: e.path().to_string(),
                    message: e.inner().message().to_string(),
                })
            })?;
        config.validate().map_err(in_file)?;
        Ok(config)
    }
}

/// An unknown key, with the known key it most likely meant.
pub fn unknown_key(key: &str) -> Error {
    let known = crate::keys::default_keys();
    let message = match crate::keys::nearest(key, known.iter().map(|(k, _)| k.as_str())) {
        Some(near) => format!("unknown key; did you mean `{near}`?"),
        None => "unknown key (`pmsim keys` lists them all)".into(),
    };
    Error::Config {
        key: key.to_string(),
        message,
    }
}

/// The line on which each leaf key of a TOML document is written.
pub(crate) fn key_lines(text: &str) -> BTreeMap<String, usize> {
    fn walk(
        prefix: &str,
        table: &toml::de::DeTable,
        text: &str,
        out: &mut BTreeMap<String, usize>,
    ) {
        for (k, v) in table {
            let key = if prefix.is_empty() {
                k.get_ref().to_string()
            } else {
                format!("{prefix}.{}", k.get_ref())
            };
            match v.get_ref() {
                toml::de::DeValue::Table(t) => walk(&key, t, text, out),
                _ => {
                    out.insert(key, line_of(text, k.span().start));
                }
            }
        }
    }
    let mut out = BTreeMap::new();
    if let Ok(doc) = toml::de::DeTable::parse(text) {
        walk("", doc.get_ref(), text, &mut out);
    }
    out
}

fn with_article(noun: &str) -> String {
    let article = if noun.starts_with(['a', 'e', 'i', 'o', 'u']) {
        "an"
    } else {
        "a"
    };
    format!("{article} {noun}")
}

fn check(ok: bool, key: &str, message: String) -> Result<(), Error> {
    if ok {
        Ok(())
    } else {
        Err(Error::Config {
            key: key.to_string(),
            message,
        })
    }
}

fn in_range(key: &str, value: u32, min: u32, max: u32) -> Result<(), Error> {
    check(
        (min..=max).contains(&value),
        key,
        format!("must be between {min} and {max} (got {value})"),
    )
}

fn finite_in(key: &str, value: f64, min: f64, max: f64) -> Result<(), Error> {
    check(
        value.is_finite() && (min..=max).contains(&value),
        key,
        format!("must be a finite number from {min} to {max} (got {value})"),
    )
}

fn positive(key: &str, value: f32) -> Result<(), Error> {
    check(
        value.is_finite() && value > 0.0,
        key,
        format!("must be a finite number above 0 (got {value})"),
    )
}

impl Config {
    /// Check every value; the error names the key.
    pub fn validate(&self) -> Result<(), Error> {
        for (key, side) in [
            ("image.width", self.image.width),
            ("image.height", self.image.height),
        ] {
            check(
                (1..=MAX_IMAGE_SIDE).contains(&side),
                key,
                format!("must be between 1 and {MAX_IMAGE_SIDE} pixels (got {side})"),
            )?;
        }
        // Upper bounds keep a typo from exhausting memory or running for days;
        // each is far beyond what a useful run needs.
        in_range("tile.size", self.tile.size, 1, MAX_IMAGE_SIDE)?;
        in_range("eye.samples_per_pixel", self.eye.samples_per_pixel, 1, 4096)?;
        in_range(
            "eye.max_specular_depth",
            self.eye.max_specular_depth,
            0,
            1024,
        )?;
        in_range("direct.shadow_rays", self.direct.shadow_rays, 1, 65_536)?;
        in_range("photons.global", self.photons.global, 1, 100_000_000)?;
        in_range("photons.caustic", self.photons.caustic, 0, 100_000_000)?;
        in_range("photons.max_bounces", self.photons.max_bounces, 1, 1024)?;
        in_range(
            "photons.max_emitted_factor",
            self.photons.max_emitted_factor,
            1,
            1_000_000,
        )?;
        in_range("gather.k", self.gather.k, 1, 65_536)?;
        in_range("gather.importance_k", self.gather.importance_k, 1, 65_536)?;
        in_range("gather.caustic_k", self.gather.caustic_k, 1, 65_536)?;
        // Below, the radius of a scene at the smallest scale pmsim renders
        // squares to nothing in 32-bit floats and every gather is NaN.
        let radius = self.gather.max_radius_rel;
        check(
            radius.is_finite() && (1e-6..=1e6).contains(&radius),
            "gather.max_radius_rel",
            format!("must be a finite number from 0.000001 to 1000000 (got {radius})"),
        )?;
        check(
            self.gather.cone_filter_k.is_finite() && self.gather.cone_filter_k >= 1.0,
            "gather.cone_filter_k",
            format!("must be at least 1 (got {})", self.gather.cone_filter_k),
        )?;
        in_range("final_gather.rays", self.final_gather.rays, 1, 65_536)?;
        // A tile's final-gather rays are held at once (48 bytes each).
        let per_tile = self.tile.size as u64
            * self.tile.size as u64
            * self.eye.samples_per_pixel as u64
            * self.final_gather.rays as u64;
        check(
            per_tile <= MAX_TILE_FINAL_GATHER_RAYS,
            "final_gather.rays",
            format!(
                "tile.size^2 x eye.samples_per_pixel x final_gather.rays must be at most \
                 {MAX_TILE_FINAL_GATHER_RAYS} (got {per_tile}); lower one of them"
            ),
        )?;
        positive(
            "irradiance_cache.tolerance",
            self.irradiance_cache.tolerance,
        )?;
        positive(
            "irradiance_cache.min_radius_rel",
            self.irradiance_cache.min_radius_rel,
        )?;
        positive(
            "irradiance_cache.max_radius_rel",
            self.irradiance_cache.max_radius_rel,
        )?;
        check(
            self.irradiance_cache.min_radius_rel <= self.irradiance_cache.max_radius_rel,
            "irradiance_cache.min_radius_rel",
            "must not exceed irradiance_cache.max_radius_rel".into(),
        )?;
        in_range(
            "importance.table_theta",
            self.importance.table_theta,
            1,
            256,
        )?;
        in_range("importance.table_phi", self.importance.table_phi, 1, 256)?;
        check(
            self.importance.floor.is_finite() && self.importance.floor > 0.0,
            "importance.floor",
            format!(
                "must be above 0, or empty cells could never be sampled (got {})",
                self.importance.floor
            ),
        )?;
        check(
            (0.0..=1.0).contains(&self.importance.brdf_fraction),
            "importance.brdf_fraction",
            format!(
                "must be between 0 and 1 (got {})",
                self.importance.brdf_fraction
            ),
        )?;
        // More bins than the 65,536 quantised directions would leave bins empty.
        in_range(
            "reorder.direction_bins",
            self.reorder.direction_bins,
            1,
            65_536,
        )?;
        in_range("reorder.hash_queues", self.reorder.hash_queues, 1, 1 << 20)?;
        in_range("reorder.queue_depth", self.reorder.queue_depth, 1, 1 << 20)?;
        in_range("reorder.storage_kib", self.reorder.storage_kib, 0, 1 << 22)?;
        // Compared as f32, so that the bounds themselves are accepted.
        finite_in(
            "reorder.bin_storage_share",
            self.reorder.bin_storage_share as f64,
            0.01f32 as f64,
            0.99f32 as f64,
        )?;
        let tiles = self.controller.tiles_in_flight;
        let min = self.reorder.min_storage_kib(tiles);
        if self.reorder.storage_kib > 0 && (self.reorder.storage_kib as u64) < min {
            return Err(Error::Config {
                key: "reorder.storage_kib".into(),
                message: format!(
                    "{} KiB is below the minimum of {min} KiB for order `{}`: one {}-byte ray per \
                     direction bin ({} bins) of each of the {tiles} tiles in flight and one \
                     {}-byte entry per hashed queue ({} queues), with {} of the budget to the \
                     bins (reorder.bin_storage_share); give at least {min} KiB, or fewer bins \
                     or reorder.hash_queues",
                    self.reorder.storage_kib,
                    self.reorder.order.name(),
                    crate::render::reorder::BINNED_RAY_BYTES,
                    self.reorder.bins(),
                    crate::render::reorder::HASH_ENTRY_BYTES,
                    self.reorder.queues(),
                    self.reorder.bin_storage_share,
                ),
            });
        }
        positive("reorder.hash_cell_rel", self.reorder.hash_cell_rel)?;
        self.validate_chip()?;
        crate::limits::check(self)
    }

    /// The chip model's keys.
    fn validate_chip(&self) -> Result<(), Error> {
        in_range("chips", self.chips, 1, 1024)?;
        finite_in("chip.clock_ghz", self.chip.clock_ghz, 0.001, 100.0)?;
        let c = &self.controller;
        in_range("controller.tiles_in_flight", c.tiles_in_flight, 1, 64)?;
        in_range("controller.tile_memory_kib", c.tile_memory_kib, 1, 1 << 22)?;
        for (key, value, min) in [
            (
                "controller.decide_cycles_per_comparison",
                c.decide_cycles_per_comparison,
                0,
            ),
            ("controller.pdf_cycles_per_cell", c.pdf_cycles_per_cell, 0),
            ("controller.ray_cycles", c.ray_cycles, 1),
            ("controller.cdf_cycles_per_step", c.cdf_cycles_per_step, 0),
            (
                "controller.resolve_cycles_per_point",
                c.resolve_cycles_per_point,
                0,
            ),
            (
                "controller.resolve_cycles_per_term",
                c.resolve_cycles_per_term,
                0,
            ),
        ] {
            in_range(key, value, min, 1 << 16)?;
        }
        let r = &self.ray_caster;
        in_range("ray_caster.pipelines", r.pipelines, 1, 1024)?;
        in_range("ray_caster.rays_per_pipeline", r.rays_per_pipeline, 1, 1024)?;
        in_range("ray_caster.node_cycles", r.node_cycles, 1, 1 << 16)?;
        in_range("ray_caster.triangle_cycles", r.triangle_cycles, 1, 1 << 16)?;
        in_range("ray_caster.shade_cycles", r.shade_cycles, 0, 1 << 16)?;
        let g = &self.gatherer;
        in_range("gatherer.engines", g.engines, 1, 1024)?;
        in_range("gatherer.gathers_per_engine", g.gathers_per_engine, 1, 1024)?;
        in_range("gatherer.node_cycles", g.node_cycles, 1, 1 << 16)?;
        in_range("gatherer.photon_cycles", g.photon_cycles, 1, 1 << 16)?;
        in_range("gatherer.setup_cycles", g.setup_cycles, 0, 1 << 16)?;
        // Context ids share a 20-bit field of the memory request ids.
        check(
            r.pipelines * r.rays_per_pipeline <= 1 << 20,
            "ray_caster.rays_per_pipeline",
            "pipelines x rays_per_pipeline must be at most 1048576".into(),
        )?;
        check(
            g.engines * g.gathers_per_engine <= 1 << 20,
            "gatherer.gathers_per_engine",
            "engines x gathers_per_engine must be at most 1048576".into(),
        )?;
        let m = &self.memory;
        in_range("memory.ray_cache_kib", m.ray_cache_kib, 1, 1 << 20)?;
        in_range("memory.photon_cache_kib", m.photon_cache_kib, 1, 1 << 20)?;
        check(
            m.line_bytes.is_power_of_two() && (16..=4096).contains(&m.line_bytes),
            "memory.line_bytes",
            format!(
                "must be a power of two from 16 to 4096 (got {})",
                m.line_bytes
            ),
        )?;
        in_range("memory.ways", m.ways, 1, 64)?;
        in_range("memory.l2_kib", m.l2_kib, 0, 1 << 22)?;
        in_range("memory.l2_hit_cycles", m.l2_hit_cycles, 1, 1 << 16)?;
        in_range("memory.dram_queue", m.dram_queue, 1, 1 << 20)?;
        let l2 = (m.l2_kib > 0).then_some(("memory.l2_kib", m.l2_kib));
        for (key, kib) in [
            ("memory.ray_cache_kib", m.ray_cache_kib),
            ("memory.photon_cache_kib", m.photon_cache_kib),
        ]
        .into_iter()
        .chain(l2)
        {
            check(
                kib as u64 * 1024 >= m.line_bytes as u64 * m.ways as u64,
                key,
                format!(
                    "must hold at least one set of memory.ways lines ({} bytes)",
                    m.line_bytes * m.ways
                ),
            )?;
        }
        in_range("memory.hit_cycles", m.hit_cycles, 1, 1 << 16)?;
        in_range("memory.mshrs", m.mshrs, 1, 1 << 16)?;
        in_range("memory.cache_ports", m.cache_ports, 1, 1024)?;
        finite_in("memory.dram_gbps", m.dram_gbps, 0.001, 1.0e6)?;
        finite_in("memory.dram_latency_ns", m.dram_latency_ns, 0.0, 1.0e6)?;
        // The bus keeps time per byte in 1/65536 cycles; above 4096 bytes
        // per cycle that rounding would distort the rate by more than 1%.
        let bytes_per_cycle = m.dram_gbps / self.chip.clock_ghz;
        check(
            bytes_per_cycle <= 4096.0,
            "memory.dram_gbps",
            format!(
                "is {bytes_per_cycle:.0} bytes per cycle at chip.clock_ghz = {}; at most 4096 are modelled",
                self.chip.clock_ghz
            ),
        )?;
        if m.dram_model == DramModel::Dramsim3 {
            if !cfg!(feature = "dramsim3") {
                return Err(dramsim3_unavailable());
            }
            m.dramsim3_part
                .spec()
                .channels(m.dram_gbps)
                .map_err(|message| Error::Config {
                    key: "memory.dram_gbps".into(),
                    message,
                })?;
        }
        in_range("fifos.depth", self.fifos.depth, 1, 1 << 20)?;
        in_range("fifos.tile_queue", self.fifos.tile_queue, 1, 1 << 20)?;
        in_range(
            "fifos.link_bytes_per_cycle",
            self.fifos.link_bytes_per_cycle,
            0,
            1 << 16,
        )?;
        check(
            self.sim.trace_interval_cycles >= 1,
            "sim.trace_interval_cycles",
            "must be at least 1".into(),
        )?;
        check(
            self.sim.deadlock_cycles >= 1,
            "sim.deadlock_cycles",
            "must be at least 1".into(),
        )?;
        in_range("sim.max_trace_mib", self.sim.max_trace_mib, 1, 1 << 20)?;
        check(
            self.sim.perfetto_cycles >= 1,
            "sim.perfetto_cycles",
            "must be at least 1".into(),
        )?;
        check(
            (1..=50_000_000).contains(&self.sim.perfetto_max_events),
            "sim.perfetto_max_events",
            format!(
                "must be from 1 to 50000000 (about 100 bytes each; got {})",
                self.sim.perfetto_max_events
            ),
        )?;
        check(
            self.sim.perfetto_sample_cycles >= 1,
            "sim.perfetto_sample_cycles",
            "must be at least 1".into(),
        )?;
        check(
            self.sim.waveform_cycles >= 1,
            "sim.waveform_cycles",
            "must be at least 1".into(),
        )?;
        in_range(
            "sim.max_waveform_mib",
            self.sim.max_waveform_mib,
            1,
            1 << 20,
        )?;
        Ok(())
    }

    /// The configuration as TOML (written next to every result).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("config serialises")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn set_overrides_and_round_trips() {
        let mut b = ConfigBuilder::new();
        b.set("gather.k=32").unwrap();
        b.set("sampling=cis-product").unwrap();
        b.set("irradiance_cache.tolerance=1").unwrap();
        let c = b.build().unwrap();
        assert_eq!(c.gather.k, 32);
        assert_eq!(c.sampling, Sampling::CisProduct);
        assert_eq!(c.irradiance_cache.tolerance, 1.0);
        let back: Config = toml::from_str(&c.to_toml()).unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn errors_name_the_key() {
        let err = |s: &str| {
            let mut b = ConfigBuilder::new();
            match b.set(s) {
                Err(e) => e.to_string(),
                Ok(()) => b.build().unwrap_err().to_string(),
            }
        };
        assert!(err("gather.kk=3").contains("gather.kk"));
        assert!(err("gather.k=0").contains("gather.k"));
        assert!(err("gather.max_radius_rel=nan").contains("gather.max_radius_rel"));
        assert!(err("image.width=0").contains("image.width"));
        assert!(err("image.width=100000").contains("image.width"));
        assert!(err("irradiance_cache.enabled=3").contains("irradiance_cache.enabled"));
        assert!(err("sampling=magic").contains("magic"));
        assert!(err("gather.k=-3").contains("gather.k"));
        assert!(err("photons.global=5000000000").contains("photons.global"));
        assert!(err("image.width=64.5").contains("an integer"));
        assert!(err("importance.table_theta=65536").contains("importance.table_theta"));
        assert!(err("photons.global=4000000000").contains("photons.global"));
        assert!(err("reorder.hash_queues=4000000000").contains("reorder.hash_queues"));
        let mut b = ConfigBuilder::new();
        b.set("eye.samples_per_pixel=4096").unwrap();
        assert!(b.build().unwrap_err().to_string().contains("tile.size^2"));
    }
}
