//! The energy table and combined importance sampling of final-gather directions.
//!
//! The table divides `x`'s hemisphere into `theta x phi` cells uniform in
//! `cos theta` and in `phi`, so every cell has the same solid angle
//! `2 pi / (theta phi)`. A cell holds the luminance of the photon power that
//! arrived through it. As a pdf, every cell gets a floor of `floor x` the
//! mean cell energy (Jensen 1995 floors empty cells so that no direction
//! with light goes unsampled), and directions are uniform inside a cell.

use std::f32::consts::PI;

use glam::Vec3;

use crate::config::{Binning, ImportanceConfig, Sampling};
use crate::math::{Color, Frame, luminance};
use crate::render::ShadingPoint;
use crate::render::reorder::direction_bin;
use crate::rng::Rng;

/// Photon energy by incoming direction at one point.
#[derive(Clone, Debug, PartialEq)]
pub struct EnergyTable {
    grid: CellGrid,
    cells: Vec<f32>,
}

/// The table's cells in the frame of the point's normal: `theta x phi`
/// cells uniform in `cos theta` and in `phi`.
#[derive(Clone, Copy, Debug, PartialEq)]
struct CellGrid {
    theta: u32,
    phi: u32,
    frame_normal: Vec3,
}

impl EnergyTable {
    pub fn new(theta: u32, phi: u32, normal: Vec3) -> Self {
        EnergyTable {
            grid: CellGrid {
                theta,
                phi,
                frame_normal: normal,
            },
            cells: vec![0.0; theta as usize * phi as usize],
        }
    }

    pub fn cells(&self) -> &[f32] {
        &self.cells
    }

    /// [bytes] Size of the table in a packet (one f32 a cell).
    pub fn bytes(&self) -> usize {
        self.cells.len() * 4
    }

    fn frame(&self) -> Frame {
        Frame::from_normal(self.grid.frame_normal)
    }

    /// Add `energy` arriving from world direction `incoming` (upper hemisphere only).
    pub fn add(&mut self, incoming: Vec3, energy: f32) {
        let local = self.frame().to_local(incoming);
        if local.z > 0.0 {
            let c = self.grid.cell_of_local(local);
            self.cells[c] += energy;
        }
    }

    /// Cell probabilities with the floor applied.
    pub fn cell_pdf(&self, floor: f32) -> Vec<f32> {
        let n = self.cells.len() as f32;
        let total: f32 = self.cells.iter().sum();
        if total.is_nan() || total <= 0.0 {
            return vec![1.0 / n; self.cells.len()];
        }
        let f = floor * total / n;
        let norm = total + f * n;
        self.cells.iter().map(|&c| (c + f) / norm).collect()
    }

    fn centre_direction(&self, c: usize) -> Vec3 {
        self.grid.centre_direction(&self.frame(), c)
    }
}

impl CellGrid {
    /// The cell of a local direction with `z > 0`.
    fn cell_of_local(&self, d: Vec3) -> usize {
        let t = ((1.0 - d.z) * self.theta as f32).clamp(0.0, self.theta as f32 - 1.0) as u32;
        let phi = d.y.atan2(d.x).rem_euclid(2.0 * PI);
        let p = (phi / (2.0 * PI) * self.phi as f32).clamp(0.0, self.phi as f32 - 1.0) as u32;
        (t * self.phi + p) as usize
    }

    /// [sr] Solid angle of one cell.
    fn cell_solid_angle(&self) -> f32 {
        2.0 * PI / (self.theta * self.phi) as f32
    }

    /// World direction of the centre of cell `c` in `frame`.
    fn centre_direction(&self, frame: &Frame, c: usize) -> Vec3 {
        frame.to_world(self.direction_in_cell(c, 0.5, 0.5))
    }

