//! Wiring: builds the host and the chips from the configuration, connects
//! their FIFOs, and runs the clock.
//!
//! Each chip is a list of [`Unit`]s ticked in the order listed: the
//! controller, the ray caster, the photon gatherer, the ray cache, the
//! photon cache, the L2 (when `memory.l2_kib > 0`), then the DRAM. The host
//! ticks first. Every FIFO has one cycle of latency, so the order only
//! decides who sees a slot freed in the same cycle.
//!
//! Memory channels (request and response FIFOs), by [`Channel`] index:
//! the ray caster to the ray cache, the photon gatherer to the photon
//! cache, the controller's frame-buffer writes to the DRAM, each cache to
//! the level below it, and the L2 to the DRAM.
//!
//! The DRAM is the fixed model ([`Dram`]) or, with `memory.dram_model =
//! "dramsim3"` and the cargo feature `dramsim3`, DRAMsim3
//! (`crate::chip::dramsim`): the same ports and channels either way.
//!
//! FIFOs account their occupancy lazily, at each push and pop.

use crate::chip::World;
use crate::chip::answers::AnswerQueue;
use crate::chip::cache::{Cache, CacheParams, CachePort};
use crate::chip::config::{DramModel, Kernel};
use crate::chip::controller::Controller;
use crate::chip::dram::{Dram, DramParams, DramPort};
use crate::chip::fifo::{Fifo, Mark};
use crate::chip::gatherer::Gatherer;
use crate::chip::host::Host;
use crate::chip::ray_caster::RayCaster;
use crate::chip::state::UnitState;
use crate::chip::unit::{Channel, ChipLinks, FifoView, Links, Unit, Watch};
use crate::error::Error;
use crate::render::functional::tiles;
use std::sync::atomic::Ordering;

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

/// Tick `unit` in cycle `now`, or replay its last cycle if it sleeps (see
/// [`Watch`]); returns `(state, moved)`.
#[inline]
#[allow(clippy::too_many_arguments)] // the reference kernel's one call
fn tick_or_replay(
    unit: &mut dyn Unit,
    touches: &Touches,
    asleep: &mut Option<(Watch, u64)>,
    now: u64,
    links: &mut Links,
    world: &World,
    sleep: bool,
) -> (UnitState, bool) {
    if let Some((watch, wake)) = *asleep
        && now < wake
        && touches.watch(links, now) == watch
    {
        unit.repeat_last(1);
        return (unit.states().last, false);
    }
    let t = unit.tick(now, links, world);
    *asleep = None;
    if sleep && !t.moved {
        let watch = touches.watch(links, now);
        *asleep = Some((watch, unit.next_event(now).unwrap_or(u64::MAX)));
    }
    (t.state, t.moved)
}

/// A host link by where it sits in [`Links`]: the assignments to chip
/// `c`, or chip `c`'s finished tiles.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum HostLink {
    Assign(usize),
    Finished(usize),
}

/// What one unit's tick depends on outside itself, from the wiring: the
/// FIFOs it reads or writes, and whose activity it sees (its chip's; the
/// host sees none). No unit lists its FIFOs: a FIFO a unit uses is in the
/// wiring, so it is here.
#[derive(Clone, Debug, Default)]
struct Touches {
    /// The chip of a chip's unit (`None`: the host).
    chip: Option<usize>,
    host_links: Vec<HostLink>,
    /// Places in the chip's [`ChipLinks::view`].
    chip_links: Vec<usize>,
}

impl Touches {
    /// The unit's [`Watch`] in cycle `now`.
    fn watch(&self, links: &Links, now: u64) -> Watch {
        let active = self.chip.is_none_or(|c| links.chip_active(c));
        let w = self
            .host_links
            .iter()
            .fold(Watch::new(active), |w, &r| match r {
                HostLink::Assign(c) => w.fifo(&links.assign[c], now),
                HostLink::Finished(c) => w.fifo(&links.finished[c], now),
            });
        match self.chip {
            Some(c) => {
                let ch = &links.chips[c];
                self.chip_links
                    .iter()
                    .fold(w, |w, &k| w.fifo(ch.view(k), now))
            }
            None => w,
        }
    }

