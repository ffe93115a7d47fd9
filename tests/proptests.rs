//! Property tests: no input makes the OBJ, MTL or `scene.toml` loaders or
//! the configuration validator panic, each refusal is a documented error
//! (exit code 3 for scenes, 2 for configurations), what they accept is sane,
//! and every configuration the validator accepts renders a tiny scene to
//! the end in both modes, with the chip's image equal to the functional
//! one, unless the chip model refuses it up front (exit code 2): a deadlock
//! fails the test.
//!
//! The runs are deterministic: the seed is fixed unless `PROPTEST_RNG_SEED`
//! is set, and each property has its own number of cases unless
//! `PROPTEST_CASES` is set (`PROPTEST_RNG_SEED=7 PROPTEST_CASES=2000 cargo
//! test --release --test integration proptests` explores further).

use std::path::{Path, PathBuf};

use proptest::prelude::*;
use proptest::sample::select;
use proptest::test_runner::{Config as ProptestConfig, RngSeed};

use pmsim::keys::{Allowed, KEYS};
use pmsim::{Config, ConfigBuilder};

use crate::common::{render_quiet, temp_dir};

/// `cases` cases (or `PROPTEST_CASES`) from a fixed seed (or
/// `PROPTEST_RNG_SEED`), nothing written on failure (the failing input is in
/// the test's message).
pub fn cases(cases: u32) -> ProptestConfig {
    let cases = std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(cases);
    let mut c = ProptestConfig::with_cases(cases);
    if c.rng_seed == RngSeed::Random {
        c.rng_seed = RngSeed::Fixed(0x00c0_ffee);
    }
    c.failure_persistence = None;
    c
}

// ---- tokens ---------------------------------------------------------------

/// A number as a file may spell it, or something that is not one.
fn number() -> impl Strategy<Value = String> {
    prop_oneof![
        6 => (-2.0f32..2.0).prop_map(|v| v.to_string()),
        1 => any::<f32>().prop_map(|v| format!("{v:e}")),
        1 => (-1000i64..1000).prop_map(|v| v.to_string()),
        2 => select(vec![
            "nan", "inf", "-inf", "NaN", "1e39", "-1e39", "3e38", "-3e38", "1e-45", "1e-40",
            "0", "-0", "1..5", "", "x", "0x10", "+1", "1e", "\u{661}", "1,5",
        ])
        .prop_map(String::from),
    ]
}

fn numbers(max: usize) -> impl Strategy<Value = String> {
    prop::collection::vec(number(), 0..=max).prop_map(|v| v.join(" "))
}

/// Printable garbage, or any characters at all.
fn garbage() -> impl Strategy<Value = String> {
    prop_oneof!["[ -~]{0,24}", "\\PC{0,12}", any::<String>()]
}

/// A scene folder's files under a fresh scratch folder; returns scene.toml.
fn scene_folder(tag: &str, toml: &[u8], obj: &[u8], mtl: &[u8]) -> PathBuf {
    let dir = temp_dir(tag);
    std::fs::write(dir.join("scene.toml"), toml).unwrap();
    std::fs::write(dir.join("scene.obj"), obj).unwrap();
    std::fs::write(dir.join("scene.mtl"), mtl).unwrap();
    dir.join("scene.toml")
}

const CAMERA: &str = "obj = \"scene.obj\"\n[camera]\nposition = [0.5, 0.5, 2.0]\n\
                      look_at = [0.5, 0.5, 0.0]\nup = [0.0, 1.0, 0.0]\nfov_y_deg = 45.0\n";
const MTL: &str = "newmtl white\nKd 0.7 0.7 0.7\nnewmtl light\nKe 4 4 4\n\
                   newmtl glass\nillum 7\nNi 1.5\nnewmtl mirror\nillum 3\nKs 0.9 0.9 0.9\n";
/// A valid OBJ body (after `mtllib scene.mtl`): a lit square.
const VALID_OBJ: &str = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nusemtl white\nf 1 2 3\n\
                         usemtl light\nf 2 4 3\n";

