//! The seed's bandwidth experiments (`docs/results.md`), each one command:
//! `pmsim experiment NAME --out DIR`. An experiment is a grid of runs (one
//! `pmsim run` per point, as a sweep runs them), a table of what the paper
//! measured, and a plot. `--set` applies to every point after the
//! experiment's own settings, so a smaller version is one flag away.

use std::fmt::Write;
use std::path::{Path, PathBuf};

use serde_json::Value;

use crate::error::Error;
use crate::explore::plots::{self, Chart, Series};
use crate::explore::read_report;
use crate::explore::runner::{self, Outcome, Point, RunBase, point_name};
use crate::output;

#[derive(clap::Args)]
pub struct ExperimentArgs {
    /// Which experiment (see `docs/results.md`).
    #[arg(value_parser = NAMES)]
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

pub const NAMES: [&str; 16] = [
    "orders",
    "paper-2005",
    "storage",
    "cache",
    "kd-layout",
    "irradiance",
    "irradiance-kind",
    "sampling",
    "sampling-noise",
    "glossy",
    "scenes",
    "chips",
    "dram",
    "dram-models",
    "chip-512",
    "chip-512-modern",
];

/// What a table column or the plotted value reads from a run.
#[derive(Clone, Copy, Debug, PartialEq)]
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
            Metric::Records => "irradiance records",
            Metric::ImageError => "image error (block L1)",
            Metric::Noise => "noise (pixel L1 vs converged)",
        }
    }
}

/// An axis of the grid: a configuration key and its values. The key
/// `scene` names a scene folder under `scenes/` (`cornell` is the embedded one).
struct Axis {
    key: &'static str,
    values: Vec<&'static str>,
}

struct Spec {
    name: &'static str,
    question: &'static str,
    mode: &'static str,
    /// The chip preset every run starts from (`None`: the defaults, which are era2007's).
    preset: Option<&'static str>,
    /// Scene folder under `scenes/`, or `cornell` for the embedded box.
    scene: String,
    sets: Vec<&'static str>,
    x: Axis,
    x_log: bool,
    series: Option<Axis>,
    y: Metric,
    y_log: bool,
    columns: Vec<Metric>,
    /// The settings of one more run, `reference/`, that [`Metric::Noise`]
    /// measures against.
    reference: Option<Vec<&'static str>>,
}

/// The folder of an experiment's reference run ([`Spec::reference`]).
const REFERENCE: &str = "reference";

const ORDERS: [&str; 6] = ["naive", "tiled", "bins", "hashed", "both", "hilbert"];

