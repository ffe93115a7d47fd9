//! `--waveform`: the VCD read back with the `vcd` crate and the FST with
//! `fst-reader` hold the same changes, and their values agree with
//! `trace.csv` (a row every cycle) and the report at sample cycles; both
//! kernels write the same bytes; the staged outputs of `pmsim run`.

use std::collections::BTreeMap;

use pmsim::chip::observers::waveform::{WaveFormat, WaveformOut};
use pmsim::chip::{Limits, Simulation};
use pmsim::config::Config;
use pmsim::photon::trace_photon_maps;
use pmsim::scene::{self, Scene};

use crate::common::config;

/// A value as both readers give it.
#[derive(Clone, Debug, PartialEq)]
enum Val {
    Int(u64),
    X,
    Text(String),
    Real(u64),
}

/// Every signal by its dotted path: its changes as `(ps, value)`, in time
/// order, each a different value from the one before.
type Signals = BTreeMap<String, Vec<(u64, Val)>>;

fn push(signals: &mut Signals, path: &str, t: u64, v: Val) {
    let changes = signals.entry(path.to_string()).or_default();
    if changes.last().is_none_or(|(_, last)| *last != v) {
        changes.push((t, v));
    }
}

fn read_vcd(bytes: &[u8]) -> Signals {
    let mut paths: BTreeMap<vcd::IdCode, String> = BTreeMap::new();
    let mut scopes: Vec<String> = Vec::new();
    let mut signals = Signals::new();
    let mut t = 0;
    for command in vcd::Parser::new(bytes) {
        match command.expect("a valid VCD") {
            vcd::Command::ScopeDef(_, name) => scopes.push(name),
            vcd::Command::Upscope => {
                scopes.pop();
            }
            vcd::Command::VarDef(_, _, id, name, _) => {
                paths.insert(id, format!("{}.{name}", scopes.join(".")));
            }
            vcd::Command::Timestamp(ps) => t = ps,
            vcd::Command::ChangeVector(id, v) => {
                let value = if v.iter().any(|b| b == vcd::Value::X) {
                    Val::X
                } else {
                    Val::Int(
                        v.iter()
                            .fold(0u64, |n, b| n << 1 | (b == vcd::Value::V1) as u64),
                    )
                };
                push(&mut signals, &paths[&id], t, value);
            }
            vcd::Command::ChangeString(id, s) => push(&mut signals, &paths[&id], t, Val::Text(s)),
            vcd::Command::ChangeReal(id, r) => {
                push(&mut signals, &paths[&id], t, Val::Real(r.to_bits()))
            }
            _ => {}
        }
    }
    signals
}

/// The FST's changes from `start` ps, the window's start (before it, its
/// values are unknown: `x`, and reals NaN).
fn read_fst(bytes: &[u8], start: u64) -> Signals {
    let mut reader =
        fst_reader::FstReader::open(std::io::Cursor::new(bytes.to_vec())).expect("a valid FST");
    let mut scopes: Vec<String> = Vec::new();
    let mut vars = Vec::new();
    reader
        .read_hierarchy(|entry| match entry {
            fst_reader::FstHierarchyEntry::Scope { name, .. } => scopes.push(name),
            fst_reader::FstHierarchyEntry::UpScope => {
                scopes.pop();
            }
            fst_reader::FstHierarchyEntry::Var {
                name, handle, tpe, ..
            } => vars.push((handle, format!("{}.{name}", scopes.join(".")), tpe)),
            _ => {}
        })
        .expect("a hierarchy");
    let handles = vars
        .iter()
        .map(|v| fst_reader::FstSignalHandle::from_index(v.0.get_index()))
        .collect();
    let by_handle: BTreeMap<usize, (String, bool)> = vars
        .iter()
        .map(|(h, path, tpe)| {
            let text = matches!(tpe, fst_reader::FstVarType::Reg);
            (h.get_index(), (path.clone(), text))
        })
        .collect();
    let mut changes: Vec<(u64, usize, Val)> = Vec::new();
    reader
        .read_signals(
            &fst_reader::FstFilter::new(0, u64::MAX, handles),
            |t, handle, value| {
                let (_, text) = &by_handle[&handle.get_index()];
                let v = match value {
                    fst_reader::FstSignalValue::Real(r) => Val::Real(r.to_bits()),
                    fst_reader::FstSignalValue::String(bits) if bits.contains(&b'x') => Val::X,
                    fst_reader::FstSignalValue::String(bits) => {
                        let n = bits.iter().fold(0u64, |n, &b| n << 1 | (b == b'1') as u64);
                        if *text {
                            let chars: Vec<u8> =
                                n.to_be_bytes().into_iter().filter(|&c| c != 0).collect();
                            Val::Text(String::from_utf8(chars).expect("ASCII"))
                        } else {
                            Val::Int(n)
                        }
                    }
                };
                changes.push((t, handle.get_index(), v));
                Ok::<(), ()>(())
            },
        )
        .expect("the value changes");
    changes.sort_by_key(|c| c.0);
    let mut signals = Signals::new();
    for (t, h, v) in changes.into_iter().filter(|c| c.0 >= start) {
        push(&mut signals, &by_handle[&h].0, t, v);
    }
    signals
}