/// A configuration for rendering an accepted scene in milliseconds.
fn tiny_config() -> Config {
    crate::common::config(&[
        "image.width=3",
        "image.height=2",
        "photons.global=50",
        "photons.caustic=20",
        "photons.max_emitted_factor=20",
        "final_gather.rays=2",
        "direct.shadow_rays=1",
        "tile.size=2",
    ])
}

/// A scene either refused with a scene error (exit code 3), or sane and
/// rendered to finite pixels.
fn check_scene(path: &Path) -> Result<(), TestCaseError> {
    match pmsim::scene::load(path) {
        Err(e) => {
            prop_assert_eq!(e.exit_code(), 3, "{}", e);
            prop_assert!(e.to_string().contains("scene."), "no file named: {}", e);
        }
        Ok(scene) => {
            prop_assert!(!scene.triangles.is_empty() && !scene.lights.is_empty());
            prop_assert!(scene.diagonal().is_finite());
            for t in &scene.triangles {
                prop_assert!(t.area > 0.0 && t.area.is_finite() && t.normal.is_finite());
            }
            let c = &scene.camera;
            prop_assert!(c.forward.is_finite() && c.right.is_finite() && c.up.is_finite());
            prop_assert!(c.tan_half_fov_y.is_finite() && c.tan_half_fov_y > 0.0);
            let r = render_quiet(&scene, &tiny_config());
            prop_assert!(
                r.pixels.iter().all(|p| p.is_finite()),
                "non-finite pixels: {:?}",
                r.pixels
            );
        }
    }
    Ok(())
}

// ---- OBJ ------------------------------------------------------------------

fn index() -> impl Strategy<Value = String> {
    prop_oneof![
        8 => (-8i64..=8).prop_map(|i| i.to_string()),
        1 => Just(String::new()),
        1 => select(vec!["99999999999999999999", "-9223372036854775808", "a", "1.5", "+2"])
            .prop_map(String::from),
    ]
}

fn face_vertex() -> impl Strategy<Value = String> {
    prop_oneof![
        6 => index(),
        1 => (index(), index()).prop_map(|(v, t)| format!("{v}/{t}")),
        1 => (index(), index()).prop_map(|(v, n)| format!("{v}//{n}")),
        1 => (index(), index(), index()).prop_map(|(v, t, n)| format!("{v}/{t}/{n}")),
        1 => (index(), index()).prop_map(|(a, b)| format!("{a}/{b}/{a}/{b}")),
    ]
}

fn obj_line() -> impl Strategy<Value = String> {
    prop_oneof![
        6 => numbers(7).prop_map(|n| format!("v {n}")),
        1 => numbers(4).prop_map(|n| format!("vn {n}")),
        1 => numbers(4).prop_map(|n| format!("vt {n}")),
        6 => prop::collection::vec(face_vertex(), 0..6).prop_map(|v| format!("f {}", v.join(" "))),
        1 => prop::collection::vec(face_vertex(), 0..4).prop_map(|v| format!("l {}", v.join(" "))),
        2 => select(vec!["white", "light", "glass", "mirror", "chrome", "", "light x"])
            .prop_map(|m| format!("usemtl {m}")),
        1 => select(vec!["scene.mtl", "missing.mtl", "", ".", "scene.obj"])
            .prop_map(|m| format!("mtllib {m}")),
        1 => select(vec!["o", "g", "o thing", "g  a b", "s 1", "p 1", "# comment", "", "\t"])
            .prop_map(String::from),
        1 => garbage(),
    ]
}

/// A coordinate: mostly an ordinary number, sometimes a huge or tiny one,
/// sometimes anything [`number`] makes.
fn coordinate() -> impl Strategy<Value = String> {
    prop_oneof![
        80 => (-2.0f32..2.0).prop_map(|v| v.to_string()),
        1 => select(vec!["1e30", "-1e30", "1e-30", "3e38", "1e19", "0"]).prop_map(String::from),
        1 => number(),
    ]
}

/// Lines to insert at random places: none half of the time, else up to 3.
fn wild(
    line: impl Strategy<Value = String>,
) -> impl Strategy<Value = Vec<(prop::sample::Index, String)>> {
    let one = (any::<prop::sample::Index>(), line);
    prop_oneof![Just(Vec::new()), prop::collection::vec(one, 1..=3)]
}

