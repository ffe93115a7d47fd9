//! The recording hooks, each kept by the unit that sees both ends of what
//! it times: line requests, the DRAM queues, indirect gathers, the
//! controller's messages, the tiles.

use std::collections::VecDeque;

use super::log::{LINEAR_CYCLES, LatencyLog};

/// Bits of a memory request id that hold the context (the cycle the
/// request was sent in is above them, and [`MISS_BIT`]
/// above that).
pub const CONTEXT_BITS: u32 = 20;

/// Set in a memory answer's id by a cache that answers through a line
/// fill (a miss or a merged miss); the requesting engine reads it, and a
/// cache receiving a fill from below clears it.
pub const MISS_BIT: u64 = 1 << 63;

/// The latencies of an engine's line requests, hits and misses apart.
#[derive(Clone, Debug)]
pub struct RequestLatency {
    pub hits: LatencyLog,
    pub misses: LatencyLog,
}

impl Default for RequestLatency {
    fn default() -> Self {
        Self::new()
    }
}

impl RequestLatency {
    pub fn new() -> Self {
        RequestLatency {
            hits: LatencyLog::new(LINEAR_CYCLES),
            misses: LatencyLog::new(LINEAR_CYCLES),
        }
    }

    /// The answer `id` was taken in cycle `now`; the engine's request ids
    /// carry the cycle they were sent in above the context's bits.
    #[inline(always)]
    pub fn arrive(&mut self, id: u64, now: u64) {
        let sent = (id & !MISS_BIT) >> CONTEXT_BITS;
        self.record(now - sent, id);
    }

    /// [`RequestLatency::record`] in a call of its own, for a caller that
    /// records rarely (a cache's fills) and whose hot loop it would bloat.
    #[inline(never)]
    pub fn record_out_of_line(&mut self, cycles: u64, answer_id: u64) {
        self.record(cycles, answer_id);
    }

    /// A request answered after `cycles`; `answer_id` is its answer's id,
    /// whose [`MISS_BIT`] says whether the cache answered it through a fill.
    #[inline(always)]
    pub fn record(&mut self, cycles: u64, answer_id: u64) {
        if answer_id & MISS_BIT == 0 {
            self.hits.record(cycles);
        } else {
            self.misses.record(cycles);
        }
    }
}

/// The DRAM queue's delay, per port: the admission cycles of the requests
/// queued, in order (each port's queue is first in, first out).
#[derive(Clone, Debug)]
pub struct QueueDelay {
    admitted: Vec<VecDeque<u64>>,
    pub log: LatencyLog,
}

impl QueueDelay {
    pub fn new(ports: usize) -> Self {
        QueueDelay {
            admitted: vec![VecDeque::new(); ports],
            log: LatencyLog::new(LINEAR_CYCLES),
        }
    }

    /// A request of `port` entered the queue in cycle `now`.
    #[inline(always)]
    pub fn admit(&mut self, port: usize, now: u64) {
        self.admitted[port].push_back(now);
    }

    /// The oldest request of `port` starts its transfer in cycle `start`.
    #[inline(always)]
    pub fn grant(&mut self, port: usize, start: u64) {
        if let Some(at) = self.admitted[port].pop_front() {
            self.log.record(start - at);
        }
    }
}

/// DRAMsim3's queueing delay of reads: per request (by its slot in the
/// unit), the chip cycle it entered DRAMsim3 in, until its first burst
/// completes. DRAMsim3 completes a read `read_delay` DRAM clocks after it
/// issues its read command (`AL + CL` plus the burst's clocks), so that
/// completion dates the command exactly: the delay is from the entry to
/// the chip cycle whose DRAM clocks hold the command. It covers the wait
/// for other requests and for the bank (a precharge and an activate when
/// the row is not open). Writes are not timed: DRAMsim3 acknowledges a
/// write as it takes it and drains it later.
#[derive(Clone, Debug)]
pub struct DramsimQueueDelay {
    /// Per slot: the chip cycle its read entered, until its first burst is done.
    entered: Vec<Option<u64>>,
    /// [DRAM clocks] From a read command to its data's end.
    read_delay: u64,
    /// [1/2^clock_shift DRAM clocks] DRAM clocks per chip cycle.
    clocks_per_cycle: u64,
    clock_shift: u32,
    pub log: LatencyLog,
}

