//! Output files: the EXR image, the PNG preview, and any file written
//! whole or streamed. Every file is written to a temporary name and
//! renamed into place, so a failed run never leaves a half-written file
//! under a final name; a path that exists and is not a regular file (a
//! folder, a named pipe, a device) is refused, never replaced.
//!
//! What a run writes into its folder, and how it replaces an earlier
//! run's files whole, is [`crate::run::folder`]'s.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::Error;
use crate::math::Color;

pub(crate) fn output_error(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Output {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

fn temporary(path: &Path) -> PathBuf {
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("out");
    path.with_file_name(format!(".{name}.partial"))
}

/// Refuse to write over `path` if it exists and is not a regular file:
/// renaming over a named pipe or a device node would replace it.
pub fn check_writable(path: &Path) -> Result<(), Error> {
    match crate::input::existing_non_regular(path) {
        Some(what) => Err(output_error(
            path,
            format!(
                "exists and is {what}; pmsim writes its outputs as regular files and replaces \
                 nothing else: move it away or choose another path"
            ),
        )),
        None => Ok(()),
    }
}

/// Write `bytes` to `path` through a temporary file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), Error> {
    check_writable(path)?;
    let tmp = temporary(path);
    let result = (|| {
        let mut f = fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    result.map_err(|e| output_error(path, e))
}

/// A file written in pieces under a temporary name in its folder, and
/// renamed into place by [`AtomicFile::commit`]; dropped uncommitted, it is
/// removed, so a failed run leaves nothing under the final name.
pub struct AtomicFile {
    path: PathBuf,
    tmp: PathBuf,
    file: Option<fs::File>,
}

impl AtomicFile {
    pub fn create(path: &Path) -> Result<Self, Error> {
        check_writable(path)?;
        let tmp = temporary(path);
        let file = fs::File::create(&tmp).map_err(|e| output_error(path, e))?;
        Ok(AtomicFile {
            path: path.to_path_buf(),
            tmp,
            file: Some(file),
        })
    }

    pub fn file(&mut self) -> &mut fs::File {
        self.file.as_mut().expect("open until committed")
    }

    /// Flush, sync and rename into place.
    pub fn commit(mut self) -> Result<(), Error> {
        let file = self.file.take().expect("open until committed");
        let result = file
            .sync_all()
            .and_then(|_| fs::rename(&self.tmp, &self.path));
        if result.is_err() {
            let _ = fs::remove_file(&self.tmp);
        }
        result.map_err(|e| output_error(&self.path, e))
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.file.take().is_some() {
            let _ = fs::remove_file(&self.tmp);
        }
    }
}

/// Encode a linear RGB image as a 32-bit float EXR.
pub fn encode_exr(width: u32, height: u32, pixels: &[Color]) -> Result<Vec<u8>, String> {
    use exr::prelude::*;
    let channels = SpecificChannels::rgb(|Vec2(x, y): Vec2<usize>| {
        let c = pixels[y * width as usize + x];
        (c.x, c.y, c.z)
    });
    let image = Image::from_channels((width as usize, height as usize), channels);
    let mut buffer = std::io::Cursor::new(Vec::new());
    image
        .write()
        .non_parallel()
        .to_buffered(&mut buffer)
        .map_err(|e| e.to_string())?;
    Ok(buffer.into_inner())
}

/// Read the RGB channels of an EXR file (for tests and comparisons). The
/// file is read through the bounded reader, and its header is checked
/// against [`crate::limits::MAX_COMPARED_PIXELS`] and the largest image
/// side before any pixel is allocated: a header may declare any size.
pub fn read_exr(path: &Path) -> Result<(u32, u32, Vec<Color>), Error> {
    use exr::prelude::*;
    let bytes = crate::input::read_bytes(path, crate::input::MAX_INPUT_FILE_BYTES)
        .map_err(|e| output_error(path, format!("cannot read as an EXR image: {e}")))?;
    let not_exr =
        |e: exr::error::Error| output_error(path, format!("cannot read as an EXR image: {e}"));
    let meta = exr::meta::MetaData::read_from_buffered(std::io::Cursor::new(&bytes), false)
        .map_err(not_exr)?;
    for header in &meta.headers {
        let (w, h) = (header.layer_size.width(), header.layer_size.height());
        let side = crate::config::MAX_IMAGE_SIDE as usize;
        let pixels = w as u64 * h as u64;
        if w > side || h > side || pixels > crate::limits::MAX_COMPARED_PIXELS {
            return Err(output_error(
                path,
                format!(
                    "its header declares a {w}x{h} image; pmsim reads images of at most \
                     {side} pixels a side and {} pixels in all",
                    crate::limits::MAX_COMPARED_PIXELS
                ),
            ));
        }
    }
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .rgba_channels(
            |resolution, _| {
                (
                    resolution.width(),
                    vec![Color::ZERO; resolution.width() * resolution.height()],
                )
            },
            |(width, pixels): &mut (usize, Vec<Color>),
             position: Vec2<usize>,
             (r, g, b, _a): (f32, f32, f32, f32)| {
                pixels[position.y() * *width + position.x()] = Color::new(r, g, b);
            },
        )
        .first_valid_layer()
        .all_attributes()
        .from_buffered(std::io::Cursor::new(bytes))
        .map_err(not_exr)?;
    let size = image.layer_data.size;
    let (_, pixels) = image.layer_data.channel_data.pixels;
    Ok((size.width() as u32, size.height() as u32, pixels))
}

fn srgb_byte(linear: f32) -> u8 {
    let c = if linear.is_finite() {
        linear.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let s = if c <= 0.003_130_8 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    };
    (s * 255.0 + 0.5) as u8
}

/// The preview: linear values clamped to [0, 1] and sRGB-encoded.
pub fn encode_png(width: u32, height: u32, pixels: &[Color]) -> Result<Vec<u8>, String> {
    let mut bytes = Vec::new();
    {
        let mut encoder = png::Encoder::new(&mut bytes, width, height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header().map_err(|e| e.to_string())?;
        let data: Vec<u8> = pixels
            .iter()
            .flat_map(|c| [srgb_byte(c.x), srgb_byte(c.y), srgb_byte(c.z)])
            .collect();
        writer.write_image_data(&data).map_err(|e| e.to_string())?;
    }
    Ok(bytes)
}

/// Write `image.exr` and `image.png` into `dir`.
pub fn write_images(dir: &Path, width: u32, height: u32, pixels: &[Color]) -> Result<(), Error> {
    let exr_path = dir.join("image.exr");
    let exr = encode_exr(width, height, pixels).map_err(|e| output_error(&exr_path, e))?;
    let png_path = dir.join("image.png");
    let png = encode_png(width, height, pixels).map_err(|e| output_error(&png_path, e))?;
    write_atomic(&exr_path, &exr)?;
    write_atomic(&png_path, &png)
}

/// Create the output folder.
pub fn create_dir(dir: &Path) -> Result<(), Error> {
    if dir.exists() && !dir.is_dir() {
        return Err(output_error(
            dir,
            "is a file; the output (--out) must be a folder, new or existing",
        ));
    }
    fs::create_dir_all(dir)
        .map_err(|e| output_error(dir, format!("cannot create the output folder: {e}")))
}

/// A 64-bit FNV-1a digest of the image's float bits (for reports and snapshots).
pub fn image_digest(pixels: &[Color]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for c in pixels {
        for v in [c.x, c.y, c.z] {
            for b in v.to_bits().to_le_bytes() {
                h ^= b as u64;
                h = h.wrapping_mul(0x0000_0100_0000_01b3);
            }
        }
    }
    format!("{h:016x}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exr_round_trips_exactly() {
        let pixels: Vec<Color> = (0..12)
            .map(|i| Color::new(i as f32, 0.5, 1e-3 * i as f32))
            .collect();
        let dir = std::env::temp_dir().join(format!("pmsim-exr-{}", std::process::id()));
        create_dir(&dir).unwrap();
        write_images(&dir, 4, 3, &pixels).unwrap();
        let (w, h, back) = read_exr(&dir.join("image.exr")).unwrap();
        assert_eq!((w, h), (4, 3));
        assert_eq!(back, pixels);
        assert!(!dir.join(".image.exr.partial").exists());
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn srgb_endpoints() {
        assert_eq!(srgb_byte(0.0), 0);
        assert_eq!(srgb_byte(1.0), 255);
        assert_eq!(srgb_byte(f32::NAN), 0);
        assert_eq!(srgb_byte(0.214_041_14), 128);
    }
}
