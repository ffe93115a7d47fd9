//! The bottleneck rule: which unit bounds the frame, what bounds it, and
//! the configuration keys whose change should help most.

use super::numbers::{Bottleneck, BottleneckKind, CacheReport, DramReport, UnitReport};
use crate::chip::kernel::links::place;
use crate::chip::kernel::state::UnitState;
use crate::chip::kernel::unit::Unit;
use crate::config::key_name;

/// What `pmsim sensitivity` can make larger for one unit, with the unit
/// and its cache named as they name themselves.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Resources {
    /// The unit ([`Unit::name`]).
    pub unit: &'static str,
    /// The key of its compute.
    pub compute: &'static str,
    /// Its first-level cache ([`Unit::name`]) and that cache's size key.
    pub cache: &'static str,
    pub cache_size: &'static str,
}

/// [`Resources`] of the units that have levers, from one chip's units in
/// the wiring's order (every chip is wired alike). The units are found by
/// their place in the wiring and their names read from them, so renaming
/// a unit or a cache cannot silently leave it without its levers.
pub(super) fn unit_resources(chip: &[Box<dyn Unit + Send>]) -> Vec<Resources> {
    let name = |at: usize| chip[at].name();
    vec![
        Resources {
            unit: name(place::GATHERER),
            compute: key_name!(gatherer.engines),
            cache: name(place::PHOTON_CACHE),
            cache_size: key_name!(memory.photon_cache_kib),
        },
        Resources {
            unit: name(place::RAY_CASTER),
            compute: key_name!(ray_caster.pipelines),
            cache: name(place::RAY_CACHE),
            cache_size: key_name!(memory.ray_cache_kib),
        },
    ]
}

/// The resources of the unit named `unit`, if it has any.
pub(super) fn resources_of<'a>(resources: &'a [Resources], unit: &str) -> Option<&'a Resources> {
    resources.iter().find(|r| r.unit == unit)
}

