//! The multipass engine against single-pass rendering (issue 7): float buffers give the
//! naive image bit for bit, 8-bit buffers stay within a measured and explained bound,
//! and the geometry is drawn once per geometry pass of the plan.

use std::path::Path;

use texshade_pipeline::brdf::material::{Override, TextureFormat};
use texshade_pipeline::{engines, render, EngineKind, RenderOptions, Rendered, Scene};

mod ward_sphere;
use ward_sphere::WardSphere;

fn fig2() -> Scene {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/scenes/peer-fig2.toml");
    Scene::load(&path).unwrap()
}

fn brdf_sphere(format: TextureFormat) -> Scene {
    let o = Override {
        terms: Some(3),
        resolution: Some(8),
        format: Some(format),
        ..Override::default()
    };
    WardSphere::new(32, 16).scene(&o, "brdf")
}

fn draw(scene: &Scene, size: Option<(u32, u32)>, engine: EngineKind) -> Rendered {
    render(
        scene,
        &RenderOptions {
            size,
            keep_f32: true,
            engine,
        },
    )
    .unwrap()
}

fn colours(r: &Rendered) -> &[[f32; 4]] {
    r.framebuffer.rgba32f.as_deref().unwrap()
}

/// The plans' geometry passes (every material has the same count in these scenes).
fn plan_geometry_passes(scene: &Scene, engine: EngineKind) -> u32 {
    let e = engines(scene, engine).unwrap();
    e.plans()
        .unwrap()
        .iter()
        .map(|e| e.plan.stats().geometry_passes)
        .max()
        .unwrap()
}

fn assert_bit_exact(scene: &Scene, size: Option<(u32, u32)>) {
    let naive = draw(scene, size, EngineKind::Naive);
    let mp = draw(scene, size, EngineKind::multipass_float());
    for (i, (a, b)) in colours(&naive).iter().zip(colours(&mp)).enumerate() {
        assert_eq!(a.map(f32::to_bits), b.map(f32::to_bits), "pixel {i}");
    }
    assert_eq!(naive.framebuffer.rgba8, mp.framebuffer.rgba8);
}

/// Largest component difference over the image, and the mean over covered pixels.
fn error(a: &Rendered, b: &Rendered) -> (f32, f64) {
    let (mut max, mut sum) = (0f32, 0f64);
    for (x, y) in colours(a).iter().zip(colours(b)) {
        for k in 0..4 {
            let d = (x[k] - y[k]).abs();
            max = max.max(d);
            sum += f64::from(d);
        }
    }
    (max, sum / (4 * colours(a).len()) as f64)
}

#[test]
fn float_multipass_renders_figure_2_bit_for_bit() {
    let s = fig2();
    assert_bit_exact(&s, Some((32, 24)));
    let single = draw(&s, Some((32, 24)), EngineKind::Vm);
    let mp = draw(&s, Some((32, 24)), EngineKind::multipass_float());
    assert_eq!(single.geometry_passes, 1);
    // Figure 2: 5 passes, one of them a screen-aligned quad over two buffers.
    assert_eq!(mp.geometry_passes, 4);
    assert_eq!(
        mp.geometry_passes,
        plan_geometry_passes(&s, EngineKind::multipass_float())
    );
    assert_eq!(mp.stats.fragments, 4 * single.stats.fragments);
}

#[test]
fn float_multipass_renders_a_brdf_and_a_multi_material_scene_bit_for_bit() {
    // Signed 8-bit factor textures: the later terms are signed values.
    assert_bit_exact(&brdf_sphere(TextureFormat::EightBit), None);
    // Three materials sharing the per-pixel buffers: the default scene without its shadow
    // maps (a depth comparison is no combiner operation, so the shadowed shaders have no
    // multipass plan).
    let unshadowed: String = texshade_pipeline::scene::DEFAULT_SCENE
        .lines()
        .filter(|l| !l.starts_with("shadow = {"))
        .map(|l| format!("{l}\n"))
        .collect();
    let scene = Scene::parse(&unshadowed, Path::new("."), "default").unwrap();
    assert!(scene.shadows.iter().all(Option::is_none));
    assert_bit_exact(&scene, Some((40, 30)));
}

/// The 8-bit error of Figure 2, explained pass by pass (plan in `texshade compile
/// tests/shaders/fig2.tsh --target multipass`):
///
/// * every buffer write rounds to 1/255, at most 1/510 off;
/// * buf0 = 2c - 1 is signed, stored biased, (x + 1) / 2: the expand 2b - 1 on reading
///   doubles its rounding to 1/255;
/// * buf1 = buf0 (2d - 1): the carried 1/255 times |2d - 1| <= 1, plus its own biased
///   store, 1/255: 2/255;
/// * buf2 = a b: 1/510;
/// * buf3 = buf2 + buf1, signed, biased again: 1/510 + 2/255 + 1/255 = 3.5/255 (the
///   single-pass value is clamped to [-1, 1] as the biased store is, so clamping adds
///   nothing);
/// * the last pass multiplies by E0 and scales by 8 (x4 then x2): with E0 <= 0.12 the
///   carried error is multiplied by 8 E0 <= 0.96.
///
/// So the unquantised colours differ by at most 0.96 * 3.5 / 255 (about 0.0132), and the
/// RGBA8 images by at most 4 steps (3.36 steps plus the framebuffer's own rounding).
/// Measured at 64 x 48: max 0.0119 (3.03 / 255), mean 0.0015.
#[test]
fn eight_bit_multipass_error_of_figure_2_is_within_the_explained_bound() {
    let s = fig2();
    let size = Some((64, 48));
    let naive = draw(&s, size, EngineKind::Naive);
    let mp = draw(&s, size, EngineKind::multipass_1999());
    assert_eq!(mp.geometry_passes, 4);
    let (max, mean) = error(&naive, &mp);
    eprintln!("fig2 8-bit multipass: max {max:.5} mean {mean:.5}");
    let bound = 0.96 * 3.5 / 255.0;
    assert!(max <= bound, "max {max} > {bound}");
    assert!(max > 0.0, "8-bit buffers must lose something");
    // On the RGBA8 image: the bound plus the framebuffer's own rounding.
    for (a, b) in naive.framebuffer.rgba8.iter().zip(&mp.framebuffer.rgba8) {
        for k in 0..4 {
            assert!(a[k].abs_diff(b[k]) <= 4, "{a:?} vs {b:?}");
        }
    }
}

/// A 3-term BRDF on 8-bit buffers: g0 h0 + g1 h1 + g2 h2 accumulated by additive blending
/// into one buffer. Terms after the first are signed (biased stores) and the sum is
/// clamped to [0, 1] at every blend, so a partial sum leaving [0, 1] is clamped (the one
/// error the float target does not have); a term scaled down by its shift (up to 2^-8)
/// is stored after the scale, so its 8 bits hold less of it. Measured: max 0.0255
/// (6.5 / 255), mean 0.0018.
#[test]
fn eight_bit_multipass_error_of_a_brdf_is_measured() {
    let s = brdf_sphere(TextureFormat::EightBit);
    let naive = draw(&s, None, EngineKind::Naive);
    let mp = draw(&s, None, EngineKind::multipass_1999());
    assert_eq!(
        mp.geometry_passes,
        plan_geometry_passes(&s, EngineKind::multipass_1999())
    );
    let (max, mean) = error(&naive, &mp);
    eprintln!("brdf3 8-bit multipass: max {max:.5} mean {mean:.5}");
    assert!(max <= 0.05 && mean <= 0.005, "max {max} mean {mean}");
}
