//! The checks of a run before it starts ([`check_run`]): the watchdogs
//! and the output flags against the mode, the chip's configuration, the
//! thread pool (`--threads`), and the memory the run will hold.

use crate::chip::Limits;
use crate::config::Config;
use crate::error::Error;
use crate::run::setup::MAX_THREADS;
use crate::run::{Mode, RunArgs};
use crate::scene::Scene;

/// A pool of `threads` workers (`--threads`; None: one per core).
pub fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool, Error> {
    let error = |message: String| Error::Config {
        key: "--threads".into(),
        message,
    };
    if threads == Some(0) {
        return Err(error("must be at least 1".into()));
    }
    if let Some(n) = threads.filter(|&n| n > MAX_THREADS) {
        return Err(error(format!(
            "must be at most {MAX_THREADS} (got {n}); the image does not depend on it"
        )));
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads.unwrap_or(0))
        .build()
        .map_err(|e| error(e.to_string()))
}

/// `--max-cycles` and `--timeout`, checked: timing mode only, positive.
fn watchdogs(args: &RunArgs) -> Result<Limits, Error> {
    let asked = args.max_cycles.is_some() || args.timeout.is_some();
    if asked && args.mode != Mode::Timing {
        return Err(Error::Config {
            key: if args.max_cycles.is_some() {
                "--max-cycles"
            } else {
                "--timeout"
            }
            .into(),
            message: "a watchdog stops the chip model: use --mode timing".into(),
        });
    }
    if args.max_cycles == Some(0) {
        return Err(Error::Config {
            key: "--max-cycles".into(),
            message: "must be at least 1".into(),
        });
    }
    let timeout = match args.timeout {
        None => None,
        Some(t) if t.is_finite() && t > 0.0 && t < 1e9 => {
            Some(std::time::Duration::from_secs_f64(t))
        }
        Some(t) => {
            return Err(Error::Config {
                key: "--timeout".into(),
                message: format!(
                    "must be a positive number of seconds below 1e9 (31 years); got {t}"
                ),
            });
        }
    };
    Ok(Limits {
        max_cycles: args.max_cycles,
        timeout,
        threads: None,
    })
}

/// Everything checked before a run starts, in this order: the watchdogs
/// and the output flags against the mode, the chip's configuration (timing
/// mode), the thread pool, and the memory this mode holds on these threads
/// for this scene. Returns the pool and the chip's limits.
pub fn check_run(
    args: &RunArgs,
    config: &Config,
    scene: &Scene,
) -> Result<(rayon::ThreadPool, Limits), Error> {
    let limits = watchdogs(args)?;
    let size = crate::limits::SceneSize::of(scene);
    if args.mode == Mode::Timing {
        crate::chip::check_config(config, size)?;
        if let Some(format) = args.waveform {
            crate::chip::observers::waveform::check(config, format, size)?;
        }
    } else if args.perfetto {
        return Err(Error::Config {
            key: "--perfetto".into(),
            message: "a timeline needs the chip model: use --mode timing".into(),
        });
    } else if args.waveform.is_some() {
        return Err(Error::Config {
            key: "--waveform".into(),
            message: "a waveform needs the chip model: use --mode timing".into(),
        });
    }
    let pool = thread_pool(args.threads)?;
    let limits = Limits {
        threads: Some(pool.current_num_threads()),
        ..limits
    };
    let mode = match args.mode {
        Mode::Functional => crate::limits::RunMode::Functional,
        Mode::Memory => crate::limits::RunMode::Memory,
        Mode::Timing => crate::limits::RunMode::Timing,
    };
    crate::limits::check_run(config, mode, pool.current_num_threads(), size)?;
    Ok((pool, limits))
}
