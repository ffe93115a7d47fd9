//! SVG plots, drawn with plotters: line charts for sweeps, and the time
//! series of a run's `trace.csv` (unit states, FIFO occupancy, DRAM
//! bandwidth). The trace is read by column name and its components are
//! taken as they come, so new units, FIFOs or chips need no change here.
//! The SVG text depends only on the data, so a plot is deterministic.

mod draw;
mod line;
mod time_series;

pub use line::{Chart, Series, latency, line_chart, wants_log};
pub use time_series::{dram_bandwidth, fifo_occupancy, run_plots, unit_states};
