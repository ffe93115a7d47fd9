//! The fused answer path of a first-level cache (the event kernel's; the
//! reference kernel keeps the cache's own queue and a response FIFO).
//!
//! A cache decides each answer when it accepts a hit or takes a fill: it is
//! due `hit_cycles` later. In the reference wiring the cache keeps it in
//! its own queue until then, pushes it into the response FIFO in the due
//! cycle, and the engine pops it one cycle later. The engine ticks before
//! its cache in every cycle and pops every visible answer, so that FIFO
//! only ever holds the answers sent in the cycle before, and at the cache's
//! tick it is empty: the cache sends at most its capacity a cycle and
//! carries the rest over.
//!
//! [`AnswerQueue`] keeps that behaviour with one queue instead of three
//! hops: the cache appends each answer once, sends by moving a count, and
//! the engine takes the sent ones from the front. The response FIFO's
//! counters follow from the counts (each answer is held for exactly one
//! cycle end), so the report, the trace and the waveforms read the same
//! numbers as from the FIFO (`tests/kernel.rs` holds both kernels to
//! byte-identical outputs).

use std::collections::VecDeque;

use crate::chip::kernel::fifo::{Ends, FifoStats, FifoView, mark_at};
use crate::chip::kernel::ring::Ring;
use crate::chip::messages::{MemResponse, Message};

/// Answers of a cache to its only requester, an engine.
pub struct AnswerQueue {
    name: &'static str,
    capacity: usize,
    /// `(due cycle, request id)` of every answer decided and not yet taken,
    /// in due order (an answer is due a fixed time after the cycle it was
    /// decided in, and decisions come in cycle order).
    items: Ring<(u64, u64)>,
    /// The first `sent` items were sent in cycle `sent_at` (the engine may
    /// take them from the cycle after).
    sent: usize,
    sent_at: u64,
    /// Some answer was ever sent (`sent_at` means something).
    ever_sent: bool,
    /// The response FIFO's counters, kept from the counts.
    stats: FifoStats,
    ends: Option<Ends>,
}

/// Where a cache puts the answers it decides.
pub trait AnswerSink {
    /// The answer to request `id` of requester `port` is due in `cycle`.
    fn answer(&mut self, cycle: u64, port: u8, id: u64);
}

/// The reference wiring: the cache's own queue of `(cycle, port, id)`.
impl AnswerSink for VecDeque<(u64, u8, u64)> {
    #[inline]
    fn answer(&mut self, cycle: u64, port: u8, id: u64) {
        debug_assert!(self.back().is_none_or(|b| b.0 <= cycle));
        self.push_back((cycle, port, id));
    }
}

impl AnswerSink for AnswerQueue {
    #[inline]
    fn answer(&mut self, cycle: u64, _port: u8, id: u64) {
        debug_assert!(self.items.back().is_none_or(|b| b.0 <= cycle));
        self.items.push_back((cycle, id));
    }
}

/// Where an engine takes its memory answers from.
pub trait AnswerSource {
    /// The next answer visible in cycle `now`, by request id.
    fn take(&mut self, now: u64) -> Option<u64>;

    /// Hand every answer visible in cycle `now` to `each`, oldest first.
    #[inline]
    fn take_all(&mut self, now: u64, mut each: impl FnMut(u64)) {
        while let Some(id) = self.take(now) {
            each(id);
        }
    }
}

impl AnswerSource for crate::chip::kernel::fifo::Fifo<MemResponse> {
    #[inline]
    fn take(&mut self, now: u64) -> Option<u64> {
        self.pop(now).map(|r| r.id)
    }
}

impl AnswerSource for AnswerQueue {
    #[inline]
    fn take(&mut self, now: u64) -> Option<u64> {
        if self.sent == 0 {
            return None;
        }
        debug_assert!(self.sent_at < now, "sent answers are visible a cycle later");
        // A pop from a full FIFO frees a slot its writer can see.
        if self.sent == self.capacity
            && let Some([writer, _]) = &self.ends
        {
            mark_at(writer, now);
        }
        self.sent -= 1;
        self.stats.pops += 1;
        self.items.pop_front().map(|(_, id)| id)
    }

