//! A bounded FIFO: the only coupling between units.
//!
//! A push into a full FIFO fails and hands the message back, so the sender
//! stalls (it counts that cycle as `blocked`). A message pushed in cycle `t`
//! can be popped from cycle `t + 1`: every link has one cycle of latency,
//! whatever the order in which the units tick.
//!
//! **Link width.** A FIFO may have a width of `w` bytes per cycle
//! ([`Fifo::with_width`]; the units' links get `fifos.link_bytes_per_cycle`).
//! A message of `b` bytes ([`Message::bytes`]) then crosses the link in
//! `k = ceil(b / w)` cycles, one after the other: pushed in cycle `t`, it
//! can be popped from cycle `t + k` (its last bytes have arrived), and the
//! link takes no other message before cycle `t + k` ([`Fifo::can_push`]).
//! A message of one width or less behaves as without a width (`k = 1`),
//! except that the link takes one message per cycle. Without a width (the
//! memory channels and the host's links) any number of messages may be
//! pushed in a cycle, each visible one cycle later.
//!
//! Every FIFO counts its bytes as well as its messages: the peak and the
//! mean bytes it held, a message counting from its push to its pop.

use std::collections::VecDeque;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use crate::chip::messages::Message;

/// A unit's flag: the first cycle in which a change of a FIFO it reads or
/// writes becomes visible to it ([`UNMARKED`]: none since its last tick).
/// How the event kernel learns that a sleeping unit must be ticked again,
/// and when (see [`crate::chip::kernel::scheduler`]): a push is seen by
/// the reader only when the message arrives, so it marks that cycle, and
/// the reader is not ticked in between for nothing; a pop that frees a
/// slot is seen at once. Atomic only so that the links stay `Send`; every
/// access is a plain load or store. Each FIFO holds its two ends' flags, so
/// a change costs a compare and a store, and no lookup.
pub type Mark = Arc<AtomicU64>;

/// A [`Mark`] with no change to see.
pub const UNMARKED: u64 = u64::MAX;

/// A new flag, unmarked.
pub fn new_mark() -> Mark {
    Arc::new(AtomicU64::new(UNMARKED))
}

/// Flag `mark` for cycle `cycle`, unless it is flagged for an earlier one.
#[inline]
pub fn mark_at(mark: &Mark, cycle: u64) {
    if cycle < mark.load(Ordering::Relaxed) {
        mark.store(cycle, Ordering::Relaxed);
    }
}

/// The flags of a FIFO's writer and reader.
pub type Ends = [Mark; 2];

/// Counters of one FIFO; ratios are computed at report time.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FifoStats {
    pub pushes: u64,
    pub pops: u64,
    /// Pushes refused because the FIFO was full or its link busy.
    pub refused_pushes: u64,
    /// [cycles] Cycles that ended with the FIFO full.
    pub full_cycles: u64,
    /// [messages x cycles] Sum over cycles of the occupancy at the end of the cycle.
    pub occupancy_sum: u64,
    pub max_occupancy: u64,
    /// [bytes x cycles] Sum over cycles of the bytes held at the end of the cycle.
    pub bytes_sum: u64,
    /// [bytes] Most bytes held at once.
    pub max_bytes: u64,
    /// [cycles] Cycles the link carried a message (each push's transfer
    /// cycles; 0 without a width).
    pub link_busy_cycles: u64,
}

pub struct Fifo<T> {
    pub name: &'static str,
    capacity: usize,
    /// [bytes/cycle] Link width; 0 = none (every message takes one cycle).
    width: u32,
    /// `(first cycle it may be popped, message)`.
    items: VecDeque<(u64, T)>,
    /// [bytes] Bytes of the messages held now (counted only for messages
    /// of different sizes; see [`Message::FIXED_BYTES`]).
    bytes: u64,
    /// Counters up to cycle `accounted` (exclusive); the occupancy has not
    /// changed since then. Accounting is lazy so idle FIFOs cost nothing.
    stats: FifoStats,
    accounted: u64,
    /// Pushes plus pops (see [`Fifo::ops`]).
    ops: u64,
    /// The cycle from which the newest message may be popped (0 before any
    /// push); with a width, also the first cycle the link is free.
    last_ready: u64,
    /// The cycle of the newest push.
    last_push: u64,
    /// Who to mark on a change (the event kernel; `None` in unit tests).
    ends: Option<Ends>,
}

