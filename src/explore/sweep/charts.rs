//! The summary's plots: frame time, DRAM bytes and busy fractions against each swept key.

use std::path::Path;

use super::grid::{Axis, SweepFile};
use super::points::{PointResult, metric, metric_keys};
use crate::error::Error;
use crate::explore::fields;
use crate::explore::plots::{self, Chart, Series};
use crate::output;

/// A plot of the summary: its file under `plots/` and what it shows.
pub(crate) struct PlotFile {
    pub(super) axis: String,
    pub(super) file: String,
    pub(super) caption: String,
}

/// The values of `axis` as x coordinates: numbers if they all are, else categories.
fn x_coordinates(axis: &Axis) -> (Vec<f64>, Option<Vec<String>>) {
    let numbers: Option<Vec<f64>> = axis.values.iter().map(|v| v.parse::<f64>().ok()).collect();
    match numbers {
        Some(xs) if xs.iter().all(|x| x.is_finite()) => (xs, None),
        _ => (
            (0..axis.values.len()).map(|i| i as f64).collect(),
            Some(axis.values.clone()),
        ),
    }
}

/// Frame time, DRAM bytes read and busy fractions against each swept key:
/// one line per combination of the other keys (busy: one per unit, the
/// other keys at their first value).
pub(super) fn write_plots(
    dir: &Path,
    file: &SweepFile,
    points: &[PointResult],
) -> Result<Vec<PlotFile>, Error> {
    let metrics = metric_keys(points);
    let busy_keys: Vec<&String> = metrics
        .iter()
        .filter(|k| k.starts_with("units.") && k.ends_with(".busy"))
        .collect();
    if !metrics.iter().any(|k| k == "frame_time_ms") {
        return Ok(Vec::new());
    }
    let plot_dir = dir.join("plots");
    output::create_dir(&plot_dir)?;
    let mut files = Vec::new();
    for (a, axis) in file.grid.iter().enumerate() {
        let (xs, categories) = x_coordinates(axis);
        let x_log = categories.is_none() && plots::wants_log(&xs);
        let x_of = |p: &PointResult| {
            let v = &p.assignments[a].1;
            axis.values.iter().position(|x| x == v).map(|i| xs[i])
        };
        let others = |p: &PointResult| -> Vec<(String, String)> {
            p.assignments
                .iter()
                .enumerate()
                .filter(|(i, _)| *i != a)
                .map(|(_, kv)| kv.clone())
                .collect()
        };
        let by_others = |key: &str, scale: f64| -> Vec<Series> {
            let mut series: Vec<(Vec<(String, String)>, Series)> = Vec::new();
            for p in points {
                let rest = others(p);
                let label = if rest.is_empty() {
                    "all points".to_string()
                } else {
                    rest.iter()
                        .map(|(k, v)| format!("{k}={v}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                };
                let index = match series.iter().position(|(r, _)| *r == rest) {
                    Some(i) => i,
                    None => {
                        series.push((
                            rest,
                            Series {
                                label,
                                points: Vec::new(),
                            },
                        ));
                        series.len() - 1
                    }
                };
                if let (Some(x), Some(y)) = (x_of(p), metric(p, key)) {
                    series[index].1.points.push((x, fields::as_f64(&y) * scale));
                }
            }
            series.into_iter().map(|(_, s)| s).collect()
        };
        let first_others = |p: &PointResult| {
            p.assignments.iter().enumerate().all(|(i, (k, v))| {
                i == a
                    || file
                        .grid
                        .iter()
                        .find(|g| &g.key == k)
                        .is_some_and(|g| &g.values[0] == v)
            })
        };
        let busy: Vec<Series> = busy_keys
            .iter()
            .map(|k| Series {
                label: k
                    .trim_start_matches("units.")
                    .trim_end_matches(".busy")
                    .to_string(),
                points: points
                    .iter()
                    .filter(|p| first_others(p))
                    .filter_map(|p| Some((x_of(p)?, fields::as_f64(&metric(p, k)?))))
                    .collect(),
            })
            .collect();
        let held = if file.grid.len() > 1 {
            ", the other keys at their first value"
        } else {
            ""
        };
        let charts = [
            (
                "frame_time_ms",
                "frame time [ms]",
                by_others("frame_time_ms", 1.0),
                String::new(),
            ),
            (
                "dram_bytes_read",
                "DRAM bytes read [MB]",
                by_others("dram.bytes_read", 1e-6),
                String::new(),
            ),
            ("busy", "busy fraction", busy, held.to_string()),
        ];
        for (name, y_label, series, note) in charts {
            let safe_key: String = axis
                .key
                .chars()
                .map(|c| {
                    if c.is_ascii_alphanumeric() || c == '.' || c == '_' {
                        c
                    } else {
                        '_'
                    }
                })
                .collect();
            let file_name = format!("{name}-vs-{safe_key}.svg");
            let title = format!("{y_label} against {}", axis.key);
            let svg = plots::line_chart(&Chart {
                title: &title,
                x_label: &axis.key,
                y_label,
                x_log,
                x_categories: categories.as_deref(),
                y_log: false,
                series: &series,
            })
            .map_err(|message| Error::Output {
                path: plot_dir.join(&file_name),
                message,
            })?;
            output::write_atomic(&plot_dir.join(&file_name), svg.as_bytes())?;
            files.push(PlotFile {
                axis: axis.key.clone(),
                file: format!("plots/{file_name}"),
                caption: format!("{title}{note}{}", if x_log { " (log axis)" } else { "" }),
            });
        }
    }
    Ok(files)
}
