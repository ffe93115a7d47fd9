//! `--perfetto`: the Chrome trace-event timeline of a timing run, as
//! Perfetto's UI opens it.

use std::collections::BTreeMap;

use crate::common::{SMALL, pmsim, read_json, stderr, temp_dir, with_sets, with_small_traced};

/// `--perfetto` writes a Chrome trace-event timeline: a process per chip, a
/// track per unit with state slices, FIFO and DRAM counters, tile spans that
/// open and close, all within the event budget.
#[test]
fn perfetto_timeline_has_the_expected_tracks() {
    let dir = temp_dir("explore-perfetto");
    let out = dir.join("run");
    let r = pmsim(&with_small_traced(&[
        "run",
        "--perfetto",
        "--quiet",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "chips=2",
    ]));
    assert!(r.status.success(), "{}", stderr(&r));
    let timeline = read_json(out.join("trace.perfetto.json"));
    let events = timeline["traceEvents"].as_array().unwrap();
    let named = |ph: &str, key: &str| -> Vec<String> {
        events
            .iter()
            .filter(|e| e["ph"] == ph && e["name"] == key)
            .map(|e| e["args"]["name"].as_str().unwrap().to_string())
            .collect()
    };
    let processes = named("M", "process_name");
    assert_eq!(processes, vec!["host", "chip 0", "chip 1"]);
    let threads = named("M", "thread_name");
    for unit in [
        "host",
        "controller",
        "ray_caster",
        "photon_gatherer",
        "ray_cache",
        "photon_cache",
        "dram",
    ] {
        assert!(
            threads.iter().any(|t| t == unit),
            "no track {unit}: {threads:?}"
        );
    }
    let states = ["busy", "starved", "blocked", "mem_wait", "idle"];
    let slices: Vec<&serde_json::Value> = events.iter().filter(|e| e["ph"] == "X").collect();
    assert!(!slices.is_empty());
    assert!(
        slices
            .iter()
            .all(|e| states.contains(&e["name"].as_str().unwrap())
                && e["dur"].as_f64().unwrap() > 0.0)
    );
    let counters: Vec<&str> = events
        .iter()
        .filter(|e| e["ph"] == "C")
        .map(|e| e["name"].as_str().unwrap())
        .collect();
    assert!(counters.contains(&"dram GB/s"));
    assert!(counters.contains(&"photon_mem_requests"));
    let spans = |ph: &str| {
        events
            .iter()
            .filter(|e| e["ph"] == ph && e["cat"] == "tile")
            .count()
    };
    assert!(spans("b") > 0);
    assert_eq!(spans("b"), spans("e"), "every tile span is closed");
    // The followed pixel's eye ray goes controller -> ray caster -> controller,
    // its gathers controller -> photon gatherer -> controller.
    let flow = |name: &str| -> Vec<(String, u64)> {
        events
            .iter()
            .filter(|e| e["cat"] == "flow" && e["name"] == name)
            .map(|e| {
                (
                    e["ph"].as_str().unwrap().to_string(),
                    e["tid"].as_u64().unwrap(),
                )
            })
            .collect()
    };
    let phases = |v: Vec<(String, u64)>| -> Vec<(String, u64)> { v.into_iter().take(3).collect() };
    let step = |ph: &str, tid: u64| (ph.to_string(), tid);
    assert_eq!(
        phases(flow("eye ray")),
        vec![step("s", 0), step("t", 1), step("f", 0)]
    );
    assert_eq!(
        phases(flow("importance gather")),
        vec![step("s", 0), step("t", 2), step("f", 0)]
    );
    assert!(
        flow("final-gather ray")
            .iter()
            .any(|(ph, tid)| ph == "t" && *tid == 2)
    );

    // A small event budget truncates the timeline, and it says so.
    let small = dir.join("small");
    let r = pmsim(&with_small_traced(&[
        "run",
        "--perfetto",
        "--quiet",
        "--out",
        small.to_str().unwrap(),
        "--set",
        "sim.perfetto_max_events=50",
    ]));
    assert!(r.status.success(), "{}", stderr(&r));
    let events = read_json(small.join("trace.perfetto.json"))["traceEvents"]
        .as_array()
        .unwrap()
        .clone();
    let recorded = events.iter().filter(|e| e["ph"] != "M").count();
    assert_eq!(recorded, 50 + 1, "50 events and the truncation note");
    assert!(
        events.last().unwrap()["name"]
            .as_str()
            .unwrap()
            .contains("truncated")
    );

    // Functional mode has no chip to draw.
    let r = pmsim(&with_small_traced(&[
        "run",
        "--perfetto",
        "--mode",
        "functional",
        "--out",
        dir.join("f").to_str().unwrap(),
    ]));
    assert_eq!(r.status.code(), Some(2), "{}", stderr(&r));
    assert!(stderr(&r).contains("--perfetto"));
    std::fs::remove_dir_all(&dir).unwrap();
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
        let r = pmsim(&with_sets(
            &[
                "run",
                "--perfetto",
                "--quiet",
                "--out",
                out.to_str().unwrap(),
                "--set",
                &clock_key,
            ],
            SMALL,
        ));
        assert!(r.status.success(), "{clock} GHz: {}", stderr(&r));
        let timeline = read_json(out.join("trace.perfetto.json"));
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