impl<T> Fifo<T> {
    /// A FIFO of `capacity` messages (at least 1), without a width.
    pub fn new(name: &'static str, capacity: u32) -> Self {
        assert!(capacity >= 1, "FIFO {name} needs a capacity of at least 1");
        Fifo {
            name,
            capacity: capacity as usize,
            width: 0,
            items: VecDeque::with_capacity(capacity as usize),
            bytes: 0,
            stats: FifoStats::default(),
            accounted: 0,
            ops: 0,
            last_ready: 0,
            last_push: 0,
            ends: None,
        }
    }

    /// Mark `ends` on every push and pop from now on.
    pub fn connect(&mut self, ends: Ends) {
        self.ends = Some(ends);
    }

    /// A push changes what the reader sees from the cycle its message
    /// arrives in: flag it for that cycle. (No reader looks at a message
    /// before it arrives: each reads through [`Fifo::peek`] and
    /// [`Fifo::pop`].)
    #[inline]
    fn mark_reader(&self, arrives: u64) {
        if let Some([_, reader]) = &self.ends {
            mark_at(reader, arrives);
        }
    }

    /// A pop changes what the writer sees only if the FIFO was full: a
    /// writer looks at its outputs only through [`Fifo::can_push`] and
    /// [`Fifo::blocks`], which a pop from a FIFO with room leaves as they
    /// were. So a full FIFO's pop flags the writer, and no other does.
    #[inline]
    fn mark_writer_if(&self, was_full: bool, now: u64) {
        if was_full && let Some([writer, _]) = &self.ends {
            mark_at(writer, now);
        }
    }

    /// The same FIFO on a link of `width` bytes per cycle (0 = none).
    pub fn with_width(mut self, width: u32) -> Self {
        self.width = width;
        self
    }

    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// [bytes/cycle] The link's width; 0 = none.
    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn len(&self) -> usize {
        self.items.len()
    }

    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    pub fn is_full(&self) -> bool {
        self.items.len() >= self.capacity
    }

    /// A push in cycle `now` would be accepted: the FIFO has room and its
    /// link is free.
    #[inline]
    pub fn can_push(&self, now: u64) -> bool {
        !self.is_full() && (self.width == 0 || self.last_ready <= now)
    }

    /// A sender with a message for this FIFO is blocked by it in cycle
    /// `now`: the FIFO is full, or its link still carries a message that
    /// takes more than one cycle. (A message waiting only for the next
    /// cycle's push, behind one of a single cycle, is not blocked.)
    #[inline]
    pub fn blocks(&self, now: u64) -> bool {
        // A message of more than one cycle blocks the link until it has
        // arrived (the change the senders' watches see, [`Fifo::arrival_after`]).
        self.is_full() || (self.last_ready > now && self.last_ready > self.last_push + 1)
    }

    /// [cycles] Cycles a message of `bytes` occupies the link.
    #[inline]
    pub fn transfer_cycles(&self, bytes: u32) -> u64 {
        if self.width == 0 {
            1
        } else {
            bytes.div_ceil(self.width).max(1) as u64
        }
    }

    /// The oldest message, if it may be popped in cycle `now`.
    #[inline]
    pub fn peek(&self, now: u64) -> Option<&T> {
        match self.items.front() {
            Some((ready, m)) if *ready <= now => Some(m),
            _ => None,
        }
    }

    /// [operations] Pushes plus pops so far: it grows by one with every
    /// change of the FIFO, so equal counts mean an unchanged FIFO.
    #[inline]
    pub fn ops(&self) -> u64 {
        self.ops
    }

    /// The newest message cannot be popped yet in cycle `now`: the FIFO
    /// will look different when it can.
    #[inline]
    pub fn has_unready(&self, now: u64) -> bool {
        // Only the newest message can be unready: without a width every
        // older one was pushed in an earlier cycle, and with one each
        // message is pushed only once the one before has arrived.
        self.last_ready > now
    }

