//! The controller: tile records, the gathers at `x`, irradiance-cache
//! decisions, combined importance sampling, direction-bin reordering of the
//! final-gather rays, and the tile's frame buffer.
//!
//! Modelled, per cycle: accepting a tile into a free record
//! (`tiles_in_flight` of them, sized at start-up against `tile_memory_kib`);
//! sending one eye-ray request, one caustic gather, one importance gather
//! (each on its own link, into its own queue of the photon gatherer) and
//! one final-gather ray; reading one message from each input; and one tile
//! datapath that, in order of need, resolves a finished tile or decides a
//! tile's irradiance cache, builds its pdfs and draws its rays, sent in
//! direction-bin order as drawn: under `reorder.binning = regenerate` one
//! pass per bin over the records, every direction drawn again in each and
//! those of the pass's bin sent ([`BinPasses`]); under `sort`, drawn once
//! and sorted into the bins. A resolved tile's frame buffer is written
//! to DRAM (uncached, one line per request) before the tile goes to the
//! host.
//!
//! **The datapath's costs follow the work** (the keys are `controller.*`):
//! * deciding: `decide_cycles_per_comparison` for each comparison of a hit
//!   point with a record that the decision makes ([`plan_tile`] counts
//!   them), plus, for each record, `pdf_cycles_per_cell` per cell of each
//!   distribution its directions need (`table_theta x table_phi` cells;
//!   one distribution, two under `cis-product`, none under `brdf`);
//! * drawing a direction: `ray_cycles`, plus `cdf_cycles_per_step` for
//!   each of the `ceil(log2 cells)` steps of the cdf's binary search when
//!   it comes from the table (under `cis-mixture` the first `brdf_fraction`
//!   of a point's rays come from the BRDF and search nothing); regenerated,
//!   every pass's draws are charged, the dropped ones too;
//! * resolving: `resolve_cycles_per_point` per hit point, plus
//!   `resolve_cycles_per_term` for each record a point interpolates from.
//!
//! A step of `n` cycles occupies the datapath `n` cycles (at least one);
//! ray `i + 1` is sent the cost of the draws between them after ray `i`
//! (sorted: its own draw), the first that cost after the decision ends;
//! regenerated, the draws after the last ray still occupy the datapath.
//!
//! **Storage** ([`crate::chip::kernel::storage`]): the tile records (the hit points
//! received, [`HIT_RECORD_BYTES`] + [`POINT_RESULT_BYTES`] each; the energy
//! tables until the pdfs consume them, then the pdfs until the tile's last
//! direction is drawn, [`TABLE_CELL_BYTES`] a cell; the
//! interpolation lists, [`INTERPOLATION_ENTRY_BYTES`] an entry; after the
//! resolve only the frame buffer, 12 bytes a pixel), the direction-binned
//! rays not yet sent ([`BINNED_RAY_BYTES`]) and the gathers waiting to be
//! sent ([`PENDING_GATHER_BYTES`]), all in the tile memory.
//!
//! Abstracted away: the record layout itself (its worst case is
//! [`tile_record_bytes`]); the model keeps each record's samples apart only to
//! sum them in the functional renderer's order (hardware would use an
//! order-independent fixed-point accumulator of the same size).
//!
//! [`plan_tile`]: crate::render::irradiance_cache::plan_tile

use std::collections::VecDeque;