    /// Local direction uniformly inside cell `c`.
    fn direction_in_cell(&self, c: usize, u1: f32, u2: f32) -> Vec3 {
        let (t, p) = (c as u32 / self.phi, c as u32 % self.phi);
        let z = 1.0 - (t as f32 + u1) / self.theta as f32;
        let phi = (p as f32 + u2) / self.phi as f32 * 2.0 * PI;
        let r = (1.0 - z * z).max(0.0).sqrt();
        Vec3::new(r * phi.cos(), r * phi.sin(), z.max(1e-6))
    }
}

/// A discrete distribution with its cdf.
#[derive(Clone, Debug)]
pub struct Distribution {
    pub pdf: Vec<f32>,
    cdf: Vec<f32>,
}

impl Distribution {
    /// From non-negative weights with a positive sum.
    pub fn new(weights: &[f32]) -> Distribution {
        let total: f32 = weights.iter().sum();
        let pdf: Vec<f32> = weights.iter().map(|w| w / total).collect();
        let cdf = crate::math::running_sum(pdf.iter().copied());
        Distribution { pdf, cdf }
    }

    /// The bin of uniform number `u` (cells of probability 0 are never chosen).
    pub fn sample(&self, u: f32) -> usize {
        let u = u * self.cdf[self.cdf.len() - 1];
        let i = self.cdf.partition_point(|&c| c <= u);
        let mut i = i.min(self.pdf.len() - 1);
        while self.pdf[i] <= 0.0 && i > 0 {
            i -= 1;
        }
        i
    }
}

/// How many of a point's `count` final-gather samples (the first ones)
/// [`DirectionSampler`] draws from the BRDF; the others come from a cell
/// distribution's cdf.
pub fn brdf_sample_count(sampling: Sampling, config: &ImportanceConfig, count: u32) -> u32 {
    match sampling {
        Sampling::Brdf => count,
        Sampling::Photon | Sampling::CisProduct => 0,
        Sampling::CisMixture => (config.brdf_fraction * count as f32).round() as u32,
    }
}

/// Cell distributions a record's directions need: none for `brdf` (no
/// direction comes from a cdf, so the hardware builds none, though
/// [`DirectionSampler`] does), the photon distribution, and for
/// `cis-product` the product distribution too.
pub fn distributions_built(sampling: Sampling) -> u32 {
    match sampling {
        Sampling::Brdf => 0,
        Sampling::Photon | Sampling::CisMixture => 1,
        Sampling::CisProduct => 2,
    }
}

/// Passes over a record's cells its pdf build makes: one per cell
/// distribution built; bin first (`reorder.binning = bin-first`) also one
/// to tabulate the BRDF when directions come from it and one to label the
/// cells with their bins and order them ([`BinFirstCells`]).
pub fn cell_passes(sampling: Sampling, binning: Binning) -> u32 {
    let built = distributions_built(sampling);
    match binning {
        Binning::Regenerate | Binning::Sort => built,
        Binning::BinFirst => {
            let brdf = matches!(sampling, Sampling::Brdf | Sampling::CisMixture) as u32;
            built + brdf + 1
        }
    }
}

/// Steps of a binary search of a cdf over `cells` cells: `ceil(log2 cells)`.
pub fn cdf_search_steps(cells: u32) -> u32 {
    if cells <= 1 {
        0
    } else {
        32 - (cells - 1).leading_zeros()
    }
}

/// One final-gather direction and its weights.
#[derive(Clone, Copy, Debug)]
pub struct GatherDirection {
    /// Index of this sample among the point's `N_FG` (fixes accumulation order).
    pub sample: u32,
    pub direction: Vec3,
    /// `f cos / (pdf N_FG)`: multiplies the radiance found along the ray.
    pub weight: Color,
    /// `cos / (pdf N_FG)`: the same for irradiance (for interpolating pixels).
    pub irradiance_weight: f32,
}

