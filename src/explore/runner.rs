//! Runs points: one `pmsim run` process per point, `jobs` at a time.
//!
//! A process per point isolates failures (a bad value, a deadlock, even a
//! crash is that point's result) and makes each point's outputs exactly
//! those of running its command alone; `--threads 1` keeps `jobs` processes
//! from oversubscribing the cores. The command of a point is also what
//! `pmsim sweep --emit-jobs` writes, so both ways give the same folders.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use indicatif::{ProgressBar, ProgressStyle};
use serde_json::Value;

use crate::error::Error;
use crate::{interrupt, output};

/// Why a point has no report: written by the runner into the point's folder.
pub const ERROR_FILE: &str = "error.txt";

/// What every point of a sweep shares: `pmsim run`'s arguments before the point's own.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct RunBase {
    /// `timing` or `functional`.
    pub mode: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub preset: Option<String>,
    /// Absolute.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub config: Option<PathBuf>,
    /// Absolute; none for the embedded scene.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scene: Option<PathBuf>,
    /// `KEY=VALUE`s, applied before the point's.
    #[serde(default)]
    pub sets: Vec<String>,
}

/// The configuration every run of a sweep or sensitivity starts from.
#[derive(clap::Args)]
pub struct BaseArgs {
    /// A chip preset, applied before --config and --set.
    #[arg(long)]
    pub preset: Option<String>,
    /// A TOML file of configuration keys.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Override one key, e.g. `--set image.width=64` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// scene.toml of a scene folder (default: the embedded Cornell box).
    #[arg(long)]
    pub scene: Option<PathBuf>,
}

impl BaseArgs {
    /// The base configuration as a run would resolve it; checking it
    /// first makes a typo fail once, not once per point.
    pub fn config(&self) -> Result<crate::Config, Error> {
        let scene = crate::run::setup::load_scene(self.scene.as_deref())?;
        crate::run::setup::build_config(
            &scene,
            self.preset.as_deref(),
            self.config.as_deref(),
            &self.sets,
        )
    }

    /// The shared `pmsim run` arguments, with absolute paths.
    pub fn run_base(&self, mode: &str) -> RunBase {
        RunBase {
            mode: mode.to_string(),
            preset: self.preset.clone(),
            config: self.config.as_deref().map(crate::run::setup::absolute),
            scene: self.scene.as_deref().map(crate::run::setup::absolute),
            sets: self.sets.clone(),
        }
    }
}

/// One run: a folder name and the `KEY=VALUE`s that make it differ from the base.
#[derive(Clone, Debug, PartialEq)]
pub struct Point {
    pub name: String,
    pub sets: Vec<String>,
}

/// How a point's run ended.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    Ok,
    /// The run's exit code (None if it was killed) and its error message.
    Failed {
        exit_code: Option<i32>,
        message: String,
    },
    /// Not started: the command was interrupted first.
    NotRun,
}

/// The error of a command interrupted after running `points`: how many
/// finished, and where the rest are accounted for.
pub fn interrupted_error(outcomes: &[Outcome], where_: &str) -> Error {
    let done = outcomes.iter().filter(|o| **o == Outcome::Ok).count();
    let not_run = outcomes.iter().filter(|o| **o == Outcome::NotRun).count();
    Error::Interrupted {
        what: format!(
            "{done} of {} runs finished, {} stopped or failed, {not_run} not started; {where_}",
            outcomes.len(),
            outcomes.len() - done - not_run
        ),
    }
}

/// Characters kept in a point's folder name; any other becomes `_`.
fn filesystem_safe(c: char) -> char {
    if c.is_ascii_alphanumeric() || "._=+-,".contains(c) {
        c
    } else {
        '_'
    }
}

/// A point's folder name from its assignments: `a.b=1__c.d=2`, with unsafe
/// characters replaced and very long names shortened by a hash.
pub fn point_name(assignments: &[(String, String)]) -> String {
    let name: String = assignments
        .iter()
        .map(|(k, v)| format!("{k}={v}"))
        .collect::<Vec<_>>()
        .join("__")
        .chars()
        .map(filesystem_safe)
        .collect();
    // File names are limited to 255 bytes on common filesystems.
    if name.len() > 200 {
        let hash = crate::run::provenance::sha256_hex(name.as_bytes());
        format!("{}~{}", &name[..180], &hash[..16])
    } else {
        name
    }
}