use crate::chip::kernel::fifo::Fifo;
use crate::chip::kernel::state::UnitState;
use crate::chip::kernel::storage::Storage;
use crate::chip::kernel::unit::{
    Channel, FlowLog, FlowPhase, Links, Probe, Role, Tick, Unit, UnitCore,
};
use crate::chip::messages::HIT_RECORD_BYTES;
use crate::chip::messages::{
    EyeHit, EyeRayRequest, FinalGatherMiss, FinalGatherRequest, FinishedTile, GatherResult,
    GatherValue, HitGather, HitGatherKind, IndirectResult, MemRequest, MemResponse, Slot,
    TileAssignment,
};
use crate::chip::world::World;
use crate::config::Binning;
use crate::config::Config;
use crate::memory::DataKind;
use crate::render::accumulate::{HitPointState, RecordSlots};
use crate::render::final_gather::{Draws, FinalGatherRay, TilePasses};
use crate::render::functional::{
    Tile, TileRecords, Work, decide_tile, order_rays, path_id, tile_pixels, tile_records,
};
use crate::render::importance::{
    EnergyTable, brdf_sample_count, cdf_search_steps, cell_passes, distributions_built,
};
use crate::render::irradiance_cache::CacheDecision;

mod datapath;
mod inputs;
mod record;

/// [bytes] `Ravg`, and the radiance and irradiance accumulators.
pub const POINT_RESULT_BYTES: u64 = 4 + 2 * 12;
/// [bytes] One energy-table cell.
pub const TABLE_CELL_BYTES: u64 = 4;
pub use crate::render::reorder::BINNED_RAY_BYTES;

/// [bytes] One entry of a point's interpolation list: the record's hit
/// point in the tile (4) and Ward's weight (4).
pub const INTERPOLATION_ENTRY_BYTES: u64 = 8;
/// [bytes] A gather at `x` waiting to be sent: its tile record (1) and hit
/// point (3); the position and normal are read from the hit record.
pub const PENDING_GATHER_BYTES: u64 = 4;

/// [bytes] Worst-case tile record: every hit point a record (and so no
/// interpolation list), with its energy table or the pdfs built from it,
/// and, when the bins hold rays (`reorder.binning = sort`), all its rays
/// binned.
pub fn tile_record_bytes(config: &Config) -> u64 {
    let points =
        config.tile.size as u64 * config.tile.size as u64 * config.eye.samples_per_pixel as u64;
    let cells = config.importance.table_theta as u64 * config.importance.table_phi as u64;
    let tables = (cells * TABLE_CELL_BYTES).max(record_draw_bytes(config));
    let binned = if config.reorder.bins_hold_rays() {
        config.final_gather.rays as u64 * BINNED_RAY_BYTES
    } else {
        0
    };
    points * (HIT_RECORD_BYTES + POINT_RESULT_BYTES + tables + binned)
}

/// [bytes] What a record's draws hold in the tile memory from the
/// decision to the tile's last draw: its pdfs ([`TABLE_CELL_BYTES`] a
/// cell of each distribution built); bin first, its cdf over the cells,
/// the cells listed by bin (each its index and its bin) and its cursor
/// (the entry under way and the run of its samples left).
pub fn record_draw_bytes(config: &Config) -> u64 {
    let cells = config.importance.table_theta as u64 * config.importance.table_phi as u64;
    match config.reorder.binning {
        Binning::Regenerate | Binning::Sort => {
            distributions_built(config.sampling) as u64 * cells * TABLE_CELL_BYTES
        }
        Binning::BinFirst => {
            let bins = config.reorder.bins() as u64;
            cells * (TABLE_CELL_BYTES + index_bytes(cells) + index_bytes(bins))
                + index_bytes(cells)
                + 2 * index_bytes(config.final_gather.rays as u64 + 1)
        }
    }
}

/// [bytes] An index below `n`: whole bytes, at least one.
fn index_bytes(n: u64) -> u64 {
    let bits = 64 - n.saturating_sub(1).leading_zeros() as u64;
    bits.div_ceil(8).max(1)
}

/// The links of [`Controller::pending_gathers`].
const PENDING_CAUSTIC: usize = 0;
const PENDING_IMPORTANCE: usize = 1;

/// The buffers of [`Controller::storage`].
const TILE_RECORDS: usize = 0;
const BINNED_RAYS: usize = 1;
const PENDING_GATHERS: usize = 2;

/// Bits of a frame-buffer write's id that name its tile record
/// (`controller.tiles_in_flight` is at most 64).
const SLOT_BITS: u32 = 6;