/// A timing run of `config` writing its waveform in `format`.
fn simulate(scene: &Scene, config: &Config, format: WaveFormat) -> (Simulation, Vec<u8>) {
    let maps = trace_photon_maps(scene, &config.photons, config.seed);
    let mut trace = Vec::new();
    let mut wave = std::io::Cursor::new(Vec::new());
    let mut sim = pmsim::chip::simulate_with(
        scene,
        &maps,
        config,
        &|_, _| {},
        &mut trace,
        None,
        Some(WaveformOut {
            format,
            out: &mut wave,
        }),
        Limits::default(),
    )
    .expect("the run finishes");
    sim.trace_csv = String::from_utf8(trace).expect("ASCII");
    (sim, wave.into_inner())
}

/// The value of `signal` in the cycle that starts at `ps`.
fn at(signals: &Signals, signal: &str, ps: u64) -> Val {
    let changes = signals
        .get(signal)
        .unwrap_or_else(|| panic!("no signal {signal}"));
    changes
        .iter()
        .take_while(|(t, _)| *t <= ps)
        .last()
        .unwrap_or_else(|| panic!("{signal} has no value at {ps} ps"))
        .1
        .clone()
}

/// The snapshots' tiny run with a trace row every cycle.
fn tiny() -> Vec<&'static str> {
    let mut sets = crate::common::TINY.to_vec();
    sets.push("sim.trace_interval_cycles=1");
    // Above the default 256 MiB: the estimate bounds the regenerating
    // controller's passes at their worst (the trace is far smaller).
    sets.push("sim.max_trace_mib=1024");
    sets
}

/// At sample cycles inside the window, every unit's state, every FIFO's
/// occupancy, every cache's hits and misses and every DRAM's bytes are what
/// `trace.csv` has at the next row; the FST holds the VCD's changes.
#[test]
fn waveforms_agree_with_the_trace() {
    let scene = scene::load_embedded_cornell().unwrap();
    let mut sets = tiny();
    sets.extend(["sim.waveform_start_cycle=3000", "sim.waveform_cycles=4000"]);
    let c = config(&sets);
    let (sim, vcd) = simulate(&scene, &c, WaveFormat::Vcd);
    let (_, fst) = simulate(&scene, &c, WaveFormat::Fst);
    let signals = read_vcd(&vcd);
    assert_eq!(
        read_fst(&fst, 3000 * 2000),
        signals,
        "the FST holds the VCD's changes"
    );
    // 0.5 GHz: a cycle is 2000 ps.
    let ps = |cycle: u64| cycle * 2000;
    assert_eq!(signals["pmsim.chip0.controller.state"][0].0, ps(3000));
    let last = signals.values().flat_map(|s| s.last()).map(|c| c.0).max();
    assert!(last.unwrap() < ps(7000), "nothing after the window");
    let checked = check_against_trace(&signals, &sim.trace_csv, 3000..7000, ps);
    assert!(checked > 1000, "{checked} samples");
}

