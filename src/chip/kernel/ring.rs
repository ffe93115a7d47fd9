//! Rings for the hot queues. [`IdRing`]: a bounded ring of small indices, for the queues of contexts inside a
//! datapath: each context sits in at most one queue at a time, so a queue
//! never holds more than the contexts there are, and a fixed ring with a
//! power-of-two mask does what a growable deque would, without its checks.

#[derive(Clone, Debug)]
pub struct IdRing {
    slots: Box<[u32]>,
    mask: u32,
    head: u32,
    len: u32,
}

impl IdRing {
    /// A ring for at most `capacity` entries.
    pub fn with_capacity(capacity: usize) -> Self {
        let size = capacity.max(1).next_power_of_two();
        IdRing {
            slots: vec![0; size].into_boxed_slice(),
            mask: size as u32 - 1,
            head: 0,
            len: 0,
        }
    }

    #[inline]
    pub fn len(&self) -> usize {
        self.len as usize
    }

    #[inline]
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The slot of position `at` (wrapped by the mask).
    #[inline(always)]
    fn slot(&self, at: u32) -> usize {
        let i = (at & self.mask) as usize;
        debug_assert!(i < self.slots.len());
        i
    }

    #[inline]
    pub fn front(&self) -> Option<u32> {
        // SAFETY: `slot` masks with `slots.len() - 1`, a power of two minus
        // one, and the slots are never resized: always in bounds.
        (self.len > 0).then(|| unsafe { *self.slots.get_unchecked(self.slot(self.head)) })
    }

    #[inline]
    pub fn push_back(&mut self, id: u32) {
        debug_assert!((self.len as usize) < self.slots.len(), "ring overflow");
        let i = self.slot(self.head + self.len);
        // SAFETY: as in `front`.
        unsafe { *self.slots.get_unchecked_mut(i) = id };
        self.len += 1;
    }

    #[inline]
    pub fn pop_front(&mut self) -> Option<u32> {
        if self.len == 0 {
            return None;
        }
        // SAFETY: as in `front`.
        let id = unsafe { *self.slots.get_unchecked(self.slot(self.head)) };
        self.head = self.head.wrapping_add(1);
        self.len -= 1;
        Some(id)
    }
}

/// A growing ring of small `Copy` values with a power-of-two mask: a
/// [`std::collections::VecDeque`] for the hot queues, whose index is a
/// mask instead of a wrap test. (The engines keep [`IdRing`]: bounded by
/// their contexts, it needs no test for growth on a push; as a `Ring` it
/// cost 0.7% more instructions a request.)
#[derive(Clone, Debug)]
pub struct Ring<T: Copy> {
    slots: Vec<T>,
    head: usize,
    len: usize,
}

impl<T: Copy> Default for Ring<T> {
    fn default() -> Self {
        Ring {
            slots: Vec::new(),
            head: 0,
            len: 0,
        }
    }
}

impl<T: Copy> Ring<T> {
    /// (Only used to index while some value is held, so never of no slots.)
    #[inline]
    fn mask(&self) -> usize {
        self.slots.len().wrapping_sub(1)
    }

    #[inline]
    pub fn len(&self) -> usize {
        self.len
    }

    #[inline]
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The `i`-th oldest value.
    #[inline]
    pub fn get(&self, i: usize) -> Option<T> {
        (i < self.len).then(|| self.slots[(self.head + i) & self.mask()])
    }

    #[inline]
    pub fn front(&self) -> Option<T> {
        self.get(0)
    }

    #[inline]
    pub fn back(&self) -> Option<T> {
        self.len.checked_sub(1).and_then(|i| self.get(i))
    }

    #[inline]
    pub fn push_back(&mut self, value: T) {
        if self.len == self.slots.len() {
            self.grow(value);
        }
        let at = (self.head + self.len) & self.mask();
        self.slots[at] = value;
        self.len += 1;
    }

    #[inline]
    pub fn pop_front(&mut self) -> Option<T> {
        if self.len == 0 {
            return None;
        }
        let value = self.slots[self.head];
        self.head = (self.head + 1) & self.mask();
        self.len -= 1;
        Some(value)
    }

    /// Hand the `k` oldest values to `each`, oldest first, and drop them.
    #[inline]
    pub fn drain_front(&mut self, k: usize, mut each: impl FnMut(T)) {
        assert!(k <= self.len, "drain of {k} from {}", self.len);
        let mask = self.mask();
        for i in 0..k {
            each(self.slots[(self.head + i) & mask]);
        }
        self.head = (self.head + k) & mask;
        self.len -= k;
    }

    /// How many of the oldest values, at most `limit`, `keep` holds for
    /// in a row.
    #[inline]
    pub fn count_front_while(&self, limit: usize, keep: impl Fn(T) -> bool) -> usize {
        let mask = self.mask();
        let limit = limit.min(self.len);
        let mut n = 0;
        while n < limit && keep(self.slots[(self.head + n) & mask]) {
            n += 1;
        }
        n
    }

    /// Double the slots (at least 16, the new ones filled with `fill`), the
    /// values kept in order from slot 0.
    #[cold]
    fn grow(&mut self, fill: T) {
        let mut slots = vec![fill; (self.slots.len() * 2).max(16)];
        for (i, slot) in slots.iter_mut().take(self.len).enumerate() {
            *slot = self.slots[(self.head + i) & self.mask()];
        }
        self.slots = slots;
        self.head = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_in_first_out_across_the_wrap() {
        let mut r = IdRing::with_capacity(3);
        for round in 0..5u32 {
            for i in 0..3 {
                r.push_back(round * 10 + i);
            }
            assert_eq!(r.len(), 3);
            assert_eq!(r.front(), Some(round * 10));
            for i in 0..3 {
                assert_eq!(r.pop_front(), Some(round * 10 + i));
            }
            assert!(r.is_empty() && r.pop_front().is_none());
        }
    }

    /// Values stay in order across growth and the wrap, and a drain takes
    /// exactly the oldest.
    #[test]
    fn a_growing_ring_keeps_its_order() {
        let mut r: Ring<u64> = Ring::default();
        let mut expect = std::collections::VecDeque::new();
        let mut next = 0;
        for round in 0..40u64 {
            for _ in 0..(round % 7) * 5 {
                r.push_back(next);
                expect.push_back(next);
                next += 1;
            }
            let k = (round as usize * 3) % (r.len() + 1);
            let mut got = Vec::new();
            r.drain_front(k, |v| got.push(v));
            let want: Vec<u64> = expect.drain(..k).collect();
            assert_eq!(got, want);
            assert_eq!(r.len(), expect.len());
            assert_eq!(r.back(), expect.back().copied());
            let below = next.saturating_sub(20);
            assert_eq!(
                r.count_front_while(usize::MAX, |v| v < below),
                expect.iter().take_while(|&&v| v < below).count()
            );
            if round % 5 == 0 {
                assert_eq!(r.pop_front(), expect.pop_front());
            }
        }
    }
}
