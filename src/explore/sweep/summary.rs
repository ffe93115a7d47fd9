//! `sweep.csv` and `summary.md`, from the points' folders.

use std::fmt::Write;
use std::path::{Path, PathBuf};

use serde_json::Value;

use super::charts::PlotFile;
use super::points::{PointResult, metric, metric_keys};
use crate::error::Error;
use crate::explore::fields;
use crate::output;
use crate::table::Table;

/// What the tables of a set of points say beyond the points.
pub(crate) struct TablePage {
    /// The point's folder as a column of the summary's table (collected
    /// runs; a sweep's points are named by their values already).
    pub name_column: bool,
    /// The configuration keys that set the points apart: the first columns.
    pub keys: Vec<String>,
    /// The summary's title.
    pub heading: String,
    /// What the points share, after their count.
    pub about: String,
    /// The command that writes the tables again.
    pub rebuild: String,
}

/// What a collected sweep found.
pub struct CollectSummary {
    pub points: Vec<PointResult>,
    pub best: Option<(String, f64)>,
}

impl CollectSummary {
    /// The points and the fastest of those that are `ok`.
    pub(crate) fn new(points: Vec<PointResult>) -> Self {
        let best = points
            .iter()
            .filter(|p| p.status == "ok")
            .filter_map(|p| {
                let ms = metric(p, "frame_time_ms")?;
                Some((p.name.clone(), fields::as_f64(&ms)))
            })
            .min_by(|a, b| a.1.total_cmp(&b.1));
        CollectSummary { points, best }
    }

    /// Write `sweep.csv` and `summary.md` into `dir`.
    pub(crate) fn write_tables(
        &self,
        dir: &Path,
        page: &TablePage,
        plots: &[PlotFile],
    ) -> Result<(), Error> {
        let metrics = metric_keys(&self.points);
        output::write_atomic(
            &dir.join("sweep.csv"),
            &sweep_csv(&page.keys, &self.points, &metrics)?,
        )?;
        let md = summary_markdown(page, self, plots);
        output::write_atomic(&dir.join("summary.md"), md.as_bytes())
    }

    pub(super) fn count(&self, status: &str) -> usize {
        self.points.iter().filter(|p| p.status == status).count()
    }

    pub(crate) fn describe(&self, dir: &Path) -> String {
        let mut s = format!(
            "{} points: {} ok, {} failed, {} stopped, {} missing -> {}",
            self.points.len(),
            self.count("ok"),
            self.count("failed"),
            self.count("stopped"),
            self.count("missing"),
            dir.join("summary.md").display()
        );
        if let Some((name, ms)) = &self.best {
            let _ = write!(s, "\nbest: {name} ({ms:.3} ms per frame)");
        }
        s
    }

    pub(crate) fn into_result(self, dir: &Path) -> Result<(), Error> {
        let failed = self.points.len() - self.count("ok");
        if failed == 0 {
            Ok(())
        } else {
            Err(Error::RunsFailed {
                failed,
                total: self.points.len(),
                summary: dir.join("sweep.csv"),
            })
        }
    }
}

/// The text columns of the bottleneck, after the numbers: `bottleneck.` and
/// the report's field.
const BOTTLENECK_FIELDS: [&str; 6] = ["chip", "unit", "kind", "state", "fraction", "summary"];

/// `sweep.csv`: one row per point, its columns named as `pmsim keys` and
/// `pmsim compare` name them (dotted): the `keys` that set the points apart,
/// `status`, `point` (its folder), the metrics, the bottleneck, `error`.
/// The columns are described in `docs/report-format.md`.
pub(crate) fn sweep_csv(
    keys: &[String],
    points: &[PointResult],
    metrics: &[String],
) -> Result<Vec<u8>, Error> {
    let csv_error = |e: csv::Error| Error::Output {
        path: PathBuf::from("sweep.csv"),
        message: e.to_string(),
    };
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut header: Vec<String> = keys.to_vec();
    header.extend(["status".into(), "point".into()]);
    header.extend(metrics.iter().cloned());
    header.extend(BOTTLENECK_FIELDS.iter().map(|f| format!("bottleneck.{f}")));
    header.push("error".into());
    w.write_record(&header).map_err(csv_error)?;
    for p in points {
        let mut row: Vec<String> = keys
            .iter()
            .map(|k| {
                p.assignments
                    .iter()
                    .find(|(key, _)| key == k)
                    .map(|(_, v)| v.clone())
                    .unwrap_or_default()
            })
            .collect();
        row.extend([p.status.to_string(), p.name.clone()]);
        for k in metrics {
            row.push(metric(p, k).map(|n| n.to_string()).unwrap_or_default());
        }
        let bottleneck = p.report.as_ref().and_then(|r| r.get("bottleneck"));
        for f in BOTTLENECK_FIELDS {
            row.push(match bottleneck.and_then(|b| b.get(f)) {
                Some(Value::String(s)) => s.clone(),
                Some(Value::Number(n)) => n.to_string(),
                _ => String::new(),
            });
        }
        row.push(p.error.clone());
        w.write_record(&row).map_err(csv_error)?;
    }
    w.into_inner().map_err(|e| Error::Output {
        path: PathBuf::from("sweep.csv"),
        message: e.to_string(),
    })
}

