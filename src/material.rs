//! Surface scattering: the four material kinds of the scene format.
//!
//! Directions point away from the surface. `n` is the shading normal turned
//! to the side of `wo` (diffuse and glossy surfaces are two-sided).

use std::f32::consts::{FRAC_1_PI, PI};

use glam::Vec3;

use crate::math::{Color, Frame, cosine_hemisphere, fresnel_dielectric, luminance, reflect};

/// The scattering part of a material.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Bsdf {
    /// Lambertian, two-sided: `f = kd / pi`.
    Diffuse { kd: Color },
    /// Perfect mirror of reflectance `ks` (MTL `illum 3`).
    Mirror { ks: Color },
    /// Smooth dielectric of index `ior` against vacuum (MTL `illum 7`).
    Glass { ior: f32 },
    /// Diffuse plus an energy-conserving modified Phong lobe
    /// `ks (n+2)/(2 pi) cos^n(alpha)` (Lafortune and Willems 1994; MTL `illum 2`).
    Glossy { kd: Color, ks: Color, exponent: f32 },
}

/// A material: its scattering and its emitted radiance (front face only).
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    pub name: String,
    pub bsdf: Bsdf,
    pub emission: Color,
}

/// A sampled continuation of a path through a delta (specular) surface.
#[derive(Clone, Copy, Debug)]
pub struct DeltaScatter {
    pub direction: Vec3,
    /// Path throughput factor (the choice between reflection and refraction
    /// is made with the Fresnel probability, so glass contributes 1).
    pub weight: Color,
}

/// With interpolated shading normals a scattered direction can fall on the
/// other side of the true (geometric) surface than the shading normal says:
/// a reflection that would go into the surface or a refraction that would
/// stay outside. Such a path is ended (a small, documented energy loss at
/// silhouettes of smooth-shaded meshes) rather than leaked through the surface.
#[inline]
pub fn sides_agree(direction: Vec3, geometric_normal: Vec3, shading_normal: Vec3) -> bool {
    (direction.dot(geometric_normal) > 0.0) == (direction.dot(shading_normal) > 0.0)
}

/// The normal to scatter a ray of travel direction `d` about at a delta
/// surface: the shading normal, unless `d` arrives between the shading and
/// the geometric surface (possible near silhouettes), where only the
/// geometric normal tells the sides apart correctly.
#[inline]
pub fn scattering_normal(d: Vec3, geometric_normal: Vec3, shading_normal: Vec3) -> Vec3 {
    if sides_agree(d, geometric_normal, shading_normal) {
        shading_normal
    } else {
        geometric_normal
    }
}

/// A sampled non-delta direction.
#[derive(Clone, Copy, Debug)]
pub struct BsdfSample {
    pub wi: Vec3,
    /// [1/sr] Solid-angle pdf of `wi`.
    pub pdf: f32,
    pub f: Color,
}

impl Bsdf {
    /// Mirror and glass: paths continue through them; no photons are stored there.
    pub fn is_delta(&self) -> bool {
        matches!(self, Bsdf::Mirror { .. } | Bsdf::Glass { .. })
    }

    /// Has a glossy lobe (irradiance interpolation would lose it).
    pub fn is_glossy(&self) -> bool {
        matches!(self, Bsdf::Glossy { ks, .. } if luminance(*ks) > 0.0)
    }

    /// Diffuse albedo (zero for delta materials).
    pub fn diffuse_albedo(&self) -> Color {
        match *self {
            Bsdf::Diffuse { kd } | Bsdf::Glossy { kd, .. } => kd,
            _ => Color::ZERO,
        }
    }

    /// BRDF value for non-delta materials.
    #[inline]
    pub fn eval(&self, n: Vec3, wo: Vec3, wi: Vec3) -> Color {
        if wi.dot(n) <= 0.0 || wo.dot(n) <= 0.0 {
            return Color::ZERO;
        }
        match *self {
            Bsdf::Diffuse { kd } => kd * FRAC_1_PI,
            Bsdf::Glossy { kd, ks, exponent } => {
                let cos_alpha = reflect(wo, n).dot(wi).max(0.0);
                kd * FRAC_1_PI + ks * ((exponent + 2.0) / (2.0 * PI) * cos_alpha.powf(exponent))
            }
            Bsdf::Mirror { .. } | Bsdf::Glass { .. } => Color::ZERO,
        }
    }

    /// Probability of choosing the diffuse lobe when sampling a glossy BRDF.
    fn diffuse_lobe_probability(kd: Color, ks: Color) -> f32 {
        let (d, s) = (luminance(kd), luminance(ks));
        if d + s <= 0.0 { 1.0 } else { d / (d + s) }
    }