impl RunBase {
    /// The arguments of `pmsim run` for `point` writing into `out`.
    pub fn run_args(&self, point: &Point, out: &Path) -> Vec<String> {
        let mut args: Vec<String> = vec!["run".into(), "--mode".into(), self.mode.clone()];
        if let Some(p) = &self.preset {
            args.extend(["--preset".into(), p.clone()]);
        }
        if let Some(c) = &self.config {
            args.extend(["--config".into(), c.display().to_string()]);
        }
        if let Some(s) = &self.scene {
            args.extend(["--scene".into(), s.display().to_string()]);
        }
        for s in self.sets.iter().chain(&point.sets) {
            args.extend(["--set".into(), s.clone()]);
        }
        args.extend([
            "--out".into(),
            out.display().to_string(),
            "--quiet".into(),
            "--threads".into(),
            "1".into(),
        ]);
        args
    }
}

/// The pmsim binary running now, to start the points with.
pub fn pmsim_exe() -> Result<PathBuf, Error> {
    std::env::current_exe().map_err(|e| Error::Output {
        path: PathBuf::from("pmsim"),
        message: format!("cannot find the running pmsim binary: {e}"),
    })
}

/// `--jobs`, or one per core.
pub fn jobs_or_cores(jobs: Option<usize>) -> Result<usize, Error> {
    match jobs {
        Some(0) => Err(Error::Config {
            key: "--jobs".into(),
            message: "must be at least 1".into(),
        }),
        Some(n) if n > crate::run::setup::MAX_THREADS => Err(Error::Config {
            key: "--jobs".into(),
            message: format!(
                "must be at most {} (got {n}); each job is a pmsim process",
                crate::run::setup::MAX_THREADS
            ),
        }),
        Some(n) => Ok(n),
        None => Ok(std::thread::available_parallelism().map_or(1, |n| n.get())),
    }
}

/// Forget a point's earlier error, so that a folder's `error.txt` always
/// belongs to its latest run.
pub fn clear_error(point_dir: &Path) -> Result<(), Error> {
    let path = point_dir.join(ERROR_FILE);
    match std::fs::remove_file(&path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(Error::Output {
            path,
            message: e.to_string(),
        }),
        _ => Ok(()),
    }
}

fn run_one(exe: &Path, base: &RunBase, dir: &Path, point: &Point) -> Result<Outcome, Error> {
    let point_dir = dir.join(&point.name);
    clear_error(&point_dir)?;
    let result = Command::new(exe)
        .args(base.run_args(point, &point_dir))
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .and_then(wait_passing_interrupts);
    let (exit_code, message) = match result {
        Ok(o) if o.status.success() => return Ok(Outcome::Ok),
        Ok(o) => {
            let stderr = String::from_utf8_lossy(&o.stderr);
            // The error line, without notes such as an interrupt's.
            let message = stderr
                .lines()
                .find_map(|l| l.strip_prefix("pmsim: error: "))
                .unwrap_or(stderr.trim())
                .to_string();
            (o.status.code(), message)
        }
        Err(e) => (None, format!("cannot start {}: {e}", exe.display())),
    };
    output::create_dir(&point_dir)?;
    let code = exit_code.map_or("none (killed)".to_string(), |c| c.to_string());
    output::write_atomic(
        &point_dir.join(ERROR_FILE),
        format!("exit code {code}\n{message}\n").as_bytes(),
    )?;
    Ok(Outcome::Failed { exit_code, message })
}

