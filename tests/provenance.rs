//! The provenance a run records: a run reproduces from its `config.toml`,
//! and the scene's files are hashed.

use std::path::Path;

use crate::common::{
    pmsim_in, read, read_json, repo, small_run, stderr, temp_dir, without_invocation,
};

#[test]
fn a_run_reproduces_from_its_config_toml() {
    let dir = temp_dir("explore-provenance");
    let (a, b) = (dir.join("a"), dir.join("b"));
    let scene = repo().join("scenes/cornell/scene.toml");
    let scene = scene.to_str().unwrap();
    small_run(
        &a,
        &["--preset", "modern", "--scene", scene, "--set", "chips=2"],
    );
    let config = a.join("config.toml");
    let r = pmsim_in(
        Some(&dir),
        &[
            "run",
            "--quiet",
            "--out",
            "b",
            "--scene",
            scene,
            "--config",
            config.to_str().unwrap(),
        ],
    );
    assert!(r.status.success(), "{}", stderr(&r));
    for f in [
        "image.exr",
        "image.png",
        "trace.csv",
        "plots/unit_states.svg",
        "plots/fifo_occupancy.svg",
        "plots/dram_bandwidth.svg",
        "report.json",
        "config.toml",
        "report.md",
    ] {
        assert!(
            without_invocation(&a, f) == without_invocation(&b, f),
            "{f} differs"
        );
    }
    let (pa, pb) = (
        read_json(a.join("report.json")),
        read_json(b.join("report.json")),
    );
    let (pa, pb) = (&pa["provenance"], &pb["provenance"]);
    assert_eq!(pa["invocation"]["preset"], "modern");
    assert_eq!(pb["invocation"]["preset"], serde_json::Value::Null);
    assert_eq!(
        pb["invocation"]["config_file"],
        config.canonicalize().unwrap().to_str().unwrap()
    );
    assert!(
        pa["invocation"]["command_line"]
            .as_str()
            .unwrap()
            .contains("--preset modern --scene")
    );
    assert_eq!(pa["pmsim_version"], env!("CARGO_PKG_VERSION"));
    assert_eq!(
        pa["scene"]["path"],
        Path::new(scene).canonicalize().unwrap().to_str().unwrap()
    );
    let files = pa["scene"]["files"].as_object().unwrap();
    let names: Vec<&String> = files.keys().collect();
    assert_eq!(names, ["cornell.mtl", "cornell.obj", "scene.toml"]);
    let obj = read(repo().join("scenes/cornell/cornell.obj"));
    assert_eq!(
        files["cornell.obj"],
        pmsim::run::provenance::sha256_hex(&obj)
    );
    // The configuration hash is that of config.toml's lines below the comments.
    let text = String::from_utf8(read(&config)).unwrap();
    let body: String = text
        .lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| format!("{l}\n"))
        .collect();
    assert_eq!(
        pa["config_sha256"],
        pmsim::run::provenance::sha256_hex(body.as_bytes())
    );
    assert!(
        text.starts_with("# Provenance") && text.contains("# preset: modern\n"),
        "{text}"
    );
    let md = String::from_utf8(read(a.join("report.md"))).unwrap();
    assert!(
        md.contains("## Provenance") && md.contains("| preset | `modern` |"),
        "{md}"
    );
    // Nothing in the report depends on the time: a second identical run is identical.
    let c = dir.join("c");
    small_run(
        &c,
        &["--preset", "modern", "--scene", scene, "--set", "chips=2"],
    );
    for f in ["report.json", "config.toml", "report.md"] {
        assert!(
            without_invocation(&a, f) == without_invocation(&c, f),
            "{f} differs"
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