/// The sampling densities of one point: the BRDF and the table-derived
/// ones. It owns what it needs (the point, the cells' geometry and the
/// distributions built from the table), so the controller can keep it
/// and draw the point's directions again.
#[derive(Clone, Debug)]
pub struct DirectionSampler {
    point: ShadingPoint,
    grid: CellGrid,
    frame: Frame,
    sampling: Sampling,
    /// Table (photon) distribution over cells.
    photon: Distribution,
    /// Product distribution over cells (`cis-product` only).
    product: Option<Distribution>,
    brdf_samples: u32,
    count: u32,
}

impl DirectionSampler {
    pub fn new(
        point: &ShadingPoint,
        table: &EnergyTable,
        sampling: Sampling,
        config: &ImportanceConfig,
        count: u32,
    ) -> Self {
        let photon = Distribution::new(&table.cell_pdf(config.floor));
        let product = (sampling == Sampling::CisProduct).then(|| {
            let brdf: Vec<f32> = (0..table.cells.len())
                .map(|c| {
                    let d = table.centre_direction(c);
                    luminance(point.bsdf.eval(point.normal, point.wo, d))
                        * d.dot(point.normal).max(0.0)
                })
                .collect();
            let mean = brdf.iter().sum::<f32>() / brdf.len() as f32;
            // A small share of the mean keeps cells whose centre misses a
            // narrow lobe samplable.
            let weights: Vec<f32> = photon
                .pdf
                .iter()
                .zip(&brdf)
                .map(|(p, b)| p * (b + 0.05 * mean + 1e-12))
                .collect();
            Distribution::new(&weights)
        });
        let brdf_samples = brdf_sample_count(sampling, config, count);
        DirectionSampler {
            point: *point,
            grid: table.grid,
            frame: Frame::from_normal(table.grid.frame_normal),
            sampling,
            photon,
            product,
            brdf_samples,
            count,
        }
    }

    /// [1/sr] Density of `d` under a cell distribution.
    fn cell_density(&self, dist: &Distribution, d: Vec3) -> f32 {
        let local = self.frame.to_local(d);
        if local.z <= 0.0 {
            return 0.0;
        }
        dist.pdf[self.grid.cell_of_local(local)] / self.grid.cell_solid_angle()
    }

    /// [1/sr] The combined density with which directions are drawn.
    pub fn pdf(&self, d: Vec3) -> f32 {
        let p = &self.point;
        match self.sampling {
            Sampling::Brdf => p.bsdf.pdf(p.normal, p.wo, d),
            Sampling::Photon => self.cell_density(&self.photon, d),
            Sampling::CisProduct => self.cell_density(self.product.as_ref().expect("product"), d),
            Sampling::CisMixture => {
                let nb = self.brdf_samples as f32 / self.count as f32;
                nb * p.bsdf.pdf(p.normal, p.wo, d) + (1.0 - nb) * self.cell_density(&self.photon, d)
            }
        }
    }

    /// Final-gather sample `sample` (None when it cannot contribute).
    pub fn sample(&self, sample: u32, rng: &mut Rng) -> Option<GatherDirection> {
        self.weigh(sample, self.direction(sample, rng)?)
    }

    /// The direction of sample `sample`, the next in `rng` (it takes three
    /// numbers either way), before its weights (None: the BRDF drew none).
    pub fn direction(&self, sample: u32, rng: &mut Rng) -> Option<Vec3> {
        let p = &self.point;
        let (u0, u1, u2) = (rng.next_f32(), rng.next_f32(), rng.next_f32());
        if sample < self.brdf_samples {
            Some(p.bsdf.sample(p.normal, p.wo, u0, u1, u2)?.wi)
        } else {
            let dist = self.product.as_ref().unwrap_or(&self.photon);
            let c = dist.sample(u0);
            Some(self.frame.to_world(self.grid.direction_in_cell(c, u1, u2)))
        }
    }

    /// Sample `sample` drawn in `direction`: its weights, or None when it
    /// cannot contribute.
    pub fn weigh(&self, sample: u32, direction: Vec3) -> Option<GatherDirection> {
        weigh(
            &self.point,
            sample,
            direction,
            self.pdf(direction),
            self.count,
        )
    }

