//! A photon map as a left-balanced kd-tree in two flat arrays.
//!
//! Node `i` (heap order: children `2i+1`, `2i+2`, root 0) holds photon `i`.
//! The tree is split in two arrays so that a gather reads only what it needs:
//!
//! * `nodes[i]`, [`KdNode`], 16 bytes: position (3 x f32) and split axis
//!   (u32: 0, 1, 2 = x, y, z; 3 = leaf). Read at every visited node.
//! * `records[i]`, [`PhotonRecord`], 12 bytes: power (RGBE, 4 bytes),
//!   incoming direction (Jensen's theta/phi bytes, 2 bytes), flags (u16:
//!   [`FLAG_DIRECT`], [`FLAG_CAUSTIC`]), last-flight length (f32, 4 bytes).
//!   Read for the k photons a gather returns.
//!
//! Photon `i` is at byte `16 i` of the node array and `12 i` of the record
//! array. 28 bytes a photon: Jensen's 20-byte record, plus the flight length
//! used for `Ravg`, laid out for the two access patterns.

use std::f32::consts::PI;
use std::sync::LazyLock;

use glam::Vec3;

use crate::math::Color;
// The record sizes live with the other DRAM records, below the photon map.
use crate::memory::{DataKind, MemoryObserver};
pub use crate::memory::{KD_NODE_BYTES, PHOTON_RECORD_BYTES};

/// Record flag: the photon came straight from a light (its first hit).
pub const FLAG_DIRECT: u16 = 1;
/// Record flag: the photon came from a light through mirrors or glass only.
pub const FLAG_CAUSTIC: u16 = 2;

/// Split axis value of a node without children.
pub const LEAF_AXIS: u32 = 3;

#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
pub struct KdNode {
    pub position: [f32; 3],
    pub axis: u32,
}

#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
pub struct PhotonRecord {
    pub power_rgbe: [u8; 4],
    pub theta: u8,
    pub phi: u8,
    pub flags: u16,
    pub flight: f32,
}

const _: () = assert!(std::mem::size_of::<KdNode>() == KD_NODE_BYTES as usize);
const _: () = assert!(std::mem::size_of::<PhotonRecord>() == PHOTON_RECORD_BYTES as usize);

/// A photon before it is packed into the map.
#[derive(Clone, Copy, Debug)]
pub struct Photon {
    pub position: Vec3,
    pub power: Color,
    /// Unit direction towards where the photon came from.
    pub incoming: Vec3,
    /// Length of its last flight (previous vertex to `position`).
    pub flight: f32,
    /// [`FLAG_DIRECT`] and [`FLAG_CAUSTIC`]; 0 for light that has already
    /// been reflected diffusely (the light final gathers integrate).
    pub flags: u16,
}

/// Ward's shared-exponent RGB encoding.
pub fn encode_rgbe(c: Color) -> [u8; 4] {
    let v = c.max_element();
    if v.is_nan() || v <= 1e-32 {
        return [0; 4];
    }
    let exponent = v.log2().floor() as i32 + 1; // v = m * 2^exponent, m in [0.5, 1)
    let scale = 256.0 / 2f32.powi(exponent);
    let q = |x: f32| (x.max(0.0) * scale).min(255.0) as u8;
    [q(c.x), q(c.y), q(c.z), (exponent + 128).clamp(1, 255) as u8]
}

pub fn decode_rgbe(rgbe: [u8; 4]) -> Color {
    if rgbe[3] == 0 {
        return Color::ZERO;
    }
    // 2^(e - 136), built from its bits where it is a normal float.
    let exponent = rgbe[3] as i32 - (128 + 8);
    let f = if exponent >= -126 {
        f32::from_bits(((exponent + 127) as u32) << 23)
    } else {
        2f32.powi(exponent)
    };
    // Mid-point reconstruction, except that a stored 0 stays 0 (so a pure
    // colour's empty channels do not leak).
    let channel = |m: u8| if m == 0 { 0.0 } else { (m as f32 + 0.5) * f };
    Color::new(channel(rgbe[0]), channel(rgbe[1]), channel(rgbe[2]))
}

