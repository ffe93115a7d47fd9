//! The messages on the links between units: one type per link, each with
//! an `id` unique within its chip and link, so a trace can follow it.
//!
//! Messages carry the functional data the next stage needs (a shading point,
//! an energy table); their size in the chip is [`ON_CHIP_BYTES`]-style
//! accounting in the units, not the Rust size of the struct.

use crate::math::Color;
use crate::render::ShadingPoint;
use crate::render::accumulate::HitPointState;
use crate::render::final_gather::{FinalGatherRay, SecondaryPoint};
use crate::render::functional::{Tile, Work};
use crate::render::gathers::ImportanceGather;

/// Index of a tile record in the controller's tile memory.
pub type Slot = u32;

/// Host -> controller: a tile to render.
#[derive(Clone, Debug)]
pub struct TileAssignment {
    pub id: u64,
    pub tile: Tile,
}

/// Controller -> ray caster: trace the eye ray of one pixel sample.
#[derive(Clone, Copy, Debug)]
pub struct EyeRayRequest {
    pub id: u64,
    pub slot: Slot,
    /// Hit point index within the tile (pixel-major, then sample).
    pub point: u32,
    pub pixel: u32,
    pub sample: u32,
}

/// Ray caster -> controller: where an eye ray ended, with direct light.
#[derive(Clone, Debug)]
pub struct EyeHit {
    pub id: u64,
    pub slot: Slot,
    pub point: u32,
    pub state: HitPointState,
    /// Ray segments after the first (mirror and glass bounces).
    pub bounce_rays: u32,
    pub shadow_rays: u32,
}

/// Which of the two gathers at `x` a [`HitGather`] asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HitGatherKind {
    /// Radiance from the caustic map.
    Caustic,
    /// The special gather in the global map: `Ravg` and the energy table.
    Importance,
}

/// Controller -> photon gatherer: a caustic or importance gather at `x`.
#[derive(Clone, Copy, Debug)]
pub struct HitGather {
    pub id: u64,
    pub slot: Slot,
    pub point: u32,
    /// The pixel it is for (a timeline follows one pixel's requests).
    pub pixel: u32,
    pub kind: HitGatherKind,
    pub at: ShadingPoint,
}

/// The value a [`GatherResult`] carries.
#[derive(Clone, Debug)]
pub enum GatherValue {
    Caustic(Color),
    Importance(ImportanceGather),
}

/// Photon gatherer -> controller: the answer to one [`HitGather`].
#[derive(Clone, Debug)]
pub struct GatherResult {
    pub id: u64,
    pub slot: Slot,
    pub point: u32,
    pub value: GatherValue,
}

/// Controller -> ray caster: one final-gather ray.
#[derive(Clone, Copy, Debug)]
pub struct FinalGatherRequest {
    pub id: u64,
    pub slot: Slot,
    /// Keys the random stream of glass choices along the ray.
    pub path_id: u64,
    pub ray: FinalGatherRay,
}

/// Ray caster -> photon gatherer: a final-gather ray reached `y_i`.
#[derive(Clone, Copy, Debug)]
pub struct SecondaryHit {
    pub id: u64,
    pub slot: Slot,
    /// The pixel it is for (a timeline follows one pixel's requests).
    pub pixel: u32,
    /// Destination hit point in the tile, and the ray's sample index.
    pub point: u32,
    pub sample: u32,
    pub weight: Color,
    pub irradiance_weight: f32,
    pub y: SecondaryPoint,
    /// Ray segments after the first.
    pub bounce_rays: u32,
}

/// Ray caster -> controller: a final-gather ray left the scene.
#[derive(Clone, Copy, Debug)]
pub struct FinalGatherMiss {
    pub id: u64,
    pub slot: Slot,
    pub point: u32,
    pub sample: u32,
    pub bounce_rays: u32,
}

/// Photon gatherer -> controller: the indirect gather at `y_i`.
#[derive(Clone, Copy, Debug)]
pub struct IndirectResult {
    pub id: u64,
    pub slot: Slot,
    pub point: u32,
    pub sample: u32,
    /// Partial contribution to the destination pixel (`weight * L`).
    pub radiance: Color,
    /// Contribution to the destination's irradiance (`L * irradiance_weight`).
    pub irradiance: Color,
    pub bounce_rays: u32,
}

/// Controller -> host: a finished tile's pixels.
#[derive(Clone, Debug)]
pub struct FinishedTile {
    pub id: u64,
    pub tile: Tile,
    /// `(pixel index, radiance)` in scanline order.
    pub pixels: Vec<(u32, Color)>,
    pub work: Work,
}

/// A unit -> memory: one cache line (or one uncached write).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MemRequest {
    pub id: u64,
    /// [bytes] Address, aligned to the line.
    pub address: u64,
    pub bytes: u32,
    pub kind: crate::memory::DataKind,
    pub write: bool,
}

/// Memory -> the unit: the request of the same id is done.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MemResponse {
    pub id: u64,
}
