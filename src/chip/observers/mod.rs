//! What watches a run and writes it down: the trace, the Perfetto
//! timeline, the waveforms, the report with its latency distributions, and
//! the invariants checked at its end. None of them changes the run.

pub mod distributions;
pub mod invariants;
pub mod perfetto;
pub mod report;
pub mod trace;
pub mod waveform;
