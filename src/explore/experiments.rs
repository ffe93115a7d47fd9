//! The seed's bandwidth experiments (`docs/results.md`), each one command:
//! `pmsim experiment NAME --out DIR`. An experiment is a grid of runs (one
//! `pmsim run` per point, as a sweep runs them), a table of what the paper
//! measured, and a plot. `--set` applies to every point after the
//! experiment's own settings, so a smaller version is one flag away.

use std::fmt::Write;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use serde_json::Value;

use crate::error::Error;
use crate::explore::plots::{self, Chart, Series};
use crate::explore::read_report;
use crate::explore::runner::{self, Outcome, Point, RunBase, point_name};
use crate::output;
use crate::table::Table;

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
}

/// The experiments' names, in the order of `experiments.toml`, taken from
/// its `name = "..."` lines without parsing it: clap asks for them on every
/// command, and parsing the file there would change the allocator's state
/// before every run (a test holds them equal to the parsed experiments').
pub fn names() -> Vec<&'static str> {
    EXPERIMENTS_TOML
        .lines()
        .filter_map(|l| l.strip_prefix("name = \"")?.strip_suffix('"'))
        .collect()
}

/// What a table column or the plotted value reads from a run; named in
/// `experiments.toml` in kebab case (`photon-dram`).
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case")]
enum Metric {
    /// [bytes] Photon-map (kd nodes + records) bytes that reached DRAM.
    PhotonDram,
    /// [bytes] Photon-map bytes the algorithm asked for.
    PhotonDemand,
    /// [bytes/gather] Photon-map DRAM bytes per photon gather.
    DramPerGather,
    /// [bytes/gather] Photon-map demand bytes per photon gather.
    DemandPerGather,
    /// The first row's photon-map DRAM bytes over this row's.
    ReductionVsFirst,
    /// This row's photon-map demand (raw) bytes over its DRAM bytes: the
    /// papers' "reduction under raw".
    ReductionVsRaw,
    /// [bytes] Peak of the direction-binned rays plus the peak of the
    /// hashed queues (`reorder_storage`, functional and memory modes), plus
    /// the gathers the Hilbert order holds.
    ReorderStoragePeak,
    FrameTimeMs,
    /// [GB/s] Achieved DRAM bandwidth (timing mode).
    AchievedGbps,
    /// Busy fraction of the photon gatherer (timing mode, chip 0).
    GathererBusy,
    /// Frames per second: 1000 / frame time in ms.
    FramesPerSecond,
    /// [bytes] On-chip SRAM of one chip: its caches plus every unit's
    /// memory (the controller's tile memory; the photon gatherer's queues
    /// and contexts; the ray caster's contexts) at its capacity.
    SramBytes,
    /// [mm^2] [`Metric::SramBytes`] at the preset's SRAM density
    /// ([`sram_um2_per_bit`]).
    SramAreaMm2,
    IndirectGathers,
    /// Hit rate of the photon cache (chip 0 in timing mode).
    PhotonCacheHitRate,
    /// Hit rate of the ray cache (chip 0 in timing mode).
    RayCacheHitRate,
    /// Hit points that final-gather (irradiance records).
    Records,
    /// Relative L1 error of 8x8-block luminance against the scene's
    /// 64x64 Mitsuba reference.
    ImageError,
    /// Relative L1 of pixel luminance against the experiment's own
    /// converged run ([`Spec::reference`]): the estimator's noise, without
    /// the photon map's bias, which both share.
    Noise,
}

impl Metric {
    fn label(self) -> &'static str {
        match self {
            Metric::PhotonDram => "photon-map DRAM bytes",
            Metric::PhotonDemand => "photon-map demand bytes",
            Metric::DramPerGather => "DRAM bytes per gather",
            Metric::DemandPerGather => "demand bytes per gather",
            Metric::ReductionVsFirst => "reduction vs first row",
            Metric::ReductionVsRaw => "reduction vs raw",
            Metric::ReorderStoragePeak => "reorder storage peak (bins + queues + held)",
            Metric::FrameTimeMs => "frame time (ms)",
            Metric::AchievedGbps => "achieved DRAM GB/s",
            Metric::GathererBusy => "photon gatherer busy",
            Metric::FramesPerSecond => "frames per second",
            Metric::SramBytes => "on-chip SRAM per chip",
            Metric::SramAreaMm2 => "SRAM area per chip (mm²)",
            Metric::IndirectGathers => "indirect gathers",
            Metric::PhotonCacheHitRate => "photon cache hit rate",
            Metric::RayCacheHitRate => "ray cache hit rate",
            Metric::Records => "irradiance records",
            Metric::ImageError => "image error (block L1)",
            Metric::Noise => "noise (pixel L1 vs converged)",
        }
    }
}

