//! A run folder (`--out`): the files a run leaves there, and the one
//! writer of them, [`RunFolder`]. `pmsim run` writes through it; sweeps,
//! experiments, sensitivity and bench start `pmsim run` for each point, so
//! their points' folders are written by it too (a point whose run failed
//! gets the runner's `error.txt` instead, [`crate::explore::runner`]).
//!
//! A run writes all its files into a [`Staging`] folder beside `--out` and
//! moves them into `--out` only once every one was written: a run that
//! fails leaves the previous contents of `--out` as they were, and a run
//! that succeeds or stops replaces them whole (files of an earlier run
//! that it does not write are removed, so a stopped run's report never
//! sits beside an older run's image or plots).

use std::fs;
use std::path::{Path, PathBuf};

use crate::chip::observers::waveform::{WaveFormat, WaveformOut};
use crate::config::Config;
use crate::error::Error;
use crate::math::Color;
use crate::output::{self, AtomicFile, check_writable, create_dir, output_error};
use crate::run::report::{ModeResults, RunReport};

/// The files a run may write into its output folder, and the folder of
/// its plots: what [`Staging::publish`] replaces.
pub const RUN_FILES: [&str; 9] = [
    "image.exr",
    "image.png",
    "report.json",
    "report.md",
    "config.toml",
    "trace.csv",
    "trace.perfetto.json",
    "trace.fst",
    "trace.vcd",
];
/// The run's plot folder (`plots/*.svg`).
pub const RUN_PLOTS: &str = "plots";

/// Check the output folder before a run: it must be a folder (new or
/// existing), and each output a run writes into it must be a regular
/// file where it exists. Creates the folder.
pub fn check_run_dir(dir: &Path) -> Result<(), Error> {
    create_dir(dir)?;
    for name in RUN_FILES {
        check_writable(&dir.join(name))?;
    }
    let plots = dir.join(RUN_PLOTS);
    if plots.exists() && !plots.is_dir() {
        return Err(output_error(
            &plots,
            "exists and is not a folder; a timing run writes its plots there: move it away",
        ));
    }
    Ok(())
}

/// Where a run writing into `out` stages its files: `.<name>.pmsim-partial`
/// beside `out`, on the same filesystem (so each file moves by a rename),
/// or inside `out` when `out` is a mount point of its own.
pub fn staging_dir(out: &Path) -> PathBuf {
    // Lexically, so that the path is the same before and after `out` exists.
    let out = std::path::absolute(out).unwrap_or_else(|_| out.to_path_buf());
    let beside = match (out.parent(), out.file_name().and_then(|n| n.to_str())) {
        (Some(parent), Some(name)) if !out.exists() || same_filesystem(parent, &out) => {
            Some(parent.join(format!(".{name}.pmsim-partial")))
        }
        _ => None,
    };
    beside.unwrap_or_else(|| out.join(".pmsim-partial"))
}

#[cfg(unix)]
fn same_filesystem(a: &Path, b: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (fs::metadata(a), fs::metadata(b)) {
        (Ok(a), Ok(b)) => a.dev() == b.dev(),
        _ => false,
    }
}

#[cfg(not(unix))]
fn same_filesystem(_: &Path, _: &Path) -> bool {
    true
}

/// A run's outputs on their way to the output folder: written into
/// [`staging_dir`], moved into place by [`Staging::publish`]. Dropped
/// unpublished (the run failed), the staging folder is removed and the
/// output folder is left as it was.
pub struct Staging {
    out: PathBuf,
    dir: PathBuf,
    published: bool,
}

impl Staging {
    /// A fresh staging folder for `out` (which [`check_run_dir`] made);
    /// one an earlier run left behind (killed) is removed first.
    pub fn new(out: &Path) -> Result<Staging, Error> {
        let dir = staging_dir(out);
        if dir.exists() {
            fs::remove_dir_all(&dir).map_err(|e| {
                output_error(
                    &dir,
                    format!("cannot remove an earlier run's staging folder: {e}"),
                )
            })?;
        }
        fs::create_dir_all(&dir)
            .map_err(|e| output_error(&dir, format!("cannot create the staging folder: {e}")))?;
        Ok(Staging {
            out: out.to_path_buf(),
            dir,
            published: false,
        })
    }

    /// The folder to write the run's files into.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Move every staged file into the output folder, and remove the files
    /// of an earlier run that this one did not write.
    pub fn publish(mut self) -> Result<(), Error> {
        create_dir(&self.out)?;
        let staged_plots = self.dir.join(RUN_PLOTS);
        for name in RUN_FILES {
            let (from, to) = (self.dir.join(name), self.out.join(name));
            if from.is_file() {
                check_writable(&to)?;
                fs::rename(&from, &to).map_err(|e| output_error(&to, e))?;
            } else if to.is_file() {
                fs::remove_file(&to).map_err(|e| output_error(&to, e))?;
            }
        }
        let plots = self.out.join(RUN_PLOTS);
        let mut new_plots = Vec::new();
        if staged_plots.is_dir() {
            create_dir(&plots)?;
            for entry in fs::read_dir(&staged_plots).map_err(|e| output_error(&staged_plots, e))? {
                let from = entry.map_err(|e| output_error(&staged_plots, e))?.path();
                let Some(name) = from.file_name().map(|n| n.to_owned()) else {
                    continue;
                };
                let to = plots.join(&name);
                check_writable(&to)?;
                fs::rename(&from, &to).map_err(|e| output_error(&to, e))?;
                new_plots.push(name);
            }
        }
        // Only the SVGs pmsim writes there; anything else a user put in is kept.
        if let Ok(entries) = fs::read_dir(&plots) {
            for entry in entries.flatten() {
                let path = entry.path();
                let stale = path.extension().is_some_and(|e| e == "svg")
                    && path.is_file()
                    && !new_plots.iter().any(|n| *n == entry.file_name());
                if stale {
                    fs::remove_file(&path).map_err(|e| output_error(&path, e))?;
                }
            }
            // Left empty by this run: removed (it fails harmlessly if not empty).
            let _ = fs::remove_dir(&plots);
        }
        self.published = true;
        let _ = fs::remove_dir_all(&self.dir);
        Ok(())
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        if !self.published {
            let _ = fs::remove_dir_all(&self.dir);
        }
    }
}

