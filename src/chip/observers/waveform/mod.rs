//! A waveform of a window of the run, for GTKWave or Surfer: `pmsim run
//! --waveform` writes `trace.fst` (the `fst-writer` crate), `--waveform
//! vcd` writes `trace.vcd` (the `vcd` crate). Both hold the same signals
//! and the same changes.
//!
//! Signals, in scopes `pmsim.host` and `pmsim.chipN` (one per chip):
//! * per unit (its scope is its name): `state`, its state in the cycle
//!   (`busy`, `starved`, `blocked`, `mem_wait`, `idle`): a VCD string, and
//!   in FST 64 bits of ASCII (show it with the viewer's ASCII format);
//! * per compute unit: `busy_pipelines`, the pipelines (engines, the
//!   controller's datapath) that computed in the cycle;
//! * per cache: `hits` and `misses` (merged misses too), counted from cycle
//!   0 as in `trace.csv`, and `mshrs`, the line fills in flight;
//! * per DRAM: `read_bytes` and `write_bytes` from cycle 0, `gbps` (GB/s
//!   over the last [`BANDWIDTH_CYCLES`] cycles, updated at the end of each),
//!   and per port (its scope is the port's name) `requests` taken and not
//!   yet answered, `bytes_in_flight` (those requests' bytes, as they asked:
//!   a line for a cache's miss, the bytes left for a tile's last write) and
//!   `gbps`;
//! * per FIFO (scope `fifos`): its occupancy in messages;
//! * per chip: `tile`, the oldest tile handed to it and not yet back (by
//!   its index in hand-out order; `x` when none), and `tiles_open`.
//!
//! A value at time `t` is the component's at the end of the cycle that
//! starts at `t`, as `trace.csv`'s row at the next cycle has it. Time is in
//! picoseconds: cycle `c` starts at `round(c * 1000 / chip.clock_ghz)` ps,
//! each cycle rounded once, so cycles never share a time. Only the cycles
//! `sim.waveform_start_cycle ..` `+ sim.waveform_cycles` are written.
//!
//! The recorder is an observer of the system: it samples the units'
//! probes, the FIFOs and the host after each cycle in the window (and
//! after each run of skipped cycles, in which nothing changes) and writes
//! only the values that changed. Everything it reads is the unit's state
//! in its last cycle or a counter changed only by a tick, never a counter
//! the event kernel accounts lazily, so both kernels write the same bytes.

mod signals;
mod sink;

use std::collections::BTreeSet;

use crate::chip::kernel::state::UnitState;
use crate::chip::kernel::unit::{FifoView, Unit};
use crate::chip::system::System;
use crate::config::Config;
use crate::error::Error;
use signals::{Meter, Source, Value, layout};
use sink::Sink;
pub use sink::{WaveFormat, WaveOut};

/// A waveform to write: its format and its file.
pub struct WaveformOut<'a> {
    pub format: WaveFormat,
    pub out: &'a mut dyn WaveOut,
}

/// [cycles] The DRAM bandwidth signals average over this many cycles.
pub const BANDWIDTH_CYCLES: u64 = 100;

/// [changes/cycle] A generous mean of value changes per chip and cycle,
/// for the size estimate (measured over the default window at 32x32: 4.9
/// on `era2007`, 3.6 on `modern`, at 12.4 bytes each in VCD with the
/// timestamps, 2.4 in FST).
const CHANGES_PER_CHIP_CYCLE: u64 = 10;

/// [signals] Most signals a chip has (with an L2), for the estimate.
const SIGNALS_PER_CHIP: u64 = 64;

/// `(window cycles, bytes)`: a generous estimate of the waveform of a run
/// of `config` in `format` that lasts at most `cycles`.
pub fn estimate(config: &Config, format: WaveFormat, cycles: u64) -> (u64, u64) {
    let s = &config.sim;
    let window = s
        .waveform_cycles
        .min(cycles.saturating_sub(s.waveform_start_cycle));
    let chips = config.chips as u64;
    let changes = window
        .saturating_mul(chips)
        .saturating_mul(CHANGES_PER_CHIP_CYCLE)
        .saturating_add(chips * SIGNALS_PER_CHIP);
    (window, changes.saturating_mul(format.change_bytes()))
}

/// Refuse a waveform estimated larger than `sim.max_waveform_mib`, saying
/// which window would fit; the run's length is its trace estimate's
/// ([`crate::limits::trace_estimate`], on a scene of `scene`'s size).
pub fn check(
    config: &Config,
    format: WaveFormat,
    scene: crate::limits::SceneSize,
) -> Result<(), Error> {
    let cycles = crate::limits::trace_estimate(config, scene).cycles;
    let (window, bytes) = estimate(config, format, cycles);
    let limit = config.sim.max_waveform_mib as u64 * 1024 * 1024;
    if bytes > limit {
        let fits = (window as u128 * limit as u128 / bytes as u128).max(1);
        return Err(Error::Config {
            key: "sim.waveform_cycles".into(),
            message: format!(
                "a waveform of {window} cycles on {} chip(s) would make {} about {} MiB, more \
                 than sim.max_waveform_mib = {}; set sim.waveform_cycles to at most {fits} or \
                 raise sim.max_waveform_mib",
                config.chips,
                format.file_name(),
                bytes.div_ceil(1024 * 1024),
                config.sim.max_waveform_mib
            ),
        });
    }
    Ok(())
}

