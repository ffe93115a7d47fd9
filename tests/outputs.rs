//! The outputs other tools read: `report.json` against its committed JSON
//! Schema, and the command line behaving as a Unix tool (a closed pipe,
//! clear errors). The Perfetto timeline's are in `perfetto.rs`.

use std::path::Path;

use crate::common::{SMALL, pmsim, pmsim_command, read_json, stderr, temp_dir, with_sets};

/// A small timing run into `dir/run`, which it returns.
fn small_run_in(dir: &Path) -> std::path::PathBuf {
    let run = dir.join("run");
    let r = pmsim(&with_sets(
        &["run", "--quiet", "--out", run.to_str().unwrap()],
        SMALL,
    ));
    assert!(r.status.success(), "{}", stderr(&r));
    run
}

/// `docs/report.schema.json` is what the report types generate. Set
/// `PMSIM_WRITE_SCHEMA=1` to write it after changing them (and raise
/// `pmsim::run::report::SCHEMA_VERSION`).
#[test]
fn the_committed_report_schema_is_the_generated_one() {
    let path = crate::common::repo().join(pmsim::run::report::SCHEMA_PATH);
    let generated = pmsim::run::report::json_schema();
    if std::env::var_os("PMSIM_WRITE_SCHEMA").is_some() {
        std::fs::write(&path, &generated).unwrap();
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        committed == generated,
        "{} differs from the schema of the report types; run \
         `PMSIM_WRITE_SCHEMA=1 cargo test --release schema` and review the diff",
        path.display()
    );
}

fn report_schema() -> serde_json::Value {
    read_json(crate::common::repo().join(pmsim::run::report::SCHEMA_PATH))
}

/// Why `report` breaks `schema`, one line per error (empty if it holds).
fn schema_errors(schema: &serde_json::Value, report: &serde_json::Value) -> Vec<String> {
    let validator = jsonschema::validator_for(schema).expect("a valid schema");
    validator
        .iter_errors(report)
        .map(|e| format!("{}: {e}", e.instance_path()))
        .collect()
}

/// A change that makes a valid report invalid.
type Breakage = fn(&mut serde_json::Value);

