//! DRAMsim3 against its parts: row hits, misses and conflicts, the peak
//! bandwidth, channels, bursts, the write buffer, the clock ratio, and its files.

use super::*;
use crate::chip::messages::MemRequest;
use crate::chip::testing::Bench;
use crate::config::chip::DramPart;

fn dram(part: DramPart, channels: u32, clock_ghz: f64) -> Dramsim {
    let ports = vec![DramPort {
        name: "a",
        channel: 0,
    }];
    let params = DramsimParams {
        part: part.spec(),
        channels,
        queue_per_channel: 32,
        clock_ghz,
    };
    Dramsim::new(0, params, ports, Policy::RoundRobin).expect("DRAMsim3 starts")
}

fn read(id: u64, address: u64, bytes: u32) -> MemRequest {
    MemRequest {
        id,
        address,
        bytes,
        kind: DataKind::KdNode,
        write: false,
    }
}

/// Tick `d` alone, from cycle `start`, keeping its one channel fed with
/// `requests` in order (as many per cycle as the channel has room for)
/// until each is answered; returns `(cycle, id)` of each answer in the
/// cycle a requester could first read it. As in the system, a tick in
/// which nothing moved puts the unit to sleep until its next event or a
/// change in its channel.
fn run(d: &mut Dramsim, links: &mut Links, requests: &[MemRequest], start: u64) -> Vec<(u64, u64)> {
    let bench = Bench::new(&[]);
    let world = bench.world();
    let (mut next, mut answers) = (0, Vec::new());
    let mut asleep = None;
    for now in start..start + 1_000_000 {
        while let Some(r) = links.chips[0].mem_responses[0].pop(now) {
            answers.push((now, r.id));
        }
        if answers.len() == requests.len() {
            return answers;
        }
        while next < requests.len()
            && links.chips[0].mem_requests[0]
                .push(now, requests[next])
                .is_ok()
        {
            next += 1;
        }
        // What the wiring has the DRAM watch: its one channel.
        let watched = |links: &Links| {
            let ch = &links.chips[0];
            crate::chip::kernel::unit::Watch::new(links.chip_active(0))
                .fifo(&ch.mem_requests[0], now)
                .fifo(ch.responses(0), now)
        };
        if let Some((watch, wake)) = asleep
            && now < wake
            && watched(links) == watch
        {
            d.repeat_last(1);
            continue;
        }
        asleep = None;
        if !d.tick(now, links, &world).moved {
            let watch = watched(links);
            asleep = Some((watch, d.next_event(now).unwrap_or(u64::MAX)));
        }
    }
    panic!("{} of {} answered", answers.len(), requests.len());
}

/// `n` line reads at consecutive addresses, and at addresses scattered
/// over 1 GiB.
fn streams(n: u64) -> (Vec<MemRequest>, Vec<MemRequest>) {
    let sequential = (0..n).map(|i| read(i, i * 64, 64)).collect();
    let mut x = 12_345u64;
    let random = (0..n)
        .map(|i| {
            x = x
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            read(i, (x >> 40) * 64, 64)
        })
        .collect();
    (sequential, random)
}

