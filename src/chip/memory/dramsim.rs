//! The chip's DRAM as DRAMsim3 (`memory.dram_model = "dramsim3"`; built
//! only with the cargo feature `dramsim3`), in place of the fixed model of
//! [`crate::chip::memory::dram::Dram`] and with the same ports, channels and
//! [`DramStats`], so the report, the trace and the bottleneck read it the
//! same way.
//!
//! Modelled, by DRAMsim3: the part of `memory.dramsim3_part`
//! ([`crate::chip::memory::dram_parts`]) with `memory.dram_gbps` worth of channels,
//! each with its banks, rows, open-page FR-FCFS scheduling, refresh, and a
//! transaction queue of `memory.dram_queue / channels` requests. Abstracted
//! away: the wires between the chip and the DRAM controller (a request
//! visible in cycle `t` enters DRAMsim3 at the first DRAM clock of `t`).
//!
//! **Clocks.** DRAMsim3 ticks at its part's clock (`tck()`); each chip cycle
//! `t` runs the DRAM clocks `k` with `k * tck` in `[t, t + 1)` chip periods,
//! counted in 32.32 fixed point so the ratio is exact and deterministic.
//! While no request is inside DRAMsim3 or waits to enter it, the unit
//! sleeps; the clocks it missed (refreshes, draining posted writes) are run
//! when the next request comes, before it enters, so DRAMsim3 sees the same
//! clocks as if it had ticked every cycle.
//!
//! **Bursts.** DRAMsim3 moves one burst per transaction (64 bytes for both
//! parts). A request covers the bursts from its address rounded down to a
//! burst to its end rounded up; each is one transaction at its aligned
//! address, and the request completes when its last burst does. A request
//! smaller than a burst still moves one (the counters keep the request's
//! bytes, as the fixed model does). DRAMsim3 posts writes: it acknowledges
//! a write one clock after taking it and drains it later.
//!
//! **Admission** (the ports arbitrated by `memory.arbitration`, a burst at a
//! time): a port's request is taken from its channel when its first burst
//! can enter DRAMsim3 (`can_add`); its other bursts wait in the port's
//! register until they can. A request that cannot enter leaves its port
//! waiting in the channel, counted in `queue_full_cycles`.
//!
//! **Counters.** Bytes when a request completes; `busy_cycles` is the
//! data-bus time of the completed bursts (the part's burst clocks each) over
//! all channels, divided by the channel count and expressed in chip cycles:
//! the fraction of the peak bus time used, as the fixed model's bus
//! utilization is. `max_queued` is the most bursts inside DRAMsim3 at once.
//! The unit's state is `busy` in a cycle in which a request entered, a burst
//! completed or an answer left; `mem_wait` while bursts are inside.

use std::collections::{HashMap, VecDeque};
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};

use dramsim3::MemorySystem;

use crate::chip::kernel::arbiter::{Arbiter, Policy};
use crate::chip::kernel::state::StateRecord;
use crate::chip::kernel::unit::{Links, Probe, Role, Tick, Unit, record};
use crate::chip::memory::dram::{DramPort, DramStats, dram_state};
use crate::chip::memory::dram_parts::{PartSpec, dramsim3_ini};
use crate::chip::messages::MemResponse;
use crate::chip::world::World;
use crate::error::Error;
use crate::memory::DataKind;

/// Fixed-point fraction bits of the DRAM clocks per chip cycle.
const CLOCK_SHIFT: u32 = 32;

/// What a DRAMsim3-backed DRAM is built from.
#[derive(Clone, Copy, Debug)]
pub struct DramsimParams {
    pub part: &'static PartSpec,
    pub channels: u32,
    /// [requests] Transaction queue of each channel.
    pub queue_per_channel: u32,
    /// [GHz] The chip clock.
    pub clock_ghz: f64,
}

/// A request inside the DRAM, until its last burst completes.
#[derive(Clone, Copy, Debug)]
struct Slot {
    port: usize,
    /// Returned with the answer (a cache's line number, a write's id).
    tag: u64,
    bytes: u32,
    kind: DataKind,
    write: bool,
    /// Bursts not yet completed.
    left: u32,
}

