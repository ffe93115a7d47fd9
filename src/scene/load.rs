//! Reading a scene folder: `scene.toml`, the OBJ and its MTL files.
//!
//! tobj does the parsing; a line scan before it finds what tobj would
//! silently accept or report without a place (an index out of range, a
//! non-finite number, an unknown material), so that every error names the
//! file and the line.

use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::{Path, PathBuf};

use glam::Vec3;
use serde::Deserialize;

use super::{Camera, DroppedTriangles, Scene, SceneTriangle};
use crate::config::MAX_IMAGE_SIDE;
use crate::error::Error;
use crate::input::{MAX_INPUT_FILE_BYTES, ReadError, human_bytes, read_text};
use crate::material::{Bsdf, Material};
use crate::math::Color;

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

/// Where scene files come from: the disk, or the copy embedded in the binary.
trait Source {
    fn read(&self, path: &Path) -> Result<String, ReadError>;
}

struct Disk;

impl Source for Disk {
    fn read(&self, path: &Path) -> Result<String, ReadError> {
        read_text(path)
    }
}

struct Embedded(&'static [(&'static str, &'static str)]);

impl Source for Embedded {
    fn read(&self, path: &Path) -> Result<String, ReadError> {
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        self.0
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, text)| text.to_string())
            .ok_or_else(|| ReadError::Io("no such embedded file".into()))
    }
}

/// A file that could not be read: a binary file at the line of its first
/// bad byte, anything else as `what` (the line that named the file, if any).
fn read_error(path: &Path, e: ReadError, what: impl FnOnce(String) -> Error) -> Error {
    match e {
        ReadError::NotText { line, .. } => Error::scene(path, Some(line), e.to_string()),
        ReadError::Io(message) => what(message),
    }
}

const CORNELL_FILES: &[(&str, &str)] = &[
    (
        "scene.toml",
        include_str!("../../scenes/cornell/scene.toml"),
    ),
    (
        "cornell.obj",
        include_str!("../../scenes/cornell/cornell.obj"),
    ),
    (
        "cornell.mtl",
        include_str!("../../scenes/cornell/cornell.mtl"),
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

/// One MTL file as scanned: its text and where each material starts.
struct Library {
    path: PathBuf,
    text: String,
    material_lines: HashMap<String, usize>,
}

/// The MTL files an OBJ names, each once, with maps from a path and from
/// a material name to its library, so every check is one lookup.
#[derive(Default)]
struct Libraries {
    list: Vec<Library>,
    by_path: HashMap<PathBuf, usize>,
    /// Each material defined, with the first library defining it.
    by_material: HashMap<String, usize>,
    /// [bytes] Of every library read.
    bytes: u64,
}

impl Libraries {
    fn by_path(&self, path: &Path) -> Option<&Library> {
        self.by_path.get(path).map(|&i| &self.list[i])
    }

    fn defining(&self, material: &str) -> Option<&Library> {
        self.by_material.get(material).map(|&i| &self.list[i])
    }
}

fn parse_numbers(
    path: &Path,
    line_no: usize,
    keyword: &str,
    rest: &[&str],
    count: usize,
) -> Result<Vec<f32>, Error> {
    if rest.len() < count {
        return Err(Error::scene(
            path,
            Some(line_no),
            format!("`{keyword}` needs {count} numbers"),
        ));
    }
    rest[..count]
        .iter()
        .map(|s| match s.parse::<f32>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => Err(Error::scene(
                path,
                Some(line_no),
                format!("`{keyword}`: `{s}` is not a finite number"),
            )),
        })
        .collect()
}

/// The rest of a line after its keyword, as tobj reads names and file names
/// (spaces inside are kept).
fn rest_of_line<'a>(line: &'a str, keyword: &str) -> &'a str {
    line.trim_start()[keyword.len()..].trim()
}

