//! A chip's memory: set-associative caches in front of a DRAM with peak
//! bandwidth and latency, shared by the units of the chip.
//!
//! Modelled: tags, LRU replacement, a limit on outstanding line fills
//! (MSHRs, with merging of requests to a line already being filled), the
//! DRAM data bus as a serial resource of `bytes_per_cycle`, and round-robin
//! arbitration between the DRAM's ports. Abstracted away: banks, rows and
//! refresh (folded into one fixed latency), and write-back traffic (the
//! caches hold read-only scene and photon data).
//!
//! Timing contract (tested exactly):
//! * a hit accepted in cycle `t` responds in cycle `t + hit_cycles`;
//! * a miss accepted in cycle `t` whose fill gets the bus at once responds in
//!   cycle `t + ceil(line / bytes_per_cycle) + dram_latency + hit_cycles`;
//! * the bus moves at most `bytes_per_cycle` on average: `N` fills take at
//!   least `N * line / bytes_per_cycle` cycles;
//! * when several ports wait, grants go round-robin, one request per grant,
//!   starting after the port granted last.

use std::collections::VecDeque;

use crate::chip::fifo::Fifo;
use crate::chip::messages::{MemRequest, MemResponse};
use crate::memory::DataKind;

/// Sub-cycle resolution of the DRAM bus clock (so fractional bytes per
/// cycle are exact enough and deterministic).
const BUS_FRACTION: u64 = 1 << 16;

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

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CacheStats {
    pub hits: u64,
    /// Misses that started a line fill.
    pub misses: u64,
    /// Misses to a line already being filled (no extra DRAM traffic).
    pub merged_misses: u64,
    /// [cycles] Cycles a request waited because every MSHR was taken.
    pub mshr_full_cycles: u64,
}

/// A line fill the cache is waiting for, and the requests waiting on it.
struct Mshr {
    line: u64,
    waiters: Vec<u64>,
}

pub struct Cache {
    pub name: &'static str,
    params: CacheParams,
    sets: u64,
    /// `sets - 1` when `sets` is a power of two (the set index is then a mask).
    set_mask: Option<u64>,
    /// `tags[set * ways + way]`: line address + 1 (0 = empty).
    tags: Vec<u64>,
    /// Last-use stamps, parallel to `tags`.
    used: Vec<u64>,
    stamp: u64,
    mshrs: Vec<Mshr>,
    /// `(cycle, request id)` of responses not yet delivered. Every response
    /// is due `hit_cycles` after the cycle it was decided in, so the queue
    /// is in time order.
    responses: VecDeque<(u64, u64)>,
    pub stats: CacheStats,
}

impl Cache {
    pub fn new(name: &'static str, params: CacheParams) -> Self {
        let lines = (params.size_bytes / params.line_bytes as u64).max(1);
        let sets = (lines / params.ways as u64).max(1);
        let n = (sets * params.ways as u64) as usize;
        Cache {
            name,
            params,
            sets,
            set_mask: sets.is_power_of_two().then_some(sets - 1),
            tags: vec![0; n],
            used: vec![0; n],
            stamp: 0,
            mshrs: Vec::new(),
            responses: VecDeque::new(),
            stats: CacheStats::default(),
        }
    }

    pub fn params(&self) -> CacheParams {
        self.params
    }

    fn set_base(&self, line: u64) -> usize {
        let set = match self.set_mask {
            Some(mask) => line & mask,
            None => line % self.sets,
        };
        set as usize * self.params.ways as usize
    }

    fn lookup(&mut self, line: u64) -> bool {
        let ways = self.params.ways as usize;
        let base = self.set_base(line);
        self.stamp += 1;
        for w in base..base + ways {
            if self.tags[w] == line + 1 {
                self.used[w] = self.stamp;
                return true;
            }
        }
        false
    }

    fn install(&mut self, line: u64) {
        let ways = self.params.ways as usize;
        let base = self.set_base(line);
        let victim = (base..base + ways)
            .min_by_key(|&w| (self.tags[w] != 0, self.used[w]))
            .expect("at least one way");
        self.stamp += 1;
        self.tags[victim] = line + 1;
        self.used[victim] = self.stamp;
    }

