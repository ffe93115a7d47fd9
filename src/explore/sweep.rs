//! `pmsim sweep`: the cartesian product of configuration values, one run
//! per point, then `sweep.csv`, `summary.md` and plots built from the
//! point folders (`--collect` rebuilds them from folders other machines
//! wrote, after `--emit-jobs`).

use std::fmt::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::fields;
use super::plots::{self, Chart, Series};
use super::runner::{self, BaseArgs, ERROR_FILE, Point, RunBase};
use crate::error::Error;
use crate::output;

/// The grid and the shared arguments, as `sweep.toml` records them.
pub const SWEEP_FILE: &str = "sweep.toml";

#[derive(clap::Args)]
pub struct SweepArgs {
    /// A key and its values, e.g. `--grid memory.photon_cache_kib=64,128,256`
    /// (repeatable; the sweep runs every combination).
    #[arg(
        long = "grid",
        value_name = "KEY=V1,V2,...",
        required_unless_present = "collect"
    )]
    pub grids: Vec<String>,
    #[command(flatten)]
    pub base: BaseArgs,
    #[arg(long, value_parser = ["timing", "functional", "memory"], default_value = "timing")]
    pub mode: String,
    /// The sweep's folder: one subfolder per point, sweep.csv, summary.md, plots/.
    #[arg(long, required_unless_present = "collect")]
    pub out: Option<PathBuf>,
    /// Runs at once (default: one per core).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Write one `pmsim run` command line per point to FILE and run nothing.
    #[arg(long, value_name = "FILE", conflicts_with = "collect")]
    pub emit_jobs: Option<PathBuf>,
    /// Skip the points whose folder already holds a complete report of the
    /// same mode, configuration (`provenance.config_sha256`) and scene: run
    /// only the rest (the missing, failed, stopped and changed ones).
    #[arg(long, conflicts_with = "collect")]
    pub resume: bool,
    /// Build sweep.csv, summary.md and the plots from the point folders of DIR.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["grids", "out", "preset", "config", "sets", "scene", "jobs"])]
    pub collect: Option<PathBuf>,
}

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

    fn read(dir: &Path) -> Result<SweepFile, Error> {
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

/// Check the grid and the shared configuration before starting any run,
/// so that a typo fails once, not once per point.
fn plan(args: &SweepArgs) -> Result<SweepFile, Error> {
    let grid = args
        .grids
        .iter()
        .map(|g| parse_axis(g))
        .collect::<Result<Vec<_>, _>>()?;
    for (i, axis) in grid.iter().enumerate() {
        if grid[..i].iter().any(|a| a.key == axis.key) {
            return Err(Error::Config {
                key: axis.key.clone(),
                message: "is swept by two --grid options".into(),
            });
        }
    }
    let base = args.base.config()?;
    let file = SweepFile {
        base: args.base.run_base(&args.mode),
        grid,
    };
    // Counted before any point is made: a grid's points grow as a product.
    let limit = base.limits.max_points as u64;
    match file.point_count() {
        Some(n) if n <= limit => {}
        n => {
            let counts: Vec<String> = file
                .grid
                .iter()
                .map(|a| a.values.len().to_string())
                .collect();
            return Err(Error::Config {
                key: "limits.max_points".into(),
                message: format!(
                    "the grid has {} points ({}), more than limits.max_points = {limit}; sweep \
                     fewer values, or raise limits.max_points (at most {})",
                    n.map_or("over 2^64".to_string(), |n| n.to_string()),
                    counts.join(" x "),
                    crate::limits::MAX_POINTS_CEILING
                ),
            });
        }
    }
    let mut names = std::collections::HashSet::new();
    for (p, _) in file.points() {
        if !names.insert(p.name.clone()) {
            return Err(Error::Config {
                key: "--grid".into(),
                message: format!("two points share the folder name `{}`", p.name),
            });
        }
    }
    // Each point's memory and trace estimates, before any point runs.
    let points: Vec<Point> = file.points().into_iter().map(|(p, _)| p).collect();
    let (b, named) = (&file.base, points.iter().map(|p| (&*p.name, &p.sets[..])));
    let (preset, config) = (b.preset.as_deref(), b.config.as_deref());
    crate::limits::check_sweep(&b.mode, b.scene.as_deref(), preset, config, &b.sets, named)?;
    Ok(file)
}

/// `pmsim sweep`.
pub fn sweep(args: SweepArgs) -> Result<(), Error> {
    if let Some(dir) = &args.collect {
        let summary = collect(dir)?;
        println!("{}", summary.describe(dir));
        return summary.into_result(dir);
    }
    let out = args
        .out
        .as_deref()
        .expect("clap requires --out without --collect");
    let planning = crate::interrupt::Abandon::new(format!(
        "while planning the sweep; nothing written to {}",
        out.display()
    ));
    let file = plan(&args)?;
    drop(planning);
    let jobs = runner::jobs_or_cores(args.jobs)?;
    if let Some(path) = &args.emit_jobs {
        output::check_writable(path)?;
    }
    output::create_dir(out)?;
    let out = crate::run::setup::absolute(out);
    let text = format!(
        "# Written by `pmsim sweep`; `pmsim sweep --collect` reads it.\n{}",
        toml::to_string(&file).expect("sweep file serialises")
    );
    output::write_atomic(&out.join(SWEEP_FILE), text.as_bytes())?;
    let mut points: Vec<Point> = file.points().into_iter().map(|(p, _)| p).collect();
    if args.resume {
        let all = points.len();
        points = points_to_resume(&file, &out, points)?;
        println!(
            "resuming: {} of {all} points are complete with the same configuration; {} to run",
            all - points.len(),
            points.len()
        );
    }
    let exe = runner::pmsim_exe()?;
    if let Some(jobs_file) = &args.emit_jobs {
        let mut lines = String::new();
        for p in &points {
            if crate::interrupt::interrupted() {
                return Err(Error::Interrupted {
                    what: format!(
                        "while writing the job lines; {} not written",
                        jobs_file.display()
                    ),
                });
            }
            runner::clear_error(&out.join(&p.name))?;
            let mut command = vec![exe.display().to_string()];
            command.extend(file.base.run_args(p, &out.join(&p.name)));
            lines.push_str(&crate::run::provenance::shell_join(&command));
            lines.push('\n');
        }
        output::write_atomic(jobs_file, lines.as_bytes())?;
        println!(
            "wrote {} command lines to {}; run them (e.g. `parallel < {}`), then `pmsim sweep --collect {}`",
            points.len(),
            jobs_file.display(),
            jobs_file.display(),
            out.display()
        );
        return Ok(());
    }
    let outcomes = runner::run_points(&exe, &file.base, &out, &points, jobs)?;
    let summary = collect(&out)?;
    println!("{}", summary.describe(&out));
    if crate::interrupt::interrupted() {
        return Err(runner::interrupted_error(
            &outcomes,
            &format!(
                "{} marks each point's status (stopped: interrupted; missing: not started); \
                 run the same command again to finish",
                out.join("sweep.csv").display()
            ),
        ));
    }
    summary.into_result(&out)
}

/// Those of `points` that `--resume` runs again: all but the points whose
/// folder in `out` holds a complete report (no `error.txt`) of this pmsim's
/// format, the sweep's mode, and the configuration and scene the point
/// would run now (by their SHA-256 in the report's provenance).
fn points_to_resume(file: &SweepFile, out: &Path, points: Vec<Point>) -> Result<Vec<Point>, Error> {
    let base = &file.base;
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
        if let Ok(report) = super::read_report(point_dir)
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
    match super::read_report(point_dir) {
        Ok(report) => result("ok", String::new(), Some(report)),
        Err(e) => result("failed", e.to_string(), None),
    }
}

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

    fn count(&self, status: &str) -> usize {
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

/// The text columns of the bottleneck, after the numbers: `bottleneck.` and
/// the report's field.
const BOTTLENECK_FIELDS: [&str; 6] = ["chip", "unit", "kind", "state", "fraction", "summary"];

/// The metric columns: every sweep metric any point reports, by group, and
/// within a group in the order they first appear (so a point with more
/// chips adds its units after the others').
fn metric_keys(points: &[PointResult]) -> Vec<String> {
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

fn metric(point: &PointResult, key: &str) -> Option<serde_json::Number> {
    let report = point.report.as_ref()?;
    fields::numbers(report)
        .into_iter()
        .find(|(k, _)| k == key)
        .map(|(_, n)| n)
}

/// Build `sweep.csv`, `summary.md` and `plots/` from the folders of `dir`.
pub fn collect(dir: &Path) -> Result<CollectSummary, Error> {
    let file = SweepFile::read(dir)?;
    let points: Vec<PointResult> = file
        .points()
        .into_iter()
        .map(|(p, assignments)| PointResult {
            assignments,
            ..read_point(dir, &p.name)
        })
        .collect();
    let keys: Vec<String> = file.grid.iter().map(|a| a.key.clone()).collect();
    let plots = write_plots(dir, &file, &points)?;
    let summary = CollectSummary::new(points);
    let heading = format!("Sweep of {}", keys.join(" × "));
    let b = &file.base;
    let about = format!(
        "{} mode, scene `{}`, preset `{}`{}{}",
        b.mode,
        b.scene
            .as_ref()
            .map_or("embedded Cornell box".into(), |p| p.display().to_string()),
        b.preset.as_deref().unwrap_or("none"),
        b.config
            .as_ref()
            .map_or(String::new(), |p| format!(", config `{}`", p.display())),
        if b.sets.is_empty() {
            String::new()
        } else {
            format!(", `--set {}`", b.sets.join(" --set "))
        },
    );
    let rebuild = format!("pmsim sweep --collect {}", dir.display());
    let page = TablePage {
        name_column: false,
        keys,
        heading,
        about,
        rebuild,
    };
    summary.write_tables(dir, &page, &plots)?;
    Ok(summary)
}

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

/// A plot of the summary: its file under `plots/` and what it shows.
pub(crate) struct PlotFile {
    axis: String,
    file: String,
    caption: String,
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
fn write_plots(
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
            .map_or(String::new(), |(_, v)| v.replace('|', "\\|"))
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
    let _ = writeln!(
        s,
        "| {} |\n|{}",
        header.join(" | "),
        "---|".repeat(header.len())
    );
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
                .and_then(super::bottleneck_brief)
                .unwrap_or_default()
        } else {
            p.error.replace('|', "\\|")
        });
        let _ = writeln!(s, "| {} |", row.join(" | "));
    }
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
