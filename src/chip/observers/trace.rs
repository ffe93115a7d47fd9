//! The cycle trace: an observer of the system that, every
//! `sim.trace_interval_cycles`, writes one row per unit, cache, DRAM and
//! FIFO with what happened in the interval, straight to its writer (so a
//! long trace costs disk, not memory). Columns: `docs/trace-format.md`.

use std::io::Write;

use crate::chip::kernel::state::StateCounts;
use crate::chip::kernel::unit::{FifoView, Probe, Unit};
use crate::chip::system::System;
use crate::config::Config;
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

/// What a row fills besides its cycle, chip, component and kind.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Fills {
    /// A unit's five states (the host, the controller and the engines).
    States,
    /// A cache's states, hits and misses.
    Cache,
    /// The DRAM's states and the bytes it read and wrote.
    Dram,
    /// A FIFO of this many messages: occupancy, capacity, pushes, full cycles.
    Fifo(u64),
}

impl Fills {
    fn kind(self) -> &'static str {
        match self {
            Fills::States => "unit",
            Fills::Cache => "cache",
            Fills::Dram => "dram",
            Fills::Fifo(_) => "fifo",
        }
    }
}

/// `(component, what it fills)` of each row one chip of `config` writes
/// in an interval, in the wiring's order ([`crate::chip::system`]: the
/// units, the host's two links, the unit links, then each memory channel's
/// requests and responses). `tests/trace_estimate.rs` holds it to the rows
/// of real traces.
fn chip_rows(config: &Config) -> Vec<(&'static str, Fills)> {
    let depth = config.fifos.depth as u64;
    let l2 = config.memory.l2_kib > 0;
    let (r, g) = (&config.ray_caster, &config.gatherer);
    let ray_answers = depth.max(r.pipelines as u64 * r.rays_per_pipeline as u64);
    let gather_answers = depth.max(g.engines as u64 * g.gathers_per_engine as u64);
    let mut rows = vec![
        ("controller", Fills::States),
        ("ray_caster", Fills::States),
        ("photon_gatherer", Fills::States),
        ("ray_cache", Fills::Cache),
        ("photon_cache", Fills::Cache),
    ];
    if l2 {
        rows.push(("l2", Fills::Cache));
    }
    rows.push(("dram", Fills::Dram));
    rows.push((
        "tile_assignments",
        Fills::Fifo(config.fifos.tile_queue as u64),
    ));
    rows.push(("finished_tiles", Fills::Fifo(depth)));
    rows.extend(
        crate::chip::kernel::links::UNIT_LINKS
            .iter()
            .map(|l| (l.0, Fills::Fifo(depth))),
    );
    let mut channels = vec![
        ("ray_mem_requests", "ray_mem_responses", ray_answers),
        (
            "photon_mem_requests",
            "photon_mem_responses",
            gather_answers,
        ),
        ("tile_mem_requests", "tile_mem_responses", depth),
        ("ray_cache_misses", "ray_cache_fills", depth),
        ("photon_cache_misses", "photon_cache_fills", depth),
    ];
    if l2 {
        channels.push(("l2_misses", "l2_fills", depth));
    }
    for (requests, responses, answers) in channels {
        rows.push((requests, Fills::Fifo(depth)));
        rows.push((responses, Fills::Fifo(answers)));
    }
    rows
}

/// `(component, kind)` of each row one chip of `config` writes in an
/// interval, in order (what [`size_bound`] counts).
pub fn chip_components(config: &Config) -> Vec<(&'static str, &'static str)> {
    chip_rows(config)
        .into_iter()
        .map(|(name, fills)| (name, fills.kind()))
        .collect()
}

/// [digits] Of `n` in decimal.
fn digits(n: u64) -> u64 {
    n.checked_ilog10().map_or(1, |d| d as u64 + 1)
}

/// [digits] The most `parts` counts that add up to at most `sum` can
/// have in decimal: each count's digits cost it 10, 100, ... of the sum,
/// so the cheapest digits, level by level, go first.
fn digits_of_parts(sum: u64, parts: u64) -> u64 {
    let (mut left, mut total, mut from) = (sum, parts, 0u64);
    let mut to = 10u64;
    loop {
        let step = to - from;
        let raised = (left / step).min(parts);
        total += raised;
        if raised < parts {
            return total;
        }
        left -= step * parts;
        let Some(next) = to.checked_mul(10) else {
            return total;
        };
        (from, to) = (to, next);
    }
}

/// [bytes] The most the DRAM of `config` reads and writes together in
/// `interval` cycles. The fixed model grants the bus a request at a time,
/// each starting in the interval and taking its bytes' bus time at its
/// rounded rate, so one request more than the bus holds. DRAMsim3 counts
/// a request when it completes, a burst per channel per burst time (or a
/// posted write as soon as its queue took it), each at most a line.
fn dram_bytes(config: &Config, interval: u64) -> u64 {
    let m = &config.memory;
    let line = m.line_bytes as u64;
    match m.dram_model {
        crate::config::chip::DramModel::Fixed => {
            // As `crate::chip::memory::dram::Dram` rounds its bus time per byte.
            const FRACTION: f64 = 65536.0;
            let per_byte = (FRACTION / m.dram_bytes_per_cycle(config.chip.clock_ghz))
                .round()
                .max(1.0);
            ((interval as f64 * FRACTION / per_byte).ceil() as u64).saturating_add(line)
        }
        crate::config::chip::DramModel::Dramsim3 => {
            let part = m.dramsim3_part.spec();
            let channels = part.channels(m.dram_gbps).unwrap_or(1) as u64;
            let clocks = interval as f64 / (config.chip.clock_ghz * part.tck_ns);
            let bursts = (clocks / part.burst_clocks() as f64).ceil() as u64 + 1;
            (bursts.saturating_mul(channels) + interval.saturating_mul(m.dram_queue as u64))
                .saturating_mul(line.max(part.burst_bytes()))
        }
    }
}

