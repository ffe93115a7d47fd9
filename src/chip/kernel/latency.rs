//! Latency distributions: how long memory requests, DRAM queueing, gathers,
//! final-gather rays and tiles took, as histograms (p50, p90, p99, max in
//! `report.json`, a table in `report.md`, `plots/latency.svg`).
//!
//! Recording is cheap because the hot loop records only into plain
//! arrays: a [`LatencyLog`] counts every latency below its linear range
//! in a `Vec<u64>` bucket (an add), and only longer ones go into an
//! `hdrhistogram` (three significant digits). The two are merged into one
//! histogram when the report is made. Every log is a pure function of the
//! simulated cycles, so the distributions are deterministic.
//!
//! What is measured, and where (each hook is one marked line in the unit
//! that sees both ends):
//! * a cache's line requests, hits and misses apart
//!   ([`RequestLatency`], in the engine of the unit above the cache): from
//!   the cycle the unit sent a request (its id carries it) to the cycle it
//!   took the answer. A cache marks the answers of misses (merged misses too)
//!   with [`MISS_BIT`], which the cache that receives a fill clears;
//! * the L2's line requests, hits and misses apart, timed the same way by
//!   the L1s above it: from the cycle an L1 sent a miss below to the cycle
//!   it took the fill (each L1 times its own fills, under [`CACHE_BELOW`];
//!   [`crate::chip::observers::distributions::reports`] names them after the cache below and merges the L1s', and
//!   drops them where the DRAM is below);
//! * the fixed DRAM's queueing delay ([`QueueDelay`]): from a request's
//!   admission into the DRAM queue to the start of its transfer on the bus;
//! * DRAMsim3's queueing delay ([`DramsimQueueDelay`]), reads only: from a
//!   request's entry into DRAMsim3 to the DRAM clock its first read command
//!   issued in (its answer's clock less the part's read delay);
//! * the controller's requests ([`MessageLatency`]): eye rays, caustic and
//!   importance gathers and final-gather rays, from the cycle the
//!   controller sent one to the cycle it took its answer (a final-gather
//!   ray's answer is its indirect gather's result, or its miss);
//! * indirect gathers ([`IndirectLatency`], in the photon gatherer): from
//!   the secondary hit's entry into the hashed-reordering queues to the
//!   start of its gather, and to the send of its result;
//! * tiles ([`TileLatency`], in the host): from the host handing a tile to
//!   a chip to the host taking it back.

use std::collections::VecDeque;

use hdrhistogram::Histogram;
use schemars::JsonSchema;
use serde::Serialize;

/// Bits of a memory request id that hold the context (the cycle the
/// request was sent in is above them, and [`MISS_BIT`]
/// above that).
pub const CONTEXT_BITS: u32 = 20;

/// Set in a memory answer's id by a cache that answers through a line
/// fill (a miss or a merged miss); the requesting engine reads it, and a
/// cache receiving a fill from below clears it.
pub const MISS_BIT: u64 = 1 << 63;

/// [cycles] Latencies below this are counted in [`LatencyLog::linear`].
pub const LINEAR_CYCLES: usize = 2048;

/// One latency distribution, in cycles.
#[derive(Clone, Debug)]
pub struct LatencyLog {
    /// Counts of each latency below its length (empty for logs recorded
    /// rarely, which go straight to the histogram).
    linear: Vec<u64>,
    /// Everything at or above the linear range.
    tail: Histogram<u64>,
    /// [cycles] The longest recorded in the tail, exactly (the histogram
    /// keeps three significant digits).
    tail_max: u64,
}

impl Default for LatencyLog {
    fn default() -> Self {
        LatencyLog::new(0)
    }
}

impl LatencyLog {
    /// A log counting latencies below `linear` cycles in plain buckets.
    pub fn new(linear: usize) -> Self {
        LatencyLog {
            linear: vec![0; linear],
            tail: Histogram::new(3).expect("3 significant digits are valid"),
            tail_max: 0,
        }
    }

    /// Record one latency of `cycles`.
    #[inline(always)]
    pub fn record(&mut self, cycles: u64) {
        match self.linear.get_mut(cycles as usize) {
            Some(n) => *n += 1,
            None => {
                record_n(&mut self.tail, cycles, 1);
                self.tail_max = self.tail_max.max(cycles);
            }
        }
    }

    /// Add `other`'s samples to this log.
    pub fn merge(&mut self, other: &LatencyLog) {
        if self.linear.len() < other.linear.len() {
            self.linear.resize(other.linear.len(), 0);
        }
        for (n, &m) in self.linear.iter_mut().zip(&other.linear) {
            *n += m;
        }
        self.tail
            .add(&other.tail)
            .expect("histograms of one precision that resize");
        self.tail_max = self.tail_max.max(other.tail_max);
    }

    /// The whole distribution as one histogram.
    pub fn histogram(&self) -> Histogram<u64> {
        let mut h = self.tail.clone();
        for (v, &n) in self.linear.iter().enumerate() {
            if n > 0 {
                record_n(&mut h, v as u64, n);
            }
        }
        h
    }

    pub fn summary(&self) -> LatencySummary {
        let mut s = LatencySummary::of(&self.histogram());
        let linear_max = self.linear.iter().rposition(|&n| n > 0).unwrap_or(0) as u64;
        if s.count > 0 {
            // A percentile is its bucket's highest value: never above the max.
            s.max_cycles = self.tail_max.max(linear_max);
            s.p50_cycles = s.p50_cycles.min(s.max_cycles);
            s.p90_cycles = s.p90_cycles.min(s.max_cycles);
            s.p99_cycles = s.p99_cycles.min(s.max_cycles);
        }
        s
    }
}

