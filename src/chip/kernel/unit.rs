//! The one interface every clocked component of the chip implements.
//!
//! A [`Unit`] owns its state and its counters. The system calls
//! [`Unit::tick`] once per cycle, in the fixed order the wiring listed the
//! units; the tick reads and writes only the bounded FIFOs of [`Links`]
//! (never another unit) and reports the cycle's [`UnitState`] and whether
//! anything moved. The trace, the report, the deadlock message and the
//! bottleneck iterate the wiring's list of units through [`Unit::probe`] and
//! [`Unit::describe`], so a new unit or cache appears in all of them.
//!
//! **The five states, one definition for every unit.** In each cycle a unit
//! is exactly one of:
//! * `busy`: it did its own work: its datapath computed (a pipeline stage, a
//!   cache lookup, the DRAM bus carrying data), or it accepted or sent a
//!   message;
//! * `blocked`: it has a message to send and the FIFO it goes to is full;
//! * `mem_wait`: it waits for the memory below it (responses, fills, DRAM
//!   latency), or for room in the memory's queue;
//! * `starved`: its chip has work in flight or coming, but nothing for this
//!   unit;
//! * `idle`: its chip has no tile in flight and none is coming.
//!
//! The first that applies wins, in that order.
//!
//! **Skipping.** A cycle in which no unit moved leaves every FIFO and every
//! unit as it was; the next cycles repeat it until some unit's own timer
//! fires ([`Unit::next_event`]). The system then jumps there and lets each
//! unit account the skipped cycles ([`Unit::repeat_last`]) exactly as if it
//! had ticked them.

pub use crate::chip::kernel::fifo::FifoView;
use crate::chip::kernel::memory_probe::{CacheStats, DramPort, DramStats};
use crate::chip::kernel::state::{StateCounts, StateRecord, UnitState};
use crate::chip::kernel::storage::Storage;
use crate::chip::world::World;

/// What a unit did in one cycle.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Tick {
    pub state: UnitState,
    /// A message, a memory request or a response moved, or the unit's
    /// internal state changed: the next cycle may differ from this one.
    pub moved: bool,
}

/// What kind of component a unit is (the trace's `kind` column).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// The host, outside the chips.
    Host,
    /// A unit with a datapath of its own (controller, ray caster, photon
    /// gatherer): the candidates for the bottleneck.
    Compute,
    Cache,
    Dram,
}

impl Role {
    pub fn name(self) -> &'static str {
        match self {
            Role::Host | Role::Compute => "unit",
            Role::Cache => "cache",
            Role::Dram => "dram",
        }
    }
}

/// A unit's counters at one moment, for the trace and the report.
#[derive(Clone, Debug, Default)]
pub struct Probe {
    pub states: StateCounts,
    /// `[pipeline x cycles, pipelines]`: pipeline-cycles that computed, and
    /// how many pipelines (engines, datapaths) the unit has.
    pub pipeline: Option<(u64, u64)>,
    /// [pipelines] Pipelines that computed in the unit's last cycle (what a
    /// sleeping unit repeats), for the waveform.
    pub busy_pipelines: Option<u64>,
    /// Records (BVH nodes, triangles, kd nodes, photons) the unit read.
    pub records_read: Option<u64>,
    /// [bytes] Bytes of the records the unit read or wrote, by
    /// `DataKind as usize`, before any cache.
    pub demand_bytes: Option<[u64; 5]>,
    /// `(counters, size in bytes)` of a cache.
    pub cache: Option<(CacheStats, u64)>,
    /// A DRAM's counters, with its ports (`bytes_by_port_kind` is in their order).
    pub dram: Option<(DramStats, Vec<DramPort>)>,
    /// The photon gatherer's hashed-reordering counters.
    pub reorder: Option<ReorderStats>,
}

/// Counters of the hashed reordering.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ReorderStats {
    /// Queues drained because they filled, and drained while partly full.
    pub full_drains: u64,
    pub partial_drains: u64,
    /// [cycles] Cycles a secondary hit waited because its hash queue was full.
    pub hash_full_cycles: u64,
    /// [entries] Most entries held in all hash queues at once.
    pub max_hash_entries: u64,
}

/// What every unit keeps alike, which the [`Unit`] trait's default
/// methods read: its name and role, the record of its states, its on-chip
/// buffers and its flow log. A unit without buffers leaves its storage
/// empty; one that follows no request keeps a log that follows no pixel.
pub struct UnitCore {
    pub name: &'static str,
    pub role: Role,
    pub states: StateRecord,
    pub storage: Storage,
    pub flow: FlowLog,
}

impl UnitCore {
    pub fn new(name: &'static str, role: Role) -> Self {
        UnitCore {
            name,
            role,
            states: StateRecord::default(),
            storage: Storage::new(None),
            flow: FlowLog::none(),
        }
    }

