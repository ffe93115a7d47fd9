//! The photon gatherer's three kinds of request.
//!
//! * caustic gather at `x`: radiance from the caustic map with Jensen's cone
//!   filter `w = 1 - d / (k r)`, normalised by `1 - 2 / (3k)`;
//! * importance gather at `x` (the special indirect gather): `Ravg` and the
//!   energy table, from the global map;
//! * indirect gather at `y_i`: radiance from the global map with a box filter.
//!
//! Only photons arriving on the side of the normal count (`incoming . n > 0`).

use std::f32::consts::PI;

use crate::math::{Color, luminance};
use crate::memory::MemoryObserver;
use crate::photon::{KnnScratch, PhotonMap};
use crate::render::ShadingPoint;
use crate::render::importance::EnergyTable;

/// Radiance from the caustic map towards `point.wo`.
pub fn caustic_radiance<O: MemoryObserver>(
    map: &PhotonMap,
    point: &ShadingPoint,
    k: usize,
    max_radius: f32,
    cone_k: f32,
    scratch: &mut KnnScratch,
    observer: &mut O,
) -> Color {
    if map.is_empty() {
        return Color::ZERO;
    }
    let found = map.gather(point.position, k, max_radius, scratch, observer);
    if found.photons.is_empty() {
        return Color::ZERO;
    }
    let r = found.radius2.sqrt();
    let mut sum = Color::ZERO;
    for p in &found.photons {
        if p.incoming.dot(point.normal) <= 0.0 {
            continue;
        }
        let weight = 1.0 - p.distance2.sqrt() / (cone_k * r);
        sum += point.bsdf.eval(point.normal, point.wo, p.incoming) * p.power * weight;
    }
    sum / ((1.0 - 2.0 / (3.0 * cone_k)) * PI * found.radius2)
}

/// Radiance from the global map towards `point.wo` (the gather at `y_i`).
pub fn indirect_radiance<O: MemoryObserver>(
    map: &PhotonMap,
    point: &ShadingPoint,
    k: usize,
    max_radius: f32,
    scratch: &mut KnnScratch,
    observer: &mut O,
) -> Color {
    if map.is_empty() {
        return Color::ZERO;
    }
    let found = map.gather(point.position, k, max_radius, scratch, observer);
    let mut sum = Color::ZERO;
    for p in &found.photons {
        if p.incoming.dot(point.normal) > 0.0 {
            sum += point.bsdf.eval(point.normal, point.wo, p.incoming) * p.power;
        }
    }
    sum / (PI * found.radius2)
}

/// Fewest indirect photons from which `Ravg` is taken (else all photons are used).
pub const MIN_INDIRECT_PHOTONS: u32 = 4;

/// Result of the special indirect gather at `x`.
#[derive(Clone, Debug)]
pub struct ImportanceGather {
    /// [scene units] Harmonic mean of the last-flight lengths of the gathered
    /// indirect photons (of all of them if fewer than [`MIN_INDIRECT_PHOTONS`]
    /// are indirect), clamped to the configured range: Ward's `R_i` without rays.
    pub ravg: f32,
    /// Photon energy by incoming direction in `x`'s local frame.
    pub table: EnergyTable,
}