impl DramsimQueueDelay {
    /// For a DRAM whose clocks per chip cycle are `clocks_per_cycle` in
    /// fixed point of `clock_shift` fraction bits, and whose reads
    /// complete `read_delay` clocks after their command.
    pub fn new(read_delay: u64, clocks_per_cycle: u64, clock_shift: u32) -> Self {
        DramsimQueueDelay {
            entered: Vec::new(),
            read_delay,
            clocks_per_cycle,
            clock_shift,
            log: LatencyLog::new(LINEAR_CYCLES),
        }
    }

    /// The request in `slot` entered DRAMsim3 in chip cycle `now`.
    #[inline]
    pub fn enter(&mut self, slot: usize, now: u64, write: bool) {
        if self.entered.len() <= slot {
            self.entered.resize(slot + 1, None);
        }
        self.entered[slot] = (!write).then_some(now);
    }

    /// A burst of the request in `slot` completed in DRAM clock `clock`.
    #[inline]
    pub fn burst_done(&mut self, slot: usize, clock: u64) {
        if let Some(at) = self.entered.get_mut(slot).and_then(Option::take) {
            let command = clock.saturating_sub(self.read_delay);
            // A read answered from DRAMsim3's write buffer has no command.
            self.log.record(self.cycle_of(command).saturating_sub(at));
        }
    }

    /// The chip cycle whose DRAM clocks hold clock `clock`: the last cycle
    /// `c` with `c * clocks_per_cycle >> clock_shift <= clock`.
    fn cycle_of(&self, clock: u64) -> u64 {
        let bound =
            ((clock as u128 + 1) << self.clock_shift).div_ceil(self.clocks_per_cycle as u128);
        (bound - 1) as u64
    }
}

/// Cycles by request id. Ids are distinct counters, so a multiply spreads
/// them well enough, at a fraction of the default hasher's cost.
type IdMap = std::collections::HashMap<u64, u64, std::hash::BuildHasherDefault<IdHasher>>;

#[derive(Default)]
struct IdHasher(u64);

impl std::hash::Hasher for IdHasher {
    fn finish(&self) -> u64 {
        self.0
    }

    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 ^ b as u64).wrapping_mul(0x100_0000_01b3);
        }
    }

    fn write_u64(&mut self, id: u64) {
        // An odd multiplier: the low bits (the bucket) stay distinct for
        // distinct ids, and the high bits (the map's tags) mix all of them.
        self.0 = id.wrapping_mul(0x9e37_79b9_7f4a_7c15);
    }
}

/// Indirect gathers in the photon gatherer, by their secondary hit's id:
/// the cycle each entered the hashed-reordering queues (recorded per
/// gather, not per line, so a map is cheap enough; it is never iterated,
/// so its order cannot reach an output).
#[derive(Clone, Debug)]
pub struct IndirectLatency {
    entered: IdMap,
    /// From the entry into the hash queues to the start of the gather.
    pub hash_queue: LatencyLog,
    /// From the entry into the hash queues to the send of the result.
    pub gathers: LatencyLog,
}

impl Default for IndirectLatency {
    fn default() -> Self {
        IndirectLatency {
            entered: Default::default(),
            hash_queue: LatencyLog::new(LINEAR_CYCLES),
            gathers: LatencyLog::new(LINEAR_CYCLES),
        }
    }
}

impl IndirectLatency {
    // Out of line, each: once per gather, and kept out of the gatherer's tick.

    /// Secondary hit `id` entered its hash queue in cycle `now`.
    #[inline(never)]
    pub fn enter(&mut self, id: u64, now: u64) {
        self.entered.insert(id, now);
    }

    /// Its gather started in cycle `now`.
    #[inline(never)]
    pub fn start(&mut self, id: u64, now: u64) {
        if let Some(&at) = self.entered.get(&id) {
            self.hash_queue.record(now - at);
        }
    }

    /// Its result was sent in cycle `now`.
    #[inline(never)]
    pub fn finish(&mut self, id: u64, now: u64) {
        if let Some(at) = self.entered.remove(&id) {
            self.gathers.record(now - at);
        }
    }
}

/// The kinds of request the controller sends and waits for.
pub const MESSAGE_KINDS: [(&str, &str); 4] = [
    ("eye ray", "eye_rays"),
    ("caustic gather", "caustic_gathers"),
    ("importance gather", "importance_gathers"),
    ("final-gather ray", "final_gather_rays"),
];

/// The controller's requests by kind ([`MESSAGE_KINDS`]): the send cycle
/// of every request in flight, by id, and each kind's latencies (recorded
/// per request, not per line, so a map is cheap enough; it is never
/// iterated, so its order cannot reach an output).
#[derive(Clone, Debug, Default)]
pub struct MessageLatency {
    sent: IdMap,
    pub logs: [LatencyLog; 4],
}

