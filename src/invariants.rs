//! The invariants every run checks at its end and records in `report.json`
//! under `"invariants"`: conservation laws of the model that no
//! configuration may break. Each [`Check`] keeps the counts it compared, so
//! a reader can see what held and by how much a failure missed. A failed
//! check is an error with its own exit code ([`Error::Invariant`]).
//!
//! The checks of each mode: every mode writes every pixel exactly once
//! ([`PixelWrites`]) and only finite pixels ([`finite_image`]); memory mode adds its caches ([`crate::memsim`]); the
//! chip model adds its FIFOs, memory channels, caches, DRAM and unit states
//! ([`crate::chip::observers::conservation`]).

use std::collections::BTreeMap;

use serde::Serialize;

use crate::error::Error;

/// Whether a check held.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, schemars::JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    Holds,
    Fails,
    /// Not checked: it holds only at the end of a run, and the run was
    /// stopped before its end.
    Skipped,
}

/// One invariant, checked.
#[derive(Clone, Debug, PartialEq, Serialize, schemars::JsonSchema)]
pub struct Check {
    pub name: &'static str,
    /// The chip it is about (chip-model checks of one chip).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub chip: Option<u32>,
    /// The cache, channel or unit it is about, when there are several.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub of: Option<String>,
    pub status: Status,
    /// The counts it compared.
    pub counts: BTreeMap<&'static str, u64>,
    /// What broke it, one line each (empty when it holds).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub failures: Vec<String>,
}

impl Check {
    /// A check of `counts` that holds unless `failures` has a line.
    pub fn new(name: &'static str, counts: &[(&'static str, u64)], failures: Vec<String>) -> Self {
        Check {
            name,
            chip: None,
            of: None,
            status: if failures.is_empty() {
                Status::Holds
            } else {
                Status::Fails
            },
            counts: counts.iter().copied().collect(),
            failures,
        }
    }

    /// `left == right`, with both counts named.
    pub fn equal(
        name: &'static str,
        left: (&'static str, u64),
        right: (&'static str, u64),
    ) -> Self {
        let failures = if left.1 == right.1 {
            Vec::new()
        } else {
            vec![format!("{} {} != {} {}", left.0, left.1, right.0, right.1)]
        };
        Check::new(name, &[left, right], failures)
    }

    pub fn on_chip(mut self, chip: u32) -> Self {
        self.chip = Some(chip);
        self
    }

    pub fn of(mut self, what: impl Into<String>) -> Self {
        self.of = Some(what.into());
        self
    }

    /// The same check marked not checked (the run stopped before its end).
    pub fn skipped(mut self) -> Self {
        self.status = Status::Skipped;
        self.failures.clear();
        self
    }

    /// `name[chip]/of`, for messages.
    pub fn label(&self) -> String {
        let mut s = self.name.to_string();
        if let Some(c) = self.chip {
            s += &format!(" (chip {c}");
            if let Some(of) = &self.of {
                s += &format!(", {of}");
            }
            s += ")";
        } else if let Some(of) = &self.of {
            s += &format!(" ({of})");
        }
        s
    }
}

/// The checks of a run, as `report.json` holds them.
#[derive(Clone, Debug, PartialEq, Serialize, schemars::JsonSchema)]
pub struct Invariants {
    /// No check failed.
    pub hold: bool,
    pub checks: Vec<Check>,
}

impl Invariants {
    pub fn new(checks: Vec<Check>) -> Self {
        Invariants {
            hold: checks.iter().all(|c| c.status != Status::Fails),
            checks,
        }
    }

    /// A run's checks: whether every pixel of its `tiles` was written once
    /// (skipped unless `complete`), then its mode's `checks`.
    pub fn of_run(pixels: &PixelWrites, tiles: usize, complete: bool, checks: Vec<Check>) -> Self {
        let first = pixels.check(tiles as u64);
        let first = if complete { first } else { first.skipped() };
        Invariants::new(std::iter::once(first).chain(checks).collect())
    }

    /// The failed checks as one error, if any failed.
    pub fn error(&self) -> Option<Error> {
        let failed: Vec<String> = self
            .checks
            .iter()
            .filter(|c| c.status == Status::Fails)
            .map(|c| format!("{}: {}", c.label(), c.failures.join("; ")))
            .collect();
        (!failed.is_empty()).then(|| Error::Invariant {
            failed: failed.join(" | "),
            what: String::new(),
        })
    }
}

/// Pixels a failed `image_finite` check names, at most.
const NAMED_PIXELS: usize = 8;

/// `image_finite`: every pixel of the image is a finite colour. A NaN or
/// an infinity is no radiance: an image holding one is not a result,
/// whatever else held. Skipped unless `complete` (a stopped run has no
/// image). The failure names the first pixels, as `(x, y)` from the top
/// left.
pub fn finite_image(width: u32, pixels: &[crate::math::Color], complete: bool) -> Check {
    let bad: Vec<usize> = pixels
        .iter()
        .enumerate()
        .filter(|(_, c)| !c.is_finite())
        .map(|(i, _)| i)
        .collect();
    let mut failures = Vec::new();
    if !bad.is_empty() {
        let width = width.max(1) as usize;
        let named: Vec<String> = bad
            .iter()
            .take(NAMED_PIXELS)
            .map(|&i| format!("({}, {})", i % width, i / width))
            .collect();
        failures.push(format!(
            "{} of {} pixels are not finite (NaN or infinite), at (x, y) {}{}",
            bad.len(),
            pixels.len(),
            named.join(", "),
            if bad.len() > NAMED_PIXELS {
                ", ..."
            } else {
                ""
            }
        ));
    }
    let check = Check::new(
        "image_finite",
        &[
            ("pixels", pixels.len() as u64),
            ("not_finite", bad.len() as u64),
        ],
        failures,
    );
    if complete { check } else { check.skipped() }
}

/// How often each pixel of the image was written when the tiles were put
/// together: exactly once each, or the tiles overlap or leave holes.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PixelWrites {
    /// Per pixel, saturating at 255.
    counts: Vec<u8>,
    tiles: u64,
}

