//! The chip's memory units: the caches, the fixed DRAM model and DRAMsim3
//! with its parts, behind the same memory channels.

pub mod cache;
pub mod dram;
pub mod dram_parts;
#[cfg(feature = "dramsim3")]
pub mod dramsim;
