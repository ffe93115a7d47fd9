//! What the algorithms touch in memory.
//!
//! The functional algorithms (BVH traversal, kd-tree gathers) report every
//! record they read to a [`MemoryObserver`]. The untimed renderer passes
//! [`NoObserver`], whose empty methods compile away; the chip model passes an
//! observer that turns each index into a DRAM address through the layouts
//! below and charges the time.

pub mod layout;
pub mod tags;

pub use layout::{Layout, LayoutCounts};
pub use tags::TagStore;

/// The kinds of data in a chip's DRAM.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum DataKind {
    /// One `obvhs::cwbvh::node::CwBvhNode`.
    BvhNode,
    /// One triangle record in BVH order.
    Triangle,
    /// One photon kd-tree node (position and split axis).
    KdNode,
    /// One photon payload (power, direction, flight length).
    PhotonRecord,
    /// One pixel of a finished tile's frame buffer (RGB, 32-bit floats).
    TileData,
}

impl DataKind {
    pub const ALL: [DataKind; 5] = [
        DataKind::BvhNode,
        DataKind::Triangle,
        DataKind::KdNode,
        DataKind::PhotonRecord,
        DataKind::TileData,
    ];

    /// [bytes] Size of one record of this kind in DRAM.
    pub const fn record_bytes(self) -> u32 {
        match self {
            DataKind::BvhNode => 80,
            DataKind::Triangle => TRIANGLE_RECORD_BYTES,
            DataKind::KdNode => KD_NODE_BYTES,
            DataKind::PhotonRecord => PHOTON_RECORD_BYTES,
            DataKind::TileData => 12,
        }
    }

    pub const fn name(self) -> &'static str {
        match self {
            DataKind::BvhNode => "bvh_node",
            DataKind::Triangle => "triangle",
            DataKind::KdNode => "kd_node",
            DataKind::PhotonRecord => "photon_record",
            DataKind::TileData => "tile_data",
        }
    }
}

/// Bytes by kind as the reports print them: keyed by [`DataKind::name`],
/// every kind present.
pub fn bytes_by_kind(bytes: &[u64; 5]) -> std::collections::BTreeMap<&'static str, u64> {
    DataKind::ALL
        .iter()
        .map(|&k| (k.name(), bytes[k as usize]))
        .collect()
}

/// The bytes of each kind of data asked for and read from DRAM, as the
/// chip's and memory mode's reports both print them.
pub fn bytes_by_kind_table(
    demand: &std::collections::BTreeMap<&'static str, u64>,
    dram: &std::collections::BTreeMap<&'static str, u64>,
) -> crate::table::Table {
    let mut t = crate::table::Table::new([
        "kind of data",
        "demand bytes (before the caches)",
        "DRAM bytes",
    ]);
    for (k, b) in dram {
        let demand = demand.get(k).copied().unwrap_or(0);
        t.row([k.to_string(), demand.to_string(), b.to_string()]);
    }
    t
}

/// [bytes/gather] Photon-map bytes (kd nodes and photon records) per photon
/// gather (caustic, importance and indirect), 0 without gathers.
pub fn photon_bytes_per_gather(bytes: &[u64; 5], gathers: u64) -> f64 {
    let photon = bytes[DataKind::KdNode as usize] + bytes[DataKind::PhotonRecord as usize];
    if gathers == 0 {
        0.0
    } else {
        photon as f64 / gathers as f64
    }
}

/// [bytes] A triangle record: three vertices (36 bytes), the material index
/// (4 bytes) and padding to a 16-byte boundary. Shading normals, when the
/// OBJ has them, live in a side table read only at the closest hit.
pub const TRIANGLE_RECORD_BYTES: u32 = 48;

/// [bytes] A photon kd-tree node: position and split axis
/// (the photon map's kd-tree node, whose size is checked against it).
pub const KD_NODE_BYTES: u32 = 16;
/// [bytes] A photon record: power, direction, flags and flight length
/// (the photon map's record, checked there too).
pub const PHOTON_RECORD_BYTES: u32 = 12;

/// Receives every record an algorithm reads, in the order it reads them.
pub trait MemoryObserver {
    fn touch(&mut self, kind: DataKind, index: u32);
}

/// Which photon map a gather reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MapRegion {
    Global,
    Caustic,
}

/// The stages of a hit point's work, in the order one pixel issues them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Stage {
    /// The eye ray, its mirror and glass bounces, and its shadow rays.
    Eye,
    Caustic,
    Importance,
    /// A final-gather ray and its bounces.
    FinalGather,
    /// The indirect gather at a final-gather ray's secondary point.
    Indirect,
}

/// A photon gather: what decides which records it reads.
#[derive(Clone, Copy, Debug)]
pub struct GatherQuery {
    pub position: glam::Vec3,
    pub map: MapRegion,
    pub k: u32,
}

/// One query of a frame (a ray with its bounces, or a photon gather),
/// announced to a [`QueryObserver`] before the records it reads.
#[derive(Clone, Copy, Debug)]
pub struct Query {
    pub pixel: u32,
    /// The pixel's eye sample.
    pub sample: u32,
    pub stage: Stage,
    /// The final-gather sample (final-gather rays and indirect gathers), else 0.
    pub ray: u32,
    pub gather: Option<GatherQuery>,
}

/// Where a query falls in the naive order: pixel, eye sample, stage group,
/// final-gather sample, and 0 for a ray or 1 for its gather.
pub type NaiveKey = (u32, u32, u8, u32, u8);

impl Query {
    /// Where the query falls when one pixel after another is done whole:
    /// pixel, eye sample, then the stages, each final-gather ray followed by
    /// its indirect gather.
    pub fn naive_key(&self) -> NaiveKey {
        let (group, sub) = match self.stage {
            Stage::Eye => (0, 0),
            Stage::Caustic => (1, 0),
            Stage::Importance => (2, 0),
            Stage::FinalGather => (3, 0),
            Stage::Indirect => (3, 1),
        };
        (self.pixel, self.sample, group, self.ray, sub)
    }
}

/// A [`MemoryObserver`] that is also told where each query begins (the
/// order-only memory model regroups the reads by query).
pub trait QueryObserver: MemoryObserver {
    fn begin(&mut self, _query: &Query) {}
}

/// Observes nothing, at no cost.
pub struct NoObserver;

impl MemoryObserver for NoObserver {
    #[inline(always)]
    fn touch(&mut self, _kind: DataKind, _index: u32) {}
}

impl QueryObserver for NoObserver {}

/// Records every touch (for tests and tools).
#[derive(Default, Debug)]
pub struct TouchLog {
    pub touches: Vec<(DataKind, u32)>,
}

impl MemoryObserver for TouchLog {
    fn touch(&mut self, kind: DataKind, index: u32) {
        self.touches.push((kind, index));
    }
}

impl TouchLog {
    pub fn count(&self, kind: DataKind) -> usize {
        self.touches.iter().filter(|(k, _)| *k == kind).count()
    }
}
