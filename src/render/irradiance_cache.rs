//! Irradiance caching over one tile, decided before any final gather.
//!
//! Because every hit point's `Ravg` is known from the importance gather, the
//! controller can choose the record points of a tile up front. Hit points
//! are visited in scanline order; a point becomes a record unless some
//! record chosen before it has Ward's weight
//! `w = 1 / (|x - x_i| / R_i + sqrt(1 - n . n_i)) > 1/a`. A point that
//! interpolates then uses every record of the tile with `w > 1/a`, weighted
//! by `w`. Points on glossy materials always final-gather: interpolated
//! irradiance would lose their glossy indirect light.

use glam::Vec3;

/// What the cache needs to know about one hit point.
#[derive(Clone, Copy, Debug)]
pub struct CacheCandidate {
    pub position: Vec3,
    pub normal: Vec3,
    /// [scene units] `Ravg` from the importance gather.
    pub ravg: f32,
    /// Must final-gather itself (glossy material).
    pub must_record: bool,
}

/// The decision for one hit point.
#[derive(Clone, Debug, PartialEq)]
pub enum CacheDecision {
    /// Final-gathers; its irradiance serves the points that interpolate.
    Record,
    /// Interpolates from records: `(index of the record's hit point, weight)`.
    Interpolate(Vec<(u32, f32)>),
}

/// Ward's weight of record `(xi, ni, ri)` at `(x, n)`.
#[inline]
pub fn ward_weight(x: Vec3, n: Vec3, xi: Vec3, ni: Vec3, ri: f32) -> f32 {
    let d = x.distance(xi) / ri + (1.0 - n.dot(ni)).max(0.0).sqrt();
    if d <= 0.0 { f32::INFINITY } else { 1.0 / d }
}

/// The decisions of a tile's hit points, and the work that made them.
#[derive(Clone, Debug, PartialEq)]
pub struct TilePlan {
    pub decisions: Vec<CacheDecision>,
    /// Ward's weights computed (each compared with `1/a`): the controller's
    /// cost of the decision.
    pub comparisons: u64,
}

/// Decide every hit point of a tile. With `enabled == false` all are
/// records, with no comparison.
pub fn plan_tile(candidates: &[CacheCandidate], enabled: bool, tolerance: f32) -> TilePlan {
    if !enabled {
        return TilePlan {
            decisions: vec![CacheDecision::Record; candidates.len()],
            comparisons: 0,
        };
    }
    let threshold = 1.0 / tolerance;
    let mut comparisons = 0u64;
    let mut weight = |c: &CacheCandidate, r: &CacheCandidate| {
        comparisons += 1;
        ward_weight(c.position, c.normal, r.position, r.normal, r.ravg)
    };
    let mut records: Vec<u32> = Vec::new();
    for (i, c) in candidates.iter().enumerate() {
        let covered = !c.must_record
            && records
                .iter()
                .any(|&r| weight(c, &candidates[r as usize]) > threshold);
        if !covered {
            records.push(i as u32);
        }
    }
    let mut decisions = vec![CacheDecision::Record; candidates.len()];
    let mut is_record = vec![false; candidates.len()];
    for &r in &records {
        is_record[r as usize] = true;
    }
    for (i, c) in candidates.iter().enumerate() {
        if is_record[i] {
            continue;
        }
        let used: Vec<(u32, f32)> = records
            .iter()
            .map(|&r| (r, weight(c, &candidates[r as usize])))
            .filter(|&(_, w)| w > threshold)
            .map(|(r, w)| (r, w.min(1e6)))
            .collect();
        decisions[i] = CacheDecision::Interpolate(used);
    }
    TilePlan {
        decisions,
        comparisons,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ward_weight_values() {
        let n = Vec3::Z;
        assert_eq!(
            ward_weight(Vec3::new(1.0, 0.0, 0.0), n, Vec3::ZERO, n, 2.0),
            2.0
        );
        // Normals 60 degrees apart: sqrt(1 - 0.5).
        let ni = Vec3::new(3f32.sqrt() / 2.0, 0.0, 0.5);
        let w = ward_weight(Vec3::ZERO, n, Vec3::ZERO, ni, 1.0);
        assert!((w - 1.0 / 0.5f32.sqrt()).abs() < 1e-5, "{w}");
        assert_eq!(
            ward_weight(Vec3::ZERO, n, Vec3::ZERO, n, 1.0),
            f32::INFINITY
        );
    }

    fn row(n: usize, spacing: f32, ravg: f32) -> Vec<CacheCandidate> {
        (0..n)
            .map(|i| CacheCandidate {
                position: Vec3::new(i as f32 * spacing, 0.0, 0.0),
                normal: Vec3::Z,
                ravg,
                must_record: false,
            })
            .collect()
    }

    #[test]
    fn records_are_chosen_in_scanline_order() {
        // Spacing 1, R = 10, a = 0.25: a record covers points closer than 2.5.
        let TilePlan {
            decisions: plan,
            comparisons,
        } = plan_tile(&row(8, 1.0, 10.0), true, 0.25);
        // Choosing: point i is compared with the records before it until one
        // covers it (0, 1, 1, 1, 2, 2, 2, 3); then each of the five points
        // that interpolate with all three records.
        assert_eq!(comparisons, 12 + 5 * 3);
        let records: Vec<usize> = (0..8)
            .filter(|&i| plan[i] == CacheDecision::Record)
            .collect();
        assert_eq!(records, vec![0, 3, 6]);
        match &plan[4] {
            CacheDecision::Interpolate(used) => {
                assert_eq!(used.iter().map(|u| u.0).collect::<Vec<_>>(), vec![3, 6]);
                assert!((used[0].1 - 10.0).abs() < 1e-4 && (used[1].1 - 5.0).abs() < 1e-4);
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn disabled_or_glossy_points_are_records() {
        assert!(
            plan_tile(&row(5, 0.01, 10.0), false, 0.25)
                .decisions
                .iter()
                .all(|d| *d == CacheDecision::Record)
        );
        let mut glossy = row(3, 0.01, 10.0);
        glossy[1].must_record = true;
        let plan = plan_tile(&glossy, true, 0.25).decisions;
        assert_eq!(plan[1], CacheDecision::Record);
        assert!(matches!(plan[2], CacheDecision::Interpolate(_)));
    }

    #[test]
    fn a_turned_normal_needs_its_own_record() {
        let mut c = row(2, 0.0, 10.0);
        c[1].normal = Vec3::X;
        let plan = plan_tile(&c, true, 0.25).decisions;
        assert_eq!(plan, vec![CacheDecision::Record, CacheDecision::Record]);
    }
}
