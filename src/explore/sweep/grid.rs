//! A sweep's grid: its axes, the points they make, and `sweep.toml`, which records them.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::Error;
use crate::explore::runner::{self, Point, RunBase};

/// The grid and the shared arguments, as `sweep.toml` records them.
pub const SWEEP_FILE: &str = "sweep.toml";

/// One swept key and its values, as the user wrote them.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Axis {
    pub key: String,
    pub values: Vec<String>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SweepFile {
    pub base: RunBase,
    pub grid: Vec<Axis>,
}

impl SweepFile {
    /// Every point, the first axis outermost, with its `(key, value)`s.
    pub fn points(&self) -> Vec<(Point, Vec<(String, String)>)> {
        let mut combos: Vec<Vec<(String, String)>> = vec![vec![]];
        for axis in &self.grid {
            combos = combos
                .into_iter()
                .flat_map(|c| {
                    axis.values.iter().map(move |v| {
                        let mut c = c.clone();
                        c.push((axis.key.clone(), v.clone()));
                        c
                    })
                })
                .collect();
        }
        combos
            .into_iter()
            .map(|a| {
                let point = Point {
                    name: runner::point_name(&a),
                    sets: a.iter().map(|(k, v)| format!("{k}={v}")).collect(),
                };
                (point, a)
            })
            .collect()
    }

    /// How many points the grid has (the product of its value counts),
    /// or None past `u64`.
    pub fn point_count(&self) -> Option<u64> {
        self.grid
            .iter()
            .try_fold(1u64, |n, axis| n.checked_mul(axis.values.len() as u64))
    }

    pub(super) fn read(dir: &Path) -> Result<SweepFile, Error> {
        let path = dir.join(SWEEP_FILE);
        let text = crate::input::read_text(&path).map_err(|e| Error::Output {
            path: path.clone(),
            message: format!("cannot read ({e}); is this a folder `pmsim sweep` wrote?"),
        })?;
        let file: SweepFile = toml::from_str(&text).map_err(|e| Error::Output {
            path: path.clone(),
            message: e.to_string(),
        })?;
        let ceiling = crate::limits::MAX_POINTS_CEILING as u64;
        match file.point_count() {
            Some(n) if n <= ceiling => Ok(file),
            n => Err(Error::Output {
                path,
                message: format!(
                    "its grid has {} points, more than any sweep may have ({ceiling})",
                    n.map_or("over 2^64".to_string(), |n| n.to_string())
                ),
            }),
        }
    }
}

/// `KEY=V1,V2,...`; the key must exist.
pub fn parse_axis(grid: &str) -> Result<Axis, Error> {
    let error = |message: &str| Error::Config {
        key: format!("--grid {grid}"),
        message: message.into(),
    };
    let (key, values) = grid
        .split_once('=')
        .ok_or_else(|| error("expected KEY=V1,V2,..."))?;
    let key = key.trim();
    if !crate::keys::default_keys().iter().any(|(k, _)| k == key) {
        return Err(crate::config::unknown_key(key));
    }
    let values: Vec<String> = values.split(',').map(|v| v.trim().to_string()).collect();
    if values.iter().any(String::is_empty) {
        return Err(error("a value is empty"));
    }
    Ok(Axis {
        key: key.to_string(),
        values,
    })
}
