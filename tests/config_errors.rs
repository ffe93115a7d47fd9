//! The configuration errors a user sees: the nearest key for an unknown
//! one, and the file and line of a bad `--config`.

use std::path::PathBuf;

use crate::common::{pmsim, repo, stderr, temp_dir};

#[test]
fn unknown_keys_get_the_nearest_key_and_config_files_their_line() {
    let dir = temp_dir("explore-errors");
    let out = dir.join("out");
    let o = out.to_str().unwrap();
    let r = pmsim(&["run", "--out", o, "--set", "memory.photon_cach_kib=64"]);
    assert_eq!(r.status.code(), Some(2));
    assert!(stderr(&r).contains("configuration key `memory.photon_cach_kib`: unknown key; did you mean `memory.photon_cache_kib`?"), "{}", stderr(&r));
    let file = |name: &str, text: &str| -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    for (name, text, expect) in [
        (
            "typo.toml",
            "# my chip\n[memory]\nphoton_cach_kib = 256\n",
            ":3: configuration key `memory.photon_cach_kib`: unknown key; did you mean `memory.photon_cache_kib`?",
        ),
        (
            "value.toml",
            "[gather]\nk = 0\n",
            ":2: configuration key `gather.k`: must be between 1 and 65536",
        ),
        (
            "type.toml",
            "chips = \"two\"\n",
            ":1: configuration key `chips`: expected an integer",
        ),
        ("syntax.toml", "[memory\nways = 2\n", ":1: "),
    ] {
        let path = file(name, text);
        let r = pmsim(&["run", "--out", o, "--config", path.to_str().unwrap()]);
        assert_eq!(r.status.code(), Some(2), "{name}");
        let err = stderr(&r);
        assert!(
            err.contains(&format!("{}{expect}", path.display())),
            "{name}: {err}"
        );
    }
    // A --set after the file takes the blame away from the file.
    let path = dir.join("value.toml");
    let r = pmsim(&[
        "run",
        "--out",
        o,
        "--config",
        path.to_str().unwrap(),
        "--set",
        "gather.k=0",
    ]);
    assert!(
        stderr(&r).starts_with("pmsim: error: configuration key `gather.k`"),
        "{}",
        stderr(&r)
    );
    // A scene folder instead of its scene.toml.
    let folder = repo().join("scenes/cornell");
    let r = pmsim(&["run", "--out", o, "--scene", folder.to_str().unwrap()]);
    assert_eq!(r.status.code(), Some(3));
    assert!(
        stderr(&r).contains("is a folder; pass its scene file instead: --scene")
            && stderr(&r).contains("cornell/scene.toml"),
        "{}",
        stderr(&r)
    );
    assert!(!out.exists(), "no output for failed runs");
    std::fs::remove_dir_all(&dir).unwrap();
}
