//! Photon tracing from the area lights into the global and caustic maps.
//!
//! * Global map: a record at every non-specular surface a photon reaches
//!   (including the first, directly lit one), so that a gather at a
//!   final-gather point `y` estimates all the light leaving `y`.
//! * Caustic map: photons that reached a non-specular surface after one or
//!   more mirror/glass bounces only (paths `L S+ D`); the record is stored
//!   there and the path ends.
//!
//! Records are flagged by how the light reached them: straight from a light
//! (`FLAG_DIRECT`), through mirrors and glass only (`FLAG_CAUSTIC`), or after
//! a diffuse or glossy bounce (no flag).
//!
//! Russian roulette: at a diffuse or glossy surface a photon survives with
//! probability `max(Kd)` (diffuse lobe) plus `max(Ks)` (glossy lobe), at a
//! mirror with `max(Ks)`; survivors' power is divided by their survival
//! probability. Glass reflects with the Fresnel probability, else refracts.
//!
//! Each photon path draws from its own random stream keyed by its index, and
//! maps are filled in index order, so the maps do not depend on threads.

use rayon::prelude::*;

use super::kdtree::{FLAG_CAUSTIC, FLAG_DIRECT, Photon, PhotonMap};
use crate::config::PhotonConfig;
use crate::material::{Bsdf, scattering_normal, sides_agree};
use crate::math::{Color, Frame, cosine_hemisphere, uniform_triangle};
use crate::memory::NoObserver;
use crate::rng::{Domain, Rng};
use crate::scene::Scene;