    /// [probability] Each cell's share of the distribution the directions
    /// are drawn from, tabulated over the energy table's cells: the photon
    /// or product distribution as they are; the BRDF's density at the
    /// cell's centre (the cells have equal solid angles; exact for the
    /// cosine lobe, whose density is linear in `cos theta`), plus 5% of
    /// its mean so that a lobe narrower than a cell stays samplable; under
    /// `cis-mixture` the two mixed in the BRDF's share of the samples.
    fn cell_weights(&self) -> Vec<f32> {
        let p = &self.point;
        let cells = self.photon.pdf.len();
        let brdf = || {
            let at_centres: Vec<f32> = (0..cells)
                .map(|c| {
                    let d = self.grid.centre_direction(&self.frame, c);
                    p.bsdf.pdf(p.normal, p.wo, d).max(0.0)
                })
                .collect();
            let mean = at_centres.iter().sum::<f32>() / cells as f32;
            let floored: Vec<f32> = at_centres.iter().map(|b| b + 0.05 * mean + 1e-12).collect();
            Distribution::new(&floored).pdf
        };
        match self.sampling {
            Sampling::Brdf => brdf(),
            Sampling::Photon => self.photon.pdf.clone(),
            Sampling::CisProduct => self.product.as_ref().expect("product").pdf.clone(),
            Sampling::CisMixture => {
                let nb = self.brdf_samples as f32 / self.count as f32;
                brdf()
                    .iter()
                    .zip(&self.photon.pdf)
                    .map(|(b, ph)| nb * b + (1.0 - nb) * ph)
                    .collect()
            }
        }
    }
}

/// Sample `sample` of `count` drawn in `direction` with density `pdf` at
/// `p`: its weights, or None when it cannot contribute.
fn weigh(
    p: &ShadingPoint,
    sample: u32,
    direction: Vec3,
    pdf: f32,
    count: u32,
) -> Option<GatherDirection> {
    let cos = direction.dot(p.normal);
    if pdf.is_nan() || pdf <= 0.0 || cos <= 0.0 || direction.dot(p.geometric_normal) <= 0.0 {
        return None;
    }
    let f = p.bsdf.eval(p.normal, p.wo, direction);
    let n = count as f32;
    Some(GatherDirection {
        sample,
        direction,
        weight: f * (cos / (pdf * n)),
        irradiance_weight: cos / (pdf * n),
    })
}

/// A record's directions drawn bin first (`reorder.binning = bin-first`):
/// its sampling distribution tabulated over the energy table's cells
/// ([`DirectionSampler::cell_weights`]) and the cells listed in the order
/// of their direction bins (each cell in the bin of its centre). Sample
/// `k` of `N` takes the point `(k + xi) / N` of the cdf (in cell order),
/// so the samples of a cell are a run of consecutive `k` that its cdf
/// gives at once ([`BinFirstCells::samples`]): a bin's samples, drawn
/// from the bins' marginal and then from the bin's cells, stratified over
/// the record's rays, are found without drawing any other bin's. The
/// direction is uniform inside the cell, so its density is the cell's
/// share over the cell's solid angle. Neither the samples nor their
/// directions depend on the bins: only the order they are sent in.
#[derive(Clone, Debug)]
pub struct BinFirstCells {
    point: ShadingPoint,
    grid: CellGrid,
    frame: Frame,
    /// Each cell's probability and the cdf up to and including it, in cell order.
    mass: Vec<f32>,
    cdf: Vec<f32>,
    /// Per entry, in bin order (cells in index order within a bin): its
    /// cell and its bin.
    cell: Vec<u32>,
    bin: Vec<u32>,
    count: u32,
}

