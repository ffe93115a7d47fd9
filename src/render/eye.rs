//! Eye rays: from the camera to the first surface that is not highly
//! specular, following mirror and glass bounces.

use crate::memory::MemoryObserver;
use crate::render::{SpecularPath, trace_through_specular};
use crate::rng::{Domain, Rng};
use crate::scene::Scene;

/// What an eye sample found: its hit point `x`, and the emission seen on the way.
pub type EyeHit = SpecularPath;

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
    let dir = scene.camera.direction(fx, fy, width, height);
    trace_through_specular(
        scene,
        scene.camera.position,
        dir,
        max_specular_depth,
        &mut rng,
        observer,
    )
}