    fn respond(&mut self, cycle: u64, id: u64) {
        debug_assert!(self.responses.back().is_none_or(|b| b.0 <= cycle));
        self.responses.push_back((cycle, id));
    }

    /// Line fills in flight.
    pub fn outstanding_fills(&self) -> usize {
        self.mshrs.len()
    }

    /// Requests accepted and not yet answered.
    pub fn pending(&self) -> usize {
        self.responses.len() + self.mshrs.iter().map(|m| m.waiters.len()).sum::<usize>()
    }

    /// One cycle: deliver due responses into `responses`, accept up to
    /// `ports` requests from `requests` (misses go to `dram` through `port`).
    /// Returns whether anything moved.
    pub fn tick(
        &mut self,
        now: u64,
        requests: &mut Fifo<MemRequest>,
        responses: &mut Fifo<MemResponse>,
        dram: &mut Dram,
        port: usize,
    ) -> bool {
        let mut moved = false;
        while let Some(&(cycle, id)) = self.responses.front() {
            if cycle > now || responses.is_full() {
                break;
            }
            self.responses.pop_front();
            responses
                .push(now, MemResponse { id })
                .expect("checked not full");
            moved = true;
        }
        for _ in 0..self.params.ports {
            let Some(&request) = requests.peek(now) else {
                break;
            };
            if !self.accept(now, request, dram, port) {
                self.stats.mshr_full_cycles += 1;
                break;
            }
            requests.pop(now);
            moved = true;
        }
        moved
    }

    /// Look `request` up; false if it must wait for a free MSHR.
    fn accept(&mut self, now: u64, request: MemRequest, dram: &mut Dram, port: usize) -> bool {
        let line = request.address >> self.params.line_bytes.trailing_zeros();
        if self.lookup(line) {
            self.stats.hits += 1;
            self.respond(now + self.params.hit_cycles as u64, request.id);
        } else if let Some(m) = self.mshrs.iter_mut().find(|m| m.line == line) {
            self.stats.merged_misses += 1;
            m.waiters.push(request.id);
        } else if self.mshrs.len() < self.params.mshrs as usize {
            self.stats.misses += 1;
            self.mshrs.push(Mshr {
                line,
                waiters: vec![request.id],
            });
            dram.enqueue(
                port,
                DramRequest {
                    tag: line,
                    address: line * self.params.line_bytes as u64,
                    bytes: self.params.line_bytes,
                    kind: request.kind,
                    write: false,
                },
            );
        } else {
            return false;
        }
        true
    }

    /// The fill of `line` arrived in cycle `now`.
    pub fn fill(&mut self, now: u64, line: u64) {
        let at = self
            .mshrs
            .iter()
            .position(|m| m.line == line)
            .expect("a fill answers an MSHR");
        let m = self.mshrs.swap_remove(at);
        self.install(line);
        for id in m.waiters {
            self.respond(now + self.params.hit_cycles as u64, id);
        }
    }
}

/// A request waiting for, or using, the DRAM bus.
#[derive(Clone, Copy, Debug)]
pub struct DramRequest {
    /// Returned with the completion (a cache's line number, a write's id).
    pub tag: u64,
    pub address: u64,
    pub bytes: u32,
    pub kind: DataKind,
    pub write: bool,
}

#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct DramStats {
    pub bytes_read: u64,
    pub bytes_written: u64,
    /// [bytes] `[port][DataKind index]`.
    pub bytes_by_port_kind: Vec<[u64; 5]>,
    /// [cycles] Cycles in which the bus carried data.
    pub busy_cycles: u64,
    pub requests: u64,
}