/// The text as tobj should see it: lines trimmed, and one space between a
/// naming keyword and its name (tobj takes names after the first space of
/// the raw line), so that tobj reads exactly what the scan checked. A
/// `mtllib` naming a library already named is dropped (tobj would parse
/// the library again for each), and a face of five or more vertices is
/// given as triangles ([`zigzag`]). The line count does not matter to
/// tobj, whose errors have no line: every error with a line is the scan's.
fn normalize_for_tobj(text: &str) -> String {
    let mut out = String::with_capacity(text.len() + 16);
    // By path as the scan joins it: `s.mtl` and `./s.mtl` are one library.
    let mut libraries: HashSet<PathBuf> = HashSet::new();
    for line in text.lines() {
        let t = line.trim();
        let keyword = t.split_whitespace().next().unwrap_or("");
        if keyword == "mtllib"
            && !libraries.insert(Path::new(rest_of_line(t, keyword)).components().collect())
        {
            // already named
        } else if matches!(keyword, "usemtl" | "mtllib" | "newmtl" | "o" | "g") {
            out.push_str(keyword);
            out.push(' ');
            out.push_str(rest_of_line(t, keyword));
        } else if keyword == "f" && t.split_whitespace().count() > 5 {
            let vertices: Vec<&str> = t.split_whitespace().skip(1).collect();
            for [a, b, c] in zigzag(vertices.len()) {
                out.push_str(&format!(
                    "f {} {} {}\n",
                    vertices[a], vertices[b], vertices[c]
                ));
            }
            continue;
        } else {
            out.push_str(t);
        }
        out.push('\n');
    }
    out
}

/// The triangles of a convex polygon of `n` vertices, taken alternately
/// from its two ends, each in the polygon's winding. Unlike a fan from
/// one vertex (tobj's), whose triangles all overlap at that vertex and
/// make the BVH build quadratic in `n`, each of these overlaps only its
/// neighbours. Linear in `n`.
fn zigzag(n: usize) -> Vec<[usize; 3]> {
    let mut triangles = Vec::with_capacity(n.saturating_sub(2));
    let (mut left, mut right) = (0, n.saturating_sub(1));
    let mut from_left = true;
    while right >= left + 2 {
        if from_left {
            triangles.push([left, left + 1, right]);
            left += 1;
        } else {
            triangles.push([left, right - 1, right]);
            right -= 1;
        }
        from_left = !from_left;
    }
    triangles
}

/// The MTL keywords that name a texture file; tobj refuses them without one.
const TEXTURE_KEYWORDS: &[&str] = &[
    "map_Ka", "map_Kd", "map_Ks", "map_Bump", "map_bump", "map_Ns", "map_ns", "map_NS", "bump",
    "map_d",
];

fn scan_mtl(path: &Path, text: &str) -> Result<HashMap<String, usize>, Error> {
    let mut names: HashMap<String, usize> = HashMap::new();
    for (i, line) in text.lines().enumerate() {
        let line_no = i + 1;
        let err = |message: String| Error::scene(path, Some(line_no), message);
        let words: Vec<&str> = line.split_whitespace().collect();
        let Some((&keyword, rest)) = words.split_first() else {
            continue;
        };
        match keyword {
            "newmtl" => {
                let name = rest_of_line(line, keyword).to_string();
                if name.is_empty() {
                    return Err(err("`newmtl` without a name".into()));
                }
                if let Some(first) = names.get(&name) {
                    return Err(err(format!(
                        "material `{name}` is defined twice (first on line {first})"
                    )));
                }
                names.insert(name, line_no);
            }
            "Kd" | "Ks" | "Ke" | "Ka" => {
                let v = parse_numbers(path, line_no, keyword, rest, 3)?;
                if v.iter().any(|&c| c < 0.0) {
                    return Err(err(format!("`{keyword}` must not be negative")));
                }
            }
            "Ni" | "Ns" | "d" | "Tr" => {
                let v = parse_numbers(path, line_no, keyword, rest, 1)?;
                if v[0] < 0.0 {
                    return Err(err(format!("`{keyword}` must not be negative")));
                }
                if keyword == "Ns" && v[0] > MAX_GLOSSY_EXPONENT {
                    return Err(err(format!(
                        "`Ns` must be at most {MAX_GLOSSY_EXPONENT} (got {}): the glossy lobe's \
                         cos^Ns overflows 32-bit floats beyond; for a mirror use `illum 3`",
                        rest[0]
                    )));
                }
            }
            "illum" => match rest.first().map(|w| w.parse::<u8>()) {
                Some(Ok(0..=10)) => {}
                _ => {
                    return Err(err(format!(
                        "`illum` must be a whole number from 0 to 10 (got `{}`)",
                        rest.join(" ")
                    )));
                }
            },
            k if TEXTURE_KEYWORDS.contains(&k) && rest.is_empty() => {
                return Err(err(format!("`{keyword}` without a file name")));
            }
            _ => {}
        }
    }
    Ok(names)
}

