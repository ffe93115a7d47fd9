//! The deadlock window of a timing run ([`check_deadlock_window`]): the
//! longest a healthy chip may move nothing.

use crate::config::Config;
use crate::error::Error;

/// [cycles] A request's cycles in the channels to a cache and back.
pub const CHANNEL_CYCLES: f64 = 2.0;

/// [cycles] The longest a memory request may wait with nothing moving:
/// its channels, the L1 hit, the L2 hit (with an L2) and its channels, the
/// DRAM's latency ([`dram_latency_bound`]), a line's transfer on the bus,
/// and the fill's way back.
pub fn longest_memory_wait(config: &Config) -> u64 {
    memory_wait(config, dram_latency_bound(config))
}

/// [cycles] What a memory request's wait is at most on average over a
/// run: [`longest_memory_wait`] with the DRAM's mean latency bound
/// ([`dram_mean_latency_bound`]; the same for the fixed model).
pub fn mean_memory_wait(config: &Config) -> u64 {
    memory_wait(config, dram_mean_latency_bound(config))
}

/// [cycles] A memory request's wait at a DRAM latency of `dram` cycles.
fn memory_wait(config: &Config, dram: u64) -> u64 {
    let m = &config.memory;
    let clock = config.chip.clock_ghz;
    let l2 = if m.l2_kib > 0 {
        m.l2_hit_cycles as u64 + CHANNEL_CYCLES as u64
    } else {
        0
    };
    let transfer = (m.line_bytes as f64 / m.dram_bytes_per_cycle(clock)).ceil() as u64;
    CHANNEL_CYCLES as u64 + m.hit_cycles as u64 + l2 + dram + transfer + 2
}

/// Timings of a DRAMsim3 part that are not on a request's path: the
/// refresh intervals, and the exits from power-down and self-refresh,
/// which pmsim's configuration of DRAMsim3 never enters.
const OFF_THE_PATH: [&str; 6] = ["tREFI", "tREFIb", "tXS", "tXP", "tCKE", "tCKESR"];

/// [cycles] The longest the DRAM of `config` may hold one request with
/// nothing else moving. The fixed model: `memory.dram_latency_ns`.
/// DRAMsim3 (`memory.dram_model = "dramsim3"`, whose latency varies with
/// the rows, the banks and refresh): every other timing of its part once
/// (a refresh under way, the open row's remaining active time, write
/// recovery or read-to-precharge and its precharge, the activate and the
/// activates before it, the bus turn-around, the column latency), then
/// each burst of the line at the larger of its data time and the
/// column-to-column time, plus a clock into and one out of the DRAM's
/// clock. `tests/dramsim.rs` holds it above the latencies measured.
pub fn dram_latency_bound(config: &Config) -> u64 {
    use crate::config::chip::DramModel;
    let m = &config.memory;
    let clock = config.chip.clock_ghz;
    match m.dram_model {
        DramModel::Fixed => m.dram_latency_cycles(clock),
        DramModel::Dramsim3 => {
            let part = m.dramsim3_part.spec();
            let timing = |key: &str| timing(part, key);
            let once: u64 = part
                .timing
                .iter()
                .filter(|t| !OFF_THE_PATH.contains(&t.0))
                .map(|t| t.1 as u64)
                .sum();
            let bursts = (m.line_bytes as u64).div_ceil(part.burst_bytes()).max(1);
            let per_burst = part
                .burst_clocks()
                .max(timing("tCCD_L"))
                .max(timing("tCCD_S"));
            let clocks = once + bursts * per_burst + 2;
            (clocks as f64 * part.tck_ns * clock).ceil() as u64
        }
    }
}

/// [cycles] The DRAM's latency of `config` on average at most, besides
/// its queueing (which the bus time per line bounds, [`dram_line_cycles`]):
/// the fixed model's `memory.dram_latency_ns`; with DRAMsim3, each request
/// a row miss after a write (the bus turn-around or write recovery, the
/// precharge, the activate, the column latency and the line's bursts),
/// stretched by the share of time refresh takes (tRFC / tREFI), plus a
/// clock into and one out of the DRAM's clock.
pub fn dram_mean_latency_bound(config: &Config) -> u64 {
    use crate::config::chip::DramModel;
    let m = &config.memory;
    if m.dram_model == DramModel::Fixed {
        return m.dram_latency_cycles(config.chip.clock_ghz);
    }
    let part = m.dramsim3_part.spec();
    let t = |key: &str| timing(part, key) as f64;
    let bursts = (m.line_bytes as f64 / part.burst_bytes() as f64)
        .ceil()
        .max(1.0);
    let per_burst = (part.burst_clocks() as f64)
        .max(t("tCCD_L"))
        .max(t("tCCD_S"));
    let activate = t("tRCD").max(t("tRCDRD")).max(t("tRCDWR"));
    let clocks = t("tWR").max(t("tWTR_L")).max(t("tRTP"))
        + t("tRTRS")
        + t("tRP")
        + activate
        + t("CL").max(t("CWL"))
        + bursts * per_burst;
    let stretched = clocks / refresh_share_left(part) + 2.0;
    (stretched * part.tck_ns * config.chip.clock_ghz).ceil() as u64
}

/// The share of a DRAMsim3 part's time refresh leaves (1 - tRFC / tREFI).
fn refresh_share_left(part: &crate::chip::memory::dram_parts::PartSpec) -> f64 {
    let refresh = timing(part, "tRFC") as f64 / (timing(part, "tREFI").max(1) as f64);
    (1.0 - refresh).max(0.5)
}

/// [cycles] The DRAM's time per line of `config` at its most loaded: the
/// line on the bus at `memory.dram_bytes_per_cycle`, or with DRAMsim3, if
/// longer, each line a row miss: its bursts, but at least the activate
/// spacing a rank allows (tFAW / 4, tRRD_S) per row it spans, over the
/// channels, stretched by the share of time refresh takes (tRFC / tREFI).
/// The lines are taken to spread over the banks as the part's address
/// mapping spreads consecutive rows (one bank's row cycle, tRAS + tRP,
/// is shorter than the activates of its rank's other banks in between).
pub fn dram_line_cycles(config: &Config) -> f64 {
    use crate::config::chip::DramModel;
    let m = &config.memory;
    let clock = config.chip.clock_ghz;
    let bus = m.line_bytes as f64 / m.dram_bytes_per_cycle(clock);
    if m.dram_model == DramModel::Fixed {
        return bus;
    }
    let part = m.dramsim3_part.spec();
    let timing = |key: &str| timing(part, key) as f64;
    let channels = part.channels(m.dram_gbps).unwrap_or(1) as f64;
    let row_bytes =
        (part.columns * part.device_width / 8 * (part.bus_width / part.device_width)) as f64;
    let rows = (m.line_bytes as f64 / row_bytes).ceil().max(1.0);
    let bursts = (m.line_bytes as f64 / part.burst_bytes() as f64)
        .ceil()
        .max(1.0);
    let spacing = (timing("tFAW") / 4.0).max(timing("tRRD_S"));
    let clocks = (bursts * part.burst_clocks() as f64).max(rows * spacing);
    let miss = clocks * part.tck_ns * clock / channels / refresh_share_left(part);
    bus.max(miss)
}

/// [clocks] The timing `key` of `part` (0 if it has none).
fn timing(part: &crate::chip::memory::dram_parts::PartSpec, key: &str) -> u64 {
    part.timing
        .iter()
        .find(|t| t.0 == key)
        .map_or(0, |t| t.1 as u64)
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
