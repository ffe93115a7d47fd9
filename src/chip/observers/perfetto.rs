//! A timeline of a window of the run in the Chrome trace-event format
//! (JSON), which ui.perfetto.dev and chrome://tracing open.
//!
//! Written by `pmsim run --perfetto` to `trace.perfetto.json`:
//! * a process per chip (and one for the host), a track per unit with its
//!   states (`busy`, `starved`, `blocked`, `mem_wait`, `idle`) as slices;
//! * counter tracks of each FIFO's occupancy (sampled every
//!   `sim.perfetto_sample_cycles`, written when it changed) and of each
//!   chip's DRAM bandwidth (GB/s, averaged over the same interval);
//! * one async span per tile, on its chip, from assignment to its arrival
//!   at the host (closed at the end of the window if it is still open);
//! * flow arrows following every request of one pixel
//!   (`sim.perfetto_flow_x`, `sim.perfetto_flow_y`): from the controller that sends it, through
//!   the ray caster and the photon gatherer that start it, back to the
//!   controller that takes the answer.
//!
//! Only cycles `sim.perfetto_start_cycle ..` `+ sim.perfetto_cycles` are
//! recorded, and at most `sim.perfetto_max_events` events, so the file stays
//! small enough to open (about 100 bytes an event). Timestamps are in
//! microseconds of simulated time at `chip.clock_ghz`, as the format wants,
//! but always a whole number of nanoseconds (three decimals): Perfetto keeps
//! time in integer nanoseconds, and a slice's start and end come from the
//! one rounding of each cycle to its nanosecond ([`PerfettoRecorder::ns`]),
//! so the slices of a track abut and never overlap, whatever the clock. A
//! state shorter than a nanosecond after that rounding (one cycle above
//! 1 GHz, at most) is not drawn.

use std::io::Write;

use crate::chip::kernel::flow::FlowPhase;
use crate::chip::kernel::state::UnitState;
use crate::chip::system::System;
use crate::error::Error;

/// [ns] A time written as the trace format's microseconds with three
/// decimals, from integer nanoseconds, so no float rounding can move it.
struct Micros(u64);

impl std::fmt::Display for Micros {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}.{:03}", self.0 / 1000, self.0 % 1000)
    }
}

pub struct PerfettoRecorder<W: Write> {
    out: W,
    start: u64,
    end: u64,
    max_events: u64,
    events: u64,
    sample_cycles: u64,
    /// [GHz] Cycles per nanosecond.
    clock_ghz: f64,
    /// Per unit (in [`System::units`] order): its chip and thread id.
    tracks: Vec<(Option<u32>, usize)>,
    /// Per unit (in [`System::units`] order): its state and since when.
    states: Vec<(UnitState, u64)>,
    /// Per chip, per FIFO: the occupancy last written.
    fifos: Vec<Vec<Option<u64>>>,
    /// Per chip: DRAM bytes at the last sample.
    dram_bytes: Vec<u64>,
    next_sample: u64,
    tiles_assigned: u64,
    tiles_finished: usize,
    /// Tiles whose span began and has not ended.
    open_tiles: Vec<usize>,
    /// Per unit: the flow marks already written.
    flows_seen: Vec<usize>,
    error: Option<std::io::Error>,
    truncated: bool,
    /// The states were taken at the first recorded cycle.
    started: bool,
}

/// Each unit's track, in [`System::units`] order: its chip and its index
/// among the units of that chip (the thread id).
fn tracks(system: &System) -> Vec<(Option<u32>, usize)> {
    let mut tracks: Vec<(Option<u32>, usize)> = Vec::new();
    for (chip, _) in system.units() {
        let tid = match tracks.last() {
            Some(&(last, tid)) if last == chip => tid + 1,
            _ => 0,
        };
        tracks.push((chip, tid));
    }
    tracks
}

/// The process id of a chip's tracks (the host is 0).
fn pid(chip: Option<u32>) -> u64 {
    chip.map_or(0, |c| c as u64 + 1)
}

