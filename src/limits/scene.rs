//! What a run reads of its scene and photon maps: the scene's size, and
//! the records a ray or a gather reads (memory mode's logs and the chip's
//! engines alike).

/// What the estimate needs of the scene, known once it is loaded.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SceneSize {
    pub triangles: u64,
    pub bvh_nodes: u64,
    /// Whether a material is a mirror or glass (rays continue through it).
    pub delta: bool,
}

impl SceneSize {
    pub fn of(scene: &crate::scene::Scene) -> Self {
        SceneSize {
            triangles: scene.triangles.len() as u64,
            bvh_nodes: scene.bvh_nodes().len() as u64,
            delta: scene.materials.iter().any(|m| m.bsdf.is_delta()),
        }
    }
}

/// [reads/ray] Reads (BVH nodes and triangles) memory mode logs per ray:
/// this many, plus [`READS_PER_RAY_PER_LEVEL`] for each level of a binary
/// tree over the scene's triangles (measured 5.6 on the Cornell box, 11.6
/// on `large`).
pub const READS_PER_RAY: f64 = 4.0;
/// [reads/level] See [`READS_PER_RAY`].
pub const READS_PER_RAY_PER_LEVEL: f64 = 0.6;
/// [reads/photon] Reads memory mode logs per photon a gather asks for
/// (its record and the kd-tree nodes around it), besides
/// [`READS_PER_GATHER_PER_LEVEL`] for each level of the map's kd tree, and
/// at most 2 per photon of the map. Measured: 66.5 reads a gather at
/// k = 8 and 229 at k = 64 in a map of 20,000 photons, 290 at k = 64 in
/// 500,000.
pub const READS_PER_GATHERED_PHOTON: f64 = 3.5;
/// [reads/level] See [`READS_PER_GATHERED_PHOTON`].
pub const READS_PER_GATHER_PER_LEVEL: f64 = 4.0;

/// [reads] What memory mode logs for a gather of `k` photons in a map of
/// `photons` (what the photon gatherer reads for it, the same).
pub fn gather_reads(k: u32, photons: u32) -> u64 {
    let levels = (photons as f64 + 1.0).log2();
    let reads = READS_PER_GATHERED_PHOTON * k as f64 + READS_PER_GATHER_PER_LEVEL * levels;
    (reads.ceil() as u64).min(2 * photons as u64)
}

/// [reads] What memory mode logs for a ray (its BVH nodes and triangles)
/// in a scene of `triangles` (what the ray caster reads for it, the same).
pub fn ray_reads(triangles: u64) -> u64 {
    let levels = (triangles as f64 + 1.0).log2();
    (READS_PER_RAY + READS_PER_RAY_PER_LEVEL * levels).ceil() as u64
}
