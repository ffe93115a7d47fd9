//! The host and its chips, and the clock that runs them.
//!
//! Each chip is a list of [`Unit`]s ticked in the order listed: the
//! controller, the ray caster, the photon gatherer, the ray cache, the
//! photon cache, the L2 (when `memory.l2_kib > 0`), then the DRAM. The host
//! ticks first. Every FIFO has one cycle of latency, so the order only
//! decides who sees a slot freed in the same cycle. The units and their
//! FIFOs come from [`crate::chip::wiring`]; which units tick in a cycle is
//! [`crate::chip::kernel::scheduler`]'s rule.
//!
//! FIFOs account their occupancy lazily, at each push and pop.

use crate::chip::kernel::links::place;
use crate::chip::kernel::scheduler::{Scheduler, Touches, tick_or_replay};
use crate::chip::kernel::state::UnitState;
use crate::chip::kernel::unit::{FifoView, Links, Unit, Watch};
use crate::chip::units::host::Host;
use crate::chip::wiring::{Wiring, wire};
use crate::chip::world::World;
use crate::config::chip::Kernel;
use crate::error::Error;
use crate::render::functional::tiles;

/// [cycles] The longest run without a call of [`System::run`]'s observer
/// (which checks for an interrupt and the time limit).
pub const OBSERVE_CYCLES: u64 = 4096;

/// One chip: its units, in tick order.
pub struct Chip {
    pub index: u32,
    pub units: Vec<Box<dyn Unit + Send>>,
    /// Per unit: what it watched after a tick in which it did not move, and
    /// the cycle its next timer fires; while both hold, it is not ticked.
    asleep: Vec<Option<(Watch, u64)>>,
    /// Per unit: the FIFOs it touches.
    touches: Vec<Touches>,
}

/// The host and its chips.
pub struct System<'w> {
    pub world: &'w World<'w>,
    pub host: Host,
    pub links: Links,
    pub chips: Vec<Chip>,
    pub cycle: u64,
    stalled_cycles: u64,
    host_asleep: Option<(Watch, u64)>,
    kernel: Kernel,
    scheduler: Scheduler,
    /// The FIFOs the host touches.
    host_touches: Touches,
    /// Units per chip (every chip is wired alike).
    units_per_chip: usize,
    /// [cycles] The run stops with [`Error::Stopped`] on reaching this cycle
    /// (`--max-cycles`; `u64::MAX` for none).
    pub stop_at: u64,
    /// Threads the run may use (see [`crate::chip::ahead::workers`]).
    pub threads: usize,
}

impl<'w> System<'w> {
    pub fn new(world: &'w World<'w>) -> Result<Self, Error> {
        let config = world.config;
        let all = tiles(config.image.width, config.image.height, config.tile.size);
        let pixels = (config.image.width * config.image.height) as usize;
        let Wiring {
            links,
            units,
            marks,
            touches,
            units_per_chip,
        } = wire(world)?;
        let n = units.len();
        let chips = units
            .into_iter()
            .enumerate()
            .map(|(c, units)| {
                let first = 1 + c * units_per_chip;
                Chip {
                    index: c as u32,
                    asleep: vec![None; units.len()],
                    touches: touches[first..first + units_per_chip].to_vec(),
                    units,
                }
            })
            .collect();
        let active = (0..n).map(|c| links.chip_active(c)).collect();
        Ok(System {
            world,
            host: Host::new(all, pixels, n),
            links,
            chips,
            cycle: 0,
            stalled_cycles: 0,
            stop_at: u64::MAX,
            threads: 1,
            host_asleep: None,
            kernel: config.sim.kernel,
            scheduler: Scheduler::new(marks, active),
            host_touches: touches[0].clone(),
            units_per_chip,
        })
    }

    /// Every unit with its chip (`None` for the host), in tick order.
    pub fn units(&self) -> impl Iterator<Item = (Option<u32>, &dyn Unit)> {
        std::iter::once((None, &self.host as &dyn Unit)).chain(self.chips.iter().flat_map(|c| {
            c.units
                .iter()
                .map(move |u| (Some(c.index), u.as_ref() as &dyn Unit))
        }))
    }

    /// Every FIFO of chip `c`: its two host links, then its own.
    pub fn fifo_views(&self, c: usize) -> impl Iterator<Item = &dyn FifoView> {
        [
            &self.links.assign[c] as &dyn FifoView,
            &self.links.finished[c],
        ]
        .into_iter()
        .chain(self.links.chips[c].views())
    }

