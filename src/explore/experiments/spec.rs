//! The experiments as `experiments.toml` declares them: read with serde,
//! each `base` merged in, and checked when loaded.

use serde::Deserialize;

use super::metrics::Metric;

/// The experiments' names, in the order of `experiments.toml`, taken from
/// its `name = "..."` lines without parsing it: clap asks for them on every
/// command, and parsing the file there would change the allocator's state
/// before every run (a test holds them equal to the parsed experiments').
pub fn names() -> Vec<&'static str> {
    EXPERIMENTS_TOML
        .lines()
        .filter_map(|l| l.strip_prefix("name = \"")?.strip_suffix('"'))
        .collect()
}

/// An axis of the grid: a configuration key and its values. The key
/// `scene` names a scene folder under `scenes/` (`cornell` is the embedded one);
/// the key [`SETTINGS`] makes each value a space-separated list of
/// `KEY=VALUE` settings.
#[derive(Clone, Debug)]
pub(super) struct Axis {
    pub(super) key: String,
    pub(super) values: Vec<String>,
}

/// The key of an axis whose values are bundles of settings.
const SETTINGS: &str = "settings";
/// The key of an axis whose values are scene folders.
pub(super) const SCENE: &str = "scene";

impl Axis {
    /// The configuration assignments of `value` (none for a scene).
    pub(super) fn assignments(&self, value: &str) -> Vec<(String, String)> {
        match self.key.as_str() {
            SCENE => Vec::new(),
            SETTINGS => value
                .split_whitespace()
                .map(|s| {
                    let (k, v) = s
                        .split_once('=')
                        .expect("a settings axis value is KEY=VALUE (checked at load)");
                    (k.to_string(), v.to_string())
                })
                .collect(),
            key => vec![(key.to_string(), value.to_string())],
        }
    }
}

/// One experiment, as `experiments.toml` declares it (the keys are
/// explained at the top of that file).
#[derive(Clone, Debug)]
pub(super) struct Spec {
    pub(super) name: String,
    pub(super) question: String,
    pub(super) mode: String,
    /// The chip preset every run starts from (`None`: the defaults, which are era2007's).
    pub(super) preset: Option<String>,
    /// Scene folder under `scenes/`, or `cornell` for the embedded box.
    pub(super) scene: String,
    pub(super) sets: Vec<String>,
    pub(super) x: Axis,
    pub(super) x_log: bool,
    pub(super) series: Option<Axis>,
    pub(super) y: Metric,
    pub(super) y_log: bool,
    pub(super) columns: Vec<Metric>,
    /// The settings of one more run, `reference/`, that [`Metric::Noise`]
    /// measures against.
    pub(super) reference: Option<Vec<String>>,
    /// The series whose rays every other series' noise is matched with in
    /// a second table ([`equal_noise_table`]; `x` is `final_gather.rays`).
    pub(super) equal_noise: Option<String>,
}

/// The folder of an experiment's reference run ([`Spec::reference`]).
pub(super) const REFERENCE: &str = "reference";

/// The experiments, in the order `pmsim experiment --help` lists them.
const EXPERIMENTS_TOML: &str = include_str!("../experiments.toml");

/// An axis as written: its values may be left out for an enum key.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct AxisEntry {
    key: String,
    values: Option<Vec<String>>,
}

/// An experiment as written, once its `base` is merged in.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SpecEntry {
    name: String,
    question: String,
    mode: String,
    preset: Option<String>,
    #[serde(default = "cornell")]
    scene: String,
    #[serde(default)]
    sets: Vec<String>,
    x: AxisEntry,
    #[serde(default)]
    x_log: bool,
    series: Option<AxisEntry>,
    y: Metric,
    #[serde(default)]
    y_log: bool,
    columns: Vec<Metric>,
    reference: Option<Vec<String>>,
    equal_noise: Option<String>,
}

pub(super) fn cornell() -> String {
    "cornell".into()
}

