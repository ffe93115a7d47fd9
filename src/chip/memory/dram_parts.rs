//! The DRAM parts that `memory.dram_model = "dramsim3"` simulates, and the
//! DRAMsim3 configuration file pmsim writes for one of them.
//!
//! Each [`PartSpec`] holds a real device's geometry and datasheet timings
//! (in clocks of the part), the same numbers DRAMsim3's own configurations
//! of those parts carry. pmsim writes the file itself from the chip's
//! configuration ([`dramsim3_ini`]): the channel count from
//! `memory.dram_gbps` (a power of two times the part's channel rate), each
//! channel's transaction queue from `memory.dram_queue`, one rank whose size
//! follows from the geometry (so DRAMsim3 prints no warning), and no output
//! files beyond the ones DRAMsim3 always opens. This file is pure Rust and
//! builds without the `dramsim3` feature (the validation needs the channel
//! rates); the unit that runs DRAMsim3 is `crate::chip::memory::dramsim`.

use std::fmt::Write;

use crate::config::chip::DramPart;

/// One DRAM part: a channel's geometry and timing, and the address mapping.
#[derive(Debug)]
pub struct PartSpec {
    /// The value of `memory.dramsim3_part`.
    pub name: &'static str,
    /// DRAMsim3's protocol name.
    pub protocol: &'static str,
    pub bankgroups: u32,
    pub banks_per_group: u32,
    pub rows: u32,
    /// Columns as DRAMsim3 reads them (for HBM it doubles them: prefetch 2).
    pub columns: u32,
    /// [bits] Data width of one device.
    pub device_width: u32,
    /// [bits] Data width of one channel (devices side by side).
    pub bus_width: u32,
    /// [beats] Burst length.
    pub burst_length: u32,
    /// [ns] Clock period.
    pub tck_ns: f64,
    /// [clocks] `(DRAMsim3 key, value)` of the `[timing]` section.
    pub timing: &'static [(&'static str, u32)],
    /// DRAMsim3's address mapping, most significant field first.
    pub address_mapping: &'static str,
}

/// Micron MT41K512M8 (4 Gb x8) at DDR3-1600K, 11-11-11: eight devices make
/// a 64-bit channel of 12.8 GB/s with 8 KiB rows; two channels are the
/// 128-bit, 1.6 GT/s, 25.6 GB/s interface of the `era2007` preset.
const DDR3_1600: PartSpec = PartSpec {
    name: "DDR3_1600",
    protocol: "DDR3",
    bankgroups: 1,
    banks_per_group: 8,
    rows: 65_536,
    columns: 1024,
    device_width: 8,
    bus_width: 64,
    burst_length: 8,
    tck_ns: 1.25,
    timing: &[
        ("AL", 0),
        ("CL", 11),
        ("CWL", 8),
        ("tRCD", 11),
        ("tRP", 11),
        ("tRAS", 28),
        ("tRFC", 208),
        ("tREFI", 6240),
        ("tRPRE", 0),
        ("tWPRE", 0),
        ("tRRD_S", 5),
        ("tRRD_L", 5),
        ("tWTR_S", 6),
        ("tWTR_L", 6),
        ("tFAW", 24),
        ("tWR", 12),
        ("tRTP", 6),
        ("tCCD_S", 4),
        ("tCCD_L", 4),
        ("tCKE", 4),
        ("tCKESR", 5),
        ("tXS", 216),
        ("tXP", 5),
        ("tRTRS", 1),
    ],
    // Row, rank, bank, column: consecutive 8 KiB rows alternate channels.
    address_mapping: "rorababgchco",
};

/// One 128-bit HBM2 channel of an 8 Gb die at 2 Gb/s per pin (JESD235A
/// timings, 1 GHz clock, BL4): 32 GB/s with 2 KiB rows; eight channels
/// are one stack, the 256 GB/s of the `modern` preset.
const HBM2: PartSpec = PartSpec {
    name: "HBM2",
    protocol: "HBM2",
    bankgroups: 4,
    banks_per_group: 4,
    rows: 32_768,
    columns: 64,
    device_width: 128,
    bus_width: 128,
    burst_length: 4,
    tck_ns: 1.0,
    timing: &[
        ("CL", 14),
        ("CWL", 4),
        ("tRCDRD", 14),
        ("tRCDWR", 14),
        ("tRP", 14),
        ("tRAS", 34),
        ("tRFC", 260),
        ("tREFI", 3900),
        ("tREFIb", 128),
        ("tRPRE", 1),
        ("tWPRE", 1),
        ("tRRD_S", 4),
        ("tRRD_L", 6),
        ("tWTR_S", 6),
        ("tWTR_L", 8),
        ("tFAW", 30),
        ("tWR", 16),
        ("tRTP", 6),
        ("tCCD_S", 1),
        ("tCCD_L", 2),
        ("tXS", 268),
        ("tCKE", 8),
        ("tCKESR", 10),
        ("tXP", 8),
    ],
    // Row, rank, bank group, bank, column: consecutive 2 KiB rows
    // go round the channels.
    address_mapping: "rorabgbachco",
};

impl DramPart {
    pub fn spec(self) -> &'static PartSpec {
        match self {
            DramPart::Ddr3_1600 => &DDR3_1600,
            DramPart::Hbm2 => &HBM2,
        }
    }
}

/// Most channels a part may have.
pub const MAX_CHANNELS: u32 = 64;

impl PartSpec {
    /// [bytes] One burst: one DRAMsim3 transaction.
    pub fn burst_bytes(&self) -> u64 {
        (self.bus_width / 8 * self.burst_length) as u64
    }

    /// [clocks] Data-bus time of one burst (double data rate).
    pub fn burst_clocks(&self) -> u64 {
        (self.burst_length / 2) as u64
    }

