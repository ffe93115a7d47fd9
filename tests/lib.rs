//! pmsim's integration tests: one binary, one module per concern.

mod analytic;
mod chip;
mod cli;
mod common;
mod determinism;
mod dramsim;
mod explore;
mod scene_errors;
mod snapshots;
mod switches;
mod validation;
