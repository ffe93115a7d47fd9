//! A chip's set-associative caches, joined to the units above and to the
//! level below by bounded memory channels (a request FIFO and a response
//! FIFO); the DRAM below is [`crate::chip::memory::dram`].
//!
//! Modelled: tags, LRU replacement, a limit on outstanding line fills
//! (MSHRs, with merging of requests to a line already being filled), a
//! number of requests accepted per cycle, and an [`Arbiter`] between the
//! ports of a shared cache. Abstracted away: banks and write-back traffic
//! (the caches hold read-only scene and photon data; the controller's
//! frame-buffer writes bypass them).
//!
//! Timing contract (tested exactly), with every channel one cycle long:
//! * a hit accepted in cycle `t` is answered in cycle `t + hit_cycles`;
//! * a miss accepted in cycle `t` reaches the level below at `t + 1`; its
//!   fill reaches the cache one cycle after the level below answers, and
//!   the answer leaves `hit_cycles` after that ([`crate::chip::memory::dram`] has
//!   the DRAM's part).

use std::collections::VecDeque;

use crate::chip::kernel::answers::AnswerSink;
use crate::chip::kernel::arbiter::{Arbiter, Policy};
use crate::chip::kernel::fifo::Fifo;
pub use crate::chip::kernel::memory_probe::CacheStats;
use crate::chip::kernel::state::UnitState;
use crate::chip::kernel::unit::{Channel, Links, Probe, Role, Tick, Unit, UnitCore};
use crate::chip::messages::{MemRequest, MemResponse};
use crate::chip::world::World;
use crate::memory::TagStore;

/// Geometry and timing of one cache.
#[derive(Clone, Copy, Debug)]
pub struct CacheParams {
    pub size_bytes: u64,
    pub line_bytes: u32,
    pub ways: u32,
    pub hit_cycles: u32,
    pub mshrs: u32,
    /// [requests/cycle] Requests accepted per cycle (banks).
    pub ports: u32,
}

/// A requester above a cache: where its requests come from and its answers go.
#[derive(Clone, Copy, Debug)]
pub struct CachePort {
    pub channel: Channel,
}

/// A line fill the cache is waiting for, and the requests waiting on it.
struct Mshr {
    line: u64,
    /// `(port, request id)`.
    waiters: Vec<(u8, u64)>,
    sent: u64, // latency hook: the cycle its miss went below
}

/// Why a request could not be taken this cycle.
enum Refusal {
    NoMshr,
    BelowFull,
}

pub struct Cache {
    chip: usize,
    params: CacheParams,
    line_shift: u32,
    tags: TagStore,
    mshrs: Vec<Mshr>,
    /// Emptied waiter lists of finished fills, reused (no allocation per miss).
    spare_waiters: Vec<Vec<(u8, u64)>>,
    /// `(cycle, port, request id)` of answers not yet delivered. Every answer
    /// is due `hit_cycles` after the cycle it was decided in, so the queue
    /// is in time order.
    responses: VecDeque<(u64, u8, u64)>,
    /// On the fused answer path (its answers in the links' [`crate::chip::kernel::answers::AnswerQueue`]
    /// instead of `responses`): the queue's next due cycle and its answers
    /// not yet sent, as of the last tick.
    fused: Option<(Option<u64>, usize)>,
    up: Vec<CachePort>,
    down: Channel,
    arbiter: Arbiter,
    /// Per-cycle counters of the last tick, repeated by [`Unit::repeat_last`].
    last_waits: (bool, bool),
    core: UnitCore,
    pub stats: CacheStats,
    fill_latency: crate::chip::kernel::latency::RequestLatency, // latency hook
}

impl Cache {
    /// A cache of chip `chip` serving the channels `up`, missing into `down`.
    pub fn new(
        name: &'static str,
        chip: usize,
        params: CacheParams,
        up: Vec<CachePort>,
        down: Channel,
        policy: Policy,
    ) -> Self {
        assert!(params.line_bytes.is_power_of_two(), "validated line size");
        let arbiter = Arbiter::new(policy, up.len());
        Cache {
            chip,
            params,
            line_shift: params.line_bytes.trailing_zeros(),
            tags: TagStore::new(params.size_bytes, params.line_bytes, params.ways),
            mshrs: Vec::new(),
            spare_waiters: Vec::new(),
            responses: VecDeque::new(),
            fused: None,
            up,
            down,
            arbiter,
            last_waits: (false, false),
            core: UnitCore::new(name, Role::Cache),
            stats: CacheStats::default(),
            fill_latency: crate::chip::kernel::latency::RequestLatency::new(), // latency hook
        }
    }

