//! Every number of a `report.json`, flattened to dotted names, so that
//! sweeps and comparisons pick up new units, caches and counters without
//! being told about them.
//!
//! Objects give `parent.key`; an array of objects that have a `name` gives
//! one entry per element named `chip<N>.<name>` (or `<name>` without a
//! chip; `.<of>` appended where the element says what it is about, as an
//! invariant does), e.g. `units.chip0.ray_caster.busy`,
//! `invariants.checks.chip0.cache_lookups.ray_cache.counts.hits`; other arrays use the index,
//! e.g. `image.mean_rgb.0`. The provenance is left out: it says where a run
//! came from, not what it measured.

use serde_json::{Number, Value};

/// The numeric leaves of `report`, in the report's order.
pub fn numbers(report: &Value) -> Vec<(String, Number)> {
    leaves(report, |v| v.as_number().cloned())
}

/// The text leaves of `report` (mode, scene, digest, bottleneck words).
pub fn texts(report: &Value) -> Vec<(String, String)> {
    leaves(report, |v| v.as_str().map(str::to_string))
}

/// The leaves `pick` takes, with their names.
fn leaves<T>(report: &Value, pick: impl Fn(&Value) -> Option<T>) -> Vec<(String, T)> {
    let mut out = Vec::new();
    walk("", report, &mut |key, v| {
        if let Some(t) = pick(v) {
            out.push((key.to_string(), t));
        }
    });
    out
}

fn join(prefix: &str, key: &str) -> String {
    if prefix.is_empty() {
        key.to_string()
    } else {
        format!("{prefix}.{key}")
    }
}

/// The label of an array element: its chip and name, if it has a name,
/// and what it is about (`of`: an invariant's cache or channel), if it says.
fn element_label(index: usize, v: &Value) -> String {
    let name = v.get("name").and_then(Value::as_str);
    let chip = v.get("chip").and_then(Value::as_u64);
    let of = v
        .get("of")
        .and_then(Value::as_str)
        .map_or(String::new(), |o| format!(".{o}"));
    match (name, chip) {
        (Some(n), Some(c)) => format!("chip{c}.{n}{of}"),
        (Some(n), None) => format!("{n}{of}"),
        _ => index.to_string(),
    }
}

fn walk(prefix: &str, v: &Value, visit: &mut dyn FnMut(&str, &Value)) {
    match v {
        Value::Object(map) => {
            for (k, child) in map {
                if prefix.is_empty() && k == "provenance" {
                    continue;
                }
                // A labelled element's name and chip are its key, not fields.
                let labelled = v.get("name").is_some_and(Value::is_string);
                if labelled && (k == "name" || k == "chip" || k == "of") {
                    continue;
                }
                walk(&join(prefix, k), child, visit);
            }
        }
        Value::Array(items) => {
            for (i, child) in items.iter().enumerate() {
                walk(&join(prefix, &element_label(i, child)), child, visit);
            }
        }
        leaf => visit(prefix, leaf),
    }
}

/// `value` as a number, if it is one.
pub fn as_f64(n: &Number) -> f64 {
    n.as_f64().unwrap_or(f64::NAN)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn named_elements_are_keyed_by_chip_and_name() {
        let report = serde_json::json!({
            "cycles": 10,
            "units": [
                {"chip": null, "name": "host", "busy": 0.5},
                {"chip": 1, "name": "ray_caster", "busy": 0.25}
            ],
            "image": {"mean_rgb": [1.0, 2.0, 3.0]},
            "provenance": {"pmsim_version": "x", "n": 3},
            "bottleneck": {"unit": "ray_caster", "chip": 1, "fraction": 0.5},
            "invariants": {"checks": [
                {"name": "cache_lookups", "chip": 0, "of": "ray_cache", "counts": {"hits": 4}},
                {"name": "cache_lookups", "chip": 0, "of": "l2", "counts": {"hits": 2}}
            ]}
        });
        let keys: Vec<String> = numbers(&report).into_iter().map(|(k, _)| k).collect();
        assert_eq!(
            keys,
            [
                "bottleneck.chip",
                "bottleneck.fraction",
                "cycles",
                "image.mean_rgb.0",
                "image.mean_rgb.1",
                "image.mean_rgb.2",
                "invariants.checks.chip0.cache_lookups.ray_cache.counts.hits",
                "invariants.checks.chip0.cache_lookups.l2.counts.hits",
                "units.host.busy",
                "units.chip1.ray_caster.busy"
            ]
        );
    }
}