    /// Run until the host has every tile. `observe` is called (the trace,
    /// the timeline, the waveforms and the progress bar hang on it) at
    /// every multiple of `interval`, in every cycle a tile came back, at
    /// least every [`OBSERVE_CYCLES`] cycles and after every run of
    /// skipped cycles, and, with `every_cycle`, after every cycle; skips
    /// never cross a multiple of `interval`. An error from `observe` stops
    /// the run. With `sim.skip_idle_cycles`, runs of cycles in which
    /// nothing moves are accounted at once.
    pub fn run(
        &mut self,
        interval: u64,
        every_cycle: bool,
        observe: impl FnMut(&System) -> Result<(), Error>,
    ) -> Result<(), Error> {
        let workers = crate::chip::ahead::workers(self.threads);
        let outcome = if workers == 0 {
            self.run_clock(interval, every_cycle, observe)
        } else {
            let world = self.world;
            std::thread::scope(|scope| {
                let (ports, _stop) =
                    crate::chip::ahead::start(scope, world, self.chips.len(), workers);
                for (chip, port) in self.chips.iter_mut().zip(ports) {
                    chip.units[place::GATHERER].attach_ahead(Some(port));
                }
                let outcome = self.run_clock(interval, every_cycle, observe);
                // Dropping the ports ends the workers' queue.
                for chip in &mut self.chips {
                    chip.units[place::GATHERER].attach_ahead(None);
                }
                outcome
            })
        };
        self.settle();
        outcome
    }

    /// Bring the counters of sleeping units up to the current cycle (the
    /// event kernel accounts their sleep lazily); [`System::run`] does it
    /// before every trace row and at its end.
    pub fn settle(&mut self) {
        let now = self.cycle;
        let per_chip = self.units_per_chip;
        self.scheduler.settle(0, &mut self.host, now);
        for (c, chip) in self.chips.iter_mut().enumerate() {
            for (j, u) in chip.units.iter_mut().enumerate() {
                self.scheduler.settle(1 + c * per_chip + j, u.as_mut(), now);
            }
        }
    }

    fn run_clock(
        &mut self,
        interval: u64,
        every_cycle: bool,
        mut observe: impl FnMut(&System) -> Result<(), Error>,
    ) -> Result<(), Error> {
        let window = self.world.config.sim.deadlock_cycles;
        let skip = self.world.config.sim.skip_idle_cycles;
        // The next trace row's cycle (kept, so no cycle divides).
        let mut row = (self.cycle / interval + 1) * interval;
        while !self.host.done() {
            if self.cycle >= self.stop_at {
                return Err(Error::Stopped {
                    cycle: self.cycle,
                    limit: format!("--max-cycles {}", self.stop_at),
                    what: String::new(),
                });
            }
            let now = self.cycle;
            let finished = self.host.stats.tiles_finished;
            let (progress, moved) = self.tick();
            self.cycle += 1;
            let at_row = self.cycle == row;
            if at_row {
                self.settle();
                row += interval;
            }
            if every_cycle
                || at_row
                || self.host.stats.tiles_finished != finished
                || self.cycle.is_multiple_of(OBSERVE_CYCLES)
            {
                observe(self)?;
            }
            if progress {
                self.stalled_cycles = 0;
            } else {
                self.stalled_cycles += 1;
                if self.stalled_cycles >= window {
                    return Err(self.deadlock());
                }
            }
            if moved || !skip {
                continue;
            }
            // Cycles `now + 1 ..` repeat cycle `now` until the next event,
            // the next trace row, or the end of the deadlock window.
            // A message still crossing a wide link arrives at its own time.
            let event = self
                .units()
                .filter_map(|(_, u)| u.next_event(now))
                .chain(self.links.next_arrival(now))
                .min()
                .unwrap_or(u64::MAX);
            let mut until = event.min(row).min(self.stop_at);
            if !progress {
                until = until.min(self.cycle + (window - self.stalled_cycles));
            }
            if until <= self.cycle {
                continue;
            }
            let cycles = until - self.cycle;
            self.repeat_awake(cycles);
            self.cycle = until;
            if self.cycle == row {
                self.settle();
                row += interval;
            }
            observe(self)?;
            if !progress {
                self.stalled_cycles += cycles;
                if self.stalled_cycles >= window {
                    return Err(self.deadlock());
                }
            }
        }
        Ok(())
    }

