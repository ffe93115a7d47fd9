//! What every unit of a run reads.

use crate::config::Config;
use crate::memory::Layout;
use crate::photon::PhotonMaps;
use crate::render::functional::Resolved;
use crate::scene::Scene;

/// What every unit reads and nobody writes: the scene, the photon maps, the
/// configuration, and where the data lives in each chip's DRAM.
pub struct World<'a> {
    pub scene: &'a Scene,
    pub maps: &'a PhotonMaps,
    pub config: &'a Config,
    pub layout: Layout,
    pub resolved: Resolved,
}

impl<'a> World<'a> {
    pub fn new(scene: &'a Scene, maps: &'a PhotonMaps, config: &'a Config) -> Self {
        let layout = Layout::for_frame(scene, maps, config);
        World {
            scene,
            maps,
            config,
            layout,
            resolved: Resolved::new(scene, config),
        }
    }
}
