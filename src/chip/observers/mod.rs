//! What watches a run and writes it down: the trace, the Perfetto
//! timeline, the waveforms, the report with its latency distributions, and
//! the invariants checked at its end (`conservation`: the chip's
//! conservation laws). None of them changes the run.

pub mod conservation;
pub mod distributions;
pub mod perfetto;
pub mod trace;
pub mod utilization;
pub mod waveform;