/// The waveform observer (see the module's documentation).
pub struct WaveformRecorder<'a> {
    sink: Option<Sink<'a>>,
    /// [bytes] The waveform may not grow past this (`sim.max_waveform_mib`).
    limit_bytes: u64,
    file: &'static str,
    start: u64,
    end: u64,
    /// [GHz]
    clock_ghz: f64,
    sources: Vec<Source>,
    /// The values last written (`None` before the first).
    values: Vec<Option<Value>>,
    meters: Vec<Meter>,
    /// Per meter: its current value [GB/s].
    gbps: Vec<f64>,
    /// The bandwidth buckets' counters are set from the window's start.
    baseline: bool,
    next_bucket: u64,
    /// The cycle of the last call.
    last: u64,
    /// The last time written [ps].
    last_ps: Option<u64>,
    /// Per chip: the tiles handed to it and not yet back.
    open: Vec<BTreeSet<usize>>,
    tiles_assigned: usize,
    tiles_finished: usize,
    error: Option<std::io::Error>,
}

impl<'a> WaveformRecorder<'a> {
    pub fn new(system: &System, target: WaveformOut<'a>) -> Result<Self, Error> {
        let config = system.world.config;
        let s = &config.sim;
        let (defs, sources, meters) = layout(system);
        let start = s.waveform_start_cycle;
        let clock_ghz = config.chip.clock_ghz;
        let file = target.format.file_name();
        let start_ps = ps(start, clock_ghz);
        let sink =
            Sink::new(target.format, target.out, &defs, start_ps).map_err(|e| Error::Output {
                path: file.into(),
                message: e.to_string(),
            })?;
        let n = sources.len();
        let m = meters.len();
        Ok(WaveformRecorder {
            sink: Some(sink),
            limit_bytes: s.max_waveform_mib as u64 * 1024 * 1024,
            file,
            start,
            end: start.saturating_add(s.waveform_cycles),
            clock_ghz,
            sources,
            values: vec![None; n],
            meters,
            gbps: vec![0.0; m],
            baseline: start == 0,
            next_bucket: start.saturating_add(BANDWIDTH_CYCLES),
            last: 0,
            last_ps: None,
            open: vec![BTreeSet::new(); system.chips.len()],
            tiles_assigned: 0,
            tiles_finished: 0,
            error: None,
        })
    }

    fn ps(&self, cycle: u64) -> u64 {
        ps(cycle, self.clock_ghz)
    }

    /// Called after every cycle the system ticked (and after skips).
    pub fn observe(&mut self, system: &System) -> Result<(), Error> {
        let (p, c) = (self.last, system.cycle);
        self.last = c;
        self.tiles(system);
        if p < self.start && self.start <= c {
            // The counters now are those at the window's start: nothing
            // moved in a run of skipped cycles.
            for i in 0..self.meters.len() {
                self.meters[i].at_bucket = self.meter_bytes(system, i);
            }
            self.baseline = true;
        }
        if c <= self.start || p >= self.end || self.error.is_some() {
            return self.result();
        }
        // The values now held in cycles `p .. c`.
        let from = p.max(self.start);
        let at = self.ps(from);
        self.sample(system, at);
        while self.next_bucket <= c && self.next_bucket < self.end {
            let b = self.next_bucket;
            for i in 0..self.meters.len() {
                let bytes = self.meter_bytes(system, i);
                let delta = bytes - self.meters[i].at_bucket;
                self.meters[i].at_bucket = bytes;
                // [bytes/cycle] x [cycles/ns] = GB/s.
                self.gbps[i] = delta as f64 / BANDWIDTH_CYCLES as f64 * self.clock_ghz;
            }
            let at = self.ps(b);
            self.sample(system, at);
            self.next_bucket += BANDWIDTH_CYCLES;
        }
        if self.written() > self.limit_bytes {
            return Err(Error::Config {
                key: "sim.max_waveform_mib".into(),
                message: format!(
                    "{} outgrew {} MiB at cycle {}; shorten sim.waveform_cycles (now {}) or \
                     raise sim.max_waveform_mib",
                    self.file,
                    self.limit_bytes >> 20,
                    c,
                    self.end - self.start
                ),
            });
        }
        self.result()
    }

    fn written(&mut self) -> u64 {
        self.sink.as_mut().map_or(0, Sink::bytes)
    }

    fn result(&mut self) -> Result<(), Error> {
        match self.error.take() {
            Some(e) => Err(Error::Output {
                path: self.file.into(),
                message: e.to_string(),
            }),
            None => Ok(()),
        }
    }

