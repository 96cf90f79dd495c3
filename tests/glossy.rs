//! End-to-end tests of the environment-map scenes: Figure 7 (glossy reflection by
//! prefiltered maps) and bump-mapped environment mapping (`texgen` feedback), plus the
//! scene format's `environment` textures.

use std::path::{Path, PathBuf};

use texshade_pipeline::{render, EngineKind, RenderOptions, Scene};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A scene file with its environment maps shrunk (the engines' agreement does not depend
/// on the map resolution; a debug build prefilters 16-texel faces quickly).
fn small_maps(file: &str) -> Scene {
    let path = root().join("examples/scenes").join(file);
    let text = std::fs::read_to_string(&path).unwrap();
    let text = ["size = 128", "size = 64", "size = 48", "size = 32"]
        .iter()
        .fold(text, |t, s| t.replace(s, "size = 16"));
    Scene::parse(&text, path.parent().unwrap(), file).unwrap()
}

fn frame(scene: &Scene, engine: EngineKind) -> texshade_pipeline::framebuffer::Framebuffer {
    let opts = RenderOptions {
        size: Some((64, 64)),
        keep_f32: true,
        engine,
    };
    render(scene, &opts).expect("renders").framebuffer
}

fn bits(v: &[[f32; 4]]) -> Vec<[u32; 4]> {
    v.iter().map(|p| p.map(f32::to_bits)).collect()
}

#[test]
fn fig7_naive_and_vm_agree_pixel_for_pixel() {
    let scene = small_maps("fig7.toml");
    let naive = frame(&scene, EngineKind::Naive);
    let vm = frame(&scene, EngineKind::Vm);
    assert_eq!(naive.rgba8, vm.rgba8);
    let (a, b) = (naive.rgba32f.unwrap(), vm.rgba32f.unwrap());
    assert_eq!(bits(&a), bits(&b));
    assert!(a.iter().flatten().all(|x| x.is_finite()));
    // Four spheres: a good part of the frame is lit, and the sky (blue above) and ground
    // (more red than blue below) both show in the reflections.
    let lit = vm.rgba8.iter().filter(|p| p[..3] != [0, 0, 0]).count();
    assert!(lit > 64 * 64 / 3, "only {lit} lit pixels");
    // Row 0 is the bottom: the top-left sphere is centred near (18, 46).
    let at = |x: usize, y: usize| vm.rgba8[y * 64 + x];
    let (sky, ground) = (at(18, 54), at(18, 40));
    assert!(sky[2] > sky[0], "sky {sky:?}");
    assert!(ground[0] > ground[2], "ground {ground:?}");
}

#[test]
fn bump_env_naive_and_vm_agree_and_reflect_the_sky() {
    let scene = small_maps("bump-env.toml");
    let naive = frame(&scene, EngineKind::Naive);
    let vm = frame(&scene, EngineKind::Vm);
    assert_eq!(bits(&naive.rgba32f.unwrap()), bits(&vm.rgba32f.unwrap()));
    // The upper half of the sphere reflects the sky (bluer), the lower the ground
    // (redder); row 0 is the bottom.
    let blue_minus_red = |rows: std::ops::Range<usize>| -> f64 {
        let px: Vec<_> = rows
            .flat_map(|y| (24..40).map(move |x| y * 64 + x))
            .map(|i| vm.rgba8[i])
            .collect();
        px.iter().map(|p| p[2] as f64 - p[0] as f64).sum::<f64>() / px.len() as f64
    };
    let (upper, lower) = (blue_minus_red(36..48), blue_minus_red(12..24));
    assert!(upper > lower + 20.0, "upper {upper}, lower {lower}");
}

const DEGENERATE: &str = r#"
size = [16, 16]
[camera]
eye = [0.0, 0.0, 3.0]
target = [0.0, 0.0, 0.0]
[[lights]]
kind = "directional"
direction = [0.0, 1.0, 0.0]
color = [1.0, 1.0, 1.0, 1.0]
[textures.env]
environment = { layout = "LAYOUT", size = 4, exponent = 10.0 }
[materials.m]
source = """
shader s
  texture env 0
  texture env 1
  add
end
"""
textures = { env = "env" }
[[materials.m.coords]]
texgen = ["r.xw", "r.yw", "r.zw", "1"]
[[materials.m.coords]]
texgen = ["0", "0", "0", "0"]
[[objects]]
mesh = "triangles"
positions = [[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, 0.0]]
normals = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
tangents = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
triangles = [[0, 1, 2]]
material = "m"
"#;

/// Zero normals (the vertex stage falls back to z_V) and a zero lookup direction (the
/// sampler looks up +z) give finite pixels in every engine and layout.
#[test]
fn degenerate_normals_and_zero_directions_give_no_nan() {
    for layout in ["cube", "dual-paraboloid"] {
        let scene =
            Scene::parse(&DEGENERATE.replace("LAYOUT", layout), Path::new("."), "t").unwrap();
        for engine in [EngineKind::Naive, EngineKind::Vm] {
            let opts = RenderOptions {
                size: None,
                keep_f32: true,
                engine,
            };
            let fb = render(&scene, &opts).unwrap().framebuffer;
            let px = fb.rgba32f.unwrap();
            assert!(px.iter().flatten().all(|x| x.is_finite()));
            assert!(
                fb.rgba8.iter().any(|p| p[..3] != [0, 0, 0]),
                "{layout}: blank"
            );
        }
    }
}

#[test]
fn bad_environment_fields_are_clear_errors() {
    let base = DEGENERATE.replace("LAYOUT", "cube");
    for (from, to, needle) in [
        (
            "layout = \"cube\"",
            "layout = \"sphere\"",
            "textures.env.environment.layout: `sphere` is not one of cube, dual-paraboloid",
        ),
        ("size = 4,", "size = 0,", "textures.env.environment.size"),
        ("size = 4,", "size = 100000,", "is not a face side"),
        (
            "exponent = 10.0",
            "exponent = -1.0",
            "is not a Phong exponent",
        ),
        (
            "layout = \"cube\"",
            "layout = \"cube\", sky = \"night\"",
            "`night` is not one of day",
        ),
        (
            "layout = \"cube\"",
            "layout = \"cube\", blur = 1",
            "unknown field `blur`",
        ),
        (
            "environment = {",
            "wrap = \"repeat\"\nenvironment = {",
            "textures.env.wrap: an environment texture takes only",
        ),
    ] {
        assert!(base.contains(from), "{from}");
        let text = base.replacen(from, to, 1);
        let e = Scene::parse(&text, Path::new("."), "t").unwrap_err();
        assert!(e.to_string().contains(needle), "{to}: {e}");
    }
}

/// The reference plug-in: fig7's materials declare their exact glossy model, so every
/// covered pixel is measured, and the rendered image is close to it (small maps here; the
/// full-size numbers are in docs/glossy.md).
#[test]
fn fig7_reference_measures_every_sphere_pixel() {
    use texshade_pipeline::reference::{self, compare, Coverage, ReferenceOptions};
    let scene = small_maps("fig7.toml");
    let exact =
        reference::render(&scene, &ReferenceOptions::for_scene(&scene, Some((64, 64)))).unwrap();
    assert!(exact.unmeasured.is_empty(), "{:?}", exact.unmeasured);
    assert!(!exact.coverage.contains(&Coverage::Unmeasured));
    let fb = frame(&scene, EngineKind::Vm);
    let m = compare(&exact, &fb.rgba32f.unwrap()).unwrap();
    assert!(m.pixels > 64 * 64 / 3, "{m:?}");
    // 16-texel maps and a 48-segment tessellation: an RMSE of a few percent.
    assert!(m.rmse_all < 0.06, "{m:?}");
}

/// bump-env's exact model (crate::envmap::bump): every sphere pixel measured, finite, and a
/// tiny render within a stated bound of it (16-texel cube, 64 x 64: measured RMSE 0.022; at
/// full size 0.021, docs/glossy.md, most of it the shader's single Newton step).
#[test]
fn bump_env_reference_bounds_the_render() {
    use texshade_pipeline::reference::{self, compare, Coverage, ReferenceOptions};
    let scene = small_maps("bump-env.toml");
    let exact =
        reference::render(&scene, &ReferenceOptions::for_scene(&scene, Some((64, 64)))).unwrap();
    assert!(exact.unmeasured.is_empty(), "{:?}", exact.unmeasured);
    assert!(!exact.coverage.contains(&Coverage::Unmeasured));
    assert!(exact.rgba.iter().flatten().all(|c| c.is_finite()));
    let fb = frame(&scene, EngineKind::Vm);
    let m = compare(&exact, &fb.rgba32f.unwrap()).unwrap();
    assert!(m.pixels > 64 * 64 / 3, "{m:?}");
    assert!(m.rmse_all < 0.05, "{m:?}");
    assert!(m.rmse_all.is_finite() && m.max_all.is_finite(), "{m:?}");
}

/// A flat bump (zero amplitude, no tint) makes the bump reference the single-map glossy
/// mirror reference, pixel for pixel.
#[test]
fn flat_bump_reference_is_the_glossy_mirror() {
    use texshade_pipeline::reference::{self, ReferenceOptions};
    let path = root().join("examples/scenes/bump-env.toml");
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace("size = 48", "size = 16")
        .replace("amplitude = 0.3", "amplitude = 0.0")
        .replace(", tint = [0.95, 0.9, 0.85]", "");
    assert!(text.contains("bumps = { cells = 10, amplitude = 0.0 }"));
    let mirror = text.replace(
        "reference = { glossy = [1000.0], bumps = { cells = 10, amplitude = 0.0 } }",
        "reference = { glossy = [1000.0] }",
    );
    assert_ne!(text, mirror);
    let load = |t: &str| Scene::parse(t, path.parent().unwrap(), "bump-env.toml").unwrap();
    let opts = ReferenceOptions {
        size: Some((32, 32)),
        shadows: Vec::new(),
    };
    let a = reference::render(&load(&text), &opts).unwrap();
    let b = reference::render(&load(&mirror), &opts).unwrap();
    assert!(a.coverage.contains(&reference::Coverage::Measured));
    for (p, q) in a.rgba.iter().zip(&b.rgba) {
        for c in 0..3 {
            assert!((p[c] - q[c]).abs() < 1e-12, "{p:?} {q:?}");
        }
    }
}

/// A malformed bump reference is refused with the field named.
#[test]
fn bad_bump_reference_fields_are_clear_errors() {
    let path = root().join("examples/scenes/bump-env.toml");
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace("size = 48", "size = 16");
    let good = "bumps = { cells = 10, amplitude = 0.3 }, tint";
    assert!(text.contains(good));
    for (from, to, field) in [
        (
            good,
            "bumps = { cells = 10, amplitude = 2.0 }, tint",
            "bumps.amplitude",
        ),
        (good, "tint", "tint"),
        (
            "glossy = [1000.0], bumps",
            "glossy = [1000.0, 10.0], bumps",
            "glossy",
        ),
    ] {
        let bad = text.replace(from, to);
        let e = Scene::parse(&bad, path.parent().unwrap(), "bump-env.toml").unwrap_err();
        assert!(e.to_string().contains(field), "{field}: {e}");
    }
}