/// A `v` line: x, y, z, then nothing, a weight w (tobj divides by it) or an
/// RGB colour.
fn check_position(path: &Path, line_no: usize, rest: &[&str]) -> Result<(), Error> {
    let xyz = parse_numbers(path, line_no, "v", rest, 3)?;
    let err = |message: String| Err(Error::scene(path, Some(line_no), message));
    match rest.len() {
        3 => Ok(()),
        4 => {
            let w = parse_numbers(path, line_no, "v", &rest[3..], 1)?[0];
            if w == 0.0 {
                return err("`v`: the weight w must not be 0".into());
            }
            if xyz.iter().any(|c| !(c / w).is_finite()) {
                return err(format!(
                    "`v`: the coordinates divided by w = {w:e} are not finite"
                ));
            }
            Ok(())
        }
        6 => parse_numbers(path, line_no, "v", &rest[3..], 3).map(|_| ()),
        n => err(format!(
            "`v` takes x y z, then a weight w or an RGB colour (got {n} numbers)"
        )),
    }
}

/// One vertex of an `f` or `l` line, `v`, `v/vt`, `v//vn` or `v/vt/vn`,
/// against the counts of positions, texture coordinates and normals so far.
fn check_vertex(vertex: &str, counts: [usize; 3]) -> Result<(), String> {
    if vertex.split('/').count() > 3 {
        return Err(format!(
            "bad face vertex `{vertex}`: at most vertex/texture/normal"
        ));
    }
    let mut parts = vertex.split('/');
    for (count, what) in counts
        .into_iter()
        .zip(["vertex", "texture coordinate", "normal"])
    {
        let Some(s) = parts.next().filter(|s| !s.is_empty()) else {
            if what == "vertex" {
                return Err(format!("bad face vertex `{vertex}`"));
            }
            continue;
        };
        let index: i64 = s
            .parse()
            .map_err(|_| format!("bad {what} index `{s}` in `{vertex}`"))?;
        let ok = (index > 0 && index as usize <= count)
            || (index < 0 && index.unsigned_abs() as usize <= count);
        if !ok {
            return Err(format!(
                "{what} index {index} out of range ({count} defined so far{})",
                if index == 0 {
                    "; OBJ counts from 1"
                } else {
                    ""
                }
            ));
        }
    }
    Ok(())
}

