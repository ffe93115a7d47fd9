//! Counter-based random streams.
//!
//! Every random decision in pmsim draws from a stream keyed by
//! `(seed, domain, a, b)`, e.g. `(seed, Eye, pixel, sample)`. A stream's
//! values depend only on its key and on how many values were drawn from it,
//! never on which thread runs it or in which order work is scheduled. That
//! is what makes images byte-identical whatever the reordering or thread count.

/// Which part of the algorithm a stream belongs to (part of the key).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u64)]
pub enum Domain {
    /// One stream per emitted global photon (`a` = photon index).
    GlobalPhoton = 1,
    /// One stream per emitted caustic photon (`a` = photon index).
    CausticPhoton = 2,
    /// One stream per eye sample (`a` = pixel index, `b` = sample).
    Eye = 3,
    /// One stream per hit point's final gather (`a` = pixel index, `b` = sample).
    FinalGather = 4,
    /// One stream per hit point's shadow rays (`a` = pixel index, `b` = sample).
    Direct = 5,
    /// One stream per final-gather ray's path through mirrors and glass
    /// (`a` = hit-point id, `b` = final-gather sample).
    FinalGatherPath = 6,
    /// One stream per final-gather ray drawn bin first, for its direction
    /// inside its cell (`a` = pixel index << 32 | sample, `b` = final-gather sample).
    FinalGatherRay = 7,
}

/// A stream of uniform random numbers: SplitMix64's finaliser applied to a
/// keyed counter.
#[derive(Clone, Debug)]
pub struct Rng {
    key: u64,
    counter: u64,
}

#[inline]
fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

impl Rng {
    /// The stream keyed by `(seed, domain, a, b)`.
    pub fn new(seed: u64, domain: Domain, a: u64, b: u64) -> Self {
        let mut key = mix64(seed ^ 0x5851_f42d_4c95_7f2d);
        key = mix64(key ^ (domain as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15));
        key = mix64(key ^ a.wrapping_mul(0xd1b5_4a32_d192_ed03));
        key = mix64(key ^ b.wrapping_mul(0x8cb9_2ba7_2f3d_8dd7));
        Rng { key, counter: 0 }
    }

    /// The next 64 random bits.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        let value = mix64(
            self.key
                .wrapping_add(self.counter.wrapping_mul(0x9e37_79b9_7f4a_7c15)),
        );
        self.counter += 1;
        value
    }

    /// A uniform number in `[0, 1)` with 24 bits of precision.
    #[inline]
    pub fn next_f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 * (1.0 / (1u64 << 24) as f32)
    }

    /// Two uniform numbers in `[0, 1)`.
    #[inline]
    pub fn next_2d(&mut self) -> (f32, f32) {
        (self.next_f32(), self.next_f32())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_reproducible_and_distinct() {
        let mut a = Rng::new(7, Domain::Eye, 3, 0);
        let mut b = Rng::new(7, Domain::Eye, 3, 0);
        let mut c = Rng::new(7, Domain::Eye, 3, 1);
        let xs: Vec<u64> = (0..4).map(|_| a.next_u64()).collect();
        let ys: Vec<u64> = (0..4).map(|_| b.next_u64()).collect();
        let zs: Vec<u64> = (0..4).map(|_| c.next_u64()).collect();
        assert_eq!(xs, ys);
        assert_ne!(xs, zs);
    }

    #[test]
    fn uniform_mean_is_one_half() {
        let mut rng = Rng::new(1, Domain::GlobalPhoton, 0, 0);
        let n = 100_000;
        let mean: f64 = (0..n).map(|_| rng.next_f32() as f64).sum::<f64>() / n as f64;
        assert!((mean - 0.5).abs() < 0.005, "mean {mean}");
    }
}
