//! `pmsim sensitivity`: which resource to make bigger. A base run, then one
//! run per resource made twice as large (DRAM latency: halved), ranked by
//! how much frame time each saves, each with its new bottleneck. A change
//! the configuration refuses (say, more tiles in flight than the tile
//! memory holds) is a result ("invalid"), not a failure.

use std::path::{Path, PathBuf};

use super::runner::{self, BaseArgs, Outcome, Point};
use super::sweep::read_point;
use crate::config::key_name;
use crate::error::Error;
use crate::output;
use crate::table::{Cell, Table};

#[derive(clap::Args)]
pub struct SensitivityArgs {
    #[command(flatten)]
    pub base: BaseArgs,
    /// Output folder: base/, one folder per change, sensitivity.md and sensitivity.csv.
    #[arg(long)]
    pub out: PathBuf,
    /// Runs at once (default: one per core).
    #[arg(long)]
    pub jobs: Option<usize>,
}

/// How a resource is made larger.
#[derive(Clone, Copy)]
enum Change {
    Double,
    Halve,
}

/// The resources, in the order ties are listed.
const RESOURCES: &[(&str, Change)] = &[
    (key_name!(ray_caster.pipelines), Change::Double),
    (key_name!(ray_caster.rays_per_pipeline), Change::Double),
    (key_name!(gatherer.engines), Change::Double),
    (key_name!(gatherer.gathers_per_engine), Change::Double),
    (key_name!(memory.ray_cache_kib), Change::Double),
    (key_name!(memory.photon_cache_kib), Change::Double),
    (key_name!(memory.dram_gbps), Change::Double),
    (key_name!(memory.dram_latency_ns), Change::Halve),
    (key_name!(fifos.depth), Change::Double),
    (key_name!(controller.tiles_in_flight), Change::Double),
];

/// Keys that grow with a resource, because the resource cannot grow alone:
/// more tiles in flight need room for their records.
const COMPANIONS: &[(&str, &str)] = &[(
    key_name!(controller.tiles_in_flight),
    key_name!(controller.tile_memory_kib),
)];

/// The changed value as TOML, or None if the key is missing or not a number.
fn changed(value: &toml::Value, change: Change) -> Option<toml::Value> {
    Some(match (value, change) {
        (toml::Value::Integer(i), Change::Double) => toml::Value::Integer(i.checked_mul(2)?),
        (toml::Value::Integer(i), Change::Halve) => toml::Value::Integer(i / 2),
        (toml::Value::Float(f), Change::Double) => toml::Value::Float(f * 2.0),
        (toml::Value::Float(f), Change::Halve) => toml::Value::Float(f / 2.0),
        _ => return None,
    })
}

/// One row of the ranking.
struct Row {
    key: &'static str,
    base_value: String,
    new_value: String,
    /// `ok`, `invalid` (the configuration refused it) or `failed`.
    status: &'static str,
    frame_time_ms: Option<f64>,
    bottleneck: String,
    error: String,
}

