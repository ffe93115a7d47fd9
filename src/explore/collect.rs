//! `pmsim collect DIR... --out DIR`: `sweep.csv` and `summary.md` of any
//! run folders, not only a grid's: random designs, an optimiser's points,
//! runs made by hand. Each folder is a row, named by its path; the
//! configuration keys whose values differ between the folders are the
//! columns a sweep's swept keys would be.

use std::path::{Path, PathBuf};

use super::runner::ERROR_FILE;
use super::sweep::{CollectSummary, PointResult, TablePage, read_point_at};
use crate::error::Error;
use crate::output;

#[derive(clap::Args)]
pub struct CollectArgs {
    /// Run folders (each holds report.json or error.txt), or folders of run
    /// folders such as a sweep's: rows in the order given, a folder's run
    /// folders in name order.
    #[arg(required = true, value_name = "DIR")]
    pub dirs: Vec<PathBuf>,
    /// Where sweep.csv and summary.md go (created if missing).
    #[arg(long)]
    pub out: PathBuf,
}

/// A folder a run wrote into: it has a report or the runner's error.
fn is_run_folder(dir: &Path) -> bool {
    dir.join("report.json").is_file() || dir.join(ERROR_FILE).is_file()
}

/// The run folders `dir` names: itself, or its run subfolders by name.
fn run_folders(dir: &Path) -> Result<Vec<PathBuf>, Error> {
    let error = |message: String| Error::Output {
        path: dir.to_path_buf(),
        message,
    };
    if !dir.exists() {
        return Err(error("does not exist".into()));
    }
    if !dir.is_dir() {
        return Err(error("is not a folder; collect takes run folders".into()));
    }
    if is_run_folder(dir) {
        return Ok(vec![dir.to_path_buf()]);
    }
    let entries = std::fs::read_dir(dir).map_err(|e| error(format!("cannot read: {e}")))?;
    let mut folders: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_dir() && is_run_folder(p))
        .collect();
    folders.sort();
    if folders.is_empty() {
        return Err(error(
            "holds no run: neither it nor a folder in it has report.json or error.txt".into(),
        ));
    }
    Ok(folders)
}

/// The configuration of a run folder, key by key, as its `config.toml`
/// holds it (strings without their quotes); none if it has no readable one.
fn configuration(dir: &Path) -> Vec<(String, String)> {
    let Ok(text) = std::fs::read_to_string(dir.join("config.toml")) else {
        return Vec::new();
    };
    let Ok(table) = text.parse::<toml::Table>() else {
        return Vec::new();
    };
    crate::keys::flatten_toml(&table)
        .into_iter()
        .map(|(k, v)| match v {
            toml::Value::String(s) => (k, s),
            other => (k, other.to_string()),
        })
        .collect()
}

/// The keys whose value is not the same in every configuration (or that
/// some lack), in the order they first appear.
fn differing_keys(configs: &[Vec<(String, String)>]) -> Vec<String> {
    let value = |c: &[(String, String)], key: &str| {
        c.iter().find(|(k, _)| k == key).map(|(_, v)| v.clone())
    };
    let mut keys: Vec<String> = Vec::new();
    for c in configs {
        for (k, _) in c {
            if keys.contains(k) {
                continue;
            }
            let first = value(&configs[0], k);
            if configs.iter().any(|other| value(other, k) != first) {
                keys.push(k.clone());
            }
        }
    }
    keys
}

/// `pmsim collect`.
pub fn collect(args: CollectArgs) -> Result<(), Error> {
    let mut folders: Vec<PathBuf> = Vec::new();
    for dir in &args.dirs {
        for folder in run_folders(dir)? {
            if !folders.contains(&folder) {
                folders.push(folder);
            }
        }
    }
    let configs: Vec<Vec<(String, String)>> = folders.iter().map(|f| configuration(f)).collect();
    let keys = differing_keys(&configs);
    let points: Vec<PointResult> = folders
        .iter()
        .zip(&configs)
        .map(|(folder, config)| PointResult {
            assignments: config
                .iter()
                .filter(|(k, _)| keys.contains(k))
                .cloned()
                .collect(),
            ..read_point_at(folder, &folder.display().to_string())
        })
        .collect();
    output::create_dir(&args.out)?;
    let summary = CollectSummary::new(points);
    let names: Vec<String> = args.dirs.iter().map(|d| d.display().to_string()).collect();
    let mut command = vec!["pmsim".to_string(), "collect".into()];
    command.extend(names.iter().cloned());
    command.extend(["--out".into(), args.out.display().to_string()]);
    let page = TablePage {
        name_column: true,
        heading: format!("Runs collected from {}", names.join(", ")),
        about: match keys.len() {
            1 => "1 configuration key differs between them".to_string(),
            n => format!("{n} configuration keys differ between them"),
        },
        rebuild: crate::run::provenance::shell_join(&command),
        keys,
    };
    summary.write_tables(&args.out, &page, &[])?;
    println!("{}", summary.describe(&args.out));
    summary.into_result(&args.out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(pairs: &[(&str, &str)]) -> Vec<(String, String)> {
        pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect()
    }

    #[test]
    fn the_columns_are_the_keys_that_differ_or_that_some_lack() {
        let configs = [
            config(&[("seed", "1"), ("gather.k", "32"), ("chips", "1")]),
            config(&[("seed", "1"), ("gather.k", "64"), ("chips", "1")]),
            config(&[
                ("seed", "1"),
                ("gather.k", "32"),
                ("chips", "1"),
                ("memory.l2_kib", "0"),
            ]),
        ];
        assert_eq!(differing_keys(&configs), ["gather.k", "memory.l2_kib"]);
        assert!(differing_keys(&configs[..1]).is_empty());
    }
}