/// Check every line of the OBJ; read and check the MTL files it names.
fn scan_obj(source: &dyn Source, obj_path: &Path, text: &str) -> Result<Libraries, Error> {
    let folder = obj_path.parent().unwrap_or(Path::new("."));
    let mut libraries = Libraries::default();
    let (mut positions, mut normals, mut texcoords) = (0usize, 0usize, 0usize);
    let mut current_material: Option<String> = None;
    let mut faces = 0usize;
    // Whether the faces of the current tobj model give normals (tobj starts
    // a model at `o`, `g` and a change of material); a model must be consistent.
    let mut model_normals: Option<(bool, usize)> = None;
    for (i, line) in text.lines().enumerate() {
        let line_no = i + 1;
        let err = |message: String| Error::scene(obj_path, Some(line_no), message);
        let words: Vec<&str> = line.split_whitespace().collect();
        let Some((&keyword, rest)) = words.split_first() else {
            continue;
        };
        match keyword {
            "v" => {
                check_position(obj_path, line_no, rest)?;
                positions += 1;
            }
            "vn" => {
                parse_numbers(obj_path, line_no, "vn", rest, 3)?;
                normals += 1;
            }
            "vt" => {
                // tobj reads u and v; a w after them is ignored.
                parse_numbers(obj_path, line_no, "vt", rest, 2)?;
                texcoords += 1;
            }
            "mtllib" => {
                // One file name, which may contain spaces (as tobj reads it).
                let name = rest_of_line(line, keyword);
                if name.is_empty() {
                    return Err(err("`mtllib` without a file name".into()));
                }
                let path = folder.join(name);
                // Each library is read and scanned once, however often it is named.
                if libraries.by_path.contains_key(&path) {
                    continue;
                }
                let text = source.read(&path).map_err(|e| {
                    read_error(&path, e, |m| {
                        err(format!("cannot read MTL `{}`: {m}", path.display()))
                    })
                })?;
                libraries.bytes += text.len() as u64;
                if libraries.bytes > MAX_INPUT_FILE_BYTES {
                    return Err(err(format!(
                        "the MTL files named so far add up to more than {}, the most a scene \
                         may read",
                        human_bytes(MAX_INPUT_FILE_BYTES)
                    )));
                }
                let material_lines = scan_mtl(&path, &text)?;
                let index = libraries.list.len();
                for name in material_lines.keys() {
                    libraries.by_material.entry(name.clone()).or_insert(index);
                }
                libraries.by_path.insert(path.clone(), index);
                libraries.list.push(Library {
                    path,
                    text,
                    material_lines,
                });
            }
            "o" | "g" => model_normals = None,
            "usemtl" => {
                let name = rest_of_line(line, keyword).to_string();
                if name.is_empty() {
                    return Err(err("`usemtl` without a material name".into()));
                }
                if current_material.as_ref() != Some(&name) {
                    model_normals = None;
                }
                if !libraries.by_material.contains_key(&name) {
                    return Err(err(format!(
                        "material `{name}` is not defined by any mtllib before this line"
                    )));
                }
                current_material = Some(name);
            }
            "f" => {
                if rest.len() < 3 {
                    return Err(err("a face needs at least 3 vertices".into()));
                }
                if current_material.is_none() {
                    return Err(err("face without a material (no `usemtl` before it)".into()));
                }
                let with_normal = rest
                    .iter()
                    .filter(|v| v.split('/').nth(2).is_some_and(|n| !n.is_empty()))
                    .count();
                for vertex in rest {
                    check_vertex(vertex, [positions, texcoords, normals]).map_err(err)?;
                }
                if with_normal != 0 && with_normal != rest.len() {
                    return Err(err(
                        "a face must give a normal for all of its vertices or none".into(),
                    ));
                }
                let has_normals = with_normal != 0;
                match model_normals {
                    Some((had, first)) if had != has_normals => {
                        return Err(err(format!(
                            "faces of one object and material must all give normals or none \
                             (the face on line {first} {} them)",
                            if had { "gives" } else { "does not give" }
                        )));
                    }
                    None => model_normals = Some((has_normals, line_no)),
                    _ => {}
                }
                faces += 1;
            }
            // Lines are not rendered, but tobj parses their indices.
            "l" => {
                for vertex in rest {
                    check_vertex(vertex, [positions, texcoords, normals]).map_err(err)?;
                }
            }
            _ => {}
        }
    }
    if faces == 0 {
        return Err(Error::scene(obj_path, None, "empty scene: no faces"));
    }
    Ok(libraries)
}

fn material_from(m: &tobj::Material, library: &Library) -> Result<Material, Error> {
    let line = library.material_lines.get(&m.name).copied();
    let err = |message: String| {
        Error::scene(
            &library.path,
            line,
            format!("material `{}`: {message}", m.name),
        )
    };
    let kd = Color::from(m.diffuse.unwrap_or([0.0; 3]));
    let ks = Color::from(m.specular.unwrap_or([0.0; 3]));
    let emission = Color::from(m.emissive.unwrap_or([0.0; 3]));
    if kd.max_element() > 1.0 {
        return Err(err("Kd must not exceed 1".into()));
    }
    let bsdf = match m.illumination_model {
        Some(3) => {
            if ks.max_element() <= 0.0 || ks.max_element() > 1.0 {
                return Err(err("a mirror (illum 3) needs Ks in (0, 1]".into()));
            }
            Bsdf::Mirror { ks }
        }
        Some(7) => match m.optical_density {
            Some(ior) if ior > 0.0 => Bsdf::Glass { ior },
            _ => return Err(err("glass (illum 7) needs Ni above 0".into())),
        },
        Some(2) if ks.max_element() > 0.0 => {
            if (kd + ks).max_element() > 1.0 + 1e-6 {
                return Err(err(
                    "Kd + Ks exceeds 1: the glossy BRDF would create energy".into(),
                ));
            }
            Bsdf::Glossy {
                kd,
                ks,
                exponent: m.shininess.unwrap_or(1.0),
            }
        }
        _ => Bsdf::Diffuse { kd },
    };
    Ok(Material {
        name: m.name.clone(),
        bsdf,
        emission,
    })
}

