//! A chip's fixed DRAM model: peak bandwidth, latency and a bounded
//! request queue, behind the same memory channels as the caches (the other
//! model is DRAMsim3, [`crate::chip::memory::dramsim`]).
//!
//! Modelled: the data bus as a serial resource of `bytes_per_cycle`, a
//! request queue of `dram_queue` entries that refuses requests when full,
//! and an [`Arbiter`] between its ports, for admission and for the bus.
//! Abstracted away: banks, rows and refresh (folded into one fixed
//! latency).
//!
//! Timing contract (tested exactly), with every channel one cycle long:
//! * a request sent in cycle `t` reaches the DRAM at `t + 1`; if the bus is
//!   free its data is in at `t + 1 + ceil(bytes / bytes_per_cycle) +
//!   dram_latency`, and its answer is visible a cycle later;
//! * the bus moves at most `bytes_per_cycle` on average;
//! * the queue holds at most `dram_queue` requests; a full queue leaves
//!   requests in their channels, so backpressure reaches the caches.

use crate::chip::kernel::arbiter::{Arbiter, Policy};
use crate::chip::kernel::fifo::Fifo;
pub use crate::chip::kernel::memory_probe::{DramPort, DramStats};
use crate::chip::kernel::ring::Ring;
use crate::chip::kernel::state::UnitState;
use crate::chip::kernel::unit::{Links, Probe, Role, Tick, Unit, UnitCore};
use crate::chip::messages::MemResponse;
use crate::chip::world::World;
use crate::memory::DataKind;

/// Sub-cycle resolution of the DRAM bus clock (so fractional bytes per
/// cycle are exact enough and deterministic).
const BUS_FRACTION: u64 = 1 << 16;

/// A request waiting for, or using, the DRAM bus.
#[derive(Clone, Copy, Debug)]
struct DramRequest {
    /// Returned with the completion (a cache's line number, a write's id).
    tag: u64,
    bytes: u32,
    kind: DataKind,
    write: bool,
}

/// A DRAM's state in a cycle (either DRAM model): `busy` if it moved or
/// carried data, `blocked` if an answer waited for room, `mem_wait` while
/// requests are inside it.
pub fn dram_state(busy: bool, blocked: bool, inside: bool, active: bool) -> UnitState {
    if busy {
        UnitState::Busy
    } else if blocked {
        UnitState::Blocked
    } else if inside {
        UnitState::MemWait
    } else if active {
        UnitState::Starved
    } else {
        UnitState::Idle
    }
}

/// Bus rate, latency and queue of a DRAM.
#[derive(Clone, Copy, Debug)]
pub struct DramParams {
    pub bytes_per_cycle: f64,
    pub latency_cycles: u64,
    /// [requests] Requests the DRAM queue holds, all ports together.
    pub queue: u32,
}

pub struct Dram {
    chip: usize,
    /// [1/BUS_FRACTION cycles] Bus time per byte.
    time_per_byte: u64,
    latency_cycles: u64,
    queue_capacity: usize,
    /// [1/BUS_FRACTION cycles] When the bus is next free.
    bus_free: u64,
    ports: Vec<DramPort>,
    /// The queue, kept per port (the arbiter grants among their heads).
    queues: Vec<Ring<DramRequest>>,
    queued: usize,
    admission: Arbiter,
    grants: Arbiter,
    /// Per port, `(done cycle, tag, bytes)` in grant order: the bus is
    /// serial and the latency fixed, so each port's completions are in
    /// time order.
    in_flight: Vec<Ring<(u64, u64, u32)>>,
    /// Requests in `in_flight`, and the earliest completion among them
    /// (`u64::MAX`: none), kept so a tick with nothing due looks at no port.
    in_flight_count: usize,
    next_done: u64,
    last_queue_full: bool,
    last_bus_busy: bool,
    core: UnitCore,
    pub stats: DramStats,
    /// Each request's wait in the queue.
    pub queue_delay: crate::chip::kernel::latency::QueueDelay, // latency hook
}

