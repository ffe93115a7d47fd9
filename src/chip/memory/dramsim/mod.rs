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
use crate::chip::kernel::unit::{Links, Probe, Role, Tick, Unit, UnitCore};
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
    core: UnitCore,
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
            core: UnitCore::new("dram", Role::Dram),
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
    fn core(&self) -> &UnitCore {
        &self.core
    }

    fn core_mut(&mut self) -> &mut UnitCore {
        &mut self.core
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
        self.core.record(state, moved)
    }

    fn repeat_counters(&mut self, cycles: u64) {
        self.stats.queue_full_cycles += self.last_queue_full as u64 * cycles;
    }

    /// Every next cycle while a request is inside (DRAMsim3 may finish a
    /// burst in any clock) or waits for room (DRAMsim3 frees it in its own
    /// time: a full write buffer drains with no answer); none otherwise, so
    /// an idle DRAM sleeps, and its missed clocks are run when it wakes.
    fn next_event(&self, now: u64) -> Option<u64> {
        (self.pending() > 0 || self.last_queue_full).then_some(now + 1)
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
            "dram (DRAMsim3 {} x{}, {}, {} bursts inside, {} answers waiting)",
            self.part.name,
            self.channels,
            self.core.states.last.name(),
            self.inside,
            self.done.iter().map(VecDeque::len).sum::<usize>()
        )
    }
}

#[cfg(test)]
mod tests;
