//! The tags of a set-associative cache: which lines it holds, nothing of
//! timing. The chip's caches and memory mode share them.

/// The tags of a set-associative cache with least-recently-used
/// replacement: which lines it holds, nothing of timing. The chip's caches
/// and the order-only memory model share it.
#[derive(Clone, Debug)]
pub struct TagStore {
    ways: usize,
    sets: u64,
    /// `sets - 1` when `sets` is a power of two (the set index is then a mask).
    set_mask: Option<u64>,
    /// `tags[set * ways + way]`: line address + 1 (0 = empty).
    tags: Vec<u64>,
    /// Last-use stamps, parallel to `tags`.
    used: Vec<u64>,
    stamp: u64,
    /// The line last looked up or installed, + 1 (0 = none). It is the most
    /// recently used of its set, so a repeat lookup is a hit that changes
    /// no order: answered without a search.
    last: u64,
}

impl TagStore {
    /// `size_bytes / line_bytes` lines in sets of `ways` (at least one set).
    pub fn new(size_bytes: u64, line_bytes: u32, ways: u32) -> Self {
        let lines = (size_bytes / line_bytes as u64).max(1);
        let sets = (lines / ways as u64).max(1);
        let n = (sets * ways as u64) as usize;
        TagStore {
            ways: ways as usize,
            sets,
            set_mask: sets.is_power_of_two().then_some(sets - 1),
            tags: vec![0; n],
            used: vec![0; n],
            stamp: 0,
            last: 0,
        }
    }

    fn set_base(&self, line: u64) -> usize {
        let set = match self.set_mask {
            Some(mask) => line & mask,
            None => line % self.sets,
        };
        set as usize * self.ways
    }

    /// Whether `line` is held; a hit makes it the most recently used.
    #[inline]
    pub fn lookup(&mut self, line: u64) -> bool {
        if self.last == line + 1 {
            return true;
        }
        let base = self.set_base(line);
        self.stamp += 1;
        for w in base..base + self.ways {
            if self.tags[w] == line + 1 {
                self.used[w] = self.stamp;
                self.last = line + 1;
                return true;
            }
        }
        false
    }

    /// Put `line` in its set, in an empty way or over the least recently used.
    pub fn install(&mut self, line: u64) {
        let base = self.set_base(line);
        let victim = (base..base + self.ways)
            .min_by_key(|&w| (self.tags[w] != 0, self.used[w]))
            .expect("at least one way");
        self.stamp += 1;
        self.tags[victim] = line + 1;
        self.used[victim] = self.stamp;
        self.last = line + 1;
    }
}
