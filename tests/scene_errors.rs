//! Malformed scenes give errors that name the file and line, never a panic.

use crate::common::{temp_dir, write_scene};

const MTL: &str = "newmtl white\nKd 0.5 0.5 0.5\nnewmtl light\nKe 1 1 1\n";
const TRIANGLES: &str = "v 0 0 -1\nv 1 0 -1\nv 0 1 -1\n";

fn load_error(tag: &str, obj: &str, mtl: Option<&str>) -> String {
    let dir = temp_dir(tag);
    let toml = write_scene(&dir, obj, mtl);
    let err = match pmsim::scene::load(&toml) {
        Ok(_) => panic!("{tag}: expected an error"),
        Err(e) => e,
    };
    assert_eq!(err.exit_code(), 3);
    std::fs::remove_dir_all(&dir).unwrap();
    err.to_string()
}

/// Load a scene that must load.
fn load_ok(tag: &str, obj: &str, mtl: &str) -> pmsim::scene::Scene {
    let dir = temp_dir(tag);
    let toml = write_scene(&dir, obj, Some(mtl));
    let scene = pmsim::scene::load(&toml).unwrap_or_else(|e| panic!("{tag}: {e}"));
    std::fs::remove_dir_all(&dir).unwrap();
    scene
}

fn obj(body: &str) -> String {
    format!("mtllib scene.mtl\n{TRIANGLES}{body}")
}

#[test]
fn index_out_of_range_names_the_line() {
    let e = load_error("index", &obj("usemtl light\nf 1 2 7\n"), Some(MTL));
    assert!(
        e.contains("scene.obj:6:") && e.contains("out of range"),
        "{e}"
    );
}

#[test]
fn missing_mtl_is_reported() {
    let e = load_error("missing-mtl", &obj("usemtl light\nf 1 2 3\n"), None);
    assert!(e.contains("scene.obj:1:") && e.contains("scene.mtl"), "{e}");
}

#[test]
fn unknown_material_names_the_line() {
    let e = load_error("unknown-mtl", &obj("usemtl chrome\nf 1 2 3\n"), Some(MTL));
    assert!(e.contains("scene.obj:5:") && e.contains("chrome"), "{e}");
}

#[test]
fn face_without_material_is_reported() {
    let e = load_error("no-usemtl", &obj("f 1 2 3\n"), Some(MTL));
    assert!(e.contains("scene.obj:5:") && e.contains("usemtl"), "{e}");
}

#[test]
fn non_finite_numbers_name_the_line() {
    let e = load_error("nan-v", "mtllib scene.mtl\nv 0 nan 1\n", Some(MTL));
    assert!(e.contains("scene.obj:2:") && e.contains("nan"), "{e}");
    let e = load_error(
        "inf-mtl",
        &obj("usemtl light\nf 1 2 3\n"),
        Some("newmtl light\nKe 1 inf 1\n"),
    );
    assert!(e.contains("scene.mtl:2:") && e.contains("inf"), "{e}");
    let e = load_error("bad-float", "mtllib scene.mtl\nv 0 1..5 1\n", Some(MTL));
    assert!(e.contains("scene.obj:2:"), "{e}");
}

#[test]
fn empty_scene_and_no_emitter_are_reported() {
    let e = load_error("empty", "mtllib scene.mtl\n", Some(MTL));
    assert!(e.contains("scene.obj") && e.contains("empty scene"), "{e}");
    let e = load_error("dark", &obj("usemtl white\nf 1 2 3\n"), Some(MTL));
    assert!(e.contains("no emitter"), "{e}");
}

