//! The malformed-input corpus (`tests/corpus/cases.toml`): every case runs
//! the `pmsim` binary and must exit with its code and message, without a
//! panic and without leaving an output behind.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::common::{FOUR_PIXELS, pmsim_command, repo, temp_dir};

#[derive(Deserialize)]
struct Table {
    case: Vec<Case>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Case {
    name: String,
    group: String,
    args: Vec<String>,
    code: i32,
    message: String,
    #[serde(default = "yes")]
    tiny: bool,
    generate: Option<Generate>,
}

fn yes() -> bool {
    true
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Generate {
    file: String,
    kind: String,
    bytes: u64,
}

const GROUPS: [&str; 6] = ["obj", "mtl", "scene.toml", "set", "config", "cli"];

fn corpus() -> PathBuf {
    repo().join("tests/corpus")
}

fn cases() -> Vec<Case> {
    let text = std::fs::read_to_string(corpus().join("cases.toml")).expect("cases.toml");
    let table: Table = toml::from_str(&text).unwrap_or_else(|e| panic!("cases.toml: {e}"));
    table.case
}

/// Deterministic bytes that are not UTF-8 (xorshift64).
fn garbage(len: u64) -> Vec<u8> {
    let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
    let bytes: Vec<u8> = (0..len)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 56) as u8
        })
        .collect();
    assert!(std::str::from_utf8(&bytes).is_err());
    bytes
}

/// `n` vertices around the unit circle, then `usemtl light`.
fn circle(n: usize) -> String {
    let mut text = "mtllib s.mtl\n".to_string();
    for i in 0..n {
        let a = std::f64::consts::TAU * i as f64 / n as f64;
        text.push_str(&format!("v {:.6} {:.6} 0\n", a.cos(), a.sin()));
    }
    text + "usemtl light\n"
}

/// One face of `n` vertices around a circle.
pub fn polygon(n: usize) -> String {
    let face: Vec<String> = (1..=n).map(|i| i.to_string()).collect();
    circle(n) + "f " + &face.join(" ") + "\n"
}

/// The fan of that circle from its first vertex, one `f` line a triangle.
pub fn fan(n: usize) -> String {
    let mut text = circle(n);
    for i in 2..n {
        text.push_str(&format!("f 1 {i} {}\n", i + 1));
    }
    text
}

/// Write the file a case generates at run time.
fn generate(g: &Generate, dir: &Path) {
    let path = dir.join(&g.file);
    match g.kind.as_str() {
        "garbage" => std::fs::write(&path, garbage(g.bytes)).unwrap(),
        "comments" => {
            let line = "# nothing useful here: a comment line, then a blank one\n\n";
            let text = line.repeat((g.bytes as usize).div_ceil(line.len()));
            std::fs::write(&path, text).unwrap();
        }
        "sparse" => std::fs::File::create(&path)
            .and_then(|f| f.set_len(g.bytes))
            .unwrap(),
        // Scenes that once took unbounded time to load (`bytes` is the count).
        "polygon" => std::fs::write(&path, polygon(g.bytes as usize)).unwrap(),
        "fan" => std::fs::write(&path, fan(g.bytes as usize)).unwrap(),
        "copies" => {
            let mut text = "mtllib s.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl light\n".to_string();
            text.push_str(&"f 1 2 3\n".repeat(g.bytes as usize));
            std::fs::write(&path, text).unwrap();
        }
        "mtllibs" => {
            let mut text = "v 0 0 0\nv 1 0 0\nv 0 1 0\n".to_string();
            text.push_str(&"mtllib s.mtl\nusemtl light\nusemtl white\n".repeat(g.bytes as usize));
            text.push_str("usemtl light\nf 1 2 3\n");
            std::fs::write(&path, text).unwrap();
        }
        other => panic!("unknown generate kind `{other}`"),
    }
}

/// Every file below `dir` (none if it does not exist).
fn files_below(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut out = Vec::new();
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(files_below(&p));
        } else {
            out.push(p);
        }
    }
    out
}

