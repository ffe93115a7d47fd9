//! The deadlock window of a timing run ([`check_deadlock_window`]): the
//! longest a healthy chip may move nothing.

use crate::config::Config;
use crate::error::Error;

/// [cycles] A request's cycles in the channels to a cache and back.
pub const CHANNEL_CYCLES: f64 = 2.0;

/// [cycles] The longest a memory request may wait with nothing moving:
/// its channels, the L1 hit, the L2 hit (with an L2) and its channels, the
/// DRAM latency, a line's transfer on the bus, and the fill's way back.
pub fn longest_memory_wait(config: &Config) -> u64 {
    let m = &config.memory;
    let clock = config.chip.clock_ghz;
    let l2 = if m.l2_kib > 0 {
        m.l2_hit_cycles as u64 + CHANNEL_CYCLES as u64
    } else {
        0
    };
    let transfer = (m.line_bytes as f64 / m.dram_bytes_per_cycle(clock)).ceil() as u64;
    CHANNEL_CYCLES as u64 + m.hit_cycles as u64 + l2 + m.dram_latency_cycles(clock) + transfer + 2
}

/// [cycles] The cycles a message of `bytes` occupies its link (1 with
/// `fifos.link_bytes_per_cycle = 0`: a message a cycle).
pub(super) fn link_cycles(config: &Config, bytes: u32) -> u64 {
    match config.fifos.link_bytes_per_cycle {
        0 => 1,
        width => bytes.div_ceil(width).max(1) as u64,
    }
}

/// [bytes] The largest message a final-gather ray sends on a link: its
/// request, its secondary hit or its result.
pub(super) fn final_gather_message_bytes() -> u32 {
    use crate::chip::messages::{FinalGatherRequest, IndirectResult, Message, SecondaryHit};
    [
        FinalGatherRequest::FIXED_BYTES,
        SecondaryHit::FIXED_BYTES,
        IndirectResult::FIXED_BYTES,
    ]
    .into_iter()
    .flatten()
    .max()
    .unwrap_or(0)
}

/// `(cycles, why)`: the longest stretch a healthy timing run of `config`
/// may have in which no unit is busy and nothing moves: a memory request
/// waiting out its fixed latencies ([`longest_memory_wait`]), or a message
/// crossing a narrow link. `sim.deadlock_cycles` must exceed twice it.
pub fn quiet_stretch(config: &Config) -> (u64, String) {
    let wait = longest_memory_wait(config);
    let link = if config.fifos.link_bytes_per_cycle == 0 {
        0
    } else {
        link_cycles(
            config,
            crate::chip::messages::largest_link_message_bytes(config),
        )
    };
    if link > wait {
        (
            link,
            format!(
                "the largest message on a link ({link} cycles at fifos.link_bytes_per_cycle = {})",
                config.fifos.link_bytes_per_cycle
            ),
        )
    } else {
        (
            wait,
            format!(
                "the longest memory wait: the channels, the cache hit time, the L2 hit time \
                 (memory.l2_hit_cycles, with an L2) both ways, the DRAM latency and a line's \
                 transfer ({wait} cycles at this clock)"
            ),
        )
    }
}

/// Refuse a timing run of `config` whose deadlock window a healthy chip
/// could outlast ([`quiet_stretch`]).
pub fn check_deadlock_window(config: &Config) -> Result<(), Error> {
    let (quiet, why) = quiet_stretch(config);
    if config.sim.deadlock_cycles <= 2 * quiet {
        return Err(Error::Config {
            key: "sim.deadlock_cycles".into(),
            message: format!(
                "must exceed twice {why}, so at least {}; got {}",
                2 * quiet + 1,
                config.sim.deadlock_cycles
            ),
        });
    }
    Ok(())
}
