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
use crate::chip::kernel::state::{StateRecord, UnitState};
use crate::chip::kernel::storage::Storage;
use crate::chip::kernel::unit::{
    Channel, FlowLog, FlowMark, FlowPhase, Links, Probe, Role, Tick, Unit, record,
};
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
use crate::render::final_gather::{BinPasses, FinalGatherRay};
use crate::render::functional::{
    Tile, TileRecords, Work, decide_tile, order_rays, path_id, tile_pixels, tile_records,
};
use crate::render::importance::{
    EnergyTable, brdf_sample_count, cdf_search_steps, distributions_built,
};
use crate::render::irradiance_cache::CacheDecision;

use crate::chip::messages::HIT_RECORD_BYTES;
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
    let tables = (distributions_built(config.sampling) as u64).max(1);
    let binned = if config.reorder.bins_hold_rays() {
        config.final_gather.rays as u64 * BINNED_RAY_BYTES
    } else {
        0
    };
    points * (HIT_RECORD_BYTES + POINT_RESULT_BYTES + tables * cells * TABLE_CELL_BYTES + binned)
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
    /// Records whose pdfs are held, from the decision until the tile's
    /// last direction is drawn (times the distributions each builds).
    pdfs_held: u64,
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
    /// `regenerate`: one pass per bin over the records, and the next ray
    /// the passes found (drawn, waiting for room in the link).
    Passes {
        passes: Box<BinPasses>,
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
    pub states: StateRecord,
    pub tiles: u64,
    /// [cycles] Cycles the tile datapath worked.
    pub datapath_busy_cycles: u64,
    /// [bytes] Frame-buffer bytes the finished tiles wrote.
    pub tile_bytes_written: u64,
    /// Final-gather directions drawn (every pass's, under `regenerate`).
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
    /// [cells] Cells of the distributions one record's pdf build processes.
    pdf_cells: u64,
    storage: Storage,
    next_id: u64,
    line_bytes: u32,
    frame_buffer_base: u64,
    /// The injected fault `stalling-controller` ([`crate::fault`]).
    stall_inputs_when_blocked: bool,
    spp: u32,
    width: u32,
    /// Whether the datapath counted a busy cycle in the last tick.
    last_datapath_busy: bool,
    flow: FlowLog,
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
        Controller {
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
            pdf_cells: cells as u64 * distributions_built(config.sampling) as u64,
            storage,
            next_id: 0,
            line_bytes: world.config.memory.line_bytes,
            frame_buffer_base: world.layout.frame_buffer,
            stall_inputs_when_blocked: crate::fault::injected("stalling-controller"),
            spp: world.config.eye.samples_per_pixel,
            width: world.config.image.width,
            last_datapath_busy: false,
            flow: FlowLog::timed(
                world
                    .config
                    .sim
                    .perfetto_flow_pixel(world.config.image.width),
            ),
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
                self.flow.mark(now, g.pixel, g.id, FlowPhase::Start, what);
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
        record(&mut self.stats.states, state, moved)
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
        self.flow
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

    /// The tile datapath.
    fn datapath_tick(
        &mut self,
        now: u64,
        world: &World,
        ports: &mut ControllerPorts,
    ) -> DatapathStep {
        let config = world.config;
        let c = &config.controller;
        let mut started = false;
        if let Datapath::Free = self.datapath {
            if let Some(slot) = self.oldest(Phase::ReadyToResolve) {
                let r = self.record(slot);
                r.phase = Phase::Resolving;
                let cycles = r.points.len() as u64 * c.resolve_cycles_per_point as u64
                    + r.interpolation_terms * c.resolve_cycles_per_term as u64;
                self.datapath = Datapath::Resolving(slot, now + cycles.max(1));
            } else if let Some(slot) = self.oldest(Phase::ReadyToDecide) {
                let (comparisons, records) = self.decide(slot, world);
                self.record(slot).phase = Phase::Sampling;
                let cycles = comparisons * c.decide_cycles_per_comparison as u64
                    + records * self.pdf_cells * c.pdf_cycles_per_cell as u64;
                self.datapath = Datapath::Deciding(slot, now + cycles.max(1));
            } else {
                return DatapathStep::Nothing;
            }
            started = true;
        }
        self.stats.datapath_busy_cycles += 1;
        let waiting = if started {
            DatapathStep::Moved
        } else {
            DatapathStep::Working
        };
        match self.datapath {
            Datapath::Free => unreachable!("started above"),
            Datapath::Deciding(slot, until) => {
                if until > now + 1 {
                    return waiting;
                }
                let draw = self.next_draw(slot, world).max(1);
                self.datapath = Datapath::Drawing(slot, now + draw);
                DatapathStep::Moved
            }
            Datapath::Resolving(slot, until) => {
                if until > now + 1 {
                    return waiting;
                }
                self.resolve(slot, config);
                self.datapath = Datapath::Free;
                DatapathStep::Moved
            }
            Datapath::Drawing(slot, next) => {
                if next > now {
                    return waiting;
                }
                let spp = config.eye.samples_per_pixel;
                let Some(ray) = self.record(slot).rays.waiting() else {
                    self.finish_drawing(slot);
                    return DatapathStep::Moved;
                };
                if !ports.final_gather_rays.can_push(now) {
                    self.stats.datapath_busy_cycles -= 1;
                    return DatapathStep::Blocked;
                }
                let id = self.id();
                let r = self.records[slot as usize].as_mut().expect("a live record");
                let pixel = r.points[ray.point as usize].pixel;
                let request = FinalGatherRequest {
                    id,
                    slot,
                    path_id: path_id(&r.points[ray.point as usize], spp),
                    ray,
                };
                self.flow
                    .mark(now, pixel, id, FlowPhase::Start, "final-gather ray");
                ports
                    .final_gather_rays
                    .push(now, request)
                    .expect("checked not full");
                r.rays_outstanding += 1;
                r.rays.sent();
                let draw = self.next_draw(slot, world);
                if draw == 0 {
                    // Nothing left to draw: the last ray is out.
                    self.finish_drawing(slot);
                } else {
                    self.datapath = Datapath::Drawing(slot, now + draw);
                }
                DatapathStep::Moved
            }
        }
    }

    /// All of `slot`'s rays are drawn and sent: its pdfs are freed.
    fn finish_drawing(&mut self, slot: Slot) {
        let r = self.record(slot);
        r.phase = Phase::Gathering;
        r.pdfs_held = 0;
        self.datapath = Datapath::Free;
    }

    /// [cycles] Draw `slot`'s next ray: the cycles until it may be sent
    /// (the draws the passes drop on the way included), or, with no ray
    /// left, those of the draws after the last one (0: none).
    fn next_draw(&mut self, slot: Slot, world: &World) -> u64 {
        let c = &world.config.controller;
        let r = self.records[slot as usize].as_mut().expect("a live record");
        let (cycles, drawn) = match &mut r.rays {
            TileRays::Undecided => unreachable!("drawing follows the decision"),
            TileRays::Sorted { rays, sent, .. } => match rays.get(*sent) {
                Some(ray) => {
                    let table = ray.sample >= self.brdf_samples;
                    (self.draws_cycles(table as u64, 1, c), 1)
                }
                None => (0, 0),
            },
            TileRays::Passes { passes, next } => {
                let (ray, draws) = passes.next_ray(world.scene);
                *next = ray;
                (
                    self.draws_cycles(draws.table, draws.total(), c),
                    draws.total(),
                )
            }
        };
        self.stats.directions_drawn += drawn;
        self.stats.draw_cycles += cycles;
        cycles
    }

    /// [cycles] Drawing `draws` directions, `from_table` of them from the
    /// table: each its direction and weights, and those from the table
    /// the cdf's search.
    fn draws_cycles(
        &self,
        from_table: u64,
        draws: u64,
        c: &crate::chip::config::ControllerConfig,
    ) -> u64 {
        draws * c.ray_cycles as u64 + from_table * self.cdf_steps * c.cdf_cycles_per_step as u64
    }

    /// Irradiance-cache decisions and the records of a tile, then where
    /// its rays come from: the passes over the records (`regenerate`), or
    /// the rays drawn and sorted (`sort`; the functional renderer's glue).
    /// Returns the comparisons the decision made and the record count.
    fn decide(&mut self, slot: Slot, world: &World) -> (u64, u64) {
        let (scene, config) = (world.scene, world.config);
        let distributions = distributions_built(config.sampling) as u64;
        let r = self.record(slot);
        let comparisons = decide_tile(&mut r.points, &r.ravg, config);
        let TileRecords { draws, slots } = tile_records(config, &r.points, &r.tables, &mut r.work);
        let records = draws.len() as u64;
        r.rays = match config.reorder.binning {
            Binning::Regenerate => TileRays::Passes {
                passes: Box::new(BinPasses::new(config, draws, config.reorder.bins())),
                next: None,
            },
            Binning::Sort => {
                let (rays, binned) = order_rays(scene, config, draws);
                TileRays::Sorted {
                    rays,
                    binned,
                    sent: 0,
                }
            }
        };
        r.slots = slots;
        // The energy tables are consumed by the pdfs, held until the
        // tile's directions are all drawn.
        r.tables = Vec::new();
        r.tables_held = 0;
        r.pdfs_held = records * distributions;
        r.interpolation_terms = r
            .points
            .iter()
            .map(|h| match &h.decision {
                CacheDecision::Interpolate(used) => used.len() as u64,
                CacheDecision::Record => 0,
            })
            .sum();
        (comparisons, records)
    }

    /// Set the bytes of the tile memory's buffers at the end of cycle `now`.
    fn account_storage(&mut self, now: u64, config: &Config) {
        let cells = config.importance.table_theta as u64 * config.importance.table_phi as u64;
        let pixel_bytes = DataKind::TileData.record_bytes() as u64;
        let (mut records, mut rays) = (0, 0);
        for r in self.records.iter().flatten() {
            records += match r.phase {
                Phase::Writing | Phase::Sending => r.pixels.len() as u64 * pixel_bytes,
                _ => {
                    let received = (r.eye_sent - r.eye_outstanding) as u64;
                    received * (HIT_RECORD_BYTES + POINT_RESULT_BYTES)
                        + (r.tables_held + r.pdfs_held) * cells * TABLE_CELL_BYTES
                        + r.interpolation_terms * INTERPOLATION_ENTRY_BYTES
                }
            };
            rays += r.rays.binned() as u64 * BINNED_RAY_BYTES;
        }
        let pending = self
            .pending_gathers
            .iter()
            .map(VecDeque::len)
            .sum::<usize>() as u64;
        self.storage.set(TILE_RECORDS, now, records);
        self.storage.set(BINNED_RAYS, now, rays);
        self.storage
            .set(PENDING_GATHERS, now, pending * PENDING_GATHER_BYTES);
    }

    fn resolve(&mut self, slot: Slot, config: &Config) {
        let base = self.frame_buffer_base;
        let width = config.image.width as u64;
        let spp = config.eye.samples_per_pixel;
        let r = self.record(slot);
        r.pixels = tile_pixels(&r.points, &r.slots, spp);
        r.slots = Vec::new();
        r.interpolation_terms = 0;
        r.phase = Phase::Writing;
        // The tile's rows are contiguous in the frame buffer only per row;
        // the model writes the tile as one block at its first pixel.
        let first = r.tile.y0 as u64 * width + r.tile.x0 as u64;
        r.write_address = base + first * DataKind::TileData.record_bytes() as u64;
        let bytes = r.pixels.len() as u64 * DataKind::TileData.record_bytes() as u64;
        r.write_bytes_left = bytes;
        self.stats.tile_bytes_written += bytes;
    }

    /// Read at most one message from each input (and every write ack).
    fn read_inputs(&mut self, now: u64, ports: &mut ControllerPorts) -> bool {
        let mut busy = false;
        if self.records.iter().any(Option::is_none)
            && let Some(a) = ports.tiles.pop(now)
        {
            self.accept(a);
            busy = true;
        }
        if let Some(hit) = ports.eye_hits.pop(now) {
            self.flow
                .mark(now, hit.state.pixel, hit.id, FlowPhase::End, "eye ray");
            let id = self.id();
            let id2 = self.id();
            let r = self.record(hit.slot);
            r.eye_outstanding -= 1;
            r.work.eye_rays += 1;
            r.work.eye_bounce_rays += hit.bounce_rays as u64;
            r.work.shadow_rays += hit.shadow_rays as u64;
            if let Some(at) = hit.state.point {
                r.work.hit_points += 1;
                r.gathers_outstanding += 2;
                for (id, kind, link) in [
                    (id, HitGatherKind::Caustic, PENDING_CAUSTIC),
                    (id2, HitGatherKind::Importance, PENDING_IMPORTANCE),
                ] {
                    self.pending_gathers[link].push_back(HitGather {
                        id,
                        slot: hit.slot,
                        point: hit.point,
                        pixel: hit.state.pixel,
                        kind,
                        at,
                    });
                }
            }
            self.record(hit.slot).points[hit.point as usize] = hit.state;
            busy = true;
        }
        if let Some(g) = ports.gather_results.pop(now) {
            let pixel = self.record(g.slot).points[g.point as usize].pixel;
            let what = match g.value {
                GatherValue::Caustic(_) => "caustic gather",
                GatherValue::Importance(_) => "importance gather",
            };
            self.flow.mark(now, pixel, g.id, FlowPhase::End, what);
            let r = self.record(g.slot);
            r.gathers_outstanding -= 1;
            match g.value {
                GatherValue::Caustic(c) => {
                    r.work.caustic_gathers += 1;
                    r.points[g.point as usize].caustic = c;
                }
                GatherValue::Importance(imp) => {
                    r.work.importance_gathers += 1;
                    r.ravg[g.point as usize] = imp.ravg;
                    r.tables[g.point as usize] = Some(imp.table);
                    r.tables_held += 1;
                }
            }
            busy = true;
        }
        if let Some(m) = ports.indirect_results.pop(now) {
            let pixel = self.record(m.slot).points[m.point as usize].pixel;
            self.flow
                .mark(now, pixel, m.id, FlowPhase::End, "final-gather ray");
            let r = self.record(m.slot);
            r.rays_outstanding -= 1;
            r.work.final_gather_rays += 1;
            r.work.final_gather_bounce_rays += m.bounce_rays as u64;
            r.work.indirect_gathers += 1;
            r.slots[m.point as usize].store(m.sample, m.radiance, m.irradiance);
            busy = true;
        }
        if let Some(m) = ports.final_gather_misses.pop(now) {
            let pixel = self.record(m.slot).points[m.point as usize].pixel;
            self.flow
                .mark(now, pixel, m.id, FlowPhase::End, "final-gather ray");
            let r = self.record(m.slot);
            r.rays_outstanding -= 1;
            r.work.final_gather_rays += 1;
            r.work.final_gather_bounce_rays += m.bounce_rays as u64;
            busy = true;
        }
        while let Some(ack) = ports.mem_responses.pop(now) {
            let slot = (ack.id & ((1 << SLOT_BITS) - 1)) as Slot;
            self.record(slot).writes_outstanding -= 1;
            busy = true;
        }
        busy
    }

    fn accept(&mut self, a: TileAssignment) {
        let slot = self
            .records
            .iter()
            .position(Option::is_none)
            .expect("checked a free record");
        self.records[slot] = Some(TileRecord::new(a, self.spp, self.width));
        self.tiles_in_flight += 1;
    }

    /// Phase changes that need no datapath.
    fn advance_phases(&mut self) {
        for r in self.records.iter_mut().flatten() {
            match r.phase {
                Phase::Tracing
                    if r.eye_sent as usize == r.points.len()
                        && r.eye_outstanding == 0
                        && r.gathers_outstanding == 0 =>
                {
                    r.phase = Phase::ReadyToDecide;
                }
                Phase::Gathering if r.rays_outstanding == 0 => r.phase = Phase::ReadyToResolve,
                Phase::Writing if r.write_bytes_left == 0 && r.writes_outstanding == 0 => {
                    r.phase = Phase::Sending;
                }
                _ => {}
            }
        }
    }
}

impl TileRays {
    /// The ray to send next, drawn already.
    fn waiting(&self) -> Option<FinalGatherRay> {
        match self {
            TileRays::Undecided => None,
            TileRays::Sorted { rays, sent, .. } => rays.get(*sent).copied(),
            TileRays::Passes { next, .. } => *next,
        }
    }

    /// The waiting ray was sent.
    fn sent(&mut self) {
        match self {
            TileRays::Undecided => unreachable!("a ray was waiting"),
            TileRays::Sorted { sent, .. } => *sent += 1,
            TileRays::Passes { next, .. } => *next = None,
        }
    }

    /// [rays] What the direction bins hold as the next ray leaves (bounded
    /// bins emit a bin when it fills, so they hold less than the unsent
    /// rays; regenerated bins hold none).
    fn binned(&self) -> u32 {
        match self {
            TileRays::Sorted { binned, sent, .. } => binned.get(*sent).copied().unwrap_or(0),
            TileRays::Undecided | TileRays::Passes { .. } => 0,
        }
    }
}

impl TileRecord {
    fn new(a: TileAssignment, spp: u32, width: u32) -> Self {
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
            pdfs_held: 0,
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

impl Unit for Controller {
    fn name(&self) -> &'static str {
        "controller"
    }

    fn role(&self) -> Role {
        Role::Compute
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

    fn repeat_last(&mut self, cycles: u64) {
        self.stats.states.repeat(cycles);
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

    fn states(&self) -> &StateRecord {
        &self.stats.states
    }

    fn probe(&self) -> Probe {
        Probe {
            states: self.stats.states.counts,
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

    fn storage(&self) -> Option<&Storage> {
        Some(&self.storage)
    }

    fn flow_marks(&self) -> &[FlowMark] {
        &self.flow.marks
    }

    fn latencies(&self) -> crate::chip::kernel::latency::UnitLatencies<'_> {
        let Some(l) = &self.flow.latency else {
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
            self.stats.states.last.name(),
            self.tiles_in_flight()
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::chip::testing::Bench;
    use crate::math::Color;

    /// A one-pixel tile whose eye ray (answered by a mock ray caster) leaves
    /// the scene, and a mock memory that acknowledges writes at once: every
    /// phase of the controller in its exact cycles.
    #[test]
    fn a_one_pixel_tile_passes_every_phase_in_exact_cycles() {
        let bench = Bench::new(&["image.width=1", "image.height=1", "tile.size=1"]);
        let world = bench.world();
        let mut controller = Controller::new(&world, 0, 0);
        let mut links = Links::single_chip(4, 1);
        links.tiles_coming = false;
        let tile = Tile {
            index: 0,
            x0: 0,
            y0: 0,
            x1: 1,
            y1: 1,
        };
        links.assign[0]
            .push(0, TileAssignment { id: 0, tile })
            .unwrap();
        let mut states = Vec::new();
        let mut finished_at = None;
        for now in 1..30 {
            states.push(controller.tick(now, &mut links, &world).state);
            let ch = &mut links.chips[0];
            if let Some(r) = ch.eye_requests.pop(now) {
                let miss = EyeHit {
                    id: r.id,
                    slot: r.slot,
                    point: r.point,
                    state: HitPointState {
                        pixel: r.pixel,
                        sample: r.sample,
                        emitted: Color::ZERO,
                        throughput: Color::ZERO,
                        point: None,
                        direct: Color::ZERO,
                        caustic: Color::ZERO,
                        decision: CacheDecision::Record,
                    },
                    bounce_rays: 0,
                    shadow_rays: 0,
                };
                ch.eye_hits.push(now, miss).unwrap();
            }
            if let Some(w) = ch.mem_requests[0].pop(now) {
                assert!(w.write && w.bytes == 12 && w.kind == DataKind::TileData);
                ch.mem_responses[0]
                    .push(now, MemResponse { id: w.id })
                    .unwrap();
            }
            if finished_at.is_none() && links.finished[0].pop(now).is_some() {
                finished_at = Some(now);
            }
        }
        use UnitState::*;
        // 1 accept; 2 send the eye ray; 3 wait for it; 4 take the hit; 5
        // decide (no hit point: no comparison, at least one cycle); 6 draw
        // (no records, no rays); 7..=10 resolve (4 cycles for the point); 11
        // write the frame buffer; 12 wait for the acknowledgement; 13 take
        // it; 14 send the tile; then idle.
        let mut want = vec![Busy, Busy, Starved];
        want.extend([Busy; 11]);
        want[11] = MemWait;
        want.extend([Idle; 15]);
        assert_eq!(states, want);
        assert_eq!(finished_at, Some(15));
        // The datapath: deciding 5, drawing 6, resolving 7..=10.
        assert_eq!(controller.stats.datapath_busy_cycles, 6);
        assert_eq!(controller.stats.tiles, 1);
    }

    /// A 4x1 tile of real hit points, answered by mock neighbours (the ray
    /// caster and the photon gatherer compute the functional results at
    /// once, every final-gather ray misses): the datapath's cycles are the
    /// cost formula, term by term, with a distinct cost for each operation,
    /// under both binnings. Regenerated, every pass draws every record's
    /// directions again, so the draws are `bins` times the sorted ones and
    /// a ray goes when the draws of its pass up to it are done.
    #[test]
    fn the_datapath_costs_follow_the_work() {
        for binning in ["sort", "regenerate"] {
            datapath_costs_follow_the_work(binning);
        }
    }

    fn datapath_costs_follow_the_work(binning: &str) {
        let binning_key = format!("reorder.binning={binning}");
        let bench = Bench::new(&[
            &binning_key,
            "reorder.direction_bins=3",
            "image.width=32",
            "image.height=32",
            "tile.size=4",
            "final_gather.rays=4",
            "irradiance_cache.tolerance=1",
            "importance.table_theta=2",
            "importance.table_phi=4",
            "controller.decide_cycles_per_comparison=3",
            "controller.pdf_cycles_per_cell=5",
            "controller.ray_cycles=2",
            "controller.cdf_cycles_per_step=7",
            "controller.resolve_cycles_per_point=11",
            "controller.resolve_cycles_per_term=13",
        ]);
        let world = bench.world();
        let config = world.config;
        let r = &world.resolved;
        let gather = |at: &crate::render::ShadingPoint| {
            crate::render::gathers::importance_gather(
                &world.maps.global,
                at,
                config.gather.importance_k as usize,
                r.max_radius,
                r.ravg_range,
                (2, 4),
                &mut crate::photon::KnnScratch::default(),
                &mut crate::memory::NoObserver,
            )
        };
        let tile = Tile {
            index: 0,
            x0: 14,
            y0: 16,
            x1: 18,
            y1: 17,
        };

        // The work, computed as the functional renderer does.
        let mut points: Vec<HitPointState> = (14..18)
            .map(|x| {
                let e = crate::render::functional::eye_sample(
                    world.scene,
                    config,
                    16 * 32 + x,
                    0,
                    &mut crate::memory::NoObserver,
                );
                e.state
            })
            .collect();
        let (ravg, tables): (Vec<f32>, Vec<Option<EnergyTable>>) = points
            .iter()
            .map(|h| {
                let g = gather(h.point.as_ref().expect("the back wall"));
                (g.ravg, Some(g.table))
            })
            .unzip();
        // The rays and their order, as the sorting renderer gives them.
        let mut sorting = config.clone();
        sorting.reorder.binning = Binning::Sort;
        let plan = crate::render::functional::plan_final_gathers(
            world.scene,
            &sorting,
            &mut points,
            &ravg,
            &tables,
            &mut Work::default(),
        );
        let terms: u64 = points
            .iter()
            .map(|h| match &h.decision {
                CacheDecision::Interpolate(used) => used.len() as u64,
                CacheDecision::Record => 0,
            })
            .sum();
        assert!(plan.comparisons > 0 && terms > 0 && !plan.rays.is_empty());
        // 8 cells, one distribution (cis-mixture); the first 2 of a point's
        // 4 rays come from the BRDF, the others search the 8-cell cdf in 3 steps.
        let decide = 3 * plan.comparisons + 5 * 8 * plan.records;
        let draw = |sample: u32| if sample < 2 { 2 } else { 2 + 7 * 3 };
        let resolve = 11 * 4 + 13 * terms;

        let mut controller = Controller::new(&world, 0, 0);
        let mut links = Links::single_chip(64, 1);
        links.tiles_coming = false;
        links.assign[0]
            .push(0, TileAssignment { id: 0, tile })
            .unwrap();
        let mut results = 0;
        let mut last_gather_read = None;
        let mut sent: Vec<(u64, u32)> = Vec::new();
        let mut finished = false;
        for now in 1..100_000 {
            controller.tick(now, &mut links, &world);
            let ch = &mut links.chips[0];
            if results == 8 && last_gather_read.is_none() && ch.gather_results.is_empty() {
                last_gather_read = Some(now);
            }
            if let Some(q) = ch.eye_requests.pop(now) {
                let e = crate::render::functional::eye_sample(
                    world.scene,
                    config,
                    q.pixel,
                    q.sample,
                    &mut crate::memory::NoObserver,
                );
                let hit = EyeHit {
                    id: q.id,
                    slot: q.slot,
                    point: q.point,
                    state: e.state,
                    bounce_rays: e.bounce_rays,
                    shadow_rays: e.shadow_rays,
                };
                ch.eye_hits.push(now, hit).unwrap();
            }
            for queue in [&mut ch.caustic_gathers, &mut ch.importance_gathers] {
                if let Some(g) = queue.pop(now) {
                    let value = match g.kind {
                        HitGatherKind::Caustic => GatherValue::Caustic(Color::ZERO),
                        HitGatherKind::Importance => GatherValue::Importance(gather(&g.at)),
                    };
                    let result = GatherResult {
                        id: g.id,
                        slot: g.slot,
                        point: g.point,
                        value,
                    };
                    ch.gather_results.push(now, result).unwrap();
                    results += 1;
                }
            }
            if let Some(f) = ch.final_gather_rays.pop(now) {
                sent.push((now, f.ray.sample));
                let miss = FinalGatherMiss {
                    id: f.id,
                    slot: f.slot,
                    point: f.ray.point,
                    sample: f.ray.sample,
                    bounce_rays: 0,
                };
                ch.final_gather_misses.push(now, miss).unwrap();
            }
            if let Some(w) = ch.mem_requests[0].pop(now) {
                ch.mem_responses[0]
                    .push(now, MemResponse { id: w.id })
                    .unwrap();
            }
            if links.finished[0].pop(now).is_some() {
                finished = true;
                break;
            }
        }
        assert!(finished);
        // When each ray may go, counted from the decision's end: sorted,
        // its own draw after the one before; regenerated, pass by pass (a
        // pass per bin over the records in order, each drawing all of a
        // record's samples), the draws since the last ray sent.
        let bins = 3;
        let mut gaps: Vec<u64> = Vec::new();
        let ray_cycles: u64 = if binning == "sort" {
            gaps.extend(plan.rays.iter().map(|r| draw(r.sample)));
            gaps.iter().sum()
        } else {
            let mut record_points: Vec<u32> = plan.rays.iter().map(|r| r.point).collect();
            record_points.sort();
            record_points.dedup();
            assert_eq!(record_points.len() as u64, plan.records);
            let mut since = 0;
            let mut total = 0;
            for bin in 0..bins {
                for &point in &record_points {
                    for sample in 0..4 {
                        since += draw(sample);
                        total += draw(sample);
                        let ray = plan
                            .rays
                            .iter()
                            .find(|r| r.point == point && r.sample == sample);
                        if ray.is_some_and(|r| {
                            crate::render::reorder::direction_bin(r.direction, bins) == bin
                        }) {
                            gaps.push(since);
                            since = 0;
                        }
                    }
                }
            }
            assert_eq!(
                controller.stats.directions_drawn,
                bins as u64 * plan.records * 4
            );
            total
        };
        assert_eq!(controller.stats.draw_cycles, ray_cycles);
        assert_eq!(
            controller.stats.datapath_busy_cycles,
            decide + ray_cycles + resolve
        );
        // The rays left in the plan's (direction-bin) order; the decision
        // started the cycle after the last gather result was read, and each
        // ray went its draw cost after the one before (the first, after the
        // decision's last cycle). The mock read each in the cycle it was sent.
        let samples: Vec<u32> = plan.rays.iter().map(|r| r.sample).collect();
        assert_eq!(sent.iter().map(|s| s.1).collect::<Vec<_>>(), samples);
        let start = last_gather_read.expect("all gathers answered") + 1;
        let mut at = start + decide - 1;
        assert_eq!(gaps.len(), sent.len());
        for (&(cycle, sample), gap) in sent.iter().zip(gaps) {
            at += gap;
            assert_eq!(
                cycle,
                at + 1,
                "ray {sample}: sent at {at}, read a cycle later"
            );
        }
    }
}
