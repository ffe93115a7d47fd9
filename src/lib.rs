//! pmsim: a simulator of a photon-mapping ray-tracing chip.
//!
//! A host splits the image into tiles for one or more chips; each chip's
//! controller, ray caster and photon gatherer render a tile through their
//! caches and a DRAM. The chip's diagram, every link named, is at the top of
//! `docs/architecture.md`.
//!
//! This crate holds the functional algorithm of that chip (the [`render`]
//! stages, the [`photon`] maps, the [`scene`]) as plain functions that also
//! report the memory they touch ([`memory`]), and the cycle-level model of
//! the chip ([`chip`]), whose units call those functions and charge the time.
//! A run of either, as `pmsim run` makes it, is [`run::execute`]; the
//! exploration commands ([`explore`]) start runs and read their folders.

pub mod chip;
pub mod config;
pub mod error;
pub mod explore;
pub mod fault;
pub mod image_error;
pub mod input;
pub mod interrupt;
pub mod invariants;
pub mod keys;
pub mod limits;
pub mod material;
pub mod math;
pub mod memory;
pub mod memsim;
pub mod output;
pub mod photon;
pub mod render;
pub mod rng;
pub mod run;
pub mod scene;
pub mod table;

pub use config::{Config, ConfigBuilder};
pub use error::Error;
/// The path `tests/memory_estimate.rs` names the run's setup by.
pub use run::setup;
