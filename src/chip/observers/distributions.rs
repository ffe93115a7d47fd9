//! The latency distributions of a run as `report.json` lists them,
//! gathered from its units in their order (the recorders are in
//! [`crate::chip::kernel::latency`]), and the sentence on the bottleneck's
//! latencies.

use schemars::JsonSchema;
use serde::Serialize;

use crate::chip::kernel::latency::{CACHE_BELOW, LatencyLog, LatencySummary};
use crate::chip::system::System;

/// One distribution of `report.json`'s `latencies`.
#[derive(Clone, Debug, Serialize, JsonSchema)]
pub struct LatencyReport {
    /// The chip; `null` for the host's tiles (all chips).
    pub chip: Option<u32>,
    /// Whose latency: `ray_cache`, `photon_cache`, `l2` (their line
    /// requests, as the unit or cache above sent them), `dram`,
    /// `controller`, `photon_gatherer`, `host`.
    pub name: &'static str,
    /// Of what: `hits`, `misses` (a cache's), `queue` (the DRAM's queueing
    /// delay), `eye_rays`, `caustic_gathers`, `importance_gathers`,
    /// `final_gather_rays` (the controller's), `hash_queue`,
    /// `indirect_gathers` (the photon gatherer's), `tiles` (the host's).
    pub of: &'static str,
    #[serde(flatten)]
    pub summary: LatencySummary,
}

/// The distributions of every unit of `system`, as `report.json` lists
/// them: in the units' order, a cache's [`CACHE_BELOW`] logs named after
/// the cache below it (the L1s' merged into one per chip), and dropped
/// where no cache is below.
pub fn reports(system: &System) -> Vec<LatencyReport> {
    let mut logs: Vec<(Option<u32>, &'static str, &'static str, LatencyLog)> = Vec::new();
    let units: Vec<_> = system.units().collect();
    for &(chip, u) in &units {
        for (unit, what, log) in u.latencies() {
            let name = if unit == CACHE_BELOW {
                let Some((_, down)) = u.cache_channels() else {
                    continue;
                };
                let below = units.iter().find(|(c, v)| {
                    *c == chip && v.cache_channels().is_some_and(|(up, _)| up.contains(&down))
                });
                match below {
                    Some((_, v)) => v.name(),
                    None => continue,
                }
            } else {
                unit
            };
            match logs
                .iter_mut()
                .find(|l| l.0 == chip && l.1 == name && l.2 == what)
            {
                Some(l) => l.3.merge(log),
                None => logs.push((chip, name, what, log.clone())),
            }
        }
    }
    logs.into_iter()
        .map(|(chip, name, of, log)| LatencyReport {
            chip,
            name,
            of,
            summary: log.summary(),
        })
        .collect()
}

/// A sentence on the bottleneck unit's memory latencies, if it has a cache
/// whose requests were measured: how long its hits and misses take, how
/// the L2 (if there is one) answers the L1s' misses, and how much of the
/// misses' time the DRAM queue adds.
pub fn bottleneck_note(
    latencies: &[LatencyReport],
    chip: Option<u32>,
    cache: &str,
) -> Option<String> {
    let find = |unit: &str, what: &str| {
        latencies
            .iter()
            .find(|l| l.chip == chip && l.name == unit && l.of == what && l.summary.count > 0)
    };
    let misses = find(cache, "misses")?;
    let hits = find(cache, "hits");
    let queue = find("dram", "queue");
    let mut s = format!(
        "Its {} misses take {} cycles at the median and {} at p99 (max {})",
        cache, misses.summary.p50_cycles, misses.summary.p99_cycles, misses.summary.max_cycles
    );
    if let Some(h) = hits {
        s.push_str(&format!(
            ", its hits {} at the median and {} at p99",
            h.summary.p50_cycles, h.summary.p99_cycles
        ));
    }
    if let (Some(h), Some(m)) = (find("l2", "hits"), find("l2", "misses")) {
        let share = m.summary.count as f64 / (h.summary.count + m.summary.count) as f64;
        s.push_str(&format!(
            "; the l2 answers the L1s' misses in {} cycles at the median when it hits and {} when \
             it misses ({:.0}% of them)",
            h.summary.p50_cycles,
            m.summary.p50_cycles,
            100.0 * share
        ));
    }
    if let Some(q) = queue {
        s.push_str(&format!(
            "; DRAM requests queue {} cycles at the median and {} at p99",
            q.summary.p50_cycles, q.summary.p99_cycles
        ));
    }
    s.push('.');
    Some(s)
}