/// Wait for a point's run, passing an interrupt of this process on to it
/// (a terminal's Ctrl-C reaches both; a `kill -INT` of the sweep only it).
fn wait_passing_interrupts(mut child: Child) -> std::io::Result<std::process::Output> {
    let mut stderr = child.stderr.take().expect("piped");
    // Read on the side, so a talkative run cannot fill the pipe and stall.
    let reader = std::thread::spawn(move || {
        let mut bytes = Vec::new();
        let _ = stderr.read_to_end(&mut bytes);
        bytes
    });
    let mut passed = false;
    let status = loop {
        if let Some(status) = child.try_wait()? {
            break status;
        }
        if !passed && interrupt::interrupted() {
            interrupt::forward(child.id());
            passed = true;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    };
    Ok(std::process::Output {
        status,
        stdout: Vec::new(),
        stderr: reader.join().unwrap_or_default(),
    })
}

/// Run every point into `dir/<name>/`, `jobs` at a time; the outcomes are
/// in the order of `points`, whatever order the runs finish in. Once
/// interrupted ([`interrupt::interrupted`]), no new point starts; those
/// not started are [`Outcome::NotRun`].
pub fn run_points(
    exe: &Path,
    base: &RunBase,
    dir: &Path,
    points: &[Point],
    jobs: usize,
) -> Result<Vec<Outcome>, Error> {
    let bar = ProgressBar::new(points.len() as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} [{bar:40}] {pos}/{len} runs, {elapsed} (eta {eta}) {msg}",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Result<Outcome, Error>>>> =
        Mutex::new(points.iter().map(|_| None).collect());
    std::thread::scope(|scope| {
        for _ in 0..jobs.min(points.len()) {
            scope.spawn(|| {
                loop {
                    if interrupt::interrupted() {
                        break;
                    }
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(point) = points.get(i) else { break };
                    let outcome = run_one(exe, base, dir, point);
                    bar.set_message(point.name.clone());
                    bar.inc(1);
                    results.lock().expect("no worker panics")[i] = Some(outcome);
                }
            });
        }
    });
    bar.finish_and_clear();
    results
        .into_inner()
        .expect("no worker panics")
        .into_iter()
        .map(|r| r.unwrap_or(Ok(Outcome::NotRun)))
        .collect()
}

/// Those of `points` that a resumed sweep or experiment runs again: all
/// but the points whose folder in `out` holds a complete report (no
/// `error.txt`) of this pmsim's format, `base`'s mode, and the
/// configuration and scene the point would run now (by their SHA-256 in
/// the report's provenance).
pub fn unfinished(base: &RunBase, out: &Path, points: Vec<Point>) -> Result<Vec<Point>, Error> {
    let scene = crate::run::setup::load_scene(base.scene.as_deref())?;
    let scene_sha256 =
        crate::run::provenance::Provenance::new(base.scene.as_deref(), None, None, "")?
            .scene
            .sha256;
    let done = |p: &Point| -> bool {
        let dir = out.join(&p.name);
        if dir.join(ERROR_FILE).exists() {
            return false;
        }
        let Ok(report) = super::read_report(&dir) else {
            return false;
        };
        let sets: Vec<String> = base.sets.iter().chain(&p.sets).cloned().collect();
        // A point whose configuration does not build runs, to fail as itself.
        let Ok(config) = crate::run::setup::build_config(
            &scene,
            base.preset.as_deref(),
            base.config.as_deref(),
            &sets,
        ) else {
            return false;
        };
        let config_sha256 = crate::run::provenance::sha256_hex(config.to_toml().as_bytes());
        let provenance = &report["provenance"];
        report["complete"] == Value::Bool(true)
            && report["schema_version"] == crate::run::report::SCHEMA_VERSION
            && report["mode"] == base.mode.as_str()
            && provenance["config_sha256"] == config_sha256.as_str()
            && provenance["scene"]["sha256"] == scene_sha256.as_str()
    };
    Ok(points.into_iter().filter(|p| !done(p)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn point_names_are_safe_and_deterministic() {
        let a = |k: &str, v: &str| (k.to_string(), v.to_string());
        assert_eq!(
            point_name(&[
                a("memory.photon_cache_kib", "64"),
                a("memory.dram_gbps", "12.8")
            ]),
            "memory.photon_cache_kib=64__memory.dram_gbps=12.8"
        );
        assert_eq!(point_name(&[a("sampling", "a/b c")]), "sampling=a_b_c");
        let long = point_name(&[a("k", &"x".repeat(300))]);
        assert_eq!(long.len(), 197);
        assert_eq!(long, point_name(&[a("k", &"x".repeat(300))]));
    }
}