/// The FIFOs the controller reads and writes, borrowed from [`Links`] for one tick.
struct ControllerPorts<'a> {
    pub tiles: &'a mut Fifo<TileAssignment>,
    pub finished: &'a mut Fifo<FinishedTile>,
    pub eye_requests: &'a mut Fifo<EyeRayRequest>,
    pub eye_hits: &'a mut Fifo<EyeHit>,
    pub caustic_gathers: &'a mut Fifo<HitGather>,
    pub importance_gathers: &'a mut Fifo<HitGather>,
    pub gather_results: &'a mut Fifo<GatherResult>,
    pub final_gather_rays: &'a mut Fifo<FinalGatherRequest>,
    pub final_gather_misses: &'a mut Fifo<FinalGatherMiss>,
    pub indirect_results: &'a mut Fifo<IndirectResult>,
    pub mem_requests: &'a mut Fifo<MemRequest>,
    pub mem_responses: &'a mut Fifo<MemResponse>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    /// Eye rays and the gathers at `x` outstanding.
    Tracing,
    /// Waiting for the datapath to decide and draw rays.
    ReadyToDecide,
    /// On the datapath: deciding, then drawing rays.
    Sampling,
    /// All rays sent; results outstanding.
    Gathering,
    ReadyToResolve,
    Resolving,
    /// Writing the frame buffer to DRAM.
    Writing,
    /// Waiting for room in the host's FIFO.
    Sending,
}

struct TileRecord {
    id: u64,
    tile: Tile,
    phase: Phase,
    points: Vec<HitPointState>,
    eye_sent: u32,
    eye_outstanding: u32,
    gathers_outstanding: u32,
    ravg: Vec<f32>,
    tables: Vec<Option<EnergyTable>>,
    /// Energy tables received and not yet consumed.
    tables_held: u64,
    /// Entries of the interpolation lists, from the decision to the resolve.
    interpolation_terms: u64,
    /// Where the final-gather rays come from, once decided.
    rays: TileRays,
    /// Records whose draws ([`record_draw_bytes`]) are held, from the
    /// decision until the tile's last direction is drawn.
    drawing_records: u64,
    rays_outstanding: u32,
    slots: Vec<RecordSlots>,
    pixels: Vec<(u32, crate::math::Color)>,
    write_bytes_left: u64,
    write_address: u64,
    writes_outstanding: u32,
    work: Work,
}

/// A tile's final-gather rays on the datapath (`reorder.binning`).
enum TileRays {
    /// Not decided yet.
    Undecided,
    /// `sort`: drawn once, in direction-bin order, with what the bins
    /// hold as each is sent, and how many were sent.
    Sorted {
        rays: Vec<FinalGatherRay>,
        binned: Vec<u32>,
        sent: usize,
    },
    /// `regenerate` or `bin-first`: one pass per bin over the records, and
    /// the next ray the passes found (drawn, waiting for room in the link).
    Passes {
        passes: Box<TilePasses>,
        next: Option<FinalGatherRay>,
    },
}