    /// The first cycle after `now` in which a message not yet visible in
    /// one of the unit's FIFOs arrives (`u64::MAX`: none); all the event
    /// kernel needs of the watch.
    #[inline]
    fn arrival(&self, links: &Links, now: u64) -> u64 {
        let mut first = u64::MAX;
        for &r in &self.host_links {
            let at = match r {
                HostLink::Assign(c) => links.assign[c].arrival_after(now),
                HostLink::Finished(c) => links.finished[c].arrival_after(now),
            };
            first = first.min(at.unwrap_or(u64::MAX));
        }
        if let Some(c) = self.chip {
            let ch = &links.chips[c];
            for &k in &self.chip_links {
                first = first.min(ch.arrival_after(k, now).unwrap_or(u64::MAX));
            }
        }
        first
    }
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

/// The memory channels of a chip, as the wiring numbers them.
struct ChannelPlan {
    requests: Vec<Fifo<crate::chip::messages::MemRequest>>,
    responses: Vec<Fifo<crate::chip::messages::MemResponse>>,
    /// Per channel: the requester and the server, by [`place`].
    ends: Vec<[usize; 2]>,
}

impl ChannelPlan {
    fn add(
        &mut self,
        requests: &'static str,
        responses: &'static str,
        depth: u32,
        answers: u32,
        ends: [usize; 2],
    ) -> Channel {
        self.requests.push(Fifo::new(requests, depth));
        self.responses.push(Fifo::new(responses, answers));
        self.ends.push(ends);
        self.requests.len() - 1
    }
}

pub use crate::chip::links::{UNIT_LINKS, place};

/// What the event kernel keeps of one unit.
struct Slot {
    /// Set by a change of a FIFO the unit reads or writes.
    mark: Mark,
    /// The unit did not move in its last tick and its inputs have not
    /// changed since: it is not ticked until marked or `wake`.
    asleep: bool,
    /// While asleep: the first cycle not yet accounted by `repeat_last`.
    since: u64,
    /// While asleep: its next timer, or the next arrival on one of its links.
    wake: u64,
}

impl Slot {
    fn new(mark: Mark) -> Self {
        Slot {
            mark,
            asleep: false,
            since: 0,
            wake: 0,
        }
    }
}

/// What the event kernel keeps per unit (indexed as [`System::units`]
/// lists them: the host, then each chip's units in tick order).
struct Scheduler {
    slots: Vec<Slot>,
    /// Sleeping units whose last state was busy (each cycle counts as
    /// progress for the deadlock detector, as the reference's replays do).
    sleeping_busy: usize,
    /// Per chip: [`Links::chip_active`] when last looked at.
    active: Vec<bool>,
}

impl Scheduler {
    /// Unit `g` sleeps in cycle `now`: not marked, and no timer due.
    #[inline(always)]
    fn sleeps(&self, g: usize, now: u64) -> bool {
        let slot = &self.slots[g];
        slot.asleep && now < slot.wake && !slot.mark.load(Ordering::Relaxed)
    }

    /// Tick unit `g` in cycle `now` (it does not sleep, see
    /// [`Scheduler::sleeps`]), first accounting the cycles it slept;
    /// returns `(state, moved)`.
    #[inline]
    #[allow(clippy::too_many_arguments)] // the event kernel's hot call, kept flat
    fn step(
        &mut self,
        g: usize,
        unit: &mut dyn Unit,
        touches: &Touches,
        now: u64,
        links: &mut Links,
        world: &World,
        sleep: bool,
    ) -> (UnitState, bool) {
        let slot = &mut self.slots[g];
        if slot.asleep {
            unit.repeat_last(now - slot.since);
            slot.asleep = false;
            self.sleeping_busy -= (unit.states().last == UnitState::Busy) as usize;
        }
        let t = unit.tick(now, links, world);
        slot.mark.store(false, Ordering::Relaxed);
        if sleep && !t.moved {
            slot.asleep = true;
            slot.since = now + 1;
            slot.wake = unit
                .next_event(now)
                .unwrap_or(u64::MAX)
                .min(touches.arrival(links, now));
            self.sleeping_busy += (t.state == UnitState::Busy) as usize;
        }
        (t.state, t.moved)
    }