impl MessageLatency {
    fn kind(what: &str) -> Option<usize> {
        MESSAGE_KINDS.iter().position(|k| k.0 == what)
    }

    /// Request `id` was sent in cycle `cycle`.
    pub fn start(&mut self, cycle: u64, id: u64) {
        self.sent.insert(id, cycle);
    }

    /// The answer to request `id`, of kind `what`, was taken in cycle `cycle`.
    pub fn end(&mut self, cycle: u64, id: u64, what: &str) {
        if let Some(sent) = self.sent.remove(&id)
            && let Some(k) = Self::kind(what)
        {
            self.logs[k].record(cycle - sent);
        }
    }
}

/// Tiles from the host's hand-out to their return.
#[derive(Clone, Debug, Default)]
pub struct TileLatency {
    /// Per tile (in hand-out order): the cycle it was handed out.
    assigned: Vec<u64>,
    pub log: LatencyLog,
}

impl TileLatency {
    /// Tile `tile` (its index in hand-out order) went to a chip in cycle `now`.
    pub fn assign(&mut self, tile: usize, now: u64) {
        if self.assigned.len() <= tile {
            self.assigned.resize(tile + 1, 0);
        }
        self.assigned[tile] = now;
    }

    /// Tile `tile` came back in cycle `now`.
    pub fn finish(&mut self, tile: usize, now: u64) {
        if let Some(&at) = self.assigned.get(tile) {
            self.log.record(now - at);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_request_is_a_hit_or_a_miss_by_its_answer() {
        let mut r = RequestLatency::new();
        // Context 1's request sent at 11 answered at 14; context 0's, sent
        // at 10, answered at 60 through a fill.
        r.arrive(11 << CONTEXT_BITS | 1, 14);
        r.arrive((10 << CONTEXT_BITS) | MISS_BIT, 60);
        assert_eq!(r.hits.summary().max_cycles, 3);
        assert_eq!(r.misses.summary().max_cycles, 50);
    }

    #[test]
    fn messages_are_timed_by_id_and_kind() {
        let mut m = MessageLatency::default();
        m.start(5, 1);
        m.start(6, 3);
        m.end(9, 3, "caustic gather");
        m.end(20, 1, "eye ray");
        assert_eq!(m.logs[0].summary().max_cycles, 15);
        assert_eq!(m.logs[1].summary().max_cycles, 3);
        // Every request answered: the window is empty.
        assert!(m.sent.is_empty());
    }

    #[test]
    fn dramsim3_reads_wait_until_their_command() {
        // Half a DRAM clock per chip cycle (32.32 fixed point): clock k runs
        // in chip cycle 2k + 1; reads complete 15 clocks after their command.
        let mut q = DramsimQueueDelay::new(15, 1 << 31, 32);
        assert_eq!((q.cycle_of(0), q.cycle_of(3)), (1, 7));
        // A read entering in cycle 2 whose first of two bursts completes at
        // clock 30 (command at clock 15, chip cycle 31); its second burst
        // adds nothing. A write is not timed.
        q.enter(1, 2, false);
        q.burst_done(1, 30);
        q.burst_done(1, 31);
        q.enter(0, 4, true);
        q.burst_done(0, 6);
        // A read served from the write buffer has no command: no wait.
        q.enter(0, 8, false);
        q.burst_done(0, 5);
        let s = q.log.summary();
        assert_eq!((s.count, s.max_cycles, s.p50_cycles), (2, 29, 0));
    }

    #[test]
    fn an_indirect_gather_is_timed_from_its_hash_queue() {
        let mut g = IndirectLatency::default();
        g.enter(7, 10);
        g.enter(8, 11);
        g.start(8, 12);
        g.start(7, 40);
        g.finish(8, 50);
        g.finish(7, 100);
        assert_eq!(g.hash_queue.summary().max_cycles, 30);
        assert_eq!(g.gathers.summary().max_cycles, 90);
        assert_eq!(g.gathers.summary().count, 2);
        assert!(g.entered.is_empty());
    }

    #[test]
    fn the_dram_queue_is_first_in_first_out_per_port() {
        let mut q = QueueDelay::new(2);
        q.admit(0, 1);
        q.admit(1, 2);
        q.admit(0, 3);
        q.grant(1, 2);
        q.grant(0, 5);
        q.grant(0, 9);
        let s = q.log.summary();
        assert_eq!((s.count, s.max_cycles), (3, 6));
    }
}
