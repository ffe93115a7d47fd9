//! pmsim: a simulator of a photon-mapping ray-tracing chip.
//!
//! ```text
//!             +-------------------------- host --------------------------+
//!             |  image split into tiles; a queue of tiles per chip       |
//!             +---------------+------------------------------^-----------+
//!                   tiles     |                              | finished tiles
//!             +---------------v------------------------------+-----------+
//!             |                       controller                         |
//!             | tile records, irradiance-cache decisions, combined       |
//!             | importance sampling, direction bins, frame buffer        |
//!             +---+-----------^---------------+------------^-------------+
//!      eye rays,  |           | eye hits      | caustic &  | gather
//!   final-gather  |           | (x, BRDF,     | importance | results
//!          rays   |           |  direct)      | gathers    |
//!             +---v-----------+---+       +---v------------+-------------+
//!             |    ray caster     |------>|       photon gatherer        |
//!             | BVH, eye/shadow/  | y_i   | 2 input queues, hashed       |
//!             | final-gather rays | hits  | reorder queues, kNN engines  |
//!             +--------+----------+       +--------------+---------------+
//!                      | BVH nodes, triangles            | kd nodes, photons
//!                  [ ray cache ]                    [ photon cache ]
//!                      +----------------+----------------+
//!                                     DRAM
//! ```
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
