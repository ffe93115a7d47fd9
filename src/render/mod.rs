//! The algorithm of the chip, stage by stage, as plain functions.
//!
//! Each stage is what one unit of the chip does to one request: the ray
//! caster's eye, shadow and final-gather rays ([`eye`], [`direct`],
//! [`final_gather`]); the photon gatherer's caustic, importance and indirect
//! gathers ([`gathers`]); the controller's irradiance-cache decisions,
//! combined importance sampling and accumulation ([`irradiance_cache`],
//! [`importance`], [`accumulate`]); and the two reorderings ([`reorder`]).
//! [`functional`] runs them in order, untimed; the chip model calls the same
//! functions and charges the time.

pub mod accumulate;
pub mod direct;
pub mod eye;
pub mod final_gather;
pub mod functional;
pub mod gathers;
pub mod importance;
pub mod irradiance_cache;
pub mod reorder;

use glam::Vec3;

use crate::material::Bsdf;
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