/// Jensen's two-byte direction: theta and phi quantised to 256 steps.
pub fn encode_direction(d: Vec3) -> (u8, u8) {
    let theta = (d.z.clamp(-1.0, 1.0).acos() * (256.0 / PI)).min(255.0) as u8;
    let phi = (d.y.atan2(d.x) * (256.0 / (2.0 * PI))).floor() as i32 + 128;
    (theta, phi.rem_euclid(256) as u8)
}

struct DirectionTable {
    sin_theta: [f32; 256],
    cos_theta: [f32; 256],
    sin_phi: [f32; 256],
    cos_phi: [f32; 256],
}

static DIRECTIONS: LazyLock<DirectionTable> = LazyLock::new(|| {
    let mut t = DirectionTable {
        sin_theta: [0.0; 256],
        cos_theta: [0.0; 256],
        sin_phi: [0.0; 256],
        cos_phi: [0.0; 256],
    };
    for i in 0..256 {
        let theta = (i as f32 + 0.5) * PI / 256.0;
        let phi = (i as f32 - 128.0 + 0.5) * 2.0 * PI / 256.0;
        t.sin_theta[i] = theta.sin();
        t.cos_theta[i] = theta.cos();
        t.sin_phi[i] = phi.sin();
        t.cos_phi[i] = phi.cos();
    }
    t
});

#[inline]
pub fn decode_direction(theta: u8, phi: u8) -> Vec3 {
    let t = &*DIRECTIONS;
    let st = t.sin_theta[theta as usize];
    Vec3::new(
        st * t.cos_phi[phi as usize],
        st * t.sin_phi[phi as usize],
        t.cos_theta[theta as usize],
    )
}

/// A photon as a gather returns it (decoded from its record).
#[derive(Clone, Copy, Debug)]
pub struct GatheredPhoton {
    pub index: u32,
    pub distance2: f32,
    pub position: Vec3,
    pub power: Color,
    pub incoming: Vec3,
    pub flight: f32,
    pub flags: u16,
}

/// Reusable max-heap of the k nearest photons found so far.
#[derive(Default)]
pub struct KnnScratch {
    heap: Vec<(f32, u32)>,
}

impl KnnScratch {
    fn push(&mut self, k: usize, d2: f32, index: u32) {
        let h = &mut self.heap;
        if h.len() < k {
            h.push((d2, index));
            let mut i = h.len() - 1;
            while i > 0 {
                let parent = (i - 1) / 2;
                if h[parent].0 >= h[i].0 {
                    break;
                }
                h.swap(parent, i);
                i = parent;
            }
        } else if d2 < h[0].0 {
            h[0] = (d2, index);
            let mut i = 0;
            loop {
                let (l, r) = (2 * i + 1, 2 * i + 2);
                let mut largest = i;
                if l < h.len() && h[l].0 > h[largest].0 {
                    largest = l;
                }
                if r < h.len() && h[r].0 > h[largest].0 {
                    largest = r;
                }
                if largest == i {
                    break;
                }
                h.swap(i, largest);
                i = largest;
            }
        }
    }
}

/// What a k-nearest gather found.
#[derive(Clone, Debug, Default)]
pub struct GatherResult {
    /// The photons, in the max-heap's array order (the farthest first; a
    /// fixed order for a given map and query, so sums over it are reproducible).
    pub photons: Vec<GatheredPhoton>,
    /// [scene units^2] Squared radius of the disc the estimate divides by:
    /// the k-th distance when k photons were found, else the search radius.
    pub radius2: f32,
    /// Kd-tree nodes visited.
    pub nodes_visited: u32,
}

