//! The key registry (`pmsim keys`, `docs/config.md`) against the
//! configuration and its validator, the example configuration, and
//! `pmsim presets show`.

use pmsim::keys::{Allowed, KEYS};

use crate::common::{pmsim, read, repo, stderr, stdout};

#[test]
fn keys_markdown_is_docs_config_md() {
    let r = pmsim(&["keys", "--markdown"]);
    assert!(r.status.success(), "{}", stderr(&r));
    let committed = String::from_utf8(read(repo().join("docs/config.md"))).unwrap();
    assert!(
        stdout(&r) == committed,
        "docs/config.md is stale: run `cargo run --release -- keys --markdown > docs/config.md`"
    );
    let text = stdout(&pmsim(&["keys"]));
    assert!(
        text.contains("memory.photon_cache_kib = 128  (integer [KiB]; 1 to 1048576"),
        "{text}"
    );
}

#[test]
fn the_example_config_is_valid() {
    let mut b = pmsim::ConfigBuilder::new();
    b.merge_toml_file(&repo().join("docs/example-config.toml"))
        .unwrap();
    let c = b.build().unwrap();
    assert_eq!((c.image.width, c.memory.photon_cache_kib), (64, 256));
}

#[test]
fn the_key_registry_covers_exactly_the_configuration() {
    if let Err(e) = pmsim::keys::reference() {
        panic!("{e}");
    }
    assert_eq!(KEYS.len(), pmsim::keys::default_keys().len());
}

/// Build the defaults with `key` set to `value`: the error, if any.
fn validate_with(key: &str, value: toml::Value) -> Result<(), String> {
    let mut b = pmsim::ConfigBuilder::new();
    b.set_value(key, value).map_err(|e| e.to_string())?;
    b.build().map(|_| ()).map_err(|e| e.to_string())
}

#[test]
fn the_key_registry_ranges_are_what_the_validator_accepts() {
    use toml::Value::{Boolean, Float, Integer, String as Text};
    for doc in KEYS.iter() {
        let key = doc.key;
        // Bounds shared with other keys can refuse a value that is fine alone.
        let alone = doc.also.is_empty();
        let accepts = |v: toml::Value| {
            if alone && let Err(e) = validate_with(key, v.clone()) {
                panic!("{key} = {v} refused: {e}");
            }
        };
        let refuses = |v: toml::Value| {
            let e = validate_with(key, v.clone()).expect_err(&format!("{key} = {v} accepted"));
            assert!(e.contains(key), "{key} = {v}: {e}");
        };
        match doc.allowed {
            Allowed::Int(min, max) => {
                accepts(Integer(min));
                accepts(Integer(max));
                refuses(Integer(min - 1));
                if max < i64::MAX {
                    refuses(Integer(max + 1));
                }
            }
            Allowed::IntAtLeast(min) => {
                accepts(Integer(min));
                refuses(Integer(min - 1));
            }
            Allowed::PowerOfTwo(min, max) => {
                accepts(Integer(min));
                accepts(Integer(max));
                refuses(Integer(min / 2));
                refuses(Integer(max * 2));
                refuses(Integer(min + 1));
            }
            Allowed::Float(min, max) => {
                accepts(Float(min));
                accepts(Float(max));
                refuses(Float(min - 0.001 * min.abs().max(1.0)));
                refuses(Float(max + 0.001 * max.abs().max(1.0)));
                refuses(Float(f64::NAN));
            }
            Allowed::FloatAbove(min) => {
                accepts(Float(min + 1e-3));
                refuses(Float(min));
                refuses(Float(f64::INFINITY));
            }
            Allowed::FloatAtLeast(min) => {
                accepts(Float(min));
                refuses(Float(min - 1e-3));
            }
            Allowed::Bool => {
                accepts(Boolean(true));
                accepts(Boolean(false));
                refuses(Integer(1));
            }
            Allowed::OneOf(values) => {
                for v in values {
                    accepts(Text(v.to_string()));
                }
                refuses(Text("no-such-value".into()));
            }
        }
    }
}

#[test]
fn presets_show_prints_every_key_of_the_preset() {
    let r = pmsim(&["presets", "show", "modern"]);
    assert!(r.status.success(), "{}", stderr(&r));
    let shown: pmsim::Config = toml::from_str(&stdout(&r)).unwrap();
    let mut b = pmsim::ConfigBuilder::new();
    b.preset("modern").unwrap();
    assert_eq!(shown, b.build().unwrap());
    let table: toml::Table = stdout(&r).parse().unwrap();
    assert_eq!(pmsim::keys::flatten_toml(&table).len(), KEYS.len());
    let r = pmsim(&["presets", "show", "future"]);
    assert_eq!(r.status.code(), Some(2));
    assert!(stderr(&r).contains("unknown preset `future`"));
}
