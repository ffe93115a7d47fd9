//! The messages on the links between units: one type per link, each with
//! an `id` unique within its chip and link, so a trace can follow it.
//!
//! Messages carry the functional data the next stage needs (a shading point,
//! an energy table). Their size on the chip is [`Message::bytes`]: the
//! fields the receiving unit needs, packed as the hardware would send them
//! (32-bit floats, RGB as three), not the Rust size of the struct. A link
//! `fifos.link_bytes_per_cycle` wide carries a message of `b` bytes in
//! `ceil(b / width)` cycles (see [`crate::chip::kernel::fifo`]).
//!
//! | message | link | bytes | fields |
//! |---|---|---|---|
//! | [`TileAssignment`] | host -> controller | 16 | header, tile corners (4 x 2) |
//! | [`EyeRayRequest`] | `eye_requests` | 16 | header, pixel (4), sample (4) |
//! | [`EyeHit`] | `eye_hits` | 96 (a miss: 24) | header, the hit record without its caustic radiance (84), two ray counts (4); a miss: its radiance (12) and the counts |
//! | [`HitGather`] | `caustic_gathers`, `importance_gathers` | 32 | header, position (12), normal (12) |
//! | [`GatherResult`] | `gather_results` | caustic 20, importance 12 + table | header, RGB (12); or header, `Ravg` (4), the energy table ([`EnergyTable::bytes`], 128 for 4 x 8 cells) |
//! | [`FinalGatherRequest`] | `final_gather_rays` | 56 | header, origin, direction, weight (12 each), irradiance weight (4), sample (4), path id (4) |
//! | [`SecondaryHit`] | `secondary_hits` | 64 | a hash-queue entry ([`HASH_ENTRY_BYTES`]), which it becomes |
//! | [`FinalGatherMiss`] | `final_gather_misses` | 16 | header, sample (4), bounce count (4) |
//! | [`IndirectResult`] | `indirect_results` | 36 | header, sample (4), radiance, irradiance (12 each) |
//! | [`FinishedTile`] | controller -> host | 8 + 12 a pixel | tile id and count, RGB per pixel |
//! | [`MemRequest`] | memory channels | 16 | address (8), id (4), size (2), kind and direction (2) |
//! | [`MemResponse`] | memory channels | 8 | id (4) and status (4); a read's line travels on the cache's data path |
//!
//! The header ([`HEADER_BYTES`]) is the request id (4), the tile record (1)
//! and the hit point in the tile (3). Fields a unit keeps only for the
//! simulation (the pixel for the timeline's flows, work counts) are not
//! counted.
//!
//! [`EnergyTable::bytes`]: crate::render::importance::EnergyTable::bytes
//! [`HASH_ENTRY_BYTES`]: crate::render::reorder::HASH_ENTRY_BYTES

use crate::math::Color;
use crate::render::ShadingPoint;
use crate::render::accumulate::HitPointState;
use crate::render::final_gather::{FinalGatherRay, SecondaryPoint};
use crate::render::functional::{Tile, Work};
use crate::render::gathers::ImportanceGather;

/// Index of a tile record in the controller's tile memory.
pub type Slot = u32;

/// A message's size on its link.
pub trait Message {
    /// [bytes] The size of every message of the type, when they all have
    /// one (a FIFO of them then counts its bytes from its occupancy).
    const FIXED_BYTES: Option<u32> = None;

    /// [bytes] The fields the receiving unit needs, packed (see the table
    /// in the module's documentation).
    #[inline]
    fn bytes(&self) -> u32 {
        Self::FIXED_BYTES.expect("a message type sets FIXED_BYTES or bytes()")
    }
}

/// [bytes] What every message between units starts with: the request id
/// (4), the tile record (1) and the hit point within the tile (3).
pub const HEADER_BYTES: u32 = 8;
/// [bytes] An RGB value: three 32-bit floats.
const RGB: u32 = 12;
/// [bytes] A point or a direction: three 32-bit floats.
const VEC3: u32 = 12;

/// [bytes] The largest message on a unit link under `config`: an eye hit,
/// or an importance result with its energy table.
pub fn largest_link_message_bytes(config: &crate::config::Config) -> u32 {
    let cells = config.importance.table_theta * config.importance.table_phi;
    importance_result_bytes(cells)
        .max(EYE_HIT_BYTES)
        .max(<SecondaryHit as Message>::FIXED_BYTES.expect("fixed"))
}

impl Message for TileAssignment {
    const FIXED_BYTES: Option<u32> = Some(HEADER_BYTES + 4 * 2);
}

impl Message for EyeRayRequest {
    const FIXED_BYTES: Option<u32> = Some(HEADER_BYTES + 4 + 4);
}

/// [bytes] One hit point's record: position, shading and geometric normals,
/// view direction, BRDF parameters, throughput, emitted, direct and caustic
/// radiance (32-bit floats).
pub const HIT_RECORD_BYTES: u64 = 96;

/// [bytes] An eye hit at a surface: the header, the hit record without its
/// caustic radiance (not known yet), the bounce and shadow ray counts (2 each).
pub const EYE_HIT_BYTES: u32 = HEADER_BYTES + HIT_RECORD_BYTES as u32 - RGB + 2 * 2;

/// [bytes] An importance result with a table of `cells` cells: the header,
/// `Ravg` (4) and the table ([`crate::render::importance::EnergyTable::bytes`]).
pub const fn importance_result_bytes(cells: u32) -> u32 {
    HEADER_BYTES + 4 + cells * 4
}

impl Message for EyeHit {
    fn bytes(&self) -> u32 {
        match self.state.point {
            Some(_) => EYE_HIT_BYTES,
            None => HEADER_BYTES + RGB + 2 * 2,
        }
    }
}

impl Message for HitGather {
    const FIXED_BYTES: Option<u32> = Some(HEADER_BYTES + 2 * VEC3);
}

impl Message for GatherResult {
    fn bytes(&self) -> u32 {
        match &self.value {
            GatherValue::Caustic(_) => HEADER_BYTES + RGB,
            GatherValue::Importance(g) => importance_result_bytes(g.table.cells().len() as u32),
        }
    }
}

impl Message for FinalGatherRequest {
    const FIXED_BYTES: Option<u32> = Some(HEADER_BYTES + 2 * VEC3 + RGB + 4 + 4 + 4);
}

impl Message for SecondaryHit {
    const FIXED_BYTES: Option<u32> = Some(crate::render::reorder::HASH_ENTRY_BYTES as u32);
}

impl Message for FinalGatherMiss {
    const FIXED_BYTES: Option<u32> = Some(HEADER_BYTES + 4 + 4);
}

impl Message for IndirectResult {
    const FIXED_BYTES: Option<u32> = Some(HEADER_BYTES + 4 + 2 * RGB);
}

impl Message for FinishedTile {
    fn bytes(&self) -> u32 {
        (RGB as usize)
            .saturating_mul(self.pixels.len())
            .saturating_add(8)
            .min(u32::MAX as usize) as u32
    }
}

impl Message for MemRequest {
    const FIXED_BYTES: Option<u32> = Some(16);
}

impl Message for MemResponse {
    const FIXED_BYTES: Option<u32> = Some(8);
}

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

/// Controller -> photon gatherer: a caustic or importance gather at `x`, on
/// the link of its kind (`caustic_gathers` or `importance_gathers`).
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
