//! The algorithm of the chip, stage by stage, as plain functions.
//!
//! Each stage is what one unit of the chip does to one request: the ray
//! caster's eye, shadow and final-gather rays ([`eye`], [`direct`],
//! [`final_gather`]); the photon gatherer's caustic, importance and indirect
//! gathers ([`gathers`]); the controller's irradiance-cache decisions,
//! combined importance sampling and accumulation ([`irradiance_cache`],
//! [`importance`], [`accumulate`]); and the two reorderings ([`reorder`]).
//! [`functional`] runs them in order on a tile, untimed, and [`frame`] over the
//! whole image ([`sequential`] under Ward's cache); the chip model calls the same
//! functions and charges the time.

pub mod accumulate;
pub mod direct;
pub mod eye;
pub mod final_gather;
pub mod frame;
pub mod functional;
pub mod gathers;
pub mod importance;
pub mod irradiance_cache;
pub mod reorder;
pub mod sequential;
pub mod tile;

use glam::Vec3;

use crate::material::{Bsdf, scattering_normal, sides_agree};
use crate::math::Color;
use crate::memory::MemoryObserver;
use crate::rng::Rng;
use crate::scene::{Scene, SurfaceHit};

/// A surface point with its BRDF partially evaluated: position, normal and
/// viewing direction are known, so later stages need nothing else.
#[derive(Clone, Copy, Debug)]
pub struct ShadingPoint {
    pub position: Vec3,
    /// Shading normal turned to the side of `wo`.
    pub normal: Vec3,
    /// Geometric normal turned to the side of `wo` (for ray offsets).
    pub geometric_normal: Vec3,
    /// Unit direction towards the viewer (or the previous path vertex).
    pub wo: Vec3,
    pub bsdf: Bsdf,
}

impl ShadingPoint {
    /// The partially evaluated BRDF at `hit`, seen along travel direction `dir`.
    pub fn at(scene: &Scene, hit: &SurfaceHit, dir: Vec3) -> ShadingPoint {
        let wo = -dir;
        let flip = |n: Vec3| if n.dot(wo) >= 0.0 { n } else { -n };
        let geometric_normal = flip(hit.geometric_normal);
        let mut normal = flip(hit.shading_normal);
        if normal.dot(geometric_normal) <= 0.0 {
            normal = geometric_normal;
        }
        ShadingPoint {
            position: hit.position,
            normal,
            geometric_normal,
            wo,
            bsdf: scene.material_of(hit.triangle).bsdf,
        }
    }

    /// Origin for a ray leaving this point towards `dir` (offset off the surface).
    pub fn ray_origin(&self, scene: &Scene, dir: Vec3) -> Vec3 {
        let side = if dir.dot(self.geometric_normal) >= 0.0 {
            self.geometric_normal
        } else {
            -self.geometric_normal
        };
        self.position + side * scene.ray_epsilon()
    }
}

/// Where a ray ended after following mirror and glass bounces.
#[derive(Clone, Copy, Debug)]
pub struct SpecularPath {
    /// The first non-specular point, if the ray reached one.
    pub point: Option<ShadingPoint>,
    /// Product of the mirror reflectances on the way.
    pub throughput: Color,
    /// Emission of front faces met on the way, including at `point`
    /// (weighted by the throughput up to each).
    pub emitted: Color,
    /// Ray segments traced (1 + specular bounces).
    pub segments: u32,
}

/// Trace from `origin` along `dir` to the first surface that is not purely
/// specular, following at most `max_specular_depth` mirror/glass bounces
/// (glass: reflect with the Fresnel probability drawn from `rng`, else refract).
pub fn trace_through_specular<O: MemoryObserver>(
    scene: &Scene,
    mut origin: Vec3,
    mut dir: Vec3,
    max_specular_depth: u32,
    rng: &mut Rng,
    observer: &mut O,
) -> SpecularPath {
    let mut path = SpecularPath {
        point: None,
        throughput: Color::ONE,
        emitted: Color::ZERO,
        segments: 0,
    };
    for _ in 0..=max_specular_depth {
        path.segments += 1;
        let Some(hit) = scene.intersect(origin, dir, f32::INFINITY, observer) else {
            break;
        };
        if dir.dot(hit.geometric_normal) < 0.0 {
            path.emitted += path.throughput * scene.material_of(hit.triangle).emission;
        }
        let point = ShadingPoint::at(scene, &hit, dir);
        if !point.bsdf.is_delta() {
            path.point = Some(point);
            break;
        }
        let Some(s) = point.bsdf.scatter_delta(
            scattering_normal(dir, hit.geometric_normal, hit.shading_normal),
            dir,
            rng.next_f32(),
        ) else {
            break;
        };
        if !sides_agree(s.direction, hit.geometric_normal, hit.shading_normal) {
            break;
        }
        path.throughput *= s.weight;
        origin = point.ray_origin(scene, s.direction);
        dir = s.direction;
    }
    path
}
