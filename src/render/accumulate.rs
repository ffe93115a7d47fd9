//! The tile's frame buffer: per-hit-point state and the fixed-order sums.
//!
//! Results of final gathers arrive in any order; each is written to the slot
//! of its `(hit point, sample)` and the slots are summed in sample order when
//! the tile completes, so the image does not depend on the order of work.

use crate::math::Color;
use crate::render::ShadingPoint;
use crate::render::irradiance_cache::CacheDecision;

/// Everything the controller keeps about one hit point of a tile.
#[derive(Clone, Debug)]
pub struct HitPointState {
    /// Pixel index in the image (`y * width + x`).
    pub pixel: u32,
    pub sample: u32,
    pub emitted: Color,
    pub throughput: Color,
    pub point: Option<ShadingPoint>,
    pub direct: Color,
    pub caustic: Color,
    pub decision: CacheDecision,
}

/// Per-sample result slots of one record point.
#[derive(Clone, Debug, Default)]
pub struct RecordSlots {
    pub radiance: Vec<Color>,
    pub irradiance: Vec<Color>,
}

impl RecordSlots {
    pub fn new(samples: u32) -> Self {
        RecordSlots {
            radiance: vec![Color::ZERO; samples as usize],
            irradiance: vec![Color::ZERO; samples as usize],
        }
    }

    /// Store the result of final-gather sample `sample`.
    pub fn store(&mut self, sample: u32, radiance: Color, irradiance: Color) {
        self.radiance[sample as usize] = radiance;
        self.irradiance[sample as usize] = irradiance;
    }

    /// `(radiance, irradiance)` summed in sample order.
    pub fn sums(&self) -> (Color, Color) {
        let mut r = Color::ZERO;
        let mut e = Color::ZERO;
        for (a, b) in self.radiance.iter().zip(&self.irradiance) {
            r += *a;
            e += *b;
        }
        (r, e)
    }
}

/// Resolve a tile: the radiance of every hit point. `slots[i]` belongs to
/// hit point `i` (only records' slots are used).
pub fn resolve_tile(points: &[HitPointState], slots: &[RecordSlots]) -> Vec<Color> {
    let sums: Vec<(Color, Color)> = slots.iter().map(RecordSlots::sums).collect();
    points
        .iter()
        .enumerate()
        .map(|(i, h)| {
            let Some(point) = &h.point else {
                return h.emitted;
            };
            let indirect = match &h.decision {
                CacheDecision::Record => sums[i].0,
                CacheDecision::Interpolate(used) => {
                    let mut e = Color::ZERO;
                    let mut w_sum = 0.0;
                    for &(r, w) in used {
                        e += sums[r as usize].1 * w;
                        w_sum += w;
                    }
                    point.bsdf.diffuse_albedo() * std::f32::consts::FRAC_1_PI * (e / w_sum)
                }
            };
            h.emitted + h.throughput * (h.direct + h.caustic + indirect)
        })
        .collect()
}

/// Average the samples of each pixel, in sample order. `radiance` is in hit
/// point order (pixel-major), `samples` per pixel.
pub fn pixel_averages(radiance: &[Color], samples: u32) -> Vec<Color> {
    radiance
        .chunks(samples as usize)
        .map(|c| c.iter().fold(Color::ZERO, |a, b| a + *b) / samples as f32)
        .collect()
}