    /// [1/sr] pdf of [`Bsdf::sample`] choosing `wi`.
    #[inline]
    pub fn pdf(&self, n: Vec3, wo: Vec3, wi: Vec3) -> f32 {
        let cos_i = wi.dot(n);
        if cos_i <= 0.0 {
            return 0.0;
        }
        match *self {
            Bsdf::Diffuse { .. } => cos_i * FRAC_1_PI,
            Bsdf::Glossy { kd, ks, exponent } => {
                let pd = Self::diffuse_lobe_probability(kd, ks);
                let cos_alpha = reflect(wo, n).dot(wi).max(0.0);
                pd * cos_i * FRAC_1_PI
                    + (1.0 - pd) * (exponent + 1.0) / (2.0 * PI) * cos_alpha.powf(exponent)
            }
            Bsdf::Mirror { .. } | Bsdf::Glass { .. } => 0.0,
        }
    }

    /// Sample a direction from the BRDF (cosine lobe, and the Phong lobe for glossy).
    pub fn sample(&self, n: Vec3, wo: Vec3, u_lobe: f32, u1: f32, u2: f32) -> Option<BsdfSample> {
        let wi = match *self {
            Bsdf::Diffuse { .. } => Frame::from_normal(n).to_world(cosine_hemisphere(u1, u2)),
            Bsdf::Glossy { kd, ks, exponent } => {
                if u_lobe < Self::diffuse_lobe_probability(kd, ks) {
                    Frame::from_normal(n).to_world(cosine_hemisphere(u1, u2))
                } else {
                    let r = reflect(wo, n);
                    let cos_alpha = u1.powf(1.0 / (exponent + 1.0));
                    let sin_alpha = (1.0 - cos_alpha * cos_alpha).max(0.0).sqrt();
                    let phi = 2.0 * PI * u2;
                    Frame::from_normal(r).to_world(Vec3::new(
                        sin_alpha * phi.cos(),
                        sin_alpha * phi.sin(),
                        cos_alpha,
                    ))
                }
            }
            Bsdf::Mirror { .. } | Bsdf::Glass { .. } => return None,
        };
        let pdf = self.pdf(n, wo, wi);
        if pdf <= 0.0 {
            return None;
        }
        Some(BsdfSample {
            wi,
            pdf,
            f: self.eval(n, wo, wi),
        })
    }

    /// Continue a path of travel direction `d` through a delta surface with
    /// (unoriented) normal `n`; `u` picks reflection or refraction.
    pub fn scatter_delta(&self, n: Vec3, d: Vec3, u: f32) -> Option<DeltaScatter> {
        match *self {
            Bsdf::Mirror { ks } => {
                let n = if d.dot(n) < 0.0 { n } else { -n };
                Some(DeltaScatter {
                    direction: reflect(-d, n),
                    weight: ks,
                })
            }
            Bsdf::Glass { ior } => {
                let entering = d.dot(n) < 0.0;
                let (n, eta) = if entering { (n, 1.0 / ior) } else { (-n, ior) };
                let cos_i = -d.dot(n);
                let (fresnel, cos_t) = fresnel_dielectric(cos_i, eta);
                let direction = if u < fresnel {
                    reflect(-d, n)
                } else {
                    (eta * d + (eta * cos_i - cos_t) * n).normalize()
                };
                Some(DeltaScatter {
                    direction,
                    weight: Color::ONE,
                })
            }
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{Domain, Rng};

    /// Monte Carlo estimate of the directional albedo: `E[f cos / pdf]`.
    fn albedo(bsdf: &Bsdf, wo: Vec3) -> Color {
        let mut rng = Rng::new(3, Domain::Eye, 0, 0);
        let n = 200_000;
        let mut sum = Color::ZERO;
        for _ in 0..n {
            if let Some(s) =
                bsdf.sample(Vec3::Z, wo, rng.next_f32(), rng.next_f32(), rng.next_f32())
            {
                sum += s.f * s.wi.z / s.pdf;
            }
        }
        sum / n as f32
    }

    #[test]
    fn diffuse_albedo_is_kd() {
        let a = albedo(
            &Bsdf::Diffuse {
                kd: Color::splat(0.5),
            },
            Vec3::Z,
        );
        assert!((a.x - 0.5).abs() < 1e-3, "{a}");
    }

    #[test]
    fn glossy_conserves_energy_and_matches_its_pdf() {
        let bsdf = Bsdf::Glossy {
            kd: Color::splat(0.3),
            ks: Color::splat(0.6),
            exponent: 40.0,
        };
        let a = albedo(&bsdf, Vec3::Z);
        // At normal incidence the Phong lobe loses only the part below the horizon.
        assert!(a.x <= 0.9 + 1e-2 && a.x > 0.85, "{a}");
    }

    #[test]
    fn glass_refracts_by_snell() {
        let glass = Bsdf::Glass { ior: 1.5 };
        let d = Vec3::new(0.6, 0.0, -0.8);
        let s = glass.scatter_delta(Vec3::Z, d, 0.99).unwrap();
        let sin_t = s.direction.x;
        assert!((sin_t - 0.6 / 1.5).abs() < 1e-5, "{sin_t}");
        let back = glass.scatter_delta(Vec3::Z, -s.direction, 0.99).unwrap();
        assert!((back.direction + d).length() < 1e-5);
    }
}