fn build_geometry(
    obj_path: &Path,
    obj_text: &str,
    libraries: &Libraries,
) -> Result<(Vec<Material>, Vec<SceneTriangle>, DroppedTriangles), Error> {
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: true,
        ignore_points: true,
        ignore_lines: true,
    };
    let folder = obj_path.parent().unwrap_or(Path::new("."));
    let obj_text = normalize_for_tobj(obj_text);
    let (models, materials) = tobj::load_obj_buf(&mut obj_text.as_bytes(), &options, |p| {
        let wanted = folder.join(p);
        let lib = libraries
            .by_path(&wanted)
            .ok_or(tobj::LoadError::OpenFileFailed)?;
        tobj::load_mtl_buf(&mut normalize_for_tobj(&lib.text).as_bytes())
    })
    .map_err(|e| Error::scene(obj_path, None, format!("OBJ parse error: {e}")))?;
    let tobj_materials =
        materials.map_err(|e| Error::scene(obj_path, None, format!("MTL parse error: {e}")))?;
    let mut out_materials = Vec::with_capacity(tobj_materials.len());
    for m in &tobj_materials {
        let Some(library) = libraries.defining(&m.name) else {
            return Err(Error::scene(
                obj_path,
                None,
                format!("material `{}` is not in the scanned MTL files", m.name),
            ));
        };
        out_materials.push(material_from(m, library)?);
    }
    check_scale(obj_path, &models)?;
    let mut triangles = Vec::new();
    let mut dropped = DroppedTriangles::default();
    let mut seen: HashSet<[[u32; 3]; 3]> = HashSet::new();
    for model in &models {
        let mesh = &model.mesh;
        if mesh.indices.is_empty() {
            continue; // only lines or points, which tobj was told to drop
        }
        let Some(material) = mesh.material_id else {
            return Err(Error::scene(
                obj_path,
                None,
                format!("object `{}` has no material", model.name),
            ));
        };
        let vertex = |i: u32| {
            let i = i as usize * 3;
            Vec3::new(
                mesh.positions[i],
                mesh.positions[i + 1],
                mesh.positions[i + 2],
            )
        };
        let normal = |i: u32| {
            let i = i as usize * 3;
            Vec3::new(mesh.normals[i], mesh.normals[i + 1], mesh.normals[i + 2])
        };
        for face in mesh.indices.chunks_exact(3) {
            let (v0, v1, v2) = (vertex(face[0]), vertex(face[1]), vertex(face[2]));
            let cross = (v1 - v0).cross(v2 - v0);
            let area = 0.5 * cross.length();
            // Finite vertices give a non-finite cross product only by overflow.
            if !area.is_finite() {
                return Err(Error::scene(
                    obj_path,
                    None,
                    format!(
                        "object `{}`, triangle {}: coordinates so large that its area overflows",
                        model.name,
                        triangles.len()
                    ),
                ));
            }
            if area <= 0.0 {
                dropped.degenerate += 1; // no surface to hit or emit from
                continue;
            }
            // A triangle where another already is adds nothing to see,
            // and a pile of them defeats the BVH build (each split leaves
            // them all on one side).
            if !seen.insert(coincidence_key([v0, v1, v2])) {
                dropped.coincident += 1;
                continue;
            }
            if triangles.len() >= MAX_TRIANGLES {
                return Err(Error::scene(
                    obj_path,
                    None,
                    format!(
                        "more than {MAX_TRIANGLES} triangles (after dropping degenerate and \
                         coincident ones): the largest scene pmsim loads (docs: README, \
                         \"Limits\")"
                    ),
                ));
            }
            let vertex_normals = if mesh.normals.len() != mesh.positions.len() {
                None
            } else {
                let ns = [normal(face[0]), normal(face[1]), normal(face[2])];
                ns.iter()
                    .all(|n| n.length_squared() > 0.0)
                    .then(|| ns.map(|n| n.normalize()))
            };
            triangles.push(SceneTriangle {
                v0,
                v1,
                v2,
                normal: cross.normalize(),
                vertex_normals,
                material: material as u32,
                area,
            });
        }
    }
    if triangles.is_empty() {
        return Err(Error::scene(
            obj_path,
            None,
            format!(
                "empty scene: every face is degenerate ({} of zero area in 32-bit floats: \
                 corners on a line, or so close together that the area underflows{})",
                dropped.degenerate,
                if dropped.coincident > 0 {
                    format!(", and {} where another is", dropped.coincident)
                } else {
                    String::new()
                }
            ),
        ));
    }
    let (lo, hi) = triangles.iter().flat_map(|t| [t.v0, t.v1, t.v2]).fold(
        (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)),
        |(lo, hi), v| (lo.min(v), hi.max(v)),
    );
    // Radii and ray offsets are fractions of the diagonal.
    if !(hi - lo).length().is_finite() {
        return Err(Error::scene(
            obj_path,
            None,
            format!(
                "the scene's bounding box ({:?} to {:?}) is so large that its diagonal overflows",
                lo.to_array(),
                hi.to_array()
            ),
        ));
    }
    // The same test as the light table's, so that a scene that passes has lights.
    let power: f32 = triangles
        .iter()
        .map(|t| {
            let le = crate::math::luminance(out_materials[t.material as usize].emission);
            le * std::f32::consts::PI * t.area
        })
        .sum();
    if !power.is_finite() {
        return Err(Error::scene(
            obj_path,
            None,
            "the emitters' total power overflows (Ke times area is not finite)",
        ));
    }
    if power <= 0.0 {
        return Err(Error::scene(
            obj_path,
            None,
            "no emitter: no face uses a material with Ke above 0",
        ));
    }
    Ok((out_materials, triangles, dropped))
}

