//! A tiny world for the chip's unit tests.

use crate::chip::world::World;
use crate::config::{Config, ConfigBuilder};
use crate::photon::PhotonMaps;
use crate::scene::Scene;

pub struct Bench {
    pub scene: Scene,
    pub maps: PhotonMaps,
    pub config: Config,
}

impl Bench {
    /// The embedded Cornell box with few photons, and `sets` applied.
    pub fn new(sets: &[&str]) -> Self {
        let scene = crate::scene::load_embedded_cornell().expect("embedded scene");
        let mut b = ConfigBuilder::new();
        for s in ["photons.global=500", "photons.caustic=0"]
            .iter()
            .chain(sets)
        {
            b.set(s).expect("valid test key");
        }
        let config = b.build().expect("valid test configuration");
        let maps = crate::photon::trace_photon_maps(&scene, &config.photons, config.seed);
        Bench {
            scene,
            maps,
            config,
        }
    }

    pub fn world(&self) -> World<'_> {
        World::new(&self.scene, &self.maps, &self.config)
    }
}

/// A memory on channel 0 of a single chip's links that answers every
/// request `latency` cycles after the cycle it reads it in.
pub struct MockMemory {
    latency: u64,
    pending: std::collections::VecDeque<(u64, u64)>,
}

impl MockMemory {
    pub fn new(latency: u64) -> Self {
        MockMemory {
            latency,
            pending: Default::default(),
        }
    }

    /// Cycle `now`: the answers due, then `unit`'s tick, then the
    /// memory reads the unit's requests.
    pub fn tick(
        &mut self,
        unit: &mut dyn crate::chip::kernel::unit::Unit,
        now: u64,
        links: &mut crate::chip::kernel::unit::Links,
        world: &World,
    ) {
        let ch = &mut links.chips[0];
        while self.pending.front().is_some_and(|p| p.0 <= now) {
            let (_, id) = self.pending.pop_front().expect("checked");
            let answer = crate::chip::messages::MemResponse { id };
            ch.mem_responses[0].push(now, answer).expect("room");
        }
        unit.tick(now, links, world);
        while let Some(r) = links.chips[0].mem_requests[0].pop(now) {
            self.pending.push_back((now + self.latency, r.id));
        }
    }
}
