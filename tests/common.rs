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

/// The `--set`s of an experiment at a tiny size: 8x8, one eye ray a pixel,
/// 2000 global photons and no caustic ones.
pub const TINY_EXPERIMENT: [&str; 10] = [
    "--set",
    "image.width=8",
    "--set",
    "image.height=8",
    "--set",
    "photons.global=2000",
    "--set",
    "photons.caustic=0",
    "--set",
    "eye.samples_per_pixel=1",
];

/// `pmsim experiment NAME --out OUT --jobs 2`, then `args` (its `--set`s, `--scene`).
pub fn run_experiment(name: &str, out: &Path, args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_pmsim"))
        .args(["experiment", name, "--out"])
        .arg(out)
        .args(["--jobs", "2"])
        .args(args)
        .output()
        .unwrap()
}
