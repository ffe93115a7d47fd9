//! What a unit did in a cycle, and the counts of those states.

/// Every cycle of every unit is exactly one of these.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum UnitState {
    /// It made progress (computed, accepted or sent a message).
    Busy,
    /// Its chip has work in flight, but nothing is in this unit's inputs.
    Starved,
    /// It has a result to send, and the FIFO it goes to is full.
    Blocked,
    /// It waits for memory responses (or for room in its memory-request FIFO).
    MemWait,
    /// Its chip has no tile in flight and none is coming.
    #[default]
    Idle,
}

impl UnitState {
    pub const ALL: [UnitState; 5] = [
        UnitState::Busy,
        UnitState::Starved,
        UnitState::Blocked,
        UnitState::MemWait,
        UnitState::Idle,
    ];

    pub fn name(self) -> &'static str {
        match self {
            UnitState::Busy => "busy",
            UnitState::Starved => "starved",
            UnitState::Blocked => "blocked",
            UnitState::MemWait => "mem_wait",
            UnitState::Idle => "idle",
        }
    }
}

/// [cycles] Cycles spent in each state.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StateCounts {
    pub busy: u64,
    pub starved: u64,
    pub blocked: u64,
    pub mem_wait: u64,
    pub idle: u64,
}

impl StateCounts {
    pub fn add(&mut self, state: UnitState, cycles: u64) {
        *self.get_mut(state) += cycles;
    }

    pub fn get(&self, state: UnitState) -> u64 {
        match state {
            UnitState::Busy => self.busy,
            UnitState::Starved => self.starved,
            UnitState::Blocked => self.blocked,
            UnitState::MemWait => self.mem_wait,
            UnitState::Idle => self.idle,
        }
    }

    fn get_mut(&mut self, state: UnitState) -> &mut u64 {
        match state {
            UnitState::Busy => &mut self.busy,
            UnitState::Starved => &mut self.starved,
            UnitState::Blocked => &mut self.blocked,
            UnitState::MemWait => &mut self.mem_wait,
            UnitState::Idle => &mut self.idle,
        }
    }

    pub fn total(&self) -> u64 {
        self.busy + self.starved + self.blocked + self.mem_wait + self.idle
    }

    /// Counts since `earlier` (for trace intervals).
    pub fn since(&self, earlier: &StateCounts) -> StateCounts {
        StateCounts {
            busy: self.busy - earlier.busy,
            starved: self.starved - earlier.starved,
            blocked: self.blocked - earlier.blocked,
            mem_wait: self.mem_wait - earlier.mem_wait,
            idle: self.idle - earlier.idle,
        }
    }
}

/// A unit's states so far: the counts, and the state of the last cycle
/// (which a deadlock report names).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StateRecord {
    pub counts: StateCounts,
    pub last: UnitState,
}

impl StateRecord {
    /// Count one cycle in `state`; returns it.
    pub fn record(&mut self, state: UnitState) -> UnitState {
        self.counts.add(state, 1);
        self.last = state;
        state
    }

    /// Count `cycles` more cycles in the last state (skipped cycles).
    pub fn repeat(&mut self, cycles: u64) {
        self.counts.add(self.last, cycles);
    }
}