impl BinFirstCells {
    /// `sampler`'s distribution over its cells, listed by their bins among `bins`.
    pub fn new(sampler: &DirectionSampler, bins: u32) -> Self {
        let mass = sampler.cell_weights();
        // Each cell's bin, once (a sort's key is asked at every comparison).
        let labels: Vec<u32> = (0..mass.len())
            .map(|c| direction_bin(sampler.grid.centre_direction(&sampler.frame, c), bins))
            .collect();
        let mut order: Vec<u32> = (0..mass.len() as u32).collect();
        order.sort_by_key(|&c| labels[c as usize]);
        let cdf = crate::math::running_sum(mass.iter().copied());
        BinFirstCells {
            point: sampler.point,
            grid: sampler.grid,
            frame: sampler.frame,
            mass,
            cdf,
            bin: order.iter().map(|&c| labels[c as usize]).collect(),
            cell: order,
            count: sampler.count,
        }
    }

    /// The bin of the cell that holds world direction `d` (above the
    /// surface): the bin of the cell's centre among `bins`.
    pub fn bin_of(&self, d: Vec3, bins: u32) -> u32 {
        let cell = self.grid.cell_of_local(self.frame.to_local(d));
        direction_bin(self.grid.centre_direction(&self.frame, cell), bins)
    }

    /// Entries (cells).
    pub fn entries(&self) -> usize {
        self.cell.len()
    }

    /// The bin of entry `e`.
    pub fn bin(&self, e: usize) -> u32 {
        self.bin[e]
    }

    /// The cell of entry `e` in the energy table.
    pub fn cell(&self, e: usize) -> u32 {
        self.cell[e]
    }

    /// The samples of `self.count` whose points `(k + xi) / count` of the
    /// cdf fall in cell `c`: `ceil(count cdf(c - 1) - xi)` up to the next
    /// cell's start (the last cell ends at `count`, whatever rounding left).
    pub fn samples(&self, c: u32, xi: f32) -> std::ops::Range<u32> {
        let n = self.count;
        let start = |c: usize| -> u32 {
            if c == 0 {
                return 0;
            }
            let k = (n as f64 * self.cdf[c - 1] as f64 - xi as f64).ceil();
            k.clamp(0.0, n as f64) as u32
        };
        let c = c as usize;
        let end = if c + 1 == self.cdf.len() {
            n
        } else {
            start(c + 1)
        };
        start(c)..end.max(start(c))
    }

    /// [1/sr] The density of every direction in cell `c`.
    pub fn density(&self, c: u32) -> f32 {
        self.mass[c as usize] / self.grid.cell_solid_angle()
    }