impl PixelWrites {
    pub fn new(pixels: usize) -> Self {
        PixelWrites {
            counts: vec![0; pixels],
            tiles: 0,
        }
    }

    /// Pixel `p` was written.
    #[inline]
    pub fn record(&mut self, p: u32) {
        let c = &mut self.counts[p as usize];
        *c = c.saturating_add(1);
    }

    /// A tile was put into the image.
    pub fn record_tile(&mut self) {
        self.tiles += 1;
    }

    /// `pixels_written_once`: every pixel written exactly once, by `tiles`
    /// tiles in all (the image's tile count).
    pub fn check(&self, tiles: u64) -> Check {
        let once = self.counts.iter().filter(|&&c| c == 1).count() as u64;
        let never = self.counts.iter().filter(|&&c| c == 0).count() as u64;
        let more = self.counts.len() as u64 - once - never;
        let mut failures = Vec::new();
        if never > 0 {
            failures.push(format!("{never} pixels never written"));
        }
        if more > 0 {
            failures.push(format!("{more} pixels written more than once"));
        }
        if self.tiles != tiles {
            failures.push(format!("{} tiles put in, of {tiles}", self.tiles));
        }
        Check::new(
            "pixels_written_once",
            &[
                ("pixels", self.counts.len() as u64),
                ("written_once", once),
                ("never_written", never),
                ("written_more_than_once", more),
                ("tiles", tiles),
                ("tiles_put_in", self.tiles),
            ],
            failures,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pixels_written_once_holds_and_names_holes_and_overlaps() {
        let mut w = PixelWrites::new(4);
        for p in 0..4 {
            w.record(p);
        }
        w.record_tile();
        let c = w.check(1);
        assert_eq!(c.status, Status::Holds);
        assert_eq!(c.counts["written_once"], 4);
        w.record(2);
        let mut holes = PixelWrites::new(4);
        holes.record(0);
        holes.record_tile();
        assert_eq!(
            w.check(1).failures,
            ["1 pixels written more than once".to_string()]
        );
        assert_eq!(
            holes.check(2).failures,
            [
                "3 pixels never written".to_string(),
                "1 tiles put in, of 2".to_string()
            ]
        );
    }

    #[test]
    fn a_non_finite_pixel_fails_the_image_and_is_named() {
        use crate::math::Color;
        let mut image = vec![Color::splat(0.5); 6];
        assert_eq!(finite_image(3, &image, true).status, Status::Holds);
        image[4] = Color::new(0.0, f32::NAN, 0.0);
        image[5] = Color::splat(f32::INFINITY);
        let c = finite_image(3, &image, true);
        assert_eq!(c.status, Status::Fails);
        assert_eq!(c.counts["not_finite"], 2);
        assert_eq!(
            c.failures,
            ["2 of 6 pixels are not finite (NaN or infinite), at (x, y) (1, 1), (2, 1)"]
        );
        assert_eq!(finite_image(3, &image, false).status, Status::Skipped);
    }

    #[test]
    fn a_failed_check_is_an_error_with_its_own_exit_code() {
        let ok = Check::equal("a", ("x", 1), ("y", 1));
        let bad = Check::equal("b", ("x", 1), ("y", 2)).on_chip(3).of("fifo");
        let skipped = Check::equal("c", ("x", 1), ("y", 2)).skipped();
        assert!(Invariants::new(vec![ok.clone(), skipped]).error().is_none());
        let all = Invariants::new(vec![ok, bad]);
        assert!(!all.hold);
        let e = all.error().expect("one failed");
        assert_eq!(e.exit_code(), 8);
        assert!(
            e.to_string().contains("b (chip 3, fifo): x 1 != y 2"),
            "{e}"
        );
    }
}
