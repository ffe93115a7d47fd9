//! Eye rays: from the camera to the first surface that is not highly
//! specular, following mirror and glass bounces.

use crate::math::Color;
use crate::memory::MemoryObserver;
use crate::render::ShadingPoint;
use crate::rng::{Domain, Rng};
use crate::scene::Scene;

/// What an eye sample found.
#[derive(Clone, Copy, Debug)]
pub struct EyeHit {
    /// Emission seen along the specular chain, including at the final point.
    pub emitted: Color,
    /// Product of the mirror reflectances on the way to `point`.
    pub throughput: Color,
    /// The first non-specular point, if the ray reached one.
    pub point: Option<ShadingPoint>,
    /// Ray segments traced (1 + specular bounces).
    pub segments: u32,
}

/// Film position of sample `sample` of `samples` in pixel `(px, py)`: the
/// centre for one sample, else stratified jittered.
pub fn film_position(px: u32, py: u32, sample: u32, samples: u32, rng: &mut Rng) -> (f32, f32) {
    if samples == 1 {
        return (px as f32 + 0.5, py as f32 + 0.5);
    }
    let columns = (samples as f32).sqrt().ceil() as u32;
    let rows = samples.div_ceil(columns);
    let (sx, sy) = (sample % columns, sample / columns);
    let (jx, jy) = rng.next_2d();
    (
        px as f32 + (sx as f32 + jx) / columns as f32,
        py as f32 + (sy as f32 + jy) / rows as f32,
    )
}

/// Trace eye sample `sample` of pixel `(px, py)`.
#[allow(clippy::too_many_arguments)]
pub fn trace_eye<O: MemoryObserver>(
    scene: &Scene,
    width: u32,
    height: u32,
    px: u32,
    py: u32,
    sample: u32,
    samples: u32,
    max_specular_depth: u32,
    seed: u64,
    observer: &mut O,
) -> EyeHit {
    let pixel = (py * width + px) as u64;
    let mut rng = Rng::new(seed, Domain::Eye, pixel, sample as u64);
    let (fx, fy) = film_position(px, py, sample, samples, &mut rng);
    let mut origin = scene.camera.position;
    let mut dir = scene.camera.direction(fx, fy, width, height);
    let mut throughput = Color::ONE;
    let mut emitted = Color::ZERO;
    let mut segments = 0;
    for _ in 0..=max_specular_depth {
        segments += 1;
        let Some(hit) = scene.intersect(origin, dir, f32::INFINITY, observer) else {
            break;
        };
        let material = scene.material_of(hit.triangle);
        if dir.dot(hit.geometric_normal) < 0.0 {
            emitted += throughput * material.emission;
        }
        let point = ShadingPoint::at(scene, &hit, dir);
        if !point.bsdf.is_delta() {
            return EyeHit {
                emitted,
                throughput,
                point: Some(point),
                segments,
            };
        }
        let Some(s) = point
            .bsdf
            .scatter_delta(hit.shading_normal, dir, rng.next_f32())
        else {
            break;
        };
        throughput *= s.weight;
        origin = point.ray_origin(scene, s.direction);
        dir = s.direction;
    }
    EyeHit {
        emitted,
        throughput,
        point: None,
        segments,
    }
}
