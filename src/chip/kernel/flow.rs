//! The flow of the followed pixel's requests between units
//! (`sim.perfetto_flow_x`, `_y`): the marks the timeline draws as arrows,
//! and the controller's per-request latencies, which see the same starts
//! and ends.

use crate::chip::kernel::latency::MessageLatency;

/// Where a request of the followed pixel is in its journey between units.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FlowPhase {
    /// Sent by the controller.
    Start,
    /// Started by a unit on the way.
    Step,
    /// Its answer taken by the controller.
    End,
}

/// One step of a request of the followed pixel (`sim.perfetto_flow_x`, `_y`),
/// for the timeline's flow arrows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FlowMark {
    pub cycle: u64,
    /// The request's id, unique within its chip (replies keep it).
    pub id: u64,
    pub phase: FlowPhase,
    pub what: &'static str,
}

/// The flow marks a unit keeps for the followed pixel.
#[derive(Clone, Debug, Default)]
pub struct FlowLog {
    pixel: u32,
    pub marks: Vec<FlowMark>,
    /// Times every request (not only the followed pixel's) from its start
    /// to its end, by kind (the controller's; see [`crate::chip::kernel::latency`]).
    pub latency: Option<Box<MessageLatency>>,
}

impl FlowLog {
    pub fn new(pixel: u32) -> Self {
        FlowLog {
            pixel,
            marks: Vec::new(),
            latency: None,
        }
    }

    /// A log that follows no pixel, for a unit that sees no request's
    /// steps (no image has pixel `u32::MAX`: a side is at most
    /// `MAX_IMAGE_SIDE`).
    pub fn none() -> Self {
        FlowLog::new(u32::MAX)
    }

    /// A log that follows the pixel `sim.perfetto_flow_x`, `_y` name.
    pub fn following(config: &crate::config::Config) -> Self {
        FlowLog::new(config.sim.perfetto_flow_pixel(config.image.width))
    }

    /// The same log, also timing every request it sees start and end.
    pub fn timed(self) -> Self {
        FlowLog {
            latency: Some(Default::default()),
            ..self
        }
    }

    /// Record a step of request `id` if it is for the followed pixel.
    #[inline]
    pub fn mark(&mut self, cycle: u64, pixel: u32, id: u64, phase: FlowPhase, what: &'static str) {
        if let Some(l) = &mut self.latency {
            match phase {
                FlowPhase::Start => l.start(cycle, id),
                FlowPhase::End => l.end(cycle, id, what),
                FlowPhase::Step => {}
            }
        }
        if pixel == self.pixel {
            self.marks.push(FlowMark {
                cycle,
                id,
                phase,
                what,
            });
        }
    }
}
