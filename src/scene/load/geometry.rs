//! The scanned OBJ through tobj into materials and triangles, with the
//! checks of the whole scene (its scale, its area, its emitters).

use std::collections::HashSet;
use std::path::Path;

use glam::Vec3;

use super::obj::{Libraries, Library, normalize_for_tobj};
use crate::error::Error;
use crate::material::{Bsdf, Material};
use crate::math::Color;
use crate::scene::{DroppedTriangles, SceneTriangle};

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

pub(super) fn build_geometry(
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
