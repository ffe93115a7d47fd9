//! Where a run came from: pmsim's version, the command line, the preset,
//! the scene and its files' hashes, and the hash of the effective
//! configuration. Written to `report.json` (`"provenance"`), as comments at
//! the top of `config.toml`, and near the top of `report.md`.
//!
//! `pmsim run --config DIR/config.toml --scene SCENE` reproduces a run byte
//! for byte, except for [`Invocation`]: how the run was asked for (its
//! command line, preset and config file) naturally differs between two runs
//! that reproduce each other. Nothing here depends on the time or the host.

use std::collections::BTreeMap;
use std::fmt::Write;
use std::path::Path;

use serde::Serialize;
use sha2::{Digest, Sha256};

use crate::error::Error;

#[derive(Clone, Debug, Serialize, schemars::JsonSchema)]
pub struct Provenance {
    pub pmsim_version: &'static str,
    pub scene: SceneFiles,
    /// SHA-256 of the configuration as `config.toml` holds it, below its
    /// comment lines (`grep -v '^#' config.toml | sha256sum`).
    pub config_sha256: String,
    pub invocation: Invocation,
}

/// The scene and the files it was read from.
#[derive(Clone, Debug, Serialize, schemars::JsonSchema)]
pub struct SceneFiles {
    /// The `scene.toml` given to `--scene`, made absolute, or `<embedded>/cornell/scene.toml`.
    pub path: String,
    /// SHA-256 of each file (`scene.toml`, the OBJ, its MTLs), by name relative to the scene folder.
    pub files: BTreeMap<String, String>,
    /// SHA-256 of the `sha256sum`-style listing of `files` (`HASH  NAME` lines in name order).
    pub sha256: String,
}

/// How the run was asked for; differs between runs that reproduce each other.
#[derive(Clone, Debug, Serialize, schemars::JsonSchema)]
pub struct Invocation {
    /// The process's arguments, shell-quoted.
    pub command_line: String,
    pub preset: Option<String>,
    pub config_file: Option<String>,
}

/// The scene files of the embedded Cornell box (as `scene::load_embedded_cornell` reads them).
const EMBEDDED_CORNELL: &[(&str, &[u8])] = &[
    (
        "scene.toml",
        include_bytes!("../../scenes/cornell/scene.toml"),
    ),
    (
        "cornell.obj",
        include_bytes!("../../scenes/cornell/cornell.obj"),
    ),
    (
        "cornell.mtl",
        include_bytes!("../../scenes/cornell/cornell.mtl"),
    ),
];

pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .fold(String::with_capacity(64), |mut s, b| {
            let _ = write!(s, "{b:02x}");
            s
        })
}

/// Quote `arg` for a POSIX shell, only where it needs it.
pub fn shell_quote(arg: &str) -> String {
    let plain = !arg.is_empty()
        && arg
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./=:,+@%".contains(c));
    if plain {
        arg.to_string()
    } else {
        format!("'{}'", arg.replace('\'', r"'\''"))
    }
}

pub fn shell_join<S: AsRef<str>>(args: impl IntoIterator<Item = S>) -> String {
    args.into_iter()
        .map(|a| shell_quote(a.as_ref()))
        .collect::<Vec<_>>()
        .join(" ")
}

/// The files a scene is read from: `scene.toml`, its OBJ, and the OBJ's
/// `mtllib`s, by name relative to the scene folder.
fn scene_files(scene_toml: &Path) -> Result<Vec<(String, Vec<u8>)>, Error> {
    let read = |path: &Path| {
        crate::input::read_bytes(path, crate::input::MAX_INPUT_FILE_BYTES)
            .map_err(|e| Error::scene(path, None, format!("cannot read: {e}")))
    };
    let folder = scene_toml.parent().unwrap_or(Path::new("."));
    let relative = |path: &Path| {
        path.strip_prefix(folder)
            .unwrap_or(path)
            .display()
            .to_string()
    };
    let toml_bytes = read(scene_toml)?;
    let mut files = vec![(relative(scene_toml), toml_bytes.clone())];
    let obj = String::from_utf8_lossy(&toml_bytes)
        .parse::<toml::Table>()
        .ok()
        .and_then(|t| t.get("obj").and_then(|o| o.as_str()).map(str::to_string));
    if let Some(obj) = obj {
        let obj_path = folder.join(obj);
        let obj_bytes = read(&obj_path)?;
        let obj_folder = obj_path.parent().unwrap_or(folder).to_path_buf();
        for line in String::from_utf8_lossy(&obj_bytes).lines() {
            if let Some(name) = line.trim_start().strip_prefix("mtllib ") {
                let mtl = obj_folder.join(name.trim());
                files.push((relative(&mtl), read(&mtl)?));
            }
        }
        files.push((relative(&obj_path), obj_bytes));
    }
    Ok(files)
}