/// Record `n` samples of `v`, growing the histogram's range as needed (a
/// `saturating_record` would clip to the current range).
fn record_n(h: &mut Histogram<u64>, v: u64, n: u64) {
    if h.record_n(v, n).is_err() {
        h.saturating_record_n(v, n);
    }
}

/// p50, p90, p99 and max of a distribution, in cycles.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, JsonSchema)]
pub struct LatencySummary {
    /// [samples] Latencies recorded.
    pub count: u64,
    /// [cycles] Mean latency.
    pub mean_cycles: f64,
    /// [cycles] Median: half the samples took at most this.
    pub p50_cycles: u64,
    /// [cycles] 90th percentile.
    pub p90_cycles: u64,
    /// [cycles] 99th percentile.
    pub p99_cycles: u64,
    /// [cycles] The longest.
    pub max_cycles: u64,
}

impl LatencySummary {
    /// The summary of `h` (values exact to three significant digits).
    pub fn of(h: &Histogram<u64>) -> Self {
        if h.is_empty() {
            return LatencySummary::default();
        }
        LatencySummary {
            count: h.len(),
            mean_cycles: h.mean(),
            p50_cycles: h.value_at_quantile(0.5),
            p90_cycles: h.value_at_quantile(0.9),
            p99_cycles: h.value_at_quantile(0.99),
            max_cycles: h.max(),
        }
    }
}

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

/// The unit name under which a cache reports the latencies of its own
/// fills: the hits and misses of the cache below it, which [`reports`]
/// names (or drops, when the DRAM is below) in
/// [`crate::chip::observers::distributions::reports`].
pub const CACHE_BELOW: &str = "(the cache below)";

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

/// One distribution of `report.json`'s `latencies`.
#[derive(Clone, Debug, Serialize, JsonSchema)]
pub struct LatencyReport {
    /// The chip; `null` for the host's tiles (all chips).
    pub chip: Option<u32>,
    /// Whose latency: `ray_cache`, `photon_cache`, `l2` (their line
    /// requests, as the unit or cache above sent them), `dram`,
    /// `controller`, `photon_gatherer`, `host`.
    pub name: &'static str,
    /// Of what: `hits`, `misses` (a cache's), `queue` (the DRAM's queueing
    /// delay), `eye_rays`, `caustic_gathers`, `importance_gathers`,
    /// `final_gather_rays` (the controller's), `hash_queue`,
    /// `indirect_gathers` (the photon gatherer's), `tiles` (the host's).
    pub of: &'static str,
    #[serde(flatten)]
    pub summary: LatencySummary,
}

/// `(unit, what, log)`: the distributions one unit keeps.
pub type UnitLatencies<'a> = Vec<(&'static str, &'static str, &'a LatencyLog)>;

/// A sentence on the bottleneck unit's memory latencies, if it has a cache
/// whose requests were measured: how long its hits and misses take, how
/// the L2 (if there is one) answers the L1s' misses, and how much of the
/// misses' time the DRAM queue adds.
pub fn bottleneck_note(
    latencies: &[LatencyReport],
    chip: Option<u32>,
    cache: &str,
) -> Option<String> {
    let find = |unit: &str, what: &str| {
        latencies
            .iter()
            .find(|l| l.chip == chip && l.name == unit && l.of == what && l.summary.count > 0)
    };
    let misses = find(cache, "misses")?;
    let hits = find(cache, "hits");
    let queue = find("dram", "queue");
    let mut s = format!(
        "Its {} misses take {} cycles at the median and {} at p99 (max {})",
        cache, misses.summary.p50_cycles, misses.summary.p99_cycles, misses.summary.max_cycles
    );
    if let Some(h) = hits {
        s.push_str(&format!(
            ", its hits {} at the median and {} at p99",
            h.summary.p50_cycles, h.summary.p99_cycles
        ));
    }
    if let (Some(h), Some(m)) = (find("l2", "hits"), find("l2", "misses")) {
        let share = m.summary.count as f64 / (h.summary.count + m.summary.count) as f64;
        s.push_str(&format!(
            "; the l2 answers the L1s' misses in {} cycles at the median when it hits and {} when \
             it misses ({:.0}% of them)",
            h.summary.p50_cycles,
            m.summary.p50_cycles,
            100.0 * share
        ));
    }
    if let Some(q) = queue {
        s.push_str(&format!(
            "; DRAM requests queue {} cycles at the median and {} at p99",
            q.summary.p50_cycles, q.summary.p99_cycles
        ));
    }
    s.push('.');
    Some(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_and_tail_merge_into_one_distribution() {
        let mut log = LatencyLog::new(16);
        for v in 0..10 {
            log.record(v);
        }
        log.record(1000);
        log.record(123_456);
        let s = log.summary();
        assert_eq!(s.count, 12);
        assert_eq!(s.p50_cycles, 5);
        // The max exactly, however long.
        assert_eq!(s.max_cycles, 123_456);
    }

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
    fn merged_logs_hold_both_samples() {
        let (mut a, mut b) = (LatencyLog::new(8), LatencyLog::new(8));
        a.record(3);
        a.record(5000);
        b.record(3);
        b.record(7);
        b.record(90_000);
        a.merge(&b);
        let s = a.summary();
        assert_eq!((s.count, s.p50_cycles, s.max_cycles), (5, 7, 90_000));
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