    /// The same core with these buffers.
    pub fn with_storage(self, storage: Storage) -> Self {
        UnitCore { storage, ..self }
    }

    /// The same core with this flow log.
    pub fn with_flow(self, flow: FlowLog) -> Self {
        UnitCore { flow, ..self }
    }

    /// Record a cycle's state and return the [`Tick`].
    #[inline]
    pub fn record(&mut self, state: UnitState, moved: bool) -> Tick {
        self.states.record(state);
        Tick { state, moved }
    }
}

pub trait Unit {
    fn core(&self) -> &UnitCore;

    fn core_mut(&mut self) -> &mut UnitCore;

    /// The unit's name in the trace, the report and errors.
    fn name(&self) -> &'static str {
        self.core().name
    }

    fn role(&self) -> Role {
        self.core().role
    }

    /// Advance by one cycle, `now`.
    fn tick(&mut self, now: u64, links: &mut Links, world: &World) -> Tick;

    /// Account `cycles` more cycles like the last one, in which nothing
    /// moved anywhere: the same state, the same per-cycle counters.
    fn repeat_last(&mut self, cycles: u64) {
        self.core_mut().states.repeat(cycles);
        self.repeat_counters(cycles);
    }

    /// The part of [`Unit::repeat_last`] beyond the states: the unit's own
    /// per-cycle counters, repeated `cycles` times.
    fn repeat_counters(&mut self, _cycles: u64) {}

    /// The earliest cycle after `now` at which the unit may change anything
    /// on its own (a timer), if any; messages from others are not events.
    /// Required: a unit that forgot a timer would sleep through it.
    fn next_event(&self, now: u64) -> Option<u64>;

    fn states(&self) -> &StateRecord {
        &self.core().states
    }

    /// The unit's counters; by default only its states.
    fn probe(&self) -> Probe {
        Probe {
            states: self.core().states.counts,
            ..Probe::default()
        }
    }

    /// A cache's channels: those it serves, and the one it misses into
    /// (for the invariants; wiring, not a counter, so not in the probe).
    fn cache_channels(&self) -> Option<(Vec<Channel>, Channel)> {
        None
    }

    /// Take (or, with `None`, give back) a port to the workers that compute
    /// functional work ahead ([`crate::chip::ahead`]); only the photon
    /// gatherer has work for them.
    fn attach_ahead(&mut self, _port: Option<crate::chip::ahead::AheadPort>) {}

    /// The unit's on-chip buffers and their bytes over time, if it has any.
    fn storage(&self) -> Option<&Storage> {
        let storage = &self.core().storage;
        (!storage.buffers.is_empty()).then_some(storage)
    }

    /// The steps of the followed pixel's requests this unit saw, in order.
    fn flow_marks(&self) -> &[FlowMark] {
        &self.core().flow.marks
    }

    /// The latency distributions the unit measured, as `(unit, what, log)`
    /// (see [`crate::chip::kernel::latency`]).
    fn latencies(&self) -> crate::chip::kernel::latency::UnitLatencies<'_> {
        Vec::new()
    }

    /// One line for the deadlock message: the unit, its state, and what it holds.
    fn describe(&self) -> String {
        format!("{} ({})", self.name(), self.states().last.name())
    }
}

/// What a unit's next tick depends on besides its own state: the FIFOs it
/// reads and writes, and whether its chip is active. While it is unchanged
/// and no timer of the unit fires, a tick in which the unit did not move
/// would repeat itself, so the system replays it with
/// [`Unit::repeat_last`] instead.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Watch {
    /// Sum of the FIFOs' operation counts (each only grows, so the sum is
    /// equal only if no FIFO changed).
    ops: u64,
    /// The first cycle after now in which a message not yet visible in
    /// one of the FIFOs arrives (`u64::MAX`: none). Each arrival changes it
    /// (to the next one's), so a FIFO whose message arrives while another
    /// is still crossing its link changes the watch too.
    arrival: u64,
    active: bool,
}

impl Watch {
    pub fn new(active: bool) -> Self {
        Watch {
            ops: 0,
            arrival: u64::MAX,
            active,
        }
    }

    /// Add a FIFO the unit reads or writes.
    #[inline]
    pub fn fifo(mut self, f: &dyn FifoView, now: u64) -> Self {
        self.ops += f.ops();
        if let Some(at) = f.arrival_after(now) {
            self.arrival = self.arrival.min(at);
        }
        self
    }

    /// The first cycle after the watch was taken in which a message not yet
    /// visible in one of the FIFOs arrives (`u64::MAX`: none).
    pub fn arrival(&self) -> u64 {
        self.arrival
    }
}

pub use crate::chip::kernel::flow::{FlowLog, FlowMark, FlowPhase};
pub use crate::chip::kernel::links::{Channel, ChipLinks, Links, UNIT_LINK_COUNT};
