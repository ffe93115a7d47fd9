//! SVG plots, drawn with plotters: line charts for sweeps, and the time
//! series of a run's `trace.csv` (unit states, FIFO occupancy, DRAM
//! bandwidth). The trace is read by column name and its components are
//! taken as they come, so new units, FIFOs or chips need no change here.
//! The SVG text depends only on the data, so a plot is deterministic.

use crate::chip::observers::trace::COLUMNS;
use std::ops::Range;

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// A line of a chart: `(x, y)` points in x order.
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
}

pub struct Chart<'a> {
    pub title: &'a str,
    pub x_label: &'a str,
    pub y_label: &'a str,
    /// Draw x on a log scale (every x must be above 0).
    pub x_log: bool,
    /// Name the x values `0, 1, ...` with these instead of numbers.
    pub x_categories: Option<&'a [String]>,
    /// Draw y on a log scale (every y must be above 0), labelled at powers of ten.
    pub y_log: bool,
    pub series: &'a [Series],
}

/// Whether values spread over about 1.5 orders of magnitude or more, so
/// that a linear axis would crowd the small ones together.
pub fn wants_log(values: &[f64]) -> bool {
    let min = values.iter().copied().fold(f64::INFINITY, f64::min);
    let max = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    min > 0.0 && max / min >= 10f64.powf(1.5)
}

/// A tick label: at most 4 significant digits, no trailing zeros.
fn tick(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return "0".into();
    }
    let magnitude = v.abs().log10().floor() as i32;
    if !(-3..6).contains(&magnitude) {
        return format!("{v:.2e}");
    }
    let decimals = (3 - magnitude).max(0) as usize;
    let s = format!("{v:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// `lo..hi` widened by a margin, and never empty.
fn padded(lo: f64, hi: f64, margin: f64) -> Range<f64> {
    if !lo.is_finite() || !hi.is_finite() {
        return 0.0..1.0;
    }
    let span = if hi > lo { hi - lo } else { lo.abs().max(1.0) };
    (lo - margin * span)..(hi + margin * span)
}

fn plot_error(e: impl std::fmt::Display) -> String {
    format!("cannot draw the plot: {e}")
}

/// Tableau's 20 colours, strong ones first, so that neighbouring lines differ.
const PALETTE: [RGBColor; 20] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
    RGBColor(174, 199, 232),
    RGBColor(255, 187, 120),
    RGBColor(152, 223, 138),
    RGBColor(255, 152, 150),
    RGBColor(197, 176, 213),
    RGBColor(196, 156, 148),
    RGBColor(247, 182, 210),
    RGBColor(199, 199, 199),
    RGBColor(219, 219, 141),
    RGBColor(158, 218, 229),
];

fn color(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

type Area<'b> = DrawingArea<SVGBackend<'b>, Shift>;
type Plot<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// A chart over `x` and `y` in `area`, under `caption`.
fn chart_on<'a, 'b>(
    area: &'a Area<'b>,
    caption: &str,
    caption_size: u32,
    x: Range<f64>,
    y: Range<f64>,
) -> Result<Plot<'a, 'b>, String> {
    ChartBuilder::on(area)
        .caption(caption, ("sans-serif", caption_size))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(x, y)
        .map_err(plot_error)
}

/// The grid and axes, with short tick labels; no x labels if `x_ticks` is false.
fn draw_mesh(plot: &mut Plot, x_desc: &str, y_desc: &str, x_ticks: bool) -> Result<(), String> {
    let format = |v: &f64| tick(*v);
    let mut mesh = plot.configure_mesh();
    mesh.x_desc(x_desc)
        .y_desc(y_desc)
        .x_label_formatter(&format)
        .y_label_formatter(&format);
    if !x_ticks {
        mesh.x_labels(0);
    }
    mesh.draw().map_err(plot_error)
}

/// A line with its legend entry.
fn draw_line(
    plot: &mut Plot,
    points: Vec<(f64, f64)>,
    label: String,
    color: RGBColor,
    width: u32,
) -> Result<(), String> {
    plot.draw_series(LineSeries::new(points, color.stroke_width(width)))
        .map_err(plot_error)?
        .label(label)
        .legend(move |(x, y)| {
            PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(width))
        });
    Ok(())
}

/// The legend, in the upper right corner.
fn draw_legend<'a, 'b: 'a>(plot: &mut Plot<'a, 'b>, font_size: u32) -> Result<(), String> {
    plot.configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .label_font(("sans-serif", font_size))
        .draw()
        .map_err(plot_error)
}

/// The last cycle of a set of trace components, for the x axis.
fn last_cycle(components: &[Component]) -> f64 {
    components
        .iter()
        .flat_map(|c| c.rows.last())
        .fold(1.0f64, |m, r| m.max(r.1))
}