/// [bytes] Of one row of `fills` at most, besides its cycle, chip,
/// component and kind, in an interval of `interval` cycles: every state
/// count is at most the interval and they add up to it; a cache takes at
/// most `memory.cache_ports` requests a cycle, each a hit or a miss; a
/// FIFO holds at most its capacity and takes at most that many pushes a
/// cycle.
fn field_bytes(config: &Config, fills: Fills, interval: u64) -> u64 {
    let states = digits_of_parts(interval, 5);
    match fills {
        Fills::States => states,
        Fills::Cache => {
            let ports = config.memory.cache_ports.max(1) as u64;
            states + digits_of_parts(interval.saturating_mul(ports), 2)
        }
        Fills::Dram => states + digits_of_parts(dram_bytes(config, interval), 2),
        Fills::Fifo(capacity) => {
            2 * digits(capacity) + digits(interval.saturating_mul(capacity)) + digits(interval)
        }
    }
}

/// [bytes] `trace.csv` of a timing run of `config` that lasts at most
/// `cycles` cycles, at most: the header, then at every multiple of
/// `sim.trace_interval_cycles` and at the end a row for the host and for
/// each component of each chip ([`chip_components`]), each as long as its
/// fields can be.
pub fn size_bound(config: &Config, cycles: u64) -> u64 {
    let interval = config.sim.trace_interval_cycles.max(1);
    let header: u64 = COLUMNS.iter().map(|c| c.len() as u64 + 1).sum();
    let separators = COLUMNS.len() as u64; // the commas and the newline
    let rows = chip_rows(config);
    let per_chip: u64 = rows
        .iter()
        .map(|&(name, fills)| {
            separators
                + name.len() as u64
                + fills.kind().len() as u64
                + field_bytes(config, fills, interval)
        })
        .sum();
    let host =
        separators + "host".len() as u64 + "unit".len() as u64 + digits_of_parts(interval, 5);
    let chips = config.chips as u64;
    let chip_digits: u64 = (0..chips).map(digits).sum();
    let per_interval =
        host as u128 + chips as u128 * per_chip as u128 + chip_digits as u128 * rows.len() as u128;
    // The cycle column: `k * interval` for every whole interval, then the
    // last cycle if it ends a partial one.
    let whole = cycles / interval;
    let mut cycle_digits = 0u128;
    let mut below = 1u64; // 10^(d-1)
    for _ in 0..20 {
        let short = ((below - 1) / interval).min(whole);
        cycle_digits += (whole - short) as u128;
        let Some(next) = below.checked_mul(10) else {
            break;
        };
        below = next;
    }
    let (groups, cycle_digits) = if cycles.is_multiple_of(interval) {
        (whole, cycle_digits)
    } else {
        (whole + 1, cycle_digits + digits(cycles) as u128)
    };
    let row_count = 1 + chips as u128 * rows.len() as u128;
    let total = header as u128 + groups as u128 * per_interval + cycle_digits * row_count;
    total.min(u64::MAX as u128) as u64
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
        // Called at every row and between them (tiles' returns, the
        // timeline's cycles): between rows there is nothing to do.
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::chip::testing::Bench;

    /// A run whose trace outgrows its limit anyway (the estimate made
    /// before the run is a bound, so this is the backstop) stops, naming
    /// the key.
    #[test]
    fn a_trace_past_its_limit_stops_the_run() {
        let bench = Bench::new(&["image.width=8", "image.height=8"]);
        let world = bench.world();
        let mut system = System::new(&world).expect("the fixed DRAM");
        let mut recorder = TraceRecorder::new(10, 4096, Vec::new());
        let err = system
            .run(10, false, |s| recorder.observe(s))
            .expect_err("outgrows 4 KiB");
        let text = err.to_string();
        assert!(
            text.contains("sim.max_trace_mib") && text.contains("trace.csv outgrew"),
            "{text}"
        );
    }

    /// The most digits counts that add up to a sum can have, against
    /// every split of small sums.
    #[test]
    fn digits_of_parts_is_the_most_any_split_has() {
        for sum in 0..=1200u64 {
            let mut most = 0;
            for a in 0..=sum {
                for b in 0..=sum - a {
                    let c = sum - a - b;
                    most = most.max(digits(a) + digits(b) + digits(c));
                }
            }
            assert_eq!(digits_of_parts(sum, 3), most, "{sum}");
        }
        assert_eq!(digits_of_parts(50, 5), 10);
        assert_eq!(digits_of_parts(10_000, 5), 20);
        assert_eq!(digits_of_parts(u64::MAX, 2), 39);
    }
}