impl Provenance {
    /// The provenance of a run of the scene at `scene_toml` (None: the
    /// embedded box) whose effective configuration serialises to `config_toml`.
    pub fn new(
        scene_toml: Option<&Path>,
        preset: Option<&str>,
        config_file: Option<&Path>,
        config_toml: &str,
    ) -> Result<Provenance, Error> {
        let (path, files) = match scene_toml {
            Some(p) => (
                crate::run::setup::absolute(p).display().to_string(),
                scene_files(p)?,
            ),
            None => (
                "<embedded>/cornell/scene.toml".to_string(),
                EMBEDDED_CORNELL
                    .iter()
                    .map(|(n, b)| (n.to_string(), b.to_vec()))
                    .collect(),
            ),
        };
        let files: BTreeMap<String, String> = files
            .into_iter()
            .map(|(name, bytes)| (name, sha256_hex(&bytes)))
            .collect();
        let listing: String = files.iter().map(|(n, h)| format!("{h}  {n}\n")).collect();
        let args: Vec<String> = std::env::args_os()
            .map(|a| a.to_string_lossy().into_owned())
            .collect();
        Ok(Provenance {
            pmsim_version: env!("CARGO_PKG_VERSION"),
            scene: SceneFiles {
                path,
                sha256: sha256_hex(listing.as_bytes()),
                files,
            },
            config_sha256: sha256_hex(config_toml.as_bytes()),
            invocation: Invocation {
                command_line: shell_join(&args),
                preset: preset.map(str::to_string),
                config_file: config_file
                    .map(|p| crate::run::setup::absolute(p).display().to_string()),
            },
        })
    }

    pub fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(self).expect("provenance serialises")
    }

    fn lines(&self) -> Vec<(&'static str, String)> {
        let none = || "none".to_string();
        let i = &self.invocation;
        vec![
            ("pmsim", self.pmsim_version.to_string()),
            ("command line", i.command_line.clone()),
            ("preset", i.preset.clone().unwrap_or_else(none)),
            ("config file", i.config_file.clone().unwrap_or_else(none)),
            (
                "scene",
                format!("{} (files sha256 {})", self.scene.path, self.scene.sha256),
            ),
            ("configuration sha256", self.config_sha256.clone()),
        ]
    }

    /// Comment lines for the top of `config.toml`; the configuration follows them directly.
    pub fn toml_header(&self) -> String {
        let mut s = String::from(
            "# Provenance (pmsim run --config this-file --scene SCENE reproduces the run;\n\
             # the command line, preset and config file lines then differ).\n",
        );
        for (name, value) in self.lines() {
            let _ = writeln!(s, "# {name}: {}", value.replace('\n', " "));
        }
        s
    }

    /// A table for `report.md`.
    pub fn markdown(&self) -> String {
        let mut table = crate::table::Table::headless(2);
        for (name, value) in self.lines() {
            table.row([name.to_string(), format!("`{value}`")]);
        }
        format!("## Provenance\n\n{}", table.markdown())
    }
}

/// `markdown` with `block` inserted after its first line if that is a `# ` title.
pub fn insert_after_title(markdown: &str, block: &str) -> String {
    match markdown.split_once('\n') {
        Some((title, rest)) if title.starts_with("# ") => {
            format!("{title}\n\n{block}\n{}", rest.trim_start_matches('\n'))
        }
        _ => format!("{block}\n{markdown}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quoting_leaves_plain_words_and_quotes_the_rest() {
        assert_eq!(
            shell_quote("memory.dram_gbps=12.8"),
            "memory.dram_gbps=12.8"
        );
        assert_eq!(shell_quote("a b"), "'a b'");
        assert_eq!(shell_quote("it's"), r"'it'\''s'");
        assert_eq!(shell_quote(""), "''");
    }

    #[test]
    fn sha256_of_abc() {
        assert_eq!(
            sha256_hex(b"abc"),
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }
}
