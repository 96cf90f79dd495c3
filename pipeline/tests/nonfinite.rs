//! NaN and infinities in texture data (issue 6, "stability where methods fail").
//!
//! A scene file cannot write them: TOML's `nan` and `inf` in a texture's colours are
//! refused at load with the field named. A float texture an embedder builds may hold any
//! f32, though (`Texture::new`), and for that the stated outcome is: a non-finite sample
//! never reaches the framebuffer. A texture access pushes its
//! sample through the stack's clamp (SPEC: NaN becomes 0, +inf 1, -inf -1), so
//!
//! * a nearest-filtered texel of `nan` shades as 0, `inf` as 1 and `-inf` as -1 (then 0 in
//!   RGBA8 and in the fragment colour's clamp to [0, 1]);
//! * a bilinear sample whose footprint touches a non-finite texel is in general
//!   non-finite itself (even a zero weight times `inf` is NaN) and clamps the same way:
//!   the bad texel spreads over its filter footprint and no further;
//! * naive and vm agree bit for bit, and every pixel is finite.

use std::path::Path;

use texshade_pipeline::{render, EngineKind, RenderOptions, Scene};

/// The texels the tests put in the 2 x 2 float texture: row 0 `nan`, `inf`; row 1
/// `-inf`, 0.5 (alpha 1).
const TEXELS: [[f32; 4]; 4] = [
    [f32::NAN, f32::NAN, f32::NAN, 1.0],
    [f32::INFINITY, f32::INFINITY, f32::INFINITY, 1.0],
    [f32::NEG_INFINITY, f32::NEG_INFINITY, f32::NEG_INFINITY, 1.0],
    [0.5, 0.5, 0.5, 1.0],
];

fn scene_text(filter: &str, shader: &str, colors: &str) -> String {
    format!(
        r#"
size = [16, 16]
background = [0.25, 0.25, 0.25, 1.0]

[camera]
kind = "orthographic"
eye = [0.0, 0.0, 2.0]
target = [0.0, 0.0, 0.0]
height = 2.0

[textures.bad]
procedural = "checker"
size = [2, 2]
cells = 2
colors = {colors}
format = "float"
filter = "{filter}"
wrap = "clamp"

[materials.probe]
source = """
shader probe
{shader}
end
"""
textures = {{ a = "bad" }}
[[materials.probe.coords]]
uv = true

[[objects]]
mesh = "quad"
material = "probe"
"#
    )
}

/// A full-screen quad showing the 2 x 2 float texture `a` holding [`TEXELS`] through
/// `shader`, filtered by `filter`.
fn scene(filter: &str, shader: &str) -> Scene {
    let text = scene_text(
        filter,
        shader,
        "[[0.1, 0.1, 0.1, 1.0], [0.5, 0.5, 0.5, 1.0]]",
    );
    let mut scene =
        Scene::parse(&text, Path::new("."), "nonfinite.toml").expect("the probe scene loads");
    let texture = std::sync::Arc::make_mut(&mut scene.materials[0].binding.textures[0]);
    assert_eq!(texture.levels.len(), 1);
    texture.levels[0].texels = TEXELS.to_vec();
    scene
}

fn pixels(scene: &Scene, engine: EngineKind) -> (Vec<[u8; 4]>, Vec<[f32; 4]>) {
    let out = render(
        scene,
        &RenderOptions {
            keep_f32: true,
            engine,
            ..RenderOptions::default()
        },
    )
    .expect("renders");
    let fb = out.framebuffer;
    (fb.rgba8, fb.rgba32f.expect("kept f32"))
}

#[test]
fn non_finite_texels_clamp_and_never_reach_the_framebuffer() {
    for filter in ["nearest", "bilinear"] {
        for shader in [
            "  texture a 0",
            "  texture a 0\n  constant1 0.5\n  modulate",
            "  texture a 0\n  texture a 0\n  add\n  shift -1",
            "  texture a 0\n  constant1 0.25\n  constant1 0.5\n  lerp",
        ] {
            let s = scene(filter, shader);
            let (naive8, naive32) = pixels(&s, EngineKind::Naive);
            let (vm8, vm32) = pixels(&s, EngineKind::Vm);
            assert!(
                naive32.iter().flatten().all(|c| c.is_finite()),
                "{filter} / {shader:?}: a non-finite pixel"
            );
            assert!(naive32.iter().flatten().all(|c| (0.0..=1.0).contains(c)));
            let bits =
                |v: &[[f32; 4]]| -> Vec<u32> { v.iter().flatten().map(|c| c.to_bits()).collect() };
            assert_eq!(bits(&naive32), bits(&vm32), "{filter} / {shader:?}");
            assert_eq!(naive8, vm8, "{filter} / {shader:?}");
        }
    }
}

#[test]
fn nearest_texels_shade_as_their_clamped_values() {
    let s = scene("nearest", "  texture a 0");
    let (rgba8, _) = pixels(&s, EngineKind::Vm);
    // Whatever texel a pixel shows, each channel is one of the clamped texel values:
    // nan -> 0, inf -> 1 (255), -inf -> -1 (0 in the colour), 0.5 -> 128.
    let mut seen = std::collections::BTreeSet::new();
    for p in &rgba8 {
        for &c in &p[..3] {
            assert!(matches!(c, 0 | 128 | 255), "channel {c}");
            seen.insert(c);
        }
    }
    assert!(
        seen.contains(&255) && seen.contains(&0) && seen.contains(&128),
        "{seen:?}"
    );
}

#[test]
fn a_scene_file_cannot_write_non_finite_texels() {
    let text = scene_text(
        "nearest",
        "  texture a 0",
        "[[nan, inf, -inf, 1.0], [0.5, 0.5, 0.5, 1.0]]",
    );
    let err = Scene::parse(&text, Path::new("."), "nonfinite.toml").unwrap_err();
    assert!(
        err.to_string().contains("textures.bad.colors[0]") && err.to_string().contains("finite"),
        "{err}"
    );
}
