//! A bounded FIFO: the only coupling between units.
//!
//! A push into a full FIFO fails and hands the message back, so the sender
//! stalls (it counts that cycle as `blocked`). A message pushed in cycle `t`
//! can be popped from cycle `t + 1`: every link has one cycle of latency,
//! whatever the order in which the units tick.

use std::collections::VecDeque;

/// Counters of one FIFO; ratios are computed at report time.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FifoStats {
    pub pushes: u64,
    /// Pushes refused because the FIFO was full.
    pub refused_pushes: u64,
    /// [cycles] Cycles that ended with the FIFO full.
    pub full_cycles: u64,
    /// [messages x cycles] Sum over cycles of the occupancy at the end of the cycle.
    pub occupancy_sum: u64,
    pub max_occupancy: u64,
}

pub struct Fifo<T> {
    pub name: &'static str,
    capacity: usize,
    /// `(first cycle it may be popped, message)`.
    items: VecDeque<(u64, T)>,
    /// Counters up to cycle `accounted` (exclusive); the occupancy has not
    /// changed since then. Accounting is lazy so idle FIFOs cost nothing.
    stats: FifoStats,
    accounted: u64,
    /// Pushes plus pops (see [`Fifo::ops`]).
    ops: u64,
    /// The cycle of the last push.
    last_push: u64,
}

impl<T> Fifo<T> {
    /// A FIFO of `capacity` messages (at least 1).
    pub fn new(name: &'static str, capacity: u32) -> Self {
        assert!(capacity >= 1, "FIFO {name} needs a capacity of at least 1");
        Fifo {
            name,
            capacity: capacity as usize,
            items: VecDeque::with_capacity(capacity as usize),
            stats: FifoStats::default(),
            accounted: 0,
            ops: 0,
            last_push: u64::MAX,
        }
    }

    pub fn capacity(&self) -> usize {
        self.capacity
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

    /// Account cycles `accounted..now`, which ended with the current occupancy.
    fn account_until(&mut self, now: u64) {
        if now > self.accounted {
            let cycles = now - self.accounted;
            let n = self.items.len() as u64;
            self.stats.occupancy_sum += n * cycles;
            if self.items.len() >= self.capacity {
                self.stats.full_cycles += cycles;
            }
            self.accounted = now;
        }
    }

    /// Push in cycle `now`; a full FIFO refuses and returns the message.
    pub fn push(&mut self, now: u64, message: T) -> Result<(), T> {
        if self.is_full() {
            self.stats.refused_pushes += 1;
            return Err(message);
        }
        self.account_until(now);
        self.items.push_back((now + 1, message));
        self.stats.pushes += 1;
        self.ops += 1;
        self.last_push = now;
        self.stats.max_occupancy = self.stats.max_occupancy.max(self.items.len() as u64);
        Ok(())
    }

    /// The oldest message, if it may be popped in cycle `now`.
    pub fn peek(&self, now: u64) -> Option<&T> {
        match self.items.front() {
            Some((ready, m)) if *ready <= now => Some(m),
            _ => None,
        }
    }

    pub fn pop(&mut self, now: u64) -> Option<T> {
        match self.items.front() {
            Some((ready, _)) if *ready <= now => {
                self.account_until(now);
                self.ops += 1;
                self.items.pop_front().map(|(_, m)| m)
            }
            _ => None,
        }
    }

    /// [operations] Pushes plus pops so far: it grows by one with every
    /// change of the FIFO, so equal counts mean an unchanged FIFO.
    #[inline]
    pub fn ops(&self) -> u64 {
        self.ops
    }

    /// The newest message cannot be popped yet in cycle `now` (it was
    /// pushed in `now`): the FIFO will look different next cycle.
    #[inline]
    pub fn has_unready(&self, now: u64) -> bool {
        // Only a message pushed in `now` is not yet visible, and it cannot
        // have been popped.
        self.last_push == now
    }

    /// The counters for cycles `0..end` (`end` = cycles simulated so far).
    pub fn stats_until(&self, end: u64) -> FifoStats {
        let mut s = self.stats;
        if end > self.accounted {
            let cycles = end - self.accounted;
            s.occupancy_sum += self.items.len() as u64 * cycles;
            if self.items.len() >= self.capacity {
                s.full_cycles += cycles;
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backpressure_and_one_cycle_latency() {
        let mut f = Fifo::new("f", 2);
        assert!(f.push(0, 1).is_ok());
        assert!(f.push(0, 2).is_ok());
        assert_eq!(f.push(0, 3), Err(3), "a full FIFO refuses");
        assert_eq!(f.pop(0), None, "not visible in the cycle it was pushed");
        assert_eq!(f.pop(1), Some(1));
        assert!(f.push(1, 3).is_ok(), "a pop frees a slot in the same cycle");
        assert_eq!(f.pop(1), Some(2));
        assert_eq!(f.pop(1), None, "pushed in cycle 1, visible in cycle 2");
        assert_eq!(f.pop(2), Some(3));
        // Cycles 0..5 ended with 2 (full), 1, 0, 0 and 0 messages.
        assert_eq!(
            f.stats_until(5),
            FifoStats {
                pushes: 3,
                refused_pushes: 1,
                full_cycles: 1,
                occupancy_sum: 2 + 1,
                max_occupancy: 2,
            }
        );
    }
}