/// The special gather at `x`: `Ravg` and the energy table, both from the
/// indirect photons (no [`crate::photon::kdtree::FLAG_DIRECT`] or
/// [`crate::photon::kdtree::FLAG_CAUSTIC`] flag) among the k nearest.
#[allow(clippy::too_many_arguments)]
pub fn importance_gather<O: MemoryObserver>(
    map: &PhotonMap,
    point: &ShadingPoint,
    k: usize,
    max_radius: f32,
    ravg_range: (f32, f32),
    table_size: (u32, u32),
    scratch: &mut KnnScratch,
    observer: &mut O,
) -> ImportanceGather {
    let mut table = EnergyTable::new(table_size.0, table_size.1, point.normal);
    // Harmonic-mean sums over the indirect photons, and over all photons as
    // the fallback where too few indirect ones are near (e.g. a scene lit
    // only directly, or `photons.max_bounces = 1`).
    let (mut indirect_sum, mut indirect_count) = (0.0f32, 0u32);
    let (mut all_sum, mut all_count) = (0.0f32, 0u32);
    if !map.is_empty() {
        let found = map.gather(point.position, k, max_radius, scratch, observer);
        for p in &found.photons {
            if p.incoming.dot(point.normal) <= 0.0 || p.flight <= 0.0 {
                continue;
            }
            all_sum += 1.0 / p.flight;
            all_count += 1;
            // Direct light and caustics at `x` come from shadow rays and the
            // caustic map: only light that has bounced diffusely is what the
            // final gathers integrate, and what guides them.
            if p.flags == 0 {
                table.add(p.incoming, luminance(p.power));
                indirect_sum += 1.0 / p.flight;
                indirect_count += 1;
            }
        }
    }
    let ravg = if indirect_count >= MIN_INDIRECT_PHOTONS {
        indirect_count as f32 / indirect_sum
    } else if all_count > 0 {
        all_count as f32 / all_sum
    } else {
        ravg_range.0
    };
    ImportanceGather {
        ravg: ravg.clamp(ravg_range.0, ravg_range.1),
        table,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    fn photon_at(
        position: Vec3,
        incoming: Vec3,
        power: Color,
        flight: f32,
    ) -> crate::photon::Photon {
        crate::photon::Photon {
            position,
            power,
            incoming,
            flight,
            flags: 0,
        }
    }
    use crate::material::Bsdf;
    use crate::memory::NoObserver;
    use crate::rng::{Domain, Rng};

    fn plane_point(kd: f32) -> ShadingPoint {
        ShadingPoint {
            position: Vec3::new(0.5, 0.5, 0.0),
            normal: Vec3::Z,
            geometric_normal: Vec3::Z,
            wo: Vec3::Z,
            bsdf: Bsdf::Diffuse {
                kd: Color::splat(kd),
            },
        }
    }

    /// Photons of total power `phi` spread uniformly over the unit square:
    /// irradiance `E = phi`, so a diffuse surface reflects `kd * phi / pi`.
    fn uniform_map(n: u32, phi: f32) -> PhotonMap {
        let mut rng = Rng::new(5, Domain::GlobalPhoton, 0, 0);
        let photons = (0..n)
            .map(|_| {
                photon_at(
                    Vec3::new(rng.next_f32(), rng.next_f32(), 0.0),
                    Vec3::Z,
                    Color::splat(phi),
                    2.0,
                )
            })
            .collect();
        PhotonMap::build(photons, n as u64)
    }

    #[test]
    fn radiance_estimate_of_uniform_irradiance() {
        let map = uniform_map(200_000, 1.0);
        let l = indirect_radiance(
            &map,
            &plane_point(0.5),
            400,
            1.0,
            &mut KnnScratch::default(),
            &mut NoObserver,
        );
        let expected = 0.5 / PI;
        assert!(
            (l.x - expected).abs() / expected < 0.05,
            "{l} vs {expected}"
        );
    }

    #[test]
    fn cone_filter_estimate_is_normalised() {
        let map = uniform_map(200_000, 1.0);
        let l = caustic_radiance(
            &map,
            &plane_point(0.5),
            400,
            1.0,
            1.1,
            &mut KnnScratch::default(),
            &mut NoObserver,
        );
        let expected = 0.5 / PI;
        assert!(
            (l.x - expected).abs() / expected < 0.06,
            "{l} vs {expected}"
        );
    }

    #[test]
    fn back_facing_photons_do_not_count() {
        let photons = (0..100)
            .map(|i| {
                photon_at(
                    Vec3::new(0.5 + i as f32 * 1e-3, 0.5, 0.0),
                    -Vec3::Z,
                    Color::ONE,
                    1.0,
                )
            })
            .collect();
        let map = PhotonMap::build(photons, 1);
        let l = indirect_radiance(
            &map,
            &plane_point(0.5),
            10,
            1.0,
            &mut KnnScratch::default(),
            &mut NoObserver,
        );
        assert_eq!(l, Color::ZERO);
    }

    #[test]
    fn ravg_is_the_harmonic_mean_of_flight_lengths() {
        let photons = [1.0f32, 2.0, 4.0]
            .iter()
            .enumerate()
            .map(|(i, &len)| {
                photon_at(
                    Vec3::new(0.5 + 0.01 * i as f32, 0.5, 0.0),
                    Vec3::Z,
                    Color::ONE,
                    len,
                )
            })
            .collect();
        let map = PhotonMap::build(photons, 1);
        let g = importance_gather(
            &map,
            &plane_point(0.5),
            8,
            1.0,
            (0.01, 100.0),
            (4, 8),
            &mut KnnScratch::default(),
            &mut NoObserver,
        );
        let expected = 3.0 / (1.0 + 0.5 + 0.25);
        assert!((g.ravg - expected).abs() < 1e-5, "{}", g.ravg);
        assert_eq!(g.table.cells().iter().filter(|&&c| c > 0.0).count(), 1);
    }
}