impl Dram {
    pub fn new(chip: usize, params: DramParams, ports: Vec<DramPort>, policy: Policy) -> Self {
        let time_per_byte = ((BUS_FRACTION as f64 / params.bytes_per_cycle).round() as u64).max(1);
        let n = ports.len();
        Dram {
            chip,
            time_per_byte,
            latency_cycles: params.latency_cycles,
            queue_capacity: params.queue.max(1) as usize,
            bus_free: 0,
            queues: vec![Ring::default(); n],
            queued: 0,
            admission: Arbiter::new(policy, n),
            grants: Arbiter::new(policy, n),
            in_flight: vec![Ring::default(); n],
            in_flight_count: 0,
            next_done: u64::MAX,
            last_queue_full: false,
            last_bus_busy: false,
            core: UnitCore::new("dram", Role::Dram),
            queue_delay: crate::chip::kernel::latency::QueueDelay::new(n), // latency hook
            stats: DramStats {
                bytes_by_port_kind: vec![[0; 5]; n],
                bytes_in_flight_by_port: vec![0; n],
                ..DramStats::default()
            },
            ports,
        }
    }

    /// Requests queued or in flight.
    pub fn pending(&self) -> usize {
        self.queued + self.in_flight_count
    }

    /// Deliver the completions due by `now` while their channels have room;
    /// returns `(moved, blocked)`.
    fn deliver(&mut self, now: u64, responses: &mut [Fifo<MemResponse>]) -> (bool, bool) {
        let (mut moved, mut blocked) = (false, false);
        let mut next = u64::MAX;
        for (p, port) in self.ports.iter().enumerate() {
            let out = &mut responses[port.channel];
            let queue = &mut self.in_flight[p];
            while let Some((done, tag, bytes)) = queue.front() {
                if done > now {
                    break;
                }
                if out.push(now, MemResponse { id: tag }).is_err() {
                    blocked = true;
                    break;
                }
                self.stats.bytes_in_flight_by_port[p] -= bytes as u64;
                queue.pop_front();
                self.in_flight_count -= 1;
                moved = true;
            }
            if let Some((done, _, _)) = queue.front() {
                next = next.min(done);
            }
        }
        self.next_done = next;
        (moved, blocked)
    }
}

impl Unit for Dram {
    fn core(&self) -> &UnitCore {
        &self.core
    }

    fn core_mut(&mut self) -> &mut UnitCore {
        &mut self.core
    }

    /// Deliver finished requests, admit new ones into the queue while it has
    /// room, then grant the bus for cycle `now`: as many requests as can
    /// start in it.
    fn tick(&mut self, now: u64, links: &mut Links, _world: &World) -> Tick {
        let active = links.chip_active(self.chip);
        let ch = &mut links.chips[self.chip];
        let (mut moved, blocked) = if self.next_done <= now {
            self.deliver(now, &mut ch.mem_responses)
        } else {
            (false, false)
        };
        let mut queue_full = false;
        loop {
            let ports = &self.ports;
            let Some(p) = self
                .admission
                .choose(|p| ch.mem_requests[ports[p].channel].peek(now).is_some())
            else {
                break;
            };
            if self.queued >= self.queue_capacity {
                queue_full = true;
                break;
            }
            let r = ch.mem_requests[self.ports[p].channel]
                .pop(now)
                .expect("chosen");
            self.admission.served(p);
            self.queues[p].push_back(DramRequest {
                tag: r.id,
                bytes: r.bytes,
                kind: r.kind,
                write: r.write,
            });
            self.queued += 1;
            self.stats.bytes_in_flight_by_port[p] += r.bytes as u64;
            self.queue_delay.admit(p, now); // latency hook
            self.stats.max_queued = self.stats.max_queued.max(self.queued as u64);
            moved = true;
        }
        let cycle_start = now * BUS_FRACTION;
        let cycle_end = cycle_start + BUS_FRACTION;
        while self.queued > 0 && self.bus_free < cycle_end {
            let queues = &self.queues;
            let Some(p) = self.grants.grant(|p| !queues[p].is_empty()) else {
                break;
            };
            let r = self.queues[p].pop_front().expect("non-empty");
            self.queued -= 1;
            let start = self.bus_free.max(cycle_start);
            self.queue_delay.grant(p, start / BUS_FRACTION); // latency hook
            self.bus_free = start + r.bytes as u64 * self.time_per_byte;
            let done = self.bus_free.div_ceil(BUS_FRACTION) + self.latency_cycles;
            self.in_flight[p].push_back((done, r.tag, r.bytes));
            self.in_flight_count += 1;
            self.next_done = self.next_done.min(done);
            if r.write {
                self.stats.bytes_written += r.bytes as u64;
            } else {
                self.stats.bytes_read += r.bytes as u64;
            }
            self.stats.bytes_by_port_kind[p][r.kind as usize] += r.bytes as u64;
            self.stats.requests += 1;
            moved = true;
        }
        let bus_busy = self.bus_free > cycle_start;
        self.stats.busy_cycles += bus_busy as u64;
        self.stats.queue_full_cycles += queue_full as u64;
        self.last_bus_busy = bus_busy;
        self.last_queue_full = queue_full;
        let state = dram_state(bus_busy || moved, blocked, self.pending() > 0, active);
        self.core.record(state, moved)
    }