    /// [clocks] From a read command to its data's end, as DRAMsim3
    /// computes it: `AL + CL` and the burst's clocks.
    pub fn read_delay_clocks(&self) -> u64 {
        let timing = |key: &str| {
            self.timing
                .iter()
                .find(|t| t.0 == key)
                .map_or(0, |t| t.1 as u64)
        };
        timing("AL") + timing("CL") + self.burst_clocks()
    }

    /// [GB/s] Peak bandwidth of one channel.
    pub fn channel_gbps(&self) -> f64 {
        self.burst_bytes() as f64 / (self.burst_clocks() as f64 * self.tck_ns)
    }

    /// [MiB] One rank of one channel, as DRAMsim3 computes it.
    pub fn rank_mib(&self) -> u64 {
        let columns = if self.protocol.starts_with("HBM") {
            self.columns * 2
        } else {
            self.columns
        };
        let page_bytes = (columns * self.device_width / 8) as u64;
        let bank_mib = page_bytes * (self.rows as u64 / 1024) / 1024;
        let devices = (self.bus_width / self.device_width) as u64;
        bank_mib * (self.bankgroups * self.banks_per_group) as u64 * devices
    }

    /// The channel count that gives `dram_gbps`: a power of two from 1 to
    /// [`MAX_CHANNELS`] (DRAMsim3 maps addresses to channels by bits), or
    /// why `dram_gbps` has none.
    pub fn channels(&self, dram_gbps: f64) -> Result<u32, String> {
        let per = self.channel_gbps();
        let n = dram_gbps / per;
        let channels = n.round().max(1.0) as u32;
        if channels.is_power_of_two()
            && channels <= MAX_CHANNELS
            && (n - channels as f64).abs() <= 1e-3 * n
        {
            return Ok(channels);
        }
        let examples: Vec<String> = [1.0, 2.0, 4.0, 8.0]
            .iter()
            .map(|k| format!("{}", k * per))
            .collect();
        Err(format!(
            "with memory.dram_model = \"dramsim3\" and memory.dramsim3_part = \"{}\" \
             ({per} GB/s per channel), must be a power of two from 1 to {MAX_CHANNELS} \
             times {per} ({}, ...); got {dram_gbps}",
            self.name,
            examples.join(", ")
        ))
    }
}

/// The DRAMsim3 configuration of `part` with `channels` channels, each
/// with a transaction queue of `queue` requests (reads and writes each).
pub fn dramsim3_ini(part: &PartSpec, channels: u32, queue: u32) -> String {
    let mut s = format!(
        "; Written by pmsim for memory.dramsim3_part = \"{}\" (src/chip/memory/dram_parts.rs).\n",
        part.name
    );
    let _ = write!(
        s,
        "[dram_structure]\nprotocol = {}\nbankgroups = {}\nbanks_per_group = {}\n\
         rows = {}\ncolumns = {}\ndevice_width = {}\nBL = {}\n\n[timing]\ntCK = {}\n",
        part.protocol,
        part.bankgroups,
        part.banks_per_group,
        part.rows,
        part.columns,
        part.device_width,
        part.burst_length,
        part.tck_ns
    );
    for (key, value) in part.timing {
        let _ = writeln!(s, "{key} = {value}");
    }
    let _ = write!(
        s,
        "\n[system]\nchannel_size = {}\nchannels = {channels}\nbus_width = {}\n\
         address_mapping = {}\nqueue_structure = PER_BANK\n\
         refresh_policy = RANK_LEVEL_STAGGERED\nrow_buf_policy = OPEN_PAGE\n\
         cmd_queue_size = 8\ntrans_queue_size = {}\n\n\
         [other]\nepoch_period = {}\noutput_level = 0\n",
        part.rank_mib(),
        part.bus_width,
        part.address_mapping,
        queue.max(1),
        i32::MAX
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_parts_have_the_presets_rates_and_64_byte_bursts() {
        let ddr3 = DramPart::Ddr3_1600.spec();
        assert_eq!(ddr3.burst_bytes(), 64);
        assert!((ddr3.channel_gbps() - 12.8).abs() < 1e-9);
        assert_eq!(ddr3.rank_mib(), 4096);
        assert_eq!(ddr3.channels(25.6), Ok(2));
        let hbm2 = DramPart::Hbm2.spec();
        assert_eq!(hbm2.burst_bytes(), 64);
        assert!((hbm2.channel_gbps() - 32.0).abs() < 1e-9);
        assert_eq!(hbm2.rank_mib(), 1024);
        assert_eq!(hbm2.channels(256.0), Ok(8));
    }

    #[test]
    fn a_rate_that_is_not_a_power_of_two_of_channels_is_explained() {
        let ddr3 = DramPart::Ddr3_1600.spec();
        assert_eq!(ddr3.channels(12.8), Ok(1));
        assert_eq!(ddr3.channels(102.4), Ok(8));
        let e = ddr3.channels(6.4).unwrap_err();
        assert!(e.contains("12.8, 25.6, 51.2, 102.4"), "{e}");
        assert!(ddr3.channels(38.4).is_err());
        assert!(ddr3.channels(12.8 * 128.0).is_err());
    }

    #[test]
    fn the_ini_names_every_value_once() {
        let ini = dramsim3_ini(DramPart::Ddr3_1600.spec(), 2, 32);
        for line in [
            "protocol = DDR3",
            "tCK = 1.25",
            "tREFI = 6240",
            "channels = 2",
            "channel_size = 4096",
            "trans_queue_size = 32",
            "address_mapping = rorababgchco",
            "output_level = 0",
        ] {
            assert_eq!(ini.lines().filter(|l| *l == line).count(), 1, "{line}");
        }
    }
}
