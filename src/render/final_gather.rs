//! Final-gather rays: from `x` to the first surface that is not purely
//! specular (the secondary point `y_i`), where the BRDF is partially
//! evaluated for the indirect gather. Emission found along the way is not
//! added: light straight from an emitter is direct illumination (shadow
//! rays), and light from an emitter through mirrors or glass is a caustic
//! (the caustic map).

use glam::Vec3;

use crate::config::{Binning, Config};
use crate::math::Color;
use crate::memory::MemoryObserver;
use crate::render::accumulate::HitPointState;
use crate::render::importance::{
    BinFirstCells, DirectionSampler, EnergyTable, GatherDirection, brdf_sample_count,
};
use crate::render::reorder::direction_bin;
use crate::render::{ShadingPoint, trace_through_specular};
use crate::rng::{Domain, Rng};
use crate::scene::Scene;

/// A final-gather ray as the controller sends it to the ray caster.
#[derive(Clone, Copy, Debug)]
pub struct FinalGatherRay {
    /// Hit point of the tile it belongs to.
    pub point: u32,
    /// Its index among the point's `N_FG` samples.
    pub sample: u32,
    pub origin: Vec3,
    pub direction: Vec3,
    /// `f cos / (pdf N_FG)`.
    pub weight: Color,
    /// `cos / (pdf N_FG)`.
    pub irradiance_weight: f32,
}

impl FinalGatherRay {
    /// The ray of hit point `point` at `shading` in direction `g`.
    fn leaving(scene: &Scene, point: u32, shading: &ShadingPoint, g: &GatherDirection) -> Self {
        FinalGatherRay {
            point,
            sample: g.sample,
            origin: shading.ray_origin(scene, g.direction),
            direction: g.direction,
            weight: g.weight,
            irradiance_weight: g.irradiance_weight,
        }
    }
}

/// The secondary point a final-gather ray reached.
#[derive(Clone, Copy, Debug)]
pub struct SecondaryPoint {
    pub point: ShadingPoint,
    /// Product of mirror reflectances between `x` and `y`.
    pub throughput: Color,
}

/// Trace `ray`; `path_id` keys the stream for glass choices. Returns the
/// secondary point (if any) and the number of ray segments traced.
pub fn trace_final_gather<O: MemoryObserver>(
    scene: &Scene,
    ray: &FinalGatherRay,
    path_id: u64,
    max_specular_depth: u32,
    seed: u64,
    observer: &mut O,
) -> (Option<SecondaryPoint>, u32) {
    let mut rng = Rng::new(seed, Domain::FinalGatherPath, path_id, ray.sample as u64);
    let path = trace_through_specular(
        scene,
        ray.origin,
        ray.direction,
        max_specular_depth,
        &mut rng,
        observer,
    );
    let secondary = path.point.map(|point| SecondaryPoint {
        point,
        throughput: path.throughput,
    });
    (secondary, path.segments)
}

/// One record's final-gather directions, drawable again: its sampler (the
/// pdf and cdf the controller builds from the energy table) and the key of
/// its counter-based stream. Drawing sample `k` always gives the same ray.
#[derive(Clone, Debug)]
pub struct RecordDraws {
    /// The record's hit point in the tile.
    point: u32,
    shading: ShadingPoint,
    sampler: DirectionSampler,
    /// The stream's key: the record's pixel and eye sample.
    pixel: u32,
    eye_sample: u32,
}

impl RecordDraws {
    /// The draws of record hit point `index` (`h`, with a hit) from its table.
    pub fn new(config: &Config, index: u32, h: &HitPointState, table: &EnergyTable) -> Self {
        let shading = h.point.expect("a record has a hit point");
        RecordDraws {
            point: index,
            shading,
            sampler: DirectionSampler::new(
                &shading,
                table,
                config.sampling,
                &config.importance,
                config.final_gather.rays,
            ),
            pixel: h.pixel,
            eye_sample: h.sample,
        }
    }

