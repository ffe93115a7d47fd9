//! A tile's record on the controller: how it starts, and its final-gather
//! rays as the bins send them.

use super::*;

impl TileRays {
    /// The ray to send next, drawn already.
    pub(super) fn waiting(&self) -> Option<FinalGatherRay> {
        match self {
            TileRays::Undecided => None,
            TileRays::Sorted { rays, sent, .. } => rays.get(*sent).copied(),
            TileRays::Passes { next, .. } => *next,
        }
    }

    /// The waiting ray was sent.
    pub(super) fn sent(&mut self) {
        match self {
            TileRays::Undecided => unreachable!("a ray was waiting"),
            TileRays::Sorted { sent, .. } => *sent += 1,
            TileRays::Passes { next, .. } => *next = None,
        }
    }

    /// [rays] What the direction bins hold as the next ray leaves (bounded
    /// bins emit a bin when it fills, so they hold less than the unsent
    /// rays; regenerated bins hold none).
    pub(super) fn binned(&self) -> u32 {
        match self {
            TileRays::Sorted { binned, sent, .. } => binned.get(*sent).copied().unwrap_or(0),
            TileRays::Undecided | TileRays::Passes { .. } => 0,
        }
    }
}

impl TileRecord {
    pub(super) fn new(a: TileAssignment, spp: u32, width: u32) -> Self {
        let t = a.tile;
        let mut points = Vec::new();
        for py in t.y0..t.y1 {
            for px in t.x0..t.x1 {
                for s in 0..spp {
                    points.push(HitPointState {
                        pixel: py * width + px,
                        sample: s,
                        emitted: crate::math::Color::ZERO,
                        throughput: crate::math::Color::ZERO,
                        point: None,
                        direct: crate::math::Color::ZERO,
                        caustic: crate::math::Color::ZERO,
                        decision: CacheDecision::Record,
                    });
                }
            }
        }
        let n = points.len();
        TileRecord {
            id: a.id,
            tile: t,
            phase: Phase::Tracing,
            points,
            eye_sent: 0,
            eye_outstanding: 0,
            gathers_outstanding: 0,
            ravg: vec![0.0; n],
            tables: vec![None; n],
            tables_held: 0,
            interpolation_terms: 0,
            rays: TileRays::Undecided,
            drawing_records: 0,
            rays_outstanding: 0,
            slots: Vec::new(),
            pixels: Vec::new(),
            write_bytes_left: 0,
            write_address: 0,
            writes_outstanding: 0,
            work: Work::default(),
        }
    }
}
