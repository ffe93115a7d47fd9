//! Where each kind of record lives in a chip's DRAM: the address map of a
//! frame, a functional fact that memory mode and the chip share.

use serde::{Deserialize, Serialize};

use crate::memory::{DataKind, MapRegion};

/// How a photon map's photons are laid out in memory (`memory.photon_layout`).
///
/// The kd tree reads two things: the node of every photon its search visits
/// (`DataKind::KdNode`) and the payload of each of the k photons it returns
/// (`DataKind::PhotonRecord`). The layouts differ in what those reads are:
///
/// | layout | node visit | returned photon | bytes a photon |
/// |---|---|---|---|
/// | `split` | 16-byte node: position, split axis | 12-byte record: RGBE power, direction, flags, flight length | 28 |
/// | `jensen20` | Jensen's 20-byte photon: position (12), RGBE power (4), theta and phi (2), kd split flag (2, which also holds pmsim's two path flags) | 4-byte flight length, in an array beside the photons | 24 |
///
/// `jensen20` is the "standard kd-tree" of Jensen (2001, section 7.2) that
/// the 2005 paper most likely measured: a visit reads the whole photon, so
/// its power and direction come with it. Only the last-flight length, which
/// the seed's `Ravg` needs and Jensen's record lacks, is read apart. The
/// layout moves addresses and bytes only; the searches and the image are
/// the same.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Default)]
#[serde(rename_all = "kebab-case")]
pub enum PhotonLayout {
    #[default]
    Split,
    Jensen20,
}

impl PhotonLayout {
    pub fn name(self) -> &'static str {
        match self {
            PhotonLayout::Split => "split",
            PhotonLayout::Jensen20 => "jensen20",
        }
    }

    /// [bytes] A kd-node visit and a returned photon's read.
    pub const fn photon_bytes(self) -> (u32, u32) {
        match self {
            PhotonLayout::Split => (super::KD_NODE_BYTES, super::PHOTON_RECORD_BYTES),
            PhotonLayout::Jensen20 => (JENSEN_PHOTON_BYTES, FLIGHT_BYTES),
        }
    }
}

/// [bytes] Jensen's photon: position 3 x f32, power as 4-byte RGBE,
/// incoming direction as theta and phi bytes, and a 16-bit flag with the
/// kd split axis.
pub const JENSEN_PHOTON_BYTES: u32 = 20;
/// [bytes] A photon's last-flight length (f32), beside Jensen's photons.
pub const FLIGHT_BYTES: u32 = 4;

/// Where each kind of record lives in a chip's DRAM.
#[derive(Clone, Debug)]
pub struct Layout {
    pub bvh_nodes: u64,
    pub triangles: u64,
    pub global_kd_nodes: u64,
    pub global_records: u64,
    pub caustic_kd_nodes: u64,
    pub caustic_records: u64,
    pub frame_buffer: u64,
    /// [bytes] End of the last region.
    pub end: u64,
    /// The slot of each photon of the global and the caustic map
    /// (`memory.kd_layout`; `None`: the heap order, slot = index).
    kd_slots: [Option<std::sync::Arc<[u32]>>; 2],
    /// [bytes] A record of each kind, by `DataKind as usize`
    /// (`memory.photon_layout` sizes the photon kinds).
    record_bytes: [u32; 5],
}

impl Layout {
    /// The layout of a frame: `scene`'s BVH and triangles, the photon
    /// `maps` and the frame buffer of `config`'s image.
    pub fn for_frame(
        scene: &crate::scene::Scene,
        maps: &crate::photon::PhotonMaps,
        config: &crate::config::Config,
    ) -> Self {
        Layout::new(&LayoutCounts {
            bvh_nodes: scene.bvh_nodes().len() as u64,
            triangles: scene.triangles.len() as u64,
            global_photons: maps.global.len() as u64,
            caustic_photons: maps.caustic.len() as u64,
            pixels: config.image.width as u64 * config.image.height as u64,
            kd_layout: config.memory.kd_layout,
            photon_layout: config.memory.photon_layout,
        })
    }