fn spec(name: &str) -> Spec {
    let axis = |key, values: &[&'static str]| Axis {
        key,
        values: values.to_vec(),
    };
    let chip = vec![
        Metric::FrameTimeMs,
        Metric::AchievedGbps,
        Metric::GathererBusy,
        Metric::PhotonDram,
    ];
    let bandwidth = vec![
        Metric::PhotonDemand,
        Metric::PhotonDram,
        Metric::DemandPerGather,
        Metric::DramPerGather,
        Metric::ReductionVsFirst,
    ];
    match name {
        "orders" => Spec {
            name: "orders",
            question: "How much photon-map traffic does each order of the queries need, \
                       before and after the photon cache?",
            mode: "memory",
            preset: None,
            scene: "cornell".into(),
            sets: vec!["image.width=512", "image.height=512"],
            x: axis("reorder.order", &ORDERS),
            x_log: false,
            series: None,
            y: Metric::PhotonDram,
            y_log: true,
            columns: bandwidth,
            reference: None,
        },
        "paper-2005" => Spec {
            name: "paper-2005",
            question: "The 2005 paper's configuration: Cornell 512x512, no irradiance cache \
                       (every hit point final-gathers), the heap kd tree, about 1 MB of \
                       reorder storage for the bins and the hashed queues together. How much \
                       photon-map traffic does each order need, raw and after the cache?",
            mode: "memory",
            preset: None,
            scene: "cornell".into(),
            sets: vec![
                "image.width=512",
                "image.height=512",
                "irradiance_cache.enabled=false",
                "memory.kd_layout=heap",
                "reorder.storage_kib=1024",
            ],
            x: axis("reorder.order", &ORDERS),
            x_log: false,
            series: None,
            y: Metric::PhotonDram,
            y_log: true,
            columns: vec![
                Metric::PhotonDemand,
                Metric::PhotonDram,
                Metric::DemandPerGather,
                Metric::DramPerGather,
                Metric::ReductionVsFirst,
                Metric::ReductionVsRaw,
                Metric::ReorderStoragePeak,
            ],
            reference: None,
        },
        "storage" => Spec {
            name: "storage",
            question: "How does photon-map traffic fall with the reorder storage \
                       (`reorder.storage_kib`: the hashed queues', and under `both` the \
                       direction bins' too, half each)?",
            mode: "memory",
            preset: None,
            scene: "cornell".into(),
            sets: vec!["image.width=256", "image.height=256"],
            x: axis(
                "reorder.storage_kib",
                // 8 KiB is the least `both` takes (one entry per queue in its half).
                &["8", "16", "64", "256", "1024", "4096"],
            ),
            x_log: true,
            series: Some(axis("reorder.order", &["hashed", "both"])),
            y: Metric::PhotonDram,
            y_log: false,
            columns: vec![Metric::PhotonDram, Metric::DramPerGather],
            reference: None,
        },
        "cache" => Spec {
            name: "cache",
            question: "How does photon-map traffic fall with the photon cache, in each order?",
            mode: "memory",
            preset: None,
            scene: "cornell".into(),
            sets: vec!["image.width=256", "image.height=256"],
            x: axis(
                "memory.photon_cache_kib",
                &["16", "64", "256", "1024", "4096"],
            ),
            x_log: true,
            series: Some(axis("reorder.order", &["naive", "both", "hilbert"])),
            y: Metric::PhotonDram,
            y_log: true,
            columns: vec![Metric::PhotonDram, Metric::DramPerGather],
            reference: None,
        },
        "kd-layout" => Spec {
            name: "kd-layout",
            question: "How much of the photon-map traffic is the kd tree's storage order, \
                       in the naive, both and Hilbert orders of the queries?",
            mode: "memory",
            preset: None,
            scene: "cornell".into(),
            sets: vec!["image.width=512", "image.height=512"],
            x: axis("memory.kd_layout", &["heap", "depth-first", "veb"]),
            x_log: false,
            series: Some(axis("reorder.order", &["naive", "both", "hilbert"])),
            y: Metric::PhotonDram,
            y_log: true,
            columns: vec![
                Metric::PhotonDram,
                Metric::DramPerGather,
                Metric::ReductionVsFirst,
            ],
            reference: None,
        },
        "irradiance" => Spec {
            name: "irradiance",
            question: "What does the irradiance cache save in gathers and bytes, with and \
                       without reordering, and at what cost in image error?",
            mode: "memory",
            preset: None,
            scene: "cornell".into(),
            sets: vec![
                "image.width=64",
                "image.height=64",
                "eye.samples_per_pixel=8",
            ],
            x: axis("irradiance_cache.enabled", &["false", "true"]),
            x_log: false,
            series: Some(axis("reorder.order", &["tiled", "both"])),
            y: Metric::PhotonDram,
            y_log: false,
            columns: vec![
                Metric::IndirectGathers,
                Metric::PhotonDemand,
                Metric::PhotonDram,
                Metric::ImageError,
            ],
            reference: None,
        },
        "irradiance-kind" => Spec {
            name: "irradiance-kind",
            question: "What does removing the sequential dependency cost? Ward's sequential \
                       cache over the whole image against the seed's per-tile cache: records, \
                       indirect gathers, bytes and image error, with and without reordering.",
            x: axis("irradiance_cache.kind", &["per-tile", "sequential"]),
            columns: vec![
                Metric::Records,
                Metric::IndirectGathers,
                Metric::PhotonDemand,
                Metric::PhotonDram,
                Metric::ImageError,
            ],
            // The grid and settings of `irradiance`.
            ..spec("irradiance")
        },
        "sampling" => Spec {
            name: "sampling",
            question: "How does the image error fall with final-gather rays under each \
                       sampling strategy, and what bandwidth does each need?",
            mode: "memory",
            preset: None,
            scene: "cornell".into(),
            sets: vec![
                "image.width=64",
                "image.height=64",
                "eye.samples_per_pixel=8",
            ],
            x: axis("final_gather.rays", &["8", "16", "32", "64", "128"]),
            x_log: true,
            series: Some(axis(
                "sampling",
                &["brdf", "photon", "cis-mixture", "cis-product"],
            )),
            y: Metric::ImageError,
            y_log: false,
            columns: vec![Metric::ImageError, Metric::PhotonDemand, Metric::PhotonDram],
            reference: None,
        },
        "sampling-noise" => Spec {
            name: "sampling-noise",
            question: "How fast does each sampling strategy's noise fall with final-gather \
                       rays, measured against a converged run of the same photon map, and \
                       what bandwidth does each need for a given noise?",
            y: Metric::Noise,
            y_log: true,
            columns: vec![Metric::Noise, Metric::PhotonDemand, Metric::PhotonDram],
            reference: Some(vec!["final_gather.rays=2048", "sampling=cis-mixture"]),
            // The grid of `sampling`.
            ..spec("sampling")
        },
        "glossy" => Spec {
            name: "glossy",
            question: "Does importance sampling add coherence that reordering exploits, \
                       on the glossy scene?",
            mode: "memory",
            preset: None,
            scene: "glossy".into(),
            sets: vec!["image.width=128", "image.height=128"],
            x: axis("reorder.order", &["tiled", "bins", "both"]),
            x_log: false,
            series: Some(axis("sampling", &["brdf", "cis-mixture"])),
            y: Metric::PhotonDram,
            y_log: false,
            columns: vec![Metric::PhotonDram, Metric::DramPerGather],
            reference: None,
        },
        "scenes" => Spec {
            name: "scenes",
            question: "Do scenes of different complexity show similar reductions?",
            mode: "memory",
            preset: None,
            scene: "cornell".into(),
            sets: vec!["image.width=256", "image.height=256"],
            x: axis("reorder.order", &ORDERS),
            x_log: false,
            series: Some(axis("scene", &["large", "glossy", "caustics"])),
            y: Metric::PhotonDram,
            y_log: true,
            columns: bandwidth,
            reference: None,
        },
        "chips" => Spec {
            name: "chips",
            question: "How does the chip's frame time scale with chips, without and with \
                       reordering?",
            mode: "timing",
            preset: None,
            scene: "cornell".into(),
            sets: vec!["image.width=128", "image.height=128"],
            x: axis("chips", &["1", "2", "4", "8", "16"]),
            x_log: true,
            series: Some(axis("reorder.order", &["tiled", "both"])),
            y: Metric::FrameTimeMs,
            y_log: true,
            columns: chip,
            reference: None,
        },
        "dram" => Spec {
            name: "dram",
            question: "Where does the chip become memory-bound, without and with reordering?",
            mode: "timing",
            preset: None,
            scene: "cornell".into(),
            sets: vec!["image.width=128", "image.height=128"],
            x: axis("memory.dram_gbps", &["3.2", "6.4", "12.8", "25.6", "51.2"]),
            x_log: true,
            series: Some(axis("reorder.order", &["tiled", "both"])),
            y: Metric::FrameTimeMs,
            y_log: false,
            columns: chip,
            reference: None,
        },
        "dram-models" => Spec {
            name: "dram-models",
            question: "How far is the fixed DRAM model from DRAMsim3's banks and rows, \
                       without and with reordering? (needs `--features dramsim3`)",
            mode: "timing",
            preset: None,
            scene: "cornell".into(),
            sets: vec!["image.width=128", "image.height=128"],
            x: axis("reorder.order", &["tiled", "bins", "hashed", "both"]),
            x_log: false,
            series: Some(axis("memory.dram_model", &["fixed", "dramsim3"])),
            y: Metric::FrameTimeMs,
            y_log: false,
            columns: chip,
            reference: None,
        },
        "chip-512" => Spec {
            name: "chip-512",
            question: "The chip at the published resolution: frame time and frames per second \
                       at 512x512 against the chip count, without and with both reorderings, \
                       and the on-chip SRAM's area at the era's density (era2007).",
            mode: "timing",
            preset: Some("era2007"),
            scene: "cornell".into(),
            sets: vec!["image.width=512", "image.height=512"],
            x: axis("chips", &["1", "2", "4", "8", "16"]),
            x_log: true,
            series: Some(axis("reorder.order", &["tiled", "both"])),
            y: Metric::FrameTimeMs,
            y_log: true,
            columns: vec![
                Metric::FrameTimeMs,
                Metric::FramesPerSecond,
                Metric::AchievedGbps,
                Metric::GathererBusy,
                Metric::SramBytes,
                Metric::SramAreaMm2,
            ],
            reference: None,
        },
        "chip-512-modern" => Spec {
            name: "chip-512-modern",
            question: "`chip-512` under the modern preset (5 nm-class, GDDR6).",
            preset: Some("modern"),
            ..spec("chip-512")
        },
        _ => unreachable!("clap checks the name"),
    }
}