/// An axis of the grid: a configuration key and its values. The key
/// `scene` names a scene folder under `scenes/` (`cornell` is the embedded one);
/// the key [`SETTINGS`] makes each value a space-separated list of
/// `KEY=VALUE` settings.
#[derive(Clone, Debug)]
struct Axis {
    key: String,
    values: Vec<String>,
}

/// The key of an axis whose values are bundles of settings.
const SETTINGS: &str = "settings";
/// The key of an axis whose values are scene folders.
const SCENE: &str = "scene";

impl Axis {
    /// The configuration assignments of `value` (none for a scene).
    fn assignments(&self, value: &str) -> Vec<(String, String)> {
        match self.key.as_str() {
            SCENE => Vec::new(),
            SETTINGS => value
                .split_whitespace()
                .map(|s| {
                    let (k, v) = s
                        .split_once('=')
                        .expect("a settings axis value is KEY=VALUE (checked at load)");
                    (k.to_string(), v.to_string())
                })
                .collect(),
            key => vec![(key.to_string(), value.to_string())],
        }
    }
}

/// One experiment, as `experiments.toml` declares it (the keys are
/// explained at the top of that file).
#[derive(Clone, Debug)]
struct Spec {
    name: String,
    question: String,
    mode: String,
    /// The chip preset every run starts from (`None`: the defaults, which are era2007's).
    preset: Option<String>,
    /// Scene folder under `scenes/`, or `cornell` for the embedded box.
    scene: String,
    sets: Vec<String>,
    x: Axis,
    x_log: bool,
    series: Option<Axis>,
    y: Metric,
    y_log: bool,
    columns: Vec<Metric>,
    /// The settings of one more run, `reference/`, that [`Metric::Noise`]
    /// measures against.
    reference: Option<Vec<String>>,
    /// The series whose rays every other series' noise is matched with in
    /// a second table ([`equal_noise_table`]; `x` is `final_gather.rays`).
    equal_noise: Option<String>,
}

/// The folder of an experiment's reference run ([`Spec::reference`]).
const REFERENCE: &str = "reference";

/// The experiments, in the order `pmsim experiment --help` lists them.
const EXPERIMENTS_TOML: &str = include_str!("experiments.toml");

/// An axis as written: its values may be left out for an enum key.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct AxisEntry {
    key: String,
    values: Option<Vec<String>>,
}

/// An experiment as written, once its `base` is merged in.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SpecEntry {
    name: String,
    question: String,
    mode: String,
    preset: Option<String>,
    #[serde(default = "cornell")]
    scene: String,
    #[serde(default)]
    sets: Vec<String>,
    x: AxisEntry,
    #[serde(default)]
    x_log: bool,
    series: Option<AxisEntry>,
    y: Metric,
    #[serde(default)]
    y_log: bool,
    columns: Vec<Metric>,
    reference: Option<Vec<String>>,
    equal_noise: Option<String>,
}

fn cornell() -> String {
    "cornell".into()
}

impl AxisEntry {
    /// The axis, with an enum key's values taken from the key registry
    /// when they are left out.
    fn resolve(self) -> Result<Axis, String> {
        let values = match self.values {
            Some(values) => values,
            None => match crate::config::registry::find(&self.key).map(|k| k.allowed) {
                Some(crate::config::registry::Allowed::OneOf(names)) => {
                    names.iter().map(|n| n.to_string()).collect()
                }
                _ => {
                    return Err(format!(
                        "axis `{}` needs `values` (only an enum key has them all by default)",
                        self.key
                    ));
                }
            },
        };
        if self.key == SETTINGS
            && let Some(v) = values
                .iter()
                .find(|v| v.split_whitespace().any(|s| !s.contains('=')))
        {
            return Err(format!(
                "a `settings` value is a space-separated list of KEY=VALUE: `{v}`"
            ));
        }
        Ok(Axis {
            key: self.key,
            values,
        })
    }
}

