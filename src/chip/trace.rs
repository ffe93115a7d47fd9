//! The cycle trace: an observer of the system that, every
//! `sim.trace_interval_cycles`, writes one row per unit, cache, DRAM and
//! FIFO with what happened in the interval, straight to its writer (so a
//! long trace costs disk, not memory). Columns: `docs/trace-format.md`.

use std::io::Write;

use crate::chip::state::StateCounts;
use crate::chip::system::System;
use crate::chip::unit::{FifoView, Probe, Unit};
use crate::error::Error;

/// One component's cumulative counters at a cycle.
#[derive(Clone, Debug, Default)]
struct Row {
    /// `None` for the host.
    chip: Option<u32>,
    component: &'static str,
    /// `unit`, `fifo`, `cache` or `dram`.
    kind: &'static str,
    states: Option<StateCounts>,
    /// `(occupancy now, capacity)`.
    occupancy: Option<(u64, u64)>,
    pushes: Option<u64>,
    full_cycles: Option<u64>,
    hits: Option<u64>,
    misses: Option<u64>,
    dram_read_bytes: Option<u64>,
    dram_write_bytes: Option<u64>,
}

fn unit_row(chip: Option<u32>, component: &'static str, kind: &'static str, p: &Probe) -> Row {
    let cache = p.cache.map(|(s, _)| s);
    let dram = p.dram.as_ref().map(|(s, _)| s);
    Row {
        chip,
        component,
        kind,
        states: Some(p.states),
        hits: cache.map(|s| s.hits),
        misses: cache.map(|s| s.misses + s.merged_misses),
        dram_read_bytes: dram.map(|d| d.bytes_read),
        dram_write_bytes: dram.map(|d| d.bytes_written),
        ..Row::default()
    }
}

fn fifo_row(chip: u32, f: &dyn FifoView, end: u64) -> Row {
    let s = f.fifo_stats(end);
    Row {
        chip: Some(chip),
        component: f.name(),
        kind: "fifo",
        occupancy: Some((f.occupancy() as u64, f.capacity_messages() as u64)),
        pushes: Some(s.pushes),
        full_cycles: Some(s.full_cycles),
        ..Row::default()
    }
}

/// Every component of `system`, in the wiring's order: the host, then per
/// chip its units and its FIFOs.
fn rows(system: &System) -> Vec<Row> {
    let unit = |chip, u: &dyn Unit| unit_row(chip, u.name(), u.role().name(), &u.probe());
    let mut out = vec![unit(None, &system.host)];
    for chip in &system.chips {
        out.extend(
            chip.units
                .iter()
                .map(|u| unit(Some(chip.index), u.as_ref())),
        );
        out.extend(
            system
                .fifo_views(chip.index as usize)
                .map(|f| fifo_row(chip.index, f, system.cycle)),
        );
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

/// [bytes] A generous size of one trace row, for the size estimate.
pub const ROW_BYTES_ESTIMATE: u64 = 96;

/// Rows per trace interval of a system of `chips` chips with `units` units
/// and `fifos` FIFOs each.
pub fn rows_per_interval(chips: u64, units_per_chip: u64, fifos_per_chip: u64) -> u64 {
    1 + chips * (units_per_chip + fifos_per_chip)
}

/// A writer that counts the bytes through it (the trace's and the
/// waveform's size limits read it).
pub(crate) struct Counting<W: Write> {
    pub(crate) inner: W,
    pub(crate) bytes: u64,
}

impl<W: Write> Write for Counting<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.bytes += n as u64;
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

pub struct TraceRecorder<W: Write> {
    interval: u64,
    /// [bytes] The trace may not grow past this (`sim.max_trace_mib`).
    limit_bytes: u64,
    last: Option<Vec<Row>>,
    last_cycle: u64,
    /// The cycle of the next row.
    next_row: u64,
    csv: csv::Writer<Counting<W>>,
    error: Option<std::io::Error>,
}

impl<W: Write> TraceRecorder<W> {
    pub fn new(interval: u64, limit_bytes: u64, out: W) -> Self {
        let mut csv = csv::Writer::from_writer(Counting {
            inner: out,
            bytes: 0,
        });
        let error = csv.write_record(COLUMNS).err().map(std::io::Error::other);
        TraceRecorder {
            interval,
            limit_bytes,
            last: None,
            last_cycle: 0,
            next_row: interval,
            csv,
            error,
        }
    }

    /// Called after cycles; writes rows at the end of each interval. Stops
    /// the run if the trace outgrew its limit (the estimate made before the
    /// run was too low) or could not be written.
    #[inline]
    pub fn observe(&mut self, system: &System) -> Result<(), Error> {
        // Called every cycle: between rows there is nothing to do.
        if system.cycle < self.next_row && self.error.is_none() {
            return Ok(());
        }
        // Rows fall on multiples of the interval; the run never jumps one.
        if system.cycle >= self.next_row {
            self.next_row += self.interval;
            self.write(system);
            if self.csv.get_ref().bytes > self.limit_bytes {
                return Err(Error::Config {
                    key: "sim.max_trace_mib".into(),
                    message: format!(
                        "trace.csv outgrew {} MiB at cycle {}; raise sim.trace_interval_cycles \
                         (now {}) or sim.max_trace_mib",
                        self.limit_bytes >> 20,
                        system.cycle,
                        self.interval
                    ),
                });
            }
        }
        match self.error.take() {
            Some(e) => Err(Error::Output {
                path: "trace.csv".into(),
                message: e.to_string(),
            }),
            None => Ok(()),
        }
    }

    /// The last, partial interval; then the writer, or the first write error.
    pub fn finish(mut self, system: &System) -> Result<W, std::io::Error> {
        if system.cycle != self.last_cycle {
            self.write(system);
        }
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        self.csv.flush()?;
        self.csv
            .into_inner()
            .map(|c| c.inner)
            .map_err(|e| e.into_error())
    }

    fn write(&mut self, system: &System) {
        let now = rows(system);
        let empty = || {
            now.iter()
                .map(|p| Row {
                    chip: p.chip,
                    ..Row::default()
                })
                .collect()
        };
        let last: Vec<Row> = self.last.take().unwrap_or_else(empty);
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
            if self.error.is_none()
                && let Err(e) = self.csv.write_record(&row)
            {
                self.error = Some(std::io::Error::other(e));
            }
        }
        self.last = Some(now);
        self.last_cycle = system.cycle;
    }
}
