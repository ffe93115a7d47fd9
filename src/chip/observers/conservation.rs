//! The chip model's invariants, its conservation laws (see
//! [`crate::invariants`]), checked from
//! the counters the units and FIFOs keep. Each compares counts that
//! different code increments: a FIFO's pushes against its pops, a cache's
//! lookups against the requests its channels delivered, the bytes a cache
//! missed against the bytes the level below served it.
//!
//! Some hold in every cycle (FIFO conservation, cache lookups, unit
//! states); the others hold only once the last tile is home, and are
//! marked skipped when a watchdog stopped the run.

use crate::chip::system::System;
use crate::invariants::Check;
use crate::memory::DataKind;

/// Every check of the chip model, after `system` ran; `complete`: it ran
/// to its end.
pub fn checks(system: &System, complete: bool) -> Vec<Check> {
    let end = |c: Check| if complete { c } else { c.skipped() };
    let cycles = system.cycle;
    let line = system.world.config.memory.line_bytes as u64;
    let mut out = Vec::new();
    for chip in &system.chips {
        let c = chip.index as usize;
        out.push(fifos_conserve_messages(system, c).on_chip(chip.index));
        out.extend(
            memory_requests_answered_once(system, c)
                .into_iter()
                .map(|check| end(check).on_chip(chip.index)),
        );
        for u in &chip.units {
            let p = u.probe();
            let (Some((stats, _)), Some((up, down))) = (p.cache, u.cache_channels()) else {
                continue;
            };
            let links = &system.links.chips[c];
            let delivered: u64 = up
                .iter()
                .map(|&ch| links.mem_requests[ch].stats_until(cycles).pops)
                .sum();
            out.push(
                Check::new(
                    "cache_lookups",
                    &[
                        ("requests", delivered),
                        ("hits", stats.hits),
                        ("misses", stats.misses),
                        ("merged_misses", stats.merged_misses),
                    ],
                    if stats.hits + stats.misses + stats.merged_misses == delivered {
                        Vec::new()
                    } else {
                        vec![format!(
                            "hits {} + misses {} + merged misses {} != requests {delivered}",
                            stats.hits, stats.misses, stats.merged_misses
                        )]
                    },
                )
                .on_chip(chip.index)
                .of(u.name()),
            );
            // The level below: a DRAM port on `down`, or another cache.
            let served = chip
                .units
                .iter()
                .filter_map(|v| v.probe().dram)
                .find_map(|(d, ports)| {
                    let port = ports.iter().position(|p| p.channel == down)?;
                    Some(d.bytes_by_port_kind[port].iter().sum::<u64>())
                })
                .unwrap_or_else(|| links.mem_requests[down].stats_until(cycles).pops * line);
            let mut failures = Vec::new();
            if stats.misses * line != served {
                failures.push(format!(
                    "misses {} x line {line} != bytes served below {served}",
                    stats.misses
                ));
            }
            if stats.fills != stats.misses {
                failures.push(format!("fills {} != misses {}", stats.fills, stats.misses));
            }
            out.push(
                end(Check::new(
                    "cache_bytes_below",
                    &[
                        ("misses", stats.misses),
                        ("line_bytes", line),
                        ("bytes_served_below", served),
                        ("fills", stats.fills),
                    ],
                    failures,
                ))
                .on_chip(chip.index)
                .of(u.name()),
            );
        }
    }
    // Every pixel's frame-buffer bytes reach DRAM exactly once.
    let written: u64 = system
        .units()
        .filter_map(|(_, u)| u.probe().dram)
        .map(|(d, _)| d.bytes_written)
        .sum();
    let config = &system.world.config;
    let pixels = config.image.width as u64 * config.image.height as u64;
    out.push(end(Check::equal(
        "frame_buffer_written_once",
        ("dram_bytes_written", written),
        (
            "pixels_x_pixel_bytes",
            pixels * DataKind::TileData.record_bytes() as u64,
        ),
    )));
    out.push(states_cover_every_cycle(system));
    out
}

/// Every FIFO of chip `c` (its host links too): pushes = pops + what it
/// holds now.
fn fifos_conserve_messages(system: &System, c: usize) -> Check {
    let (mut fifos, mut pushes, mut pops, mut held) = (0, 0, 0, 0);
    let mut failures = Vec::new();
    for f in system.fifo_views(c) {
        let s = f.fifo_stats(system.cycle);
        let now = f.occupancy() as u64;
        if s.pushes != s.pops + now {
            failures.push(format!(
                "{}: pushes {} != pops {} + occupancy {now}",
                f.name(),
                s.pushes,
                s.pops
            ));
        }
        fifos += 1;
        pushes += s.pushes;
        pops += s.pops;
        held += now;
    }
    Check::new(
        "fifos_conserve_messages",
        &[
            ("fifos", fifos),
            ("pushes", pushes),
            ("pops", pops),
            ("final_occupancy", held),
        ],
        failures,
    )
}

