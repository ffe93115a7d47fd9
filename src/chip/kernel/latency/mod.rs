//! Latency distributions: how long memory requests, DRAM queueing, gathers,
//! final-gather rays and tiles took, as histograms (p50, p90, p99, max in
//! `report.json`, a table in `report.md`, `plots/latency.svg`).
//!
//! Recording is cheap because the hot loop records only into plain
//! arrays: a [`LatencyLog`] counts every latency below its linear range
//! in a `Vec<u64>` bucket (an add), and only longer ones go into an
//! `hdrhistogram` (three significant digits). The two are merged into one
//! histogram when the report is made. Every log is a pure function of the
//! simulated cycles, so the distributions are deterministic.
//!
//! What is measured, and where (each hook is one marked line in the unit
//! that sees both ends):
//! * a cache's line requests, hits and misses apart
//!   ([`RequestLatency`], in the engine of the unit above the cache): from
//!   the cycle the unit sent a request (its id carries it) to the cycle it
//!   took the answer. A cache marks the answers of misses (merged misses too)
//!   with [`MISS_BIT`], which the cache that receives a fill clears;
//! * the L2's line requests, hits and misses apart, timed the same way by
//!   the L1s above it: from the cycle an L1 sent a miss below to the cycle
//!   it took the fill (each L1 times its own fills, under [`CACHE_BELOW`];
//!   [`crate::chip::observers::distributions::reports`] names them after the cache below and merges the L1s', and
//!   drops them where the DRAM is below);
//! * the fixed DRAM's queueing delay ([`QueueDelay`]): from a request's
//!   admission into the DRAM queue to the start of its transfer on the bus;
//! * DRAMsim3's queueing delay ([`DramsimQueueDelay`]), reads only: from a
//!   request's entry into DRAMsim3 to the DRAM clock its first read command
//!   issued in (its answer's clock less the part's read delay);
//! * the controller's requests ([`MessageLatency`]): eye rays, caustic and
//!   importance gathers and final-gather rays, from the cycle the
//!   controller sent one to the cycle it took its answer (a final-gather
//!   ray's answer is its indirect gather's result, or its miss);
//! * indirect gathers ([`IndirectLatency`], in the photon gatherer): from
//!   the secondary hit's entry into the hashed-reordering queues to the
//!   start of its gather, and to the send of its result;
//! * tiles ([`TileLatency`], in the host): from the host handing a tile to
//!   a chip to the host taking it back.

mod hooks;
mod log;
mod unit_logs;

pub use hooks::{
    CONTEXT_BITS, DramsimQueueDelay, IndirectLatency, MESSAGE_KINDS, MISS_BIT, MessageLatency,
    QueueDelay, RequestLatency, TileLatency,
};
pub use log::{LINEAR_CYCLES, LatencyLog, LatencySummary};
pub use unit_logs::{CACHE_BELOW, UnitLatencies};