pub struct Dram {
    /// [1/BUS_FRACTION cycles] Bus time per byte.
    time_per_byte: u64,
    latency_cycles: u64,
    /// [1/BUS_FRACTION cycles] When the bus is next free.
    bus_free: u64,
    queues: Vec<VecDeque<DramRequest>>,
    /// The port granted last.
    last_port: usize,
    /// `(done cycle, port, tag)`; the bus is serial and the latency fixed,
    /// so completions are in grant order.
    in_flight: VecDeque<(u64, usize, u64)>,
    pub stats: DramStats,
}

impl Dram {
    /// A DRAM of `bytes_per_cycle` peak and `latency_cycles`, with `ports` requesters.
    pub fn new(bytes_per_cycle: f64, latency_cycles: u64, ports: usize) -> Self {
        let time_per_byte = ((BUS_FRACTION as f64 / bytes_per_cycle).round() as u64).max(1);
        Dram {
            time_per_byte,
            latency_cycles,
            bus_free: 0,
            queues: vec![VecDeque::new(); ports],
            last_port: ports - 1,
            in_flight: VecDeque::new(),
            stats: DramStats {
                bytes_by_port_kind: vec![[0; 5]; ports],
                ..DramStats::default()
            },
        }
    }

    pub fn enqueue(&mut self, port: usize, request: DramRequest) {
        self.queues[port].push_back(request);
    }

    /// Requests queued or in flight.
    pub fn pending(&self) -> usize {
        self.in_flight.len() + self.queues.iter().map(VecDeque::len).sum::<usize>()
    }

    pub fn queued(&self, port: usize) -> usize {
        self.queues[port].len()
    }

    /// Grant the bus for cycle `now`: as many requests as can start in it.
    /// Returns whether the bus carries data in this cycle.
    pub fn tick(&mut self, now: u64) -> bool {
        let cycle_start = now * BUS_FRACTION;
        let cycle_end = cycle_start + BUS_FRACTION;
        let ports = self.queues.len();
        while self.bus_free < cycle_end {
            let Some(port) = (1..=ports)
                .map(|k| (self.last_port + k) % ports)
                .find(|&p| !self.queues[p].is_empty())
            else {
                break;
            };
            let r = self.queues[port].pop_front().expect("non-empty");
            self.last_port = port;
            let start = self.bus_free.max(cycle_start);
            self.bus_free = start + r.bytes as u64 * self.time_per_byte;
            let done = self.bus_free.div_ceil(BUS_FRACTION) + self.latency_cycles;
            self.in_flight.push_back((done, port, r.tag));
            if r.write {
                self.stats.bytes_written += r.bytes as u64;
            } else {
                self.stats.bytes_read += r.bytes as u64;
            }
            self.stats.bytes_by_port_kind[port][r.kind as usize] += r.bytes as u64;
            self.stats.requests += 1;
        }
        let busy = self.bus_free > cycle_start;
        if busy {
            self.stats.busy_cycles += 1;
        }
        busy
    }

    /// A request finished by cycle `now`: `(port, tag)`.
    pub fn pop_done(&mut self, now: u64) -> Option<(usize, u64)> {
        match self.in_flight.front() {
            Some(&(done, port, tag)) if done <= now => {
                self.in_flight.pop_front();
                Some((port, tag))
            }
            _ => None,
        }
    }

    /// The earliest cycle at which something in flight completes.
    pub fn next_done(&self) -> Option<u64> {
        self.in_flight.front().map(|f| f.0)
    }
}

/// Where each kind of record lives in a chip's DRAM.
#[derive(Clone, Debug)]
pub struct Layout {
    pub bvh_nodes: u64,
    pub triangles: u64,
    pub global_kd_nodes: u64,
    pub global_records: u64,
    pub caustic_kd_nodes: u64,
    pub caustic_records: u64,
    pub frame_buffer: u64,
    /// [bytes] End of the last region.
    pub end: u64,
}

/// Which photon map a gather reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MapRegion {
    Global,
    Caustic,
}

