//! What a unit hands the report of its latencies: its logs, each named by
//! the unit and what it timed. The report's distributions are made of them
//! by [`crate::chip::observers::distributions`].

use super::log::LatencyLog;

/// The unit name under which a cache reports the latencies of its own
/// fills: the hits and misses of the cache below it, which
/// [`crate::chip::observers::distributions::reports`] names (or drops, when the DRAM is below).
pub const CACHE_BELOW: &str = "(the cache below)";

/// `(unit, what, log)`: the distributions one unit keeps.
pub type UnitLatencies<'a> = Vec<(&'static str, &'static str, &'a LatencyLog)>;
