//! `pmsim compare A B` of two run folders: every number of the two reports
//! side by side with the ratio, the configuration keys that differ, and
//! whether the bottleneck moved.

use std::fmt::Write;
use std::path::{Path, PathBuf};

use serde::Serialize;
use serde_json::{Number, Value};

use crate::error::Error;
use crate::explore::fields;
use crate::table::{Align, Table};

#[derive(Serialize)]
pub struct FieldComparison {
    pub field: String,
    pub a: Option<Number>,
    pub b: Option<Number>,
    /// `b / a`; 1 when both are 0, None when only `a` is 0 or one is missing.
    pub ratio: Option<f64>,
}

#[derive(Serialize)]
pub struct Difference {
    pub key: String,
    pub a: Option<String>,
    pub b: Option<String>,
}

#[derive(Serialize)]
pub struct BottleneckChange {
    pub a: Option<String>,
    pub b: Option<String>,
    pub changed: bool,
}

#[derive(Serialize)]
pub struct RunComparison {
    pub a: PathBuf,
    pub b: PathBuf,
    pub bottleneck: BottleneckChange,
    /// Configuration keys (from `config.toml`) whose values differ.
    pub config_differences: Vec<Difference>,
    /// Text fields of the reports that differ (mode, scene, image digest...).
    pub text_differences: Vec<Difference>,
    pub fields: Vec<FieldComparison>,
}

/// A run folder for `path`: the folder itself, or the folder of its `report.json`.
pub fn run_folder(path: &Path) -> Option<PathBuf> {
    if path.is_dir() && path.join("report.json").is_file() {
        Some(path.to_path_buf())
    } else if path.file_name().is_some_and(|n| n == "report.json") && path.is_file() {
        path.parent().map(Path::to_path_buf)
    } else {
        None
    }
}

/// Refuse at once what `pmsim compare` cannot compare, saying why: a path
/// that is not there, a sweep's folder, a folder without a report.
pub fn check_comparable(path: &Path) -> Result<(), Error> {
    let error = |message: String| {
        Err(Error::Output {
            path: path.to_path_buf(),
            message,
        })
    };
    if !path.exists() {
        return error("does not exist".into());
    }
    if path.is_dir() && run_folder(path).is_none() {
        if path.join(crate::explore::sweep::SWEEP_FILE).is_file() {
            return error(format!(
                "is a sweep's folder, not a run's: compare two of its points (e.g. {}), \
                 or read its sweep.csv",
                path.join("POINT").display()
            ));
        }
        return error(
            "is a folder without report.json: compare takes run folders (or EXR images)".into(),
        );
    }
    Ok(())
}

fn ratio(a: f64, b: f64) -> Option<f64> {
    if a == b {
        Some(1.0)
    } else if a == 0.0 || !a.is_finite() || !b.is_finite() {
        None
    } else {
        Some(b / a)
    }
}

pub(crate) fn read_config(dir: &Path) -> Result<Vec<(String, String)>, Error> {
    let path = dir.join("config.toml");
    let text = crate::input::read_text(&path).map_err(|e| Error::Output {
        path: path.clone(),
        message: format!("cannot read: {e}"),
    })?;
    let table: toml::Table = text.parse().map_err(|e: toml::de::Error| Error::Output {
        path,
        message: e.message().to_string(),
    })?;
    Ok(crate::keys::flatten_toml(&table)
        .into_iter()
        .map(|(k, v)| (k, v.to_string()))
        .collect())
}

/// Every key of either list, those of `a` first, once each, with its value in each.
fn paired<T: Clone>(a: &[(String, T)], b: &[(String, T)]) -> Vec<(String, Option<T>, Option<T>)> {
    let get = |list: &[(String, T)], key: &str| {
        list.iter().find(|(k, _)| k == key).map(|(_, v)| v.clone())
    };
    let mut keys: Vec<&String> = a.iter().map(|(k, _)| k).collect();
    keys.extend(
        b.iter()
            .map(|(k, _)| k)
            .filter(|k| !a.iter().any(|(x, _)| x == *k)),
    );
    keys.into_iter()
        .map(|k| (k.clone(), get(a, k), get(b, k)))
        .collect()
}

/// The keys whose values differ, or that only one side has.
fn differences(a: &[(String, String)], b: &[(String, String)]) -> Vec<Difference> {
    paired(a, b)
        .into_iter()
        .filter(|(_, va, vb)| va != vb)
        .map(|(key, a, b)| Difference { key, a, b })
        .collect()
}

pub fn compare(a: &Path, b: &Path) -> Result<RunComparison, Error> {
    let (ra, rb) = (
        crate::explore::read_report(a)?,
        crate::explore::read_report(b)?,
    );
    let field_list = paired(&fields::numbers(&ra), &fields::numbers(&rb))
        .into_iter()
        .map(|(field, a, b)| {
            let ratio = match (&a, &b) {
                (Some(x), Some(y)) => ratio(fields::as_f64(x), fields::as_f64(y)),
                _ => None,
            };
            FieldComparison { field, a, b, ratio }
        })
        .collect();
    let which = |r: &Value| {
        let b = r.get("bottleneck")?;
        Some((
            b.get("chip").cloned(),
            b.get("unit").cloned(),
            b.get("state").cloned(),
        ))
    };
    Ok(RunComparison {
        a: a.to_path_buf(),
        b: b.to_path_buf(),
        bottleneck: BottleneckChange {
            a: crate::explore::bottleneck_brief(&ra),
            b: crate::explore::bottleneck_brief(&rb),
            changed: which(&ra) != which(&rb),
        },
        config_differences: differences(&read_config(a)?, &read_config(b)?),
        text_differences: differences(&fields::texts(&ra), &fields::texts(&rb)),
        fields: field_list,
    })
}

fn or_absent(v: &Option<String>) -> &str {
    v.as_deref().unwrap_or("(absent)")
}

impl RunComparison {
    pub fn to_text(&self) -> String {
        let mut s = format!("A: {}\nB: {}\n\n", self.a.display(), self.b.display());
        let _ = writeln!(
            s,
            "bottleneck: {} (A: {}; B: {})",
            if self.bottleneck.changed {
                "changed"
            } else {
                "unchanged"
            },
            or_absent(&self.bottleneck.a),
            or_absent(&self.bottleneck.b)
        );
        let mut section = |title: &str, list: &[Difference]| {
            if list.is_empty() {
                let _ = writeln!(s, "{title}: none differ");
            } else {
                let _ = writeln!(s, "{title} that differ ({}):", list.len());
                for d in list {
                    let _ = writeln!(
                        s,
                        "  {} = {} -> {}",
                        d.key,
                        or_absent(&d.a),
                        or_absent(&d.b)
                    );
                }
            }
        };
        section("configuration keys", &self.config_differences);
        section("report texts", &self.text_differences);
        let number =
            |n: &Option<Number>| n.as_ref().map_or("(absent)".to_string(), Number::to_string);
        let mut table = Table::new(["field", "A", "B", "B/A"]);
        for f in &self.fields {
            let r = f.ratio.map_or("-".to_string(), |r| format!("{r:.4}"));
            table.row([f.field.clone(), number(&f.a), number(&f.b), r]);
        }
        s += &format!("\nreport numbers ({}):\n", table.rows());
        s += &table.aligned(&[Align::Left, Align::Right, Align::Right, Align::Right]);
        s
    }
}