    /// Look `request` (from `port`) up, sending a miss below; a hit's
    /// answer goes to `answers`.
    #[inline]
    fn accept(
        &mut self,
        now: u64,
        port: u8,
        request: MemRequest,
        below: &mut Fifo<MemRequest>,
        answers: &mut impl AnswerSink,
    ) -> Result<(), Refusal> {
        let line = request.address >> self.line_shift;
        if self.tags.lookup(line) {
            self.stats.hits += 1;
            answers.answer(now + self.params.hit_cycles as u64, port, request.id);
        } else if let Some(m) = self.mshrs.iter_mut().find(|m| m.line == line) {
            self.stats.merged_misses += 1;
            m.waiters.push((port, request.id));
        } else if self.mshrs.len() >= self.params.mshrs as usize {
            return Err(Refusal::NoMshr);
        } else if below.is_full() {
            return Err(Refusal::BelowFull);
        } else {
            self.stats.misses += 1;
            let mut waiters = self.spare_waiters.pop().unwrap_or_default();
            waiters.push((port, request.id));
            self.mshrs.push(Mshr {
                line,
                waiters,
                sent: now,
            });
            let miss = MemRequest {
                id: line,
                address: line << self.line_shift,
                bytes: self.params.line_bytes,
                kind: request.kind,
                write: false,
            };
            below.push(now, miss).expect("checked not full");
        }
        Ok(())
    }

    /// The fill `id` (its line, and [`crate::chip::kernel::latency::MISS_BIT`] if
    /// the cache below missed) arrived in cycle `now`; its waiters' answers
    /// go to `answers`.
    fn fill(&mut self, now: u64, id: u64, answers: &mut impl AnswerSink) {
        let line = id & !crate::chip::kernel::latency::MISS_BIT;
        let at = self
            .mshrs
            .iter()
            .position(|m| m.line == line)
            .expect("a fill answers an MSHR");
        let mut m = self.mshrs.swap_remove(at);
        self.fill_latency.record_out_of_line(now - m.sent, id); // latency hook
        self.tags.install(line);
        self.stats.fills += 1;
        for &(port, id) in &m.waiters {
            let id = id | crate::chip::kernel::latency::MISS_BIT; // latency hook: answered by a fill
            answers.answer(now + self.params.hit_cycles as u64, port, id);
        }
        m.waiters.clear();
        self.spare_waiters.push(m.waiters);
    }

    /// Accept up to `ports` requests from the only requester, in order;
    /// returns the refusal that stopped it, if one did.
    #[inline]
    fn accept_from_one(
        &mut self,
        now: u64,
        upper: &mut Fifo<MemRequest>,
        below: &mut Fifo<MemRequest>,
        answers: &mut impl AnswerSink,
        moved: &mut bool,
    ) -> Option<Refusal> {
        for _ in 0..self.params.ports {
            let request = *upper.peek(now)?;
            if let Err(refusal) = self.accept(now, 0, request, below, answers) {
                return Some(refusal);
            }
            upper.pop(now);
            self.arbiter.served(0);
            *moved = true;
        }
        None
    }

    /// Accept up to `ports` requests from the channels above, arbitrated.
    fn accept_arbitrated(
        &mut self,
        now: u64,
        requests: &mut [Fifo<MemRequest>],
        answers: &mut impl AnswerSink,
        moved: &mut bool,
    ) -> Option<Refusal> {
        for _ in 0..self.params.ports {
            let up = &self.up;
            let port = self
                .arbiter
                .choose(|p| requests[up[p].channel].peek(now).is_some())?;
            let channel = self.up[port].channel;
            let request = *requests[channel].peek(now).expect("chosen");
            let (upper, below) = pick_two(requests, channel, self.down);
            if let Err(refusal) = self.accept(now, port as u8, request, below, answers) {
                return Some(refusal);
            }
            upper.pop(now);
            self.arbiter.served(port);
            *moved = true;
        }
        None
    }
}

impl Unit for Cache {
    fn core(&self) -> &UnitCore {
        &self.core
    }

    fn core_mut(&mut self) -> &mut UnitCore {
        &mut self.core
    }