impl AxisEntry {
    /// The axis, with an enum key's values taken from the key registry
    /// when they are left out.
    fn resolve(self) -> Result<Axis, String> {
        let values = match self.values {
            Some(values) => values,
            None => match crate::config::registry::find(&self.key).map(|k| k.allowed) {
                Some(crate::config::registry::Allowed::OneOf(names)) => {
                    names.iter().map(|n| n.to_string()).collect()
                }
                _ => {
                    return Err(format!(
                        "axis `{}` needs `values` (only an enum key has them all by default)",
                        self.key
                    ));
                }
            },
        };
        if self.key == SETTINGS
            && let Some(v) = values
                .iter()
                .find(|v| v.split_whitespace().any(|s| !s.contains('=')))
        {
            return Err(format!(
                "a `settings` value is a space-separated list of KEY=VALUE: `{v}`"
            ));
        }
        Ok(Axis {
            key: self.key,
            values,
        })
    }
}

impl SpecEntry {
    fn resolve(self) -> Result<Spec, String> {
        Ok(Spec {
            name: self.name,
            question: self.question,
            mode: self.mode,
            preset: self.preset,
            scene: self.scene,
            sets: self.sets,
            x: self.x.resolve()?,
            x_log: self.x_log,
            series: self.series.map(AxisEntry::resolve).transpose()?,
            y: self.y,
            y_log: self.y_log,
            columns: self.columns,
            reference: self.reference,
            equal_noise: self.equal_noise,
        })
    }
}

/// The experiments of `text` (an `experiments.toml`), in its order; `Err`
/// names the experiment (by its place when it has no name) and what is wrong.
fn load(text: &str) -> Result<Vec<Spec>, String> {
    #[derive(Deserialize)]
    #[serde(deny_unknown_fields)]
    struct File {
        experiment: Vec<toml::Table>,
    }
    let file: File = toml::from_str(text).map_err(|e| e.to_string())?;
    let mut merged: Vec<(String, toml::Table)> = Vec::new();
    let mut specs = Vec::new();
    for (i, mut own) in file.experiment.into_iter().enumerate() {
        let Some(name) = own.get("name").and_then(|n| n.as_str()).map(str::to_string) else {
            return Err(format!("experiment {} has no `name`", i + 1));
        };
        let error = |message: String| format!("experiment `{name}`: {message}");
        if merged.iter().any(|(n, _)| *n == name) {
            return Err(error("declared twice".into()));
        }
        // The base's keys, then the experiment's own in their place.
        let mut table = match own.remove("base") {
            None => toml::Table::new(),
            Some(base) => {
                let base = base.as_str().unwrap_or_default();
                merged
                    .iter()
                    .find(|(n, _)| n == base)
                    .map(|(_, t)| t.clone())
                    .ok_or_else(|| error(format!("base `{base}` is no experiment above it")))?
            }
        };
        table.extend(own);
        let entry: SpecEntry = toml::Value::Table(table.clone())
            .try_into()
            .map_err(|e: toml::de::Error| error(e.message().to_string()))?;
        specs.push(entry.resolve().map_err(error)?);
        merged.push((name, table));
    }
    Ok(specs)
}

/// The embedded experiments (a test loads them, so this cannot fail in a
/// released build).
fn catalog() -> &'static [Spec] {
    static CATALOG: std::sync::LazyLock<Vec<Spec>> = std::sync::LazyLock::new(|| {
        load(EXPERIMENTS_TOML).unwrap_or_else(|e| panic!("src/explore/experiments.toml: {e}"))
    });
    &CATALOG
}

