//! The seed's bandwidth experiments (`docs/results.md`), each one command:
//! `pmsim experiment NAME --out DIR`. An experiment is a grid of runs (one
//! `pmsim run` per point, as a sweep runs them), a table of what the paper
//! measured, and a plot. `--set` applies to every point after the
//! experiment's own settings, so a smaller version is one flag away.

mod equal_noise;
mod metrics;
mod results;
mod spec;

use std::path::{Path, PathBuf};

use crate::error::Error;
use crate::explore::read_report;
use crate::explore::runner::{self, Outcome, Point, RunBase, point_name};
use crate::output;
use metrics::Row;
pub(crate) use metrics::sram_bytes;
pub use metrics::sram_um2_per_bit;
use results::write_results;
pub use spec::names;
use spec::{REFERENCE, SCENE, spec};

#[derive(clap::Args)]
pub struct ExperimentArgs {
    /// Which experiment (see `docs/results.md`).
    #[arg(value_parser = clap::builder::PossibleValuesParser::new(names()))]
    pub name: String,
    /// The experiment's folder: one subfolder per run, results.md, NAME.svg.
    #[arg(long)]
    pub out: PathBuf,
    /// Runs at once (default: one per core).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Override one key for every run, after the experiment's own (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Run on this scene folder under `scenes/` (or `cornell`, the embedded
    /// box) instead of the experiment's own (not for `scenes`).
    #[arg(long)]
    pub scene: Option<String>,
    /// Skip the runs whose folder in --out already holds a complete report
    /// of the same configuration and scene (an experiment interrupted or
    /// killed part way goes on where it stopped).
    #[arg(long)]
    pub resume: bool,
}

impl ExperimentArgs {
    /// The command line as `results.md` quotes it.
    fn command_line(&self) -> String {
        let mut command = format!(
            "pmsim experiment {} --out {}",
            self.name,
            self.out.display()
        );
        if let Some(scene) = &self.scene {
            command += &format!(" --scene {scene}");
        }
        for s in &self.sets {
            command += &format!(" --set {s}");
        }
        command
    }
}

/// The scene.toml of a scene folder, or `None` for the embedded box.
fn scene_path(scene: &str) -> Option<PathBuf> {
    (scene != "cornell")
        .then(|| crate::run::setup::absolute(&Path::new("scenes").join(scene).join("scene.toml")))
}

