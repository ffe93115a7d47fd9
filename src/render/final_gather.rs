//! Final-gather rays: from `x` to the first surface that is not purely
//! specular (the secondary point `y_i`), where the BRDF is partially
//! evaluated for the indirect gather. Emission found along the way is not
//! added: light straight from an emitter is direct illumination (shadow
//! rays), and light from an emitter through mirrors or glass is a caustic
//! (the caustic map).

use glam::Vec3;

use crate::math::Color;
use crate::memory::MemoryObserver;
use crate::render::{ShadingPoint, trace_through_specular};
use crate::rng::{Domain, Rng};
use crate::scene::Scene;

/// A final-gather ray as the controller sends it to the ray caster.
#[derive(Clone, Copy, Debug)]
pub struct FinalGatherRay {
    /// Hit point of the tile it belongs to.
    pub point: u32,
    /// Its index among the point's `N_FG` samples.
    pub sample: u32,
    pub origin: Vec3,
    pub direction: Vec3,
    /// `f cos / (pdf N_FG)`.
    pub weight: Color,
    /// `cos / (pdf N_FG)`.
    pub irradiance_weight: f32,
}

/// The secondary point a final-gather ray reached.
#[derive(Clone, Copy, Debug)]
pub struct SecondaryPoint {
    pub point: ShadingPoint,
    /// Product of mirror reflectances between `x` and `y`.
    pub throughput: Color,
}

/// Trace `ray`; `path_id` keys the stream for glass choices. Returns the
/// secondary point (if any) and the number of ray segments traced.
pub fn trace_final_gather<O: MemoryObserver>(
    scene: &Scene,
    ray: &FinalGatherRay,
    path_id: u64,
    max_specular_depth: u32,
    seed: u64,
    observer: &mut O,
) -> (Option<SecondaryPoint>, u32) {
    let mut rng = Rng::new(seed, Domain::FinalGatherPath, path_id, ray.sample as u64);
    let path = trace_through_specular(
        scene,
        ray.origin,
        ray.direction,
        max_specular_depth,
        &mut rng,
        observer,
    );
    let secondary = path.point.map(|point| SecondaryPoint {
        point,
        throughput: path.throughput,
    });
    (secondary, path.segments)
}