/// What the tile datapath is doing.
#[derive(Clone, Copy, Debug)]
enum Datapath {
    Free,
    /// Deciding and building pdfs of `slot` until the cycle.
    Deciding(Slot, u64),
    /// Drawing and sending the rays of `slot`; the next may go at the cycle.
    Drawing(Slot, u64),
    Resolving(Slot, u64),
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ControllerStats {
    pub tiles: u64,
    /// [cycles] Cycles the tile datapath worked.
    pub datapath_busy_cycles: u64,
    /// [bytes] Frame-buffer bytes the finished tiles wrote.
    pub tile_bytes_written: u64,
    /// Final-gather directions drawn (every pass's, under `regenerate`;
    /// once each otherwise).
    pub directions_drawn: u64,
    /// [cycles] Datapath cycles of drawing them.
    pub draw_cycles: u64,
}

/// What the tile datapath did in a cycle.
enum DatapathStep {
    /// Nothing to do.
    Nothing,
    /// Working through a multi-cycle step; nothing changed.
    Working,
    /// It changed something (started, finished, sent a ray).
    Moved,
    /// A final-gather ray could not be sent.
    Blocked,
}

pub struct Controller {
    /// Its states, its tile memory's buffers and the followed pixel's
    /// requests (with every request's latency).
    core: UnitCore,
    chip: usize,
    /// The memory channel for frame-buffer writes.
    memory: Channel,
    records: Vec<Option<TileRecord>>,
    /// Records in use.
    tiles_in_flight: usize,
    datapath: Datapath,
    /// Gathers waiting to be sent, by link (`PENDING_*`).
    pending_gathers: [VecDeque<HitGather>; 2],
    /// Of a point's final-gather rays, the first this many come from the BRDF.
    brdf_samples: u32,
    /// Steps of the cdf search of a ray drawn from the table.
    cdf_steps: u64,
    /// [cells] Cells one record's pdf build processes (each distribution's,
    /// and bin first the BRDF's tabulation and the ordering by bin).
    pdf_cells: u64,
    next_id: u64,
    line_bytes: u32,
    frame_buffer_base: u64,
    /// The injected fault `stalling-controller` ([`crate::fault`]).
    stall_inputs_when_blocked: bool,
    spp: u32,
    width: u32,
    /// Whether the datapath counted a busy cycle in the last tick.
    last_datapath_busy: bool,
    pub stats: ControllerStats,
}

impl Controller {
    pub fn new(world: &World, chip: usize, memory: Channel) -> Self {
        let config = world.config;
        let c = &config.controller;
        let cells = config.importance.table_theta * config.importance.table_phi;
        let mut storage = Storage::new(Some(c.tile_memory_kib as u64 * 1024));
        storage.add("tile_records", None, None);
        storage.add("binned_rays", Some(BINNED_RAY_BYTES), None);
        storage.add("pending_gathers", Some(PENDING_GATHER_BYTES), None);
        let flow = FlowLog::following(world.config).timed();
        Controller {
            core: UnitCore::new("controller", Role::Compute)
                .with_storage(storage)
                .with_flow(flow),
            chip,
            memory,
            records: (0..c.tiles_in_flight).map(|_| None).collect(),
            tiles_in_flight: 0,
            datapath: Datapath::Free,
            pending_gathers: [VecDeque::new(), VecDeque::new()],
            brdf_samples: brdf_sample_count(
                config.sampling,
                &config.importance,
                config.final_gather.rays,
            ),
            cdf_steps: cdf_search_steps(cells) as u64,
            pdf_cells: cells as u64 * cell_passes(config.sampling, config.reorder.binning) as u64,
            next_id: 0,
            line_bytes: world.config.memory.line_bytes,
            frame_buffer_base: world.layout.frame_buffer,
            stall_inputs_when_blocked: crate::fault::injected("stalling-controller"),
            spp: world.config.eye.samples_per_pixel,
            width: world.config.image.width,
            last_datapath_busy: false,
            stats: ControllerStats::default(),
        }
    }

    /// Tiles in the records.
    pub fn tiles_in_flight(&self) -> usize {
        self.tiles_in_flight
    }

    fn id(&mut self) -> u64 {
        self.next_id += 1;
        self.next_id
    }

    /// The oldest record (lowest tile id) that `wanted` accepts.
    fn oldest_where(&self, wanted: impl Fn(&TileRecord) -> bool) -> Option<Slot> {
        (0..self.records.len())
            .filter_map(|s| {
                let r = self.records[s].as_ref()?;
                wanted(r).then_some((r.id, s))
            })
            .min()
            .map(|(_, s)| s as Slot)
    }

    /// The oldest record in `phase`.
    fn oldest(&self, phase: Phase) -> Option<Slot> {
        self.oldest_where(|r| r.phase == phase)
    }