    /// Sample `sample` drawn in cell `c` at `(u1, u2)` inside it: its
    /// weights, or None when it cannot contribute.
    pub fn sample(&self, sample: u32, c: u32, u1: f32, u2: f32) -> Option<GatherDirection> {
        let local = self.grid.direction_in_cell(c as usize, u1, u2);
        let direction = self.frame.to_world(local);
        weigh(&self.point, sample, direction, self.density(c), self.count)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::material::Bsdf;
    use crate::rng::Domain;

    #[test]
    fn cdf_search_steps_are_the_ceiling_of_log2() {
        let steps: Vec<u32> = [1, 2, 3, 4, 5, 32, 33, 65536]
            .iter()
            .map(|&c| cdf_search_steps(c))
            .collect();
        assert_eq!(steps, vec![0, 1, 2, 2, 3, 5, 6, 16]);
    }

    fn point(bsdf: Bsdf) -> ShadingPoint {
        ShadingPoint {
            position: Vec3::ZERO,
            normal: Vec3::Z,
            geometric_normal: Vec3::Z,
            wo: Vec3::new(0.3, 0.0, 1.0).normalize(),
            bsdf,
        }
    }

    #[test]
    fn distribution_samples_follow_the_pdf() {
        let weights = [1.0, 0.0, 3.0, 6.0];
        let d = Distribution::new(&weights);
        let mut rng = Rng::new(2, Domain::FinalGather, 0, 0);
        let n = 200_000;
        let mut counts = [0u32; 4];
        for _ in 0..n {
            counts[d.sample(rng.next_f32())] += 1;
        }
        assert_eq!(counts[1], 0, "a zero-probability bin is never chosen");
        // Chi-square against the pdf (3 degrees of freedom; 16.3 is p = 0.001).
        let chi2: f64 = [0, 2, 3]
            .iter()
            .map(|&i| {
                let expected = n as f64 * weights[i] as f64 / 10.0;
                (counts[i] as f64 - expected).powi(2) / expected
            })
            .sum();
        assert!(chi2 < 16.3, "chi2 {chi2}, counts {counts:?}");
    }

    fn table_with_light_from(dir: Vec3) -> EnergyTable {
        let mut t = EnergyTable::new(4, 8, Vec3::Z);
        t.add(dir, 10.0);
        t.add(Vec3::new(-0.5, 0.2, 0.8).normalize(), 2.0);
        t
    }

    #[test]
    fn table_directions_follow_the_table() {
        let table = table_with_light_from(Vec3::new(0.6, 0.1, 0.3).normalize());
        let p = point(Bsdf::Diffuse {
            kd: Color::splat(0.5),
        });
        let config = ImportanceConfig::default();
        let sampler = DirectionSampler::new(&p, &table, Sampling::Photon, &config, 1);
        let pdf = table.cell_pdf(config.floor);
        let mut rng = Rng::new(4, Domain::FinalGather, 0, 0);
        let n = 100_000;
        let mut counts = vec![0u32; pdf.len()];
        for _ in 0..n {
            let s = sampler.sample(0, &mut rng).unwrap();
            counts[table.grid.cell_of_local(s.direction)] += 1;
        }
        let chi2: f64 = counts
            .iter()
            .zip(&pdf)
            .map(|(&c, &p)| {
                let e = n as f64 * p as f64;
                (c as f64 - e).powi(2) / e
            })
            .sum();
        // 31 degrees of freedom; 61.1 is p = 0.001.
        assert!(chi2 < 61.1, "chi2 {chi2}");
    }

    /// Every strategy is unbiased: the mean weight estimates the albedo.
    #[test]
    fn every_strategy_estimates_the_albedo() {
        let table = table_with_light_from(Vec3::new(0.6, 0.1, 0.3).normalize());
        let glossy = Bsdf::Glossy {
            kd: Color::splat(0.3),
            ks: Color::splat(0.5),
            exponent: 20.0,
        };
        let config = ImportanceConfig::default();
        for bsdf in [
            Bsdf::Diffuse {
                kd: Color::splat(0.5),
            },
            glossy,
        ] {
            let p = point(bsdf);
            let reference = {
                let s = DirectionSampler::new(&p, &table, Sampling::Brdf, &config, 1);
                let mut rng = Rng::new(8, Domain::FinalGather, 1, 0);
                (0..400_000)
                    .filter_map(|_| s.sample(0, &mut rng))
                    .map(|g| g.weight.x as f64)
                    .sum::<f64>()
                    / 400_000.0
            };
            for sampling in [Sampling::Photon, Sampling::CisMixture, Sampling::CisProduct] {
                let n = 64;
                let s = DirectionSampler::new(&p, &table, sampling, &config, n);
                let mut rng = Rng::new(8, Domain::FinalGather, 2, 0);
                let rounds = 6000;
                let mut sum = 0.0f64;
                for _ in 0..rounds {
                    for k in 0..n {
                        if let Some(g) = s.sample(k, &mut rng) {
                            sum += g.weight.x as f64;
                        }
                    }
                }
                let mean = sum / rounds as f64;
                assert!(
                    (mean - reference).abs() / reference < 0.03,
                    "{sampling:?} on {bsdf:?}: {mean} vs {reference}"
                );
            }
        }
    }
}
