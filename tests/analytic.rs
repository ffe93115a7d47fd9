//! An answer known from physics: inside a closed box whose every face emits
//! `Le` and reflects diffusely with albedo `rho`, the radiance everywhere is
//! `Le / (1 - rho)` (the emitted light plus all its reflections).

use crate::common::{config, render_quiet, temp_dir, write_scene};

/// A cube [-1, 1]^3 with faces wound inwards (they emit towards the inside).
fn furnace_obj() -> String {
    let mut obj = String::from("mtllib scene.mtl\nusemtl wall\n");
    for z in [-1, 1] {
        for y in [-1, 1] {
            for x in [-1, 1] {
                obj += &format!("v {x} {y} {z}\n");
            }
        }
    }
    // Vertex (x, y, z) is 1 + (x>0) + 2 (y>0) + 4 (z>0). Each quad seen from inside is counter-clockwise.
    for f in [
        "1 2 4 3", "5 7 8 6", "1 5 6 2", "3 4 8 7", "1 3 7 5", "2 6 8 4",
    ] {
        obj += &format!("f {f}\n");
    }
    obj
}

#[test]
fn closed_furnace_radiance_is_le_over_one_minus_albedo() {
    let dir = temp_dir("furnace");
    let toml = write_scene(
        &dir,
        &furnace_obj(),
        Some("newmtl wall\nKd 0.5 0.5 0.5\nKe 1 1 1\n"),
    );
    let scene = pmsim::scene::load(&toml).unwrap();
    assert!(scene.lights.iter().all(|l| {
        let t = &scene.triangles[l.triangle as usize];
        // Every face emits inwards, towards the centre.
        t.normal.dot(-t.v0) > 0.0
    }));
    let rendered = render_quiet(&scene, &config(&["image.width=32", "image.height=32"]));
    let expected = 1.0 / (1.0 - 0.5);
    let mean: f32 = rendered.pixels.iter().map(|c| c.x).sum::<f32>() / rendered.pixels.len() as f32;
    assert!(
        (mean - expected).abs() / expected < 0.02,
        "mean radiance {mean}, expected {expected}"
    );
    // Single pixels carry Monte Carlo noise; 8x8-block means must all be close.
    let blocks = pmsim::image_error::block_luminance(32, 32, &rendered.pixels, 8);
    for (i, b) in blocks.iter().enumerate() {
        let e = (b - expected as f64).abs() / expected as f64;
        assert!(e < 0.04, "block {i}: luminance {b}, off by {e:.4}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
