//! Run configuration: typed, every key declared once in the registry.
//!
//! - [`types`]: the serde structs of `config.toml`'s tables and the
//!   functional model's enums.
//! - [`chip`]: the chip model's tables and enums, and its presets.
//! - [`choice`]: the enums keys take, named by their serde names.
//! - [`registry`]: each key's name, default, unit, allowed values and
//!   meaning; the defaults, the single-key checks, `pmsim keys` and the
//!   suggestions for unknown keys come from it.
//! - [`validate`]: [`Config::validate`], with the rules that relate keys.
//! - [`builder`]: [`ConfigBuilder`], the layers of a run's configuration.
//!
//! Precedence, lowest first: the defaults, `--preset`, the scene's
//! `[image]` table, a `--config FILE`, then each `--set KEY=VALUE` in
//! order. Unknown keys and invalid values are errors that name the key.

pub mod builder;
pub mod chip;
pub mod choice;
pub mod registry;
pub mod types;
pub mod validate;

pub(crate) use builder::key_lines;
pub use builder::{ConfigBuilder, unknown_key};
pub use choice::Choice;
pub(crate) use registry::key_name;
pub use registry::{KEYS, Key, KeyType, MAX_IMAGE_SIDE};
pub use types::*;
pub use validate::MAX_TILE_FINAL_GATHER_RAYS;
