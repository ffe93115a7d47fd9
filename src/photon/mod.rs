//! Photon maps: tracing photons from the lights, storing them in
//! left-balanced kd-trees, and k-nearest-neighbour gathers over them.

pub mod kdtree;
pub mod order;
pub mod tracing;

pub use kdtree::{GatheredPhoton, KnnScratch, Photon, PhotonMap};
pub use tracing::{PhotonMaps, trace_photon_maps};