/// The largest glossy exponent (`Ns`) accepted: the images stay finite up
/// to 1e8 (measured on `scenes/glossy`); NaN from 1e10 on.
pub const MAX_GLOSSY_EXPONENT: f32 = 1e6;

/// [scene units] The smallest and largest bounding-box diagonal of a
/// scene. Below, the ray offsets (1e-5 of the diagonal, but at least 1e-8)
/// swallow the scene and it renders black (measured: the Cornell box
/// scaled to 1e-6 is black, to 1e-3 it renders); above, triangle areas
/// and photon powers overflow 32-bit floats (from 1e12 on).
pub const SCENE_DIAGONAL_RANGE: (f32, f32) = (1e-3, 1e9);

/// Refuse a scene too small or too large for 32-bit floats, before its
/// triangles are read as degenerate or overflowing.
fn check_scale(obj_path: &Path, models: &[tobj::Model]) -> Result<(), Error> {
    let (mut lo, mut hi) = (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN));
    for model in models.iter().filter(|m| !m.mesh.indices.is_empty()) {
        for &i in &model.mesh.indices {
            let i = i as usize * 3;
            let v = Vec3::from_slice(&model.mesh.positions[i..i + 3]);
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    if lo.x > hi.x {
        return Ok(()); // no faces: reported as an empty scene
    }
    // Largest extent first, so that the check itself cannot overflow.
    let extent = hi - lo;
    let scale = extent.max_element();
    let diagonal = if scale.is_finite() && scale > 0.0 {
        scale * (extent / scale).length()
    } else {
        scale
    };
    let (min, max) = SCENE_DIAGONAL_RANGE;
    // An overflowing box is named by the checks of areas and of the box.
    if !diagonal.is_finite() || (min..=max).contains(&diagonal) {
        return Ok(());
    }
    Err(Error::scene(
        obj_path,
        None,
        format!(
            "the scene is {diagonal:e} units across (its bounding box's diagonal, {:?} to {:?}); \
             pmsim renders scenes from {min:e} to {max:e} units across ({}): scale its \
             coordinates (and the camera's) into that range",
            lo.to_array(),
            hi.to_array(),
            if diagonal < min {
                "smaller, the ray offsets swallow the scene and its areas underflow"
            } else {
                "larger, a triangle's area overflows 32-bit floats"
            }
        ),
    ))
}

/// [triangles] The most a scene may have: 16 million, about 4 GiB of
/// scene, BVH and loader memory, and a minute or so to load on a 2-core
/// machine (README, "Limits").
pub const MAX_TRIANGLES: usize = 1 << 24;

/// A triangle's corners as bits, from its smallest corner on: equal for
/// two triangles on the same three points winding the same way, whichever
/// corner each starts from (0.0 and -0.0 are one coordinate). Two facing
/// opposite ways are both kept: one side may emit and the other not.
fn coincidence_key(corners: [Vec3; 3]) -> [[u32; 3]; 3] {
    let mut key = corners.map(|v| (v + Vec3::ZERO).to_array().map(f32::to_bits));
    let smallest = (0..3).min_by_key(|&i| key[i]).unwrap_or(0);
    key.rotate_left(smallest);
    key
}