/// Compare `signals` with `trace_csv` (a row every cycle) at every 97th
/// cycle of `window`: every unit's state, every FIFO's occupancy, every
/// cache's hits and misses and every DRAM's bytes; `ps` is a cycle's start.
/// Returns the samples compared.
fn check_against_trace(
    signals: &Signals,
    trace_csv: &str,
    window: std::ops::Range<u64>,
    ps: impl Fn(u64) -> u64,
) -> usize {
    let mut reader = csv::Reader::from_reader(trace_csv.as_bytes());
    let header = reader.headers().unwrap().clone();
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let mut totals: BTreeMap<(String, &str), u64> = BTreeMap::new();
    let mut checked = 0;
    for row in reader.records() {
        let row = row.unwrap();
        let cycle: u64 = row[col("cycle")].parse().unwrap();
        let (component, kind) = (&row[col("component")], &row[col("kind")]);
        let scope = match row[col("chip")].parse::<u32>() {
            Ok(chip) => format!("pmsim.chip{chip}"),
            Err(_) => "pmsim".to_string(),
        };
        let num = |name: &str| row[col(name)].parse::<u64>().ok();
        for name in ["hits", "misses", "dram_read_bytes", "dram_write_bytes"] {
            if let Some(n) = num(name) {
                *totals
                    .entry((format!("{scope}.{component}"), name))
                    .or_default() += n;
            }
        }
        // The row at `cycle` ends the cycle `cycle - 1`; sample every 97th.
        let sampled = (window.start + 1..window.end).contains(&cycle) && cycle.is_multiple_of(97);
        if !sampled {
            continue;
        }
        let t = ps(cycle - 1);
        let path = format!("{scope}.{component}");
        if kind == "fifo" {
            let want = Val::Int(num("occupancy").unwrap());
            assert_eq!(at(signals, &format!("{scope}.fifos.{component}"), t), want);
        } else {
            let state = ["busy", "starved", "blocked", "mem_wait", "idle"]
                .into_iter()
                .find(|s| num(s) == Some(1))
                .expect("one state a cycle");
            let want = Val::Text(state.to_string());
            assert_eq!(
                at(signals, &format!("{path}.state"), t),
                want,
                "{path} at {cycle}"
            );
        }
        let total = |name| Val::Int(totals[&(path.clone(), name)]);
        if kind == "cache" {
            assert_eq!(at(signals, &format!("{path}.hits"), t), total("hits"));
            assert_eq!(at(signals, &format!("{path}.misses"), t), total("misses"));
        }
        if kind == "dram" {
            let read = total("dram_read_bytes");
            assert_eq!(at(signals, &format!("{path}.read_bytes"), t), read);
            let written = total("dram_write_bytes");
            assert_eq!(at(signals, &format!("{path}.write_bytes"), t), written);
        }
        checked += 1;
    }
    checked
}

/// A window over the whole run: the pipelines' busy cycles integrate to the
/// report's pipeline use, the counters end at the report's totals, and every
/// tile is back.
#[test]
fn a_whole_run_waveform_adds_up_to_the_report() {
    let scene = scene::load_embedded_cornell().unwrap();
    let mut sets = tiny();
    sets.extend([
        "sim.trace_interval_cycles=1000",
        "sim.waveform_cycles=10000000",
    ]);
    let c = config(&sets);
    let (sim, vcd) = simulate(&scene, &c, WaveFormat::Vcd);
    let signals = read_vcd(&vcd);
    let r = &sim.report;
    let end = sim.cycles * 2000;
    for u in r.units.iter().filter(|u| u.pipeline_utilization.is_some()) {
        let changes = &signals[&format!("pmsim.chip0.{}.busy_pipelines", u.name)];
        let busy: u64 = changes
            .iter()
            .zip(changes.iter().skip(1).map(|c| c.0).chain([end]))
            .map(|((t, v), next)| match v {
                Val::Int(n) => n * (next - t) / 2000,
                v => panic!("{v:?}"),
            })
            .sum();
        let pipelines = match u.name {
            "controller" => 1,
            "ray_caster" => c.ray_caster.pipelines,
            _ => c.gatherer.engines,
        } as f64;
        let want = u.pipeline_utilization.unwrap() * sim.cycles as f64 * pipelines;
        assert!(
            (busy as f64 - want).abs() < 0.5,
            "{}: {busy} against {want}",
            u.name
        );
    }
    for cache in &r.caches {
        let last = |name: &str| {
            signals[&format!("pmsim.chip0.{}.{name}", cache.name)]
                .last()
                .unwrap()
                .1
                .clone()
        };
        assert_eq!(last("hits"), Val::Int(cache.hits));
        assert_eq!(last("misses"), Val::Int(cache.misses));
        assert_eq!(last("mshrs"), Val::Int(0));
    }
    let last = |name: &str| signals[name].last().unwrap().1.clone();
    assert_eq!(
        last("pmsim.chip0.dram.read_bytes"),
        Val::Int(r.dram.bytes_read)
    );
    assert_eq!(last("pmsim.chip0.tiles_open"), Val::Int(0));
    assert_eq!(last("pmsim.chip0.tile"), Val::X);
    // The controller's port: a tile's 16 pixels of 12 bytes go out as
    // writes of at most a line, the first and last shorter when the tile
    // does not start on a line; each request counts its own bytes.
    let line = c.memory.line_bytes as u64;
    let port = "pmsim.chip0.dram.controller";
    let mut in_flight = BTreeMap::new();
    for (name, key) in [("requests", 0), ("bytes_in_flight", 1)] {
        for (t, v) in &signals[&format!("{port}.{name}")] {
            let Val::Int(n) = v else { panic!("{v:?}") };
            in_flight.entry(*t).or_insert([None, None])[key] = Some(*n);
        }
    }
    let (mut requests, mut bytes, mut short) = (0, 0, false);
    for (t, [r, b]) in in_flight {
        requests = r.unwrap_or(requests);
        bytes = b.unwrap_or(bytes);
        assert!(
            (requests..=requests * line).contains(&bytes),
            "{bytes} bytes in {requests} requests at {t} ps"
        );
        short |= bytes % line != 0;
    }
    assert!(short, "no write shorter than a line in flight");
    assert_eq!((requests, bytes), (0, 0));
}