impl<W: Write> PerfettoRecorder<W> {
    pub fn new(system: &System, mut out: W) -> Self {
        let config = system.world.config;
        let s = &config.sim;
        let mut error = out
            .write_all(b"{\"displayTimeUnit\":\"ns\",\"traceEvents\":[\n")
            .err();
        let mut first = true;
        let mut meta = |line: String| {
            if error.is_none() {
                let sep = if first { "" } else { ",\n" };
                first = false;
                error = out.write_all(format!("{sep}{line}").as_bytes()).err();
            }
        };
        meta(r#"{"name":"process_name","ph":"M","pid":0,"args":{"name":"host"}}"#.into());
        for chip in &system.chips {
            meta(format!(
                r#"{{"name":"process_name","ph":"M","pid":{},"args":{{"name":"chip {}"}}}}"#,
                pid(Some(chip.index)),
                chip.index
            ));
        }
        let tracks = tracks(system);
        for (&(chip, tid), (_, u)) in tracks.iter().zip(system.units()) {
            meta(format!(
                r#"{{"name":"thread_name","ph":"M","pid":{},"tid":{tid},"args":{{"name":"{}"}}}}"#,
                pid(chip),
                u.name()
            ));
        }
        let fifos = (0..system.chips.len())
            .map(|c| vec![None; system.fifo_views(c).count()])
            .collect();
        let units = tracks.len();
        PerfettoRecorder {
            tracks,
            out,
            start: s.perfetto_start_cycle,
            end: s.perfetto_start_cycle.saturating_add(s.perfetto_cycles),
            max_events: s.perfetto_max_events,
            events: 0,
            sample_cycles: s.perfetto_sample_cycles,
            clock_ghz: config.chip.clock_ghz,
            states: vec![(UnitState::Idle, s.perfetto_start_cycle); units],
            fifos,
            dram_bytes: vec![0; system.chips.len()],
            next_sample: s.perfetto_start_cycle,
            tiles_assigned: 0,
            tiles_finished: 0,
            open_tiles: Vec::new(),
            flows_seen: vec![0; units],
            error,
            truncated: false,
            started: false,
        }
    }

    /// [ns] The start of `cycle`, rounded to the nearest nanosecond: the
    /// one time grid of every event, so equal cycles give equal times.
    fn ns(&self, cycle: u64) -> u64 {
        (cycle as f64 / self.clock_ghz).round() as u64
    }

    /// The start of `cycle` as the format's microseconds.
    fn ts(&self, cycle: u64) -> Micros {
        Micros(self.ns(cycle))
    }

    fn event(&mut self, json: String) {
        if self.error.is_some() {
            return;
        }
        if self.events >= self.max_events {
            self.truncated = true;
            return;
        }
        self.events += 1;
        self.error = self.out.write_all(format!(",\n{json}").as_bytes()).err();
    }

    /// A unit's state slice `[from, to)`, clipped to the window.
    fn slice(&mut self, chip: Option<u32>, tid: usize, state: UnitState, from: u64, to: u64) {
        let (from, to) = (from.max(self.start), to.min(self.end));
        // Both ends on the nanosecond grid: this slice ends exactly where
        // the track's next one starts.
        let (start_ns, end_ns) = (self.ns(from), self.ns(to));
        if end_ns > start_ns {
            let json = format!(
                r#"{{"name":"{}","ph":"X","ts":{},"dur":{},"pid":{},"tid":{tid}}}"#,
                state.name(),
                Micros(start_ns),
                Micros(end_ns - start_ns),
                pid(chip)
            );
            self.event(json);
        }
    }

    /// Called after every cycle the system ticked (and after skips): the
    /// states of `system.cycle - 1` hold until something changes.
    pub fn observe(&mut self, system: &System) -> Result<(), Error> {
        let now = system.cycle;
        if now > self.start && now - 1 < self.end {
            self.record(system, now);
        }
        match self.error.take() {
            Some(e) => Err(Error::Output {
                path: "trace.perfetto.json".into(),
                message: e.to_string(),
            }),
            None => Ok(()),
        }
    }

    fn record(&mut self, system: &System, now: u64) {
        if !self.started {
            // Skipped cycles repeat the last ticked one, so the states seen
            // now have held since the window opened.
            self.started = true;
            for (slot, (_, u)) in self.states.iter_mut().zip(system.units()) {
                *slot = (u.states().last, self.start);
            }
        }
        // The state of the cycle just ticked (`now - 1`).
        let states: Vec<UnitState> = system.units().map(|(_, u)| u.states().last).collect();
        for (i, state) in states.into_iter().enumerate() {
            let (chip, tid) = self.tracks[i];
            let (was, since) = self.states[i];
            if state != was {
                self.slice(chip, tid, was, since, now - 1);
                self.states[i] = (state, now - 1);
            }
        }
        self.flows(system);
        if now < self.next_sample {
            self.tiles(system, now);
            return;
        }
        for c in 0..system.chips.len() {
            let occupancy: Vec<(&'static str, u64)> = system
                .fifo_views(c)
                .map(|f| (f.name(), f.occupancy() as u64))
                .collect();
            for (k, (name, n)) in occupancy.into_iter().enumerate() {
                if self.fifos[c][k] != Some(n) {
                    self.fifos[c][k] = Some(n);
                    let json = format!(
                        r#"{{"name":"{name}","ph":"C","ts":{},"pid":{},"args":{{"messages":{n}}}}}"#,
                        self.ts(now),
                        pid(Some(c as u32))
                    );
                    self.event(json);
                }
            }
        }
        {
            let elapsed = (now - self.next_sample + self.sample_cycles) as f64;
            self.next_sample = now + self.sample_cycles;
            for (c, chip) in system.chips.iter().enumerate() {
                let bytes: u64 = chip
                    .units
                    .iter()
                    .filter_map(|u| u.probe().dram)
                    .map(|(d, _)| d.bytes_read + d.bytes_written)
                    .sum();
                let delta = bytes - self.dram_bytes[c];
                self.dram_bytes[c] = bytes;
                let gbps = delta as f64 / (elapsed / self.clock_ghz);
                let json = format!(
                    r#"{{"name":"dram GB/s","ph":"C","ts":{},"pid":{},"args":{{"GB/s":{gbps:.3}}}}}"#,
                    self.ts(now),
                    pid(Some(c as u32))
                );
                self.event(json);
            }
        }
        self.tiles(system, now);
    }

    /// Flow arrows of the followed pixel's requests: new marks of every unit
    /// inside the window, bound to the state slice they fall in.
    fn flows(&mut self, system: &System) {
        let mut events = Vec::new();
        for (i, (_, u)) in system.units().enumerate() {
            let (chip, tid) = self.tracks[i];
            let marks = u.flow_marks();
            for m in &marks[self.flows_seen[i]..] {
                if m.cycle < self.start || m.cycle >= self.end {
                    continue;
                }
                let ph = match m.phase {
                    FlowPhase::Start => "s",
                    FlowPhase::Step => "t",
                    FlowPhase::End => "f",
                };
                let id = (chip.unwrap_or(0) as u64) << 40 | m.id;
                events.push(format!(
                    r#"{{"name":"{}","cat":"flow","ph":"{ph}","bp":"e","id":{id},"ts":{},"pid":{},"tid":{tid}}}"#,
                    m.what,
                    self.ts(m.cycle),
                    pid(chip)
                ));
            }
            self.flows_seen[i] = marks.len();
        }
        for e in events {
            self.event(e);
        }
    }

    /// Tile spans that began or ended in the cycle just ticked.
    fn tiles(&mut self, system: &System, now: u64) {
        let host = &system.host;
        while self.tiles_assigned < host.stats.tiles_assigned {
            let tile = self.tiles_assigned as usize;
            let chip = host.tile_chip[tile];
            let json = format!(
                r#"{{"name":"tile {tile}","cat":"tile","ph":"b","id":{tile},"ts":{},"pid":{}}}"#,
                self.ts(now - 1),
                pid(chip)
            );
            self.event(json);
            self.open_tiles.push(tile);
            self.tiles_assigned += 1;
        }
        while self.tiles_finished < host.finished_order.len() {
            let tile = host.finished_order[self.tiles_finished] as usize;
            let json = format!(
                r#"{{"name":"tile {tile}","cat":"tile","ph":"e","id":{tile},"ts":{},"pid":{}}}"#,
                self.ts(now - 1),
                pid(host.tile_chip[tile])
            );
            self.event(json);
            self.open_tiles.retain(|&t| t != tile);
            self.tiles_finished += 1;
        }
    }

    /// Close the open slices and the JSON; returns the writer.
    pub fn finish(mut self, system: &System) -> Result<W, std::io::Error> {
        let now = system.cycle;
        for i in 0..self.tracks.len() {
            let (chip, tid) = self.tracks[i];
            let (state, since) = self.states[i];
            self.slice(chip, tid, state, since, now);
        }
        let close = self.ts(now.min(self.end));
        for tile in std::mem::take(&mut self.open_tiles) {
            let json = format!(
                r#"{{"name":"tile {tile}","cat":"tile","ph":"e","id":{tile},"ts":{close},"pid":{}}}"#,
                pid(system.host.tile_chip[tile])
            );
            self.event(json);
        }
        if let Some(e) = self.error.take() {
            return Err(e);
        }
        let note = if self.truncated {
            format!(
                r#",
{{"name":"truncated after {} events (sim.perfetto_max_events)","ph":"i","s":"g","ts":{},"pid":0,"tid":0}}"#,
                self.max_events,
                self.ts(now.min(self.end))
            )
        } else {
            String::new()
        };
        self.out.write_all(format!("{note}\n]}}\n").as_bytes())?;
        self.out.flush()?;
        Ok(self.out)
    }
}
