//! pmsim's integration tests: one binary, one module per concern.

mod analytic;
mod bandwidth;
mod chip;
mod cli;
mod common;
mod corpus;
mod determinism;
mod dramsim;
mod explore;
mod extremes;
mod hostile;
mod hostile_inputs;
mod interrupts;
mod invariants;
mod kernel;
mod memory_estimate;
mod outputs;
mod paper;
mod proptests;
mod scene_errors;
mod snapshots;
mod switches;
mod trace_estimate;
mod validation;
mod watchdogs;
mod waveform;
