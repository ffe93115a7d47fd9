//! Scenes: geometry in BVH order, materials, area lights and the camera.
//!
//! A scene folder holds `scene.toml` and an OBJ with its MTL (see
//! `docs/algorithm.md`, "Scene format"). [`load`] reads one from disk;
//! [`Scene::embedded_cornell`] is the Cornell box compiled into the binary.

mod bvh;
mod load;

use glam::{UVec2, Vec3, Vec3A};
use obvhs::{cwbvh::CwBvh, cwbvh::node::CwBvhNode, ray::Ray, traverse, triangle::Triangle};

pub use bvh::{Builder as BvhBuilder, MIN_ROUND_MERGES, smallest_round_merges};
pub use load::{MAX_TRIANGLES, load, load_embedded_cornell};

use crate::material::Material;
use crate::math::{Color, luminance};
use crate::memory::{DataKind, MemoryObserver};

/// A pinhole camera; +x of the camera is image right, row 0 is the top row.
#[derive(Clone, Debug)]
pub struct Camera {
    pub position: Vec3,
    pub forward: Vec3,
    pub right: Vec3,
    pub up: Vec3,
    /// `tan(fov_y / 2)`.
    pub tan_half_fov_y: f32,
}

impl Camera {
    pub fn new(position: Vec3, look_at: Vec3, up: Vec3, fov_y_deg: f32) -> Option<Camera> {
        // A vector whose squared length underflows or overflows (a scene at
        // 1e-30 or 1e30) is scaled to a largest component of 1 first; any
        // other is normalised as is, so ordinary scenes keep their bits.
        let direction = |v: Vec3| {
            v.try_normalize().or_else(|| {
                let scale = v.abs().max_element();
                (scale > 0.0 && scale.is_finite())
                    .then(|| (v / scale).try_normalize())
                    .flatten()
            })
        };
        let forward = direction(look_at - position)?;
        let right =
            direction(forward.cross(up)).or_else(|| direction(forward.cross(direction(up)?)))?;
        let up = right.cross(forward);
        Some(Camera {
            position,
            forward,
            right,
            up,
            tan_half_fov_y: (fov_y_deg.to_radians() * 0.5).tan(),
        })
    }

    /// Direction through film position `(fx, fy)` in pixels of a `width x height` image.
    pub fn direction(&self, fx: f32, fy: f32, width: u32, height: u32) -> Vec3 {
        let aspect = width as f32 / height as f32;
        let sx = (2.0 * fx / width as f32 - 1.0) * self.tan_half_fov_y * aspect;
        let sy = (1.0 - 2.0 * fy / height as f32) * self.tan_half_fov_y;
        (self.forward + sx * self.right + sy * self.up).normalize()
    }
}

/// One triangle in BVH order.
#[derive(Clone, Debug)]
pub struct SceneTriangle {
    pub v0: Vec3,
    pub v1: Vec3,
    pub v2: Vec3,
    /// Unit geometric normal `(v1 - v0) x (v2 - v0)`: the emitting side.
    pub normal: Vec3,
    /// Per-vertex shading normals, when the OBJ has `vn`.
    pub vertex_normals: Option<[Vec3; 3]>,
    pub material: u32,
    pub area: f32,
}

/// An emitting triangle.
#[derive(Clone, Debug)]
pub struct Light {
    /// Index in [`Scene::triangles`].
    pub triangle: u32,
    /// [W-like units] `pi * area * Le`, the power it emits.
    pub power: Color,
}

/// A ray-surface intersection.
#[derive(Clone, Copy, Debug)]
pub struct SurfaceHit {
    pub t: f32,
    pub position: Vec3,
    pub triangle: u32,
    /// Unit geometric normal as stored (not turned to the ray).
    pub geometric_normal: Vec3,
    /// Unit shading normal, on the geometric normal's side.
    pub shading_normal: Vec3,
}

/// Faces of the OBJ that are not in the scene, counted when it is loaded.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DroppedTriangles {
    /// Of zero area (in 32-bit floats).
    pub degenerate: u64,
    /// On the same three points as a triangle kept.
    pub coincident: u64,
}

impl DroppedTriangles {
    /// A line for the user, if any triangle was dropped.
    pub fn note(&self) -> Option<String> {
        (self.degenerate + self.coincident > 0).then(|| {
            format!(
                "dropped {} degenerate triangles (zero area) and {} coincident ones (on the \
                 same three points as another)",
                self.degenerate, self.coincident
            )
        })
    }
}