/// The scene.toml of a scene folder, or `None` for the embedded box.
fn scene_path(scene: &str) -> Option<PathBuf> {
    (scene != "cornell")
        .then(|| crate::setup::absolute(&Path::new("scenes").join(scene).join("scene.toml")))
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
    preset: Option<&'static str>,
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

/// [bytes] On-chip SRAM of chip 0 of a timing report: caches plus unit buffers.
fn sram_bytes(r: &Value) -> f64 {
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
        Metric::SramAreaMm2 => sram_bytes(r) * 8.0 * sram_um2_per_bit(row.preset) / 1e6,
        Metric::GathererBusy => r["units"]
            .as_array()
            .and_then(|u| {
                u.iter()
                    .find(|u| u["name"] == "photon_gatherer" && u["chip"].as_u64() == Some(0))
            })
            .and_then(|u| u["busy"].as_f64())
            .unwrap_or(f64::NAN),
        Metric::IndirectGathers => number(r, &["work", "indirect_gathers"]),
        Metric::Records => number(r, &["work", "irradiance_records"]),
        Metric::ImageError => image_error(&row.dir, &row.scene)?,
        Metric::Noise => noise(&row.dir, reference)?,
    })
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
        Metric::GathererBusy => format!("{:.1}%", 100.0 * v),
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
        if spec.series.as_ref().is_some_and(|a| a.key == "scene") {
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
    let out = crate::setup::absolute(&args.out);
    let series: Vec<Option<&str>> = match &spec.series {
        Some(s) => s.values.iter().map(|v| Some(*v)).collect(),
        None => vec![None],
    };
    let scene_of = |s: Option<&str>| match (&spec.series, s) {
        (Some(a), Some(v)) if a.key == "scene" => v.to_string(),
        _ => spec.scene.clone(),
    };
    // One base per scene; the points of each run together.
    let mut rows: Vec<(String, Option<String>, String, String)> = Vec::new();
    let mut scenes: Vec<String> = Vec::new();
    for s in &series {
        for x in &spec.x.values {
            let mut assignments = vec![(spec.x.key.to_string(), x.to_string())];
            if let (Some(a), Some(v)) = (&spec.series, s) {
                assignments.push((a.key.to_string(), v.to_string()));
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
            mode: spec.mode.into(),
            preset: spec.preset.map(str::to_string),
            config: None,
            scene: scene_path(scene),
            sets: spec
                .sets
                .iter()
                .map(|s| s.to_string())
                .chain(args.sets.iter().cloned())
                .collect(),
        };
        let mut points: Vec<Point> = rows
            .iter()
            .filter(|r| &r.2 == scene)
            .map(|(x, s, _, name)| {
                let mut sets = vec![format!("{}={x}", spec.x.key)];
                if let (Some(a), Some(v)) = (&spec.series, s)
                    && a.key != "scene"
                {
                    sets.push(format!("{}={v}", a.key));
                }
                Point {
                    name: name.clone(),
                    sets,
                }
            })
            .collect();
        if let Some(sets) = spec.reference.as_ref().filter(|_| **scene == spec.scene) {
            points.insert(
                0,
                Point {
                    name: REFERENCE.into(),
                    sets: sets.iter().map(|s| s.to_string()).collect(),
                },
            );
        }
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
                preset: spec.preset,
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
            "Noise is measured against the run `{REFERENCE}/` ({}).\n",
            sets.iter()
                .map(|s| format!("`{s}`"))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    let series_key = spec.series.as_ref().map(|a| a.key);
    let mut header = vec![spec.x.key.to_string()];
    header.extend(series_key.map(str::to_string));
    header.extend(spec.columns.iter().map(|m| m.label().to_string()));
    let _ = writeln!(md, "| {} |", header.join(" | "));
    let _ = writeln!(md, "|{}", "---|".repeat(header.len()));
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
        let _ = writeln!(md, "| {} |", cells.join(" | "));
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
    let title = format!("{}: {}", spec.name, spec.y.label());
    let svg = plots::line_chart(&Chart {
        title: &title,
        x_label: spec.x.key,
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
