//! Eye rays: from the camera to the first surface that is not highly
//! specular, following mirror and glass bounces.

use crate::memory::MemoryObserver;
use crate::render::{SpecularPath, trace_through_specular};
use crate::rng::{Domain, Rng};
use crate::scene::Scene;

/// What an eye sample found: its hit point `x`, and the emission seen on the way.
pub type EyeHit = SpecularPath;

/// Element `i` of a pseudo-random permutation of `0..n` chosen by `key`,
/// computed without storing the permutation (Kensler 2013, "Correlated
/// Multi-Jittered Sampling": a hash that is a bijection on the next power of
/// two, cycle-walked into `0..n`, then rotated by the key).
pub fn permute(mut i: u32, n: u32, key: u32) -> u32 {
    let mut w = n - 1;
    w |= w >> 1;
    w |= w >> 2;
    w |= w >> 4;
    w |= w >> 8;
    w |= w >> 16;
    loop {
        i ^= key;
        i = i.wrapping_mul(0xe170_893d);
        i ^= key >> 16;
        i ^= (i & w) >> 4;
        i ^= key >> 8;
        i = i.wrapping_mul(0x0929_eb3f);
        i ^= key >> 23;
        i ^= (i & w) >> 1;
        i = i.wrapping_mul(1 | (key >> 27));
        i = i.wrapping_mul(0x6935_fa69);
        i ^= (i & w) >> 11;
        i = i.wrapping_mul(0x74dc_b303);
        i ^= (i & w) >> 2;
        i = i.wrapping_mul(0x9e50_1cc3);
        i ^= (i & w) >> 2;
        i = i.wrapping_mul(0xc860_a3df);
        i &= w;
        i ^= i >> 5;
        if i < n {
            break;
        }
    }
    ((i as u64 + key as u64) % n as u64) as u32
}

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
        let key = pixel_stream.clone().next_u64() as u32;
        (permute(sample, samples, key), sample, samples, samples)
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

    #[test]
    fn permute_is_a_permutation() {
        for n in [1u32, 2, 3, 5, 8, 100, 1000] {
            for key in [0u32, 1, 0xdead_beef, u32::MAX] {
                let mut seen = vec![false; n as usize];
                for i in 0..n {
                    let j = permute(i, n, key) as usize;
                    assert!(!seen[j], "n={n} key={key}: {j} twice");
                    seen[j] = true;
                }
            }
        }
    }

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
