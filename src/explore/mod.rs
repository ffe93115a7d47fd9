//! Architecture exploration over run folders: sweeps of configuration
//! keys, comparisons of two runs, sensitivity rankings, and plots.
//!
//! These commands never reach into the chip model: they start `pmsim run`
//! (the same binary) once per point, and read and write what a run leaves
//! in its folder (`report.json`, `config.toml`, `trace.csv`, the images).
//! A point that fails does not stop the others, and every output is built
//! from the folders in a fixed order, so it is the same whatever `--jobs`.

pub mod balance;
pub mod collect;
pub mod compare;
pub mod experiments;
pub mod fields;
pub mod plots;
pub mod runner;
pub mod sensitivity;
pub mod sweep;

use std::path::Path;

use crate::error::Error;

/// Read and parse `dir/report.json`, and check it has a report's shape.
pub fn read_report(dir: &Path) -> Result<serde_json::Value, Error> {
    let path = dir.join("report.json");
    let text = crate::input::read_text(&path).map_err(|e| Error::Output {
        path: path.clone(),
        message: format!("cannot read: {e}"),
    })?;
    let report: serde_json::Value = serde_json::from_str(&text).map_err(|e| Error::Output {
        path: path.clone(),
        message: format!("is not a pmsim report: {e}"),
    })?;
    report_shape(&report).map_err(|missing| Error::Output {
        path,
        message: format!("is not a pmsim report: {missing}"),
    })?;
    Ok(report)
}

/// What every `report.json` a run writes has, finished or stopped: an
/// object with its mode, its image, whether it is complete and its
/// invariants. Anything else (`[]`, `{}`, another program's JSON) is not
/// a run's report and must not be read as one with every number missing.
fn report_shape(report: &serde_json::Value) -> Result<(), String> {
    let Some(object) = report.as_object() else {
        return Err("it is not a JSON object".into());
    };
    let expected = [
        (
            "mode",
            "a string",
            serde_json::Value::is_string as fn(&_) -> bool,
        ),
        ("complete", "true or false", serde_json::Value::is_boolean),
        ("image", "an object", serde_json::Value::is_object),
        ("invariants", "an object", serde_json::Value::is_object),
    ];
    for (key, what, is) in expected {
        match object.get(key) {
            None => return Err(format!("it has no `{key}`")),
            Some(v) if !is(v) => return Err(format!("its `{key}` is not {what}")),
            _ => {}
        }
    }
    let image = &object["image"];
    for key in ["width", "height"] {
        if !image.get(key).is_some_and(serde_json::Value::is_u64) {
            return Err(format!("its `image.{key}` is not a whole number"));
        }
    }
    Ok(())
}

/// The bottleneck of a timing report in a few words, e.g. `chip 0 photon_gatherer mem_wait 61%`.
pub fn bottleneck_brief(report: &serde_json::Value) -> Option<String> {
    let b = report.get("bottleneck")?;
    let chip = b.get("chip").and_then(|c| c.as_u64());
    Some(format!(
        "{}{} {} {:.0}%",
        chip.map(|c| format!("chip {c} ")).unwrap_or_default(),
        b.get("unit")?.as_str()?,
        b.get("state")?.as_str()?,
        100.0 * b.get("fraction")?.as_f64()?
    ))
}

/// What a timing run writes beyond the chip's own report: its plots
/// (`plots/*.svg`, from `trace.csv`), and `report.md`: the chip's markdown
/// with the provenance after its title, the balance across chips (two or
/// more) and links to the plots appended.
/// [bytes] The largest `trace.csv` the run's plots are drawn from.
const MAX_PLOTTED_TRACE_BYTES: u64 = 16 << 20;

/// `report.md`'s line on chip 0's on-chip SRAM and its area at both
/// presets' densities ([`experiments::sram_um2_per_bit`]): the density is
/// the process's, which the configuration does not name.
fn sram_markdown(report: &serde_json::Value) -> String {
    let bytes = experiments::sram_bytes(report);
    let mm2 = |preset| bytes * 8.0 * experiments::sram_um2_per_bit(Some(preset)) / 1e6;
    format!(
        "\n**On-chip SRAM** (chip 0: its caches and every unit's memory at its capacity): \
         {:.0} KiB, about {:.1} mm² at era2007's 90 nm density ({:.2} µm² a bit) or \
         {:.2} mm² at modern's 5 nm-class density ({:.3} µm² a bit); the densities and \
         their sources: `docs/results.md`, 7b.\n",
        bytes / 1024.0,
        mm2("era2007"),
        experiments::sram_um2_per_bit(Some("era2007")),
        mm2("modern"),
        experiments::sram_um2_per_bit(Some("modern")),
    )
}

pub fn write_timing_extras(
    out: &Path,
    chip_markdown: &str,
    report: &crate::run::report::RunReport,
    provenance: &crate::run::provenance::Provenance,
    trace: &Path,
    config: &crate::Config,
) -> Result<(), Error> {
    let mut md = crate::run::provenance::insert_after_title(chip_markdown, &provenance.markdown());
    let latencies = match &report.results {
        crate::run::report::ModeResults::Timing(r) => r.latencies.as_slice(),
        _ => &[],
    };
    let report = serde_json::to_value(report).expect("report serialises");
    md.push_str(&sram_markdown(&report));
    if let Some(balance) = balance::chip_balance_markdown(&report) {
        md.push_str(&balance);
    }
    md.push_str("\n## Plots\n\n");
    if let Some(svg) = plots::latency(latencies).map_err(|message| Error::Output {
        path: out.join("plots"),
        message,
    })? {
        let plot_dir = out.join("plots");
        crate::output::create_dir(&plot_dir)?;
        crate::output::write_atomic(&plot_dir.join("latency.svg"), svg.as_bytes())?;
        md.push_str("![Latency percentiles](plots/latency.svg)\n\n");
    }
    let bytes = std::fs::metadata(trace).map(|m| m.len()).unwrap_or(0);
    if bytes > MAX_PLOTTED_TRACE_BYTES {
        // Plotting reads the whole trace; a huge one would cost its size in memory.
        md.push_str(&format!(
            "Not drawn: `trace.csv` is {} MiB, more than the {} MiB the plots read; \
             raise `sim.trace_interval_cycles` for fewer rows.\n",
            bytes.div_ceil(1 << 20),
            MAX_PLOTTED_TRACE_BYTES >> 20
        ));
        return crate::output::write_atomic(&out.join("report.md"), md.as_bytes());
    }
    let trace_csv = std::fs::read_to_string(trace).map_err(|e| Error::Output {
        path: trace.to_path_buf(),
        message: e.to_string(),
    })?;
    let plots = plots::run_plots(&trace_csv, config.chip.clock_ghz, config.memory.dram_gbps)
        .map_err(|message| Error::Output {
            path: out.join("plots"),
            message,
        })?;
    let plot_dir = out.join("plots");
    crate::output::create_dir(&plot_dir)?;
    md.push_str("From `trace.csv` (one point per `sim.trace_interval_cycles`).\n\n");
    for (file, title, svg) in &plots {
        crate::output::write_atomic(&plot_dir.join(file), svg.as_bytes())?;
        md.push_str(&format!("![{title}](plots/{file})\n\n"));
    }
    crate::output::write_atomic(&out.join("report.md"), md.as_bytes())
}