    /// The record's stream, from its start.
    fn stream(&self, seed: u64) -> Rng {
        Rng::new(
            seed,
            Domain::FinalGather,
            self.pixel as u64,
            self.eye_sample as u64,
        )
    }

    /// Sample `k`, the next in `rng`, if it lies in bin `bin` of `bins`
    /// (any, with one bin) and can contribute. Its weights are worked out
    /// only then: a pass needs a dropped sample's direction, not its weights.
    fn draw(
        &self,
        scene: &Scene,
        k: u32,
        rng: &mut Rng,
        bin: u32,
        bins: u32,
    ) -> Option<FinalGatherRay> {
        let direction = self.sampler.direction(k, rng)?;
        if bins > 1 && direction_bin(direction, bins) != bin {
            return None;
        }
        self.sampler
            .weigh(k, direction)
            .map(|g| FinalGatherRay::leaving(scene, self.point, &self.shading, &g))
    }

    /// Every ray of the record, in sample order (one pass, no bins).
    pub fn all(&self, scene: &Scene, config: &Config) -> Vec<FinalGatherRay> {
        let mut rng = self.stream(config.seed);
        (0..config.final_gather.rays)
            .filter_map(|k| self.draw(scene, k, &mut rng, 0, 1))
            .collect()
    }
}

/// [draws] Directions drawn, by where they came from: the BRDF (no cdf
/// search), a cell distribution (a binary search of its cdf), or bin
/// first (a walk of the bin-ordered cdf, whose comparisons are
/// `walk_steps`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Draws {
    pub brdf: u64,
    pub table: u64,
    pub bin_first: u64,
    /// [comparisons] Steps of the bin-first walks: a ray's cdf entries
    /// passed and the one that holds it, and one look at a record's next
    /// ray in each pass.
    pub walk_steps: u64,
}

impl Draws {
    /// The one draw of sample `k` of a record whose first `brdf_samples`
    /// samples come from the BRDF and the rest from its cell distribution.
    pub fn of_sample(k: u32, brdf_samples: u32) -> Draws {
        if k < brdf_samples {
            Draws {
                brdf: 1,
                ..Draws::default()
            }
        } else {
            Draws {
                table: 1,
                ..Draws::default()
            }
        }
    }

    pub fn total(&self) -> u64 {
        self.brdf + self.table + self.bin_first
    }

    fn add(&mut self, o: Draws) {
        self.brdf += o.brdf;
        self.table += o.table;
        self.bin_first += o.bin_first;
        self.walk_steps += o.walk_steps;
    }
}

/// Generative direction binning (`reorder.binning = regenerate`): the
/// controller's passes over a tile's records, one per direction bin. In
/// pass `b` every record's directions are drawn again, in sample order,
/// from the start of its stream, and the rays in bin `b` are sent; the
/// others are dropped. So no ray waits anywhere, and the rays and their
/// order are those of a stable sort by bin of the rays drawn once; the
/// price is `bins` draws of every direction.
#[derive(Clone, Debug)]
pub struct BinPasses {
    records: Vec<RecordDraws>,
    bins: u32,
    rays: u32,
    brdf_samples: u32,
    seed: u64,
    /// The cursor: the pass (bin), the record and the sample to draw next.
    pass: u32,
    record: usize,
    sample: u32,
    rng: Option<Rng>,
    /// Draws made since the last ray was sent.
    spent: Draws,
    /// All draws made.
    pub drawn: Draws,
}

impl BinPasses {
    /// Passes over `records` into `bins` bins (1: one pass, generation order).
    pub fn new(config: &Config, records: Vec<RecordDraws>, bins: u32) -> Self {
        BinPasses {
            records,
            bins: bins.max(1),
            rays: config.final_gather.rays,
            brdf_samples: brdf_sample_count(
                config.sampling,
                &config.importance,
                config.final_gather.rays,
            ),
            seed: config.seed,
            pass: 0,
            record: 0,
            sample: 0,
            rng: None,
            spent: Draws::default(),
            drawn: Draws::default(),
        }
    }