    /// As [`AnswerSource::take`] repeated, with one check and one count:
    /// the first take from a full FIFO frees the slot its writer sees.
    #[inline]
    fn take_all(&mut self, now: u64, mut each: impl FnMut(u64)) {
        let k = self.sent;
        if k == 0 {
            return;
        }
        debug_assert!(self.sent_at < now, "sent answers are visible a cycle later");
        if k == self.capacity
            && let Some([writer, _]) = &self.ends
        {
            mark_at(writer, now);
        }
        self.sent = 0;
        self.stats.pops += k as u64;
        self.items.drain_front(k, |(_, id)| each(id));
    }
}

impl AnswerQueue {
    /// The answer path of a response FIFO named `name` of `capacity` answers.
    pub fn new(name: &'static str, capacity: u32) -> Self {
        assert!(capacity >= 1, "FIFO {name} needs a capacity of at least 1");
        AnswerQueue {
            name,
            capacity: capacity as usize,
            items: Ring::default(),
            sent: 0,
            sent_at: 0,
            ever_sent: false,
            stats: FifoStats::default(),
            ends: None,
        }
    }

    /// The cache's tick in cycle `now`: send the answers due by `now`, at
    /// most the capacity, oldest first. Returns `(sent some, blocked)`:
    /// blocked when more were due than the FIFO takes (the reference's
    /// cache then sees one push refused and keeps the rest for the next
    /// cycle).
    #[inline]
    pub fn send_due(&mut self, now: u64) -> (bool, bool) {
        debug_assert_eq!(
            self.sent, 0,
            "the engine takes every answer the cycle after"
        );
        // One more than the capacity tells whether any are left over.
        let limit = self.items.len().min(self.capacity + 1);
        let due = self.items.count_front_while(limit, |(due, _)| due <= now);
        let (k, blocked) = (due.min(self.capacity), due > self.capacity);
        if k > 0 {
            self.sent = k;
            self.sent_at = now;
            self.ever_sent = true;
            let k = k as u64;
            self.stats.pushes += k;
            // Each is held at the end of this cycle and taken in the next.
            self.stats.occupancy_sum += k;
            self.stats.max_occupancy = self.stats.max_occupancy.max(k);
            self.stats.full_cycles += (self.sent == self.capacity) as u64;
            // The engine sees them from the next cycle.
            if let Some([_, reader]) = &self.ends {
                mark_at(reader, now + 1);
            }
        }
        self.stats.refused_pushes += blocked as u64;
        (k > 0, blocked)
    }

    /// The first cycle after `now` in which an answer not yet sent is due.
    pub fn next_due(&self, now: u64) -> Option<u64> {
        self.items
            .get(self.sent)
            .map(|(due, _)| due)
            .filter(|&c| c > now)
    }

    /// Answers decided and not yet sent.
    pub fn queued(&self) -> usize {
        self.items.len() - self.sent
    }

    /// Pushes plus pops of the FIFO it stands for (see [`crate::chip::kernel::fifo::Fifo::ops`]).
    pub fn ops(&self) -> u64 {
        self.stats.pushes + self.stats.pops
    }
}