/// The bursts of a port's request that have not entered DRAMsim3 yet.
#[derive(Clone, Copy, Debug)]
struct Staged {
    slot: usize,
    /// [bytes] Address of the next burst, and the end of the last.
    next: u64,
    end: u64,
}

/// A folder of its own for DRAMsim3's configuration and the files it opens,
/// removed with the unit, so pmsim's outputs never see them.
struct Scratch(PathBuf);

impl Scratch {
    fn new(chip: usize) -> std::io::Result<Self> {
        static NEXT: AtomicU64 = AtomicU64::new(0);
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let dir = std::env::temp_dir().join(format!(
            "pmsim-dramsim3-{}-{n}-chip{chip}",
            std::process::id()
        ));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir)?;
        Ok(Scratch(dir))
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

pub struct Dramsim {
    chip: usize,
    // Dropped in this order: DRAMsim3 before its folder.
    memory: MemorySystem,
    _scratch: Scratch,
    part: &'static PartSpec,
    channels: u32,
    burst_bytes: u64,
    /// [1/2^CLOCK_SHIFT DRAM clocks] DRAM clocks per chip cycle.
    clocks_per_cycle: u64,
    /// DRAM clocks run so far.
    clock: u64,
    ports: Vec<DramPort>,
    admission: Arbiter,
    staged: Vec<Option<Staged>>,
    slots: Vec<Slot>,
    free_slots: Vec<usize>,
    /// Per `(burst address, write)` inside DRAMsim3, the slots waiting for
    /// it, oldest first (DRAMsim3 answers by address only).
    owners: HashMap<(u64, bool), VecDeque<usize>>,
    /// Bursts inside DRAMsim3.
    inside: usize,
    /// Per port, the tags and bytes of finished requests not yet
    /// answered, in order.
    done: Vec<VecDeque<(u64, u32)>>,
    /// Completions of the DRAM clocks just run, with their clock (reused).
    completed: Vec<(u64, bool, u64)>,
    /// [DRAM clocks] Data-bus time of every completed burst, all channels.
    bus_clocks: u64,
    last_queue_full: bool,
    states: StateRecord,
    pub stats: DramStats,
    queue_delay: crate::chip::kernel::latency::DramsimQueueDelay, // latency hook
}

impl Dramsim {
    /// The DRAM of chip `chip`, serving `ports` (arbitrated by `policy`).
    pub fn new(
        chip: usize,
        params: DramsimParams,
        ports: Vec<DramPort>,
        policy: Policy,
    ) -> Result<Self, Error> {
        let part = params.part;
        let scratch = Scratch::new(chip).map_err(|e| Error::Output {
            path: std::env::temp_dir(),
            message: format!("cannot make a folder for DRAMsim3: {e}"),
        })?;
        let ini = scratch.0.join("pmsim.ini");
        std::fs::write(
            &ini,
            dramsim3_ini(part, params.channels, params.queue_per_channel),
        )
        .map_err(|e| Error::Output {
            path: ini.clone(),
            message: e.to_string(),
        })?;
        let memory = MemorySystem::new(&ini, &scratch.0).map_err(|e| Error::Output {
            path: ini.clone(),
            message: format!("DRAMsim3 refused its configuration: {e:?}"),
        })?;
        let burst_bytes = (memory.bus_bits() / 8 * memory.burst_length()) as u64;
        assert_eq!(burst_bytes, part.burst_bytes(), "DRAMsim3 read the part");
        let period_ns = 1.0 / params.clock_ghz;
        let clocks_per_cycle =
            (period_ns / memory.tck() * (1u64 << CLOCK_SHIFT) as f64).round() as u64;
        let n = ports.len();
        let read_delay = part.read_delay_clocks();
        Ok(Dramsim {
            chip,
            memory,
            _scratch: scratch,
            part,
            channels: params.channels,
            burst_bytes,
            clocks_per_cycle: clocks_per_cycle.max(1),
            clock: 0,
            admission: Arbiter::new(policy, n),
            staged: vec![None; n],
            slots: Vec::new(),
            free_slots: Vec::new(),
            owners: HashMap::new(),
            inside: 0,
            done: vec![VecDeque::new(); n],
            completed: Vec::new(),
            bus_clocks: 0,
            last_queue_full: false,
            states: StateRecord::default(),
            stats: DramStats {
                bytes_by_port_kind: vec![[0; 5]; n],
                bytes_in_flight_by_port: vec![0; n],
                ..DramStats::default()
            },
            ports,
            queue_delay: crate::chip::kernel::latency::DramsimQueueDelay::new(
                read_delay,
                clocks_per_cycle.max(1),
                CLOCK_SHIFT,
            ), // latency hook
        })
    }

