//! [`Config::validate`]: every key alone against its registry entry, then
//! the rules that relate several keys, written here, then the memory and
//! output limits ([`crate::limits::check`]). The error names the key.
//!
//! The relations run after every key is in its range, so they may divide
//! by and multiply the keys they relate without overflow or zeros. What
//! needs the scene or the run's mode is checked when the run starts
//! ([`crate::chip::check_config`], [`crate::limits::check_run`]).

use super::Config;
use super::chip::{DramModel, dramsim3_unavailable};
use super::registry::{check_each, key_name};
use crate::error::Error;
use crate::render::reorder::{BINNED_RAY_BYTES, HASH_ENTRY_BYTES};

/// Most final-gather rays one tile may hold (about 800 MB of rays).
pub const MAX_TILE_FINAL_GATHER_RAYS: u64 = 1 << 24;

/// Most contexts of one unit: their ids share a 20-bit field of the
/// memory request ids.
const MAX_CONTEXTS: u32 = 1 << 20;

/// [bytes/cycle] The fastest DRAM bus modelled: the bus keeps time per byte
/// in 1/65536 cycles, and above this the rounding distorts the rate by
/// more than 1%.
const MAX_BUS_BYTES_PER_CYCLE: f64 = 4096.0;

impl Config {
    /// Check every value; the error names the key.
    pub fn validate(&self) -> Result<(), Error> {
        check_each(self)?;
        self.check_relations()?;
        crate::limits::check(self)
    }

    /// The rules that relate keys, each refused under the key to change.
    fn check_relations(&self) -> Result<(), Error> {
        // A tile's final-gather rays are held at once (48 bytes each).
        let per_tile = self.tile.size as u64
            * self.tile.size as u64
            * self.eye.samples_per_pixel as u64
            * self.final_gather.rays as u64;
        check(
            per_tile <= MAX_TILE_FINAL_GATHER_RAYS,
            key_name!(final_gather.rays),
            format!(
                "tile.size^2 x eye.samples_per_pixel x final_gather.rays must be at most \
                 {MAX_TILE_FINAL_GATHER_RAYS} (got {per_tile}); lower one of them"
            ),
        )?;
        let ic = &self.irradiance_cache;
        check(
            ic.min_radius_rel <= ic.max_radius_rel,
            key_name!(irradiance_cache.min_radius_rel),
            "must not exceed irradiance_cache.max_radius_rel".into(),
        )?;
        self.check_reorder_storage()?;
        let (r, g) = (&self.ray_caster, &self.gatherer);
        check(
            r.pipelines * r.rays_per_pipeline <= MAX_CONTEXTS,
            key_name!(ray_caster.rays_per_pipeline),
            format!("pipelines x rays_per_pipeline must be at most {MAX_CONTEXTS}"),
        )?;
        check(
            g.engines * g.gathers_per_engine <= MAX_CONTEXTS,
            key_name!(gatherer.gathers_per_engine),
            format!("engines x gathers_per_engine must be at most {MAX_CONTEXTS}"),
        )?;
        let m = &self.memory;
        let l2 = (m.l2_kib > 0).then_some((key_name!(memory.l2_kib), m.l2_kib));
        for (key, kib) in [
            (key_name!(memory.ray_cache_kib), m.ray_cache_kib),
            (key_name!(memory.photon_cache_kib), m.photon_cache_kib),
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
        let bytes_per_cycle = m.dram_bytes_per_cycle(self.chip.clock_ghz);
        check(
            bytes_per_cycle <= MAX_BUS_BYTES_PER_CYCLE,
            key_name!(memory.dram_gbps),
            format!(
                "is {bytes_per_cycle:.0} bytes per cycle at chip.clock_ghz = {}; at most \
                 {MAX_BUS_BYTES_PER_CYCLE} are modelled",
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
                    key: key_name!(memory.dram_gbps).into(),
                    message,
                })?;
        }
        Ok(())
    }

    /// A reorder budget, when set, gives every bin and queue its minimum.
    fn check_reorder_storage(&self) -> Result<(), Error> {
        let reorder = &self.reorder;
        let tiles = self.controller.tiles_in_flight;
        let min = reorder.min_storage_kib(tiles);
        if reorder.storage_kib == 0 || reorder.storage_kib as u64 >= min {
            return Ok(());
        }
        // Regenerated bins hold no rays: only the queues have a minimum.
        let bins = if reorder.bins_hold_rays() {
            format!(
                "one {BINNED_RAY_BYTES}-byte ray per direction bin ({} bins) of each of the {tiles} \
                 tiles in flight and ",
                reorder.bins()
            )
        } else {
            String::new()
        };
        let share = if reorder.bins_hold_rays() && reorder.order.uses_hashing() {
            format!(
                ", with {} of the budget to the bins (reorder.bin_storage_share)",
                reorder.bin_storage_share
            )
        } else {
            String::new()
        };
        Err(Error::Config {
            key: key_name!(reorder.storage_kib).into(),
            message: format!(
                "{} KiB is below the minimum of {min} KiB for order `{}` (reorder.binning = `{}`): \
                 {bins}one {HASH_ENTRY_BYTES}-byte entry per hashed queue ({} queues){share}; give \
                 at least {min} KiB, or fewer bins or reorder.hash_queues",
                reorder.storage_kib,
                reorder.order.name(),
                reorder.binning.name(),
                reorder.queues(),
            ),
        })
    }

    /// The configuration as TOML (written next to every result).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("config serialises")
    }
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

#[cfg(test)]
mod tests {
    use crate::config::{ConfigBuilder, Sampling};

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
        let back: crate::Config = toml::from_str(&c.to_toml()).unwrap();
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

    /// Every preset sets keys of the registry, of their types, in range.
    #[test]
    fn every_preset_builds_and_era2007_is_the_defaults() {
        for preset in crate::config::chip::PRESETS {
            let mut b = ConfigBuilder::new();
            b.preset(preset.name).unwrap();
            let config = b.build().unwrap_or_else(|e| panic!("{}: {e}", preset.name));
            if preset.name == "era2007" {
                assert_eq!(config, crate::Config::default());
            }
        }
    }
}
