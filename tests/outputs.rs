//! The outputs other tools read: the Perfetto timeline Perfetto's UI opens,
//! `report.json` against its committed JSON Schema, and the command line
//! behaving as a Unix tool (a closed pipe, clear errors).

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Output};

use crate::common::temp_dir;

fn pmsim(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pmsim"))
        .args(args)
        .output()
        .expect("pmsim runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// `args` with `--set` of every key of the chip tests' small workload.
fn with_small<'a>(args: &[&'a str]) -> Vec<&'a str> {
    let mut v = args.to_vec();
    for s in crate::chip::SMALL {
        v.extend(["--set", s]);
    }
    v
}

fn read_json(path: &Path) -> serde_json::Value {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_slice(&bytes).unwrap()
}

/// [ns] A trace-event time as Perfetto's JSON importer takes it:
/// microseconds times 1000, rounded to an integer.
fn perfetto_ns(micros: &serde_json::Value) -> i64 {
    (micros.as_f64().expect("a number") * 1000.0).round() as i64
}

/// The state slices of every track of a timeline run at each clock abut:
/// none starts before the previous one on its track ends, as Perfetto's UI
/// needs. (Rounding `ts` and `dur` apart made 0.1 ns overlaps at 1.5 GHz.)
#[test]
fn perfetto_slices_never_overlap_on_a_track() {
    let dir = temp_dir("outputs-perfetto");
    for clock in ["0.5", "0.7", "1.5"] {
        let out = dir.join(clock);
        let clock_key = format!("chip.clock_ghz={clock}");
        let r = pmsim(&with_small(&[
            "run",
            "--perfetto",
            "--quiet",
            "--out",
            out.to_str().unwrap(),
            "--set",
            &clock_key,
        ]));
        assert!(r.status.success(), "{clock} GHz: {}", stderr(&r));
        let timeline = read_json(&out.join("trace.perfetto.json"));
        let mut tracks: BTreeMap<(u64, u64), Vec<(i64, i64)>> = BTreeMap::new();
        for e in timeline["traceEvents"].as_array().unwrap() {
            // Every time is a whole nanosecond, so no reader rounds it differently.
            if let Some(ts) = e.get("ts") {
                let ns = ts.as_f64().unwrap() * 1000.0;
                assert!((ns - ns.round()).abs() < 1e-6, "{clock} GHz: ts {ts}");
            }
            if e["ph"] != "X" {
                continue;
            }
            let (start, dur) = (perfetto_ns(&e["ts"]), perfetto_ns(&e["dur"]));
            assert!(dur > 0, "{clock} GHz: an empty slice {e}");
            let track = (e["pid"].as_u64().unwrap(), e["tid"].as_u64().unwrap());
            tracks.entry(track).or_default().push((start, start + dur));
        }
        let slices: usize = tracks.values().map(Vec::len).sum();
        assert!(slices > 200, "{clock} GHz: only {slices} slices");
        for (track, mut slices) in tracks {
            slices.sort();
            for pair in slices.windows(2) {
                assert!(
                    pair[1].0 >= pair[0].1,
                    "{clock} GHz, track {track:?}: [{}, {}) overlaps [{}, {}) ns",
                    pair[0].0,
                    pair[0].1,
                    pair[1].0,
                    pair[1].1
                );
            }
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
