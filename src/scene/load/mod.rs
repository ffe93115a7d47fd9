//! Reading a scene folder: `scene.toml`, the OBJ and its MTL files.
//!
//! tobj does the parsing; a line scan before it finds what tobj would
//! silently accept or report without a place (an index out of range, a
//! non-finite number, an unknown material), so that every error names the
//! file and the line.

mod geometry;
mod obj;
mod source;

use std::collections::BTreeMap;
use std::path::Path;

use glam::Vec3;
use serde::Deserialize;

use super::{Camera, Scene};
use crate::config::MAX_IMAGE_SIDE;
use crate::error::Error;
pub use geometry::MAX_TRIANGLES;
use geometry::build_geometry;
use obj::scan_obj;
use source::{Disk, Embedded, Source, read_error};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneFile {
    obj: String,
    camera: CameraFile,
    image: Option<ImageFile>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraFile {
    position: [f32; 3],
    look_at: [f32; 3],
    up: [f32; 3],
    fov_y_deg: f32,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ImageFile {
    width: u32,
    height: u32,
}

const CORNELL_FILES: &[(&str, &str)] = &[
    (
        "scene.toml",
        include_str!("../../../scenes/cornell/scene.toml"),
    ),
    (
        "cornell.obj",
        include_str!("../../../scenes/cornell/cornell.obj"),
    ),
    (
        "cornell.mtl",
        include_str!("../../../scenes/cornell/cornell.mtl"),
    ),
];

/// Load a scene from `scene.toml` on disk.
pub fn load(scene_toml: &Path) -> Result<Scene, Error> {
    load_from(&Disk, scene_toml)
}

/// The Cornell box compiled into the binary (`scenes/cornell`).
pub fn load_embedded_cornell() -> Result<Scene, Error> {
    load_from(
        &Embedded(CORNELL_FILES),
        Path::new("<embedded>/cornell/scene.toml"),
    )
}

/// `scene.toml` as its struct; errors name the key (`camera.fov_y_deg`) and the line.
fn parse_scene_toml(text: &str, path: &Path) -> Result<SceneFile, Error> {
    let document = toml::Deserializer::parse(text).map_err(|e| {
        let (line, message) = crate::input::toml_error(text, &e);
        Error::scene(path, line, message)
    })?;
    serde_path_to_error::deserialize(document).map_err(|e| {
        let key = e.path().to_string();
        let (line, message) = crate::input::toml_error(text, &e.into_inner());
        let message = if key == "." || key.is_empty() {
            message.to_string()
        } else {
            format!("{key}: {message}")
        };
        Error::scene(path, line, message)
    })
}

fn load_from(source: &dyn Source, scene_toml: &Path) -> Result<Scene, Error> {
    let text = source.read(scene_toml).map_err(|e| {
        read_error(scene_toml, e, |m| {
            Error::scene(scene_toml, None, format!("cannot read: {m}"))
        })
    })?;
    let file = parse_scene_toml(&text, scene_toml)?;
    let lines = crate::config::key_lines(&text);
    let camera = camera_from(&file.camera, scene_toml, &lines)?;
    let image = match &file.image {
        Some(img) => {
            for (key, side) in [("image.width", img.width), ("image.height", img.height)] {
                if !(1..=MAX_IMAGE_SIDE).contains(&side) {
                    return Err(Error::scene(
                        scene_toml,
                        lines.get(key).copied(),
                        format!("{key} must be between 1 and {MAX_IMAGE_SIDE} (got {side})"),
                    ));
                }
            }
            Some((img.width, img.height))
        }
        None => None,
    };
    let folder = scene_toml.parent().unwrap_or(Path::new("."));
    let obj_path = folder.join(&file.obj);
    let obj_text = source.read(&obj_path).map_err(|e| {
        read_error(&obj_path, e, |m| {
            Error::scene(
                scene_toml,
                lines.get("obj").copied(),
                format!("obj: cannot read OBJ `{}`: {m}", obj_path.display()),
            )
        })
    })?;
    let libraries = scan_obj(source, &obj_path, &obj_text)?;
    let (materials, triangles, dropped) = build_geometry(&obj_path, &obj_text, &libraries)?;
    let name = folder
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or("scene")
        .to_string();
    let mut scene = Scene::build(name, camera, image, materials, triangles);
    scene.dropped_triangles = dropped;
    Ok(scene)
}

/// Smallest sine of the angle between `camera.up` and the view direction:
/// closer to parallel (about 0.06 degrees) leaves the image's right vector
/// to rounding.
const MIN_UP_SINE: f32 = 1e-3;

/// `v` scaled so that its largest component is 1 (for directions whose
/// length would overflow), or `None` if it is zero.
fn unit(v: Vec3) -> Option<Vec3> {
    let scale = v.abs().max_element();
    (scale > 0.0).then(|| (v / scale).normalize())
}

fn camera_from(
    c: &CameraFile,
    path: &Path,
    lines: &BTreeMap<String, usize>,
) -> Result<Camera, Error> {
    let err = |key: &str, message: String| {
        Error::scene(path, lines.get(key).copied(), format!("{key} {message}"))
    };
    for (key, v) in [
        ("camera.position", c.position),
        ("camera.look_at", c.look_at),
        ("camera.up", c.up),
    ] {
        if !v.iter().all(|x| x.is_finite()) {
            return Err(err(
                key,
                format!("must be three finite numbers (got {v:?})"),
            ));
        }
    }
    let fov = c.fov_y_deg;
    if !(fov.is_finite() && fov > 0.0 && fov < 180.0) {
        return Err(err(
            "camera.fov_y_deg",
            format!("must be above 0 and below 180 degrees (got {fov})"),
        ));
    }
    let (position, look_at, up) = (
        Vec3::from(c.position),
        Vec3::from(c.look_at),
        Vec3::from(c.up),
    );
    let view = look_at - position;
    if !view.is_finite() {
        return Err(err(
            "camera.look_at",
            "is so far from camera.position that the view direction overflows".into(),
        ));
    }
    let Some(forward) = unit(view) else {
        return Err(err(
            "camera.look_at",
            format!(
                "equals camera.position ({:?}): the camera has no view direction",
                c.position
            ),
        ));
    };
    let Some(up_dir) = unit(up) else {
        return Err(err(
            "camera.up",
            "is zero: it must give the image's up direction".into(),
        ));
    };
    if forward.cross(up_dir).length() < MIN_UP_SINE {
        return Err(err(
            "camera.up",
            format!(
                "{:?} is parallel to the view direction (camera.look_at - camera.position = {:?}): \
                 it cannot tell the image's up",
                c.up,
                view.to_array()
            ),
        ));
    }
    Camera::new(position, look_at, up, fov).ok_or_else(|| {
        err(
            "camera.look_at",
            "- camera.position and camera.up do not make a camera frame (their differences \
             overflow or underflow 32-bit floats)"
                .into(),
        )
    })
}