impl SpecEntry {
    fn resolve(self) -> Result<Spec, String> {
        Ok(Spec {
            name: self.name,
            question: self.question,
            mode: self.mode,
            preset: self.preset,
            scene: self.scene,
            sets: self.sets,
            x: self.x.resolve()?,
            x_log: self.x_log,
            series: self.series.map(AxisEntry::resolve).transpose()?,
            y: self.y,
            y_log: self.y_log,
            columns: self.columns,
            reference: self.reference,
            equal_noise: self.equal_noise,
        })
    }
}

/// The experiments of `text` (an `experiments.toml`), in its order; `Err`
/// names the experiment (by its place when it has no name) and what is wrong.
fn load(text: &str) -> Result<Vec<Spec>, String> {
    #[derive(Deserialize)]
    #[serde(deny_unknown_fields)]
    struct File {
        experiment: Vec<toml::Table>,
    }
    let file: File = toml::from_str(text).map_err(|e| e.to_string())?;
    let mut merged: Vec<(String, toml::Table)> = Vec::new();
    let mut specs = Vec::new();
    for (i, mut own) in file.experiment.into_iter().enumerate() {
        let Some(name) = own.get("name").and_then(|n| n.as_str()).map(str::to_string) else {
            return Err(format!("experiment {} has no `name`", i + 1));
        };
        let error = |message: String| format!("experiment `{name}`: {message}");
        if merged.iter().any(|(n, _)| *n == name) {
            return Err(error("declared twice".into()));
        }
        // The base's keys, then the experiment's own in their place.
        let mut table = match own.remove("base") {
            None => toml::Table::new(),
            Some(base) => {
                let base = base.as_str().unwrap_or_default();
                merged
                    .iter()
                    .find(|(n, _)| n == base)
                    .map(|(_, t)| t.clone())
                    .ok_or_else(|| error(format!("base `{base}` is no experiment above it")))?
            }
        };
        table.extend(own);
        let entry: SpecEntry = toml::Value::Table(table.clone())
            .try_into()
            .map_err(|e: toml::de::Error| error(e.message().to_string()))?;
        specs.push(entry.resolve().map_err(error)?);
        merged.push((name, table));
    }
    Ok(specs)
}

/// The embedded experiments (a test loads them, so this cannot fail in a
/// released build).
fn catalog() -> &'static [Spec] {
    static CATALOG: std::sync::LazyLock<Vec<Spec>> = std::sync::LazyLock::new(|| {
        load(EXPERIMENTS_TOML).unwrap_or_else(|e| panic!("src/explore/experiments.toml: {e}"))
    });
    &CATALOG
}

/// Experiment `name`, which clap has checked.
fn spec(name: &str) -> Spec {
    catalog()
        .iter()
        .find(|s| s.name == name)
        .cloned()
        .expect("clap checks the name")
}

/// The scene.toml of a scene folder, or `None` for the embedded box.
fn scene_path(scene: &str) -> Option<PathBuf> {
    (scene != "cornell")
        .then(|| crate::run::setup::absolute(&Path::new("scenes").join(scene).join("scene.toml")))
}

fn number(report: &Value, path: &[&str]) -> f64 {
    let mut v = report;
    for p in path {
        v = &v[*p];
    }
    v.as_f64().unwrap_or(f64::NAN)
}

fn photon_bytes(report: &Value, section: &[&str]) -> f64 {
    let at = |kind| {
        let mut path = section.to_vec();
        path.push(kind);
        number(report, &path)
    };
    at("kd_node") + at("photon_record")
}

fn gathers(report: &Value) -> f64 {
    ["caustic_gathers", "importance_gathers", "indirect_gathers"]
        .iter()
        .map(|k| number(report, &["work", k]))
        .sum()
}

/// The block error of a run's image against its scene's 64x64 reference.
fn image_error(dir: &Path, scene: &str) -> Result<f64, Error> {
    let (w, h, image) = output::read_exr(&dir.join("image.exr"))?;
    let reference = Path::new("scenes").join(scene).join("reference_64.exr");
    let (rw, rh, r) = output::read_exr(&reference)?;
    if (w, h) != (rw, rh) {
        return Err(Error::Output {
            path: dir.join("image.exr"),
            message: format!("is {w}x{h}; the error needs the reference's {rw}x{rh}"),
        });
    }
    Ok(crate::compare::compare(w, h, &image, &r, 8).block_relative_l1)
}