#[test]
fn bad_materials_name_the_mtl_line() {
    let glossy = "newmtl light\nKe 1 1 1\nnewmtl shiny\nillum 2\nKd 0.6 0.6 0.6\nKs 0.6 0.6 0.6\n";
    let e = load_error("glossy", &obj("usemtl shiny\nf 1 2 3\n"), Some(glossy));
    assert!(e.contains("scene.mtl:3:") && e.contains("shiny"), "{e}");
    let glass = "newmtl light\nKe 1 1 1\nillum 7\n";
    let e = load_error("glass", &obj("usemtl light\nf 1 2 3\n"), Some(glass));
    assert!(e.contains("Ni"), "{e}");
}

#[test]
fn bad_scene_toml_is_reported() {
    let dir = temp_dir("toml");
    let toml = write_scene(&dir, &obj("usemtl light\nf 1 2 3\n"), Some(MTL));
    std::fs::write(
        &toml,
        "obj = \"scene.obj\"\n[camera]\nposition = [0.0, 0.0]\n",
    )
    .unwrap();
    let e = pmsim::scene::load(&toml).err().expect("error").to_string();
    assert!(e.contains("scene.toml:"), "{e}");
    std::fs::write(
        &toml,
        "obj = \"scene.obj\"\n[camera]\nposition = [0.0, 0.0, 0.0]\nlook_at = [0.0, 0.0, 0.0]\nup = [0.0, 1.0, 0.0]\nfov_y_deg = 60.0\n",
    )
    .unwrap();
    let e = pmsim::scene::load(&toml).err().expect("error").to_string();
    assert!(e.contains("look_at"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_minimal_valid_scene_loads() {
    let scene = load_ok(
        "valid",
        &obj("usemtl light\nf 1 2 3\nusemtl white\nf -1 -2 -3\n"),
        MTL,
    );
    assert_eq!(scene.triangles.len(), 2);
    assert_eq!(scene.lights.len(), 1);
}

#[test]
fn overflowing_geometry_is_reported() {
    let huge = "mtllib scene.mtl\nv 1e38 0 -1\nv -1e38 0 -1\nv 0 1e38 -1\nusemtl light\nf 1 2 3\n";
    let e = load_error("huge", huge, Some(MTL));
    assert!(e.contains("scene.obj") && e.contains("overflows"), "{e}");
}

#[test]
fn names_with_spaces_load_like_tobj_reads_them() {
    let scene = load_ok(
        "spaces",
        "mtllib scene.mtl\nv 0 0 -1\nv 1 0 -1\nv 0 1 -1\nusemtl warm  light\nf 1 2 3\n",
        "newmtl warm  light\nKe 1 1 1\nnewmtl unused\tname\nKd 0.5 0.5 0.5\n",
    );
    assert_eq!(scene.lights.len(), 1);
}

#[test]
fn faces_with_some_normals_missing_name_the_line() {
    let body = "vn 0 0 1\nusemtl light\nf 1//1 2 3\n";
    let e = load_error("mixed-normals", &obj(body), Some(MTL));
    assert!(e.contains("scene.obj:7:") && e.contains("normal"), "{e}");
}

#[test]
fn an_emitter_too_faint_to_count_is_no_emitter() {
    let e = load_error(
        "faint",
        &obj("usemtl light\nf 1 2 3\n"),
        Some("newmtl light\nKe 0 0 1e-45\n"),
    );
    assert!(e.contains("no emitter"), "{e}");
}

#[test]
fn an_object_mixing_smooth_and_flat_faces_names_the_line() {
    let body = "vn 0 0 1\nusemtl light\nf 1//1 2//1 3//1\nf 1 2 3\n";
    let e = load_error("mixed-faces", &obj(body), Some(MTL));
    assert!(e.contains("scene.obj:8:") && e.contains("line 7"), "{e}");
}

#[test]
fn indented_lines_and_tabs_load() {
    let scene = load_ok(
        "indented",
        "  mtllib\tscene.mtl\nv 0 0 -1\nv 1 0 -1\nv 0 1 -1\n\tusemtl\tlight\n  f 1 2 3\n",
        "  newmtl light\n\tKe 1 1 1\n",
    );
    assert_eq!(scene.lights.len(), 1);
}
