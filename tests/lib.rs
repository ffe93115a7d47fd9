//! pmsim's integration tests: one binary, one module per concern.

mod analytic;
mod bandwidth;
mod chip;
mod cli;
mod common;
mod determinism;
mod explore;
mod scene_errors;
mod snapshots;
mod switches;
mod validation;