    fn record(&mut self, slot: Slot) -> &mut TileRecord {
        self.records[slot as usize]
            .as_mut()
            .expect("messages name live records")
    }

    /// One cycle: the sends (a finished tile, an eye ray, a gather, a
    /// frame-buffer write), the datapath, then one message from each input.
    fn step(
        &mut self,
        now: u64,
        world: &World,
        mut ports: ControllerPorts,
        tiles_coming: bool,
    ) -> Tick {
        let mut busy = false;
        let mut blocked = false;
        let mut flag = |sent: bool| {
            if sent {
                busy = true;
            } else {
                blocked = true;
            }
        };
        if let Some(sent) = self.send_finished(now, &mut ports) {
            flag(sent);
        }
        if let Some(sent) = self.send_eye_request(now, &mut ports) {
            flag(sent);
        }
        for link in [PENDING_CAUSTIC, PENDING_IMPORTANCE] {
            let Some(&g) = self.pending_gathers[link].front() else {
                continue;
            };
            let (out, what) = if link == PENDING_CAUSTIC {
                (&mut *ports.caustic_gathers, "caustic gather")
            } else {
                (&mut *ports.importance_gathers, "importance gather")
            };
            let sent = out.push(now, g).is_ok();
            if sent {
                self.pending_gathers[link].pop_front();
                self.core
                    .flow
                    .mark(now, g.pixel, g.id, FlowPhase::Start, what);
            }
            flag(sent);
        }
        if let Some(sent) = self.send_write(now, &mut ports) {
            flag(sent);
        }
        let mut moved = busy;
        let datapath_busy_before = self.stats.datapath_busy_cycles;
        match self.datapath_tick(now, world, &mut ports) {
            DatapathStep::Nothing => {}
            DatapathStep::Working => busy = true,
            DatapathStep::Moved => {
                busy = true;
                moved = true;
            }
            DatapathStep::Blocked => blocked = true,
        }
        self.last_datapath_busy = self.stats.datapath_busy_cycles > datapath_busy_before;
        if !(self.stall_inputs_when_blocked && blocked) && self.read_inputs(now, &mut ports) {
            busy = true;
            moved = true;
        }
        self.advance_phases();
        self.account_storage(now, world.config);

        let state = if busy {
            UnitState::Busy
        } else if blocked {
            UnitState::Blocked
        } else if self.oldest(Phase::Writing).is_some() {
            UnitState::MemWait
        } else if self.tiles_in_flight() > 0 || !ports.tiles.is_empty() || tiles_coming {
            UnitState::Starved
        } else {
            UnitState::Idle
        };
        self.core.record(state, moved)
    }

    /// Each `send_*` returns `None` with nothing to send, else whether it went.
    fn send_finished(&mut self, now: u64, ports: &mut ControllerPorts) -> Option<bool> {
        let slot = self.oldest(Phase::Sending)?;
        if !ports.finished.can_push(now) {
            return Some(false);
        }
        let r = self.records[slot as usize].take().expect("some");
        self.tiles_in_flight -= 1;
        let message = FinishedTile {
            id: r.id,
            tile: r.tile,
            pixels: r.pixels,
            work: r.work,
        };
        ports.finished.push(now, message).expect("checked not full");
        self.stats.tiles += 1;
        Some(true)
    }

    fn send_eye_request(&mut self, now: u64, ports: &mut ControllerPorts) -> Option<bool> {
        let slot = self.oldest_where(|r| {
            r.phase == Phase::Tracing && (r.eye_sent as usize) < r.points.len()
        })?;
        if !ports.eye_requests.can_push(now) {
            return Some(false);
        }
        let id = self.id();
        // The record by field, so the flow log can be borrowed beside it.
        let r = self.records[slot as usize].as_mut().expect("a live record");
        let point = r.eye_sent;
        let request = EyeRayRequest {
            id,
            slot,
            point,
            pixel: r.points[point as usize].pixel,
            sample: r.points[point as usize].sample,
        };
        ports.eye_requests.push(now, request).expect("checked");
        self.core
            .flow
            .mark(now, request.pixel, id, FlowPhase::Start, "eye ray");
        r.eye_sent += 1;
        r.eye_outstanding += 1;
        Some(true)
    }

