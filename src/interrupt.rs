//! Ctrl-C (SIGINT) and SIGTERM: the first asks the work in progress to stop
//! cleanly (a run writes what it has counted, marked incomplete, or
//! nothing; a sweep finishes no new point and says what finished); a second
//! exits at once, leaving only temporary files (never a file under its
//! final name that looks complete).

use std::sync::atomic::{AtomicBool, Ordering};

static INTERRUPTED: AtomicBool = AtomicBool::new(false);

/// The `limit` of the [`crate::Error::Stopped`] a timing run returns when
/// interrupted.
pub const LIMIT: &str = "an interrupt (Ctrl-C or SIGTERM)";

/// Exit code of an interrupted command (128 + SIGINT, as shells report it).
pub const EXIT_CODE: i32 = 130;

/// Catch Ctrl-C and SIGTERM for the rest of the process.
pub fn install() {
    // Only fails if a handler is already set, which is then ours.
    let _ = ctrlc::set_handler(|| {
        if INTERRUPTED.swap(true, Ordering::SeqCst) {
            eprintln!("pmsim: interrupted twice: exiting now");
            std::process::exit(EXIT_CODE);
        }
        eprintln!("pmsim: interrupted: stopping cleanly (again to exit now)");
    });
}

/// Whether a stop was asked for.
#[inline]
pub fn interrupted() -> bool {
    INTERRUPTED.load(Ordering::Relaxed)
}

/// Ask the process `pid` (a point's run) to stop as this one does.
#[cfg(unix)]
pub fn forward(pid: u32) {
    // SAFETY: kill(2) with a valid signal number has no memory effects.
    unsafe {
        libc::kill(pid as libc::pid_t, libc::SIGINT);
    }
}

#[cfg(not(unix))]
pub fn forward(_pid: u32) {}