/// One chart with a line and markers per series, and a legend if there is
/// more than one. A log or categorical x axis is labelled at the data's x
/// values (a sweep's grid), a linear one at round numbers.
pub fn line_chart(chart: &Chart) -> Result<String, String> {
    let to_x = |x: f64| if chart.x_log { x.log10() } else { x };
    let to_y = |y: f64| if chart.y_log { y.log10() } else { y };
    let all = || chart.series.iter().flat_map(|s| s.points.iter());
    let (x_lo, x_hi) = all().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
        (lo.min(to_x(p.0)), hi.max(to_x(p.0)))
    });
    let y_hi = all().fold(f64::NEG_INFINITY, |hi, p| hi.max(to_y(p.1)));
    let y_lo = all().fold(f64::INFINITY, |lo, p| lo.min(to_y(p.1)));
    let y_range = if chart.y_log {
        (y_lo.floor() - 0.05)..(y_hi.ceil() + 0.05)
    } else {
        padded(y_lo.min(0.0), y_hi, 0.08)
    };
    let (x_range, ticks): (Range<f64>, Option<Vec<(f64, String)>>) = match chart.x_categories {
        Some(c) => (
            -0.5..(c.len() as f64 - 0.5),
            Some(
                c.iter()
                    .enumerate()
                    .map(|(i, n)| (i as f64, n.clone()))
                    .collect(),
            ),
        ),
        None if chart.x_log => {
            let mut xs: Vec<f64> = all().map(|p| p.0).collect();
            xs.sort_by(f64::total_cmp);
            xs.dedup();
            (
                padded(x_lo, x_hi, 0.05),
                Some(xs.into_iter().map(|x| (x.log10(), tick(x))).collect()),
            )
        }
        None => (padded(x_lo, x_hi, 0.05), None),
    };
    let x_desc = if chart.x_log {
        format!("{} (log scale)", chart.x_label)
    } else {
        chart.x_label.to_string()
    };
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (800, 480)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let mut plot = chart_on(&root, chart.title, 20, x_range, y_range.clone())?;
        if chart.y_log {
            let format = |v: &f64| tick(10f64.powf(*v));
            let decades = (y_range.end - y_range.start).round() as usize + 1;
            let mut mesh = plot.configure_mesh();
            mesh.x_desc(x_desc.as_str())
                .y_desc(format!("{} (log scale)", chart.y_label))
                .y_labels(decades)
                .y_label_formatter(&format);
            if ticks.is_some() {
                mesh.x_labels(0);
            } else {
                mesh.x_label_formatter(&|v: &f64| tick(*v));
            }
            mesh.draw().map_err(plot_error)?;
        } else {
            draw_mesh(&mut plot, &x_desc, chart.y_label, ticks.is_none())?;
        }
        // Labels at the grid's own values: plotters' ticks would fall between them.
        for (x, label) in ticks.iter().flatten() {
            let grid = RGBColor(200, 200, 200);
            plot.draw_series(LineSeries::new(
                [(*x, y_range.start), (*x, y_range.end)],
                grid,
            ))
            .map_err(plot_error)?;
            let (px, py) = plot.backend_coord(&(*x, y_range.start));
            let style = TextStyle::from(("sans-serif", 12)).pos(Pos::new(HPos::Center, VPos::Top));
            root.draw(&Text::new(label.clone(), (px, py + 6), style))
                .map_err(plot_error)?;
        }
        for (i, s) in chart.series.iter().enumerate() {
            let c = color(i);
            let points: Vec<(f64, f64)> =
                s.points.iter().map(|&(x, y)| (to_x(x), to_y(y))).collect();
            draw_line(&mut plot, points.clone(), s.label.clone(), c, 2)?;
            plot.draw_series(points.iter().map(|&p| Circle::new(p, 3, c.filled())))
                .map_err(plot_error)?;
        }
        if chart.series.len() > 1 {
            draw_legend(&mut plot, 12)?;
        }
        root.present().map_err(plot_error)?;
    }
    Ok(svg)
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

/// `plots/latency.svg`: each latency distribution of the report (those
/// with samples) as a line over its p50, p90, p99 and max, on a log axis;
/// `None` when no distribution has a sample.
pub fn latency(
    latencies: &[crate::chip::kernel::latency::LatencyReport],
) -> Result<Option<String>, String> {
    let series: Vec<Series> = latencies
        .iter()
        .filter(|l| l.summary.count > 0)
        .map(|l| {
            let s = &l.summary;
            let chip = l.chip.map(|c| format!("chip {c} ")).unwrap_or_default();
            Series {
                label: format!("{chip}{} {}", l.name, l.of),
                points: [s.p50_cycles, s.p90_cycles, s.p99_cycles, s.max_cycles]
                    .iter()
                    .enumerate()
                    .map(|(i, &v)| (i as f64, v.max(1) as f64))
                    .collect(),
            }
        })
        .collect();
    if series.is_empty() {
        return Ok(None);
    }
    let categories: Vec<String> = ["p50", "p90", "p99", "max"].map(String::from).to_vec();
    line_chart(&Chart {
        title: "Latency percentiles",
        x_label: "percentile",
        y_label: "cycles",
        x_log: false,
        x_categories: Some(&categories),
        y_log: true,
        series: &series,
    })
    .map(Some)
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_short() {
        assert_eq!(tick(0.5), "0.5");
        assert_eq!(tick(128.0), "128");
        assert_eq!(tick(12.8), "12.8");
        assert_eq!(tick(1234567.0), "1.23e6");
        assert_eq!(tick(0.00012), "1.20e-4");
    }

    #[test]
    fn log_axes_from_one_and_a_half_orders_of_magnitude() {
        assert!(!wants_log(&[64.0, 128.0, 256.0, 1024.0]));
        assert!(wants_log(&[16.0, 64.0, 1024.0]));
        assert!(!wants_log(&[0.0, 1000.0]));
    }

    #[test]
    fn a_line_chart_is_svg_with_its_labels() {
        let series = [Series {
            label: "a".into(),
            points: vec![(16.0, 2.0), (1024.0, 1.0)],
        }];
        let svg = line_chart(&Chart {
            title: "frame time",
            x_label: "memory.photon_cache_kib",
            y_label: "ms",
            x_log: true,
            x_categories: None,
            y_log: false,
            series: &series,
        })
        .unwrap();
        assert!(
            svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"),
            "{svg}"
        );
        assert!(svg.contains("memory.photon_cache_kib (log scale)"));
    }
}