/// One finished point.
struct Row {
    preset: Option<String>,
    x: String,
    series: Option<String>,
    scene: String,
    report: Value,
    dir: PathBuf,
}

/// Pixel-luminance L1 of a run's image against the reference run's.
fn noise(dir: &Path, reference: &Path) -> Result<f64, Error> {
    let (w, h, image) = output::read_exr(&dir.join("image.exr"))?;
    let (_, _, r) = output::read_exr(&reference.join("image.exr"))?;
    Ok(crate::compare::compare(w, h, &image, &r, 1).block_relative_l1)
}

/// [µm² per bit] SRAM macro area per bit for a preset: the published 6T
/// bitcell over an array efficiency of 0.65 (bitcells are about two
/// thirds of a macro; the rest is decoders, sense amplifiers, redundancy;
/// an assumption). era2007 (90 nm): Intel's 1.0 µm² cell (Thompson et al.,
/// IEDM 2002). modern (5 nm-class): TSMC N5's 0.021 µm² high-density cell
/// (Yeap et al., IEDM 2019).
pub fn sram_um2_per_bit(preset: Option<&str>) -> f64 {
    const ARRAY_EFFICIENCY: f64 = 0.65;
    let cell = match preset {
        Some("modern") => 0.021,
        _ => 1.0,
    };
    cell / ARRAY_EFFICIENCY
}

/// Hit rate of cache `name` (chip 0's in a timing report).
fn cache_hit_rate(r: &Value, name: &str) -> f64 {
    r["caches"]
        .as_array()
        .and_then(|cs| {
            cs.iter()
                .find(|c| c["name"] == name && c["chip"].as_u64().unwrap_or(0) == 0)
        })
        .and_then(|c| c["hit_rate"].as_f64())
        .unwrap_or(f64::NAN)
}

/// [bytes] On-chip SRAM of chip 0 of a timing report: caches plus unit buffers.
pub(crate) fn sram_bytes(r: &Value) -> f64 {
    let chip0 = |v: &Value| v["chip"].as_u64().unwrap_or(0) == 0;
    let caches: f64 = r["caches"]
        .as_array()
        .map(|cs| {
            cs.iter()
                .filter(|c| chip0(c))
                .map(|c| c["size_kib"].as_f64().unwrap_or(0.0) * 1024.0)
                .sum()
        })
        .unwrap_or(f64::NAN);
    let buffers: f64 = r["storage"]
        .as_array()
        .map(|us| {
            us.iter()
                .filter(|u| chip0(u))
                .map(|u| {
                    // The unit's memory (the controller's tile memory), else
                    // its buffers' bounds, else what they held at their peak.
                    u["capacity_bytes"].as_f64().unwrap_or_else(|| {
                        u["buffers"]
                            .as_array()
                            .map(|bs| {
                                bs.iter()
                                    .map(|b| {
                                        b["capacity_bytes"]
                                            .as_f64()
                                            .or_else(|| b["peak_bytes"].as_f64())
                                            .unwrap_or(0.0)
                                    })
                                    .sum()
                            })
                            .unwrap_or(0.0)
                    })
                })
                .sum()
        })
        .unwrap_or(f64::NAN);
    caches + buffers
}

fn value(m: Metric, row: &Row, first: &Row, reference: &Path) -> Result<f64, Error> {
    let r = &row.report;
    Ok(match m {
        Metric::PhotonDram => photon_bytes(r, &["dram", "bytes_by_kind"]),
        Metric::PhotonDemand => photon_bytes(r, &["demand_bytes_by_kind"]),
        Metric::DramPerGather => photon_bytes(r, &["dram", "bytes_by_kind"]) / gathers(r),
        Metric::DemandPerGather => number(r, &["demand_bytes_per_gather"]),
        Metric::ReductionVsFirst => {
            photon_bytes(&first.report, &["dram", "bytes_by_kind"])
                / photon_bytes(r, &["dram", "bytes_by_kind"])
        }
        Metric::ReductionVsRaw => {
            photon_bytes(r, &["demand_bytes_by_kind"]) / photon_bytes(r, &["dram", "bytes_by_kind"])
        }
        Metric::ReorderStoragePeak => {
            let peak = |buffer: &str| number(r, &["reorder_storage", buffer, "peak_bytes"]);
            peak("binned_rays") + peak("hash_queues") + number(r, &["held_gather_bytes"]).max(0.0)
        }
        Metric::FrameTimeMs => number(r, &["frame_time_ms"]),
        Metric::AchievedGbps => number(r, &["dram", "achieved_gbps"]),
        Metric::FramesPerSecond => 1000.0 / number(r, &["frame_time_ms"]),
        Metric::SramBytes => sram_bytes(r),
        Metric::SramAreaMm2 => sram_bytes(r) * 8.0 * sram_um2_per_bit(row.preset.as_deref()) / 1e6,
        Metric::GathererBusy => r["units"]
            .as_array()
            .and_then(|u| {
                u.iter()
                    .find(|u| u["name"] == "photon_gatherer" && u["chip"].as_u64() == Some(0))
            })
            .and_then(|u| u["busy"].as_f64())
            .unwrap_or(f64::NAN),
        Metric::IndirectGathers => number(r, &["work", "indirect_gathers"]),
        Metric::PhotonCacheHitRate => cache_hit_rate(r, "photon_cache"),
        Metric::RayCacheHitRate => cache_hit_rate(r, "ray_cache"),
        Metric::Records => number(r, &["work", "irradiance_records"]),
        Metric::ImageError => image_error(&row.dir, &row.scene)?,
        Metric::Noise => noise(&row.dir, reference)?,
    })
}