fn insert_wild(lines: &mut Vec<String>, wild: Vec<(prop::sample::Index, String)>) {
    for (at, line) in wild {
        lines.insert(at.index(lines.len() + 1), line);
    }
}

/// A file's bytes: mostly `structured`, sometimes lines of `line` alone,
/// sometimes arbitrary bytes.
fn file_bytes(
    structured: impl Strategy<Value = Vec<u8>>,
    line: impl Strategy<Value = String>,
) -> impl Strategy<Value = Vec<u8>> {
    prop_oneof![
        8 => structured,
        1 => prop::collection::vec(line, 0..24).prop_map(|l| l.join("\n").into_bytes()),
        1 => prop::collection::vec(any::<u8>(), 0..256),
    ]
}

/// Mostly valid OBJ text: vertices, normals and faces of known materials,
/// with a few lines of [`obj_line`] among them; or arbitrary bytes.
fn obj_text() -> impl Strategy<Value = Vec<u8>> {
    let vertex =
        (coordinate(), coordinate(), coordinate()).prop_map(|(x, y, z)| format!("v {x} {y} {z}"));
    let normal =
        (coordinate(), coordinate(), coordinate()).prop_map(|(x, y, z)| format!("vn {x} {y} {z}"));
    let face = |with_normals: bool| {
        (
            select(vec!["light", "white", "glass", "mirror"]),
            prop::collection::vec(1usize..=8, 3..=5),
        )
            .prop_map(move |(material, corners)| {
                let corners: Vec<String> = corners
                    .iter()
                    .map(|&c| {
                        if with_normals {
                            format!("{c}//1")
                        } else {
                            c.to_string()
                        }
                    })
                    .collect();
                format!("usemtl {material}\nf {}", corners.join(" "))
            })
    };
    // All faces give normals or none (a mix is refused, and tested above).
    let faces = any::<bool>().prop_flat_map(move |n| prop::collection::vec(face(n), 1..=6));
    let lines = (
        prop::collection::vec(vertex, 8..=12),
        prop::collection::vec(normal, 1..=2),
        faces,
        wild(obj_line()),
        any::<bool>(),
    )
        .prop_map(|(vertices, normals, faces, wild, crlf)| {
            let mut lines = vec!["mtllib scene.mtl".to_string()];
            lines.extend(vertices);
            lines.extend(normals);
            lines.push("usemtl light\nf 1 2 3".into());
            lines.extend(faces);
            insert_wild(&mut lines, wild);
            let end = if crlf { "\r\n" } else { "\n" };
            (lines.join(end) + end).into_bytes()
        });
    file_bytes(lines, obj_line())
}

proptest! {
    #![proptest_config(cases(256))]

    #[test]
    fn the_obj_loader_refuses_or_accepts_sanely(obj in obj_text()) {
        let path = scene_folder("prop-obj", CAMERA.as_bytes(), &obj, MTL.as_bytes());
        check_scene(&path)?;
    }
}

// ---- MTL ------------------------------------------------------------------

fn mtl_line() -> impl Strategy<Value = String> {
    let names = vec!["white", "light", "glass", "shiny", "", "light  2"];
    prop_oneof![
        3 => select(names).prop_map(|n| format!("newmtl {n}")),
        4 => (select(vec!["Kd", "Ks", "Ke", "Ka"]), numbers(4)).prop_map(|(k, n)| format!("{k} {n}")),
        2 => (select(vec!["Ni", "Ns", "d", "Tr"]), numbers(2)).prop_map(|(k, n)| format!("{k} {n}")),
        2 => select(vec!["0", "1", "2", "3", "7", "10", "11", "255", "256", "2.5", "-1", "", "x"])
            .prop_map(|i| format!("illum {i}")),
        1 => (select(vec!["map_Kd", "map_Ks", "map_Bump", "bump", "map_d"]), select(vec!["", "t.png"]))
            .prop_map(|(k, f)| format!("{k} {f}")),
        1 => garbage(),
    ]
}

/// A material property: mostly in range.
fn mtl_value() -> impl Strategy<Value = String> {
    prop_oneof![40 => (0.0f32..0.5).prop_map(|v| v.to_string()), 1 => number()]
}