/// The report of every mode, of a multi-chip run and of a stopped run
/// matches the committed schema, and a report that lost a field or
/// changed a type does not.
#[test]
fn every_modes_report_matches_the_schema() {
    let schema = report_schema();
    let dir = temp_dir("outputs-schema");
    let runs: [(&str, &[&str], Option<i32>); 5] = [
        ("timing", &["--mode", "timing"], Some(0)),
        (
            "two-chips",
            &["--mode", "timing", "--set", "chips=2"],
            Some(0),
        ),
        ("functional", &["--mode", "functional"], Some(0)),
        ("memory", &["--mode", "memory"], Some(0)),
        (
            "stopped",
            &["--mode", "timing", "--max-cycles", "3000"],
            Some(7),
        ),
    ];
    let mut reports = Vec::new();
    for (name, extra, code) in runs {
        let out = dir.join(name);
        let mut args = vec!["run", "--quiet", "--out", out.to_str().unwrap()];
        args.extend(extra);
        let r = pmsim(&with_sets(&args, SMALL));
        assert_eq!(r.status.code(), code, "{name}: {}", stderr(&r));
        let report = read_json(out.join("report.json"));
        assert_eq!(
            report["schema_version"],
            pmsim::run::report::SCHEMA_VERSION,
            "{name}"
        );
        let errors = schema_errors(&schema, &report);
        assert!(errors.is_empty(), "{name}: {}", errors.join("\n"));
        reports.push((name, report));
    }
    assert_eq!(reports[4].1["complete"], false);
    assert!(reports[4].1["stopped"].is_string());
    // The schema has teeth: each of these breaks it.
    let timing = &reports[0].1;
    let broken: [(&str, Breakage); 4] = [
        ("no schema_version", |r| {
            r.as_object_mut().unwrap().remove("schema_version");
        }),
        ("timing without cycles", |r| {
            r.as_object_mut().unwrap().remove("cycles");
        }),
        ("a text count", |r| r["work"]["eye_rays"] = "many".into()),
        ("an unknown mode", |r| r["mode"] = "analog".into()),
    ];
    for (what, break_it) in broken {
        let mut report = timing.clone();
        break_it(&mut report);
        assert!(
            !schema_errors(&schema, &report).is_empty(),
            "{what}: still valid"
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Every property the schema names, dotted (`dram.bytes_read`); array
/// items and map values add nothing to the path.
fn schema_fields(schema: &serde_json::Value) -> Vec<String> {
    fn walk(
        root: &serde_json::Value,
        node: &serde_json::Value,
        prefix: &str,
        seen: &mut Vec<String>,
        out: &mut Vec<String>,
    ) {
        if let Some(reference) = node.get("$ref").and_then(|r| r.as_str()) {
            let name = reference.trim_start_matches("#/$defs/");
            // A type reached again at the same path adds nothing new.
            let key = format!("{prefix}@{name}");
            if seen.contains(&key) {
                return;
            }
            seen.push(key);
            walk(root, &root["$defs"][name], prefix, seen, out);
        }
        if let Some(props) = node.get("properties").and_then(|p| p.as_object()) {
            for (name, child) in props {
                let path = if prefix.is_empty() {
                    name.clone()
                } else {
                    format!("{prefix}.{name}")
                };
                if !out.contains(&path) {
                    out.push(path.clone());
                }
                walk(root, child, &path, seen, out);
            }
        }
        for key in ["items", "additionalProperties"] {
            if let Some(child) = node.get(key).filter(|c| c.is_object()) {
                walk(root, child, prefix, seen, out);
            }
        }
        for key in ["anyOf", "oneOf", "allOf"] {
            for child in node
                .get(key)
                .and_then(|c| c.as_array())
                .into_iter()
                .flatten()
            {
                walk(root, child, prefix, seen, out);
            }
        }
    }
    let mut out = Vec::new();
    walk(schema, schema, "", &mut Vec::new(), &mut out);
    out
}

/// `docs/report-format.md` has a row for every field of the schema, named
/// by its dotted path in backquotes at the start of the row.
#[test]
fn the_report_format_doc_describes_every_field() {
    let doc = std::fs::read_to_string(crate::common::repo().join("docs/report-format.md")).unwrap();
    let fields = schema_fields(&report_schema());
    assert!(fields.len() > 100, "{fields:?}");
    let missing: Vec<&String> = fields
        .iter()
        .filter(|f| !doc.contains(&format!("| `{f}` |")))
        .collect();
    assert!(
        missing.is_empty(),
        "docs/report-format.md has no row for {missing:?}"
    );
}

/// No command panics when its reader goes away (`pmsim ... | head`): it
/// ends as Unix tools do, by SIGPIPE, with nothing on stderr.
#[test]
fn a_closed_pipe_ends_every_command_quietly() {
    use std::os::unix::process::ExitStatusExt;
    use std::process::Stdio;
    let dir = temp_dir("outputs-pipe");
    // Two chips, so that each comparison prints more than a pipe holds
    // (64 KiB: about 100 KiB of JSON, 120 KiB of text). With less, a
    // command scheduled before the pipe closes can write it all and exit.
    let run = dir.join("run");
    let sets: Vec<&str> = SMALL.iter().copied().chain(["chips=2"]).collect();
    let r = pmsim(&with_sets(
        &["run", "--quiet", "--out", run.to_str().unwrap()],
        &sets,
    ));
    assert!(r.status.success(), "{}", stderr(&r));
    let run = run.to_str().unwrap();
    for json in [true, false] {
        let args = if json {
            vec!["compare", "--json", run, run]
        } else {
            vec!["compare", run, run]
        };
        let printed = pmsim(&args).stdout.len();
        assert!(printed > 64 * 1024, "{args:?} prints only {printed} bytes");
    }
    let commands: [&[&str]; 6] = [
        &["compare", "--json", run, run],
        &["compare", run, run],
        &["keys"],
        &["keys", "--markdown"],
        &["presets", "show", "modern"],
        &["--help"],
    ];
    for args in commands {
        let mut child = pmsim_command(&[])
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        // Close the reading end before the command can print.
        drop(child.stdout.take());
        let o = child.wait_with_output().unwrap();
        let err = stderr(&o);
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert!(
            o.status.success() || o.status.signal() == Some(libc::SIGPIPE),
            "{args:?}: {:?} {err}",
            o.status
        );
        // The comparison prints far more than a pipe holds: it must meet the closed pipe.
        if args[0] == "compare" {
            assert_eq!(o.status.signal(), Some(libc::SIGPIPE), "{args:?}");
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `compare` says what is wrong with a path it cannot compare; an unknown
/// preset gets the nearest one; `run --help` tells which files each mode writes.
#[test]
fn clear_errors_for_what_cannot_be_compared_and_unknown_presets() {
    let dir = temp_dir("outputs-errors");
    let run = small_run_in(&dir);
    let sweep = dir.join("sweep");
    std::fs::create_dir_all(&sweep).unwrap();
    std::fs::write(sweep.join("sweep.toml"), "").unwrap();
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let missing = dir.join("missing");
    for (other, says) in [
        (&missing, "does not exist"),
        (
            &sweep,
            "is a sweep's folder, not a run's: compare two of its points",
        ),
        (&empty, "is a folder without report.json"),
    ] {
        for (a, b) in [(&run, other), (other, &run)] {
            let r = pmsim(&["compare", a.to_str().unwrap(), b.to_str().unwrap()]);
            assert_eq!(r.status.code(), Some(4), "{}", stderr(&r));
            let err = stderr(&r);
            assert!(
                err.contains(says) && err.contains(other.to_str().unwrap()),
                "{err}"
            );
        }
    }
    let r = pmsim(&[
        "run",
        "--preset",
        "modrn",
        "--out",
        dir.join("p").to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(2));
    assert!(
        stderr(&r).contains("did you mean `modern`?"),
        "{}",
        stderr(&r)
    );
    let help = String::from_utf8(pmsim(&["--help"]).stdout).unwrap();
    assert!(
        help.contains("in timing and memory mode also report.md"),
        "{help}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
