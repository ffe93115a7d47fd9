//! The host: splits the image into tiles, hands them to chips as their
//! queues have room, and collects finished tiles into the image.
//!
//! Modelled: one tile assignment per cycle, to the chips in round-robin
//! order starting after the chip served last; one finished tile received
//! per chip per cycle. Abstracted away: the host's link bandwidth.

use crate::chip::kernel::arbiter::{Arbiter, Policy};
use crate::chip::kernel::state::UnitState;
use crate::chip::kernel::unit::{Links, Role, Tick, Unit, UnitCore};
use crate::chip::messages::TileAssignment;
use crate::chip::world::World;
use crate::invariants::PixelWrites;
use crate::math::Color;
use crate::render::functional::{Tile, Work};

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct HostStats {
    pub tiles_assigned: u64,
    pub tiles_finished: u64,
}

pub struct Host {
    core: UnitCore,
    tiles: Vec<Tile>,
    next_tile: usize,
    /// Among the chips whose tile queue has room.
    chips: Arbiter,
    pub pixels: Vec<Color>,
    pub pixel_writes: PixelWrites,
    pub work: Work,
    /// Tiles finished per chip.
    pub tiles_by_chip: Vec<u64>,
    /// The chip each tile was handed to, by tile index.
    pub tile_chip: Vec<Option<u32>>,
    /// Tile indices in the order they came back.
    pub finished_order: Vec<u32>,
    pub stats: HostStats,
    /// Each tile's time from hand-out to return.
    pub tile_latency: crate::chip::kernel::latency::TileLatency,
}

impl Host {
    pub fn new(tiles: Vec<Tile>, pixels: usize, chips: usize) -> Self {
        let n = tiles.len();
        Host {
            core: UnitCore::new("host", Role::Host),
            tiles,
            next_tile: 0,
            chips: Arbiter::new(Policy::RoundRobin, chips),
            pixels: vec![Color::ZERO; pixels],
            pixel_writes: PixelWrites::new(pixels),
            work: Work::default(),
            tiles_by_chip: vec![0; chips],
            tile_chip: vec![None; n],
            finished_order: Vec::new(),
            stats: HostStats::default(),
            tile_latency: Default::default(),
        }
    }

    pub fn done(&self) -> bool {
        self.stats.tiles_finished as usize == self.tiles.len()
    }

    pub fn tiles_total(&self) -> usize {
        self.tiles.len()
    }

    /// Tiles not yet handed to any chip.
    pub fn tiles_left(&self) -> usize {
        self.tiles.len() - self.next_tile
    }
}

impl Unit for Host {
    fn core(&self) -> &UnitCore {
        &self.core
    }

    fn core_mut(&mut self) -> &mut UnitCore {
        &mut self.core
    }

    /// Hand out at most one tile; take at most one finished tile per chip.
    fn tick(&mut self, now: u64, links: &mut Links, _world: &World) -> Tick {
        let mut busy = false;
        let assign = &mut links.assign;
        if self.next_tile < self.tiles.len()
            && let Some(chip) = self.chips.grant(|c| !assign[c].is_full())
        {
            let tile = self.tiles[self.next_tile];
            assign[chip]
                .push(
                    now,
                    TileAssignment {
                        id: tile.index as u64,
                        tile,
                    },
                )
                .expect("checked not full");
            self.tile_chip[self.next_tile] = Some(chip as u32);
            self.tile_latency.assign(tile.index as usize, now);
            self.next_tile += 1;
            self.stats.tiles_assigned += 1;
            busy = true;
        }
        for (chip, fifo) in links.finished.iter_mut().enumerate() {
            if let Some(t) = fifo.pop(now) {
                for (p, c) in t.pixels {
                    self.pixels[p as usize] = c;
                    self.pixel_writes.record(p);
                }
                self.pixel_writes.record_tile();
                self.work.add(&t.work);
                self.finished_order.push(t.tile.index);
                self.tile_latency.finish(t.tile.index as usize, now);
                self.tiles_by_chip[chip] += 1;
                self.stats.tiles_finished += 1;
                busy = true;
            }
        }
        links.tiles_coming = self.tiles_left() > 0;
        let state = if busy {
            UnitState::Busy
        } else if self.done() {
            UnitState::Idle
        } else if self.next_tile < self.tiles.len() {
            UnitState::Blocked
        } else {
            UnitState::Starved
        };
        self.core.record(state, busy)
    }

    fn next_event(&self, _now: u64) -> Option<u64> {
        None
    }

    fn latencies(&self) -> crate::chip::kernel::latency::UnitLatencies<'_> {
        vec![("host", "tiles", &self.tile_latency.log)]
    }

    fn describe(&self) -> String {
        format!(
            "host ({}, {} of {} tiles finished)",
            self.core.states.last.name(),
            self.stats.tiles_finished,
            self.tiles.len()
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::chip::messages::FinishedTile;
    use crate::chip::testing::Bench;
    use crate::render::functional::tiles;

    /// Two chips with tile queues of one: the host hands out one tile per
    /// cycle round-robin, is blocked while both queues are full, and
    /// collects what the (mock) chips finish.
    #[test]
    fn tiles_go_round_robin_one_per_cycle_and_come_back() {
        let bench = Bench::new(&[]);
        let world = bench.world();
        let all = tiles(8, 4, 4); // two tiles
        let mut host = Host::new([all.clone(), all.clone()].concat(), 8 * 4, 2);
        let mut links = Links::single_chip(1, 0);
        links
            .assign
            .push(crate::chip::kernel::fifo::Fifo::new("tile_assignments", 1));
        links
            .finished
            .push(crate::chip::kernel::fifo::Fifo::new("finished_tiles", 1));
        let mut states = Vec::new();
        let mut assigned = Vec::new();
        for now in 0..9 {
            states.push(host.tick(now, &mut links, &world).state);
            // The mock chips take an assignment only from cycle 3 on, and
            // finish it at once.
            for chip in 0..2 {
                if now >= 3
                    && let Some(a) = links.assign[chip].pop(now)
                {
                    assigned.push((now, chip, a.id));
                    let finished = FinishedTile {
                        id: a.id,
                        tile: a.tile,
                        pixels: vec![(a.tile.x0 + 8 * a.tile.y0, crate::math::Color::ONE)],
                        work: Default::default(),
                    };
                    links.finished[chip].push(now, finished).unwrap();
                }
            }
        }
        use UnitState::*;
        // 0, 1: assign to chip 0, then chip 1; 2, 3: both queues full (the
        // chips take the tiles at 3, after the host ticked); 4: assign to
        // chip 0 and collect two; 5: assign to chip 1; 6, 7: collect one
        // each; 8: done.
        assert_eq!(
            states,
            vec![Busy, Busy, Blocked, Blocked, Busy, Busy, Busy, Busy, Idle]
        );
        assert_eq!(assigned, vec![(3, 0, 0), (3, 1, 1), (5, 0, 0), (6, 1, 1)]);
        assert!(host.done());
        assert_eq!(host.tiles_by_chip, vec![2, 2]);
        assert!(!links.tiles_coming);
    }
}