    /// Records the passes go over.
    pub fn records(&self) -> usize {
        self.records.len()
    }

    /// Whether every pass is done.
    pub fn done(&self) -> bool {
        self.pass >= self.bins || self.records.is_empty()
    }

    /// Draw until the next ray of the current pass's bin: that ray and the
    /// draws it took (the dropped ones before it and its own), or `None`
    /// and the draws after the last ray sent.
    pub fn next_ray(&mut self, scene: &Scene) -> (Option<FinalGatherRay>, Draws) {
        while !self.done() {
            let record = &self.records[self.record];
            let rng = self.rng.get_or_insert_with(|| record.stream(self.seed));
            let (k, pass) = (self.sample, self.pass);
            let ray = record.draw(scene, k, rng, pass, self.bins);
            let draw = Draws::of_sample(k, self.brdf_samples);
            self.spent.add(draw);
            self.drawn.add(draw);
            self.sample += 1;
            if self.sample == self.rays {
                self.sample = 0;
                self.rng = None;
                self.record += 1;
                if self.record == self.records.len() {
                    self.record = 0;
                    self.pass += 1;
                }
            }
            if ray.is_some() {
                return (ray, std::mem::take(&mut self.spent));
            }
        }
        (None, std::mem::take(&mut self.spent))
    }
}

/// One record's rays drawn bin first: its cells listed by bin and a
/// cursor, the entry (cell) under way and the run of its samples not yet
/// drawn ([`BinFirstCells::samples`]; `xi`, the first number of the
/// record's stream, places the record's stratified points).
#[derive(Clone, Debug)]
struct BinFirstRecord {
    point: u32,
    shading: ShadingPoint,
    cells: BinFirstCells,
    /// Key of the rays' streams (pixel and eye sample).
    key: u64,
    xi: f32,
    entry: usize,
    left: Option<std::ops::Range<u32>>,
}

impl BinFirstRecord {
    fn new(d: &RecordDraws, bins: u32, seed: u64) -> Self {
        BinFirstRecord {
            point: d.point,
            shading: d.shading,
            cells: BinFirstCells::new(&d.sampler, bins),
            key: (d.pixel as u64) << 32 | d.eye_sample as u64,
            xi: d.stream(seed).next_f32(),
            entry: 0,
            left: None,
        }
    }

    /// The ray of sample `k` in cell `cell` (None when it cannot contribute).
    fn draw(&self, scene: &Scene, seed: u64, cell: u32, k: u32) -> Option<FinalGatherRay> {
        let mut rng = Rng::new(seed, Domain::FinalGatherRay, self.key, k as u64);
        let (u1, u2) = rng.next_2d();
        let g = self.cells.sample(k, cell, u1, u2)?;
        Some(FinalGatherRay::leaving(
            scene,
            self.point,
            &self.shading,
            &g,
        ))
    }
}

/// Bin-first direction binning (`reorder.binning = bin-first`): the
/// controller's passes over a tile's records, one per direction bin. In
/// pass `b` each record's cells of bin `b` are taken in turn, each
/// giving its run of samples at once from the cdf, and those samples'
/// directions are drawn, from each ray's own stream, and sent. So every
/// direction is drawn once, in the pass of its bin: nothing waits,
/// nothing is drawn again, and the rays (not their order) are the same
/// whatever the bins. A ray's bin is its cell's (the bin of the cell's
/// centre), so a ray near a cell's edge may point into the next bin.
#[derive(Clone, Debug)]
pub struct BinFirstPasses {
    records: Vec<BinFirstRecord>,
    bins: u32,
    seed: u64,
    /// The cursor: the pass (bin) and the record.
    pass: u32,
    record: usize,
    /// Whether the current record was looked at in this pass.
    looked: bool,
    /// Draws made since the last ray was sent.
    spent: Draws,
    /// All draws made.
    pub drawn: Draws,
}