pub struct Scene {
    pub name: String,
    /// What the loader dropped from the OBJ.
    pub dropped_triangles: DroppedTriangles,
    /// Which builder made the BVH (PLOC but for input it would be slow on).
    pub bvh_builder: BvhBuilder,
    pub camera: Camera,
    /// The scene's `[image]` size, if it gives one.
    pub image: Option<(u32, u32)>,
    pub materials: Vec<Material>,
    /// Triangles in BVH order: a hit's index addresses this array directly.
    pub triangles: Vec<SceneTriangle>,
    pub lights: Vec<Light>,
    /// Cumulative light-selection probabilities (by luminance of power).
    light_cdf: Vec<f32>,
    pub bounds_min: Vec3,
    pub bounds_max: Vec3,
    bvh: CwBvh,
    bvh_triangles: Vec<Triangle>,
}

impl Scene {
    /// Build the BVH and the light table. `triangles` in any order.
    pub(crate) fn build(
        name: String,
        camera: Camera,
        image: Option<(u32, u32)>,
        materials: Vec<Material>,
        triangles: Vec<SceneTriangle>,
    ) -> Scene {
        let prims: Vec<Triangle> = triangles
            .iter()
            .map(|t| Triangle {
                v0: t.v0.into(),
                v1: t.v1.into(),
                v2: t.v2.into(),
            })
            .collect();
        let (bvh, builder) = bvh::build(&prims);
        let triangles: Vec<SceneTriangle> = bvh
            .primitive_indices
            .iter()
            .map(|&i| triangles[i as usize].clone())
            .collect();
        let bvh_triangles = bvh
            .primitive_indices
            .iter()
            .map(|&i| prims[i as usize])
            .collect();
        let (mut lo, mut hi) = (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN));
        for t in &triangles {
            for v in [t.v0, t.v1, t.v2] {
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
        let lights: Vec<Light> = triangles
            .iter()
            .enumerate()
            .filter_map(|(i, t)| {
                let le = materials[t.material as usize].emission;
                (luminance(le) > 0.0).then(|| Light {
                    triangle: i as u32,
                    power: le * (std::f32::consts::PI * t.area),
                })
            })
            .collect();
        let total: f32 = lights.iter().map(|l| luminance(l.power)).sum();
        let light_cdf = crate::math::running_sum(lights.iter().map(|l| luminance(l.power) / total));
        Scene {
            name,
            dropped_triangles: DroppedTriangles::default(),
            bvh_builder: builder,
            camera,
            image,
            materials,
            triangles,
            lights,
            light_cdf,
            bounds_min: lo,
            bounds_max: hi,
            bvh,
            bvh_triangles,
        }
    }

    /// Length of the bounding box's diagonal: the scale of relative parameters.
    pub fn diagonal(&self) -> f32 {
        (self.bounds_max - self.bounds_min).length()
    }

    /// Offset applied to secondary ray origins against self-intersection.
    pub fn ray_epsilon(&self) -> f32 {
        1e-5 * self.diagonal().max(1e-3)
    }

    pub fn bvh_nodes(&self) -> &[CwBvhNode] {
        &self.bvh.nodes
    }

    pub fn material_of(&self, triangle: u32) -> &Material {
        &self.materials[self.triangles[triangle as usize].material as usize]
    }

    /// Pick a light by power; returns `(light, probability)`.
    pub fn pick_light(&self, u: f32) -> (&Light, f32) {
        let i = self
            .light_cdf
            .partition_point(|&c| c <= u)
            .min(self.lights.len() - 1);
        let previous = if i == 0 { 0.0 } else { self.light_cdf[i - 1] };
        (&self.lights[i], self.light_cdf[i] - previous)
    }

    /// Sum of the lights' power.
    pub fn total_light_power(&self) -> Color {
        self.lights.iter().map(|l| l.power).sum()
    }

    #[inline]
    fn node_index(&self, node: &CwBvhNode) -> u32 {
        let base = self.bvh.nodes.as_ptr() as usize;
        ((node as *const CwBvhNode as usize - base) / std::mem::size_of::<CwBvhNode>()) as u32
    }

    /// Closest hit along `origin + t dir`, `t` in `(0, t_max)`.
    pub fn intersect<O: MemoryObserver>(
        &self,
        origin: Vec3,
        dir: Vec3,
        t_max: f32,
        observer: &mut O,
    ) -> Option<SurfaceHit> {
        let (triangle, t) = self.traverse(origin, dir, t_max, false, observer)?;
        Some(self.surface_hit(origin, dir, t, triangle))
    }

    /// True when nothing blocks `origin + t dir` for `t` in `(0, t_max)`.
    pub fn unoccluded<O: MemoryObserver>(
        &self,
        origin: Vec3,
        dir: Vec3,
        t_max: f32,
        observer: &mut O,
    ) -> bool {
        self.traverse(origin, dir, t_max, true, observer).is_none()
    }

    /// BVH traversal reporting every node and triangle read; returns the
    /// closest hit `(triangle, t)`, or with `any_hit` the first one found.
    fn traverse<O: MemoryObserver>(
        &self,
        origin: Vec3,
        dir: Vec3,
        t_max: f32,
        any_hit: bool,
        observer: &mut O,
    ) -> Option<(u32, f32)> {
        if self.bvh.nodes.is_empty() {
            return None;
        }
        let ray = Ray::new(Vec3A::from(origin), Vec3A::from(dir), 0.0, t_max);
        let mut traverse_ray = ray;
        let mut state = self.bvh.new_traversal(ray.direction);
        let mut node: &CwBvhNode;
        let mut closest = u32::MAX;
        'search: {
            traverse!(
                self.bvh,
                node,
                state,
                {
                    observer.touch(DataKind::BvhNode, self.node_index(node));
                    node.intersect_ray(&traverse_ray, state.oct_inv4)
                },
                {
                    observer.touch(DataKind::Triangle, state.primitive_id);
                    let t =
                        self.bvh_triangles[state.primitive_id as usize].intersect(&traverse_ray);
                    if t < traverse_ray.tmax && t > 0.0 {
                        closest = state.primitive_id;
                        traverse_ray.tmax = t;
                        if any_hit {
                            break 'search;
                        }
                    }
                }
            );
        }
        (closest != u32::MAX).then_some((closest, traverse_ray.tmax))
    }