/// The files a timing run streams while the chip runs: `trace.csv`, and
/// the timeline and the waveform when asked for. They are renamed into
/// place only if the run gets as far as writing its report.
pub struct Streams {
    pub trace: AtomicFile,
    pub timeline: Option<AtomicFile>,
    pub wave: Option<(WaveFormat, AtomicFile)>,
}

impl Streams {
    /// The writers the chip model streams into: the trace, and the
    /// timeline and the waveform if asked for.
    pub fn writers(
        &mut self,
    ) -> (
        &mut dyn std::io::Write,
        Option<&mut dyn std::io::Write>,
        Option<WaveformOut<'_>>,
    ) {
        let timeline = self
            .timeline
            .as_mut()
            .map(|t| t.file() as &mut dyn std::io::Write);
        let wave = self.wave.as_mut().map(|(format, f)| WaveformOut {
            format: *format,
            out: f.file(),
        });
        (self.trace.file(), timeline, wave)
    }
}

/// The writer of one run's folder: every file goes into the staging
/// folder, and into `--out` at the end ([`RunFolder::write`]). Dropped
/// before that (the run failed), it leaves `--out` as it was.
pub struct RunFolder {
    staging: Staging,
    streams: Option<Streams>,
}

impl RunFolder {
    /// A fresh staging folder for `out`, which [`check_run_dir`] checked.
    pub fn new(out: &Path) -> Result<RunFolder, Error> {
        Ok(RunFolder {
            staging: Staging::new(out)?,
            streams: None,
        })
    }

    /// Open the streamed files of a timing run: `trace.csv`, and
    /// `trace.perfetto.json` and the waveform if asked for.
    pub fn streams(
        &mut self,
        perfetto: bool,
        waveform: Option<WaveFormat>,
    ) -> Result<&mut Streams, Error> {
        let dir = self.staging.dir();
        let trace = AtomicFile::create(&dir.join("trace.csv"))?;
        let timeline = if perfetto {
            Some(AtomicFile::create(&dir.join("trace.perfetto.json"))?)
        } else {
            None
        };
        let wave = match waveform {
            Some(format) => Some((format, AtomicFile::create(&dir.join(format.file_name()))?)),
            None => None,
        };
        Ok(self.streams.insert(Streams {
            trace,
            timeline,
            wave,
        }))
    }

    /// Write the run's files and move them into `--out`: the images (a
    /// complete run only), `report.json`, `config.toml` (the provenance,
    /// then `config_toml`, the effective configuration) and the trace; for
    /// a complete run also the timeline, the waveform, `report.md` and
    /// the plots. A stopped run keeps what was counted so far, marked
    /// incomplete, and its trace; no image, no plots.
    pub fn write(
        self,
        report: &RunReport,
        pixels: &[Color],
        config: &Config,
        config_toml: &str,
    ) -> Result<(), Error> {
        let RunFolder { staging, streams } = self;
        let out = staging.dir();
        let provenance = &report.provenance;
        if report.complete {
            output::write_images(out, report.image.width, report.image.height, pixels)?;
        }
        output::write_atomic(&out.join("report.json"), report.to_json_text().as_bytes())?;
        let config_text = provenance.toml_header() + config_toml;
        output::write_atomic(&out.join("config.toml"), config_text.as_bytes())?;
        let (timeline, wave) = match streams {
            Some(Streams {
                trace,
                timeline,
                wave,
            }) => {
                trace.commit()?;
                (timeline, wave)
            }
            None => (None, None),
        };
        if !report.complete {
            // What was counted so far replaces the earlier run's files whole.
            return staging.publish();
        }
        if let Some(timeline) = timeline {
            timeline.commit()?;
        }
        if let Some((_, wave)) = wave {
            wave.commit()?;
        }
        match &report.results {
            ModeResults::Memory(m) => {
                let md = crate::run::provenance::insert_after_title(
                    &m.to_markdown(&report.scene),
                    &provenance.markdown(),
                );
                output::write_atomic(&out.join("report.md"), md.as_bytes())?;
            }
            ModeResults::Timing(t) => {
                // An import up, to the exploration layer: a run's plots and
                // its multi-chip balance are drawn by the code that draws a
                // sweep's.
                crate::explore::write_timing_extras(
                    out,
                    &t.to_markdown(&report.scene),
                    report,
                    provenance,
                    &out.join("trace.csv"),
                    config,
                )?;
            }
            ModeResults::Functional => {}
        }
        staging.publish()
    }
}
