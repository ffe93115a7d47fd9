//! Hostile inputs the corpus cannot express (issue 18): named pipes, output
//! paths that are folders, stale files of an earlier run, signals during
//! loading and planning, load times of scenes that were once quadratic,
//! a NaN image, and the OBJ and MTL loaders on arbitrary bytes.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use proptest::prelude::*;

use crate::common::{
    FOUR_PIXELS, pmsim, pmsim_command, pmsim_with_fault, set_args, stderr, temp_dir, write_scene,
};

const MTL: &str = "newmtl white\nKd 0.5 0.5 0.5\nnewmtl light\nKe 1 1 1\n";

fn mkfifo(path: &Path) {
    let c = std::ffi::CString::new(path.to_str().unwrap()).unwrap();
    // SAFETY: mkfifo(3) with a valid path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
}

fn run_args<'a>(out: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut args = vec!["run", "--quiet", "--out", out];
    args.extend(set_args(FOUR_PIXELS));
    args.extend(extra);
    args
}

#[test]
fn a_named_pipe_as_an_input_is_refused_at_once() {
    let dir = temp_dir("hostile-fifo");
    let toml = write_scene(&dir, "", Some(MTL));
    std::fs::remove_file(dir.join("scene.obj")).unwrap();
    mkfifo(&dir.join("scene.obj"));
    let out = dir.join("out");
    let started = Instant::now();
    let o = pmsim(&run_args(
        out.to_str().unwrap(),
        &["--scene", toml.to_str().unwrap()],
    ));
    assert!(started.elapsed() < Duration::from_secs(10));
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("is a named pipe, not a regular file"),
        "{}",
        stderr(&o)
    );
    // --config too.
    let config = dir.join("c.toml");
    mkfifo(&config);
    let o = pmsim(&["run", "--config", config.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("is a named pipe"), "{}", stderr(&o));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn an_output_that_is_not_a_regular_file_is_refused_before_the_run() {
    let dir = temp_dir("hostile-out-folder");
    let out = dir.join("out");
    std::fs::create_dir_all(out.join("report.json")).unwrap();
    let o = pmsim(&run_args(out.to_str().unwrap(), &["--mode", "functional"]));
    assert_eq!(o.status.code(), Some(4), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("report.json: exists and is a folder"),
        "{}",
        stderr(&o)
    );
    let left: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .flatten()
        .map(|e| e.file_name())
        .collect();
    assert_eq!(left, ["report.json"]);
    assert!(!pmsim::run::folder::staging_dir(&out).exists());
    // A named pipe as --diff-image is not replaced.
    let pipe = dir.join("diff.exr");
    mkfifo(&pipe);
    let reference = crate::common::repo().join("scenes/cornell/reference_64.exr");
    let r = reference.to_str().unwrap();
    let o = pmsim(&["compare", r, r, "--diff-image", pipe.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(4), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("exists and is a named pipe"),
        "{}",
        stderr(&o)
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_stopped_run_replaces_an_earlier_runs_files_whole() {
    let dir = temp_dir("hostile-stale");
    let out = dir.join("out");
    let o_str = out.to_str().unwrap();
    let o = pmsim(&run_args(o_str, &["--perfetto"]));
    assert!(o.status.success(), "{}", stderr(&o));
    for f in [
        "image.exr",
        "trace.perfetto.json",
        "report.md",
        "plots/unit_states.svg",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    std::fs::write(out.join("plots/mine.txt"), "a user's file").unwrap();
    let o = pmsim(&run_args(o_str, &["--max-cycles", "1"]));
    assert_eq!(o.status.code(), Some(7), "{}", stderr(&o));
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["complete"], false);
    for f in [
        "image.exr",
        "image.png",
        "trace.perfetto.json",
        "report.md",
        "plots/unit_states.svg",
    ] {
        assert!(
            !out.join(f).exists(),
            "{f} of the earlier run is still there"
        );
    }
    assert!(out.join("trace.csv").is_file() && out.join("plots/mine.txt").is_file());
    assert!(!pmsim::run::folder::staging_dir(&out).exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_non_finite_pixel_fails_the_run_in_every_mode() {
    let dir = temp_dir("hostile-nan");
    for mode in ["timing", "functional", "memory"] {
        let out = dir.join(mode);
        let o = pmsim_with_fault(
            &run_args(out.to_str().unwrap(), &["--mode", mode]),
            "nan-pixel",
        );
        assert_eq!(o.status.code(), Some(8), "{mode}: {}", stderr(&o));
        assert!(
            stderr(&o).contains(
                "image_finite: 1 of 16 pixels are not finite (NaN or infinite), at (x, y) (1, 0)"
            ),
            "{mode}: {}",
            stderr(&o)
        );
        let report: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
        assert_eq!(report["complete"], false, "{mode}");
        assert!(!out.join("image.exr").exists(), "{mode}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// SIGTERM `args` once `ready` holds, and return the exit code, stderr and
/// how long the exit took after the signal.
fn terminate(args: &[&str], ready: impl Fn() -> bool) -> (Option<i32>, String, Duration) {
    let child = pmsim_command(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let started = Instant::now();
    while !ready() {
        assert!(started.elapsed() < Duration::from_secs(60));
        std::thread::sleep(Duration::from_millis(5));
    }
    // SAFETY: kill(2) of our own child.
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
    let signalled = Instant::now();
    let o = child.wait_with_output().unwrap();
    (o.status.code(), stderr(&o), signalled.elapsed())
}

#[test]
fn sigterm_ends_loading_and_planning_within_a_second() {
    let dir = temp_dir("hostile-sigterm");
    // A fan of 400k triangles: parsing and building its BVH take seconds.
    let obj = crate::corpus::fan(400_000).replace("s.mtl", "scene.mtl");
    let toml = write_scene(&dir, &obj, Some(MTL));
    let out = dir.join("out");
    let args = run_args(out.to_str().unwrap(), &["--scene", toml.to_str().unwrap()]);
    let spawned = Instant::now();
    let (code, err, took) = terminate(&args, || spawned.elapsed() > Duration::from_millis(300));
    assert_eq!(code, Some(130), "{err}");
    assert!(
        err.contains("interrupted: while") && err.contains("nothing written to"),
        "{err}"
    );
    assert!(took < Duration::from_secs(1), "{took:?}");
    assert!(!pmsim::run::folder::staging_dir(&out).exists());
    // A sweep of a million points, interrupted while it is planned.
    let values: Vec<String> = (1..=1000).map(|v| (16 * v).to_string()).collect();
    let grid_a = format!("memory.photon_cache_kib={}", values.join(","));
    let grid_b = format!("memory.ray_cache_kib={}", values.join(","));
    let sweep_out = dir.join("sweep");
    let spawned = Instant::now();
    let (code, err, took) = terminate(
        &[
            "sweep",
            "--out",
            sweep_out.to_str().unwrap(),
            "--set",
            "limits.max_points=1000000",
            "--grid",
            &grid_a,
            "--grid",
            &grid_b,
            "--emit-jobs",
            dir.join("jobs.txt").to_str().unwrap(),
        ],
        || spawned.elapsed() > Duration::from_millis(300),
    );
    assert_eq!(code, Some(130), "{err}");
    assert!(err.contains("interrupted: while"), "{err}");
    assert!(took < Duration::from_secs(1), "{took:?}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn scenes_that_were_quadratic_load_in_bounded_time() {
    let dir = temp_dir("hostile-load-time");
    let copies = format!(
        "mtllib s.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl light\n{}",
        "f 1 2 3\n".repeat(1_000_000)
    );
    let mtllibs = format!(
        "v 0 0 0\nv 1 0 0\nv 0 1 0\n{}usemtl light\nf 1 2 3\n",
        "mtllib s.mtl\nusemtl light\nusemtl white\n".repeat(20_000)
    );
    for (what, obj, bound) in [
        (
            "a polygon of 100k vertices",
            crate::corpus::polygon(100_000),
            10,
        ),
        ("a fan of 100k triangles", crate::corpus::fan(100_000), 10),
        ("a million copies of one triangle", copies, 15),
        ("20k mtllib lines", mtllibs, 10),
    ] {
        let toml = write_scene(&dir, &obj.replace("s.mtl", "scene.mtl"), Some(MTL));
        let started = Instant::now();
        let scene = pmsim::scene::load(&toml).unwrap_or_else(|e| panic!("{what}: {e}"));
        let took = started.elapsed();
        println!(
            "{what}: {} triangles in {took:?} ({:?})",
            scene.triangles.len(),
            scene.bvh_builder
        );
        assert!(took < Duration::from_secs(bound), "{what}: {took:?}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_committed_scenes_keep_the_ploc_bvh() {
    for name in ["cornell", "caustics", "glossy", "indirect", "large"] {
        let scene = crate::common::committed_scene(name);
        assert_eq!(scene.bvh_builder, pmsim::scene::BvhBuilder::Ploc, "{name}");
        assert_eq!(scene.dropped_triangles, Default::default(), "{name}");
    }
}

/// An OBJ and MTL loaded from arbitrary text: an error with exit code 3
/// naming a file, or a scene; never a panic.
fn load_any(obj: &[u8], mtl: &[u8]) -> Result<(), String> {
    static NEXT: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = temp_dir(&format!("hostile-fuzz-{n}"));
    write_scene(&dir, "", None);
    std::fs::write(dir.join("scene.obj"), obj).unwrap();
    std::fs::write(dir.join("scene.mtl"), mtl).unwrap();
    let started = Instant::now();
    let result = std::panic::catch_unwind(|| pmsim::scene::load(&dir.join("scene.toml")));
    let took = started.elapsed();
    std::fs::remove_dir_all(&dir).unwrap();
    match result {
        Err(_) => Err("panicked".into()),
        Ok(_) if took > Duration::from_secs(5) => Err(format!("took {took:?}")),
        Ok(Ok(_)) => Ok(()),
        Ok(Err(e)) if e.exit_code() == 3 && e.to_string().contains("scene.") => Ok(()),
        Ok(Err(e)) => Err(format!("exit code {}: {e}", e.exit_code())),
    }
}

/// Lines an OBJ or MTL is made of, some valid and some not.
fn line() -> impl Strategy<Value = String> {
    let number = prop_oneof![
        Just("0".to_string()),
        Just("1".to_string()),
        Just("-1".to_string()),
        Just("1e38".to_string()),
        Just("1e-38".to_string()),
        Just("nan".to_string()),
        Just("inf".to_string()),
        (-3.0f32..3.0).prop_map(|v| v.to_string()),
        "[0-9./-]{1,6}",
    ];
    let index = prop_oneof![(-5i32..8).prop_map(|i| i.to_string()), "[0-9/-]{1,5}"];
    prop_oneof![
        prop::collection::vec(number.clone(), 0..5).prop_map(|v| format!("v {}", v.join(" "))),
        prop::collection::vec(number.clone(), 0..4).prop_map(|v| format!("vn {}", v.join(" "))),
        prop::collection::vec(index, 0..7).prop_map(|v| format!("f {}", v.join(" "))),
        Just("mtllib scene.mtl".to_string()),
        Just("usemtl light".to_string()),
        Just("usemtl white".to_string()),
        Just("newmtl white".to_string()),
        Just("newmtl light".to_string()),
        prop::collection::vec(number.clone(), 0..4).prop_map(|v| format!("Ke {}", v.join(" "))),
        prop::collection::vec(number.clone(), 0..4).prop_map(|v| format!("Kd {}", v.join(" "))),
        number.clone().prop_map(|n| format!("Ns {n}")),
        (0u8..12).prop_map(|n| format!("illum {n}")),
        Just("\u{feff}".to_string()),
        "[ -~]{0,12}",
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn the_loaders_take_arbitrary_bytes(obj in prop::collection::vec(any::<u8>(), 0..300),
                                        mtl in prop::collection::vec(any::<u8>(), 0..200)) {
        prop_assert_eq!(load_any(&obj, &mtl), Ok(()));
    }

    #[test]
    fn the_loaders_take_arbitrary_lines(obj in prop::collection::vec(line(), 0..30),
                                        mtl in prop::collection::vec(line(), 0..12)) {
        prop_assert_eq!(load_any(obj.join("\n").as_bytes(), mtl.join("\n").as_bytes()), Ok(()));
    }

    #[test]
    fn geometry_at_any_scale_loads_or_is_refused(exponent in -40i32..40) {
        let s = 10f64.powi(exponent);
        let obj = format!(
            "mtllib scene.mtl\nv 0 0 0\nv {s:e} 0 0\nv 0 {s:e} 0\nv 0 0 {s:e}\nusemtl light\nf 1 2 3\nusemtl white\nf 1 3 4\n"
        );
        prop_assert_eq!(load_any(obj.as_bytes(), MTL.as_bytes()), Ok(()));
    }
}

/// Unmounts its tmpfs when dropped.
struct Tmpfs(std::path::PathBuf);

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

#[test]
fn a_full_disk_leaves_the_earlier_run_whole_and_exits_4() {
    // A 256 KiB tmpfs holds a 4x4 run's files but not a 256x256 run's
    // image.exr. Mounting needs root (CAP_SYS_ADMIN): elsewhere the test
    // says so and passes.
    let dir = temp_dir("hostile-full-disk");
    let disk = dir.join("disk");
    std::fs::create_dir_all(&disk).unwrap();
    let mounted = Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=256k", "tmpfs"])
        .arg(&disk)
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !mounted {
        eprintln!("skipped: cannot mount a tmpfs here (needs root)");
        return;
    }
    let _unmount = Tmpfs(disk.clone());
    let out = disk.join("out");
    let out_s = out.to_str().unwrap();
    let small = pmsim(&run_args(out_s, &["--mode", "functional"]));
    assert!(small.status.success(), "{}", stderr(&small));
    let before: Vec<(String, Vec<u8>)> = {
        let mut files: Vec<_> = std::fs::read_dir(&out)
            .unwrap()
            .map(|e| {
                let p = e.unwrap().path();
                (p.display().to_string(), std::fs::read(&p).unwrap())
            })
            .collect();
        files.sort();
        files
    };
    let mut args = run_args(out_s, &["--mode", "functional"]);
    args.extend(["--set", "image.width=256", "--set", "image.height=256"]);
    let full = pmsim(&args);
    assert_eq!(full.status.code(), Some(4), "{}", stderr(&full));
    assert!(
        stderr(&full).contains("No space left on device"),
        "{}",
        stderr(&full)
    );
    let mut after: Vec<_> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| {
            let p = e.unwrap().path();
            (p.display().to_string(), std::fs::read(&p).unwrap())
        })
        .collect();
    after.sort();
    assert!(before == after, "the earlier run's files changed");
    let left: Vec<_> = std::fs::read_dir(&disk)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(
        left,
        vec![std::ffi::OsString::from("out")],
        "staging left behind"
    );
}

/// A library caller of the chip model ([`pmsim::chip::simulate_with`], as
/// the tests, the bench and any other program call it) is refused as
/// `pmsim run` is, with the same message, before the first cycle: a
/// deadlock window a slow L2 outlasts, a trace over its limit, a waveform
/// over its limit.
#[test]
fn a_library_caller_is_refused_as_pmsim_run_is() {
    let cases: [(&[&str], Option<&str>, &str); 3] = [
        (
            &[
                "memory.l2_kib=64",
                "memory.l2_hit_cycles=65536",
                "sim.deadlock_cycles=60000",
            ],
            None,
            "sim.deadlock_cycles",
        ),
        (
            // Issue 18's seventh: the old estimate ignored these costs.
            &[
                "sim.max_trace_mib=1",
                "sim.trace_interval_cycles=30",
                "gatherer.photon_cycles=65536",
                "gatherer.node_cycles=65536",
                "ray_caster.node_cycles=65536",
                "ray_caster.triangle_cycles=65536",
            ],
            None,
            "sim.trace_interval_cycles",
        ),
        (
            &["sim.waveform_cycles=1000000000", "sim.max_waveform_mib=1"],
            Some("vcd"),
            "sim.waveform_cycles",
        ),
    ];
    let scene = pmsim::scene::load_embedded_cornell().unwrap();
    let dir = temp_dir("library-caller");
    for (sets, waveform, key) in cases {
        let sets: Vec<&str> = FOUR_PIXELS.iter().chain(sets).copied().collect();
        let out = dir.join("out");
        let mut args = vec!["run", "--quiet", "--mode", "timing", "--out"];
        args.push(out.to_str().unwrap());
        if let Some(format) = waveform {
            args.extend(["--waveform", format]);
        }
        args.extend(set_args(&sets));
        let cli = pmsim(&args);
        assert_eq!(cli.status.code(), Some(2), "{}", stderr(&cli));
        let config = crate::common::config(&sets);
        let maps = pmsim::photon::trace_photon_maps(&scene, &config.photons, config.seed);
        let mut wave = std::io::Cursor::new(Vec::new());
        let wave = waveform.map(|_| pmsim::chip::observers::waveform::WaveformOut {
            format: pmsim::chip::observers::waveform::WaveFormat::Vcd,
            out: &mut wave,
        });
        let library = pmsim::chip::simulate_with(
            &scene,
            &maps,
            &config,
            &|_, _| {},
            &mut std::io::sink(),
            None,
            wave,
            pmsim::chip::Limits::default(),
        );
        let Err(e) = library else {
            panic!("{key}: the library ran what pmsim run refused");
        };
        assert_eq!(e.exit_code(), 2, "{e}");
        assert!(e.to_string().contains(&format!("`{key}`")), "{e}");
        assert_eq!(
            stderr(&cli).trim(),
            format!("pmsim: error: {e}"),
            "{key}: the CLI and the library differ"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A sweep point whose `report.json` is not a pmsim report (`[]`, `{}`)
/// is a failed point in `sweep --collect`, with the reason in its row,
/// never `ok` (issue 18's eleventh).
#[test]
fn sweep_collect_fails_a_point_whose_report_is_not_a_report() {
    let dir = temp_dir("collect-non-reports");
    let out = dir.join("sweep");
    let mut args = vec!["sweep", "--out", out.to_str().unwrap()];
    args.extend(["--grid", "memory.photon_cache_kib=16,32,48"]);
    args.extend(set_args(FOUR_PIXELS));
    let sweep = pmsim(&args);
    assert!(sweep.status.success(), "{}", stderr(&sweep));
    for (point, text) in [("16", "[]"), ("32", "{}")] {
        let report = out.join(format!("memory.photon_cache_kib={point}/report.json"));
        std::fs::write(report, text).unwrap();
    }
    let collect = pmsim(&["sweep", "--collect", out.to_str().unwrap()]);
    assert_eq!(collect.status.code(), Some(6), "{}", stderr(&collect));
    assert!(
        stderr(&collect).contains("2 of 3 runs failed"),
        "{}",
        stderr(&collect)
    );
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    let status = |point: &str| {
        csv.lines()
            .find(|l| l.starts_with(&format!("{point},")))
            .map(|l| (l.split(',').nth(1).unwrap().to_string(), l.to_string()))
            .unwrap()
    };
    for (point, why) in [
        ("16", "is not a pmsim report: it is not a JSON object"),
        ("32", "is not a pmsim report: it has no `mode`"),
    ] {
        let (s, line) = status(point);
        assert_eq!(s, "failed", "{line}");
        assert!(line.contains(why), "{line}");
    }
    assert_eq!(status("48").0, "ok");
    let _ = std::fs::remove_dir_all(&dir);
}