    fn surface_hit(&self, origin: Vec3, dir: Vec3, t: f32, triangle: u32) -> SurfaceHit {
        let tri = &self.triangles[triangle as usize];
        let position = origin + t * dir;
        let shading_normal = match tri.vertex_normals {
            None => tri.normal,
            Some([n0, n1, n2]) => {
                // Barycentrics of the hit point from sub-triangle areas.
                let (e1, e2, p) = (tri.v1 - tri.v0, tri.v2 - tri.v0, position - tri.v0);
                let (d11, d12, d22) = (e1.dot(e1), e1.dot(e2), e2.dot(e2));
                let (dp1, dp2) = (p.dot(e1), p.dot(e2));
                let denom = d11 * d22 - d12 * d12;
                let b1 = ((d22 * dp1 - d12 * dp2) / denom).clamp(0.0, 1.0);
                let b2 = ((d11 * dp2 - d12 * dp1) / denom).clamp(0.0, 1.0);
                let n = (n0 * (1.0 - b1 - b2) + n1 * b1 + n2 * b2)
                    .try_normalize()
                    .unwrap_or(tri.normal);
                if n.dot(tri.normal) < 0.0 { -n } else { n }
            }
        };
        SurfaceHit {
            t,
            position,
            triangle,
            geometric_normal: tri.normal,
            shading_normal,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::memory::{NoObserver, TouchLog};

    #[test]
    fn closest_hit_and_occlusion_on_the_cornell_box() {
        let scene = load_embedded_cornell().unwrap();
        let cam = &scene.camera;
        // Above the tall block, to the back wall (z = 0.5592).
        let dir = (Vec3::new(0.45, 0.45, 0.5592) - cam.position).normalize();
        let mut log = TouchLog::default();
        let hit = scene
            .intersect(cam.position, dir, f32::INFINITY, &mut log)
            .unwrap();
        assert!(log.count(DataKind::BvhNode) > 0 && log.count(DataKind::Triangle) > 0);
        assert!((hit.position.z - 0.5592).abs() < 1e-3, "{:?}", hit.position);
        assert!(scene.unoccluded(cam.position, dir, hit.t * 0.99, &mut NoObserver));
        assert!(!scene.unoccluded(cam.position, dir, hit.t * 1.01, &mut NoObserver));
    }

    #[test]
    fn image_right_is_camera_right() {
        let scene = load_embedded_cornell().unwrap();
        let cam = &scene.camera;
        let left = cam.direction(0.5, 64.0, 128, 128);
        let top = cam.direction(64.0, 0.5, 128, 128);
        assert!(left.dot(cam.right) < 0.0 && top.dot(cam.up) > 0.0);
    }
}
