//! Direct illumination at an eye-ray hit: shadow rays to the area lights.
//!
//! Shadow ray `j` of `N` picks a light by power with the stratified number
//! `(j + u) / N` and a uniform point on it. Mirrors and glass block shadow
//! rays: light that reaches `x` through them is a caustic, and comes from
//! the caustic map.

use crate::math::{Color, uniform_triangle};
use crate::memory::MemoryObserver;
use crate::render::ShadingPoint;
use crate::rng::Rng;
use crate::scene::Scene;

/// One shadow ray: its target and the contribution if it is unoccluded.
#[derive(Clone, Copy, Debug)]
pub struct ShadowRay {
    pub origin: glam::Vec3,
    pub direction: glam::Vec3,
    pub distance: f32,
    pub contribution: Color,
}

/// The `index`-th of `count` shadow rays from `point` (None: it cannot contribute).
pub fn shadow_ray(
    scene: &Scene,
    point: &ShadingPoint,
    index: u32,
    count: u32,
    rng: &mut Rng,
) -> Option<ShadowRay> {
    let u = (index as f32 + rng.next_f32()) / count as f32;
    let (light, probability) = scene.pick_light(u.min(0.999_999_9));
    let tri = &scene.triangles[light.triangle as usize];
    let (b1, b2) = uniform_triangle(rng.next_f32(), rng.next_f32());
    let target = tri.v0 + b1 * (tri.v1 - tri.v0) + b2 * (tri.v2 - tri.v0);
    let to_light = target - point.position;
    let distance2 = to_light.length_squared();
    let distance = distance2.sqrt();
    let wi = to_light / distance;
    let cos_light = -wi.dot(tri.normal);
    let cos_surface = wi.dot(point.normal);
    if cos_light <= 0.0 || cos_surface <= 0.0 || wi.dot(point.geometric_normal) <= 0.0 {
        return None;
    }
    let f = point.bsdf.eval(point.normal, point.wo, wi);
    let le = scene.material_of(light.triangle).emission;
    // pdf in area measure: probability / area.
    let contribution =
        f * le * (cos_surface * cos_light * tri.area / (distance2 * probability * count as f32));
    let origin = point.ray_origin(scene, wi);
    Some(ShadowRay {
        origin,
        direction: wi,
        distance: (target - origin).length() * (1.0 - 1e-4),
        contribution,
    })
}

/// Direct radiance towards `point.wo`, and the number of shadow rays traced.
pub fn direct_lighting<O: MemoryObserver>(
    scene: &Scene,
    point: &ShadingPoint,
    count: u32,
    rng: &mut Rng,
    observer: &mut O,
) -> (Color, u32) {
    let mut sum = Color::ZERO;
    let mut traced = 0;
    for j in 0..count {
        if let Some(ray) = shadow_ray(scene, point, j, count, rng) {
            traced += 1;
            if scene.unoccluded(ray.origin, ray.direction, ray.distance, observer) {
                sum += ray.contribution;
            }
        }
    }
    (sum, traced)
}