    /// The tiles handed out and returned since the last call.
    fn tiles(&mut self, system: &System) {
        let host = &system.host;
        while self.tiles_assigned < host.stats.tiles_assigned as usize {
            if let Some(chip) = host.tile_chip[self.tiles_assigned] {
                self.open[chip as usize].insert(self.tiles_assigned);
            }
            self.tiles_assigned += 1;
        }
        while self.tiles_finished < host.finished_order.len() {
            let tile = host.finished_order[self.tiles_finished] as usize;
            if let Some(chip) = host.tile_chip[tile] {
                self.open[chip as usize].remove(&tile);
            }
            self.tiles_finished += 1;
        }
    }

    /// [bytes] What meter `i`'s DRAM (or port) has moved so far.
    fn meter_bytes(&self, system: &System, i: usize) -> u64 {
        let m = self.meters[i];
        let Some((d, _)) = system.chips[m.chip].units[m.unit].probe().dram else {
            return 0;
        };
        match m.port {
            None => d.bytes_read + d.bytes_written,
            Some(p) => d.bytes_by_port_kind[p].iter().sum(),
        }
    }

    /// Every signal's value now; those that changed are written at `at` ps.
    fn sample(&mut self, system: &System, at: u64) {
        let probes: Vec<Vec<crate::chip::kernel::unit::Probe>> = system
            .chips
            .iter()
            .map(|chip| chip.units.iter().map(|u| u.probe()).collect())
            .collect();
        let fifo = |c: usize, k: usize| -> u64 {
            system
                .fifo_views(c)
                .nth(k)
                .map_or(0, |f| f.occupancy() as u64)
        };
        let state = |u: UnitState| Value::Str(u.name());
        let mut changes = Vec::new();
        for (i, source) in self.sources.iter().enumerate() {
            let v = match *source {
                Source::HostState => state(system.host.states().last),
                Source::Tile(c) => self.open[c]
                    .first()
                    .map_or(Value::X, |&t| Value::Int(t as u64)),
                Source::TilesOpen(c) => Value::Int(self.open[c].len() as u64),
                Source::State(c, j) => state(system.chips[c].units[j].states().last),
                Source::BusyPipelines(c, j) => Value::Int(probes[c][j].busy_pipelines.unwrap_or(0)),
                Source::Hits(c, j) => Value::Int(probes[c][j].cache.map_or(0, |s| s.0.hits)),
                Source::Misses(c, j) => Value::Int(
                    probes[c][j]
                        .cache
                        .map_or(0, |s| s.0.misses + s.0.merged_misses),
                ),
                // Every fill-starting miss holds an MSHR until its fill.
                Source::Mshrs(c, j) => {
                    Value::Int(probes[c][j].cache.map_or(0, |s| s.0.misses - s.0.fills))
                }
                Source::ReadBytes(c, j) => {
                    Value::Int(probes[c][j].dram.as_ref().map_or(0, |d| d.0.bytes_read))
                }
                Source::WriteBytes(c, j) => {
                    Value::Int(probes[c][j].dram.as_ref().map_or(0, |d| d.0.bytes_written))
                }
                Source::Gbps(m) => Value::Real(self.gbps[m]),
                Source::Requests(c, j, p) => Value::Int(port_requests(system, &probes, c, j, p)),
                Source::BytesInFlight(c, j, p) => Value::Int(
                    probes[c][j]
                        .dram
                        .as_ref()
                        .map_or(0, |d| d.0.bytes_in_flight_by_port[p]),
                ),
                Source::Fifo(c, k) => Value::Int(fifo(c, k)),
            };
            if self.values[i] != Some(v) {
                self.values[i] = Some(v);
                changes.push((i, v));
            }
        }
        if changes.is_empty() {
            return;
        }
        let Some(sink) = self.sink.as_mut() else {
            return;
        };
        let mut write = || -> std::io::Result<()> {
            if self.last_ps.is_none_or(|t| at > t) {
                sink.time(at)?;
                self.last_ps = Some(at);
            }
            for &(i, v) in &changes {
                sink.change(i, v)?;
            }
            Ok(())
        };
        if let Err(e) = write() {
            self.error = Some(e);
        }
    }

    /// Close the file at the end of the window or the run.
    pub fn finish(mut self, system: &System) -> Result<(), std::io::Error> {
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        let end = self.ps(system.cycle.min(self.end).max(self.start));
        let end = self.last_ps.map_or(end, |t| end.max(t));
        match self.sink.take() {
            Some(sink) => sink.finish(end),
            None => Ok(()),
        }
    }
}

/// [ps] The start of `cycle`.
fn ps(cycle: u64, clock_ghz: f64) -> u64 {
    (cycle as f64 * 1000.0 / clock_ghz).round() as u64
}

/// Requests DRAM port `p` of unit `j` of chip `c` has taken and not yet
/// answered: its channel's requests popped minus its answers pushed.
fn port_requests(
    system: &System,
    probes: &[Vec<crate::chip::kernel::unit::Probe>],
    c: usize,
    j: usize,
    p: usize,
) -> u64 {
    let Some((_, ports)) = &probes[c][j].dram else {
        return 0;
    };
    let channel = ports[p].channel;
    let links = &system.links.chips[c];
    let end = system.cycle;
    let taken = links.mem_requests[channel].fifo_stats(end).pops;
    let answered = links.mem_responses[channel].fifo_stats(end).pushes;
    taken.saturating_sub(answered)
}