/// `(x, y)` points sorted by `x`, at `at`: linear interpolation between
/// the two points around it, or beyond the ends along the nearest two;
/// with `true` when it extrapolated.
fn interpolate(points: &[(f64, f64)], at: f64) -> (f64, bool) {
    let n = points.len();
    if n == 1 {
        return (points[0].1, at != points[0].0);
    }
    let i = points
        .windows(2)
        .position(|w| at <= w[1].0)
        .unwrap_or(n - 2);
    let ((x0, y0), (x1, y1)) = (points[i], points[i + 1]);
    let outside = at < points[0].0 || at > points[n - 1].0;
    (y0 + (y1 - y0) * (at - x0) / (x1 - x0), outside)
}

/// [rays] The rays at which `baseline` (its `(rays, noise)` points, by
/// rays) reaches `noise`: log-log interpolation between the two points
/// around it; beyond its range, the least-squares power law of all its
/// points (with `true`).
fn rays_for_noise(baseline: &[(f64, f64)], noise: f64) -> (f64, bool) {
    let logs: Vec<(f64, f64)> = baseline.iter().map(|&(r, n)| (n.ln(), r.ln())).collect();
    let target = noise.ln();
    for w in logs.windows(2) {
        let ((n0, r0), (n1, r1)) = (w[0], w[1]);
        if (n1..=n0).contains(&target) || (n0..=n1).contains(&target) {
            let t = if n0 == n1 {
                0.0
            } else {
                (target - n0) / (n1 - n0)
            };
            return ((r0 + t * (r1 - r0)).exp(), false);
        }
    }
    // log noise = a + b log rays, fitted.
    let m = logs.len() as f64;
    let (sr, sn) = logs
        .iter()
        .fold((0.0, 0.0), |(a, b), &(n, r)| (a + r, b + n));
    let (mr, mn) = (sr / m, sn / m);
    let (cov, var) = logs.iter().fold((0.0, 0.0), |(c, v), &(n, r)| {
        (c + (r - mr) * (n - mn), v + (r - mr) * (r - mr))
    });
    let b = cov / var;
    (((target - mn) / b + mr).exp(), true)
}

