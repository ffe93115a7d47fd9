//! The time series of a run's `trace.csv`: unit states, FIFO occupancy,
//! DRAM bandwidth.

use plotters::prelude::*;

use super::draw::{Area, chart_on, color, draw_legend, draw_line, draw_mesh, plot_error, tick};
use super::line::Series;
use crate::chip::observers::trace::COLUMNS;

/// The last cycle of a set of trace components, for the x axis.
fn last_cycle(components: &[Component]) -> f64 {
    components
        .iter()
        .flat_map(|c| c.rows.last())
        .fold(1.0f64, |m, r| m.max(r.1))
}

/// The unit states, bottom to top in the stacked plot, with their colours.
const STATES: [(&str, RGBColor); 5] = [
    ("busy", RGBColor(46, 139, 87)),
    ("mem_wait", RGBColor(220, 120, 30)),
    ("blocked", RGBColor(200, 50, 50)),
    ("starved", RGBColor(90, 120, 200)),
    ("idle", RGBColor(200, 200, 200)),
];

/// One component's rows of `trace.csv`: `(interval start, end, row)`.
struct Component {
    label: String,
    kind: String,
    chip: String,
    rows: Vec<(f64, f64, Row)>,
}

/// One row's numeric cells, by the trace's column order ([`COLUMNS`]);
/// NaN where a cell is empty. Compact, so a long trace plots in little memory.
type Row = [f32; COLUMNS.len()];

/// The components of a trace in the order the trace lists them.
fn read_trace(trace_csv: &str) -> Result<Vec<Component>, String> {
    let mut reader = csv::Reader::from_reader(trace_csv.as_bytes());
    let headers = reader
        .headers()
        .map_err(|e| format!("trace.csv: {e}"))?
        .clone();
    let column = |name: &str| {
        headers
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| format!("trace.csv has no `{name}` column"))
    };
    let (cycle, chip, component, kind) = (
        column("cycle")?,
        column("chip")?,
        column("component")?,
        column("kind")?,
    );
    let known: Vec<Option<usize>> = headers
        .iter()
        .map(|h| COLUMNS.iter().position(|c| *c == h))
        .collect();
    let mut components: Vec<Component> = Vec::new();
    for (line, record) in reader.records().enumerate() {
        let record = record.map_err(|e| format!("trace.csv line {}: {e}", line + 2))?;
        let end: f64 = record[cycle].parse().map_err(|_| {
            format!(
                "trace.csv line {}: cycle `{}` is not a number",
                line + 2,
                &record[cycle]
            )
        })?;
        let label = if record[chip].is_empty() {
            record[component].to_string()
        } else {
            format!("chip {} {}", &record[chip], &record[component])
        };
        let mut values: Row = [f32::NAN; COLUMNS.len()];
        for (column, v) in known.iter().zip(record.iter()) {
            if let (Some(i), Ok(x)) = (column, v.parse::<f64>()) {
                values[*i] = x as f32;
            }
        }
        let index = match components.iter().position(|c| c.label == label) {
            Some(i) => i,
            None => {
                components.push(Component {
                    label,
                    kind: record[kind].to_string(),
                    chip: record[chip].to_string(),
                    rows: Vec::new(),
                });
                components.len() - 1
            }
        };
        let c = &mut components[index];
        let start = c.rows.last().map_or(0.0, |r| r.1);
        c.rows.push((start, end, values));
    }
    Ok(components)
}

/// A grid of `n` panels, two columns wide.
fn panels<'a>(root: &Area<'a>, n: usize) -> Vec<Area<'a>> {
    let cols = if n > 1 { 2 } else { 1 };
    let rows = n.div_ceil(cols).max(1);
    root.split_evenly((rows, cols))
}

/// A value of a row, 0 if the cell is empty.
fn cell(row: &Row, column: &str) -> f64 {
    COLUMNS
        .iter()
        .position(|c| *c == column)
        .map(|i| row[i])
        .filter(|v| !v.is_nan())
        .map_or(0.0, f64::from)
}

/// Every unit's state fractions over time, stacked, one panel per unit.
pub fn unit_states(trace_csv: &str) -> Result<String, String> {
    let units: Vec<Component> = read_trace(trace_csv)?
        .into_iter()
        .filter(|c| c.kind == "unit" || c.kind == "dram")
        .collect();
    let end = last_cycle(&units);
    let rows = units.len().div_ceil(2).max(1) as u32;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1100, 60 + 230 * rows)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let root = root
            .titled(
                "Unit states over time (fraction of each interval; bottom to top: busy, mem_wait, blocked, starved, idle)",
                ("sans-serif", 18),
            )
            .map_err(plot_error)?;
        for (i, (unit, area)) in units.iter().zip(panels(&root, units.len())).enumerate() {
            let mut plot = chart_on(&area, &unit.label, 15, 0.0..end, 0.0..1.0)?;
            draw_mesh(&mut plot, "cycle", "", true)?;
            // Top layer first: each area covers from 0 to the sum of the states below it.
            for top in (0..STATES.len()).rev() {
                let mut points = Vec::with_capacity(2 * unit.rows.len());
                for (start, stop, row) in &unit.rows {
                    let total: f64 = STATES.iter().map(|(s, _)| cell(row, s)).sum();
                    let upto: f64 = STATES[..=top].iter().map(|(s, _)| cell(row, s)).sum();
                    let f = if total > 0.0 { upto / total } else { 0.0 };
                    points.push((*start, f));
                    points.push((*stop, f));
                }
                let (name, c) = STATES[top];
                plot.draw_series(AreaSeries::new(points, 0.0, c.filled()))
                    .map_err(plot_error)?
                    .label(name)
                    .legend(move |(x, y)| {
                        Rectangle::new([(x, y - 5), (x + 12, y + 5)], c.filled())
                    });
            }
            if i == 0 {
                draw_legend(&mut plot, 12)?;
            }
        }
        root.present().map_err(plot_error)?;
    }
    Ok(svg)
}

