//! A point's folder as the tables read it: how its run ended, and its numbers.

use std::path::Path;

use serde_json::Value;

use crate::explore::fields;
use crate::explore::runner::ERROR_FILE;

/// How a point's folder ended up.
#[derive(Clone, Debug)]
pub struct PointResult {
    pub name: String,
    pub assignments: Vec<(String, String)>,
    /// `ok`, `failed` (its folder has `error.txt`; a broken invariant too),
    /// `stopped` (a watchdog or an interrupt stopped it: `error.txt` and a
    /// report marked `"complete": false` with `"stopped"`) or
    /// `missing` (no report and no error: not run yet).
    pub status: &'static str,
    pub error: String,
    pub report: Option<Value>,
}

/// Read the folder of point `name` in `dir`: its error if its last run
/// failed, else its report.
pub fn read_point(dir: &Path, name: &str) -> PointResult {
    read_point_at(&dir.join(name), name)
}

/// Read the run folder `point_dir`, named `name` in the tables.
pub fn read_point_at(point_dir: &Path, name: &str) -> PointResult {
    let result = |status, error: String, report| PointResult {
        name: name.to_string(),
        assignments: Vec::new(),
        status,
        error,
        report,
    };
    if let Ok(text) = crate::input::read_text(&point_dir.join(ERROR_FILE)) {
        let one_line = text.split_whitespace().collect::<Vec<_>>().join(" ");
        // Stopped by a watchdog or an interrupt: its counts so far are a row.
        // (A run that broke an invariant is incomplete too, but failed.)
        if let Ok(report) = crate::explore::read_report(point_dir)
            && report["complete"] == Value::Bool(false)
            && report["stopped"].is_string()
        {
            return result("stopped", one_line, Some(report));
        }
        return result("failed", one_line, None);
    }
    if !point_dir.join("report.json").exists() {
        return result(
            "missing",
            "no report.json and no error.txt: not run yet".into(),
            None,
        );
    }
    match crate::explore::read_report(point_dir) {
        Ok(report) => result("ok", String::new(), Some(report)),
        Err(e) => result("failed", e.to_string(), None),
    }
}

/// The figures of a latency distribution that `sweep.csv` has (its sample
/// count stays in `report.json`).
const LATENCY_FIGURES: [&str; 5] = [
    ".mean_cycles",
    ".p50_cycles",
    ".p90_cycles",
    ".p99_cycles",
    ".max_cycles",
];

/// Where a report number goes in `sweep.csv`, by its [`fields`] name, or
/// None if the sweep leaves it to `report.json`: time, DRAM traffic, unit
/// states and pipeline use, cache hit rates, FIFO full fractions, the
/// latency distributions, then the work.
fn metric_group(key: &str) -> Option<u8> {
    const UNIT_FIELDS: [&str; 6] = [
        ".busy",
        ".starved",
        ".blocked",
        ".mem_wait",
        ".idle",
        ".pipeline_utilization",
    ];
    let unit_field = key.starts_with("units.") && UNIT_FIELDS.iter().any(|f| key.ends_with(f));
    Some(match key {
        "cycles" => 0,
        "frame_time_ms" => 1,
        "dram.bytes_read" => 2,
        "dram.bytes_written" => 3,
        k if k.starts_with("dram.bytes_by_kind.") => 4,
        "dram.achieved_gbps" => 5,
        "dram.bus_utilization" => 6,
        "demand_bytes_per_gather" | "dram.bytes_per_gather" => 6,
        _ if unit_field => 7,
        k if k.starts_with("caches.") && k.ends_with(".hit_rate") => 8,
        k if k.starts_with("fifos.") && k.ends_with(".full_fraction") => 9,
        k if k.starts_with("latencies.") && LATENCY_FIGURES.iter().any(|f| k.ends_with(f)) => 10,
        k if k.starts_with("work.") => 11,
        _ => return None,
    })
}

/// The metric columns: every sweep metric any point reports, by group, and
/// within a group in the order they first appear (so a point with more
/// chips adds its units after the others').
pub(super) fn metric_keys(points: &[PointResult]) -> Vec<String> {
    let mut keys: Vec<(u8, String)> = Vec::new();
    for report in points.iter().filter_map(|p| p.report.as_ref()) {
        for (k, _) in fields::numbers(report) {
            if let Some(group) = metric_group(&k)
                && !keys.iter().any(|(_, x)| *x == k)
            {
                keys.push((group, k));
            }
        }
    }
    // Stable: within a group, the report's order.
    keys.sort_by_key(|(group, _)| *group);
    keys.into_iter().map(|(_, k)| k).collect()
}

pub(super) fn metric(point: &PointResult, key: &str) -> Option<serde_json::Number> {
    let report = point.report.as_ref()?;
    fields::numbers(report)
        .into_iter()
        .find(|(k, _)| k == key)
        .map(|(_, n)| n)
}