#[test]
fn a_read_costs_a_row_miss_then_a_row_hit_then_a_row_conflict() {
    // DDR3-1600 at a 0.8 GHz chip clock: one DRAM clock per cycle. A
    // request pushed at `t` is seen at `t + 1`, enters DRAMsim3 then,
    // and reaches its command queue in that clock.
    let mut d = dram(DramPart::Ddr3_1600, 1, 0.8);
    let mut links = Links::single_chip(64, 1);
    // Closed bank: ACT at 2, READ at 2 + tRCD 11 = 13, data done at
    // 13 + CL 11 + 4 burst clocks = 28, readable at 29.
    assert_eq!(run(&mut d, &mut links, &[read(1, 0, 64)], 0), [(29, 1)]);
    // The next line of the open row: READ at 1002, done at 1017.
    assert_eq!(
        run(&mut d, &mut links, &[read(2, 64, 64)], 1000),
        [(1018, 2)]
    );
    // 1 MiB on: another row of bank 0 (8 KiB rows, 8 banks). PRE at
    // 2002, ACT at 2002 + tRP 11, READ at 2013 + 11, done at 2039.
    assert_eq!(
        run(&mut d, &mut links, &[read(3, 1 << 20, 64)], 2000),
        [(2040, 3)]
    );
    assert_eq!(d.stats.bytes_read, 3 * 64);
    // Three bursts of 4 clocks each on the data bus.
    assert_eq!(d.stats.busy_cycles, 12);
    // The reads entered at 1, 1001 and 2001 and issued READ at 13, 1002
    // and 2024: queueing delays of 12, 1 and 23 cycles.
    let queued = |d: &Dramsim| {
        let s = d.queue_delay.log.summary();
        (s.count, s.p50_cycles, s.max_cycles, s.mean_cycles)
    };
    assert_eq!(queued(&d), (3, 12, 23, 12.0));
    // HBM2 at a 1 GHz chip clock, the same three reads: tRCDRD 14, CL
    // 14, 2 burst clocks, tRP 14; another row of bank 0 of channel 0
    // is 256 KiB on (2 KiB rows, 8 channels, 16 banks).
    let mut d = dram(DramPart::Hbm2, 8, 1.0);
    let mut links = Links::single_chip(64, 1);
    assert_eq!(run(&mut d, &mut links, &[read(1, 0, 64)], 0), [(33, 1)]);
    assert_eq!(
        run(&mut d, &mut links, &[read(2, 64, 64)], 1000),
        [(1019, 2)]
    );
    assert_eq!(
        run(&mut d, &mut links, &[read(3, 256 << 10, 64)], 2000),
        [(2047, 3)]
    );
    // READ at 16, 1002 and 2030 (ACT at 2, 2016).
    assert_eq!(queued(&d), (3, 15, 29, 15.0));
}

#[test]
fn sequential_reads_reach_the_peak_and_random_ones_lose_to_row_misses() {
    let n = 4096;
    let (sequential, random) = streams(n);
    let bytes_per_cycle = |requests: &[MemRequest]| {
        let mut d = dram(DramPart::Ddr3_1600, 1, 0.8);
        let mut links = Links::single_chip(64, 1);
        let answers = run(&mut d, &mut links, requests, 0);
        let mut ids: Vec<u64> = answers.iter().map(|a| a.1).collect();
        ids.sort_unstable();
        assert_eq!(ids, (0..n).collect::<Vec<_>>(), "each answered once");
        assert_eq!(d.stats.bytes_read, n * 64);
        assert_eq!(d.stats.busy_cycles, n * 4);
        (n * 64) as f64 / answers.last().expect("answers").0 as f64
    };
    // The peak is 64 bytes per 4 clocks: 16 bytes per cycle here.
    let (s, r) = (bytes_per_cycle(&sequential), bytes_per_cycle(&random));
    assert!(s > 0.95 * 16.0, "sequential {s} bytes per cycle");
    assert!(r < 0.7 * 16.0, "random {r} bytes per cycle");
    assert!(s > 1.4 * r, "sequential {s}, random {r}");
}

#[test]
fn hbm2_channels_share_a_stream() {
    // A 1.5 GHz chip on one 8-channel stack: 256 GB/s are 170.7 bytes
    // per cycle; a stream spreads over the channels 2 KiB at a time.
    let n = 8192;
    let (sequential, random) = streams(n);
    let mut rates = Vec::new();
    for requests in [&sequential, &random] {
        let mut d = dram(DramPart::Hbm2, 8, 1.5);
        let mut links = Links::single_chip(256, 1);
        let answers = run(&mut d, &mut links, requests, 0);
        assert_eq!(d.stats.bytes_read, n * 64);
        rates.push((n * 64) as f64 / answers.last().expect("answers").0 as f64);
    }
    assert!(rates[0] > 0.8 * 170.7, "sequential {rates:?}");
    assert!(rates[0] > 1.2 * rates[1], "{rates:?}");
}