impl Layout {
    /// Regions one after another, each aligned to 4 KiB (a DRAM page).
    pub fn new(counts: &LayoutCounts) -> Self {
        let align = |x: u64| x.div_ceil(4096) * 4096;
        let mut at = 0u64;
        let mut region = |records: u64, kind: DataKind| {
            let start = at;
            at = align(at + records * kind.record_bytes() as u64);
            start
        };
        let bvh_nodes = region(counts.bvh_nodes, DataKind::BvhNode);
        let triangles = region(counts.triangles, DataKind::Triangle);
        let global_kd_nodes = region(counts.global_photons, DataKind::KdNode);
        let global_records = region(counts.global_photons, DataKind::PhotonRecord);
        let caustic_kd_nodes = region(counts.caustic_photons, DataKind::KdNode);
        let caustic_records = region(counts.caustic_photons, DataKind::PhotonRecord);
        let frame_buffer = region(counts.pixels, DataKind::TileData);
        Layout {
            bvh_nodes,
            triangles,
            global_kd_nodes,
            global_records,
            caustic_kd_nodes,
            caustic_records,
            frame_buffer,
            end: at,
        }
    }

    /// [bytes] Address of record `index` of `kind` (photon kinds in `map`).
    pub fn address(&self, kind: DataKind, index: u32, map: MapRegion) -> u64 {
        let base = match (kind, map) {
            (DataKind::BvhNode, _) => self.bvh_nodes,
            (DataKind::Triangle, _) => self.triangles,
            (DataKind::KdNode, MapRegion::Global) => self.global_kd_nodes,
            (DataKind::KdNode, MapRegion::Caustic) => self.caustic_kd_nodes,
            (DataKind::PhotonRecord, MapRegion::Global) => self.global_records,
            (DataKind::PhotonRecord, MapRegion::Caustic) => self.caustic_records,
            (DataKind::TileData, _) => self.frame_buffer,
        };
        base + index as u64 * kind.record_bytes() as u64
    }
}

/// Record counts that size the [`Layout`].
pub struct LayoutCounts {
    pub bvh_nodes: u64,
    pub triangles: u64,
    pub global_photons: u64,
    pub caustic_photons: u64,
    pub pixels: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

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

    fn request(id: u64, address: u64) -> MemRequest {
        MemRequest {
            id,
            address,
            bytes: LINE,
            kind: DataKind::KdNode,
            write: false,
        }
    }

    /// Run a cache and its DRAM until `want` responses came back; returns
    /// `(cycle, id)` of each response in the cycle it became visible.
    fn run(
        cache: &mut Cache,
        dram: &mut Dram,
        requests: &mut Fifo<MemRequest>,
        inject: &[(u64, MemRequest)],
        want: usize,
    ) -> Vec<(u64, u64)> {
        let mut responses = Fifo::new("resp", 64);
        let mut got = Vec::new();
        let mut next = 0;
        for now in 0..10_000 {
            while next < inject.len() && inject[next].0 == now {
                requests.push(now, inject[next].1).unwrap();
                next += 1;
            }
            while let Some((_, line)) = dram.pop_done(now) {
                cache.fill(now, line);
            }
            cache.tick(now, requests, &mut responses, dram, 0);
            dram.tick(now);
            while let Some(r) = responses.pop(now) {
                got.push((now, r.id));
            }
            if got.len() == want {
                return got;
            }
        }
        panic!("only {} of {want} responses", got.len());
    }

    #[test]
    fn hit_and_miss_latencies_are_exact() {
        // 16 bytes per cycle: a 64-byte line takes 4 bus cycles; latency 20.
        let mut dram = Dram::new(16.0, 20, 1);
        let mut cache = Cache::new("c", params());
        let mut requests = Fifo::new("req", 4);
        // Pushed in cycle 0, accepted in cycle 1 (one cycle of link latency).
        let got = run(
            &mut cache,
            &mut dram,
            &mut requests,
            &[(0, request(1, 0))],
            1,
        );
        // Miss accepted at 1: bus 1..5, data at 5 + 20 = 25, fill + hit 3 = 28,
        // visible to the requester one cycle later.
        assert_eq!(got, vec![(29, 1)]);
        assert_eq!(cache.stats.misses, 1);
        // The same line again: a hit, accepted at 101, answered at 104, seen at 105.
        let got = run(
            &mut cache,
            &mut dram,
            &mut requests,
            &[(100, request(2, 8))],
            1,
        );
        assert_eq!(got, vec![(105, 2)]);
        assert_eq!(cache.stats.hits, 1);
    }

