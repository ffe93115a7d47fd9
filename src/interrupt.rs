//! Ctrl-C (SIGINT) and SIGTERM: the first asks the work in progress to stop
//! cleanly (a run writes what it has counted, marked incomplete, or
//! nothing; a sweep finishes no new point and says what finished); a second
//! exits at once, leaving only temporary files (never a file under its
//! final name that looks complete).
//!
//! Work that cannot stop in the middle (parsing a scene, building its BVH,
//! tracing photons, planning a sweep, starting threads) runs under an
//! [`Abandon`] guard: it writes nothing, so an interrupt then ends the
//! process at once with the guard's message, instead of after the work.

use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};

static INTERRUPTED: AtomicBool = AtomicBool::new(false);

/// The message of the work running under an [`Abandon`] guard, if any.
static ABANDONED: Mutex<Option<String>> = Mutex::new(None);

/// While alive, an interrupt ends the process at once (exit code
/// [`EXIT_CODE`]) with `pmsim: error: interrupted: <what>`: for work that
/// has written nothing and has no point to stop at. Dropped, interrupts
/// are back to asking the work to stop cleanly.
#[must_use = "the work is abandonable only while the guard lives"]
pub struct Abandon(());

impl Abandon {
    /// `what` says what was going on and that nothing was written, e.g.
    /// `while loading the scene; nothing written to out`.
    pub fn new(what: impl Into<String>) -> Abandon {
        let what = what.into();
        // An interrupt that came before the guard is honoured now.
        if interrupted() {
            exit_abandoned(&what);
        }
        *ABANDONED.lock().unwrap_or_else(|e| e.into_inner()) = Some(what);
        Abandon(())
    }

    /// Say what is going on now (the next phase of the same work).
    pub fn now(&self, what: impl Into<String>) {
        *ABANDONED.lock().unwrap_or_else(|e| e.into_inner()) = Some(what.into());
        if interrupted() {
            self.check();
        }
    }

    fn check(&self) {
        if let Some(what) = ABANDONED
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .as_deref()
        {
            exit_abandoned(what);
        }
    }
}

impl Drop for Abandon {
    fn drop(&mut self) {
        *ABANDONED.lock().unwrap_or_else(|e| e.into_inner()) = None;
    }
}

fn exit_abandoned(what: &str) -> ! {
    eprintln!("pmsim: error: interrupted: {what}");
    std::process::exit(EXIT_CODE);
}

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
        // try_lock: the guard's owner may hold the lock for an instant; the
        // interrupt flag is set, so the guard's next `now` or drop sees it.
        if let Ok(abandoned) = ABANDONED.try_lock()
            && let Some(what) = abandoned.as_deref()
        {
            exit_abandoned(what);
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