/// Each FIFO's occupancy (as a fraction of its capacity) at the end of
/// every interval, one panel per chip.
pub fn fifo_occupancy(trace_csv: &str) -> Result<String, String> {
    let fifos: Vec<Component> = read_trace(trace_csv)?
        .into_iter()
        .filter(|c| c.kind == "fifo")
        .collect();
    let mut chips: Vec<String> = Vec::new();
    for f in &fifos {
        if !chips.contains(&f.chip) {
            chips.push(f.chip.clone());
        }
    }
    let end = last_cycle(&fifos);
    let mut svg = String::new();
    {
        let height = 60 + 420 * chips.len().max(1) as u32;
        let root = SVGBackend::with_string(&mut svg, (1100, height)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let root = root
            .titled(
                "FIFO occupancy over time (fraction of capacity, at the end of each interval)",
                ("sans-serif", 18),
            )
            .map_err(plot_error)?;
        for (chip, area) in chips.iter().zip(root.split_evenly((chips.len().max(1), 1))) {
            let mut plot = chart_on(&area, &format!("chip {chip}"), 15, 0.0..end, 0.0..1.05)?;
            draw_mesh(&mut plot, "cycle", "occupancy / capacity", true)?;
            for (i, f) in fifos.iter().filter(|f| &f.chip == chip).enumerate() {
                let points = f
                    .rows
                    .iter()
                    .map(|(_, stop, row)| {
                        let capacity = cell(row, "capacity").max(1.0);
                        (*stop, cell(row, "occupancy") / capacity)
                    })
                    .collect();
                let name = f.label.rsplit(' ').next().unwrap_or(&f.label).to_string();
                draw_line(&mut plot, points, name, color(i), 2)?;
            }
            draw_legend(&mut plot, 11)?;
        }
        root.present().map_err(plot_error)?;
    }
    Ok(svg)
}

/// Each chip's DRAM bandwidth (bytes read and written per interval, at the
/// chip clock) over time, against the configured peak.
pub fn dram_bandwidth(trace_csv: &str, clock_ghz: f64, peak_gbps: f64) -> Result<String, String> {
    let drams: Vec<Component> = read_trace(trace_csv)?
        .into_iter()
        .filter(|c| c.kind == "dram")
        .collect();
    let end = last_cycle(&drams);
    let series: Vec<Series> = drams
        .iter()
        .map(|d| Series {
            label: d.label.clone(),
            points: d
                .rows
                .iter()
                .filter(|(start, stop, _)| stop > start)
                .map(|(start, stop, row)| {
                    let bytes = cell(row, "dram_read_bytes") + cell(row, "dram_write_bytes");
                    (*stop, bytes / (stop - start) * clock_ghz)
                })
                .collect(),
        })
        .collect();
    let y_hi = series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.1))
        .fold(peak_gbps, f64::max);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1000, 480)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let caption = "DRAM bandwidth over time (read + written, per chip)";
        let mut plot = chart_on(&root, caption, 18, 0.0..end, 0.0..y_hi * 1.08)?;
        draw_mesh(&mut plot, "cycle", "GB/s", true)?;
        for (i, s) in series.into_iter().enumerate() {
            draw_line(&mut plot, s.points, s.label, color(i), 2)?;
        }
        let peak = format!("peak per chip ({} GB/s)", tick(peak_gbps));
        draw_line(
            &mut plot,
            vec![(0.0, peak_gbps), (end, peak_gbps)],
            peak,
            BLACK,
            1,
        )?;
        draw_legend(&mut plot, 12)?;
        root.present().map_err(plot_error)?;
    }
    Ok(svg)
}

/// The plots of a timing run, as `(file name under plots/, title, SVG)`.
pub fn run_plots(
    trace_csv: &str,
    clock_ghz: f64,
    peak_gbps: f64,
) -> Result<Vec<(&'static str, &'static str, String)>, String> {
    Ok(vec![
        (
            "unit_states.svg",
            "Unit states over time",
            unit_states(trace_csv)?,
        ),
        (
            "fifo_occupancy.svg",
            "FIFO occupancy over time",
            fifo_occupancy(trace_csv)?,
        ),
        (
            "dram_bandwidth.svg",
            "DRAM bandwidth over time",
            dram_bandwidth(trace_csv, clock_ghz, peak_gbps)?,
        ),
    ])
}