    fn repeat_counters(&mut self, cycles: u64) {
        self.stats.busy_cycles += self.last_bus_busy as u64 * cycles;
        self.stats.queue_full_cycles += self.last_queue_full as u64 * cycles;
    }

    /// The next completion, and, while the bus is taken, the cycle in which
    /// it can take the next request and the first cycle it is free.
    fn next_event(&self, now: u64) -> Option<u64> {
        let grant = (self.queued > 0).then_some(self.bus_free / BUS_FRACTION);
        let bus_free_from = self.bus_free.div_ceil(BUS_FRACTION);
        let timers = grant.into_iter().chain([bus_free_from]);
        if self.next_done > now {
            // The earliest completion is still to come (`u64::MAX`: none).
            let done = (self.next_done < u64::MAX).then_some(self.next_done);
            return timers.chain(done).filter(|&c| c > now).min();
        }
        // Some completion is due already and waits for room (which flags
        // the DRAM): the first of the others.
        let done = self.in_flight.iter().filter_map(|q| q.front().map(|f| f.0));
        done.chain(timers).filter(|&c| c > now).min()
    }

    fn probe(&self) -> Probe {
        Probe {
            states: self.core.states.counts,
            dram: Some((self.stats.clone(), self.ports.clone())),
            ..Probe::default()
        }
    }

