//! Helpers shared by the integration tests.

use std::path::{Path, PathBuf};

use pmsim::render::functional::{Rendered, render};
use pmsim::scene::{self, Scene};
use pmsim::{Config, ConfigBuilder};

/// A configuration from the defaults and `KEY=VALUE` overrides.
pub fn config(sets: &[&str]) -> Config {
    let mut b = ConfigBuilder::new();
    for s in sets {
        b.set(s).unwrap_or_else(|e| panic!("{s}: {e}"));
    }
    b.build().expect("valid test configuration")
}

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn committed_scene(name: &str) -> Scene {
    scene::load(&repo().join("scenes").join(name).join("scene.toml"))
        .expect("committed scene loads")
}

pub fn render_quiet(scene: &Scene, config: &Config) -> Rendered {
    render(scene, config, &|_, _| {})
}

/// A fresh empty folder under the system temp dir.
pub fn temp_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("pmsim-test-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Write a scene folder with the given OBJ and MTL text; returns its scene.toml.
pub fn write_scene(dir: &Path, obj: &str, mtl: Option<&str>) -> PathBuf {
    std::fs::write(
        dir.join("scene.toml"),
        "obj = \"scene.obj\"\n[camera]\nposition = [0.0, 0.0, 0.0]\nlook_at = [0.0, 0.0, -1.0]\nup = [0.0, 1.0, 0.0]\nfov_y_deg = 60.0\n",
    )
    .unwrap();
    std::fs::write(dir.join("scene.obj"), obj).unwrap();
    if let Some(mtl) = mtl {
        std::fs::write(dir.join("scene.mtl"), mtl).unwrap();
    }
    dir.join("scene.toml")
}
