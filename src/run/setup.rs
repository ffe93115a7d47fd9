//! A run's inputs as the command line gives them: the scene, and the
//! configuration layered from the defaults, a preset, the scene's `[image]`,
//! a `--config` file and the `--set`s. `pmsim run` and the exploration
//! commands share this, so a sweep resolves a point as a run would.

use std::path::{Path, PathBuf};

use crate::config::{Config, ConfigBuilder};
use crate::error::Error;
use crate::scene::{self, Scene};

/// The most worker threads `--threads` may ask for: far more than a
/// machine this simulator runs on has cores, far fewer than would exhaust
/// its memory or its process limit (each thread reserves its stack).
pub const MAX_THREADS: usize = 256;

/// The scene at `path` (a `scene.toml`), or the embedded Cornell box.
pub fn load_scene(path: Option<&Path>) -> Result<Scene, Error> {
    match path {
        Some(p) if p.is_dir() => {
            let hint = p.join("scene.toml");
            Err(Error::scene(
                p,
                None,
                format!(
                    "is a folder; pass its scene file instead: --scene {}",
                    hint.display()
                ),
            ))
        }
        Some(p) => scene::load(p),
        None => scene::load_embedded_cornell(),
    }
}

/// Defaults, then the preset, the scene's `[image]`, the config file, and the `--set`s.
pub fn build_config(
    scene: &Scene,
    preset: Option<&str>,
    config_path: Option<&Path>,
    sets: &[String],
) -> Result<Config, Error> {
    let mut builder = ConfigBuilder::new();
    if let Some(name) = preset {
        builder.preset(name)?;
    }
    if let Some((w, h)) = scene.image {
        builder.set(&format!("image.width={w}"))?;
        builder.set(&format!("image.height={h}"))?;
    }
    if let Some(path) = config_path {
        builder.merge_toml_file(path)?;
    }
    for s in sets {
        builder.set(s)?;
    }
    builder.build()
}

/// `path` made absolute (canonical if it exists), so that a command line
/// that names it runs the same from any directory.
pub fn absolute(path: &Path) -> PathBuf {
    path.canonicalize()
        .or_else(|_| std::path::absolute(path))
        .unwrap_or_else(|_| path.to_path_buf())
}