impl FifoView for AnswerQueue {
    fn name(&self) -> &'static str {
        self.name
    }
    fn occupancy(&self) -> usize {
        self.sent
    }
    fn capacity_messages(&self) -> usize {
        self.capacity
    }
    fn fifo_stats(&self, _end: u64) -> FifoStats {
        // Every cycle end is accounted when it is sent (an answer is taken
        // the cycle after), so nothing is left to add up to `end`.
        let mut s = self.stats;
        let bytes = MemResponse::FIXED_BYTES.expect("fixed size") as u64;
        s.bytes_sum = s.occupancy_sum * bytes;
        s.max_bytes = s.max_occupancy * bytes;
        s
    }
    fn arrival_after(&self, now: u64) -> Option<u64> {
        // As the FIFO's: the cycle after the newest push, until it has come.
        (self.ever_sent && self.sent_at + 1 > now).then_some(self.sent_at + 1)
    }
    fn width(&self) -> u32 {
        0
    }
    fn connect(&mut self, ends: Ends) {
        self.ends = Some(ends);
    }
    fn ops(&self) -> u64 {
        AnswerQueue::ops(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::chip::kernel::fifo::Fifo;

    /// The reference path: a cache queue of `(due, id)` sent into a FIFO of
    /// `capacity` while it takes them, an engine popping all it sees. The
    /// fused queue must send, refuse and count exactly alike.
    fn both(capacity: u32, answers: &[(u64, u64)], cycles: u64) {
        let mut fifo: Fifo<MemResponse> = Fifo::new("r", capacity);
        let mut queue: VecDeque<(u64, u64)> = VecDeque::new();
        let mut fused = AnswerQueue::new("r", capacity);
        let (mut taken_ref, mut taken_fused) = (Vec::new(), Vec::new());
        let mut pending = answers.iter().copied().peekable();
        for now in 0..cycles {
            // The engine first.
            while let Some(id) = fifo.take(now) {
                taken_ref.push((now, id));
            }
            // The fused side as the engine takes it: all at once.
            fused.take_all(now, |id| taken_fused.push((now, id)));
            // Then the cache: answers decided this cycle, then the sends
            // (decided ones are due later, so the order does not matter).
            while let Some(&(due, id)) = pending.peek() {
                if due.saturating_sub(2) > now {
                    break;
                }
                pending.next();
                queue.push_back((due, id));
                fused.answer(due, 0, id);
            }
            let mut blocked_ref = false;
            let mut sent_ref = false;
            while let Some(&(due, id)) = queue.front() {
                if due > now {
                    break;
                }
                if fifo.push(now, MemResponse { id }).is_err() {
                    blocked_ref = true;
                    break;
                }
                queue.pop_front();
                sent_ref = true;
            }
            assert_eq!(fused.send_due(now), (sent_ref, blocked_ref), "cycle {now}");
            assert_eq!(fused.occupancy(), fifo.len(), "cycle {now}");
            assert_eq!(fused.arrival_after(now), fifo.arrival_after(now));
            assert_eq!(
                fused.fifo_stats(now + 1),
                fifo.stats_until(now + 1),
                "cycle {now}"
            );
            assert_eq!(fused.ops(), fifo.ops());
        }
        assert_eq!(taken_fused, taken_ref);
        assert_eq!(taken_ref.len(), answers.len(), "all answered");
    }

    #[test]
    fn one_answer_a_cycle_is_taken_the_cycle_after() {
        both(4, &[(5, 1), (6, 2), (9, 3)], 20);
    }

    #[test]
    fn more_answers_due_than_room_carry_over_in_order() {
        // Six due in cycle 5 through a FIFO of two: two a cycle, 5, 6 and
        // 7, and the one due in 6 waits behind them.
        let answers = [
            (5, 1),
            (5, 2),
            (5, 3),
            (5, 4),
            (5, 5),
            (5, 6),
            (6, 7),
            (9, 8),
        ];
        both(2, &answers, 20);
    }

    #[test]
    fn a_full_send_counts_a_full_cycle() {
        both(3, &[(4, 1), (4, 2), (4, 3), (8, 4), (8, 5)], 12);
        let mut q = AnswerQueue::new("r", 3);
        for id in 0..3 {
            q.answer(4, 0, id);
        }
        assert_eq!(q.send_due(4), (true, false));
        let s = q.fifo_stats(5);
        assert_eq!((s.pushes, s.full_cycles, s.max_occupancy), (3, 1, 3));
        assert_eq!(s.bytes_sum, 3 * 8);
    }
}