/// The second table of a noise experiment: for every point of the other
/// series, the rays `baseline` needs for the same noise and the factor of
/// rays and photon-map bytes that saves (`*`: outside the baseline's
/// measured rays, extrapolated).
fn equal_noise_table(
    spec: &Spec,
    baseline: &str,
    rows: &[Row],
    reference: &Path,
) -> Result<String, Error> {
    let first = &rows[0];
    let point = |row: &Row| -> Result<(f64, f64, f64, f64), Error> {
        Ok((
            row.x.parse::<f64>().unwrap_or(f64::NAN),
            value(Metric::Noise, row, first, reference)?,
            value(Metric::PhotonDram, row, first, reference)?,
            value(Metric::PhotonDemand, row, first, reference)?,
        ))
    };
    let mut base = Vec::new();
    for row in rows
        .iter()
        .filter(|r| r.series.as_deref() == Some(baseline))
    {
        base.push(point(row)?);
    }
    base.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut md = String::new();
    if base.len() < 2 {
        return Ok(md);
    }
    let noise: Vec<(f64, f64)> = base.iter().map(|p| (p.0, p.1)).collect();
    let dram: Vec<(f64, f64)> = base.iter().map(|p| (p.0, p.2)).collect();
    let demand: Vec<(f64, f64)> = base.iter().map(|p| (p.0, p.3)).collect();
    md += &format!(
        "\nFor the same noise as `{baseline}`: the rays `{baseline}` needs (log-log \
         interpolation between its points; `*`: beyond its measured rays, along its fitted \
         power law) and how many times the rays, the photon-map DRAM bytes and the demand \
         bytes that is of the row's own (its bytes interpolated linearly in rays).\n\n"
    );
    let series = spec.series.as_ref().map_or("series", |a| a.key.as_str());
    let mut table = Table::new([
        series.to_string(),
        spec.x.key.to_string(),
        "noise".into(),
        format!("`{baseline}` rays for the same noise"),
        "rays saved".into(),
        "DRAM bytes saved".into(),
        "demand bytes saved".into(),
    ]);
    for row in rows
        .iter()
        .filter(|r| r.series.as_deref() != Some(baseline))
    {
        let (rays, n, d, q) = point(row)?;
        let (r_b, far) = rays_for_noise(&noise, n);
        let (d_b, far_d) = interpolate(&dram, r_b);
        let (q_b, _) = interpolate(&demand, r_b);
        let mark = if far || far_d { "*" } else { "" };
        table.row([
            row.series.as_deref().unwrap_or("-").to_string(),
            rays.to_string(),
            format!("{n:.4}"),
            format!("{r_b:.0}{mark}"),
            format!("{:.2}x{mark}", r_b / rays),
            format!("{:.2}x{mark}", d_b / d),
            format!("{:.2}x{mark}", q_b / q),
        ]);
    }
    md += &table.markdown();
    Ok(md)
}