    /// Account `cycles` skipped cycles, in which nothing moved, to every
    /// unit not asleep (a sleeping one accounts them when it wakes).
    fn repeat_awake(&mut self, cycles: u64) {
        let per_chip = self.units_per_chip;
        let asleep = |g: usize| self.kernel == Kernel::Event && self.scheduler.slots[g].asleep;
        if !asleep(0) {
            self.host.repeat_last(cycles);
        }
        for (c, chip) in self.chips.iter_mut().enumerate() {
            for (j, u) in chip.units.iter_mut().enumerate() {
                if !asleep(1 + c * per_chip + j) {
                    u.repeat_last(cycles);
                }
            }
        }
    }

    /// One cycle; returns `(progress, moved)`: whether some unit was busy or
    /// moved (the deadlock detector's progress), and whether anything moved.
    pub fn tick(&mut self) -> (bool, bool) {
        match self.kernel {
            Kernel::Event => self.tick_event(),
            Kernel::Reference => self.tick_reference(),
        }
    }

    /// The reference kernel: every unit's watch compared every cycle.
    fn tick_reference(&mut self) -> (bool, bool) {
        let now = self.cycle;
        let world = self.world;
        let sleep = world.config.sim.skip_idle_cycles;
        let (state, moved) = tick_or_replay(
            &mut self.host,
            &self.host_touches,
            &mut self.host_asleep,
            now,
            &mut self.links,
            world,
            sleep,
        );
        let (mut progress, mut any_moved) = (state == UnitState::Busy || moved, moved);
        for chip in &mut self.chips {
            let units = chip.units.iter_mut().zip(&mut chip.asleep);
            for ((u, asleep), t) in units.zip(&chip.touches) {
                let (state, moved) =
                    tick_or_replay(u.as_mut(), t, asleep, now, &mut self.links, world, sleep);
                progress |= state == UnitState::Busy || moved;
                any_moved |= moved;
            }
        }
        (progress, any_moved)
    }

    /// The event kernel: a unit is ticked when marked by a change of one of
    /// its FIFOs, when its chip's activity changed, or at its timer. Only
    /// the host (tiles coming, assignments) and a chip's controller (tiles
    /// in flight, assignments taken) change a chip's activity, so it is
    /// looked at after their ticks.
    fn tick_event(&mut self) -> (bool, bool) {
        let now = self.cycle;
        let world = self.world;
        let sleep = world.config.sim.skip_idle_cycles;
        let per_chip = self.units_per_chip;
        let s = &mut self.scheduler;
        let (mut progress, mut any_moved) = (false, false);
        if !s.sleeps(0, now) {
            let t = &self.host_touches;
            let (state, moved) = s.step(0, &mut self.host, t, now, &mut self.links, world, sleep);
            progress |= state == UnitState::Busy || moved;
            any_moved |= moved;
            for c in 0..self.chips.len() {
                s.notice_activity(&self.links, c, per_chip, now);
            }
        }
        for (c, chip) in self.chips.iter_mut().enumerate() {
            let base = 1 + c * per_chip;
            let (units, touches) = (&mut chip.units[..per_chip], &chip.touches[..per_chip]);
            for j in 0..per_chip {
                if s.sleeps(base + j, now) {
                    continue;
                }
                let u = units[j].as_mut();
                let (state, moved) =
                    s.step(base + j, u, &touches[j], now, &mut self.links, world, sleep);
                progress |= (state == UnitState::Busy) | moved;
                any_moved |= moved;
                if j == place::CONTROLLER {
                    s.notice_activity(&self.links, c, per_chip, now);
                }
            }
        }
        (progress || s.sleeping_busy > 0, any_moved)
    }

