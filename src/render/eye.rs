//! Eye rays: from the camera to the first surface that is not highly
//! specular, following mirror and glass bounces.

use crate::memory::MemoryObserver;
use crate::render::{SpecularPath, trace_through_specular};
use crate::rng::{Domain, Rng};
use crate::scene::Scene;

/// What an eye sample found: its hit point `x`, and the emission seen on the way.
pub type EyeHit = SpecularPath;

/// Film position of sample `sample` of `samples` in pixel `(px, py)`.
///
/// One sample goes through the centre. A square count is a jittered
/// `n x n` grid. Any other count is Latin-hypercube (n-rooks) sampling: `y`
/// in stratum `sample` of `samples`, `x` in stratum `perm[sample]` of a
/// random permutation shared by the pixel's samples (drawn from
/// `pixel_stream`), so that every count integrates the pixel without bias.
pub fn film_position(
    px: u32,
    py: u32,
    sample: u32,
    samples: u32,
    pixel_stream: &Rng,
    rng: &mut Rng,
) -> (f32, f32) {
    if samples == 1 {
        return (px as f32 + 0.5, py as f32 + 0.5);
    }
    let side = (samples as f32).sqrt().round() as u32;
    let (jx, jy) = rng.next_2d();
    let (sx, sy, nx, ny) = if side * side == samples {
        (sample % side, sample / side, side, side)
    } else {
        let mut stream = pixel_stream.clone();
        let mut perm: Vec<u32> = (0..samples).collect();
        for i in (1..samples as usize).rev() {
            let j = (stream.next_u64() % (i as u64 + 1)) as usize;
            perm.swap(i, j);
        }
        (perm[sample as usize], sample, samples, samples)
    };
    (
        px as f32 + (sx as f32 + jx) / nx as f32,
        py as f32 + (sy as f32 + jy) / ny as f32,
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
    // The sample-independent stream of the pixel (for its strata permutation).
    let pixel_stream = Rng::new(seed, Domain::Eye, pixel, u64::MAX);
    let (fx, fy) = film_position(px, py, sample, samples, &pixel_stream, &mut rng);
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Every sample count's strata cover the pixel: the mean position is its centre.
    #[test]
    fn strata_cover_the_pixel() {
        for samples in [2u32, 3, 5, 8, 16] {
            let rounds = 4000;
            let (mut sx, mut sy) = (0.0f64, 0.0f64);
            for r in 0..rounds {
                let pixel_stream = Rng::new(1, Domain::Eye, r, u64::MAX);
                let mut rng = Rng::new(1, Domain::Eye, r, 0);
                for s in 0..samples {
                    let (x, y) = film_position(0, 0, s, samples, &pixel_stream, &mut rng);
                    assert!((0.0..1.0).contains(&x) && (0.0..1.0).contains(&y));
                    sx += x as f64;
                    sy += y as f64;
                }
            }
            let n = (rounds * samples as u64) as f64;
            assert!(
                (sx / n - 0.5).abs() < 0.01 && (sy / n - 0.5).abs() < 0.01,
                "{samples}: {} {}",
                sx / n,
                sy / n
            );
        }
    }
}