/// Run one case; `Err` says what went wrong.
fn run_case(case: &Case, scratch: &Path) -> Result<(), String> {
    let mut dir = corpus().join(&case.name);
    if let Some(g) = &case.generate {
        let copy = scratch.join(&case.name);
        std::fs::create_dir_all(&copy).unwrap();
        for f in files_below(&dir) {
            std::fs::copy(&f, copy.join(f.file_name().unwrap())).unwrap();
        }
        generate(g, &copy);
        dir = copy;
    }
    let out = scratch.join(format!("out-{}", case.name));
    let fill = |a: &str| {
        a.replace("{case}", dir.to_str().unwrap())
            .replace("{corpus}", corpus().to_str().unwrap())
            .replace("{out}", out.to_str().unwrap())
    };
    let mut args: Vec<String> = case.args.iter().map(|a| fill(a)).collect();
    if args.first().map(String::as_str) == Some("run") {
        let mut extra = vec!["--quiet".to_string()];
        if !args.iter().any(|a| a == "--mode") {
            extra.extend(["--mode".into(), "functional".into()]);
        }
        if !args.iter().any(|a| a == "--out") {
            extra.extend(["--out".into(), out.to_str().unwrap().into()]);
        }
        if case.tiny {
            for s in FOUR_PIXELS {
                extra.extend(["--set".into(), s.to_string()]);
            }
        }
        args.splice(1..1, extra);
    }
    let r = pmsim_command(&[]).args(&args).output().expect("pmsim runs");
    let stderr = String::from_utf8_lossy(&r.stderr);
    let code = r.status.code();
    let mut problems = Vec::new();
    if stderr.contains("panicked") || code == Some(101) {
        problems.push("panicked".to_string());
    }
    if code != Some(case.code) {
        problems.push(format!("exit code {code:?}, expected {}", case.code));
    }
    if !stderr.contains(&case.message) {
        problems.push(format!("stderr lacks `{}`", case.message));
    }
    if !(stderr.starts_with("pmsim: error: ") || stderr.starts_with("error: ")) {
        problems.push("stderr does not start with an error line".into());
    }
    let left = files_below(&out);
    if !left.is_empty() {
        problems.push(format!("left output behind: {left:?}"));
    }
    if problems.is_empty() {
        Ok(())
    } else {
        Err(format!(
            "{}: {}\n  pmsim {}\n  stderr: {}",
            case.name,
            problems.join("; "),
            args.join(" "),
            stderr.trim_end()
        ))
    }
}

#[test]
fn the_corpus_is_large_and_covers_every_group() {
    let cases = cases();
    assert!(cases.len() >= 50, "only {} cases", cases.len());
    let names: BTreeSet<&str> = cases.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names.len(), cases.len(), "case names must be unique");
    for group in GROUPS {
        let n = cases.iter().filter(|c| c.group == group).count();
        assert!(n >= 5, "group {group} has {n} cases");
    }
    for c in &cases {
        assert!(GROUPS.contains(&c.group.as_str()), "{}: group", c.name);
        assert!(!c.message.is_empty(), "{}: empty message", c.name);
        let uses_folder = c.args.iter().any(|a| a.contains("{case}"));
        let has_folder = corpus().join(&c.name).is_dir();
        assert!(
            !uses_folder || has_folder || c.generate.is_some(),
            "{}: names {{case}} but has no folder",
            c.name
        );
    }
    // Every folder is a case's (or the valid scene the cases share).
    for entry in std::fs::read_dir(corpus()).unwrap().flatten() {
        let name = entry.file_name().into_string().unwrap();
        if entry.path().is_dir() {
            assert!(
                name == "shared" || names.contains(name.as_str()),
                "tests/corpus/{name} belongs to no case"
            );
        }
    }
}

#[test]
fn the_shared_scene_is_valid() {
    // The cases that point at `shared/` must fail for their own reason.
    let scene = pmsim::scene::load(&corpus().join("shared/scene.toml")).expect("loads");
    assert_eq!(scene.lights.len(), 1);
}

#[test]
fn every_corpus_case_fails_cleanly() {
    let cases = cases();
    let scratch = temp_dir("corpus");
    // Two at a time: this project's machines have two cores.
    let (even, odd): (Vec<_>, Vec<_>) = cases.iter().enumerate().partition(|(i, _)| i % 2 == 0);
    let failures: Vec<String> = std::thread::scope(|s| {
        let handles: Vec<_> = [even, odd]
            .into_iter()
            .map(|half| {
                let scratch = &scratch;
                s.spawn(move || {
                    half.iter()
                        .filter_map(|(_, c)| run_case(c, scratch).err())
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().expect("no panic"))
            .collect()
    });
    std::fs::remove_dir_all(&scratch).unwrap();
    assert!(
        failures.is_empty(),
        "{} of {} cases failed:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}