    /// Take fills, deliver due answers, then accept up to `ports` requests
    /// from the channels above (arbitrated).
    fn tick(&mut self, now: u64, links: &mut Links, _world: &World) -> Tick {
        let active = links.chip_active(self.chip);
        let ch = &mut links.chips[self.chip];
        let mut moved = false;
        let mut blocked = false;
        let refusal = if let [only] = self.up[..]
            && let Some(answers) = &mut ch.answers[only.channel]
        {
            // The fused answer path (see `crate::chip::kernel::answers`).
            while let Some(fill) = ch.mem_responses[self.down].pop(now) {
                self.fill(now, fill.id, answers);
                moved = true;
            }
            let (sent, refused) = answers.send_due(now);
            moved |= sent;
            blocked |= refused;
            let (upper, below) = pick_two(&mut ch.mem_requests, only.channel, self.down);
            let refusal = self.accept_from_one(now, upper, below, answers, &mut moved);
            self.fused = Some((answers.next_due(now), answers.queued()));
            refusal
        } else {
            let mut responses = std::mem::take(&mut self.responses);
            while let Some(fill) = ch.mem_responses[self.down].pop(now) {
                self.fill(now, fill.id, &mut responses);
                moved = true;
            }
            while let Some(&(cycle, port, id)) = responses.front() {
                if cycle > now {
                    break;
                }
                let out = &mut ch.mem_responses[self.up[port as usize].channel];
                if out.push(now, MemResponse { id }).is_err() {
                    blocked = true;
                    break;
                }
                responses.pop_front();
                moved = true;
            }
            let refusal = if let [only] = self.up[..] {
                // One requester (every L1): no arbitration to do.
                let (upper, below) = pick_two(&mut ch.mem_requests, only.channel, self.down);
                self.accept_from_one(now, upper, below, &mut responses, &mut moved)
            } else {
                self.accept_arbitrated(now, &mut ch.mem_requests, &mut responses, &mut moved)
            };
            self.responses = responses;
            refusal
        };
        let (mut no_mshr, mut below_full) = (false, false);
        match refusal {
            Some(Refusal::NoMshr) => no_mshr = true,
            Some(Refusal::BelowFull) => below_full = true,
            None => {}
        }
        self.stats.mshr_full_cycles += no_mshr as u64;
        self.stats.below_full_cycles += below_full as u64;
        self.last_waits = (no_mshr, below_full);
        let state = if moved {
            UnitState::Busy
        } else if blocked || below_full {
            UnitState::Blocked
        } else if !self.mshrs.is_empty() || no_mshr {
            UnitState::MemWait
        } else if active {
            UnitState::Starved
        } else {
            UnitState::Idle
        };
        self.core.record(state, moved)
    }

    fn repeat_counters(&mut self, cycles: u64) {
        self.stats.mshr_full_cycles += self.last_waits.0 as u64 * cycles;
        self.stats.below_full_cycles += self.last_waits.1 as u64 * cycles;
    }

    fn next_event(&self, now: u64) -> Option<u64> {
        match self.fused {
            // As of its last tick; only the cache adds answers to send.
            Some((next_due, _)) => next_due.filter(|&c| c > now),
            None => self.responses.front().map(|r| r.0).filter(|&c| c > now),
        }
    }

    fn probe(&self) -> Probe {
        Probe {
            states: self.core.states.counts,
            cache: Some((self.stats, self.params.size_bytes)),
            ..Probe::default()
        }
    }

    fn cache_channels(&self) -> Option<(Vec<Channel>, Channel)> {
        Some((self.up.iter().map(|p| p.channel).collect(), self.down))
    }

    /// Its fills: the hits and misses of the cache below, if one is.
    fn latencies(&self) -> crate::chip::kernel::latency::UnitLatencies<'_> {
        use crate::chip::kernel::latency::CACHE_BELOW; // latency hook
        let l = &self.fill_latency;
        vec![
            (CACHE_BELOW, "hits", &l.hits),
            (CACHE_BELOW, "misses", &l.misses),
        ]
    }

    fn describe(&self) -> String {
        format!(
            "{} ({}, {} fills outstanding, {} answers queued)",
            self.core.name,
            self.core.states.last.name(),
            self.mshrs.len(),
            self.fused
                .map_or(self.responses.len(), |(_, queued)| queued)
        )
    }
}