fn cell(m: Metric, v: f64) -> String {
    if !v.is_finite() {
        return "-".into();
    }
    match m {
        Metric::PhotonDram | Metric::PhotonDemand => format!("{:.1} MB", v / 1e6),
        Metric::IndirectGathers | Metric::Records => format!("{v:.0}"),
        Metric::ReductionVsFirst | Metric::ReductionVsRaw => format!("{v:.2}x"),
        Metric::ReorderStoragePeak => format!("{:.0} KB", v / 1e3),
        Metric::GathererBusy | Metric::PhotonCacheHitRate | Metric::RayCacheHitRate => {
            format!("{:.1}%", 100.0 * v)
        }
        Metric::SramBytes => format!("{:.0} KiB", v / 1024.0),
        Metric::SramAreaMm2 | Metric::FramesPerSecond => format!("{v:.2}"),
        Metric::ImageError | Metric::Noise => format!("{v:.4}"),
        _ => format!("{v:.2}"),
    }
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
        for (base, points) in &runs {
            for (p, o) in points
                .iter()
                .zip(runner::run_points(&exe, base, &out, points, jobs)?)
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
    let markdown = write_results(&spec, &rows, &args, &out)?;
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

fn write_results(
    spec: &Spec,
    rows: &[Row],
    args: &ExperimentArgs,
    out: &Path,
) -> Result<String, Error> {
    let reference = out.join(REFERENCE);
    let mut md = String::new();
    let _ = writeln!(md, "# Experiment `{}`\n\n{}\n", spec.name, spec.question);
    let mut command = format!(
        "pmsim experiment {} --out {}",
        spec.name,
        args.out.display()
    );
    if let Some(scene) = &args.scene {
        let _ = write!(command, " --scene {scene}");
    }
    for s in &args.sets {
        let _ = write!(command, " --set {s}");
    }
    let _ = writeln!(
        md,
        "Command: `{command}` ({} mode{}, scene `{}`, settings {}).\n",
        spec.mode,
        spec.preset
            .as_ref()
            .map(|p| format!(", preset `{p}`"))
            .unwrap_or_default(),
        spec.scene,
        spec.sets
            .iter()
            .map(|s| format!("`{s}`"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    // The size each run actually rendered (after `--set`), from its report.
    let mut sizes: Vec<String> = Vec::new();
    for row in rows {
        let size = format!(
            "{}x{}",
            number(&row.report, &["image", "width"]),
            number(&row.report, &["image", "height"])
        );
        if !sizes.contains(&size) {
            sizes.push(size);
        }
    }
    // Not the wall time: the table is the same whatever the jobs (tested).
    let _ = writeln!(md, "Image size run: {}.\n", sizes.join(", "));
    if let Some(sets) = &spec.reference {
        let _ = writeln!(
            md,
            "Noise is measured against the run `{REFERENCE}/` ({}; functional mode, \
             the same image).\n",
            sets.iter()
                .map(|s| format!("`{s}`"))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let series_key = spec.series.as_ref().map(|a| a.key.as_str());
    let mut table = Table::new(
        std::iter::once(spec.x.key.to_string())
            .chain(series_key.map(str::to_string))
            .chain(spec.columns.iter().map(|m| m.label().to_string())),
    );
    let mut lines: Vec<Series> = Vec::new();
    let mut categories: Vec<String> = Vec::new();
    for row in rows {
        let first = rows
            .iter()
            .find(|r| r.series == row.series)
            .expect("its own series");
        let mut cells = vec![row.x.clone()];
        cells.extend(row.series.clone());
        for m in &spec.columns {
            cells.push(cell(*m, value(*m, row, first, &reference)?));
        }
        table.row(cells);
        let x = match row.x.parse::<f64>() {
            Ok(v) if !matches!(row.x.as_str(), "true" | "false") => v,
            _ => {
                if !categories.contains(&row.x) {
                    categories.push(row.x.clone());
                }
                categories.iter().position(|c| *c == row.x).expect("added") as f64
            }
        };
        let label = row.series.clone().unwrap_or_else(|| spec.y.label().into());
        let y = value(spec.y, row, first, &reference)?;
        match lines.iter_mut().find(|s| s.label == label) {
            Some(s) => s.points.push((x, y)),
            None => lines.push(Series {
                label,
                points: vec![(x, y)],
            }),
        }
    }
    md += &table.markdown();
    if let Some(baseline) = &spec.equal_noise {
        md.push_str(&equal_noise_table(spec, baseline, rows, &reference)?);
    }
    let title = format!("{}: {}", spec.name, spec.y.label());
    let svg = plots::line_chart(&Chart {
        title: &title,
        x_label: &spec.x.key,
        y_label: spec.y.label(),
        x_log: spec.x_log,
        x_categories: (!categories.is_empty()).then_some(categories.as_slice()),
        y_log: spec.y_log && lines.iter().all(|s| s.points.iter().all(|p| p.1 > 0.0)),
        series: &lines,
    })
    .map_err(|message| Error::Output {
        path: out.join(format!("{}.svg", spec.name)),
        message,
    })?;
    output::write_atomic(&out.join(format!("{}.svg", spec.name)), svg.as_bytes())?;
    let _ = writeln!(md, "\n![{}]({}.svg)", spec.name, spec.name);
    Ok(md)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_embedded_experiments_load_in_their_order() {
        let specs = load(EXPERIMENTS_TOML).unwrap();
        assert_eq!(specs[0].name, "orders");
        let parsed: Vec<&str> = specs.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(names(), parsed);
        // An enum axis without values takes every value of its key.
        assert_eq!(
            specs[0].x.values,
            <crate::config::Order as crate::config::Choice>::names()
        );
    }

    #[test]
    fn a_base_gives_its_keys_and_the_experiment_replaces_them() {
        let text = r#"
            [[experiment]]
            name = "a"
            question = "?"
            mode = "memory"
            sets = ["image.width=8"]
            x = { key = "tile.size", values = ["4", "8"] }
            y = "photon-dram"
            columns = ["photon-dram"]

            [[experiment]]
            name = "b"
            base = "a"
            question = "!"
            x_log = true
        "#;
        let specs = load(text).unwrap();
        let b = &specs[1];
        assert_eq!((b.name.as_str(), b.question.as_str()), ("b", "!"));
        assert_eq!(
            (b.sets.clone(), b.x.values.clone()),
            (
                vec!["image.width=8".to_string()],
                vec!["4".to_string(), "8".to_string()]
            )
        );
        assert!(b.x_log && !specs[0].x_log);
        assert_eq!(b.scene, "cornell");
    }

    #[test]
    fn a_wrong_entry_is_refused_with_its_name() {
        let entry = |extra: &str| {
            format!(
                "[[experiment]]\nname = \"e\"\nquestion = \"?\"\nmode = \"memory\"\n\
                 y = \"photon-dram\"\ncolumns = []\n{extra}\n"
            )
        };
        let error = |extra: &str| load(&entry(extra)).unwrap_err();
        let axis = "x = { key = \"tile.size\", values = [\"4\"] }";
        assert!(
            error("x = { key = \"tile.size\" }")
                .contains("experiment `e`: axis `tile.size` needs `values`")
        );
        assert!(error(&format!("{axis}\ny_lg = true")).contains("y_lg"));
        assert!(
            error(&format!("{axis}\nbase = \"f\"")).contains("base `f` is no experiment above it")
        );
        assert!(
            error(&format!(
                "{axis}\nseries = {{ key = \"settings\", values = [\"sampling\"] }}"
            ))
            .contains("KEY=VALUE")
        );
        let twice = format!("{}{}", entry(axis), entry(axis));
        assert!(load(&twice).unwrap_err().contains("declared twice"));
        let metric = entry(axis).replace("photon-dram", "photon-drum");
        assert!(load(&metric).unwrap_err().contains("photon-drum"));
    }

    /// On noise that falls as 1/sqrt(rays), the rays for a noise inside
    /// the measured range are found exactly, and beyond it along the
    /// fitted power law, flagged.
    #[test]
    fn rays_for_noise_follows_the_power_law_and_flags_extrapolation() {
        let points: Vec<(f64, f64)> = [8.0, 16.0, 32.0, 64.0, 128.0]
            .iter()
            .map(|&r: &f64| (r, 1.0 / r.sqrt()))
            .collect();
        let (r, far) = rays_for_noise(&points, 1.0 / 50f64.sqrt());
        assert!((r - 50.0).abs() < 1e-6 && !far, "{r}");
        let (r, far) = rays_for_noise(&points, 1.0 / 1000f64.sqrt());
        assert!((r - 1000.0).abs() < 1e-3 && far, "{r}");
        let (r, far) = rays_for_noise(&points, 0.5);
        assert!((r - 4.0).abs() < 1e-6 && far, "{r}");
    }

    #[test]
    fn interpolate_is_linear_inside_and_beyond_the_points() {
        let points = [(8.0, 100.0), (16.0, 180.0), (32.0, 340.0)];
        assert_eq!(interpolate(&points, 12.0), (140.0, false));
        assert_eq!(interpolate(&points, 64.0), (660.0, true));
        assert_eq!(interpolate(&points, 4.0), (60.0, true));
    }

    /// Every experiment's mode is one `pmsim run` takes, every key it sets
    /// is a key of the registry, and every value one of its type, as
    /// `pmsim run --set` will take it.
    #[test]
    fn every_experiment_has_a_known_mode_keys_and_values() {
        for name in names() {
            let spec = spec(name);
            // `pmsim run --mode` takes it.
            <crate::run::Mode as clap::ValueEnum>::from_str(&spec.mode, false)
                .unwrap_or_else(|e| panic!("experiment {name}: {e}"));
            let mut sets: Vec<String> = spec.sets.iter().map(|s| s.to_string()).collect();
            sets.extend(spec.reference.iter().flatten().map(|s| s.to_string()));
            for axis in std::iter::once(&spec.x).chain(&spec.series) {
                for v in &axis.values {
                    sets.extend(axis.assignments(v).iter().map(|(k, v)| format!("{k}={v}")));
                }
            }
            let mut b = crate::config::ConfigBuilder::new();
            for set in &sets {
                if let Err(e) = b.set(set) {
                    panic!("experiment {name}: {set}: {e}");
                }
            }
        }
    }

    /// A settings axis splits each value into its assignments; a scene
    /// axis sets no key; any other axis sets its own.
    #[test]
    fn an_axis_gives_its_assignments() {
        let settings = Axis {
            key: SETTINGS.into(),
            values: vec![],
        };
        assert_eq!(
            settings.assignments("sampling=photon importance.floor=0.02"),
            vec![
                ("sampling".to_string(), "photon".to_string()),
                ("importance.floor".to_string(), "0.02".to_string())
            ]
        );
        let scene = Axis {
            key: SCENE.into(),
            values: vec![],
        };
        assert!(scene.assignments("forest").is_empty());
        let key = Axis {
            key: "tile.size".into(),
            values: vec![],
        };
        assert_eq!(
            key.assignments("8"),
            vec![("tile.size".to_string(), "8".to_string())]
        );
    }
}