impl BinFirstPasses {
    /// Passes over `records` into `bins` bins (1: one pass, cell order).
    pub fn new(config: &Config, records: Vec<RecordDraws>, bins: u32) -> Self {
        let bins = bins.max(1);
        BinFirstPasses {
            records: records
                .iter()
                .map(|d| BinFirstRecord::new(d, bins, config.seed))
                .collect(),
            bins,
            seed: config.seed,
            pass: 0,
            record: 0,
            looked: false,
            spent: Draws::default(),
            drawn: Draws::default(),
        }
    }

    /// Whether every pass is done.
    pub fn done(&self) -> bool {
        self.pass >= self.bins || self.records.is_empty()
    }

    /// The pass (direction bin) under way: that of the last ray sent.
    pub fn pass(&self) -> u32 {
        self.pass
    }

    /// Draw the next ray of the current pass's bin: that ray and the
    /// draws and steps it took (since the last ray sent), or `None` and
    /// those after the last ray sent. A step is a look at a record's next
    /// cell in a pass, or the run of a cell's samples from its cdf.
    pub fn next_ray(&mut self, scene: &Scene) -> (Option<FinalGatherRay>, Draws) {
        while !self.done() {
            let mut step = Draws {
                walk_steps: !self.looked as u64,
                ..Draws::default()
            };
            self.looked = true;
            let r = &mut self.records[self.record];
            let mut ray = None;
            if r.entry < r.cells.entries() && r.cells.bin(r.entry) == self.pass {
                let cell = r.cells.cell(r.entry);
                let left = r.left.get_or_insert_with(|| {
                    step.walk_steps += 1;
                    r.cells.samples(cell, r.xi)
                });
                match left.next() {
                    Some(k) => {
                        step.bin_first = 1;
                        ray = r.draw(scene, self.seed, cell, k);
                    }
                    None => {
                        r.entry += 1;
                        r.left = None;
                    }
                }
            } else {
                self.record += 1;
                self.looked = false;
                if self.record == self.records.len() {
                    self.record = 0;
                    self.pass += 1;
                }
            }
            self.spent.add(step);
            self.drawn.add(step);
            if ray.is_some() {
                return (ray, std::mem::take(&mut self.spent));
            }
        }
        (None, std::mem::take(&mut self.spent))
    }
}

/// A tile's rays generated bin by bin, pass by pass: regenerated
/// ([`BinPasses`]) or drawn bin first ([`BinFirstPasses`]).
#[derive(Clone, Debug)]
pub enum TilePasses {
    Regenerate(BinPasses),
    BinFirst(BinFirstPasses),
}

impl TilePasses {
    /// The passes `binning` makes over `records` into `bins` bins (`None`
    /// for `sort`, which makes none).
    pub fn new(config: &Config, records: Vec<RecordDraws>, bins: u32) -> Option<Self> {
        match config.reorder.binning {
            Binning::Regenerate => Some(TilePasses::Regenerate(BinPasses::new(
                config, records, bins,
            ))),
            Binning::BinFirst => Some(TilePasses::BinFirst(BinFirstPasses::new(
                config, records, bins,
            ))),
            Binning::Sort => None,
        }
    }

    /// The next ray and the draws it took (see [`BinPasses::next_ray`]).
    pub fn next_ray(&mut self, scene: &Scene) -> (Option<FinalGatherRay>, Draws) {
        match self {
            TilePasses::Regenerate(p) => p.next_ray(scene),
            TilePasses::BinFirst(p) => p.next_ray(scene),
        }
    }

    /// Every ray left, in emission order.
    pub fn drain(&mut self, scene: &Scene) -> Vec<FinalGatherRay> {
        let mut rays = Vec::new();
        while let (Some(ray), _) = self.next_ray(scene) {
            rays.push(ray);
        }
        rays
    }
}