pub fn sensitivity(args: SensitivityArgs) -> Result<(), Error> {
    let config = args.base.config()?;
    let scene = crate::run::setup::load_scene(args.base.scene.as_deref())?;
    crate::chip::check_config(&config, crate::limits::SceneSize::of(&scene))?;
    let values =
        crate::keys::flatten_toml(&toml::Table::try_from(&config).expect("config serialises"));
    let base_value = |key: &str| {
        values
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.clone())
    };
    let mut points = vec![Point {
        name: "base".into(),
        sets: vec![],
    }];
    let mut changes = Vec::new();
    for &(key, change) in RESOURCES {
        let old = base_value(key).ok_or_else(|| Error::Config {
            key: key.into(),
            message: "is not a configuration key any more; update explore::sensitivity::RESOURCES"
                .into(),
        })?;
        let new = changed(&old, change).ok_or_else(|| Error::Config {
            key: key.into(),
            message: format!("cannot be doubled or halved (value {old})"),
        })?;
        let assignment = (key.to_string(), new.to_string());
        let mut sets = vec![format!("{key}={new}")];
        let mut new_value = new.to_string();
        for &(_, companion) in COMPANIONS.iter().filter(|(k, _)| *k == key) {
            let grown = base_value(companion)
                .and_then(|v| changed(&v, change))
                .ok_or_else(|| Error::Config {
                    key: companion.into(),
                    message: "cannot grow with its resource".into(),
                })?;
            sets.push(format!("{companion}={grown}"));
            new_value.push_str(&format!(" (with {companion} = {grown})"));
        }
        points.push(Point {
            name: runner::point_name(std::slice::from_ref(&assignment)),
            sets,
        });
        changes.push((key, old.to_string(), new_value));
    }
    let out = crate::run::setup::absolute(&args.out);
    output::create_dir(&out)?;
    let base = args.base.run_base("timing");
    let jobs = runner::jobs_or_cores(args.jobs)?;
    let outcomes = runner::run_points(&runner::pmsim_exe()?, &base, &out, &points, jobs)?;
    if crate::interrupt::interrupted() {
        return Err(runner::interrupted_error(
            &outcomes,
            &format!("no ranking written; the runs are in {}", out.display()),
        ));
    }
    let base_point = read_point(&out, "base");
    let Some(base_report) = base_point.report.filter(|_| outcomes[0] == Outcome::Ok) else {
        return Err(Error::RunsFailed {
            failed: 1,
            total: points.len(),
            summary: out.join("base").join(runner::ERROR_FILE),
        });
    };
    let frame = |r: &serde_json::Value| r.get("frame_time_ms").and_then(|f| f.as_f64());
    let base_ms = frame(&base_report).unwrap_or(f64::NAN);
    let mut rows: Vec<Row> = changes
        .into_iter()
        .zip(points.iter().skip(1).zip(outcomes.iter().skip(1)))
        .map(|((key, base_value, new_value), (point, outcome))| {
            let result = read_point(&out, &point.name);
            let status = match outcome {
                Outcome::Ok if result.report.is_some() => "ok",
                Outcome::Failed {
                    exit_code: Some(2), ..
                } => "invalid",
                _ => "failed",
            };
            Row {
                key,
                base_value,
                new_value,
                status,
                frame_time_ms: result.report.as_ref().and_then(frame),
                bottleneck: result
                    .report
                    .as_ref()
                    .and_then(super::bottleneck_brief)
                    .unwrap_or_default(),
                error: result.error,
            }
        })
        .collect();
    // Fastest first; runs without a frame time after, in resource order (the sort is stable).
    rows.sort_by(|a, b| match (a.frame_time_ms, b.frame_time_ms) {
        (Some(x), Some(y)) => x.total_cmp(&y),
        (Some(_), None) => std::cmp::Ordering::Less,
        (None, Some(_)) => std::cmp::Ordering::Greater,
        (None, None) => std::cmp::Ordering::Equal,
    });
    let base_bottleneck = super::bottleneck_brief(&base_report).unwrap_or_default();
    let base_sentence = base_report
        .pointer("/bottleneck/summary")
        .and_then(|s| s.as_str())
        .unwrap_or("")
        .to_string();
    output::write_atomic(
        &out.join("sensitivity.csv"),
        &csv_bytes(base_ms, &base_bottleneck, &rows)?,
    )?;
    let md = markdown(&out, base_ms, &base_sentence, &rows);
    output::write_atomic(&out.join("sensitivity.md"), md.as_bytes())?;
    println!("base: {base_ms:.3} ms per frame; bottleneck: {base_bottleneck}");
    for (i, r) in rows.iter().enumerate() {
        println!("{:>2}. {}", i + 1, describe(base_ms, r));
    }
    println!("-> {}", out.join("sensitivity.md").display());
    let failed = rows.iter().filter(|r| r.status == "failed").count();
    if failed > 0 {
        return Err(Error::RunsFailed {
            failed,
            total: points.len(),
            summary: out.join("sensitivity.csv"),
        });
    }
    Ok(())
}

