//! A tile's reads as the functional renderer reports them, kept as packed
//! addresses grouped by query, for the order to replay.

use super::hierarchy::pack;
use crate::math::Color;
use crate::memory::{
    DataKind, GatherQuery, Layout, MapRegion, MemoryObserver, NaiveKey, Query, QueryObserver,
};
use crate::render::functional::Work;
use crate::render::reorder::ReorderStorage;

/// A gather kept for the Hilbert sort.
#[derive(Clone, Copy, Debug)]
pub(super) struct HeldGather {
    pub(super) key: u64,
    pub(super) sequence: u32,
    pub(super) query: GatherQuery,
}

/// Records a tile's reads as packed addresses, grouped by query.
pub(super) struct ReadLog<'a> {
    pub(super) layout: &'a Layout,
    pub(super) map: MapRegion,
    pub(super) reads: Vec<u32>,
    /// `(naive key, first read)` of every query (naive order only).
    pub(super) queries: Vec<(NaiveKey, u32)>,
    keep_queries: bool,
    /// Hilbert order: gathers are held, not read now.
    hold_gathers: bool,
    in_gather: bool,
    pub(super) held: Vec<GatherQuery>,
}

impl<'a> ReadLog<'a> {
    pub(super) fn new(layout: &'a Layout, keep_queries: bool, hold_gathers: bool) -> Self {
        ReadLog {
            layout,
            map: MapRegion::Global,
            reads: Vec::new(),
            queries: Vec::new(),
            keep_queries,
            hold_gathers,
            in_gather: false,
            held: Vec::new(),
        }
    }
}

impl MemoryObserver for ReadLog<'_> {
    #[inline]
    fn touch(&mut self, kind: DataKind, index: u32) {
        if self.in_gather && self.hold_gathers {
            return;
        }
        let address = self.layout.address(kind, index, self.map);
        self.reads.push(pack(address));
    }
}

impl QueryObserver for ReadLog<'_> {
    fn begin(&mut self, query: &Query) {
        self.in_gather = query.gather.is_some();
        if let Some(g) = query.gather {
            self.map = g.map;
            if self.hold_gathers {
                self.held.push(g);
            }
        }
        if self.keep_queries {
            self.queries
                .push((query.naive_key(), self.reads.len() as u32));
        }
    }
}

/// What one tile gave: its pixels, its work, and its reads.
#[derive(Default)]
pub(super) struct TileRun {
    pub(super) pixels: Vec<(u32, Color)>,
    pub(super) work: Work,
    /// `None` for a tile skipped on an interrupt.
    pub(super) storage: Option<ReorderStorage>,
    /// Under the sequential cache: the tile, resolved with the frame.
    pub(super) decided: Option<crate::render::sequential::DecidedTile>,
    pub(super) reads: Vec<u32>,
    pub(super) queries: Vec<(NaiveKey, u32)>,
    pub(super) held: Vec<GatherQuery>,
}
