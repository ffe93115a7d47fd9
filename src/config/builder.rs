//! [`ConfigBuilder`]: the layers of a run's configuration, lowest first:
//! the registry's defaults, `--preset`, the scene's `[image]`, `--config`,
//! then each `--set`. A key must be one of the registry's and keep its
//! type; [`ConfigBuilder::build`] deserialises and validates.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::Config;
use super::registry::{flatten_toml, nearest};
use crate::error::Error;
use crate::input::line_of;

/// Builds a [`Config`] layer by layer, checking every key against the defaults.
pub struct ConfigBuilder {
    value: toml::Table,
    /// The file and line of each key a `--config` file set (and nothing set
    /// since), so that a value the validator refuses is traced to its line.
    file_origins: BTreeMap<String, (PathBuf, usize)>,
}

impl Default for ConfigBuilder {
    fn default() -> Self {
        Self::new()
    }
}

impl ConfigBuilder {
    pub fn new() -> Self {
        let value = toml::Table::try_from(Config::default()).expect("defaults serialise");
        ConfigBuilder {
            value,
            file_origins: BTreeMap::new(),
        }
    }

    /// Overlay a TOML document (a `--config` file); `origin` names it in errors.
    pub fn merge_toml(&mut self, text: &str, origin: &str) -> Result<(), Error> {
        let table: toml::Table = text.parse().map_err(|e: toml::de::Error| Error::Config {
            key: origin.to_string(),
            message: e.to_string(),
        })?;
        for (key, value) in flatten_toml(&table) {
            self.set_value(&key, value)?;
        }
        Ok(())
    }

    /// Overlay a `--config` file; its errors name the file and the line.
    pub fn merge_toml_file(&mut self, path: &Path) -> Result<(), Error> {
        let file_error =
            |line: Option<usize>, key: Option<String>, message: String| Error::ConfigFile {
                path: path.to_path_buf(),
                line,
                key,
                message,
            };
        let text = crate::input::read_text(path).map_err(|e| match e {
            crate::input::ReadError::NotText { line, .. } => {
                file_error(Some(line), None, e.to_string())
            }
            crate::input::ReadError::Io(m) => file_error(None, None, format!("cannot read: {m}")),
        })?;
        let table: toml::Table = text.parse().map_err(|e: toml::de::Error| {
            let (line, message) = crate::input::toml_error(&text, &e);
            file_error(line, None, message)
        })?;
        let lines = key_lines(&text);
        for (key, value) in flatten_toml(&table) {
            let line = lines.get(&key).copied();
            self.set_value(&key, value).map_err(|e| match e {
                Error::Config { key, message } => file_error(line, Some(key), message),
                other => other,
            })?;
            if let Some(line) = line {
                self.file_origins.insert(key, (path.to_path_buf(), line));
            }
        }
        Ok(())
    }

    /// Overlay one of the embedded chip presets ([`super::chip::PRESETS`]).
    pub fn preset(&mut self, name: &str) -> Result<(), Error> {
        let known: Vec<&str> = super::chip::PRESETS.iter().map(|p| p.name).collect();
        let preset = super::chip::preset(name).ok_or_else(|| Error::Config {
            key: "--preset".into(),
            message: match nearest(name, known.iter().copied()) {
                Some(near) => format!(
                    "unknown preset `{name}`; did you mean `{near}`? (known: {})",
                    known.join(", ")
                ),
                None => format!("unknown preset `{name}` (known: {})", known.join(", ")),
            },
        })?;
        self.merge_toml(preset.toml, &format!("preset {name}"))
    }

    /// Apply one `KEY=VALUE`; VALUE is a TOML value, or a bare string.
    pub fn set(&mut self, assignment: &str) -> Result<(), Error> {
        let Some((key, raw)) = assignment.split_once('=') else {
            return Err(Error::Config {
                key: assignment.to_string(),
                message: "expected KEY=VALUE".into(),
            });
        };
        let key = key.trim();
        let raw = raw.trim();
        let value = match format!("v = {raw}").parse::<toml::Table>() {
            Ok(mut t) => t.remove("v").expect("parsed key"),
            Err(_) => toml::Value::String(raw.to_string()),
        };
        self.set_value(key, value)
    }

    /// Set a dotted key that must exist in the defaults and keep its type.
    pub fn set_value(&mut self, key: &str, value: toml::Value) -> Result<(), Error> {
        self.file_origins.remove(key);
        let mut table = &mut self.value;
        let parts: Vec<&str> = key.split('.').collect();
        let (last, tables) = parts.split_last().expect("split yields a part");
        for part in tables {
            table = match table.get_mut(*part) {
                Some(toml::Value::Table(t)) => t,
                _ => return Err(unknown_key(key)),
            };
        }
        let slot = table.get_mut(*last).ok_or_else(|| unknown_key(key))?;
        let value = match (&*slot, value) {
            (toml::Value::Float(_), toml::Value::Integer(i)) => toml::Value::Float(i as f64),
            (toml::Value::Table(_), _) => {
                return Err(Error::Config {
                    key: key.to_string(),
                    message: "is a table; set one of its keys".into(),
                });
            }
            (old, new) if old.type_str() != new.type_str() => {
                return Err(Error::Config {
                    key: key.to_string(),
                    message: format!("expected {}, got {}", with_article(old.type_str()), new),
                });
            }
            (_, new) => new,
        };
        *slot = value;
        Ok(())
    }

    /// Deserialise and validate.
    pub fn build(self) -> Result<Config, Error> {
        let origins = self.file_origins;
        let in_file = |e: Error| match e {
            Error::Config { key, message } => match origins.get(&key) {
                Some((path, line)) => Error::ConfigFile {
                    path: path.clone(),
                    line: Some(*line),
                    key: Some(key),
                    message,
                },
                None => Error::Config { key, message },
            },
            other => other,
        };
        let config: Config = serde_path_to_error::deserialize(toml::Value::Table(self.value))
            .map_err(|e| {
                in_file(Error::Config {
                    key: e.path().to_string(),
                    message: e.inner().message().to_string(),
                })
            })?;
        config.validate().map_err(in_file)?;
        Ok(config)
    }
}

/// An unknown key, with the registry's key it most likely meant.
pub fn unknown_key(key: &str) -> Error {
    let message = match nearest(key, super::registry::names()) {
        Some(near) => format!("unknown key; did you mean `{near}`?"),
        None => "unknown key (`pmsim keys` lists them all)".into(),
    };
    Error::Config {
        key: key.to_string(),
        message,
    }
}

/// The line on which each leaf key of a TOML document is written.
pub(crate) fn key_lines(text: &str) -> BTreeMap<String, usize> {
    fn walk(
        prefix: &str,
        table: &toml::de::DeTable,
        text: &str,
        out: &mut BTreeMap<String, usize>,
    ) {
        for (k, v) in table {
            let key = if prefix.is_empty() {
                k.get_ref().to_string()
            } else {
                format!("{prefix}.{}", k.get_ref())
            };
            match v.get_ref() {
                toml::de::DeValue::Table(t) => walk(&key, t, text, out),
                _ => {
                    out.insert(key, line_of(text, k.span().start));
                }
            }
        }
    }
    let mut out = BTreeMap::new();
    if let Ok(doc) = toml::de::DeTable::parse(text) {
        walk("", doc.get_ref(), text, &mut out);
    }
    out
}

fn with_article(noun: &str) -> String {
    let article = if noun.starts_with(['a', 'e', 'i', 'o', 'u']) {
        "an"
    } else {
        "a"
    };
    format!("{article} {noun}")
}
