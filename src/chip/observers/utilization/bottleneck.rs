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

/// The units the rule names, from one chip's wiring.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct Levers {
    /// The units with compute and cache keys.
    pub units: Vec<Resources>,
    /// The controller ([`Unit::name`]): every other unit's work starts
    /// from its tiles.
    pub controller: &'static str,
}

impl Levers {
    /// The resources of the unit named `unit`, if it has any.
    pub fn of(&self, unit: &str) -> Option<&Resources> {
        self.units.iter().find(|r| r.unit == unit)
    }
}

/// The [`Levers`] of one chip's units in the wiring's order (every chip is
/// wired alike). The units are found by their place in the wiring and
/// their names read from them, so renaming a unit or a cache cannot
/// silently leave it without its levers.
pub(super) fn unit_levers(chip: &[Box<dyn Unit + Send>]) -> Levers {
    let name = |at: usize| chip[at].name();
    Levers {
        units: vec![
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
        ],
        controller: name(place::CONTROLLER),
    }
}

/// The chip unit that bounds the frame: the one that most often computes
/// or waits on memory (a blocked unit waits for the one downstream of it,
/// a starved one for the one upstream), or the controller upstream of it
/// (below); which of computing and waiting dominates, and the
/// configuration keys whose change should help most: those `pmsim
/// sensitivity` should rank first.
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
/// photons, both under sorted bins).
///
/// If its hits cost more, memory does not explain the idle pipelines; the
/// missing work has not arrived. When the unit also starves longer than it
/// waits on memory, while the controller, from whose tiles all work comes,
/// starves less than it does, the controller bounds the frame: with
/// regenerated bins its datapath makes one pass over a tile's records per
/// direction bin, and the unit starves when those passes do not keep it
/// fed. More tiles in flight overlap those gaps with another tile's work,
/// so the advice is `controller.tiles_in_flight` (the kind is `compute`:
/// the controller's datapath). Measured with `pmsim sensitivity` at 64x64:
/// with 25 k photons the photon gatherer starves 14% and waits on memory
/// 3%, the controller starves 0.7%, and `controller.tiles_in_flight` ranks
/// first (-1.4%); with the DRAM latency halved to 40 ns, 10% against 2.3%
/// and 1.0%, and it ranks first again (-2.2%). At the default 128x128 the
/// misses cost more than the hits and the DRAM latency ranks first
/// (-6.2%, `controller.tiles_in_flight` -3.3%), as the latency branch says.
/// Otherwise the rule cannot tell.
pub(super) fn bottleneck(
    units: &[&UnitReport],
    caches: &[CacheReport],
    dram: &DramReport,
    levers: &Levers,
    config: &crate::Config,
) -> Bottleneck {
    let worked = |u: &UnitReport| u.busy + u.mem_wait;
    let u = *units
        .iter()
        .max_by(|a, b| worked(a).total_cmp(&worked(b)))
        .expect("at least one chip");
    // Of busy and mem_wait, the larger (mem_wait on a tie).
    let dominant = |u: &UnitReport| {
        [(UnitState::Busy, u.busy), (UnitState::MemWait, u.mem_wait)]
            .into_iter()
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .expect("two states")
    };
    let (state, _) = dominant(u);
    let pct = |x: f64| format!("{:.0}%", 100.0 * x);
    let resources = levers.of(u.name);
    let memory_bound =
        state == UnitState::MemWait || u.pipeline_utilization.is_some_and(|p| p < 0.85);
    let m = &config.memory;
    // The unit named, what bounds it, why, and the keys to change.
    let (named, kind, why, keys): (&UnitReport, BottleneckKind, String, Vec<&'static str>) =
        if memory_bound {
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
            let miss_cycles = miss_rate * m.dram_latency_cycles(config.chip.clock_ghz) as f64;
            let controller = units
                .iter()
                .find(|c| c.name == levers.controller && c.chip == u.chip);
            let latency = |keys| {
                (
                    u,
                    BottleneckKind::MemoryLatency,
                    format!(
                        "{waiting}, with the DRAM bus busy only {}: bound by memory latency \
                         ({} of its requests miss the cache)",
                        pct(dram.bus_utilization),
                        pct(miss_rate)
                    ),
                    keys,
                )
            };
            if dram.bus_utilization >= 0.6 {
                (
                    u,
                    BottleneckKind::MemoryBandwidth,
                    format!(
                        "{waiting}, with the DRAM bus busy {}: bound by DRAM bandwidth",
                        pct(dram.bus_utilization)
                    ),
                    std::iter::once(key_name!(memory.dram_gbps))
                        .chain(cache_lever)
                        .collect(),
                )
            } else if miss_cycles > m.hit_cycles as f64 {
                latency(
                    std::iter::once(key_name!(memory.dram_latency_ns))
                        .chain(cache_lever)
                        .collect(),
                )
            } else if let (Some(&c), Some(pipelines)) = (
                controller.filter(|c| {
                    c.name != u.name && u.starved > u.mem_wait && c.starved < u.starved
                }),
                u.pipeline_utilization,
            ) {
                (
                    c,
                    BottleneckKind::Compute,
                    format!(
                        "feeding {u} too slowly: {u} works more ({} busy, {} mem_wait) but \
                         uses only {} of its pipelines, its misses cost it less than its hits \
                         ({} of its requests miss the cache), and it starves {} of the cycles, \
                         longer than it waits on memory, while the {c} starves {}: bound by the \
                         {c}'s passes over its tiles, which more tiles in flight overlap",
                        pct(u.busy),
                        pct(u.mem_wait),
                        pct(pipelines),
                        pct(miss_rate),
                        pct(u.starved),
                        pct(c.starved),
                        u = u.name,
                        c = c.name,
                    ),
                    vec![key_name!(controller.tiles_in_flight)],
                )
            } else {
                latency(Vec::new())
            }
        } else {
            match u.pipeline_utilization {
                Some(p) => (
                    u,
                    BottleneckKind::Compute,
                    format!(
                        "computing, with its pipelines {} used: bound by its compute",
                        pct(p)
                    ),
                    resources.map(|r| r.compute).into_iter().collect(),
                ),
                None => (
                    u,
                    BottleneckKind::Compute,
                    "computing".to_string(),
                    Vec::new(),
                ),
            }
        };
    let (state, fraction) = dominant(named);
    let quoted: Vec<String> = keys.iter().map(|k| format!("`{k}`")).collect();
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
        chip: named.chip,
        unit: named.name,
        kind,
        state: state.name(),
        fraction,
        levers: keys,
        latency: None,
        summary: format!(
            "chip {} {} is {} {} of the cycles ({} busy, {} mem_wait, {} blocked); it is {}.{}",
            named.chip.unwrap_or(0),
            named.name,
            state.name(),
            pct(fraction),
            pct(named.busy),
            pct(named.mem_wait),
            pct(named.blocked),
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

    /// The levers of the default wiring's units, by their names.
    fn levers() -> Levers {
        Levers {
            units: vec![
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
            ],
            controller: "controller",
        }
    }

    /// The wiring's units found by place are compute units, with a cache
    /// of their own, named as [`levers`] names them (so the tests' names
    /// are the units').
    #[test]
    fn the_resources_are_the_wirings_compute_units_and_their_caches() {
        use crate::chip::kernel::unit::Role;
        let bench = crate::chip::testing::Bench::new(&["image.width=8", "image.height=8"]);
        let world = bench.world();
        let system = crate::chip::system::System::new(&world).expect("the fixed DRAM");
        let units = &system.chips[0].units;
        let role = |name: &str| units.iter().find(|u| u.name() == name).map(|u| u.role());
        let wired = unit_levers(units);
        for r in &wired.units {
            assert_eq!(role(r.unit), Some(Role::Compute), "{r:?}");
            assert_eq!(role(r.cache), Some(Role::Cache), "{r:?}");
        }
        assert_eq!(role(wired.controller), Some(Role::Compute));
        assert_eq!(wired, levers());
    }

    fn rule(units: &[UnitReport], caches: &[CacheReport], bus: f64) -> Bottleneck {
        let units: Vec<&UnitReport> = units.iter().collect();
        bottleneck(&units, caches, &dram(bus), &levers(), &config())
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

    /// The gatherer and the controller of the 64x64 frame with 25 k
    /// photons (rounded): the gatherer works most, but its 1% misses cost
    /// 1 cycle against a 2-cycle hit, and it starves 14% of the cycles
    /// against 3% on memory, while the controller starves 1%.
    fn starving_behind_the_controller() -> [UnitReport; 2] {
        let mut gatherer = unit("photon_gatherer", 0.82, 0.03, Some(0.76));
        gatherer.starved = 0.14;
        gatherer.idle = 0.01;
        let mut controller = unit("controller", 0.84, 0.0, Some(0.83));
        controller.starved = 0.01;
        controller.blocked = 0.15;
        controller.idle = 0.0;
        [controller, gatherer]
    }

    /// A unit with idle pipelines whose misses cost little and which
    /// starves longer than it waits on memory, behind a controller that
    /// starves less: the controller is named, with more tiles in flight.
    #[test]
    fn a_unit_starving_behind_the_controller_names_the_tiles_in_flight() {
        let units = starving_behind_the_controller();
        let b = rule(&units, &[cache(0, "photon_cache", 0.99)], 0.12);
        assert_eq!(
            (b.unit, b.chip, b.kind, b.state, b.fraction),
            ("controller", Some(0), BottleneckKind::Compute, "busy", 0.84)
        );
        assert_eq!(b.levers, vec![key_name!(controller.tiles_in_flight)]);
        assert_eq!(
            b.summary,
            "chip 0 controller is busy 84% of the cycles (84% busy, 0% mem_wait, 15% blocked); \
             it is feeding photon_gatherer too slowly: photon_gatherer works more (82% busy, 3% \
             mem_wait) but uses only 76% of its pipelines, its misses cost it less than its hits \
             (1% of its requests miss the cache), and it starves 14% of the cycles, longer than \
             it waits on memory, while the controller starves 1%: bound by the controller's \
             passes over its tiles, which more tiles in flight overlap. The largest gain should \
             come from `controller.tiles_in_flight` (`pmsim sensitivity` measures each \
             resource)."
        );
    }

    /// Without each part of the evidence the controller is not named:
    /// misses that cost more than hits are latency; a unit that starves no
    /// longer than it waits on memory, or a controller that starves as
    /// long as the unit, leaves the rule unable to tell.
    #[test]
    fn the_controller_is_named_only_with_all_the_evidence() {
        let units = starving_behind_the_controller();
        let costly = rule(&units, &[cache(0, "photon_cache", 0.9)], 0.12);
        assert_eq!(
            (costly.unit, costly.kind),
            ("photon_gatherer", BottleneckKind::MemoryLatency)
        );
        assert_eq!(
            costly.levers,
            vec![
                key_name!(memory.dram_latency_ns),
                key_name!(memory.photon_cache_kib)
            ]
        );
        let mut fed = units.clone();
        fed[1].starved = 0.03;
        fed[1].idle = 0.12;
        let mut both_starve = units.clone();
        both_starve[0].starved = 0.14;
        both_starve[0].blocked = 0.02;
        for case in [fed, both_starve] {
            let b = rule(&case, &[cache(0, "photon_cache", 0.99)], 0.12);
            assert_eq!(
                (b.unit, b.kind),
                ("photon_gatherer", BottleneckKind::MemoryLatency)
            );
            assert!(b.levers.is_empty(), "{:?}", b.levers);
            assert!(b.summary.contains("cannot be told"), "{}", b.summary);
        }
    }
}