/// The change of frame time, negative when the change helps: `-12.3%`.
fn change_percent(base_ms: f64, ms: f64) -> f64 {
    100.0 * (ms / base_ms - 1.0)
}

fn describe(base_ms: f64, r: &Row) -> String {
    let what = format!("{} {} -> {}", r.key, r.base_value, r.new_value);
    match r.frame_time_ms {
        Some(ms) => format!(
            "{what}: {ms:.3} ms ({:+.1}%), bottleneck {}",
            change_percent(base_ms, ms),
            r.bottleneck
        ),
        None => format!("{what}: {} ({})", r.status, r.error),
    }
}

fn csv_bytes(base_ms: f64, base_bottleneck: &str, rows: &[Row]) -> Result<Vec<u8>, Error> {
    let error = |e: &dyn std::fmt::Display| Error::Output {
        path: PathBuf::from("sensitivity.csv"),
        message: e.to_string(),
    };
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record([
        "rank",
        "key",
        "base_value",
        "new_value",
        "status",
        "frame_time_ms",
        "speedup",
        "frame_time_change_percent",
        "bottleneck",
        "error",
    ])
    .map_err(|e| error(&e))?;
    w.write_record([
        "0",
        "base",
        "",
        "",
        "ok",
        &base_ms.to_string(),
        "1",
        "0",
        base_bottleneck,
        "",
    ])
    .map_err(|e| error(&e))?;
    for (i, r) in rows.iter().enumerate() {
        let (ms, speedup, change) = match r.frame_time_ms {
            Some(ms) => (
                ms.to_string(),
                (base_ms / ms).to_string(),
                change_percent(base_ms, ms).to_string(),
            ),
            None => Default::default(),
        };
        w.write_record([
            &(i + 1).to_string(),
            r.key,
            &r.base_value,
            &r.new_value,
            r.status,
            &ms,
            &speedup,
            &change,
            &r.bottleneck,
            &r.error,
        ])
        .map_err(|e| error(&e))?;
    }
    w.into_inner().map_err(|e| error(&e))
}

fn markdown(out: &Path, base_ms: f64, base_sentence: &str, rows: &[Row]) -> String {
    let mut s = String::from("# Sensitivity: which resource to make bigger\n\n");
    s += &format!(
        "Each resource made twice as large (`memory.dram_latency_ns` halved), one at a time, from the \
         base run in `base/` ({base_ms:.3} ms per frame). Its bottleneck, from `base/report.md`:\n\n> {base_sentence}\n\n"
    );
    let mut table = Table::new([
        "rank",
        "change",
        "frame time [ms]",
        "change of frame time",
        "speedup",
        "new bottleneck",
    ]);
    for (i, r) in rows.iter().enumerate() {
        let change = format!("`{}` {} → {}", r.key, r.base_value, r.new_value);
        match r.frame_time_ms {
            Some(ms) => table.row([
                (i + 1).to_string(),
                change,
                format!("{ms:.3}"),
                format!("{:+.1}%", change_percent(base_ms, ms)),
                format!("{:.3}x", base_ms / ms),
                r.bottleneck.clone(),
            ]),
            // A run that failed has no numbers: its status and its error.
            None => table.row([
                Cell::from((i + 1).to_string()),
                change.into(),
                r.status.into(),
                Cell::Blank,
                Cell::Blank,
                Cell::from(&r.error),
            ]),
        };
    }
    s += &table.markdown();
    s += &format!(
        "\nEvery run's outputs are in its folder under `{}`; the numbers are in `sensitivity.csv`. \
         Compare one with the base: `pmsim compare {0}/base {0}/<folder>`.\n",
        out.display()
    );
    s
}
