//! What the algorithms touch in memory.
//!
//! The functional algorithms (BVH traversal, kd-tree gathers) report every
//! record they read to a [`MemoryObserver`]. The untimed renderer passes
//! [`NoObserver`], whose empty methods compile away; the chip model passes an
//! observer that turns each index into a DRAM address through the layouts
//! below and charges the time.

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
            DataKind::KdNode => crate::photon::kdtree::KD_NODE_BYTES,
            DataKind::PhotonRecord => crate::photon::kdtree::PHOTON_RECORD_BYTES,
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

/// [bytes] A triangle record: three vertices (36 bytes), the material index
/// (4 bytes) and padding to a 16-byte boundary. Shading normals, when the
/// OBJ has them, live in a side table read only at the closest hit.
pub const TRIANGLE_RECORD_BYTES: u32 = 48;

/// Receives every record an algorithm reads, in the order it reads them.
pub trait MemoryObserver {
    fn touch(&mut self, kind: DataKind, index: u32);
}

/// Observes nothing, at no cost.
pub struct NoObserver;

impl MemoryObserver for NoObserver {
    #[inline(always)]
    fn touch(&mut self, _kind: DataKind, _index: u32) {}
}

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
