//! An experiment's `results.md` and its plot, from its finished runs.

use std::fmt::Write;
use std::path::Path;

use super::equal_noise::equal_noise_table;
use super::metrics::{Row, cell, number, value};
use super::spec::{REFERENCE, Spec};
use crate::error::Error;
use crate::explore::plots::{self, Chart, Series};
use crate::output;
use crate::table::Table;

/// `results.md` (returned) and `NAME.svg` (written into `out`); `command`
/// is the command line that ran the experiment.
pub(super) fn write_results(
    spec: &Spec,
    rows: &[Row],
    command: &str,
    out: &Path,
) -> Result<String, Error> {
    let reference = out.join(REFERENCE);
    let mut md = String::new();
    let _ = writeln!(md, "# Experiment `{}`\n\n{}\n", spec.name, spec.question);
    let _ = writeln!(
        md,
        "Command: `{command}` ({} mode{}, scene `{}`, settings {}).\n",
        spec.mode,
        spec.preset
            .as_ref()
            .map(|p| format!(", preset `{p}`"))
            .unwrap_or_default(),
        spec.scene,
        spec.sets
            .iter()
            .map(|s| format!("`{s}`"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    // The size each run actually rendered (after `--set`), from its report.
    let mut sizes: Vec<String> = Vec::new();
    for row in rows {
        let size = format!(
            "{}x{}",
            number(&row.report, &["image", "width"]),
            number(&row.report, &["image", "height"])
        );
        if !sizes.contains(&size) {
            sizes.push(size);
        }
    }
    // Not the wall time: the table is the same whatever the jobs (tested).
    let _ = writeln!(md, "Image size run: {}.\n", sizes.join(", "));
    if let Some(sets) = &spec.reference {
        let _ = writeln!(
            md,
            "Noise is measured against the run `{REFERENCE}/` ({}; functional mode, \
             the same image).\n",
            sets.iter()
                .map(|s| format!("`{s}`"))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let series_key = spec.series.as_ref().map(|a| a.key.as_str());
    let mut table = Table::new(
        std::iter::once(spec.x.key.to_string())
            .chain(series_key.map(str::to_string))
            .chain(spec.columns.iter().map(|m| m.label().to_string())),
    );
    let mut lines: Vec<Series> = Vec::new();
    let mut categories: Vec<String> = Vec::new();
    for row in rows {
        let first = rows
            .iter()
            .find(|r| r.series == row.series)
            .expect("its own series");
        let mut cells = vec![row.x.clone()];
        cells.extend(row.series.clone());
        for m in &spec.columns {
            cells.push(cell(*m, value(*m, row, first, &reference)?));
        }
        table.row(cells);
        let x = match row.x.parse::<f64>() {
            Ok(v) if !matches!(row.x.as_str(), "true" | "false") => v,
            _ => {
                if !categories.contains(&row.x) {
                    categories.push(row.x.clone());
                }
                categories.iter().position(|c| *c == row.x).expect("added") as f64
            }
        };
        let label = row.series.clone().unwrap_or_else(|| spec.y.label().into());
        let y = value(spec.y, row, first, &reference)?;
        match lines.iter_mut().find(|s| s.label == label) {
            Some(s) => s.points.push((x, y)),
            None => lines.push(Series {
                label,
                points: vec![(x, y)],
            }),
        }
    }
    md += &table.markdown();
    if let Some(baseline) = &spec.equal_noise {
        md.push_str(&equal_noise_table(spec, baseline, rows, &reference)?);
    }
    let title = format!("{}: {}", spec.name, spec.y.label());
    let svg = plots::line_chart(&Chart {
        title: &title,
        x_label: &spec.x.key,
        y_label: spec.y.label(),
        x_log: spec.x_log,
        x_categories: (!categories.is_empty()).then_some(categories.as_slice()),
        y_log: spec.y_log && lines.iter().all(|s| s.points.iter().all(|p| p.1 > 0.0)),
        series: &lines,
    })
    .map_err(|message| Error::Output {
        path: out.join(format!("{}.svg", spec.name)),
        message,
    })?;
    output::write_atomic(&out.join(format!("{}.svg", spec.name)), svg.as_bytes())?;
    let _ = writeln!(md, "\n![{}]({}.svg)", spec.name, spec.name);
    Ok(md)
}
