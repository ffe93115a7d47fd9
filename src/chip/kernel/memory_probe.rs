//! What the caches and the DRAMs report through [`crate::chip::kernel::unit::Probe`]:
//! their counters, and the DRAM's ports. Apart from [`crate::chip::memory::cache`] and [`crate::chip::memory::dram`]
//! so that the unit interface does not import the memory models that
//! implement it.

/// Counters of one cache.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CacheStats {
    pub hits: u64,
    /// Misses that started a line fill.
    pub misses: u64,
    /// Misses to a line already being filled (no extra traffic below).
    pub merged_misses: u64,
    /// [cycles] Cycles a request waited because every MSHR was taken.
    pub mshr_full_cycles: u64,
    /// [cycles] Cycles a miss waited for room in the channel below.
    pub below_full_cycles: u64,
    /// Fills received from below.
    pub fills: u64,
}

/// Counters of one DRAM (either model).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct DramStats {
    pub bytes_read: u64,
    pub bytes_written: u64,
    /// [bytes] `[port][DataKind index]`.
    pub bytes_by_port_kind: Vec<[u64; 5]>,
    /// [cycles] Cycles in which the bus carried data.
    pub busy_cycles: u64,
    pub requests: u64,
    /// [cycles] Cycles in which a request waited in a channel because the
    /// DRAM queue was full.
    pub queue_full_cycles: u64,
    /// [requests] Most requests in the DRAM queue at once.
    pub max_queued: u64,
    /// [bytes] Per port: the bytes of the requests taken from its channel
    /// and not yet answered (the waveform's `bytes_in_flight`).
    pub bytes_in_flight_by_port: Vec<u64>,
}

/// A requester of the DRAM: the channel its requests arrive on and its
/// answers (fills, write acknowledgements) leave by.
#[derive(Clone, Copy, Debug)]
pub struct DramPort {
    pub name: &'static str,
    /// A [`crate::chip::kernel::unit::Channel`] index.
    pub channel: usize,
}