#[test]
fn a_long_write_is_split_into_bursts_and_a_short_read_is_one() {
    let mut d = dram(DramPart::Ddr3_1600, 1, 0.8);
    let mut links = Links::single_chip(64, 1);
    let write = MemRequest {
        id: 7,
        address: 4096,
        bytes: 256,
        kind: DataKind::TileData,
        write: true,
    };
    // Posted: each burst is acknowledged a clock after it enters, and
    // the request when its fourth is.
    let got = run(&mut d, &mut links, &[write, read(8, 8200, 16)], 0);
    assert_eq!(got.iter().map(|g| g.1).collect::<Vec<_>>(), [7, 8]);
    assert_eq!(d.stats.requests, 2);
    assert_eq!((d.stats.bytes_written, d.stats.bytes_read), (256, 16));
    assert_eq!(
        d.stats.bytes_by_port_kind[0][DataKind::TileData as usize],
        256
    );
    assert_eq!(d.stats.max_queued, 5);
    assert_eq!(d.stats.busy_cycles, 5 * 4);
    // Every byte taken was answered.
    assert_eq!(d.stats.bytes_in_flight_by_port, [0]);
}

#[test]
fn writes_beyond_the_write_buffer_wait_for_it_to_drain() {
    // 32 writes fill a channel's write buffer; the others wait in the
    // channel while DRAMsim3 drains it, which no answer announces.
    let mut d = dram(DramPart::Ddr3_1600, 1, 0.8);
    let mut links = Links::single_chip(64, 1);
    let writes: Vec<MemRequest> = (0..48)
        .map(|i| MemRequest {
            id: i,
            address: i * 64,
            bytes: 64,
            kind: DataKind::TileData,
            write: true,
        })
        .collect();
    let got = run(&mut d, &mut links, &writes, 0);
    assert_eq!(got.len(), 48);
    assert_eq!(d.stats.bytes_written, 48 * 64);
    assert!(d.stats.queue_full_cycles > 0);
}

#[test]
fn dram_clocks_follow_the_chip_clock() {
    let bench = Bench::new(&[]);
    let world = bench.world();
    for (part, clock_ghz, cycles, clocks) in [
        (DramPart::Ddr3_1600, 0.5, 1000, 1600),
        (DramPart::Hbm2, 1.5, 1500, 1000),
        (DramPart::Hbm2, 1.5, 1499, 999),
    ] {
        let mut d = dram(part, 1, clock_ghz);
        let mut links = Links::single_chip(4, 1);
        for now in 0..cycles {
            d.tick(now, &mut links, &world);
        }
        assert_eq!(d.clock, clocks, "{part:?} at {clock_ghz} GHz");
    }
}

#[test]
fn dramsim3_reads_the_numbers_pmsim_wrote() {
    for part in [DramPart::Ddr3_1600, DramPart::Hbm2] {
        let spec = part.spec();
        for channels in [1, 2, 8] {
            let d = dram(part, channels, 1.0);
            assert_eq!(d.memory.tck(), spec.tck_ns);
            assert_eq!(d.memory.bus_bits() as u32, spec.bus_width);
            assert_eq!(d.memory.burst_length() as u32, spec.burst_length);
            assert_eq!(d.memory.queue_size(), 32);
        }
    }
}

#[test]
fn the_scratch_folder_goes_with_the_unit() {
    let d = dram(DramPart::Ddr3_1600, 2, 0.5);
    let dir = d._scratch.0.clone();
    assert!(dir.join("pmsim.ini").is_file());
    drop(d);
    assert!(!dir.exists());
}