    fn deadlock(&self) -> Error {
        let mut waiting = Vec::new();
        let mut full = Vec::new();
        for (chip, u) in self.units() {
            if let Some(c) = chip
                && u.states().last != UnitState::Idle
            {
                waiting.push(format!("chip{c}.{}", u.describe()));
            }
        }
        for c in 0..self.chips.len() {
            for f in self.fifo_views(c) {
                if f.occupancy() >= f.capacity_messages() {
                    full.push(format!(
                        "chip{c}.{} ({}/{})",
                        f.name(),
                        f.occupancy(),
                        f.capacity_messages()
                    ));
                }
            }
        }
        let list = |v: Vec<String>| {
            if v.is_empty() {
                "none".to_string()
            } else {
                v.join(", ")
            }
        };
        // The one way known to deadlock the chip says so.
        let cause = if crate::fault::injected("stalling-controller") {
            "; cause: the injected fault stalling-controller stops the controller reading \
             its inputs while a send is blocked, which closes the loop controller -> ray caster \
             -> photon gatherer -> controller (docs/architecture.md, \"Deadlock\")"
        } else {
            ""
        };
        Error::Deadlock {
            cycle: self.cycle,
            message: format!(
                "nothing moved for {} cycles with {} of {} tiles unfinished; units waiting: {}; full FIFOs: {}{cause}",
                self.stalled_cycles,
                self.host.tiles_total() - self.host.stats.tiles_finished as usize,
                self.host.tiles_total(),
                list(waiting),
                list(full),
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::chip::kernel::scheduler::HostLink;
    use crate::chip::testing::Bench;

    /// The operation count of every FIFO of the system: per chip, its two
    /// host links, then its own in [`crate::chip::kernel::links::ChipLinks::views`] order.
    fn ops(links: &Links) -> Vec<Vec<u64>> {
        (0..links.chips.len())
            .map(|c| {
                [links.assign[c].ops(), links.finished[c].ops()]
                    .into_iter()
                    .chain(links.chips[c].views().map(|f| f.ops()))
                    .collect()
            })
            .collect()
    }

    /// The FIFOs whose count changed between `before` and `after` that
    /// `touches` does not hold, by name.
    fn strangers(
        before: &[Vec<u64>],
        after: &[Vec<u64>],
        touches: &Touches,
        links: &Links,
    ) -> Vec<String> {
        let mut found = Vec::new();
        for (c, (b, a)) in before.iter().zip(after).enumerate() {
            for (k, (x, y)) in b.iter().zip(a).enumerate() {
                if x == y {
                    continue;
                }
                let known = match k {
                    0 => touches.host_links.contains(&HostLink::Assign(c)),
                    1 => touches.host_links.contains(&HostLink::Finished(c)),
                    k => touches.chip == Some(c) && touches.chip_links.contains(&(k - 2)),
                };
                if !known {
                    let name = match k {
                        0 | 1 => ["tile_assignments", "finished_tiles"][k],
                        k => links.chips[c].view(k - 2).name(),
                    };
                    found.push(format!("chip{c}.{name}"));
                }
            }
        }
        found
    }

    /// A unit that pushed into or popped from a FIFO the wiring did not
    /// give it would not be flagged by that FIFO's changes, and the event
    /// kernel would let it sleep through them: the outputs would change
    /// only with `sim.skip_idle_cycles`, silently. So every unit, ticked
    /// every cycle of whole frames (one chip and the fused answer path,
    /// two chips with an L2), changes only the FIFOs in its touches.
    #[test]
    fn every_unit_changes_only_the_fifos_the_wiring_gave_it() {
        let runs: [&[&str]; 2] = [
            &["image.width=8", "image.height=8"],
            &[
                "image.width=8",
                "image.height=8",
                "chips=2",
                "memory.l2_kib=64",
                "sim.kernel=reference",
            ],
        ];
        for sets in runs {
            let bench = Bench::new(sets);
            let world = bench.world();
            let mut s = System::new(&world).expect("the fixed DRAM");
            let mut ticks = 0u64;
            while !s.host.done() {
                assert!(s.cycle < 5_000_000, "{sets:?}: the frame did not finish");
                let now = s.cycle;
                let before = ops(&s.links);
                s.host.tick(now, &mut s.links, &world);
                let after = ops(&s.links);
                let wrong = strangers(&before, &after, &s.host_touches, &s.links);
                assert!(wrong.is_empty(), "{sets:?}: the host changed {wrong:?}");
                for chip in &mut s.chips {
                    for (u, t) in chip.units.iter_mut().zip(&chip.touches) {
                        let before = ops(&s.links);
                        u.tick(now, &mut s.links, &world);
                        let after = ops(&s.links);
                        let wrong = strangers(&before, &after, t, &s.links);
                        assert!(wrong.is_empty(), "{sets:?}: {} changed {wrong:?}", u.name());
                        ticks += (before != after) as u64;
                    }
                }
                s.cycle += 1;
            }
            assert!(ticks > 1000, "{sets:?}: the units moved messages");
        }
    }
}
