//! The cycle trace: an observer of the system that, every
//! `sim.trace_interval_cycles`, writes one row per unit, cache, DRAM and
//! FIFO with what happened in the interval. Columns: `docs/trace-format.md`.

use crate::chip::state::StateCounts;
use crate::chip::system::{FifoView, System};

/// One component's cumulative counters at a cycle.
#[derive(Clone, Debug, Default)]
pub struct Probe {
    /// `None` for the host.
    pub chip: Option<u32>,
    pub component: &'static str,
    /// `unit`, `fifo`, `cache` or `dram`.
    pub kind: &'static str,
    pub states: Option<StateCounts>,
    /// `(occupancy now, capacity)`.
    pub occupancy: Option<(u64, u64)>,
    pub pushes: Option<u64>,
    pub full_cycles: Option<u64>,
    pub hits: Option<u64>,
    pub misses: Option<u64>,
    pub dram_read_bytes: Option<u64>,
    pub dram_write_bytes: Option<u64>,
}

fn unit(chip: Option<u32>, component: &'static str, states: StateCounts) -> Probe {
    Probe {
        chip,
        component,
        kind: "unit",
        states: Some(states),
        ..Probe::default()
    }
}

fn fifo(chip: u32, f: &dyn FifoView, end: u64) -> Probe {
    let s = f.fifo_stats(end);
    Probe {
        chip: Some(chip),
        component: f.name(),
        kind: "fifo",
        occupancy: Some((f.occupancy() as u64, f.capacity_messages() as u64)),
        pushes: Some(s.pushes),
        full_cycles: Some(s.full_cycles),
        ..Probe::default()
    }
}

/// Every component of `system`, in a fixed order.
pub fn probes(system: &System) -> Vec<Probe> {
    let mut out = vec![unit(None, "host", system.host.stats.states.counts)];
    for (c, chip) in system.chips.iter().enumerate() {
        let i = Some(c as u32);
        out.push(unit(i, "controller", chip.controller.stats.states.counts));
        out.push(unit(i, "ray_caster", chip.ray_caster.stats.states.counts));
        out.push(unit(
            i,
            "photon_gatherer",
            chip.gatherer.stats.states.counts,
        ));
        for cache in [&chip.ray_cache, &chip.photon_cache] {
            out.push(Probe {
                chip: i,
                component: cache.name,
                kind: "cache",
                hits: Some(cache.stats.hits),
                misses: Some(cache.stats.misses + cache.stats.merged_misses),
                ..Probe::default()
            });
        }
        out.push(Probe {
            chip: i,
            component: "dram",
            kind: "dram",
            states: Some(chip.dram_states),
            dram_read_bytes: Some(chip.dram.stats.bytes_read),
            dram_write_bytes: Some(chip.dram.stats.bytes_written),
            ..Probe::default()
        });
        for f in system.fifo_views(c) {
            out.push(fifo(c as u32, f, system.cycle));
        }
    }
    out
}

pub const COLUMNS: [&str; 17] = [
    "cycle",
    "chip",
    "component",
    "kind",
    "busy",
    "starved",
    "blocked",
    "mem_wait",
    "idle",
    "occupancy",
    "capacity",
    "pushes",
    "full_cycles",
    "hits",
    "misses",
    "dram_read_bytes",
    "dram_write_bytes",
];

pub struct TraceRecorder {
    interval: u64,
    last: Option<Vec<Probe>>,
    last_cycle: u64,
    csv: csv::Writer<Vec<u8>>,
}

impl TraceRecorder {
    pub fn new(interval: u64) -> Self {
        let mut csv = csv::Writer::from_writer(Vec::new());
        csv.write_record(COLUMNS).expect("writes to memory");
        TraceRecorder {
            interval,
            last: None,
            last_cycle: 0,
            csv,
        }
    }

    /// Called after every cycle; writes rows at the end of each interval.
    pub fn observe(&mut self, system: &System) {
        if system.cycle.is_multiple_of(self.interval) {
            self.write(system);
        }
    }

    /// The last, partial interval.
    pub fn finish(&mut self, system: &System) {
        if system.cycle != self.last_cycle {
            self.write(system);
        }
    }

    fn write(&mut self, system: &System) {
        let now = probes(system);
        let empty = || {
            now.iter()
                .map(|p| Probe {
                    chip: p.chip,
                    ..Probe::default()
                })
                .collect()
        };
        let last: Vec<Probe> = self.last.take().unwrap_or_else(empty);
        for (p, q) in now.iter().zip(&last) {
            let delta = |a: Option<u64>, b: Option<u64>| {
                a.map(|a| (a - b.unwrap_or(0)).to_string())
                    .unwrap_or_default()
            };
            let states = p.states.map(|s| s.since(&q.states.unwrap_or_default()));
            let state =
                |f: fn(&StateCounts) -> u64| states.map(|s| f(&s).to_string()).unwrap_or_default();
            let row = [
                system.cycle.to_string(),
                p.chip.map(|c| c.to_string()).unwrap_or_default(),
                p.component.to_string(),
                p.kind.to_string(),
                state(|s| s.busy),
                state(|s| s.starved),
                state(|s| s.blocked),
                state(|s| s.mem_wait),
                state(|s| s.idle),
                p.occupancy.map(|o| o.0.to_string()).unwrap_or_default(),
                p.occupancy.map(|o| o.1.to_string()).unwrap_or_default(),
                delta(p.pushes, q.pushes),
                delta(p.full_cycles, q.full_cycles),
                delta(p.hits, q.hits),
                delta(p.misses, q.misses),
                delta(p.dram_read_bytes, q.dram_read_bytes),
                delta(p.dram_write_bytes, q.dram_write_bytes),
            ];
            self.csv.write_record(&row).expect("writes to memory");
        }
        self.last = Some(now);
        self.last_cycle = system.cycle;
    }

    pub fn into_csv(self) -> String {
        String::from_utf8(self.csv.into_inner().expect("flushes to memory")).expect("ASCII")
    }
}