    /// Regions one after another, each aligned to 4 KiB (a DRAM page).
    pub fn new(counts: &LayoutCounts) -> Self {
        let align = |x: u64| x.div_ceil(4096) * 4096;
        let mut record_bytes = DataKind::ALL.map(DataKind::record_bytes);
        let (node, record) = counts.photon_layout.photon_bytes();
        record_bytes[DataKind::KdNode as usize] = node;
        record_bytes[DataKind::PhotonRecord as usize] = record;
        let mut at = 0u64;
        let mut region = |records: u64, kind: DataKind| {
            let start = at;
            at = align(at + records * record_bytes[kind as usize] as u64);
            start
        };
        let bvh_nodes = region(counts.bvh_nodes, DataKind::BvhNode);
        let triangles = region(counts.triangles, DataKind::Triangle);
        let global_kd_nodes = region(counts.global_photons, DataKind::KdNode);
        let global_records = region(counts.global_photons, DataKind::PhotonRecord);
        let caustic_kd_nodes = region(counts.caustic_photons, DataKind::KdNode);
        let caustic_records = region(counts.caustic_photons, DataKind::PhotonRecord);
        let frame_buffer = region(counts.pixels, DataKind::TileData);
        Layout {
            bvh_nodes,
            triangles,
            global_kd_nodes,
            global_records,
            caustic_kd_nodes,
            caustic_records,
            frame_buffer,
            end: at,
            kd_slots: [counts.global_photons, counts.caustic_photons]
                .map(|n| crate::photon::order::slots(n as usize, counts.kd_layout).map(Into::into)),
            record_bytes,
        }
    }

    /// [bytes] One record of `kind` in this layout.
    #[inline]
    pub fn record_bytes(&self, kind: DataKind) -> u32 {
        self.record_bytes[kind as usize]
    }

    /// The kind of the record at `address` (any byte of it).
    #[inline]
    pub fn kind_at(&self, address: u64) -> DataKind {
        if address < self.triangles {
            DataKind::BvhNode
        } else if address < self.global_kd_nodes {
            DataKind::Triangle
        } else if address < self.global_records {
            DataKind::KdNode
        } else if address < self.caustic_kd_nodes {
            DataKind::PhotonRecord
        } else if address < self.caustic_records {
            DataKind::KdNode
        } else if address < self.frame_buffer {
            DataKind::PhotonRecord
        } else {
            DataKind::TileData
        }
    }

    /// [bytes] Address of record `index` of `kind` (photon kinds in `map`).
    #[inline]
    pub fn address(&self, kind: DataKind, index: u32, map: MapRegion) -> u64 {
        let photon = matches!(kind, DataKind::KdNode | DataKind::PhotonRecord);
        let index = match &self.kd_slots[map as usize] {
            Some(slots) if photon => slots[index as usize],
            _ => index,
        };
        let base = match (kind, map) {
            (DataKind::BvhNode, _) => self.bvh_nodes,
            (DataKind::Triangle, _) => self.triangles,
            (DataKind::KdNode, MapRegion::Global) => self.global_kd_nodes,
            (DataKind::KdNode, MapRegion::Caustic) => self.caustic_kd_nodes,
            (DataKind::PhotonRecord, MapRegion::Global) => self.global_records,
            (DataKind::PhotonRecord, MapRegion::Caustic) => self.caustic_records,
            (DataKind::TileData, _) => self.frame_buffer,
        };
        base + index as u64 * self.record_bytes(kind) as u64
    }
}

/// Record counts that size the [`Layout`].
pub struct LayoutCounts {
    pub bvh_nodes: u64,
    pub triangles: u64,
    pub global_photons: u64,
    pub caustic_photons: u64,
    pub pixels: u64,
    /// The order of the photon maps' nodes and records.
    pub kd_layout: crate::photon::order::KdLayout,
    /// The photon maps' record sizes.
    pub photon_layout: PhotonLayout,
}