fn summary_markdown(page: &TablePage, summary: &CollectSummary, plots: &[PlotFile]) -> String {
    let TablePage {
        name_column,
        keys,
        heading,
        about,
        rebuild,
    } = page;
    let name_column = *name_column;
    let mut s = format!("# {heading}\n\n");
    let _ = writeln!(
        s,
        "{} points ({} ok, {} failed, {} stopped, {} missing), {about}.",
        summary.points.len(),
        summary.count("ok"),
        summary.count("failed"),
        summary.count("stopped"),
        summary.count("missing"),
    );
    let _ = writeln!(
        s,
        "Every number is in `sweep.csv` (its columns: `docs/report-format.md`); \
         each point's outputs are in its folder. `{rebuild}` rebuilds this page.\n"
    );
    match &summary.best {
        Some((name, ms)) => {
            let worst = summary
                .points
                .iter()
                .filter_map(|p| metric(p, "frame_time_ms").map(|n| fields::as_f64(&n)))
                .fold(f64::NAN, f64::max);
            let _ = writeln!(
                s,
                "**Best point:** `{name}`, {ms:.3} ms per frame ({:.2}x faster than the slowest, {worst:.3} ms).\n",
                worst / ms
            );
        }
        None => s.push_str("**Best point:** none (no point has a frame time: functional mode, or every point failed).\n\n"),
    }
    let mut header: Vec<String> = name_column
        .then(|| "point".to_string())
        .into_iter()
        .collect();
    header.extend(keys.iter().map(|k| format!("`{k}`")));
    let value_of = |p: &PointResult, key: &str| {
        p.assignments
            .iter()
            .find(|(k, _)| k == key)
            .map_or(String::new(), |(_, v)| v.clone())
    };
    header.extend(
        [
            "status",
            "frame time [ms]",
            "cycles",
            "DRAM read [bytes]",
            "DRAM [GB/s]",
            "bottleneck",
        ]
        .map(String::from),
    );
    let mut table = Table::new(header);
    for p in &summary.points {
        let number = |key: &str| metric(p, key).map(|n| n.to_string()).unwrap_or_default();
        let mut row: Vec<String> = name_column
            .then(|| format!("`{}`", p.name))
            .into_iter()
            .collect();
        row.extend(keys.iter().map(|k| value_of(p, k)));
        row.push(p.status.to_string());
        row.push(
            metric(p, "frame_time_ms")
                .map(|n| format!("{:.3}", fields::as_f64(&n)))
                .unwrap_or_default(),
        );
        row.push(number("cycles"));
        row.push(number("dram.bytes_read"));
        row.push(
            metric(p, "dram.achieved_gbps")
                .map(|n| format!("{:.2}", fields::as_f64(&n)))
                .unwrap_or_default(),
        );
        row.push(if p.status == "ok" {
            p.report
                .as_ref()
                .and_then(crate::explore::bottleneck_brief)
                .unwrap_or_default()
        } else {
            p.error.clone()
        });
        table.row(row);
    }
    s += &table.markdown();
    // Collected runs share no axis to plot against.
    if plots.is_empty() && !name_column {
        s.push_str("\nNo plots: no point has timing results.\n");
    }
    let mut last_axis = "";
    for plot in plots {
        if plot.axis != last_axis {
            let _ = writeln!(s, "\n## Against `{}`\n", plot.axis);
            last_axis = &plot.axis;
        }
        let _ = writeln!(s, "![{}]({})\n", plot.caption, plot.file);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The summary's table is one row per point, a `|` in a value or an
    /// error escaped once, and the numbers a failed point lacks left empty.
    #[test]
    fn the_summary_table_has_a_row_per_point_with_pipes_escaped_once() {
        let point = |name: &str, value: &str, error: &str| PointResult {
            name: name.into(),
            assignments: vec![("scene".into(), value.into())],
            status: "failed",
            error: error.into(),
            report: None,
        };
        let summary = CollectSummary::new(vec![
            point("a", "x|y", "no such file: a|b"),
            point("b", "z", "stopped"),
        ]);
        let page = TablePage {
            name_column: true,
            keys: vec!["scene".into()],
            heading: "Runs".into(),
            about: "two folders".into(),
            rebuild: "pmsim collect".into(),
        };
        let md = summary_markdown(&page, &summary, &[]);
        assert!(
            md.contains(
                "| point | `scene` | status | frame time [ms] | cycles | DRAM read [bytes] \
                 | DRAM [GB/s] | bottleneck |\n|---|---|---|---|---|---|---|---|\n\
                 | `a` | x\\|y | failed |  |  |  |  | no such file: a\\|b |\n\
                 | `b` | z | failed |  |  |  |  | stopped |\n"
            ),
            "{md}"
        );
    }
}