/// Mostly valid MTL text: materials of each kind with random values, a few
/// lines of [`mtl_line`] among them; or arbitrary bytes.
fn mtl_text() -> impl Strategy<Value = Vec<u8>> {
    fn rgb() -> impl Strategy<Value = String> {
        (mtl_value(), mtl_value(), mtl_value()).prop_map(|(r, g, b)| format!("{r} {g} {b}"))
    }
    let material = |name: &'static str| {
        (
            Just(name),
            select(vec!["", "illum 2", "illum 3", "illum 7"]),
            rgb(),
            rgb(),
            mtl_value(),
            (0.0f32..300.0).prop_map(|v| v.to_string()),
        )
            .prop_map(|(name, illum, kd, ks, ni, ns)| {
                format!("newmtl {name}\n{illum}\nKd {kd}\nKs {ks}\nNi {ni}\nNs {ns}")
            })
    };
    let materials = ["white", "glass", "shiny", "mirror"].map(material);
    let lines = (rgb(), materials, wild(mtl_line())).prop_map(|(ke, materials, wild)| {
        let mut lines = vec!["newmtl light".to_string(), format!("Ke {ke}")];
        lines.extend(materials);
        insert_wild(&mut lines, wild);
        (lines.join("\n") + "\n").into_bytes()
    });
    file_bytes(lines, mtl_line())
}

proptest! {
    #![proptest_config(cases(256))]

    #[test]
    fn the_mtl_loader_refuses_or_accepts_sanely(
        mtl in mtl_text(),
        other in select(vec!["white", "glass", "shiny", "light"]),
    ) {
        let obj = format!(
            "mtllib scene.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nusemtl light\nf 1 2 3\n\
             usemtl {other}\nf 2 4 3\n"
        );
        let path = scene_folder("prop-mtl", CAMERA.as_bytes(), obj.as_bytes(), &mtl);
        check_scene(&path)?;
        if let Ok(scene) = pmsim::scene::load(&path) {
            for m in &scene.materials {
                use pmsim::material::Bsdf;
                prop_assert!(m.emission.is_finite() && m.emission.min_element() >= 0.0);
                match m.bsdf {
                    Bsdf::Diffuse { kd } => prop_assert!(kd.max_element() <= 1.0),
                    Bsdf::Glass { ior } => prop_assert!(ior > 0.0 && ior.is_finite()),
                    Bsdf::Mirror { ks } => prop_assert!(ks.max_element() <= 1.0),
                    Bsdf::Glossy { kd, ks, exponent } => {
                        prop_assert!((kd + ks).max_element() <= 1.0 + 1e-6);
                        prop_assert!(exponent.is_finite() && exponent >= 0.0);
                    }
                }
            }
        }
    }
}

// ---- scene.toml -----------------------------------------------------------

/// A TOML value of any type, often a number.
fn toml_value() -> impl Strategy<Value = String> {
    let float = prop_oneof![
        4 => (-3.0f64..3.0).prop_map(|v| format!("{v:?}")),
        1 => select(vec!["nan", "inf", "-inf", "1e39", "-1e39", "0.0", "180.0", "179.99", "1e-50"])
            .prop_map(String::from),
    ];
    prop_oneof![
        4 => float,
        2 => (-200i64..200).prop_map(|v| v.to_string()),
        1 => select(vec!["9223372036854775807", "-9223372036854775808", "16384", "16385", "0"])
            .prop_map(String::from),
        1 => select(vec!["true", "\"scene.obj\"", "\"\"", "\"wide\"", "[]", "{}", "{ a = 1 }"])
            .prop_map(String::from),
    ]
}

fn vector() -> impl Strategy<Value = String> {
    let float = || (-3.0f64..3.0).prop_map(|v| format!("{v:?}"));
    prop_oneof![
        8 => (float(), float(), float()).prop_map(|(a, b, c)| format!("[{a}, {b}, {c}]")),
        2 => (toml_value(), toml_value(), toml_value()).prop_map(|(a, b, c)| format!("[{a}, {b}, {c}]")),
        2 => (-1i32..2, -1i32..2, -1i32..2).prop_map(|(a, b, c)| format!("[{a}.0, {b}.0, {c}.0]")),
        1 => prop::collection::vec(toml_value(), 0..5).prop_map(|v| format!("[{}]", v.join(", "))),
        1 => toml_value(),
    ]
}