/// The chip unit that most often computes or waits on memory (a blocked
/// unit waits for the one downstream of it, a starved one for the one
/// upstream), which of the two dominates, and the configuration keys whose
/// change should help most: those `pmsim sensitivity` should rank first.
///
/// The rule. A unit computing with at least 85% of its pipelines used is
/// compute-bound: more pipelines. Otherwise its pipelines idle because its
/// work waits on memory. With the DRAM bus at least 60% busy, that is
/// bandwidth: more of it, or a larger cache for fewer misses. Otherwise, if
/// its misses (miss rate x DRAM latency) cost it more than its hits, it is
/// latency: halving the DRAM latency helps at least as much as doubling the
/// work in flight (Little's law), and a larger cache cuts the misses
/// instead; the counters cannot tell which of those two wins (measured:
/// latency first at 128x128, the cache first by a hair at 64x64 with 25 k
/// photons). If its hits cost more, it cannot tell.
pub(super) fn bottleneck(
    units: &[&UnitReport],
    caches: &[CacheReport],
    dram: &DramReport,
    resources: &[Resources],
    config: &crate::Config,
) -> Bottleneck {
    let worked = |u: &UnitReport| u.busy + u.mem_wait;
    let u = *units
        .iter()
        .max_by(|a, b| worked(a).total_cmp(&worked(b)))
        .expect("at least one chip");
    let (state, fraction) = [(UnitState::Busy, u.busy), (UnitState::MemWait, u.mem_wait)]
        .into_iter()
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .expect("three states");
    let pct = |x: f64| format!("{:.0}%", 100.0 * x);
    let resources = resources_of(resources, u.name);
    let memory_bound =
        state == UnitState::MemWait || u.pipeline_utilization.is_some_and(|p| p < 0.85);
    let m = &config.memory;
    let (kind, why, levers): (BottleneckKind, String, Vec<&'static str>) = if memory_bound {
        let waiting = match (state, u.pipeline_utilization) {
            (UnitState::MemWait, _) | (_, None) => "waiting on memory".to_string(),
            (_, Some(p)) => format!(
                "computing, but its pipelines are only {} used: its work waits on memory",
                pct(p)
            ),
        };
        let cache = resources.and_then(|r| {
            caches
                .iter()
                .find(|c| c.name == r.cache && Some(c.chip) == u.chip)
        });
        let miss_rate = cache.map_or(0.0, |c| 1.0 - c.hit_rate);
        let cache_lever = cache.and(resources).map(|r| r.cache_size);
        if dram.bus_utilization >= 0.6 {
            (
                BottleneckKind::MemoryBandwidth,
                format!(
                    "{waiting}, with the DRAM bus busy {}: bound by DRAM bandwidth",
                    pct(dram.bus_utilization)
                ),
                std::iter::once(key_name!(memory.dram_gbps))
                    .chain(cache_lever)
                    .collect(),
            )
        } else {
            let miss_cycles = miss_rate * m.dram_latency_cycles(config.chip.clock_ghz) as f64;
            let levers = if miss_cycles > m.hit_cycles as f64 {
                std::iter::once(key_name!(memory.dram_latency_ns))
                    .chain(cache_lever)
                    .collect()
            } else {
                Vec::new()
            };
            (
                BottleneckKind::MemoryLatency,
                format!(
                    "{waiting}, with the DRAM bus busy only {}: bound by memory latency \
                     ({} of its requests miss the cache)",
                    pct(dram.bus_utilization),
                    pct(miss_rate)
                ),
                levers,
            )
        }
    } else {
        match u.pipeline_utilization {
            Some(p) => (
                BottleneckKind::Compute,
                format!(
                    "computing, with its pipelines {} used: bound by its compute",
                    pct(p)
                ),
                resources.map(|r| r.compute).into_iter().collect(),
            ),
            None => (BottleneckKind::Compute, "computing".to_string(), Vec::new()),
        }
    };
    let quoted: Vec<String> = levers.iter().map(|k| format!("`{k}`")).collect();
    let advice = match quoted.len() {
        0 => " Which resource would help most cannot be told from these counters; `pmsim sensitivity` measures each.".to_string(),
        1 => format!(
            " The largest gain should come from {} (`pmsim sensitivity` measures each resource).",
            quoted[0]
        ),
        _ => format!(
            " The largest gain should come from {}; these counters cannot tell which (`pmsim sensitivity` measures each resource).",
            quoted.join(" or ")
        ),
    };
    Bottleneck {
        chip: u.chip,
        unit: u.name,
        kind,
        state: state.name(),
        fraction,
        levers,
        latency: None,
        summary: format!(
            "chip {} {} is {} {} of the cycles ({} busy, {} mem_wait, {} blocked); it is {}.{}",
            u.chip.unwrap_or(0),
            u.name,
            state.name(),
            pct(fraction),
            pct(u.busy),
            pct(u.mem_wait),
            pct(u.blocked),
            why,
            advice
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A compute unit of chip 0 with these fractions of the cycles.
    fn unit(name: &'static str, busy: f64, mem_wait: f64, pipelines: Option<f64>) -> UnitReport {
        UnitReport {
            chip: Some(0),
            name,
            kind: "unit",
            busy,
            starved: 0.0,
            blocked: 0.0,
            mem_wait,
            idle: 1.0 - busy - mem_wait,
            pipeline_utilization: pipelines,
            records_read: None,
            demand_bytes: None,
        }
    }

    fn cache(chip: u32, name: &'static str, hit_rate: f64) -> CacheReport {
        CacheReport {
            chip,
            name,
            size_kib: 64,
            hits: 0,
            misses: 0,
            merged_misses: 0,
            hit_rate,
            bytes_below: 0,
        }
    }

    fn dram(bus_utilization: f64) -> DramReport {
        DramReport {
            bytes_read: 0,
            bytes_written: 0,
            peak_gbps: 0.0,
            achieved_gbps: 0.0,
            bus_utilization,
            bytes_by_kind: Default::default(),
            bytes_by_unit: Default::default(),
            queue_full_cycles: 0,
            max_queued: 0,
        }
    }

    /// A DRAM latency of 100 cycles against a 2-cycle hit.
    fn config() -> crate::Config {
        let mut c = crate::Config::default();
        c.chip.clock_ghz = 1.0;
        c.memory.dram_latency_ns = 100.0;
        c.memory.hit_cycles = 2;
        c
    }

    /// The resources of the default wiring's units, by their names.
    fn resources() -> Vec<Resources> {
        vec![
            Resources {
                unit: "photon_gatherer",
                compute: key_name!(gatherer.engines),
                cache: "photon_cache",
                cache_size: key_name!(memory.photon_cache_kib),
            },
            Resources {
                unit: "ray_caster",
                compute: key_name!(ray_caster.pipelines),
                cache: "ray_cache",
                cache_size: key_name!(memory.ray_cache_kib),
            },
        ]
    }

    /// The wiring's units found by place are compute units with a cache
    /// of their own, named as [`resources`] names them (so the tests'
    /// names are the units').
    #[test]
    fn the_resources_are_the_wirings_compute_units_and_their_caches() {
        use crate::chip::kernel::unit::Role;
        let bench = crate::chip::testing::Bench::new(&["image.width=8", "image.height=8"]);
        let world = bench.world();
        let system = crate::chip::system::System::new(&world).expect("the fixed DRAM");
        let units = &system.chips[0].units;
        let role = |name: &str| units.iter().find(|u| u.name() == name).map(|u| u.role());
        let wired = unit_resources(units);
        for r in &wired {
            assert_eq!(role(r.unit), Some(Role::Compute), "{r:?}");
            assert_eq!(role(r.cache), Some(Role::Cache), "{r:?}");
        }
        assert_eq!(wired, resources());
    }

    fn rule(units: &[UnitReport], caches: &[CacheReport], bus: f64) -> Bottleneck {
        let units: Vec<&UnitReport> = units.iter().collect();
        bottleneck(&units, caches, &dram(bus), &resources(), &config())
    }

    #[test]
    fn a_unit_with_its_pipelines_used_is_compute_bound_and_wants_pipelines() {
        let b = rule(
            &[unit("ray_caster", 0.7, 0.1, Some(0.85))],
            &[cache(0, "ray_cache", 0.5)],
            0.9,
        );
        assert_eq!(
            (b.unit, b.kind, b.state),
            ("ray_caster", BottleneckKind::Compute, "busy")
        );
        assert_eq!(b.levers, vec![key_name!(ray_caster.pipelines)]);
        assert_eq!(b.fraction, 0.7);
        assert!(b.summary.contains("bound by its compute"), "{}", b.summary);
        assert!(
            b.summary.contains("`ray_caster.pipelines`"),
            "{}",
            b.summary
        );
    }

    /// Busy, but with its pipelines under 85% used: its work waits on
    /// memory, and a bus at 60% or more makes that bandwidth.
    #[test]
    fn idle_pipelines_on_a_busy_bus_are_bound_by_bandwidth() {
        let b = rule(
            &[unit("photon_gatherer", 0.6, 0.2, Some(0.84))],
            &[cache(0, "photon_cache", 0.9)],
            0.6,
        );
        assert_eq!(b.kind, BottleneckKind::MemoryBandwidth);
        assert_eq!(
            b.levers,
            vec![
                key_name!(memory.dram_gbps),
                key_name!(memory.photon_cache_kib)
            ]
        );
        assert!(b.summary.contains("only 84% used"), "{}", b.summary);
        assert!(b.summary.contains(" or "), "{}", b.summary);
    }

    /// Waiting on memory with the bus under 60%: latency. The misses'
    /// cost (miss rate x 100 cycles) against the 2-cycle hit decides
    /// whether the rule can name a lever.
    #[test]
    fn waiting_on_a_quiet_bus_is_latency_with_levers_only_when_misses_cost_more() {
        let waiting = [unit("photon_gatherer", 0.2, 0.6, Some(0.3))];
        let missing = rule(&waiting, &[cache(0, "photon_cache", 0.75)], 0.59);
        assert_eq!(
            (missing.kind, missing.state),
            (BottleneckKind::MemoryLatency, "mem_wait")
        );
        assert_eq!(
            missing.levers,
            vec![
                key_name!(memory.dram_latency_ns),
                key_name!(memory.photon_cache_kib)
            ]
        );
        assert!(
            missing.summary.contains("25% of its requests miss"),
            "{}",
            missing.summary
        );
        // 1% misses cost 1 cycle, less than a hit: no lever to name.
        let hitting = rule(&waiting, &[cache(0, "photon_cache", 0.99)], 0.59);
        assert_eq!(hitting.kind, BottleneckKind::MemoryLatency);
        assert!(hitting.levers.is_empty());
        assert!(
            hitting.summary.contains("cannot be told"),
            "{}",
            hitting.summary
        );
    }

    /// The unit is the one with the most busy + mem_wait, whatever the
    /// order; a cache of another chip is not its cache.
    #[test]
    fn the_unit_that_works_most_is_named_with_its_own_chips_cache() {
        let mut gatherer = unit("photon_gatherer", 0.1, 0.7, Some(0.2));
        gatherer.chip = Some(1);
        let units = [unit("ray_caster", 0.5, 0.2, Some(0.9)), gatherer];
        let b = rule(&units, &[cache(0, "photon_cache", 0.5)], 0.8);
        assert_eq!((b.unit, b.chip), ("photon_gatherer", Some(1)));
        assert_eq!(b.kind, BottleneckKind::MemoryBandwidth);
        assert_eq!(b.levers, vec![key_name!(memory.dram_gbps)]);
        assert!(
            b.summary
                .starts_with("chip 1 photon_gatherer is mem_wait 70%"),
            "{}",
            b.summary
        );
    }

    /// A unit the rule has no keys for (the controller) and one without
    /// pipelines are named, without levers.
    #[test]
    fn a_unit_without_resources_gets_no_levers() {
        let controller = rule(&[unit("controller", 0.9, 0.0, Some(0.95))], &[], 0.1);
        assert_eq!(controller.kind, BottleneckKind::Compute);
        assert!(controller.levers.is_empty());
        let no_pipelines = rule(&[unit("controller", 0.9, 0.0, None)], &[], 0.1);
        assert_eq!(no_pipelines.kind, BottleneckKind::Compute);
        assert!(
            no_pipelines.summary.contains("it is computing."),
            "{}",
            no_pipelines.summary
        );
    }
}