/// A waveform as Surfer reads it: through `wellen`'s header and body
/// readers (`wellen::simple::read`), every signal by its dotted path, its
/// changes from `start` ps (before the window's start an FST's values are
/// unknown). FST's 64-bit ASCII states are decoded as the readers above
/// do (a viewer shows them with its ASCII format).
fn read_wellen(path: &std::path::Path, start: u64) -> (wellen::Hierarchy, Signals) {
    let mut wave = wellen::simple::read(path).expect("wellen opens it");
    let vars: Vec<(String, wellen::SignalRef, wellen::VarType)> = {
        let h = wave.hierarchy();
        h.all_vars()
            .map(|v| (h[v].full_name(h), h[v].signal_ref(), h[v].var_type()))
            .collect()
    };
    let refs: Vec<wellen::SignalRef> = vars.iter().map(|v| v.1).collect();
    wave.load_signals(&refs);
    let times = wave.time_table().to_vec();
    let mut signals = Signals::new();
    for (path, signal, tpe) in &vars {
        let changes = wave.get_signal(*signal).expect("loaded");
        for (i, value) in changes.iter_changes() {
            let t = times[i as usize];
            if t < start {
                continue;
            }
            let v = match value {
                wellen::SignalValueRef::String(text) => Val::Text(text.to_string()),
                wellen::SignalValueRef::Real(r) => Val::Real(r.to_bits()),
                wellen::SignalValueRef::BitVec(bits) => {
                    let bits = bits.bit_string();
                    if bits.contains('x') {
                        Val::X
                    } else {
                        let n = u64::from_str_radix(&bits, 2).expect("binary");
                        if *tpe == wellen::VarType::Reg {
                            let chars: Vec<u8> =
                                n.to_be_bytes().into_iter().filter(|&c| c != 0).collect();
                            Val::Text(String::from_utf8(chars).expect("ASCII"))
                        } else {
                            Val::Int(n)
                        }
                    }
                }
                wellen::SignalValueRef::Event => panic!("{path}: pmsim writes no events"),
            };
            push(&mut signals, path, t, v);
        }
    }
    (wave.hierarchy().clone(), signals)
}