    /// Mark every unit of a chip whose activity ([`Links::chip_active`])
    /// changed: each watches it.
    #[inline]
    fn notice_activity(&mut self, links: &Links, c: usize, per_chip: usize) {
        let active = links.chip_active(c);
        if active != self.active[c] {
            self.active[c] = active;
            let base = 1 + c * per_chip;
            for slot in &self.slots[base..base + per_chip] {
                slot.mark.store(true, Ordering::Relaxed);
            }
        }
    }

    /// Account the cycles a sleeping unit `g` slept up to `now`.
    fn settle(&mut self, g: usize, unit: &mut dyn Unit, now: u64) {
        let slot = &mut self.slots[g];
        if slot.asleep && now > slot.since {
            unit.repeat_last(now - slot.since);
            slot.since = now;
        }
    }
}

impl<'w> System<'w> {
    pub fn new(world: &'w World<'w>) -> Result<Self, Error> {
        let config = world.config;
        let n = config.chips as usize;
        let all = tiles(config.image.width, config.image.height, config.tile.size);
        let pixels = (config.image.width * config.image.height) as usize;
        let depth = config.fifos.depth;
        let mut chip_links = Vec::with_capacity(n);
        let mut chips = Vec::with_capacity(n);
        let mut channel_ends = Vec::new();
        for c in 0..n {
            let (links, units, ends) = wire_chip(world, c, depth)?;
            chip_links.push(links);
            channel_ends = ends;
            chips.push(Chip {
                index: c as u32,
                asleep: vec![None; units.len()],
                touches: Vec::new(),
                units,
            });
        }
        let units_per_chip = chips.first().map_or(0, |c| c.units.len());
        let total = 1 + n * units_per_chip;
        let marks: Vec<Mark> = (0..total).map(|_| Mark::default()).collect();
        let mut links = Links {
            assign: (0..n)
                .map(|_| Fifo::new("tile_assignments", config.fifos.tile_queue))
                .collect(),
            finished: (0..n).map(|_| Fifo::new("finished_tiles", depth)).collect(),
            chips: chip_links,
            tiles_coming: true,
        };
        // Both ends of every FIFO, as global unit indices (the host is 0).
        let global = |c: usize, place: usize| (1 + c * units_per_chip + place) as u32;
        let ends = |[writer, reader]: [u32; 2]| {
            [
                marks[writer as usize].clone(),
                marks[reader as usize].clone(),
            ]
        };
        let mut touches = vec![Touches::default(); total];
        for c in 0..n {
            let controller = global(c, place::CONTROLLER);
            links.assign[c].connect(ends([0, controller]));
            links.finished[c].connect(ends([controller, 0]));
            for r in [HostLink::Assign(c), HostLink::Finished(c)] {
                touches[0].host_links.push(r);
                touches[controller as usize].host_links.push(r);
            }
            let unit_links = UNIT_LINKS.iter().map(|&(_, from, to)| [from, to]);
            let channels = channel_ends
                .iter()
                .flat_map(|&[requester, server]| [[requester, server], [server, requester]]);
            let fifos = links.chips[c].views_mut().zip(unit_links.chain(channels));
            for (k, (fifo, [from, to])) in fifos.enumerate() {
                let [from, to] = [global(c, from), global(c, to)];
                fifo.connect(ends([from, to]));
                for g in [from, to] {
                    touches[g as usize].chip_links.push(k);
                    touches[g as usize].chip = Some(c);
                }
            }
        }
        for (c, chip) in chips.iter_mut().enumerate() {
            let first = global(c, 0) as usize;
            chip.touches = touches[first..first + units_per_chip].to_vec();
        }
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
            scheduler: Scheduler {
                slots: marks.into_iter().map(Slot::new).collect(),
                sleeping_busy: 0,
                active,
            },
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

    /// Run until the host has every tile. `observe` is called after every
    /// cycle ticked and after every run of skipped cycles (the trace, the
    /// timeline and the progress bar hang on it); skips never cross a
    /// multiple of `interval`. An error from `observe` stops the run. With
    /// `sim.skip_idle_cycles`, runs of cycles in which nothing moves are
    /// accounted at once.
    pub fn run(
        &mut self,
        interval: u64,
        observe: impl FnMut(&System) -> Result<(), Error>,
    ) -> Result<(), Error> {
        let workers = crate::chip::ahead::workers(self.threads);
        let outcome = if workers == 0 {
            self.run_clock(interval, observe)
        } else {
            let world = self.world;
            std::thread::scope(|scope| {
                let (ports, _stop) =
                    crate::chip::ahead::start(scope, world, self.chips.len(), workers);
                for (chip, port) in self.chips.iter_mut().zip(ports) {
                    chip.units[place::GATHERER].attach_ahead(Some(port));
                }
                let outcome = self.run_clock(interval, observe);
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
            let (progress, moved) = self.tick();
            self.cycle += 1;
            if self.cycle == row {
                self.settle();
                row += interval;
            }
            observe(self)?;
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
                s.notice_activity(&self.links, c, per_chip);
            }
        }
        for (c, chip) in self.chips.iter_mut().enumerate() {
            let base = 1 + c * per_chip;
            for (j, (u, t)) in chip.units.iter_mut().zip(&chip.touches).enumerate() {
                if s.sleeps(base + j, now) {
                    continue;
                }
                let (state, moved) =
                    s.step(base + j, u.as_mut(), t, now, &mut self.links, world, sleep);
                progress |= state == UnitState::Busy || moved;
                any_moved |= moved;
                if j == place::CONTROLLER {
                    s.notice_activity(&self.links, c, per_chip);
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

/// A chip's links, its units in tick order, and each memory channel's
/// requester and server (by [`place`]).
type Wired = (ChipLinks, Vec<Box<dyn Unit + Send>>, Vec<[usize; 2]>);

/// The links and units of chip `c`; the DRAM is the model
/// `memory.dram_model` names.
fn wire_chip(world: &World, c: usize, depth: u32) -> Result<Wired, Error> {
    let config = world.config;
    let m = &config.memory;
    let rc = &config.ray_caster;
    let g = &config.gatherer;
    // Response FIFOs of the units hold at least one response per context,
    // so a memory answer never waits on the unit's own backlog forever.
    let ray_contexts = rc.pipelines * rc.rays_per_pipeline;
    let gather_contexts = g.engines * g.gathers_per_engine;
    let mut ch = ChannelPlan {
        requests: Vec::new(),
        responses: Vec::new(),
        ends: Vec::new(),
    };
    use place::*;
    let (below_l1, dram) = if m.l2_kib > 0 { (L2, L2 + 1) } else { (L2, L2) };
    let ray_mem = ch.add(
        "ray_mem_requests",
        "ray_mem_responses",
        depth,
        depth.max(ray_contexts),
        [RAY_CASTER, RAY_CACHE],
    );
    let photon_mem = ch.add(
        "photon_mem_requests",
        "photon_mem_responses",
        depth,
        depth.max(gather_contexts),
        [GATHERER, PHOTON_CACHE],
    );
    let tile_mem = ch.add(
        "tile_mem_requests",
        "tile_mem_responses",
        depth,
        depth,
        [CONTROLLER, dram],
    );
    let ray_below = ch.add(
        "ray_cache_misses",
        "ray_cache_fills",
        depth,
        depth,
        [RAY_CACHE, below_l1],
    );
    let photon_below = ch.add(
        "photon_cache_misses",
        "photon_cache_fills",
        depth,
        depth,
        [PHOTON_CACHE, below_l1],
    );
    let cache = |kib: u32, hit_cycles: u32, mshrs: u32| CacheParams {
        size_bytes: kib as u64 * 1024,
        line_bytes: m.line_bytes,
        ways: m.ways,
        hit_cycles,
        mshrs,
        ports: m.cache_ports,
    };
    let policy = m.arbitration;
    let mut units: Vec<Box<dyn Unit + Send>> = vec![
        Box::new(Controller::new(world, c, tile_mem)),
        Box::new(RayCaster::new(world, c, ray_mem)),
        Box::new(Gatherer::new(world, c, photon_mem)),
        Box::new(Cache::new(
            "ray_cache",
            c,
            cache(m.ray_cache_kib, m.hit_cycles, m.mshrs),
            vec![CachePort { channel: ray_mem }],
            ray_below,
            policy,
        )),
        Box::new(Cache::new(
            "photon_cache",
            c,
            cache(m.photon_cache_kib, m.hit_cycles, m.mshrs),
            vec![CachePort {
                channel: photon_mem,
            }],
            photon_below,
            policy,
        )),
    ];
    let tile_port = DramPort {
        name: "controller",
        channel: tile_mem,
    };
    let dram_ports = if m.l2_kib > 0 {
        let l2_below = ch.add("l2_misses", "l2_fills", depth, depth, [L2, dram]);
        let above = [ray_below, photon_below];
        units.push(Box::new(Cache::new(
            "l2",
            c,
            cache(m.l2_kib, m.l2_hit_cycles, m.mshrs * above.len() as u32),
            above.iter().map(|&channel| CachePort { channel }).collect(),
            l2_below,
            policy,
        )));
        vec![
            DramPort {
                name: "l2",
                channel: l2_below,
            },
            tile_port,
        ]
    } else {
        vec![
            DramPort {
                name: "ray_cache",
                channel: ray_below,
            },
            DramPort {
                name: "photon_cache",
                channel: photon_below,
            },
            tile_port,
        ]
    };
    units.push(match m.dram_model {
        DramModel::Fixed => Box::new(Dram::new(
            c,
            DramParams {
                bytes_per_cycle: m.dram_bytes_per_cycle(config.chip.clock_ghz),
                latency_cycles: m.dram_latency_cycles(config.chip.clock_ghz),
                queue: m.dram_queue,
            },
            dram_ports,
            policy,
        )),
        DramModel::Dramsim3 => dramsim3(config, c, dram_ports)?,
    });
    debug_assert_eq!(units.len(), dram + 1, "the DRAM ticks last");
    let width = config.fifos.link_bytes_per_cycle;
    let mut links = ChipLinks::new(depth, width, ch.requests, ch.responses);
    if config.sim.kernel == Kernel::Event {
        // The first-level caches answer their engines on the fused path.
        for l1 in [ray_mem, photon_mem] {
            let f = &links.mem_responses[l1];
            links.answers[l1] = Some(AnswerQueue::new(f.name, f.capacity() as u32));
        }
    }
    Ok((links, units, ch.ends))
}

/// DRAMsim3 as chip `c`'s DRAM: the part of `memory.dramsim3_part` with the
/// channels that give `memory.dram_gbps`.
#[cfg(feature = "dramsim3")]
fn dramsim3(
    config: &crate::config::Config,
    c: usize,
    ports: Vec<DramPort>,
) -> Result<Box<dyn Unit + Send>, Error> {
    let m = &config.memory;
    let part = m.dramsim3_part.spec();
    let channels = part
        .channels(m.dram_gbps)
        .map_err(|message| Error::Config {
            key: "memory.dram_gbps".into(),
            message,
        })?;
    let params = crate::chip::dramsim::DramsimParams {
        part,
        channels,
        queue_per_channel: (m.dram_queue / channels).max(1),
        clock_ghz: config.chip.clock_ghz,
    };
    let dram = crate::chip::dramsim::Dramsim::new(c, params, ports, m.arbitration)?;
    Ok(Box::new(dram))
}

/// Without the feature there is no DRAMsim3 (the validation says so first).
#[cfg(not(feature = "dramsim3"))]
fn dramsim3(
    _config: &crate::config::Config,
    _c: usize,
    _ports: Vec<DramPort>,
) -> Result<Box<dyn Unit + Send>, Error> {
    Err(crate::chip::config::dramsim3_unavailable())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::chip::state::StateRecord;
    use crate::chip::testing::Bench;
    use crate::chip::unit::{Probe, Role, Tick};
    use std::sync::Arc;
    use std::sync::atomic::AtomicBool;

    /// A unit that never moves, with an optional timer; it records the
    /// cycles it was ticked in.
    struct Sleeper {
        timer: Option<u64>,
        ticked: Vec<u64>,
        states: StateRecord,
    }

    impl Unit for Sleeper {
        fn name(&self) -> &'static str {
            "sleeper"
        }
        fn role(&self) -> Role {
            Role::Compute
        }
        fn tick(&mut self, now: u64, _links: &mut Links, _world: &World) -> Tick {
            self.ticked.push(now);
            self.states.record(UnitState::Starved);
            Tick {
                state: UnitState::Starved,
                moved: false,
            }
        }
        fn repeat_last(&mut self, cycles: u64) {
            self.states.repeat(cycles);
        }
        fn next_event(&self, now: u64) -> Option<u64> {
            self.timer.filter(|&t| t > now)
        }
        fn states(&self) -> &StateRecord {
            &self.states
        }
        fn probe(&self) -> Probe {
            Probe::default()
        }
    }

    fn scheduler(units: usize) -> Scheduler {
        Scheduler {
            slots: (0..units)
                .map(|_| Slot::new(Arc::new(AtomicBool::new(false))))
                .collect(),
            sleeping_busy: 0,
            active: vec![true],
        }
    }

    /// Cycles `0..cycles` of the event kernel's loop over one unit, with
    /// its flag set (a push into a FIFO it reads) in the cycles `marked`.
    fn run(unit: &mut Sleeper, cycles: u64, marked: &[u64]) {
        let bench = Bench::new(&[]);
        let world = bench.world();
        let mut links = Links::single_chip(4, 1);
        let mut s = scheduler(1);
        for now in 0..cycles {
            if marked.contains(&now) {
                s.slots[0].mark.store(true, Ordering::Relaxed);
            }
            if !s.sleeps(0, now) {
                s.step(0, unit, &Touches::default(), now, &mut links, &world, true);
            }
        }
        s.settle(0, unit, cycles);
    }

    #[test]
    fn an_unmarked_unit_is_not_ticked_and_its_sleep_is_accounted() {
        let mut u = Sleeper {
            timer: None,
            ticked: Vec::new(),
            states: StateRecord::default(),
        };
        run(&mut u, 100, &[]);
        assert_eq!(u.ticked, vec![0], "asleep after its first tick");
        assert_eq!(u.states.counts.get(UnitState::Starved), 100);
    }

    #[test]
    fn a_marked_unit_ticks_in_the_cycle_it_is_marked_in_and_then_sleeps() {
        let mut u = Sleeper {
            timer: None,
            ticked: Vec::new(),
            states: StateRecord::default(),
        };
        // Marked before its place in cycle 5 (by a unit earlier in the
        // order) and twice in cycle 9: one tick each time.
        run(&mut u, 20, &[5, 9, 9]);
        assert_eq!(u.ticked, vec![0, 5, 9]);
        assert_eq!(u.states.counts.get(UnitState::Starved), 20);
    }

    #[test]
    fn a_sleeping_unit_wakes_at_its_timer_exactly() {
        let mut u = Sleeper {
            timer: Some(17),
            ticked: Vec::new(),
            states: StateRecord::default(),
        };
        run(&mut u, 40, &[]);
        // The timer fires at 17; after it the unit has none and sleeps on.
        assert_eq!(u.ticked, vec![0, 17]);
        assert_eq!(u.states.counts.get(UnitState::Starved), 40);
    }
}
