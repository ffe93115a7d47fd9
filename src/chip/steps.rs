//! A job's steps: the records its functional algorithm read, in order,
//! as the engines replay them (see [`crate::chip::units::engine`]). The ahead
//! workers make them and the clocked thread reads them, so they sit below
//! both.

use crate::memory::{DataKind, MemoryObserver};
use crate::memory::{Layout, MapRegion};

/// One record read, then the engine's work on a record of its kind. Its
/// size and its cycles follow from the kind, so a step is its address and
/// its kind in one word: the steps of the jobs in flight are what the
/// clocked thread reads most, and a third of the size keeps more of them
/// in the host's caches.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct Step(u64);

/// The bits of [`Step`] above the address: the kind.
const KIND_SHIFT: u32 = 61;

impl Step {
    #[inline]
    pub fn new(address: u64, kind: DataKind) -> Self {
        debug_assert!(address < 1 << KIND_SHIFT, "addresses fit below the kind");
        Step(address | (kind as u64) << KIND_SHIFT)
    }

    #[inline]
    pub fn address(self) -> u64 {
        self.0 & ((1 << KIND_SHIFT) - 1)
    }

    #[inline]
    pub fn kind(self) -> DataKind {
        KINDS[self.kind_bits()]
    }

    /// [bytes] The record's size.
    #[inline]
    pub fn bytes(self) -> u32 {
        RECORD_BYTES[self.kind_bits()]
    }

    /// The kind as an index below 8 (so tables of 8 need no bounds check).
    #[inline]
    pub(crate) fn kind_bits(self) -> usize {
        (self.0 >> KIND_SHIFT) as usize
    }
}

/// [`DataKind`] by [`Step::kind_bits`] (the three unused codes repeat the last).
pub(crate) const KINDS: [DataKind; 8] = {
    let mut t = [DataKind::TileData; 8];
    let mut k = 0;
    while k < DataKind::ALL.len() {
        t[k] = DataKind::ALL[k];
        k += 1;
    }
    t
};

/// [bytes] Record sizes by [`Step::kind_bits`].
const RECORD_BYTES: [u32; 8] = {
    let mut t = [0; 8];
    let mut k = 0;
    while k < KINDS.len() {
        t[k] = KINDS[k].record_bytes();
        k += 1;
    }
    t
};

impl std::fmt::Debug for Step {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Step({:?} at {})", self.kind(), self.address())
    }
}

/// Turns the records an algorithm touches into [`Step`]s.
pub struct StepRecorder<'a> {
    pub steps: &'a mut Vec<Step>,
    pub layout: &'a Layout,
    pub map: MapRegion,
}

impl<'a> StepRecorder<'a> {
    pub fn new(steps: &'a mut Vec<Step>, layout: &'a Layout, map: MapRegion) -> Self {
        StepRecorder { steps, layout, map }
    }
}

impl MemoryObserver for StepRecorder<'_> {
    fn touch(&mut self, kind: DataKind, index: u32) {
        let address = self.layout.address(kind, index, self.map);
        self.steps.push(Step::new(address, kind));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_step_keeps_its_address_and_kind() {
        let top = (1 << KIND_SHIFT) - 1;
        for kind in DataKind::ALL {
            for address in [0, 48, top] {
                let step = Step::new(address, kind);
                assert_eq!((step.address(), step.kind()), (address, kind));
                assert_eq!(step.bytes(), kind.record_bytes());
            }
        }
    }
}
