//! Image comparison against a reference: the validation metrics.

use std::path::Path;

use crate::error::Error;
use crate::math::{Color, luminance};

/// How far an image is from a reference.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Comparison {
    pub mean_rgb: [f64; 3],
    pub reference_mean_rgb: [f64; 3],
    /// `|mean - reference mean| / reference mean` per channel.
    pub mean_relative_error: [f64; 3],
    /// `sum |B - B_ref| / sum B_ref` over the mean luminances `B` of
    /// `block x block` pixel blocks.
    pub block_relative_l1: f64,
    pub block: u32,
}

pub fn mean_rgb(pixels: &[Color]) -> [f64; 3] {
    let mut s = [0.0f64; 3];
    for c in pixels {
        s[0] += c.x as f64;
        s[1] += c.y as f64;
        s[2] += c.z as f64;
    }
    s.map(|v| v / pixels.len() as f64)
}

/// Mean luminance of each `block x block` block (partial blocks at the edges included).
pub fn block_luminance(width: u32, height: u32, pixels: &[Color], block: u32) -> Vec<f64> {
    let (bw, bh) = (width.div_ceil(block), height.div_ceil(block));
    let mut sums = vec![(0.0f64, 0u32); (bw * bh) as usize];
    for y in 0..height {
        for x in 0..width {
            let b = &mut sums[((y / block) * bw + x / block) as usize];
            b.0 += luminance(pixels[(y * width + x) as usize]) as f64;
            b.1 += 1;
        }
    }
    sums.iter().map(|(s, n)| s / *n as f64).collect()
}

/// Compare `pixels` with `reference` (same size).
pub fn compare(
    width: u32,
    height: u32,
    pixels: &[Color],
    reference: &[Color],
    block: u32,
) -> Comparison {
    let (m, r) = (mean_rgb(pixels), mean_rgb(reference));
    let rel = [0, 1, 2].map(|i| (m[i] - r[i]).abs() / r[i].max(1e-12));
    let a = block_luminance(width, height, pixels, block);
    let b = block_luminance(width, height, reference, block);
    let diff: f64 = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).sum();
    let total: f64 = b.iter().sum();
    Comparison {
        mean_rgb: m,
        reference_mean_rgb: r,
        mean_relative_error: rel,
        block_relative_l1: diff / total.max(1e-12),
        block,
    }
}

/// Write `|a - b|` per channel to `path`: an EXR, or an sRGB PNG preview if `path` ends in `.png`.
pub fn write_difference_image(
    path: &Path,
    width: u32,
    height: u32,
    a: &[Color],
    b: &[Color],
) -> Result<(), Error> {
    let diff: Vec<Color> = a.iter().zip(b).map(|(x, y)| (*x - *y).abs()).collect();
    let png = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("png"));
    let bytes = if png {
        crate::output::encode_png(width, height, &diff)
    } else {
        crate::output::encode_exr(width, height, &diff)
    }
    .map_err(|message| Error::Output {
        path: path.to_path_buf(),
        message,
    })?;
    crate::output::write_atomic(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identical_images_compare_equal_and_scaled_ones_do_not() {
        let img: Vec<Color> = (0..256).map(|i| Color::splat(i as f32 / 255.0)).collect();
        let c = compare(16, 16, &img, &img, 8);
        assert_eq!(c.mean_relative_error, [0.0; 3]);
        assert_eq!(c.block_relative_l1, 0.0);
        let brighter: Vec<Color> = img.iter().map(|c| *c * 1.1).collect();
        let c = compare(16, 16, &brighter, &img, 8);
        assert!((c.mean_relative_error[0] - 0.1).abs() < 1e-5);
        assert!((c.block_relative_l1 - 0.1).abs() < 1e-5);
    }
}