    /// The cycle after `now` in which the newest message becomes visible
    /// (and, with a width, the link free), if it is not yet: an event the
    /// system must not skip over.
    #[inline]
    pub fn arrival_after(&self, now: u64) -> Option<u64> {
        (self.last_ready > now).then_some(self.last_ready)
    }
}

impl<T: Message> Fifo<T> {
    /// Account cycles `accounted..now`, which ended with the current occupancy.
    #[inline]
    fn account_until(&mut self, now: u64) {
        if now > self.accounted {
            let cycles = now - self.accounted;
            let n = self.items.len() as u64;
            self.stats.occupancy_sum += n * cycles;
            // Messages of one size: their bytes follow from the occupancy.
            if T::FIXED_BYTES.is_none() {
                self.stats.bytes_sum += self.bytes * cycles;
            }
            if self.items.len() >= self.capacity {
                self.stats.full_cycles += cycles;
            }
            self.accounted = now;
        }
    }

    /// Push in cycle `now`; a full FIFO, or one whose link still carries a
    /// message, refuses and returns the message.
    #[inline]
    pub fn push(&mut self, now: u64, message: T) -> Result<(), T> {
        if !self.can_push(now) {
            self.stats.refused_pushes += 1;
            return Err(message);
        }
        self.account_until(now);
        let bytes = message.bytes();
        if T::FIXED_BYTES.is_none() {
            self.bytes += bytes as u64;
            self.stats.max_bytes = self.stats.max_bytes.max(self.bytes);
        }
        let cycles = self.transfer_cycles(bytes);
        if self.width > 0 {
            self.stats.link_busy_cycles += cycles;
        }
        let ready = now + cycles;
        self.items.push_back((ready, message));
        self.stats.pushes += 1;
        self.ops += 1;
        self.last_ready = ready;
        self.last_push = now;
        self.mark_reader(ready);
        self.stats.max_occupancy = self.stats.max_occupancy.max(self.items.len() as u64);
        Ok(())
    }

    /// The counters for cycles `0..end` (`end` = cycles simulated so far).
    pub fn stats_until(&self, end: u64) -> FifoStats {
        let mut s = self.stats;
        if end > self.accounted {
            let cycles = end - self.accounted;
            s.occupancy_sum += self.items.len() as u64 * cycles;
            s.bytes_sum += self.bytes * cycles;
            if self.items.len() >= self.capacity {
                s.full_cycles += cycles;
            }
        }
        // Messages of one size: the bytes follow from the occupancy.
        if let Some(b) = T::FIXED_BYTES {
            s.bytes_sum = s.occupancy_sum * b as u64;
            s.max_bytes = s.max_occupancy * b as u64;
        }
        s
    }

    #[inline]
    pub fn pop(&mut self, now: u64) -> Option<T> {
        match self.items.front() {
            Some((ready, _)) if *ready <= now => {
                self.account_until(now);
                self.ops += 1;
                self.stats.pops += 1;
                let was_full = self.items.len() >= self.capacity;
                let (_, m) = self.items.pop_front().expect("peeked");
                self.mark_writer_if(was_full, now);
                if T::FIXED_BYTES.is_none() {
                    self.bytes -= m.bytes() as u64;
                }
                Some(m)
            }
            _ => None,
        }
    }
}

/// A FIFO seen without its message type.
pub trait FifoView {
    fn name(&self) -> &'static str;
    fn occupancy(&self) -> usize;
    fn capacity_messages(&self) -> usize;
    /// Counters over cycles `0..end`.
    fn fifo_stats(&self, end: u64) -> FifoStats;
    /// See [`Fifo::arrival_after`].
    fn arrival_after(&self, now: u64) -> Option<u64>;
    /// [bytes/cycle] The link's width; 0 = none.
    fn width(&self) -> u32;
    /// Mark `ends` on every change (see [`Fifo::connect`]).
    fn connect(&mut self, ends: Ends);
    /// See [`Fifo::ops`].
    fn ops(&self) -> u64;
}