    fn send_write(&mut self, now: u64, ports: &mut ControllerPorts) -> Option<bool> {
        let slot = self.oldest_where(|r| r.phase == Phase::Writing && r.write_bytes_left > 0)?;
        let line = self.line_bytes as u64;
        if !ports.mem_requests.can_push(now) {
            return Some(false);
        }
        // The slot rides in the low bits of the id, so each acknowledgement
        // finds its tile even when two tiles write at once.
        let id = self.id() << SLOT_BITS | slot as u64;
        let r = self.record(slot);
        let bytes = r.write_bytes_left.min(line - r.write_address % line);
        let request = MemRequest {
            id,
            address: r.write_address,
            bytes: bytes as u32,
            kind: DataKind::TileData,
            write: true,
        };
        ports.mem_requests.push(now, request).expect("checked");
        r.write_bytes_left -= bytes;
        r.write_address += bytes;
        r.writes_outstanding += 1;
        Some(true)
    }
}

impl Unit for Controller {
    fn core(&self) -> &UnitCore {
        &self.core
    }

    fn core_mut(&mut self) -> &mut UnitCore {
        &mut self.core
    }

    fn tick(&mut self, now: u64, links: &mut Links, world: &World) -> Tick {
        let c = self.chip;
        let Links {
            assign,
            finished,
            chips,
            tiles_coming,
        } = links;
        let ch = &mut chips[c];
        let ports = ControllerPorts {
            tiles: &mut assign[c],
            finished: &mut finished[c],
            eye_requests: &mut ch.eye_requests,
            eye_hits: &mut ch.eye_hits,
            caustic_gathers: &mut ch.caustic_gathers,
            importance_gathers: &mut ch.importance_gathers,
            gather_results: &mut ch.gather_results,
            final_gather_rays: &mut ch.final_gather_rays,
            final_gather_misses: &mut ch.final_gather_misses,
            indirect_results: &mut ch.indirect_results,
            mem_requests: &mut ch.mem_requests[self.memory],
            mem_responses: &mut ch.mem_responses[self.memory],
        };
        let tick = self.step(now, world, ports, *tiles_coming);
        ch.tiles_in_flight = self.tiles_in_flight();
        tick
    }

    fn repeat_counters(&mut self, cycles: u64) {
        self.stats.datapath_busy_cycles += self.last_datapath_busy as u64 * cycles;
    }

    fn next_event(&self, now: u64) -> Option<u64> {
        let at = match self.datapath {
            Datapath::Free => return None,
            Datapath::Deciding(_, until) | Datapath::Resolving(_, until) => until - 1,
            Datapath::Drawing(_, next) => next,
        };
        (at > now).then_some(at)
    }

    fn probe(&self) -> Probe {
        Probe {
            states: self.core.states.counts,
            pipeline: Some((self.stats.datapath_busy_cycles, 1)),
            busy_pipelines: Some(self.last_datapath_busy as u64),
            demand_bytes: Some({
                let mut d = [0; 5];
                d[DataKind::TileData as usize] = self.stats.tile_bytes_written;
                d
            }),
            ..Probe::default()
        }
    }

    fn latencies(&self) -> crate::chip::kernel::latency::UnitLatencies<'_> {
        let Some(l) = &self.core.flow.latency else {
            return Vec::new();
        };
        crate::chip::kernel::latency::MESSAGE_KINDS
            .iter()
            .zip(&l.logs)
            .map(|(k, log)| ("controller", k.1, log))
            .collect()
    }

    fn describe(&self) -> String {
        format!(
            "controller ({}, {} tiles in flight)",
            self.core.states.last.name(),
            self.tiles_in_flight()
        )
    }
}

#[cfg(test)]
mod tests;
