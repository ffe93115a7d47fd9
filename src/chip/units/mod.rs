//! The chip's compute units and the host, each a [`crate::chip::kernel::unit::Unit`]:
//! the host hands out tiles; the controller decides and accumulates them;
//! the ray caster and the photon gatherer replay their jobs' reads on
//! multithreaded engines.

pub mod controller;
pub mod engine;
pub mod gatherer;
pub mod host;
pub mod ray_caster;