    /// DRAM clocks that start before the end of chip cycle `cycle`.
    fn clocks_before(&self, cycle: u64) -> u64 {
        ((cycle as u128 * self.clocks_per_cycle as u128) >> CLOCK_SHIFT) as u64
    }

    /// Run DRAMsim3 up to (not including) DRAM clock `until`, collecting
    /// its completions.
    fn run_to(&mut self, until: u64) {
        let completed = &mut self.completed;
        while self.clock < until {
            let clock = self.clock;
            self.memory
                .tick(|address, write| completed.push((address, write, clock)));
            self.clock += 1;
        }
    }

    /// Requests and bursts not yet answered.
    fn pending(&self) -> usize {
        self.slots.len() - self.free_slots.len()
            + self.done.iter().map(VecDeque::len).sum::<usize>()
    }

    /// The next burst of port `p` (staged, or the first of the request
    /// visible in its channel in cycle `now`) and whether it is a write.
    fn front(&self, p: usize, links: &Links, now: u64) -> Option<(u64, bool)> {
        match self.staged[p] {
            Some(s) => Some((s.next, self.slots[s.slot].write)),
            None => links.chips[self.chip].mem_requests[self.ports[p].channel]
                .peek(now)
                .map(|r| (r.address / self.burst_bytes * self.burst_bytes, r.write)),
        }
    }

    /// Take port `p`'s request from its channel into its register.
    fn stage(&mut self, p: usize, links: &mut Links, now: u64) -> Staged {
        let r = links.chips[self.chip].mem_requests[self.ports[p].channel]
            .pop(now)
            .expect("chosen with a request");
        let b = self.burst_bytes;
        let first = r.address / b * b;
        let end = (r.address + r.bytes.max(1) as u64).div_ceil(b) * b;
        let slot = Slot {
            port: p,
            tag: r.id,
            bytes: r.bytes,
            kind: r.kind,
            write: r.write,
            left: ((end - first) / b) as u32,
        };
        let index = match self.free_slots.pop() {
            Some(i) => {
                self.slots[i] = slot;
                i
            }
            None => {
                self.slots.push(slot);
                self.slots.len() - 1
            }
        };
        self.stats.requests += 1;
        self.stats.bytes_in_flight_by_port[p] += r.bytes as u64;
        self.queue_delay.enter(index, now, r.write); // latency hook
        Staged {
            slot: index,
            next: first,
            end,
        }
    }

    /// Account the completions of the clocks just run.
    fn complete(&mut self) -> bool {
        let any = !self.completed.is_empty();
        for (address, write, clock) in std::mem::take(&mut self.completed) {
            let waiting = self
                .owners
                .get_mut(&(address, write))
                .expect("DRAMsim3 answers a burst pmsim sent");
            let slot = waiting.pop_front().expect("a waiting burst");
            if waiting.is_empty() {
                self.owners.remove(&(address, write));
            }
            self.inside -= 1;
            self.queue_delay.burst_done(slot, clock); // latency hook
            self.bus_clocks += self.part.burst_clocks();
            let s = &mut self.slots[slot];
            s.left -= 1;
            if s.left == 0 {
                let s = *s;
                self.done[s.port].push_back((s.tag, s.bytes));
                self.free_slots.push(slot);
                if s.write {
                    self.stats.bytes_written += s.bytes as u64;
                } else {
                    self.stats.bytes_read += s.bytes as u64;
                }
                self.stats.bytes_by_port_kind[s.port][s.kind as usize] += s.bytes as u64;
            }
        }
        if any {
            let per_cycle = self.clocks_per_cycle as u128 * self.channels as u128;
            self.stats.busy_cycles =
                ((self.bus_clocks as u128) << CLOCK_SHIFT).div_ceil(per_cycle) as u64;
        }
        any
    }
}

impl Unit for Dramsim {
    fn name(&self) -> &'static str {
        "dram"
    }

