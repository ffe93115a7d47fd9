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
    photon_maps_bar(ProgressBar::new(0))
}

/// `bar` as it starts, while the photon maps are traced.
fn photon_maps_bar(bar: ProgressBar) -> ProgressBar {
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

#[cfg(test)]
mod tests {
    use super::*;
    use indicatif::{InMemoryTerm, ProgressDrawTarget};

    /// The bar drawn on a terminal at each step of a run: no tile count
    /// ("0/0 tiles") before the tiles are known, then theirs.
    #[test]
    fn the_bar_counts_tiles_only_once_they_are_known() {
        let term = InMemoryTerm::new(2, 120);
        let target = ProgressDrawTarget::term_like(Box::new(term.clone()));
        let console = Console::new(false);
        let bar = photon_maps_bar(ProgressBar::with_draw_target(Some(0), target));
        // Drawn on each `tick` below rather than by the steady ticker's thread.
        bar.disable_steady_tick();
        console
            .bar
            .set(bar.clone())
            .expect("a new console has no bar");
        let screen = || {
            bar.tick();
            term.contents()
        };
        console.started();
        let maps = screen();
        assert!(maps.contains("photon maps"), "{maps:?}");
        console.simulating();
        let simulating = screen();
        assert!(simulating.contains("simulating"), "{simulating:?}");
        for before in [&maps, &simulating] {
            assert!(!before.contains("tiles"), "{before:?}");
        }
        console.tiles(0, 4);
        assert!(screen().contains("0/4 tiles"), "{:?}", term.contents());
        console.tiles(3, 4);
        assert!(screen().contains("3/4 tiles"), "{:?}", term.contents());
    }
}
