//! What an experiment reads from a finished run's folder, and how a table prints it.

use std::path::{Path, PathBuf};

use serde::Deserialize;
use serde_json::Value;

use crate::error::Error;
use crate::output;

/// What a table column or the plotted value reads from a run; named in
/// `experiments.toml` in kebab case (`photon-dram`).
#[derive(Clone, Copy, Debug, PartialEq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(super) enum Metric {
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
    pub(super) fn label(self) -> &'static str {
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

pub(super) fn number(report: &Value, path: &[&str]) -> f64 {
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
    Ok(crate::image_error::compare(w, h, &image, &r, 8).block_relative_l1)
}

/// One finished point.
pub(super) struct Row {
    pub(super) preset: Option<String>,
    pub(super) x: String,
    pub(super) series: Option<String>,
    pub(super) scene: String,
    pub(super) report: Value,
    pub(super) dir: PathBuf,
}

/// Pixel-luminance L1 of a run's image against the reference run's.
fn noise(dir: &Path, reference: &Path) -> Result<f64, Error> {
    let (w, h, image) = output::read_exr(&dir.join("image.exr"))?;
    let (_, _, r) = output::read_exr(&reference.join("image.exr"))?;
    Ok(crate::image_error::compare(w, h, &image, &r, 1).block_relative_l1)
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

pub(super) fn value(m: Metric, row: &Row, first: &Row, reference: &Path) -> Result<f64, Error> {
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

pub(super) fn cell(m: Metric, v: f64) -> String {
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