/// Both maps and how they were made.
#[derive(Clone, Debug, Default)]
pub struct PhotonMaps {
    pub global: PhotonMap,
    pub caustic: PhotonMap,
    /// Photon rays traced (emission and bounces) for both maps.
    pub rays: u64,
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum MapKind {
    Global,
    Caustic,
}

/// The records one photon path leaves, and its ray count.
fn trace_path(
    scene: &Scene,
    kind: MapKind,
    index: u64,
    seed: u64,
    max_bounces: u32,
) -> (Vec<Photon>, u64) {
    let domain = match kind {
        MapKind::Global => Domain::GlobalPhoton,
        MapKind::Caustic => Domain::CausticPhoton,
    };
    let mut rng = Rng::new(seed, domain, index, 0);
    let (light, probability) = scene.pick_light(rng.next_f32());
    let tri = &scene.triangles[light.triangle as usize];
    let (b1, b2) = uniform_triangle(rng.next_f32(), rng.next_f32());
    let mut origin = tri.v0 + b1 * (tri.v1 - tri.v0) + b2 * (tri.v2 - tri.v0);
    let (u1, u2) = rng.next_2d();
    let mut dir = Frame::from_normal(tri.normal).to_world(cosine_hemisphere(u1, u2));
    origin += tri.normal * scene.ray_epsilon();
    let mut power: Color = light.power / probability;
    let mut stored = Vec::new();
    let mut rays = 0u64;
    let mut specular_bounces = 0u32;
    let mut diffuse_bounces = 0u32;
    for _ in 0..max_bounces {
        rays += 1;
        let Some(hit) = scene.intersect(origin, dir, f32::INFINITY, &mut NoObserver) else {
            break;
        };
        let bsdf = scene.material_of(hit.triangle).bsdf;
        let ng = hit.geometric_normal;
        if bsdf.is_delta() {
            let n = scattering_normal(dir, ng, hit.shading_normal);
            let Some(s) = bsdf.scatter_delta(n, dir, rng.next_f32()) else {
                break;
            };
            if let Bsdf::Mirror { ks } = bsdf {
                let survive = ks.max_element();
                if rng.next_f32() >= survive {
                    break;
                }
                power *= s.weight / survive;
            }
            if !sides_agree(s.direction, ng, hit.shading_normal) {
                break;
            }
            specular_bounces += 1;
            let side = if s.direction.dot(ng) > 0.0 { ng } else { -ng };
            origin = hit.position + side * scene.ray_epsilon();
            dir = s.direction;
            continue;
        }
        let photon = Photon {
            position: hit.position,
            power,
            incoming: -dir,
            flight: hit.t,
            flags: match (diffuse_bounces, specular_bounces) {
                (0, 0) => FLAG_DIRECT,
                (0, _) => FLAG_CAUSTIC,
                _ => 0,
            },
        };
        match kind {
            MapKind::Global => stored.push(photon),
            MapKind::Caustic => {
                if specular_bounces > 0 {
                    stored.push(photon);
                }
                break;
            }
        }
        // Russian roulette, then a new direction from the chosen lobe.
        let wo = -dir;
        let n = if hit.shading_normal.dot(wo) > 0.0 {
            hit.shading_normal
        } else {
            -hit.shading_normal
        };
        let (kd, ks, exponent) = match bsdf {
            Bsdf::Diffuse { kd } => (kd, Color::ZERO, 1.0),
            Bsdf::Glossy { kd, ks, exponent } => (kd, ks, exponent),
            _ => unreachable!("delta handled above"),
        };
        let (pd, ps) = (kd.max_element(), ks.max_element());
        let norm = (pd + ps).max(1.0);
        let (pd, ps) = (pd / norm, ps / norm);
        let u = rng.next_f32();
        let (u1, u2) = rng.next_2d();
        let (new_dir, weight) = if u < pd {
            let d = Frame::from_normal(n).to_world(cosine_hemisphere(u1, u2));
            (d, kd / pd)
        } else if u < pd + ps {
            let glossy = Bsdf::Glossy {
                kd: Color::ZERO,
                ks,
                exponent,
            };
            match glossy.sample(n, wo, 1.0, u1, u2) {
                Some(s) => (s.wi, s.f * s.wi.dot(n) / (s.pdf * ps)),
                None => break,
            }
        } else {
            break;
        };
        if new_dir.dot(n) <= 0.0 || new_dir.dot(ng) * wo.dot(ng) <= 0.0 {
            break; // below the shading or the geometric surface
        }
        power *= weight;
        diffuse_bounces += 1;
        let side = if new_dir.dot(ng) > 0.0 { ng } else { -ng };
        origin = hit.position + side * scene.ray_epsilon();
        dir = new_dir;
    }
    (stored, rays)
}

/// Emit photon paths in index order until `target` records are stored or
/// `cap` paths were emitted; returns the map and the rays traced.
fn fill_map(
    scene: &Scene,
    kind: MapKind,
    target: u32,
    cap: u64,
    seed: u64,
    max_bounces: u32,
) -> (PhotonMap, u64) {
    const BATCH: u64 = 8192;
    let mut photons: Vec<Photon> = Vec::with_capacity(target as usize + 64);
    let mut emitted = 0u64;
    let mut rays = 0u64;
    'fill: while (photons.len() as u64) < target as u64 && emitted < cap {
        let start = emitted;
        let end = (start + BATCH).min(cap);
        let batch: Vec<(Vec<Photon>, u64)> = (start..end)
            .into_par_iter()
            .map(|i| trace_path(scene, kind, i, seed, max_bounces))
            .collect();
        for (records, path_rays) in batch {
            emitted += 1;
            rays += path_rays;
            photons.extend(records);
            if photons.len() as u64 >= target as u64 {
                break 'fill;
            }
        }
    }
    (PhotonMap::build(photons, emitted), rays)
}