/// A `key = value` line, left out one time in twenty.
fn field(key: &'static str, value: impl Strategy<Value = String>) -> impl Strategy<Value = String> {
    prop::option::weighted(0.95, value)
        .prop_map(move |v| v.map(|v| format!("{key} = {v}\n")).unwrap_or_default())
}

fn scene_toml_text() -> impl Strategy<Value = Vec<u8>> {
    let obj = prop_oneof![
        8 => Just("\"scene.obj\"".to_string()),
        1 => select(vec!["\"nothere.obj\"", "\".\"", "\"scene.mtl\"", "3", "\"\""]).prop_map(String::from),
    ];
    let fov = prop_oneof![
        8 => (1.0f64..170.0).prop_map(|v| format!("{v:?}")),
        1 => toml_value(),
    ];
    let side = || prop_oneof![8 => (1u32..64).prop_map(|v| v.to_string()), 1 => toml_value()];
    let image = prop::option::of((field("width", side()), field("height", side()))).prop_map(|i| {
        i.map(|(w, h)| format!("[image]\n{w}{h}"))
            .unwrap_or_default()
    });
    let structured = (
        field("obj", obj),
        field("position", vector()),
        field("look_at", vector()),
        field("up", vector()),
        field("fov_y_deg", fov),
        image,
        prop::option::weighted(0.1, garbage()),
    )
        .prop_map(|(obj, position, look_at, up, fov, image, extra)| {
            format!(
                "{obj}[camera]\n{position}{look_at}{up}{fov}{}{image}",
                extra.map(|g| format!("{g}\n")).unwrap_or_default()
            )
            .into_bytes()
        });
    file_bytes(structured, garbage())
}

proptest! {
    #![proptest_config(cases(256))]

    #[test]
    fn the_scene_toml_loader_refuses_or_accepts_sanely(toml in scene_toml_text()) {
        let obj = format!("mtllib scene.mtl\n{VALID_OBJ}");
        let path = scene_folder("prop-toml", &toml, obj.as_bytes(), MTL.as_bytes());
        match pmsim::scene::load(&path) {
            Err(e) => prop_assert_eq!(e.exit_code(), 3, "{}", e),
            Ok(scene) => {
                if let Some((w, h)) = scene.image {
                    prop_assert!((1..=16_384).contains(&w) && (1..=16_384).contains(&h));
                }
                // Render only the camera's scenes; the image size is the tiny one.
                check_scene(&path)?;
            }
        }
    }
}

// ---- the configuration validator ------------------------------------------

/// A value for a key of this kind: mostly in its range and at its bounds,
/// sometimes just outside, sometimes of another type.
fn value_for(allowed: Allowed) -> BoxedStrategy<String> {
    let wrong = select(vec![
        "true",
        "\"x\"",
        "1.5",
        "-1",
        "nan",
        "inf",
        "[1, 2]",
        "{ a = 1 }",
        "",
        "=",
        "1e400",
        "99999999999999999999",
    ])
    .prop_map(String::from);
    let right: BoxedStrategy<String> = match allowed {
        Allowed::Int(min, max) | Allowed::PowerOfTwo(min, max) => {
            let edges = vec![min, max, min.saturating_sub(1), max.saturating_add(1), min + (max - min) / 2];
            let lo = min.max(-1 << 20);
            let hi = max.min(lo + 4096);
            prop_oneof![
                2 => select(edges).prop_map(|v| v.to_string()),
                3 => (lo..=hi).prop_map(|v| v.to_string()),
            ]
            .boxed()
        }
        Allowed::IntAtLeast(min) => prop_oneof![
            1 => select(vec![min, min - 1, i64::MAX, 1 << 40]).prop_map(|v| v.to_string()),
            3 => (min..min + 100_000).prop_map(|v| v.to_string()),
        ]
        .boxed(),
        Allowed::Float(min, max) => prop_oneof![
            1 => select(vec![min, max, min - 1.0, max * 2.0, f64::NAN]).prop_map(|v| format!("{v:?}")),
            3 => (min..=max).prop_map(|v| format!("{v:?}")),
        ]
        .boxed(),
        Allowed::FloatAbove(min) | Allowed::FloatAtLeast(min) => prop_oneof![
            1 => select(vec![min, min - 1.0, f64::INFINITY, f64::MAX]).prop_map(|v| format!("{v:?}")),
            3 => (min..min + 10.0).prop_map(|v| format!("{v:?}")),
        ]
        .boxed(),
        Allowed::Bool => select(vec!["true", "false"]).prop_map(String::from).boxed(),
        Allowed::OneOf(values) => prop_oneof![
            3 => select(values.to_vec()).prop_map(String::from),
            1 => Just("no-such-value".to_string()),
        ]
        .boxed(),
    };
    prop_oneof![6 => right, 1 => wrong, 1 => garbage()].boxed()
}

