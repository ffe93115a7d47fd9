//! How evenly a multi-chip run spread its tiles, from `report.json`'s
//! units: a chip is idle once it has no tile and none is coming, so
//! `1 - idle` is the share of the frame it had work, and the gap between
//! the slowest chip and the mean chip is the frame time lost to imbalance.

use serde_json::Value;

use crate::table::Table;

/// A `report.md` section for a run of two or more chips, else None.
pub fn chip_balance_markdown(report: &Value) -> Option<String> {
    if report.get("chips")?.as_u64()? < 2 {
        return None;
    }
    let frame_ms = report.get("frame_time_ms")?.as_f64()?;
    let units = report.get("units")?.as_array()?;
    // Chips and unit names in the order the report lists them.
    let mut chips: Vec<u64> = Vec::new();
    let mut names: Vec<&str> = Vec::new();
    for u in units {
        let (Some(chip), Some(name)) = (
            u.get("chip").and_then(Value::as_u64),
            u.get("name").and_then(Value::as_str),
        ) else {
            continue;
        };
        if !chips.contains(&chip) {
            chips.push(chip);
        }
        if !names.contains(&name) {
            names.push(name);
        }
    }
    let field = |chip: u64, name: &str, key: &str| {
        units
            .iter()
            .find(|u| {
                u.get("chip").and_then(Value::as_u64) == Some(chip)
                    && u.get("name").and_then(Value::as_str) == Some(name)
            })
            .and_then(|u| u.get(key)?.as_f64())
    };
    // Every unit of a chip is idle in the same cycles; take the least idle one.
    let idle = |chip: u64| {
        names
            .iter()
            .filter_map(|n| field(chip, n, "idle"))
            .fold(f64::NAN, f64::min)
    };
    let active: Vec<f64> = chips.iter().map(|&c| 1.0 - idle(c)).collect();
    if active.iter().any(|a| !a.is_finite()) {
        return None;
    }
    let slowest = active.iter().copied().fold(0.0, f64::max);
    let mean = active.iter().sum::<f64>() / active.len() as f64;
    let pct = |x: f64| format!("{:.1}%", 100.0 * x);
    let mut s = String::from("\n## Balance across chips\n\n");
    s += &format!(
        "A chip is idle once it has no tile and none is coming; it had work for the rest of the frame. \
         The slowest chip had work for {} of the frame, the mean chip for {}: with the tiles spread \
         evenly the frame would take about {:.3} ms ({}) less.\n\n",
        pct(slowest),
        pct(mean),
        frame_ms * (slowest - mean),
        pct(if slowest > 0.0 {
            1.0 - mean / slowest
        } else {
            0.0
        })
    );
    let mut table = Table::new(
        ["chip", "had work", "idle"]
            .map(String::from)
            .into_iter()
            .chain(names.iter().map(|n| format!("{n} busy"))),
    );
    for (&chip, &a) in chips.iter().zip(&active) {
        table.row(
            [chip.to_string(), pct(a), pct(1.0 - a)].into_iter().chain(
                names
                    .iter()
                    .map(|n| field(chip, n, "busy").map(pct).unwrap_or_default()),
            ),
        );
    }
    s += &table.markdown();
    Some(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_lost_time_is_the_slowest_chip_minus_the_mean() {
        let report = serde_json::json!({
            "chips": 2,
            "frame_time_ms": 10.0,
            "units": [
                {"chip": null, "name": "host", "busy": 0.1, "idle": 0.0},
                {"chip": 0, "name": "controller", "busy": 0.5, "idle": 0.0},
                {"chip": 1, "name": "controller", "busy": 0.3, "idle": 0.4}
            ]
        });
        let md = chip_balance_markdown(&report).unwrap();
        // Chip 0 works 100%, chip 1 60%: mean 80%, 2 ms of 10 lost.
        assert!(md.contains("about 2.000 ms (20.0%) less"), "{md}");
        assert!(md.contains("| 1 | 60.0% | 40.0% | 30.0% |"), "{md}");
        let one_chip = serde_json::json!({"chips": 1, "frame_time_ms": 1.0, "units": []});
        assert!(chip_balance_markdown(&one_chip).is_none());
    }
}