/// Trace both maps. The caustic map stays empty in scenes without mirrors or glass.
pub fn trace_photon_maps(scene: &Scene, config: &PhotonConfig, seed: u64) -> PhotonMaps {
    let factor = config.max_emitted_factor as u64;
    let (global, global_rays) = fill_map(
        scene,
        MapKind::Global,
        config.global,
        config.global as u64 * factor,
        seed,
        config.max_bounces,
    );
    let has_specular = scene.materials.iter().any(|m| m.bsdf.is_delta());
    let (caustic, caustic_rays) = if has_specular && config.caustic > 0 {
        fill_map(
            scene,
            MapKind::Caustic,
            config.caustic,
            config.caustic as u64 * factor,
            seed,
            config.max_bounces,
        )
    } else {
        (PhotonMap::default(), 0)
    };
    PhotonMaps {
        global,
        caustic,
        rays: global_rays + caustic_rays,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::photon::kdtree::{FLAG_CAUSTIC, FLAG_DIRECT, decode_rgbe};
    use crate::scene::load_embedded_cornell;

    fn config(global: u32, caustic: u32) -> PhotonConfig {
        PhotonConfig {
            global,
            caustic,
            ..PhotonConfig::default()
        }
    }

    #[test]
    fn maps_reach_their_targets_and_flag_how_light_arrived() {
        let scene = load_embedded_cornell().unwrap();
        let maps = trace_photon_maps(&scene, &config(5000, 1000), 1);
        let n = maps.global.len();
        assert!((5000..5000 + 16).contains(&n), "{n} records");
        assert!(
            maps.caustic.is_empty(),
            "no mirrors or glass in the Cornell box"
        );
        let count = |flag| {
            maps.global
                .records
                .iter()
                .filter(|r| r.flags == flag)
                .count()
        };
        // At most one direct record per path (some leave through the open front).
        assert!(count(FLAG_DIRECT) as u64 <= maps.global.emitted);
        assert!(count(FLAG_DIRECT) as u64 > maps.global.emitted / 2);
        assert!(count(0) > 0);
        assert_eq!(count(FLAG_CAUSTIC), 0);
    }

    /// In a closed box every path's first hit stores a direct record, so the
    /// direct records carry exactly the lights' power.
    #[test]
    fn direct_records_carry_the_light_power() {
        let dir = std::env::temp_dir().join(format!("pmsim-closed-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut obj = String::from("mtllib box.mtl\nusemtl wall\n");
        for z in [-1, 1] {
            for y in [-1, 1] {
                for x in [-1, 1] {
                    obj += &format!("v {x} {y} {z}\n");
                }
            }
        }
        obj += "f 1 2 4 3\nf 5 7 8 6\nf 1 5 6 2\nf 3 4 8 7\nf 2 6 8 4\nusemtl light\nf 1 3 7 5\n";
        std::fs::write(dir.join("box.obj"), obj).unwrap();
        std::fs::write(
            dir.join("box.mtl"),
            "newmtl wall\nKd 0.5 0.5 0.5\nnewmtl light\nKd 0.5 0.5 0.5\nKe 2 1 1\n",
        )
        .unwrap();
        std::fs::write(
            dir.join("scene.toml"),
            "obj = \"box.obj\"\n[camera]\nposition = [0.0, 0.0, 0.0]\nlook_at = [0.0, 0.0, -1.0]\nup = [0.0, 1.0, 0.0]\nfov_y_deg = 60.0\n",
        )
        .unwrap();
        let scene = crate::scene::load(&dir.join("scene.toml")).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
        let maps = trace_photon_maps(&scene, &config(20_000, 0), 1);
        let direct: Vec<_> = maps
            .global
            .records
            .iter()
            .filter(|r| r.flags == FLAG_DIRECT)
            .collect();
        assert_eq!(direct.len() as u64, maps.global.emitted);
        let power: crate::math::Color = direct.iter().map(|r| decode_rgbe(r.power_rgbe)).sum();
        let expected = scene.total_light_power(); // pi * area * Le = pi * 4 * (2, 1, 1)
        assert!(
            (expected - crate::math::Color::new(8.0, 4.0, 4.0) * std::f32::consts::PI).length()
                < 1e-3
        );
        let error = (power - expected).abs() / expected;
        assert!(error.max_element() < 0.01, "{power} vs {expected}");
    }

    #[test]
    fn caustic_map_holds_only_specular_paths() {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/caustics/scene.toml");
        let scene = crate::scene::load(&path).unwrap();
        let maps = trace_photon_maps(&scene, &config(5000, 2000), 1);
        assert!(maps.caustic.len() >= 2000);
        assert!(maps.caustic.records.iter().all(|r| r.flags == FLAG_CAUSTIC));
        assert!(maps.global.records.iter().any(|r| r.flags == FLAG_CAUSTIC));
        assert!(
            maps.caustic.emitted > maps.caustic.len() as u64,
            "most paths miss the specular objects"
        );
    }

    #[test]
    fn maps_do_not_depend_on_threads() {
        let scene = load_embedded_cornell().unwrap();
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let a = one.install(|| trace_photon_maps(&scene, &config(20_000, 0), 3));
        let b = trace_photon_maps(&scene, &config(20_000, 0), 3);
        assert_eq!(a.global.nodes, b.global.nodes);
        assert_eq!(a.global.records, b.global.records);
        assert_eq!(a.global.emitted, b.global.emitted);
    }
}
