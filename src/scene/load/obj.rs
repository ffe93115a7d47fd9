//! The line scan of an OBJ and of the MTL files it names: every error tobj
//! would miss or report without a place is found here, with its file and line.

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};

use super::source::{Source, read_error};
use crate::error::Error;
use crate::input::{MAX_INPUT_FILE_BYTES, human_bytes};

/// One MTL file as scanned: its text and where each material starts.
pub(super) struct Library {
    pub(super) path: PathBuf,
    pub(super) text: String,
    pub(super) material_lines: HashMap<String, usize>,
}

/// The MTL files an OBJ names, each once, with maps from a path and from
/// a material name to its library, so every check is one lookup.
#[derive(Default)]
pub(super) struct Libraries {
    list: Vec<Library>,
    by_path: HashMap<PathBuf, usize>,
    /// Each material defined, with the first library defining it.
    by_material: HashMap<String, usize>,
    /// [bytes] Of every library read.
    bytes: u64,
}

impl Libraries {
    pub(super) fn by_path(&self, path: &Path) -> Option<&Library> {
        self.by_path.get(path).map(|&i| &self.list[i])
    }

    pub(super) fn defining(&self, material: &str) -> Option<&Library> {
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
pub(super) fn normalize_for_tobj(text: &str) -> String {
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

/// The largest glossy exponent (`Ns`) accepted: the images stay finite up
/// to 1e8 (measured on `scenes/glossy`); NaN from 1e10 on.
pub const MAX_GLOSSY_EXPONENT: f32 = 1e6;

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
pub(super) fn scan_obj(
    source: &dyn Source,
    obj_path: &Path,
    text: &str,
) -> Result<Libraries, Error> {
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