/// Run experiment `args.name` and write its table and plot.
pub fn experiment(args: ExperimentArgs) -> Result<(), Error> {
    let mut spec = spec(&args.name);
    if let Some(scene) = &args.scene {
        let error = |message: String| Error::Config {
            key: "--scene".into(),
            message,
        };
        if spec.series.as_ref().is_some_and(|a| a.key == SCENE) {
            return Err(error(format!("`{}` runs its own scenes", spec.name)));
        }
        if let Some(path) = scene_path(scene)
            && !path.is_file()
        {
            return Err(error(format!(
                "no scene `{scene}`: {} does not exist (a folder name under scenes/, or cornell)",
                path.display()
            )));
        }
        spec.scene = scene.clone();
    }
    let jobs = runner::jobs_or_cores(args.jobs)?;
    let started = std::time::Instant::now();
    output::create_dir(&args.out)?;
    let out = crate::run::setup::absolute(&args.out);
    let series: Vec<Option<&str>> = match &spec.series {
        Some(s) => s.values.iter().map(|v| Some(v.as_str())).collect(),
        None => vec![None],
    };
    let scene_of = |s: Option<&str>| match (&spec.series, s) {
        (Some(a), Some(v)) if a.key == SCENE => v.to_string(),
        _ => spec.scene.clone(),
    };
    // One base per scene; the points of each run together.
    let mut rows: Vec<(String, Option<String>, String, String)> = Vec::new();
    let mut scenes: Vec<String> = Vec::new();
    for s in &series {
        for x in &spec.x.values {
            let mut assignments = vec![(spec.x.key.clone(), x.clone())];
            if let (Some(a), Some(v)) = (&spec.series, s) {
                match a.key.as_str() {
                    // A scene's points are named by it; a settings bundle's by its settings.
                    SCENE => assignments.push((a.key.clone(), v.to_string())),
                    _ => assignments.extend(a.assignments(v)),
                }
            }
            let scene = scene_of(*s);
            if !scenes.contains(&scene) {
                scenes.push(scene.clone());
            }
            rows.push((
                x.to_string(),
                s.map(str::to_string),
                scene,
                point_name(&assignments),
            ));
        }
    }
    let exe = runner::pmsim_exe()?;
    let mut failed = Vec::new();
    let mut outcomes = Vec::new();
    for scene in &scenes {
        let base = RunBase {
            mode: spec.mode.clone(),
            preset: spec.preset.clone(),
            config: None,
            scene: scene_path(scene),
            sets: spec
                .sets
                .iter()
                .map(|s| s.to_string())
                .chain(args.sets.iter().cloned())
                .collect(),
        };
        let points: Vec<Point> = rows
            .iter()
            .filter(|r| &r.2 == scene)
            .map(|(x, s, _, name)| {
                let mut sets = vec![format!("{}={x}", spec.x.key)];
                if let (Some(a), Some(v)) = (&spec.series, s) {
                    sets.extend(
                        a.assignments(v)
                            .into_iter()
                            .map(|(k, v)| format!("{k}={v}")),
                    );
                }
                Point {
                    name: name.clone(),
                    sets,
                }
            })
            .collect();
        let mut runs = Vec::new();
        if let Some(sets) = spec.reference.as_ref().filter(|_| **scene == spec.scene) {
            // Only its image is read, which every mode renders the same: the
            // functional renderer needs no read log (at 2048 rays and k = 1024
            // memory mode's is estimated at over 12 GiB).
            let reference = RunBase {
                mode: "functional".into(),
                ..base.clone()
            };
            let point = Point {
                name: REFERENCE.into(),
                sets: sets.iter().map(|s| s.to_string()).collect(),
            };
            runs.push((reference, vec![point]));
        }
        runs.push((base, points));
        for (base, points) in runs {
            let points = if args.resume {
                let all = points.len();
                let left = runner::unfinished(&base, &out, points)?;
                println!(
                    "resuming: {} of {all} runs are complete with the same configuration; {} to run",
                    all - left.len(),
                    left.len()
                );
                outcomes.extend(std::iter::repeat_n(Outcome::Ok, all - left.len()));
                left
            } else {
                points
            };
            for (p, o) in points
                .iter()
                .zip(runner::run_points(&exe, &base, &out, &points, jobs)?)
            {
                if let Outcome::Failed { message, .. } = &o {
                    failed.push(format!("{}: {message}", p.name));
                }
                outcomes.push(o);
            }
        }
    }
    if crate::interrupt::interrupted() {
        // Count the scenes' points never reached as not started.
        outcomes.resize(
            rows.len() + spec.reference.is_some() as usize,
            Outcome::NotRun,
        );
        return Err(runner::interrupted_error(
            &outcomes,
            &format!("no results.md written; the runs are in {}", out.display()),
        ));
    }
    if !failed.is_empty() {
        return Err(Error::Output {
            path: out.clone(),
            message: format!("{} runs failed: {}", failed.len(), failed.join("; ")),
        });
    }
    let rows: Vec<Row> = rows
        .into_iter()
        .map(|(x, series, scene, name)| {
            let dir = out.join(&name);
            Ok(Row {
                preset: spec.preset.clone(),
                x,
                series,
                scene,
                report: read_report(&dir)?,
                dir,
            })
        })
        .collect::<Result<_, Error>>()?;
    let markdown = write_results(&spec, &rows, &args.command_line(), &out)?;
    output::write_atomic(&out.join("results.md"), markdown.as_bytes())?;
    println!(
        "{}: {} runs in {:.0} s with {jobs} at once -> {}",
        spec.name,
        rows.len(),
        started.elapsed().as_secs_f64(),
        out.join("results.md").display()
    );
    Ok(())
}