    #[test]
    fn misses_to_one_line_merge_and_mshrs_limit_fills() {
        let mut dram = Dram::new(64.0, 10, 1);
        let mut cache = Cache::new("c", params());
        let mut requests = Fifo::new("req", 8);
        let inject: Vec<(u64, MemRequest)> = [0u64, 4, 128, 256]
            .iter()
            .enumerate()
            .map(|(i, &a)| (0, request(i as u64, a)))
            .collect();
        let got = run(&mut cache, &mut dram, &mut requests, &inject, 4);
        assert_eq!(cache.stats.misses, 3);
        assert_eq!(cache.stats.merged_misses, 1);
        // Two MSHRs: the fourth request (a third line) waits for a free one.
        assert!(cache.stats.mshr_full_cycles > 0);
        assert_eq!(dram.stats.bytes_read, 3 * LINE as u64);
        let ids: Vec<u64> = got.iter().map(|g| g.1).collect();
        assert_eq!(&ids[..2], &[0, 1], "merged requests answer together");
        assert_eq!(got[0].0, got[1].0);
    }

    #[test]
    fn n_fills_take_at_least_n_lines_over_bandwidth() {
        // 12.8 bytes per cycle (25.6 GB/s at 2 GHz): 5 cycles per line.
        let mut dram = Dram::new(12.8, 0, 1);
        let n = 100u64;
        for i in 0..n {
            dram.enqueue(
                0,
                DramRequest {
                    tag: i,
                    address: i * 64,
                    bytes: 64,
                    kind: DataKind::BvhNode,
                    write: false,
                },
            );
        }
        let mut done = 0;
        let mut last = 0;
        for now in 0..10_000 {
            dram.tick(now);
            while dram.pop_done(now).is_some() {
                done += 1;
                last = now;
            }
            if done == n {
                break;
            }
        }
        assert_eq!(done, n);
        assert!(last >= n * 64 * 10 / 128, "{last} cycles");
        assert_eq!(last, 500, "the bus is busy back to back");
        assert_eq!(dram.stats.busy_cycles, 500);
    }

    #[test]
    fn arbitration_is_round_robin_per_request() {
        let mut dram = Dram::new(8.0, 0, 3);
        for port in 0..2 {
            for i in 0..50 {
                dram.enqueue(
                    port,
                    DramRequest {
                        tag: i,
                        address: 0,
                        bytes: 64,
                        kind: DataKind::KdNode,
                        write: false,
                    },
                );
            }
        }
        // Port 2 asks for one write later; it is granted next in turn.
        let mut order = Vec::new();
        for now in 0..2_000 {
            if now == 80 {
                dram.enqueue(
                    2,
                    DramRequest {
                        tag: 99,
                        address: 0,
                        bytes: 64,
                        kind: DataKind::TileData,
                        write: true,
                    },
                );
            }
            dram.tick(now);
            while let Some((port, _)) = dram.pop_done(now) {
                order.push(port);
            }
        }
        assert_eq!(order.len(), 101);
        // 8 cycles per line: by cycle 80, ten grants alternated 0,1,0,1...
        assert_eq!(&order[..10], &[0, 1, 0, 1, 0, 1, 0, 1, 0, 1]);
        assert_eq!(
            order[10], 2,
            "a newly waiting port is next after the last granted"
        );
        let (p0, p1) = (
            dram.stats.bytes_by_port_kind[0][DataKind::KdNode as usize],
            dram.stats.bytes_by_port_kind[1][DataKind::KdNode as usize],
        );
        assert_eq!((p0, p1), (50 * 64, 50 * 64));
        assert_eq!(dram.stats.bytes_written, 64);
    }
}