/// Each memory channel of chip `c` (named by its request FIFO): as many
/// answers as requests, every request taken and every answer taken by its
/// requester.
fn memory_requests_answered_once(system: &System, c: usize) -> Vec<Check> {
    let links = &system.links.chips[c];
    links
        .mem_requests
        .iter()
        .enumerate()
        .map(|(c, q)| {
            let rs = links.responses(c).fifo_stats(system.cycle);
            let qs = q.stats_until(system.cycle);
            let failures = if qs.pushes == qs.pops && qs.pops == rs.pushes && rs.pushes == rs.pops {
                Vec::new()
            } else {
                vec![format!(
                    "{} requests, {} taken, {} answers, {} answers taken",
                    qs.pushes, qs.pops, rs.pushes, rs.pops
                )]
            };
            Check::new(
                "memory_requests_answered_once",
                &[
                    ("requests", qs.pushes),
                    ("requests_taken", qs.pops),
                    ("answers", rs.pushes),
                    ("answers_taken", rs.pops),
                ],
                failures,
            )
            .of(q.name)
        })
        .collect()
}

/// Every unit (the host too) was in exactly one of the five states in each
/// cycle, so its state fractions sum to 1.
fn states_cover_every_cycle(system: &System) -> Check {
    let mut units = 0;
    let mut failures = Vec::new();
    for (chip, u) in system.units() {
        let total = u.states().counts.total();
        if total != system.cycle {
            let at = chip.map_or(String::new(), |c| format!("chip {c} "));
            failures.push(format!(
                "{at}{}: states sum to {total} of {} cycles",
                u.name(),
                system.cycle
            ));
        }
        units += 1;
    }
    Check::new(
        "unit_states_cover_every_cycle",
        &[("units", units), ("cycles", system.cycle)],
        failures,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::chip::messages::MemRequest;
    use crate::chip::testing::Bench;
    use crate::invariants::Status;

    fn status(checks: &[Check], name: &str, of: Option<&str>) -> Status {
        checks
            .iter()
            .find(|c| c.name == name && c.of.as_deref() == of && c.chip == Some(0))
            .unwrap_or_else(|| panic!("no {name}"))
            .status
    }

    /// The checks hold after a run, and catch a request that was never
    /// answered and one a cache did not look up.
    #[test]
    fn the_checks_hold_and_catch_a_lost_request() {
        let bench = Bench::new(&["image.width=8", "image.height=8"]);
        let world = bench.world();
        let mut system = System::new(&world).expect("the fixed DRAM");
        system
            .run(1 << 20, false, |_| Ok(()))
            .expect("runs to its end");
        let all = checks(&system, true);
        assert!(all.iter().all(|c| c.status == Status::Holds), "{all:?}");
        let request = MemRequest {
            id: 0,
            address: 0,
            bytes: 64,
            kind: DataKind::BvhNode,
            write: false,
        };
        // A request on the ray cache's channel that nobody answers.
        let now = system.cycle;
        let ray = &mut system.links.chips[0].mem_requests[0];
        assert_eq!(ray.name, "ray_mem_requests");
        ray.push(now, request).expect("room");
        let lost = checks(&system, true);
        assert_eq!(
            status(
                &lost,
                "memory_requests_answered_once",
                Some("ray_mem_requests")
            ),
            Status::Fails
        );
        assert_eq!(
            status(
                &lost,
                "memory_requests_answered_once",
                Some("photon_mem_requests")
            ),
            Status::Holds
        );
        assert_eq!(
            status(&lost, "cache_lookups", Some("ray_cache")),
            Status::Holds
        );
        // Taken from the channel, but not by the cache.
        let ray = &mut system.links.chips[0].mem_requests[0];
        assert!(ray.pop(now + 1).is_some());
        let stolen = checks(&system, true);
        assert_eq!(
            status(&stolen, "cache_lookups", Some("ray_cache")),
            Status::Fails
        );
        // A stopped run does not ask for what holds only at the end.
        let stopped = checks(&system, false);
        assert_eq!(
            status(
                &stopped,
                "memory_requests_answered_once",
                Some("ray_mem_requests")
            ),
            Status::Skipped
        );
    }
}