/// A photon map: the kd-tree's two arrays and the emission count.
#[derive(Clone, Debug, Default)]
pub struct PhotonMap {
    pub nodes: Vec<KdNode>,
    pub records: Vec<PhotonRecord>,
    /// Photon paths emitted to fill this map (each record's power is
    /// already divided by it).
    pub emitted: u64,
}

/// Nodes in the left subtree of a left-balanced tree of `n` nodes.
pub fn left_subtree_size(n: usize) -> usize {
    if n <= 1 {
        return 0;
    }
    let h = usize::BITS - 1 - n.leading_zeros(); // levels 0..=h
    let full_above = (1usize << h) - 1;
    let last_level = n - full_above;
    let half = 1usize << (h - 1);
    (half - 1) + last_level.min(half)
}

impl PhotonMap {
    /// Pack and balance `photons` (order in `photons` does not matter for
    /// the result's content, only for ties; callers pass a fixed order).
    pub fn build(mut photons: Vec<Photon>, emitted: u64) -> PhotonMap {
        let n = photons.len();
        let mut nodes = vec![
            KdNode {
                position: [0.0; 3],
                axis: LEAF_AXIS
            };
            n
        ];
        let mut records = vec![
            PhotonRecord {
                power_rgbe: [0; 4],
                theta: 0,
                phi: 0,
                flags: 0,
                flight: 0.0
            };
            n
        ];
        let scale = if emitted > 0 {
            1.0 / emitted as f32
        } else {
            0.0
        };
        // Iterative balancing: (segment start, segment end, heap slot).
        let mut work = vec![(0usize, n, 0usize)];
        while let Some((lo, hi, slot)) = work.pop() {
            let len = hi - lo;
            if len == 0 {
                continue;
            }
            let segment = &mut photons[lo..hi];
            let axis = if len == 1 {
                LEAF_AXIS
            } else {
                let (mut min, mut max) = (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN));
                for p in segment.iter() {
                    min = min.min(p.position);
                    max = max.max(p.position);
                }
                let extent = max - min;
                if extent.x >= extent.y && extent.x >= extent.z {
                    0
                } else if extent.y >= extent.z {
                    1
                } else {
                    2
                }
            };
            let median = left_subtree_size(len);
            if axis != LEAF_AXIS {
                let a = axis as usize;
                segment
                    .select_nth_unstable_by(median, |p, q| p.position[a].total_cmp(&q.position[a]));
            }
            let p = segment[median];
            let (theta, phi) = encode_direction(p.incoming);
            // A node is a leaf exactly when its first child slot is past the end.
            let has_children = 2 * slot + 1 < n;
            nodes[slot] = KdNode {
                position: p.position.to_array(),
                axis: if has_children { axis } else { LEAF_AXIS },
            };
            records[slot] = PhotonRecord {
                power_rgbe: encode_rgbe(p.power * scale),
                theta,
                phi,
                flags: p.flags,
                flight: p.flight,
            };
            work.push((lo, lo + median, 2 * slot + 1));
            work.push((lo + median + 1, hi, 2 * slot + 2));
        }
        PhotonMap {
            nodes,
            records,
            emitted,
        }
    }

    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// The `k` photons nearest to `p` within `max_radius`, reporting every
    /// node visited and every record read to `observer`.
    pub fn gather<O: MemoryObserver>(
        &self,
        p: Vec3,
        k: usize,
        max_radius: f32,
        scratch: &mut KnnScratch,
        observer: &mut O,
    ) -> GatherResult {
        scratch.heap.clear();
        let mut radius2 = max_radius * max_radius;
        let mut visited = 0u32;
        if !self.nodes.is_empty() {
            self.locate(0, p, k, &mut radius2, scratch, &mut visited, observer);
        }
        let mut found = std::mem::take(&mut scratch.heap);
        let radius2 = if found.len() == k {
            found[0].0 // the heap's root is the k-th nearest
        } else {
            max_radius * max_radius
        };
        let photons = found
            .iter()
            .map(|&(d2, index)| {
                observer.touch(DataKind::PhotonRecord, index);
                let node = &self.nodes[index as usize];
                let rec = &self.records[index as usize];
                GatheredPhoton {
                    index,
                    distance2: d2,
                    position: Vec3::from(node.position),
                    power: decode_rgbe(rec.power_rgbe),
                    incoming: decode_direction(rec.theta, rec.phi),
                    flight: rec.flight,
                    flags: rec.flags,
                }
            })
            .collect();
        found.clear();
        scratch.heap = found;
        GatherResult {
            photons,
            radius2,
            nodes_visited: visited,
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn locate<O: MemoryObserver>(
        &self,
        i: usize,
        p: Vec3,
        k: usize,
        radius2: &mut f32,
        scratch: &mut KnnScratch,
        visited: &mut u32,
        observer: &mut O,
    ) {
        observer.touch(DataKind::KdNode, i as u32);
        *visited += 1;
        let node = self.nodes[i];
        let position = Vec3::from(node.position);
        if node.axis != LEAF_AXIS {
            let a = node.axis as usize;
            let delta = p[a] - position[a];
            let (near, far) = if delta < 0.0 {
                (2 * i + 1, 2 * i + 2)
            } else {
                (2 * i + 2, 2 * i + 1)
            };
            if near < self.nodes.len() {
                self.locate(near, p, k, radius2, scratch, visited, observer);
            }
            if far < self.nodes.len() && delta * delta < *radius2 {
                self.locate(far, p, k, radius2, scratch, visited, observer);
            }
        }
        let d2 = position.distance_squared(p);
        if d2 < *radius2 {
            scratch.push(k, d2, i as u32);
            if scratch.heap.len() == k {
                *radius2 = scratch.heap[0].0;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::memory::{NoObserver, TouchLog};
    use crate::rng::{Domain, Rng};

    fn random_photons(n: usize, seed: u64) -> Vec<Photon> {
        let mut rng = Rng::new(seed, Domain::GlobalPhoton, 0, 0);
        (0..n)
            .map(|_| Photon {
                position: Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32() * 0.3),
                power: Color::new(1.0, 0.5, 0.25),
                incoming: Vec3::Z,
                flight: 1.0,
                flags: 0,
            })
            .collect()
    }

    #[test]
    fn left_balanced_sizes() {
        assert_eq!(
            (1..=8).map(left_subtree_size).collect::<Vec<_>>(),
            vec![0, 1, 1, 2, 3, 3, 3, 4]
        );
    }

    #[test]
    fn tree_is_a_valid_kd_tree() {
        let map = PhotonMap::build(random_photons(1000, 1), 1);
        fn check(map: &PhotonMap, i: usize, lo: Vec3, hi: Vec3) {
            if i >= map.len() {
                return;
            }
            let node = map.nodes[i];
            let p = Vec3::from(node.position);
            assert!(
                p.cmpge(lo).all() && p.cmple(hi).all(),
                "node {i} outside its cell"
            );
            if node.axis != LEAF_AXIS {
                let a = node.axis as usize;
                let (mut left_hi, mut right_lo) = (hi, lo);
                left_hi[a] = p[a];
                right_lo[a] = p[a];
                check(map, 2 * i + 1, lo, left_hi);
                check(map, 2 * i + 2, right_lo, hi);
            } else {
                assert!(2 * i + 1 >= map.len());
            }
        }
        check(&map, 0, Vec3::splat(f32::MIN), Vec3::splat(f32::MAX));
    }

    /// The gathered photons' positions, sorted, against brute force over the *input*.
    fn check_knn(photons: &[Photon], queries: &[Vec3], k: usize, radius: f32) {
        let map = PhotonMap::build(photons.to_vec(), 1);
        let mut scratch = KnnScratch::default();
        for &q in queries {
            let got = map.gather(q, k, radius, &mut scratch, &mut NoObserver);
            let mut got_d: Vec<f32> = got.photons.iter().map(|p| p.distance2).collect();
            got_d.sort_by(f32::total_cmp);
            let mut want: Vec<f32> = photons
                .iter()
                .map(|p| p.position.distance_squared(q))
                .filter(|d2| *d2 < radius * radius)
                .collect();
            want.sort_by(f32::total_cmp);
            want.truncate(k);
            assert_eq!(got_d, want, "n={} k={k} at {q}", photons.len());
            for p in &got.photons {
                assert_eq!(Vec3::from(map.nodes[p.index as usize].position), p.position);
            }
        }
    }

    #[test]
    fn tree_holds_exactly_its_input() {
        for n in [0, 1, 2, 3, 7, 8, 9, 100, 1023, 1024, 1025] {
            let photons = random_photons(n, 11);
            let map = PhotonMap::build(photons.clone(), 1);
            let key = |p: [f32; 3]| p.map(f32::to_bits);
            let mut a: Vec<_> = map.nodes.iter().map(|n| key(n.position)).collect();
            let mut b: Vec<_> = photons.iter().map(|p| key(p.position.to_array())).collect();
            a.sort();
            b.sort();
            assert_eq!(a, b, "n={n}");
        }
    }

    #[test]
    fn knn_handles_small_maps_ties_and_duplicates() {
        let queries = [Vec3::splat(0.5), Vec3::ZERO, Vec3::new(0.9, 0.1, 0.2)];
        for n in [1, 2, 3, 5, 17] {
            check_knn(&random_photons(n, 4), &queries, 4, 10.0);
        }
        // Every photon at the same place, and a regular grid full of equal distances.
        let same: Vec<Photon> = random_photons(64, 5)
            .into_iter()
            .map(|p| Photon {
                position: Vec3::splat(0.25),
                ..p
            })
            .collect();
        check_knn(&same, &queries, 10, 10.0);
        let grid: Vec<Photon> = (0..512)
            .map(|i| Photon {
                position: Vec3::new((i % 8) as f32, ((i / 8) % 8) as f32, (i / 64) as f32) * 0.1,
                ..random_photons(1, 6)[0]
            })
            .collect();
        check_knn(&grid, &[Vec3::splat(0.35), Vec3::splat(0.3)], 27, 1.0);
    }

    #[test]
    fn knn_equals_brute_force() {
        let photons = random_photons(2000, 2);
        let mut rng = Rng::new(9, Domain::Eye, 0, 0);
        let queries: Vec<Vec3> = (0..50)
            .map(|_| Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32() * 0.3))
            .collect();
        for (k, radius) in [(1, 10.0), (16, 10.0), (50, 0.05)] {
            check_knn(&photons, &queries, k, radius);
        }
    }

    #[test]
    fn gather_reports_nodes_and_records() {
        let map = PhotonMap::build(random_photons(500, 3), 1);
        let mut log = TouchLog::default();
        let got = map.gather(
            Vec3::splat(0.5),
            10,
            1.0,
            &mut KnnScratch::default(),
            &mut log,
        );
        assert_eq!(log.count(DataKind::PhotonRecord), 10);
        assert_eq!(log.count(DataKind::KdNode), got.nodes_visited as usize);
        assert!(
            got.nodes_visited < 500,
            "a gather must not visit the whole tree"
        );
        assert_eq!(
            log.touches[0],
            (DataKind::KdNode, 0),
            "search starts at the root"
        );
    }

    #[test]
    fn packing_round_trips_within_quantisation() {
        for c in [Color::new(1.0, 0.5, 0.25), Color::new(3e-7, 1e-7, 0.0)] {
            let d = decode_rgbe(encode_rgbe(c));
            assert!(
                (d - c).abs().max_element() <= c.max_element() / 128.0,
                "{c} -> {d}"
            );
        }
        for d in [Vec3::Z, Vec3::new(0.6, -0.48, 0.64), -Vec3::X] {
            let (t, p) = encode_direction(d);
            let back = decode_direction(t, p);
            assert!(back.dot(d) > 0.999, "{d} -> {back}");
        }
    }
}
