//! `pmsim sweep`: the cartesian product of configuration values, one run
//! per point, then `sweep.csv`, `summary.md` and plots built from the
//! point folders (`--collect` rebuilds them from folders other machines
//! wrote, after `--emit-jobs`).

mod charts;
mod grid;
mod points;
mod summary;

use std::path::{Path, PathBuf};

use super::runner::{self, BaseArgs, Point};
use crate::error::Error;
use crate::output;
use charts::write_plots;
pub use grid::{Axis, SWEEP_FILE, SweepFile, parse_axis};
pub use points::{PointResult, read_point, read_point_at};
pub use summary::CollectSummary;
pub(crate) use summary::TablePage;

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
        points = runner::unfinished(&file.base, &out, points)?;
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
