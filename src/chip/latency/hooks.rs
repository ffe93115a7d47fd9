//! The recording hooks, each kept by the unit that sees both ends of what
//! it times: line requests, the DRAM queues, indirect gathers, the
//! controller's messages, the tiles.

use std::collections::VecDeque;

use super::log::{LINEAR_CYCLES, LatencyLog};
use crate::chip::unit::FlowPhase;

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

    /// [DRAM clocks] The read delay of `part`, as DRAMsim3 computes it:
    /// `AL + CL` and the burst's clocks.
    pub fn read_delay_of(part: &crate::chip::dram_parts::PartSpec) -> u64 {
        let timing = |key: &str| {
            part.timing
                .iter()
                .find(|t| t.0 == key)
                .map_or(0, |t| t.1 as u64)
        };
        timing("AL") + timing("CL") + part.burst_clocks()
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

    /// A step of request `id` (what the flow marks record).
    pub fn mark(&mut self, cycle: u64, id: u64, phase: FlowPhase, what: &'static str) {
        match phase {
            FlowPhase::Start => {
                self.sent.insert(id, cycle);
            }
            FlowPhase::End => {
                if let Some(sent) = self.sent.remove(&id)
                    && let Some(k) = Self::kind(what)
                {
                    self.logs[k].record(cycle - sent);
                }
            }
            FlowPhase::Step => {}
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
    use crate::chip::latency::CACHE_BELOW;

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
        m.mark(5, 1, FlowPhase::Start, "eye ray");
        m.mark(6, 3, FlowPhase::Start, "caustic gather");
        m.mark(9, 3, FlowPhase::End, "caustic gather");
        m.mark(20, 1, FlowPhase::End, "eye ray");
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

    /// An L1 (channels 0 above, 1 below) over an L2 (1 above, 2 below) over
    /// the fixed DRAM: the L1 times its fills as the L2's hits and misses.
    #[test]
    fn an_l1_times_the_l2_below_it() {
        use crate::chip::arbiter::Policy;
        use crate::chip::memory::{Cache, CacheParams, CachePort, Dram, DramParams, DramPort};
        use crate::chip::messages::MemRequest;
        use crate::chip::unit::Unit;
        let params = |size_bytes| CacheParams {
            size_bytes,
            line_bytes: 64,
            ways: 2,
            hit_cycles: 3,
            mshrs: 4,
            ports: 1,
        };
        let port = |channel| vec![CachePort { channel }];
        let mut l1 = Cache::new("l1", 0, params(1024), port(0), 1, Policy::RoundRobin);
        let mut l2 = Cache::new("l2", 0, params(8192), port(1), 2, Policy::RoundRobin);
        let dram_port = vec![DramPort {
            name: "l2",
            channel: 2,
        }];
        let dram_params = DramParams {
            bytes_per_cycle: 16.0,
            latency_cycles: 20,
            queue: 8,
        };
        let mut dram = Dram::new(0, dram_params, dram_port, Policy::RoundRobin);
        let mut links = crate::chip::unit::Links::single_chip(8, 3);
        let bench = crate::chip::testing::Bench::new(&[]);
        let world = bench.world();
        let read = |address| MemRequest {
            id: 0,
            address,
            bytes: 64,
            kind: crate::memory::DataKind::KdNode,
            write: false,
        };
        // Line 0, then lines 8 and 16 of its L1 set (two ways) evict it
        // from the L1 but not the L2; then line 0 again, an L2 hit.
        let reads = [0, 512, 1024, 0];
        for (i, &address) in reads.iter().enumerate() {
            let start = 1000 * i as u64;
            links.chips[0].mem_requests[0]
                .push(start, read(address))
                .unwrap();
            for now in start..start + 1000 {
                l1.tick(now, &mut links, &world);
                l2.tick(now, &mut links, &world);
                dram.tick(now, &mut links, &world);
                let _ = links.chips[0].mem_responses[0].pop(now);
            }
        }
        let logs = l1.latencies();
        let summary = |what: &str| {
            let (unit, _, log) = logs.iter().find(|l| l.1 == what).unwrap();
            assert_eq!(*unit, CACHE_BELOW);
            log.summary()
        };
        // Sent below at 1, the L2 takes it at 2 and misses to the DRAM at 3:
        // bus 3..7, data at 27, the L2's fill at 28, its answer at 31, read
        // by the L1 at 32. An L2 hit: the L2 takes it a cycle after the
        // send and answers 3 later, read the cycle after that.
        let (misses, hits) = (summary("misses"), summary("hits"));
        assert_eq!(
            (misses.count, misses.max_cycles, misses.p50_cycles),
            (3, 31, 31)
        );
        assert_eq!((hits.count, hits.max_cycles), (1, 5));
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
