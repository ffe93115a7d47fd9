//! The host: splits the image into tiles, hands them to chips as their
//! queues have room, and collects finished tiles into the image.
//!
//! Modelled: one tile assignment per cycle, to the chips in round-robin
//! order starting after the chip served last; one finished tile received
//! per chip per cycle. Abstracted away: the host's link bandwidth.

use crate::chip::World;
use crate::chip::arbiter::{Arbiter, Policy};
use crate::chip::messages::TileAssignment;
use crate::chip::state::{StateRecord, UnitState};
use crate::chip::unit::{Links, Probe, Role, Tick, Unit, Watch, record};
use crate::math::Color;
use crate::render::functional::{Tile, Work};

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct HostStats {
    pub states: StateRecord,
    pub tiles_assigned: u64,
    pub tiles_finished: u64,
}

pub struct Host {
    tiles: Vec<Tile>,
    next_tile: usize,
    /// Among the chips whose tile queue has room.
    chips: Arbiter,
    pub pixels: Vec<Color>,
    pub work: Work,
    /// Tiles finished per chip.
    pub tiles_by_chip: Vec<u64>,
    pub stats: HostStats,
}

impl Host {
    pub fn new(tiles: Vec<Tile>, pixels: usize, chips: usize) -> Self {
        Host {
            tiles,
            next_tile: 0,
            chips: Arbiter::new(Policy::RoundRobin, chips),
            pixels: vec![Color::ZERO; pixels],
            work: Work::default(),
            tiles_by_chip: vec![0; chips],
            stats: HostStats::default(),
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
    fn name(&self) -> &'static str {
        "host"
    }

    fn role(&self) -> Role {
        Role::Host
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
            self.next_tile += 1;
            self.stats.tiles_assigned += 1;
            busy = true;
        }
        for (chip, fifo) in links.finished.iter_mut().enumerate() {
            if let Some(t) = fifo.pop(now) {
                for (p, c) in t.pixels {
                    self.pixels[p as usize] = c;
                }
                self.work.add(&t.work);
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
        record(&mut self.stats.states, state, busy)
    }

    fn repeat_last(&mut self, cycles: u64) {
        self.stats.states.counts.add(self.stats.states.last, cycles);
    }

    fn next_event(&self, _now: u64) -> Option<u64> {
        None
    }

    fn states(&self) -> &StateRecord {
        &self.stats.states
    }

    fn watch(&self, now: u64, links: &Links) -> Option<Watch> {
        let w = links.assign.iter().fold(Watch::new(true), |w, f| w.fifo(f, now));
        Some(links.finished.iter().fold(w, |w, f| w.fifo(f, now)))
    }

    fn probe(&self) -> Probe {
        Probe {
            states: self.stats.states.counts,
            ..Probe::default()
        }
    }

    fn describe(&self) -> String {
        format!(
            "host ({}, {} of {} tiles finished)",
            self.stats.states.last.name(),
            self.stats.tiles_finished,
            self.tiles.len()
        )
    }
}
