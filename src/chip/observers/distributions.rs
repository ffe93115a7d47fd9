//! The latency distributions of a run, gathered from its units in the
//! order `report.json` lists them (the recorders are in
//! [`crate::chip::kernel::latency`]).

use crate::chip::kernel::latency::{CACHE_BELOW, LatencyLog, LatencyReport};
use crate::chip::system::System;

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
