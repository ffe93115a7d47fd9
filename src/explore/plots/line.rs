//! Line charts: a sweep's or an experiment's series, and a run's latency percentiles.

use std::ops::Range;

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::draw::{chart_on, color, draw_legend, draw_line, draw_mesh, padded, plot_error, tick};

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

/// `plots/latency.svg`: each latency distribution of the report (those
/// with samples) as a line over its p50, p90, p99 and max, on a log axis;
/// `None` when no distribution has a sample.
pub fn latency(
    latencies: &[crate::chip::observers::distributions::LatencyReport],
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

#[cfg(test)]
mod tests {
    use super::*;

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
