//! Who ticks when: the two kernels' rules for letting a unit sleep.
//!
//! The reference kernel ([`tick_or_replay`]) compares every unit's
//! [`Watch`] of its FIFOs every cycle. The event kernel ([`Scheduler`])
//! ticks a unit only when a change of one of its FIFOs flags it, when its
//! chip's activity changed, or at its timer; a sleeping unit's cycles are
//! accounted when it wakes. Both give the same outputs, byte for byte
//! (`tests/kernel.rs`).

use std::sync::atomic::Ordering;

use crate::chip::kernel::fifo::{Mark, UNMARKED, mark_at};
use crate::chip::kernel::state::UnitState;
use crate::chip::kernel::unit::{Links, Unit, Watch};
use crate::chip::world::World;

/// Tick `unit` in cycle `now`, or replay its last cycle if it sleeps (see
/// [`Watch`]); returns `(state, moved)`.
#[inline]
#[allow(clippy::too_many_arguments)] // the reference kernel's one call
pub(crate) fn tick_or_replay(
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
pub(crate) enum HostLink {
    Assign(usize),
    Finished(usize),
}

/// What one unit's tick depends on outside itself, from the wiring: the
/// FIFOs it reads or writes, and whose activity it sees (its chip's; the
/// host sees none). No unit lists its FIFOs: a FIFO a unit uses is in the
/// wiring, so it is here.
#[derive(Clone, Debug, Default)]
pub(crate) struct Touches {
    /// The chip of a chip's unit (`None`: the host).
    pub chip: Option<usize>,
    pub host_links: Vec<HostLink>,
    /// Places in the chip's [`ChipLinks::view`].
    pub chip_links: Vec<usize>,
    /// The places of `chip_links` whose arrivals the unit can see: those it
    /// reads, and those it writes over a link with a width (whose
    /// [`Fifo::can_push`](crate::chip::kernel::fifo::Fifo::can_push) waits for the arrival). A writer of a link
    /// without one sees only its fill, which a pop flags.
    pub arrival_links: Vec<usize>,
}

impl Touches {
    /// The unit's [`Watch`] in cycle `now`.
    pub fn watch(&self, links: &Links, now: u64) -> Watch {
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
    pub fn arrival(&self, links: &Links, now: u64) -> u64 {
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
            for &k in &self.arrival_links {
                first = first.min(ch.arrival_after(k, now).unwrap_or(u64::MAX));
            }
        }
        first
    }
}

/// What the event kernel keeps of one unit.
pub(crate) struct Slot {
    /// The first cycle in which a change of a FIFO the unit reads or
    /// writes is visible to it (see [`Mark`]).
    mark: Mark,
    /// The unit did not move in its last tick and its inputs have not
    /// changed since: it is not ticked until marked or `wake`.
    pub asleep: bool,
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
pub(crate) struct Scheduler {
    pub slots: Vec<Slot>,
    /// Sleeping units whose last state was busy (each cycle counts as
    /// progress for the deadlock detector, as the reference's replays do).
    pub sleeping_busy: usize,
    /// Per chip: [`Links::chip_active`] when last looked at.
    active: Vec<bool>,
}

impl Scheduler {
    /// A scheduler over the units flagged by `marks` (in [`crate::chip::system::System::units`]'s
    /// order), whose chips' activity was `active`, every unit awake.
    pub fn new(marks: Vec<Mark>, active: Vec<bool>) -> Self {
        Scheduler {
            slots: marks.into_iter().map(Slot::new).collect(),
            sleeping_busy: 0,
            active,
        }
    }

    /// Unit `g` sleeps in cycle `now`: no change it can see by then, and
    /// no timer due.
    #[inline(always)]
    pub fn sleeps(&self, g: usize, now: u64) -> bool {
        let slot = &self.slots[g];
        slot.asleep && now < slot.wake && now < slot.mark.load(Ordering::Relaxed)
    }

    /// Tick unit `g` in cycle `now` (it does not sleep, see
    /// [`Scheduler::sleeps`]), first accounting the cycles it slept;
    /// returns `(state, moved)`.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)] // the event kernel's hot call, kept flat
    pub fn step(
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
        slot.mark.store(UNMARKED, Ordering::Relaxed);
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
    pub fn notice_activity(&mut self, links: &Links, c: usize, per_chip: usize, now: u64) {
        let active = links.chip_active(c);
        if active != self.active[c] {
            self.active[c] = active;
            let base = 1 + c * per_chip;
            for slot in &self.slots[base..base + per_chip] {
                mark_at(&slot.mark, now);
            }
        }
    }

    /// Account the cycles a sleeping unit `g` slept up to `now`.
    pub fn settle(&mut self, g: usize, unit: &mut dyn Unit, now: u64) {
        let slot = &mut self.slots[g];
        if slot.asleep && now > slot.since {
            unit.repeat_last(now - slot.since);
            slot.since = now;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::chip::kernel::unit::{Role, Tick, UnitCore};
    use crate::chip::testing::Bench;

    /// A unit that never moves, with an optional timer; it records the
    /// cycles it was ticked in.
    struct Sleeper {
        timer: Option<u64>,
        ticked: Vec<u64>,
        core: UnitCore,
    }

    impl Sleeper {
        fn new(timer: Option<u64>) -> Self {
            Sleeper {
                timer,
                ticked: Vec::new(),
                core: UnitCore::new("sleeper", Role::Compute),
            }
        }
    }

    impl Unit for Sleeper {
        fn core(&self) -> &UnitCore {
            &self.core
        }
        fn core_mut(&mut self) -> &mut UnitCore {
            &mut self.core
        }
        fn tick(&mut self, now: u64, _links: &mut Links, _world: &World) -> Tick {
            self.ticked.push(now);
            self.core.record(UnitState::Starved, false)
        }
        fn next_event(&self, now: u64) -> Option<u64> {
            self.timer.filter(|&t| t > now)
        }
    }

    fn scheduler(units: usize) -> Scheduler {
        let marks = (0..units)
            .map(|_| crate::chip::kernel::fifo::new_mark())
            .collect();
        Scheduler::new(marks, vec![true])
    }

    /// Cycles `0..cycles` of the event kernel's loop over one unit, with
    /// its flag set (a push into a FIFO it reads) in the cycles `marked`.
    fn run(unit: &mut Sleeper, cycles: u64, marked: &[u64]) {
        let marks: Vec<(u64, u64)> = marked.iter().map(|&c| (c, c)).collect();
        run_marked(unit, cycles, &marks);
    }

    /// As [`run`], the flag set in cycle `.0` of each of `marks` for cycle
    /// `.1` (a push whose message arrives then).
    fn run_marked(unit: &mut Sleeper, cycles: u64, marks: &[(u64, u64)]) {
        let bench = Bench::new(&[]);
        let world = bench.world();
        let mut links = Links::single_chip(4, 1);
        let mut s = scheduler(1);
        for now in 0..cycles {
            for &(_, due) in marks.iter().filter(|m| m.0 == now) {
                mark_at(&s.slots[0].mark, due);
            }
            if !s.sleeps(0, now) {
                s.step(0, unit, &Touches::default(), now, &mut links, &world, true);
            }
        }
        s.settle(0, unit, cycles);
    }

    #[test]
    fn an_unmarked_unit_is_not_ticked_and_its_sleep_is_accounted() {
        let mut u = Sleeper::new(None);
        run(&mut u, 100, &[]);
        assert_eq!(u.ticked, vec![0], "asleep after its first tick");
        assert_eq!(u.core.states.counts.get(UnitState::Starved), 100);
    }

    #[test]
    fn a_marked_unit_ticks_in_the_cycle_it_is_marked_in_and_then_sleeps() {
        let mut u = Sleeper::new(None);
        // Marked before its place in cycle 5 (by a unit earlier in the
        // order) and twice in cycle 9: one tick each time.
        run(&mut u, 20, &[5, 9, 9]);
        assert_eq!(u.ticked, vec![0, 5, 9]);
        assert_eq!(u.core.states.counts.get(UnitState::Starved), 20);
    }

    /// A push marks its reader for the cycle its message arrives in: the
    /// reader is not ticked before (it would see nothing new), and a later
    /// push for an earlier arrival brings the tick forward.
    #[test]
    fn a_push_wakes_its_reader_when_its_message_arrives() {
        let mut u = Sleeper::new(None);
        // In cycle 5 a message arriving at 6; in 10 one arriving at 14
        // (a wide link), then in 11 one arriving at 12.
        run_marked(&mut u, 30, &[(5, 6), (10, 14), (11, 12)]);
        // (A unit with links would find the arrival at 14 on them when it
        // sleeps again at 12; this one has none.)
        assert_eq!(u.ticked, vec![0, 6, 12]);
        assert_eq!(u.core.states.counts.get(UnitState::Starved), 30);
    }

    #[test]
    fn a_sleeping_unit_wakes_at_its_timer_exactly() {
        let mut u = Sleeper::new(Some(17));
        run(&mut u, 40, &[]);
        // The timer fires at 17; after it the unit has none and sleeps on.
        assert_eq!(u.ticked, vec![0, 17]);
        assert_eq!(u.core.states.counts.get(UnitState::Starved), 40);
    }
}
