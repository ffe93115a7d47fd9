//! `pmsim run`'s console while it runs: notes on stderr and a progress
//! bar (photon maps, then the tiles with an eta), both off with `--quiet`.

use std::sync::OnceLock;

use indicatif::{ProgressBar, ProgressStyle};

use super::Observer;

/// The observer of a run on a terminal.
pub struct Console {
    quiet: bool,
    bar: OnceLock<ProgressBar>,
}

impl Console {
    pub fn new(quiet: bool) -> Console {
        Console {
            quiet,
            bar: OnceLock::new(),
        }
    }

    fn with_bar(&self, f: impl FnOnce(&ProgressBar)) {
        if let Some(bar) = self.bar.get() {
            f(bar);
        }
    }
}

/// The progress bar's look once the tiles are known: their count and an eta.
fn tiles_style() -> ProgressStyle {
    ProgressStyle::with_template(
        "{spinner} {msg:>12} [{bar:40}] {pos}/{len} tiles, {elapsed} (eta {eta})",
    )
    .expect("valid template")
    .progress_chars("=> ")
}

fn progress_bar(quiet: bool) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(0);
    // No tile count until there is one: a "0/0 tiles" would read as no work.
    bar.set_style(
        ProgressStyle::with_template("{spinner} {msg:>12} {elapsed}").expect("valid template"),
    );
    bar.set_message("photon maps");
    bar.enable_steady_tick(std::time::Duration::from_millis(200));
    bar
}

impl Observer for Console {
    fn note(&self, text: &str) {
        if !self.quiet {
            eprintln!("pmsim: note: {text}");
        }
    }

    fn started(&self) {
        self.bar.get_or_init(|| progress_bar(self.quiet));
    }

    fn simulating(&self) {
        self.with_bar(|bar| bar.set_message("simulating"));
    }

    fn tiles(&self, done: u64, total: u64) {
        self.with_bar(|bar| {
            if bar.length() != Some(total) {
                bar.set_style(tiles_style());
                bar.set_length(total);
                bar.set_message("tiles");
            }
            bar.set_position(done);
        });
    }

    fn finished(&self) {
        self.with_bar(ProgressBar::finish_and_clear);
    }
}