/// Surfer loads waveforms with the `wellen` crate: `pmsim run --waveform`'s
/// trace.fst and `--waveform vcd`'s trace.vcd of a tiny run open with it,
/// in picoseconds, with the signals and changes pmsim's own readers find,
/// and their values agree with trace.csv.
#[test]
fn surfer_reads_both_files_as_trace_csv_has_them() {
    let dir = crate::common::temp_dir("waveform-wellen");
    let ps = |cycle: u64| cycle * 2000;
    for format in ["fst", "vcd"] {
        let out = dir.join(format);
        let out_arg = out.to_str().unwrap().to_string();
        let mut args = vec!["run", "--quiet", "--waveform", format, "--out", &out_arg];
        let mut sets = tiny();
        sets.extend([
            "sim.waveform_start_cycle=3000",
            "sim.waveform_cycles=4000",
            "sim.max_trace_mib=2048",
        ]);
        for set in &sets {
            args.extend(["--set", set]);
        }
        crate::common::pmsim_ok(&args);
        let file = out.join(format!("trace.{format}"));
        let (hierarchy, signals) = read_wellen(&file, ps(3000));
        let want = if format == "fst" {
            wellen::FileFormat::Fst
        } else {
            wellen::FileFormat::Vcd
        };
        assert_eq!(hierarchy.file_format(), want);
        let timescale = hierarchy.timescale().expect("a timescale");
        assert_eq!(
            (timescale.factor, timescale.unit),
            (1, wellen::TimescaleUnit::PicoSeconds)
        );
        let bytes = std::fs::read(&file).unwrap();
        let own = if format == "fst" {
            read_fst(&bytes, ps(3000))
        } else {
            read_vcd(&bytes)
        };
        assert_eq!(signals, own, "{format}: wellen reads what pmsim wrote");
        let trace_csv = String::from_utf8(std::fs::read(out.join("trace.csv")).unwrap()).unwrap();
        let checked = check_against_trace(&signals, &trace_csv, 3000..7000, ps);
        assert!(checked > 1000, "{format}: {checked} samples");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Both kernels write the same waveform, in both formats.
#[test]
fn the_kernels_write_the_same_waveform() {
    let scene = scene::load_embedded_cornell().unwrap();
    for format in [WaveFormat::Vcd, WaveFormat::Fst] {
        let run = |kernel: &str| {
            let mut sets = crate::common::TINY.to_vec();
            let kernel = format!("sim.kernel={kernel}");
            sets.push(&kernel);
            simulate(&scene, &config(&sets), format).1
        };
        assert!(run("event") == run("reference"), "{format:?}");
    }
}

/// A waveform estimated above `sim.max_waveform_mib` is refused before the
/// run, with a window that fits.
#[test]
fn a_waveform_too_large_is_refused() {
    let c = config(&["sim.waveform_cycles=1000000000", "sim.max_waveform_mib=1"]);
    let size = pmsim::limits::SceneSize::of(&pmsim::scene::load_embedded_cornell().unwrap());
    let err = pmsim::chip::observers::waveform::check(&c, WaveFormat::Vcd, size)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("sim.waveform_cycles") && err.contains("sim.max_waveform_mib"),
        "{err}"
    );
}

/// `pmsim run --waveform` writes trace.fst (and `--waveform vcd` trace.vcd)
/// through the staging folder; another run without it removes it.
#[test]
fn run_writes_the_waveform_and_a_later_run_replaces_it() {
    let dir = crate::common::temp_dir("waveform");
    let out = dir.join("out");
    let pmsim = env!("CARGO_BIN_EXE_pmsim");
    let tiny = [
        "image.width=8",
        "image.height=8",
        "photons.global=2000",
        "final_gather.rays=8",
    ];
    let run = |extra: &[&str]| {
        let mut cmd = std::process::Command::new(pmsim);
        cmd.args(["run", "--quiet", "--out"]).arg(&out);
        for s in tiny {
            cmd.args(["--set", s]);
        }
        cmd.args(extra);
        let status = cmd.status().unwrap();
        assert!(status.success(), "{extra:?}");
    };
    run(&["--waveform"]);
    let fst = std::fs::read(out.join("trace.fst")).unwrap();
    assert!(!read_fst(&fst, 0).is_empty());
    run(&["--waveform", "vcd"]);
    assert!(!out.join("trace.fst").exists());
    let vcd = std::fs::read(out.join("trace.vcd")).unwrap();
    assert_eq!(
        read_vcd(&vcd),
        read_fst(&fst, 0),
        "the same run in both formats"
    );
    run(&[]);
    assert!(!out.join("trace.vcd").exists());
    let _ = std::fs::remove_dir_all(&dir);
}