/// Experiment `name`, which clap has checked.
pub(super) fn spec(name: &str) -> Spec {
    catalog()
        .iter()
        .find(|s| s.name == name)
        .cloned()
        .expect("clap checks the name")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_embedded_experiments_load_in_their_order() {
        let specs = load(EXPERIMENTS_TOML).unwrap();
        assert_eq!(specs[0].name, "orders");
        let parsed: Vec<&str> = specs.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(names(), parsed);
        // An enum axis without values takes every value of its key.
        assert_eq!(
            specs[0].x.values,
            <crate::config::Order as crate::config::Choice>::names()
        );
    }

    #[test]
    fn a_base_gives_its_keys_and_the_experiment_replaces_them() {
        let text = r#"
            [[experiment]]
            name = "a"
            question = "?"
            mode = "memory"
            sets = ["image.width=8"]
            x = { key = "tile.size", values = ["4", "8"] }
            y = "photon-dram"
            columns = ["photon-dram"]

            [[experiment]]
            name = "b"
            base = "a"
            question = "!"
            x_log = true
        "#;
        let specs = load(text).unwrap();
        let b = &specs[1];
        assert_eq!((b.name.as_str(), b.question.as_str()), ("b", "!"));
        assert_eq!(
            (b.sets.clone(), b.x.values.clone()),
            (
                vec!["image.width=8".to_string()],
                vec!["4".to_string(), "8".to_string()]
            )
        );
        assert!(b.x_log && !specs[0].x_log);
        assert_eq!(b.scene, "cornell");
    }

    #[test]
    fn a_wrong_entry_is_refused_with_its_name() {
        let entry = |extra: &str| {
            format!(
                "[[experiment]]\nname = \"e\"\nquestion = \"?\"\nmode = \"memory\"\n\
                 y = \"photon-dram\"\ncolumns = []\n{extra}\n"
            )
        };
        let error = |extra: &str| load(&entry(extra)).unwrap_err();
        let axis = "x = { key = \"tile.size\", values = [\"4\"] }";
        assert!(
            error("x = { key = \"tile.size\" }")
                .contains("experiment `e`: axis `tile.size` needs `values`")
        );
        assert!(error(&format!("{axis}\ny_lg = true")).contains("y_lg"));
        assert!(
            error(&format!("{axis}\nbase = \"f\"")).contains("base `f` is no experiment above it")
        );
        assert!(
            error(&format!(
                "{axis}\nseries = {{ key = \"settings\", values = [\"sampling\"] }}"
            ))
            .contains("KEY=VALUE")
        );
        let twice = format!("{}{}", entry(axis), entry(axis));
        assert!(load(&twice).unwrap_err().contains("declared twice"));
        let metric = entry(axis).replace("photon-dram", "photon-drum");
        assert!(load(&metric).unwrap_err().contains("photon-drum"));
    }

    /// Every experiment's mode is one `pmsim run` takes, every key it sets
    /// is a key of the registry, and every value one of its type, as
    /// `pmsim run --set` will take it.
    #[test]
    fn every_experiment_has_a_known_mode_keys_and_values() {
        for name in names() {
            let spec = spec(name);
            // `pmsim run --mode` takes it.
            <crate::run::Mode as clap::ValueEnum>::from_str(&spec.mode, false)
                .unwrap_or_else(|e| panic!("experiment {name}: {e}"));
            let mut sets: Vec<String> = spec.sets.iter().map(|s| s.to_string()).collect();
            sets.extend(spec.reference.iter().flatten().map(|s| s.to_string()));
            for axis in std::iter::once(&spec.x).chain(&spec.series) {
                for v in &axis.values {
                    sets.extend(axis.assignments(v).iter().map(|(k, v)| format!("{k}={v}")));
                }
            }
            let mut b = crate::config::ConfigBuilder::new();
            for set in &sets {
                if let Err(e) = b.set(set) {
                    panic!("experiment {name}: {set}: {e}");
                }
            }
        }
    }

    /// A settings axis splits each value into its assignments; a scene
    /// axis sets no key; any other axis sets its own.
    #[test]
    fn an_axis_gives_its_assignments() {
        let settings = Axis {
            key: SETTINGS.into(),
            values: vec![],
        };
        assert_eq!(
            settings.assignments("sampling=photon importance.floor=0.02"),
            vec![
                ("sampling".to_string(), "photon".to_string()),
                ("importance.floor".to_string(), "0.02".to_string())
            ]
        );
        let scene = Axis {
            key: SCENE.into(),
            values: vec![],
        };
        assert!(scene.assignments("forest").is_empty());
        let key = Axis {
            key: "tile.size".into(),
            values: vec![],
        };
        assert_eq!(
            key.assignments("8"),
            vec![("tile.size".to_string(), "8".to_string())]
        );
    }
}