    fn role(&self) -> Role {
        Role::Dram
    }

    /// Catch DRAMsim3 up to the start of cycle `now`, let requests in while
    /// it takes them, run the cycle's DRAM clocks, then deliver the answers.
    fn tick(&mut self, now: u64, links: &mut Links, _world: &World) -> Tick {
        let active = links.chip_active(self.chip);
        let start = self.clocks_before(now);
        self.run_to(start);
        debug_assert!(self.completed.is_empty(), "nothing completes while asleep");
        let mut moved = false;
        loop {
            let seen: &Links = links;
            let chosen = self.admission.choose(|p| {
                self.front(p, seen, now)
                    .is_some_and(|(address, write)| self.memory.can_add(address, write))
            });
            let Some(p) = chosen else {
                self.last_queue_full =
                    (0..self.ports.len()).any(|p| self.front(p, seen, now).is_some());
                break;
            };
            let mut s = match self.staged[p] {
                Some(s) => s,
                None => self.stage(p, links, now),
            };
            let write = self.slots[s.slot].write;
            assert!(self.memory.add(s.next, write), "can_add said yes");
            self.owners
                .entry((s.next, write))
                .or_default()
                .push_back(s.slot);
            self.inside += 1;
            self.stats.max_queued = self.stats.max_queued.max(self.inside as u64);
            s.next += self.burst_bytes;
            self.staged[p] = (s.next < s.end).then_some(s);
            self.admission.served(p);
            moved = true;
        }
        self.stats.queue_full_cycles += self.last_queue_full as u64;
        let end = self.clocks_before(now + 1);
        self.run_to(end);
        moved |= self.complete();
        let mut blocked = false;
        let ch = &mut links.chips[self.chip];
        for (p, port) in self.ports.iter().enumerate() {
            let out = &mut ch.mem_responses[port.channel];
            while let Some(&(tag, bytes)) = self.done[p].front() {
                if out.push(now, MemResponse { id: tag }).is_err() {
                    blocked = true;
                    break;
                }
                self.stats.bytes_in_flight_by_port[p] -= bytes as u64;
                self.done[p].pop_front();
                moved = true;
            }
        }
        let state = dram_state(moved, blocked, self.pending() > 0, active);
        record(&mut self.states, state, moved)
    }

    fn repeat_last(&mut self, cycles: u64) {
        self.states.repeat(cycles);
        self.stats.queue_full_cycles += self.last_queue_full as u64 * cycles;
    }

    /// Every next cycle while a request is inside (DRAMsim3 may finish a
    /// burst in any clock) or waits for room (DRAMsim3 frees it in its own
    /// time: a full write buffer drains with no answer); none otherwise, so
    /// an idle DRAM sleeps, and its missed clocks are run when it wakes.
    fn next_event(&self, now: u64) -> Option<u64> {
        (self.pending() > 0 || self.last_queue_full).then_some(now + 1)
    }

    fn states(&self) -> &StateRecord {
        &self.states
    }

    fn probe(&self) -> Probe {
        Probe {
            states: self.states.counts,
            dram: Some((self.stats.clone(), self.ports.clone())),
            ..Probe::default()
        }
    }

