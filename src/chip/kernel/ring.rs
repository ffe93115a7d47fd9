//! A bounded ring of small indices, for the queues of contexts inside a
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

    #[inline]
    pub fn front(&self) -> Option<u32> {
        (self.len > 0).then(|| self.slots[(self.head & self.mask) as usize])
    }

    #[inline]
    pub fn push_back(&mut self, id: u32) {
        debug_assert!((self.len as usize) < self.slots.len(), "ring overflow");
        self.slots[((self.head + self.len) & self.mask) as usize] = id;
        self.len += 1;
    }

    #[inline]
    pub fn pop_front(&mut self) -> Option<u32> {
        if self.len == 0 {
            return None;
        }
        let id = self.slots[(self.head & self.mask) as usize];
        self.head = self.head.wrapping_add(1);
        self.len -= 1;
        Some(id)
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
}
