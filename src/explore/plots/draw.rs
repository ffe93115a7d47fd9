//! What every plot draws with: tick labels, margins, the palette, a chart
//! in an area, its mesh, lines and legend.

use std::ops::Range;

use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

/// A tick label: at most 4 significant digits, no trailing zeros.
pub(super) fn tick(v: f64) -> String {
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
pub(super) fn padded(lo: f64, hi: f64, margin: f64) -> Range<f64> {
    if !lo.is_finite() || !hi.is_finite() {
        return 0.0..1.0;
    }
    let span = if hi > lo { hi - lo } else { lo.abs().max(1.0) };
    (lo - margin * span)..(hi + margin * span)
}

pub(super) fn plot_error(e: impl std::fmt::Display) -> String {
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

pub(super) fn color(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

pub(super) type Area<'b> = DrawingArea<SVGBackend<'b>, Shift>;
pub(super) type Plot<'a, 'b> =
    ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// A chart over `x` and `y` in `area`, under `caption`.
pub(super) fn chart_on<'a, 'b>(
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
pub(super) fn draw_mesh(
    plot: &mut Plot,
    x_desc: &str,
    y_desc: &str,
    x_ticks: bool,
) -> Result<(), String> {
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
pub(super) fn draw_line(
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
pub(super) fn draw_legend<'a, 'b: 'a>(
    plot: &mut Plot<'a, 'b>,
    font_size: u32,
) -> Result<(), String> {
    plot.configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .label_font(("sans-serif", font_size))
        .draw()
        .map_err(plot_error)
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
}