    fn latencies(&self) -> crate::chip::kernel::latency::UnitLatencies<'_> {
        vec![("dram", "queue", &self.queue_delay.log)] // latency hook
    }

    fn describe(&self) -> String {
        format!(
            "dram (DRAMsim3 {} x{}, {}, {} bursts inside, {} answers waiting)",
            self.part.name,
            self.channels,
            self.states.last.name(),
            self.inside,
            self.done.iter().map(VecDeque::len).sum::<usize>()
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::chip::config::DramPart;
    use crate::chip::messages::MemRequest;
    use crate::chip::testing::Bench;

    fn dram(part: DramPart, channels: u32, clock_ghz: f64) -> Dramsim {
        let ports = vec![DramPort {
            name: "a",
            channel: 0,
        }];
        let params = DramsimParams {
            part: part.spec(),
            channels,
            queue_per_channel: 32,
            clock_ghz,
        };
        Dramsim::new(0, params, ports, Policy::RoundRobin).expect("DRAMsim3 starts")
    }

    fn read(id: u64, address: u64, bytes: u32) -> MemRequest {
        MemRequest {
            id,
            address,
            bytes,
            kind: DataKind::KdNode,
            write: false,
        }
    }

    /// Tick `d` alone, from cycle `start`, keeping its one channel fed with
    /// `requests` in order (as many per cycle as the channel has room for)
    /// until each is answered; returns `(cycle, id)` of each answer in the
    /// cycle a requester could first read it. As in the system, a tick in
    /// which nothing moved puts the unit to sleep until its next event or a
    /// change in its channel.
    fn run(
        d: &mut Dramsim,
        links: &mut Links,
        requests: &[MemRequest],
        start: u64,
    ) -> Vec<(u64, u64)> {
        let bench = Bench::new(&[]);
        let world = bench.world();
        let (mut next, mut answers) = (0, Vec::new());
        let mut asleep = None;
        for now in start..start + 1_000_000 {
            while let Some(r) = links.chips[0].mem_responses[0].pop(now) {
                answers.push((now, r.id));
            }
            if answers.len() == requests.len() {
                return answers;
            }
            while next < requests.len()
                && links.chips[0].mem_requests[0]
                    .push(now, requests[next])
                    .is_ok()
            {
                next += 1;
            }
            // What the wiring has the DRAM watch: its one channel.
            let watched = |links: &Links| {
                let ch = &links.chips[0];
                crate::chip::kernel::unit::Watch::new(links.chip_active(0))
                    .fifo(&ch.mem_requests[0], now)
                    .fifo(ch.responses(0), now)
            };
            if let Some((watch, wake)) = asleep
                && now < wake
                && watched(links) == watch
            {
                d.repeat_last(1);
                continue;
            }
            asleep = None;
            if !d.tick(now, links, &world).moved {
                let watch = watched(links);
                asleep = Some((watch, d.next_event(now).unwrap_or(u64::MAX)));
            }
        }
        panic!("{} of {} answered", answers.len(), requests.len());
    }

    /// `n` line reads at consecutive addresses, and at addresses scattered
    /// over 1 GiB.
    fn streams(n: u64) -> (Vec<MemRequest>, Vec<MemRequest>) {
        let sequential = (0..n).map(|i| read(i, i * 64, 64)).collect();
        let mut x = 12_345u64;
        let random = (0..n)
            .map(|i| {
                x = x
                    .wrapping_mul(6_364_136_223_846_793_005)
                    .wrapping_add(1_442_695_040_888_963_407);
                read(i, (x >> 40) * 64, 64)
            })
            .collect();
        (sequential, random)
    }

    #[test]
    fn a_read_costs_a_row_miss_then_a_row_hit_then_a_row_conflict() {
        // DDR3-1600 at a 0.8 GHz chip clock: one DRAM clock per cycle. A
        // request pushed at `t` is seen at `t + 1`, enters DRAMsim3 then,
        // and reaches its command queue in that clock.
        let mut d = dram(DramPart::Ddr3_1600, 1, 0.8);
        let mut links = Links::single_chip(64, 1);
        // Closed bank: ACT at 2, READ at 2 + tRCD 11 = 13, data done at
        // 13 + CL 11 + 4 burst clocks = 28, readable at 29.
        assert_eq!(run(&mut d, &mut links, &[read(1, 0, 64)], 0), [(29, 1)]);
        // The next line of the open row: READ at 1002, done at 1017.
        assert_eq!(
            run(&mut d, &mut links, &[read(2, 64, 64)], 1000),
            [(1018, 2)]
        );
        // 1 MiB on: another row of bank 0 (8 KiB rows, 8 banks). PRE at
        // 2002, ACT at 2002 + tRP 11, READ at 2013 + 11, done at 2039.
        assert_eq!(
            run(&mut d, &mut links, &[read(3, 1 << 20, 64)], 2000),
            [(2040, 3)]
        );
        assert_eq!(d.stats.bytes_read, 3 * 64);
        // Three bursts of 4 clocks each on the data bus.
        assert_eq!(d.stats.busy_cycles, 12);
        // The reads entered at 1, 1001 and 2001 and issued READ at 13, 1002
        // and 2024: queueing delays of 12, 1 and 23 cycles.
        let queued = |d: &Dramsim| {
            let s = d.queue_delay.log.summary();
            (s.count, s.p50_cycles, s.max_cycles, s.mean_cycles)
        };
        assert_eq!(queued(&d), (3, 12, 23, 12.0));
        // HBM2 at a 1 GHz chip clock, the same three reads: tRCDRD 14, CL
        // 14, 2 burst clocks, tRP 14; another row of bank 0 of channel 0
        // is 256 KiB on (2 KiB rows, 8 channels, 16 banks).
        let mut d = dram(DramPart::Hbm2, 8, 1.0);
        let mut links = Links::single_chip(64, 1);
        assert_eq!(run(&mut d, &mut links, &[read(1, 0, 64)], 0), [(33, 1)]);
        assert_eq!(
            run(&mut d, &mut links, &[read(2, 64, 64)], 1000),
            [(1019, 2)]
        );
        assert_eq!(
            run(&mut d, &mut links, &[read(3, 256 << 10, 64)], 2000),
            [(2047, 3)]
        );
        // READ at 16, 1002 and 2030 (ACT at 2, 2016).
        assert_eq!(queued(&d), (3, 15, 29, 15.0));
    }

    #[test]
    fn sequential_reads_reach_the_peak_and_random_ones_lose_to_row_misses() {
        let n = 4096;
        let (sequential, random) = streams(n);
        let bytes_per_cycle = |requests: &[MemRequest]| {
            let mut d = dram(DramPart::Ddr3_1600, 1, 0.8);
            let mut links = Links::single_chip(64, 1);
            let answers = run(&mut d, &mut links, requests, 0);
            let mut ids: Vec<u64> = answers.iter().map(|a| a.1).collect();
            ids.sort_unstable();
            assert_eq!(ids, (0..n).collect::<Vec<_>>(), "each answered once");
            assert_eq!(d.stats.bytes_read, n * 64);
            assert_eq!(d.stats.busy_cycles, n * 4);
            (n * 64) as f64 / answers.last().expect("answers").0 as f64
        };
        // The peak is 64 bytes per 4 clocks: 16 bytes per cycle here.
        let (s, r) = (bytes_per_cycle(&sequential), bytes_per_cycle(&random));
        assert!(s > 0.95 * 16.0, "sequential {s} bytes per cycle");
        assert!(r < 0.7 * 16.0, "random {r} bytes per cycle");
        assert!(s > 1.4 * r, "sequential {s}, random {r}");
    }

    #[test]
    fn hbm2_channels_share_a_stream() {
        // A 1.5 GHz chip on one 8-channel stack: 256 GB/s are 170.7 bytes
        // per cycle; a stream spreads over the channels 2 KiB at a time.
        let n = 8192;
        let (sequential, random) = streams(n);
        let mut rates = Vec::new();
        for requests in [&sequential, &random] {
            let mut d = dram(DramPart::Hbm2, 8, 1.5);
            let mut links = Links::single_chip(256, 1);
            let answers = run(&mut d, &mut links, requests, 0);
            assert_eq!(d.stats.bytes_read, n * 64);
            rates.push((n * 64) as f64 / answers.last().expect("answers").0 as f64);
        }
        assert!(rates[0] > 0.8 * 170.7, "sequential {rates:?}");
        assert!(rates[0] > 1.2 * rates[1], "{rates:?}");
    }

    #[test]
    fn a_long_write_is_split_into_bursts_and_a_short_read_is_one() {
        let mut d = dram(DramPart::Ddr3_1600, 1, 0.8);
        let mut links = Links::single_chip(64, 1);
        let write = MemRequest {
            id: 7,
            address: 4096,
            bytes: 256,
            kind: DataKind::TileData,
            write: true,
        };
        // Posted: each burst is acknowledged a clock after it enters, and
        // the request when its fourth is.
        let got = run(&mut d, &mut links, &[write, read(8, 8200, 16)], 0);
        assert_eq!(got.iter().map(|g| g.1).collect::<Vec<_>>(), [7, 8]);
        assert_eq!(d.stats.requests, 2);
        assert_eq!((d.stats.bytes_written, d.stats.bytes_read), (256, 16));
        assert_eq!(
            d.stats.bytes_by_port_kind[0][DataKind::TileData as usize],
            256
        );
        assert_eq!(d.stats.max_queued, 5);
        assert_eq!(d.stats.busy_cycles, 5 * 4);
        // Every byte taken was answered.
        assert_eq!(d.stats.bytes_in_flight_by_port, [0]);
    }

    #[test]
    fn writes_beyond_the_write_buffer_wait_for_it_to_drain() {
        // 32 writes fill a channel's write buffer; the others wait in the
        // channel while DRAMsim3 drains it, which no answer announces.
        let mut d = dram(DramPart::Ddr3_1600, 1, 0.8);
        let mut links = Links::single_chip(64, 1);
        let writes: Vec<MemRequest> = (0..48)
            .map(|i| MemRequest {
                id: i,
                address: i * 64,
                bytes: 64,
                kind: DataKind::TileData,
                write: true,
            })
            .collect();
        let got = run(&mut d, &mut links, &writes, 0);
        assert_eq!(got.len(), 48);
        assert_eq!(d.stats.bytes_written, 48 * 64);
        assert!(d.stats.queue_full_cycles > 0);
    }

    #[test]
    fn dram_clocks_follow_the_chip_clock() {
        let bench = Bench::new(&[]);
        let world = bench.world();
        for (part, clock_ghz, cycles, clocks) in [
            (DramPart::Ddr3_1600, 0.5, 1000, 1600),
            (DramPart::Hbm2, 1.5, 1500, 1000),
            (DramPart::Hbm2, 1.5, 1499, 999),
        ] {
            let mut d = dram(part, 1, clock_ghz);
            let mut links = Links::single_chip(4, 1);
            for now in 0..cycles {
                d.tick(now, &mut links, &world);
            }
            assert_eq!(d.clock, clocks, "{part:?} at {clock_ghz} GHz");
        }
    }

    #[test]
    fn dramsim3_reads_the_numbers_pmsim_wrote() {
        for part in [DramPart::Ddr3_1600, DramPart::Hbm2] {
            let spec = part.spec();
            for channels in [1, 2, 8] {
                let d = dram(part, channels, 1.0);
                assert_eq!(d.memory.tck(), spec.tck_ns);
                assert_eq!(d.memory.bus_bits() as u32, spec.bus_width);
                assert_eq!(d.memory.burst_length() as u32, spec.burst_length);
                assert_eq!(d.memory.queue_size(), 32);
            }
        }
    }

    #[test]
    fn the_scratch_folder_goes_with_the_unit() {
        let d = dram(DramPart::Ddr3_1600, 2, 0.5);
        let dir = d._scratch.0.clone();
        assert!(dir.join("pmsim.ini").is_file());
        drop(d);
        assert!(!dir.exists());
    }
}