/// A key of the registry (sometimes misspelt or invented) with a value.
fn assignment() -> impl Strategy<Value = (String, String)> {
    let known = select(KEYS.to_vec())
        .prop_flat_map(|doc| (Just(doc.key.to_string()), value_for(doc.allowed)));
    let typo = (
        select(KEYS.to_vec()),
        any::<prop::sample::Index>(),
        any::<char>(),
    )
        .prop_map(|(doc, i, c)| {
            let mut key: Vec<char> = doc.key.chars().collect();
            let at = i.index(key.len());
            key[at] = c;
            (key.into_iter().collect(), "1".to_string())
        });
    prop_oneof![10 => known, 1 => typo, 1 => ("[a-z_.]{0,16}", garbage())]
}

/// A configuration error names a key (or the file and line), exit code 2.
fn check_config_error(e: &pmsim::Error) -> Result<(), TestCaseError> {
    prop_assert_eq!(e.exit_code(), 2, "{}", e);
    prop_assert!(
        e.to_string().contains("configuration key `") || e.to_string().contains(".toml"),
        "{}",
        e
    );
    Ok(())
}

/// Build, validate and check for a timing run; what is accepted round-trips.
fn check_builder(b: ConfigBuilder) -> Result<(), TestCaseError> {
    match b.build() {
        Err(e) => check_config_error(&e)?,
        Ok(config) => {
            let back: Config = toml::from_str(&config.to_toml()).expect("config.toml reads back");
            prop_assert_eq!(
                &back,
                &config,
                "config.toml does not reproduce the configuration"
            );
            if let Err(e) = pmsim::chip::check_config(
                &config,
                pmsim::limits::SceneSize::of(&pmsim::scene::load_embedded_cornell().unwrap()),
            ) {
                check_config_error(&e)?;
            }
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(cases(512))]

    #[test]
    fn random_sets_are_refused_with_a_key_or_accepted(
        sets in prop::collection::vec(assignment(), 0..8),
    ) {
        let mut b = ConfigBuilder::new();
        for (key, value) in &sets {
            if let Err(e) = b.set(&format!("{key}={value}")) {
                check_config_error(&e)?;
            }
        }
        check_builder(b)?;
    }
}

/// TOML text over the registry's tables and keys, or anything at all.
fn config_toml_text() -> impl Strategy<Value = String> {
    let line = prop_oneof![
        6 => assignment().prop_map(|(key, value)| {
            // As a table and a leaf, or dotted at the top.
            match key.rsplit_once('.') {
                Some((table, leaf)) if leaf.len() % 2 == 0 => format!("[{table}]\n{leaf} = {value}"),
                _ => format!("{key} = {value}"),
            }
        }),
        1 => select(vec!["[memory]", "[[memory]]", "[nosuch]", "[memory.deep]", "# comment", ""]).prop_map(String::from),
        1 => garbage(),
    ];
    prop_oneof![
        8 => prop::collection::vec(line, 0..10).prop_map(|l| l.join("\n")),
        1 => garbage(),
    ]
}

proptest! {
    #![proptest_config(cases(256))]

    #[test]
    fn random_config_files_are_refused_with_a_key_or_accepted(text in config_toml_text()) {
        let mut b = ConfigBuilder::new();
        match b.merge_toml(&text, "random.toml") {
            Err(e) => check_config_error(&e)?,
            Ok(()) => check_builder(b)?,
        }
        let dir = temp_dir("prop-config");
        let path = dir.join("random.toml");
        std::fs::write(&path, &text).unwrap();
        let mut b = ConfigBuilder::new();
        match b.merge_toml_file(&path) {
            Err(e) => {
                check_config_error(&e)?;
                prop_assert!(e.to_string().contains("random.toml"), "{}", e);
            }
            Ok(()) => check_builder(b)?,
        }
    }
}

// ---- accepted configurations run ------------------------------------------

/// Settings of a tiny run, applied before the drawn ones.
const TINY: &[&str] = &[
    "image.width=4",
    "image.height=4",
    "photons.global=200",
    "photons.caustic=100",
    "final_gather.rays=4",
    "direct.shadow_rays=2",
    "gather.k=8",
    "gather.importance_k=16",
    "gather.caustic_k=8",
];

/// `key=value` over every kind of key, in ranges that keep a run of at most
/// 6x6 pixels short:
/// latencies up to 64 cycles, DRAM latency up to 500 ns and at least
/// 1 GB/s at up to 2 GHz (so that a miss costs at most a few thousand
/// cycles), the deadlock window at most its default, at most 8 final-gather
/// rays and 500 photons. Wider ranges are safe but slow: a 0.001 GB/s DRAM
/// makes even a 4x4 frame billions of cycles long.
fn run_assignment() -> impl Strategy<Value = String> {
    let int =
        |key: &'static str, lo: i64, hi: i64| (lo..=hi).prop_map(move |v| format!("{key}={v}"));
    let float =
        |key: &'static str, lo: f64, hi: f64| (lo..=hi).prop_map(move |v| format!("{key}={v:?}"));
    let flag = |key: &'static str| any::<bool>().prop_map(move |v| format!("{key}={v}"));
    prop_oneof![
        int("image.width", 1, 6),
        int("image.height", 1, 6),
        int("tile.size", 1, 8),
        int("eye.samples_per_pixel", 1, 3),
        int("eye.max_specular_depth", 0, 4),
        int("direct.shadow_rays", 1, 4),
        int("photons.global", 1, 500),
        int("photons.caustic", 0, 200),
        int("photons.max_bounces", 1, 8),
        int("photons.max_emitted_factor", 1, 50),
        int("gather.k", 1, 16),
        int("gather.importance_k", 1, 32),
        int("gather.caustic_k", 1, 16),
        float("gather.max_radius_rel", 0.001, 1.0),
        float("gather.cone_filter_k", 1.0, 3.0),
        int("final_gather.rays", 1, 8),
        flag("irradiance_cache.enabled"),
        float("irradiance_cache.tolerance", 0.01, 2.0),
        float("irradiance_cache.min_radius_rel", 0.001, 0.3),
        float("irradiance_cache.max_radius_rel", 0.001, 0.5),
        int("importance.table_theta", 1, 8),
        int("importance.table_phi", 1, 8),
        float("importance.floor", 0.01, 2.0),
        float("importance.brdf_fraction", 0.0, 1.0),
        select(vec!["brdf", "photon", "cis-mixture", "cis-product"])
            .prop_map(|s| format!("sampling={s}")),
        int("reorder.direction_bins", 1, 32),
        int("reorder.hash_queues", 1, 16),
        int("reorder.queue_depth", 1, 16),
        float("reorder.hash_cell_rel", 0.001, 0.5),
        int("chips", 1, 3),
        float("chip.clock_ghz", 0.1, 2.0),
        int("controller.tiles_in_flight", 1, 4),
        int("controller.tile_memory_kib", 1, 2048),
        int("controller.decide_cycles_per_comparison", 0, 16),
        int("controller.pdf_cycles_per_cell", 0, 16),
        int("controller.ray_cycles", 0, 16),
        int("controller.cdf_cycles_per_step", 0, 16),
        int("controller.resolve_cycles_per_point", 0, 64),
        int("controller.resolve_cycles_per_term", 0, 16),
        int("ray_caster.pipelines", 1, 8),
        int("ray_caster.rays_per_pipeline", 1, 16),
        int("ray_caster.node_cycles", 0, 16),
        int("ray_caster.triangle_cycles", 1, 16),
        int("ray_caster.shade_cycles", 0, 16),
        int("gatherer.engines", 1, 8),
        int("gatherer.gathers_per_engine", 1, 16),
        int("gatherer.node_cycles", 1, 16),
        int("gatherer.photon_cycles", 1, 16),
        int("gatherer.setup_cycles", 0, 16),
        select(vec!["round-robin", "priority"]).prop_map(|s| format!("gatherer.arbitration={s}")),
        int("memory.ray_cache_kib", 1, 256),
        int("memory.photon_cache_kib", 1, 256),
        select(vec![16, 32, 48, 64, 128, 1024, 4096])
            .prop_map(|v| format!("memory.line_bytes={v}")),
        int("memory.ways", 1, 16),
        int("memory.hit_cycles", 1, 16),
        int("memory.mshrs", 1, 32),
        int("memory.cache_ports", 1, 8),
        float("memory.dram_gbps", 1.0, 200.0),
        float("memory.dram_latency_ns", 0.0, 500.0),
        int("memory.dram_queue", 1, 64),
        select(vec!["round-robin", "priority"]).prop_map(|s| format!("memory.arbitration={s}")),
        int("memory.l2_kib", 0, 512),
        int("memory.l2_hit_cycles", 1, 32),
        int("fifos.depth", 1, 32),
        int("fifos.tile_queue", 1, 4),
        int("fifos.link_bytes_per_cycle", 0, 64),
        int("sim.trace_interval_cycles", 1, 100_000),
        int("sim.max_trace_mib", 1, 4),
        int("sim.perfetto_start_cycle", 0, 5_000),
        int("sim.perfetto_cycles", 1, 10_000),
        int("sim.perfetto_max_events", 1, 10_000),
        int("sim.perfetto_sample_cycles", 1, 1_000),
        int("sim.perfetto_flow_x", 0, 8),
        int("sim.perfetto_flow_y", 0, 8),
        int("sim.deadlock_cycles", 1, 100_000),
        flag("sim.skip_idle_cycles"),
    ]
}

proptest! {
    // Each case runs in a child process that is stopped after 60 s, so a
    // hang fails the test instead of stalling it.
    #![proptest_config(ProptestConfig { timeout: 60_000, ..cases(64) })]

    #[test]
    fn accepted_configurations_run_to_the_end_with_the_functional_image_or_are_refused(
        sets in prop::collection::vec(run_assignment(), 0..12),
        caustics in any::<bool>(),
        timeline in any::<bool>(),
    ) {
        let mut b = ConfigBuilder::new();
        for s in TINY.iter().copied().map(String::from).chain(sets) {
            b.set(&s).expect("the drawn keys exist and have the right type");
        }
        let config = match b.build() {
            Ok(c) => c,
            Err(e) => return check_config_error(&e),
        };
        let scene = if caustics {
            crate::common::committed_scene("caustics")
        } else {
            pmsim::scene::load_embedded_cornell().unwrap()
        };
        let maps = pmsim::photon::trace_photon_maps(&scene, &config.photons, config.seed);
        let functional =
            pmsim::render::frame::render_with_maps(&scene, &maps, &config, &|_, _| {});
        prop_assert_eq!(
            functional.pixels.len(),
            (config.image.width * config.image.height) as usize
        );
        prop_assert!(functional.pixels.iter().all(|p| p.is_finite()));
        let (mut trace, mut perfetto) = (std::io::sink(), std::io::sink());
        let perfetto = timeline.then_some(&mut perfetto as &mut dyn std::io::Write);
        match pmsim::chip::simulate_to(&scene, &maps, &config, &|_, _| {}, &mut trace, perfetto) {
            Ok(sim) => prop_assert!(
                sim.pixels == functional.pixels,
                "the chip's image differs from the functional image"
            ),
            // A refused configuration (exit code 2) is the only error a run
            // that writes nothing may end with. A deadlock (5) fails the
            // case: docs/architecture.md ("Why the chip cannot deadlock")
            // argues that no accepted configuration can deadlock, and this
            // test is what holds it to that.
            Err(e) => prop_assert_eq!(e.exit_code(), 2, "{}", e),
        }
    }
}