    fn latencies(&self) -> crate::chip::kernel::latency::UnitLatencies<'_> {
        vec![("dram", "queue", &self.queue_delay.log)] // latency hook
    }

    fn describe(&self) -> String {
        format!(
            "dram ({}, {} queued of {}, {} in flight)",
            self.core.states.last.name(),
            self.queued,
            self.queue_capacity,
            self.pending() - self.queued
        )
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::chip::messages::MemRequest;
    use crate::chip::testing::Bench;

    const LINE: u32 = 64;

    pub(crate) fn request(id: u64, address: u64) -> MemRequest {
        MemRequest {
            id,
            address,
            bytes: LINE,
            kind: DataKind::KdNode,
            write: false,
        }
    }
    fn dram(bytes_per_cycle: f64, latency: u64, queue: u32, ports: usize, policy: Policy) -> Dram {
        let ports = (0..ports)
            .map(|p| DramPort {
                name: ["a", "b", "c"][p],
                channel: p,
            })
            .collect();
        Dram::new(
            0,
            DramParams {
                bytes_per_cycle,
                latency_cycles: latency,
                queue,
            },
            ports,
            policy,
        )
    }
    /// Tick `dram` alone on `links`; `inject` is `(cycle, port, request)`.
    /// Returns the ports of the completions in order, and the last cycle.
    fn run_dram(
        dram: &mut Dram,
        links: &mut Links,
        inject: &[(u64, usize, MemRequest)],
    ) -> (Vec<usize>, u64) {
        let bench = Bench::new(&[]);
        let world = bench.world();
        let (mut order, mut last) = (Vec::new(), 0);
        for now in 0..20_000 {
            for &(at, port, r) in inject {
                if at == now {
                    links.chips[0].mem_requests[port].push(now, r).unwrap();
                }
            }
            dram.tick(now, links, &world);
            for (p, responses) in links.chips[0].mem_responses.iter_mut().enumerate() {
                while responses.pop(now).is_some() {
                    order.push(p);
                    last = now;
                }
            }
        }
        (order, last)
    }

    #[test]
    fn a_full_dram_queue_refuses_and_the_bus_stays_busy() {
        // 12.8 bytes per cycle (25.6 GB/s at 2 GHz): 5 cycles per line; a
        // queue of 64 for 100 requests.
        let mut d = dram(12.8, 0, 64, 1, Policy::RoundRobin);
        let mut links = Links::single_chip(128, 1);
        let inject: Vec<_> = (0..100).map(|i| (0, 0, request(i, i * 64))).collect();
        let (order, last) = run_dram(&mut d, &mut links, &inject);
        assert_eq!(order.len(), 100);
        // Admitted and granted from cycle 1; the bus is busy back to back
        // until 501, and the last answer is read the cycle after.
        assert_eq!(last, 502);
        assert_eq!(d.stats.busy_cycles, 500);
        // 64 admitted at cycle 1; each grant (cycles 1, 6, 11, ...) frees a
        // slot that the next cycle's admission takes, so the 100th request
        // enters at cycle 177: requests waited in cycles 1..=176.
        assert_eq!(d.stats.max_queued, 64);
        assert_eq!(d.stats.queue_full_cycles, 176);
    }

    fn arbitration_order(policy: Policy) -> Vec<usize> {
        let mut d = dram(8.0, 0, 128, 3, policy);
        let mut links = Links::single_chip(64, 3);
        let mut inject: Vec<_> = (0..2)
            .flat_map(|port| (0..50).map(move |i| (0, port, request(i, 0))))
            .collect();
        // Port 2 asks for one write later.
        inject.push((
            80,
            2,
            MemRequest {
                id: 99,
                address: 0,
                bytes: 64,
                kind: DataKind::TileData,
                write: true,
            },
        ));
        let (order, _) = run_dram(&mut d, &mut links, &inject);
        assert_eq!(order.len(), 101);
        assert_eq!(d.stats.bytes_written, 64);
        order
    }

    #[test]
    fn bytes_in_flight_are_the_requests_own() {
        // 64 bytes per cycle, latency 10: a 24-byte write and a line read,
        // both admitted at 1; the write is answered at 12, the read at 13.
        let mut d = dram(64.0, 10, 8, 1, Policy::RoundRobin);
        let mut links = Links::single_chip(8, 1);
        let world = Bench::new(&[]);
        let world = world.world();
        let write = MemRequest {
            bytes: 24,
            write: true,
            ..request(1, 0)
        };
        for r in [write, request(2, 64)] {
            links.chips[0].mem_requests[0].push(0, r).unwrap();
        }
        let mut seen: Vec<(u64, u64)> = Vec::new();
        for now in 0..40 {
            d.tick(now, &mut links, &world);
            while links.chips[0].mem_responses[0].pop(now).is_some() {}
            let bytes = d.stats.bytes_in_flight_by_port[0];
            if seen.last().is_none_or(|s| s.1 != bytes) {
                seen.push((now, bytes));
            }
        }
        assert_eq!(seen, [(0, 0), (1, 88), (12, 64), (13, 0)]);
    }

    #[test]
    fn round_robin_grants_alternate_and_a_new_port_is_next() {
        let order = arbitration_order(Policy::RoundRobin);
        // 8 cycles per line from cycle 1: by cycle 81, ten grants alternated
        // 0,1,0,1...; the write, visible at 81, is next after port 1.
        assert_eq!(&order[..10], &[0, 1, 0, 1, 0, 1, 0, 1, 0, 1]);
        assert_eq!(order[10], 2);
    }

    #[test]
    fn priority_grants_the_lowest_port_first() {
        let order = arbitration_order(Policy::Priority);
        let mut want = vec![0; 50];
        want.extend([1; 50]);
        want.push(2);
        assert_eq!(order, want);
    }
}