/// Mutable references to two different elements of `v`.
#[inline(always)]
fn pick_two<T>(v: &mut [T], a: usize, b: usize) -> (&mut T, &mut T) {
    assert_ne!(a, b, "a cache's channels are distinct");
    if a < b {
        let (x, y) = v.split_at_mut(b);
        (&mut x[a], &mut y[0])
    } else {
        let (x, y) = v.split_at_mut(a);
        (&mut y[0], &mut x[b])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::chip::memory::dram::tests::request;
    use crate::chip::memory::dram::{Dram, DramParams, DramPort};
    use crate::chip::testing::Bench;

    const LINE: u32 = 64;

    fn params() -> CacheParams {
        CacheParams {
            size_bytes: 1024,
            line_bytes: LINE,
            ways: 2,
            hit_cycles: 3,
            mshrs: 2,
            ports: 1,
        }
    }

    /// A cache on channel 0 above and channel 1 below, over a DRAM on
    /// channel 1. Requests `inject` (cycle, request) go into channel 0; runs
    /// until `want` answers came back and returns `(cycle, id)` of each in
    /// the cycle the requester could first read it.
    fn run(
        cache: &mut Cache,
        dram: &mut Dram,
        links: &mut Links,
        inject: &[(u64, MemRequest)],
        want: usize,
        start: u64,
    ) -> Vec<(u64, u64)> {
        let bench = Bench::new(&[]);
        let world = bench.world();
        let mut got = Vec::new();
        let mut next = 0;
        for now in start..10_000 {
            while let Some(r) = links.chips[0].mem_responses[0].pop(now) {
                got.push((now, r.id & !crate::chip::kernel::latency::MISS_BIT));
            }
            if got.len() == want {
                return got;
            }
            while next < inject.len() && inject[next].0 == now {
                links.chips[0].mem_requests[0]
                    .push(now, inject[next].1)
                    .unwrap();
                next += 1;
            }
            cache.tick(now, links, &world);
            dram.tick(now, links, &world);
        }
        panic!("only {} of {want} responses", got.len());
    }

    fn cache_over_dram(dram_rate: f64, latency: u64) -> (Cache, Dram, Links) {
        let cache = Cache::new(
            "c",
            0,
            params(),
            vec![CachePort { channel: 0 }],
            1,
            Policy::RoundRobin,
        );
        // Only channel 1 (the cache's misses) is a DRAM port here.
        let params = DramParams {
            bytes_per_cycle: dram_rate,
            latency_cycles: latency,
            queue: 64,
        };
        let port = DramPort {
            name: "b",
            channel: 1,
        };
        let d = Dram::new(0, params, vec![port], Policy::RoundRobin);
        (cache, d, Links::single_chip(8, 2))
    }

    #[test]
    fn hit_and_miss_latencies_are_exact() {
        // 16 bytes per cycle: a 64-byte line takes 4 bus cycles; latency 20.
        let (mut cache, mut dram, mut links) = cache_over_dram(16.0, 20);
        // Pushed in cycle 0, accepted in cycle 1 (one cycle of link latency).
        let got = run(
            &mut cache,
            &mut dram,
            &mut links,
            &[(0, request(1, 0))],
            1,
            0,
        );
        // Miss accepted at 1, at the DRAM at 2: bus 2..6, data at 6 + 20 =
        // 26; the fill reaches the cache at 27, the answer leaves at 27 + 3
        // = 30 and the requester reads it at 31.
        assert_eq!(got, vec![(31, 1)]);
        assert_eq!(cache.stats.misses, 1);
        // The same line again: a hit, accepted at 101, answered at 104, seen at 105.
        let got = run(
            &mut cache,
            &mut dram,
            &mut links,
            &[(100, request(2, 8))],
            1,
            100,
        );
        assert_eq!(got, vec![(105, 2)]);
        assert_eq!(cache.stats.hits, 1);
    }

    #[test]
    fn misses_to_one_line_merge_and_mshrs_limit_fills() {
        let (mut cache, mut dram, mut links) = cache_over_dram(64.0, 10);
        let inject: Vec<(u64, MemRequest)> = [0u64, 4, 128, 256]
            .iter()
            .enumerate()
            .map(|(i, &a)| (0, request(i as u64, a)))
            .collect();
        let got = run(&mut cache, &mut dram, &mut links, &inject, 4, 0);
        assert_eq!(cache.stats.misses, 3);
        assert_eq!(cache.stats.merged_misses, 1);
        // Two MSHRs: the fourth request (a third line) waits for a free one.
        assert!(cache.stats.mshr_full_cycles > 0);
        assert_eq!(dram.stats.bytes_read, 3 * LINE as u64);
        let ids: Vec<u64> = got.iter().map(|g| g.1).collect();
        assert_eq!(&ids[..2], &[0, 1], "merged requests answer together");
        assert_eq!(got[0].0, got[1].0);
    }
    /// An L1 (channels 0 above, 1 below) over an L2 (1 above, 2 below) over
    /// the fixed DRAM: the L1 times its fills as the L2's hits and misses.
    #[test]
    fn an_l1_times_the_l2_below_it() {
        use crate::chip::kernel::latency::CACHE_BELOW;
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
        let mut links = crate::chip::kernel::unit::Links::single_chip(8, 3);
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
}