impl<T: Message> FifoView for Fifo<T> {
    fn name(&self) -> &'static str {
        self.name
    }
    fn occupancy(&self) -> usize {
        self.len()
    }
    fn capacity_messages(&self) -> usize {
        self.capacity()
    }
    fn fifo_stats(&self, end: u64) -> FifoStats {
        self.stats_until(end)
    }
    fn arrival_after(&self, now: u64) -> Option<u64> {
        Fifo::arrival_after(self, now)
    }
    fn width(&self) -> u32 {
        Fifo::width(self)
    }
    fn connect(&mut self, ends: Ends) {
        Fifo::connect(self, ends)
    }
    fn ops(&self) -> u64 {
        Fifo::ops(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A test message of a given size.
    #[derive(Clone, Copy, Debug, PartialEq, Eq)]
    struct Msg(u32, u32);

    impl Message for Msg {
        fn bytes(&self) -> u32 {
            self.1
        }
    }

    #[test]
    fn backpressure_and_one_cycle_latency() {
        let m = |i| Msg(i, 10);
        let mut f = Fifo::new("f", 2);
        assert!(f.push(0, m(1)).is_ok());
        assert!(f.push(0, m(2)).is_ok());
        assert_eq!(f.push(0, m(3)), Err(m(3)), "a full FIFO refuses");
        assert_eq!(f.pop(0), None, "not visible in the cycle it was pushed");
        assert_eq!(f.pop(1), Some(m(1)));
        assert!(
            f.push(1, m(3)).is_ok(),
            "a pop frees a slot in the same cycle"
        );
        assert_eq!(f.pop(1), Some(m(2)));
        assert_eq!(f.pop(1), None, "pushed in cycle 1, visible in cycle 2");
        assert_eq!(f.pop(2), Some(m(3)));
        // Cycles 0..5 ended with 2 (full), 1, 0, 0 and 0 messages of 10 bytes.
        assert_eq!(
            f.stats_until(5),
            FifoStats {
                pushes: 3,
                pops: 3,
                refused_pushes: 1,
                full_cycles: 1,
                occupancy_sum: 2 + 1,
                max_occupancy: 2,
                bytes_sum: 20 + 10,
                max_bytes: 20,
                link_busy_cycles: 0,
            }
        );
    }

    /// A message of three widths takes three cycles on its link: visible
    /// three cycles after its push, and the link refuses another until then.
    #[test]
    fn a_message_of_three_widths_takes_three_cycles() {
        let mut f = Fifo::new("link", 4).with_width(16);
        assert_eq!(f.transfer_cycles(48), 3);
        assert_eq!(f.transfer_cycles(49), 4);
        assert_eq!(f.transfer_cycles(1), 1);
        assert!(f.push(10, Msg(1, 48)).is_ok());
        for now in [10, 11, 12] {
            assert!(!f.can_push(now), "the link is busy in cycle {now}");
            assert_eq!(f.peek(now), None, "still crossing in cycle {now}");
            assert!(f.has_unready(now));
            assert_eq!(f.arrival_after(now), Some(13));
        }
        assert_eq!(f.push(11, Msg(2, 16)), Err(Msg(2, 16)));
        assert!(f.blocks(12), "a sender waits until it has arrived");
        assert!(!f.blocks(13));
        assert_eq!(f.pop(13), Some(Msg(1, 48)));
        assert!(!f.has_unready(13));
        assert_eq!(f.arrival_after(13), None);
        // Messages of one width or less go one a cycle, each the next cycle.
        assert!(f.push(13, Msg(2, 16)).is_ok());
        assert_eq!(f.push(13, Msg(3, 8)), Err(Msg(3, 8)), "one a cycle");
        assert!(!f.blocks(13), "a message of one cycle blocks no sender");
        assert!(f.push(14, Msg(3, 8)).is_ok());
        assert_eq!(f.pop(14), Some(Msg(2, 16)));
        assert_eq!(f.pop(14), None);
        assert_eq!(f.pop(15), Some(Msg(3, 8)));
        let s = f.stats_until(16);
        assert_eq!((s.pushes, s.refused_pushes, s.max_bytes), (3, 2, 48));
        assert_eq!(s.link_busy_cycles, 3 + 1 + 1);
        // Cycles 10, 11 and 12 ended with 48 bytes, 13 with 16, 14 with 8.
        assert_eq!(s.bytes_sum, 3 * 48 + 16 + 8);
    }
}
