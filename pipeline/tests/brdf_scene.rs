//! Separable BRDF materials in scenes, against the exact reference.

use std::path::Path;

use texshade_pipeline::brdf::material::{Override, TextureFormat};
use texshade_pipeline::reference::{self, ReferenceOptions};
use texshade_pipeline::{render, EngineKind, RenderOptions, Scene};

mod ward_sphere;
use ward_sphere::WardSphere;

/// The sphere the fit and image errors are measured on (48 x 48, 24 segments).
fn sphere(o: &Override) -> Scene {
    WardSphere::new(48, 24).scene(o, "test")
}

fn image_error(s: &Scene, engine: EngineKind) -> reference::Metrics {
    let out = render(
        s,
        &RenderOptions {
            size: None,
            keep_f32: true,
            engine,
        },
    )
    .unwrap();
    let r = reference::render(s, &ReferenceOptions::default()).unwrap();
    reference::compare(&r, out.framebuffer.rgba32f.as_ref().unwrap()).unwrap()
}

#[test]
fn fit_error_and_image_error_fall_together_as_terms_grow() {
    let mut rows = Vec::new();
    let r = 12;
    for n in [1, 3, 5] {
        let s = sphere(&Override {
            terms: Some(n),
            use_terms: None,
            resolution: Some(r),
            format: Some(TextureFormat::Float),
        });
        let fit = s.materials[0].brdf_fits[0].relative;
        let m = image_error(&s, EngineKind::Naive);
        assert!(m.pixels > 500, "{m:?}");
        assert!(m.rmse_all.is_finite() && m.psnr.is_finite());
        eprintln!(
            "N = {n}: fit {fit:.4}, image rmse {:.5} max {:.4}",
            m.rmse_all, m.max_all
        );
        rows.push((fit, m.rmse_all));
    }
    // Measured (debug and release alike): fit 0.410 / 0.166 / 0.099, image RMSE
    // 0.0292 / 0.0159 / 0.0141. From N = 3 on the image error is dominated by the
    // resolution (bilinear over R = 12 texels of the parabolic maps) and the per-vertex
    // coordinates, so it falls more slowly than the fit.
    for w in rows.windows(2) {
        assert!(w[1].0 < w[0].0, "fit error must fall: {rows:?}");
        assert!(w[1].1 < w[0].1, "image error must follow: {rows:?}");
    }
}

fn render_f32(s: &Scene) -> Vec<[f32; 4]> {
    let out = render(
        s,
        &RenderOptions {
            size: None,
            keep_f32: true,
            engine: EngineKind::Naive,
        },
    )
    .unwrap();
    out.framebuffer.rgba32f.unwrap()
}

fn parse(text: &str) -> Scene {
    Scene::parse(text, Path::new("."), "test").unwrap()
}

/// A sphere under a directional light from the side: `n·w_I` spans (0, 1] over the lit
/// half, the grazing band at the terminator.
const SIDE_LIT: &str = r#"
size = [64, 64]
[camera]
kind = "orthographic"
eye = [0.0, 0.0, 5.0]
target = [0.0, 0.0, 0.0]
height = 2.2
[[lights]]
kind = "directional"
direction = [1.0, 0.3, 0.6]
color = [1.0, 1.0, 1.0, 1.0]
[materials.m]
brdf = { model = "cook-torrance", params = "roughness=0.35", terms = 3, resolution = 12, impute = 1 }
[[objects]]
mesh = "sphere"
material = "m"
segments = 32
"#;

#[test]
fn error_by_grazing_angle_is_largest_relative_to_the_value_at_grazing_light() {
    let s = parse(SIDE_LIT);
    let img = render_f32(&s);
    let r = reference::render(&s, &ReferenceOptions::default()).unwrap();
    let wi = glam::DVec3::new(1.0, 0.3, 0.6).normalize();
    // Bins of n·w_I: grazing [0, 0.15), [0.15, 0.4), [0.4, 0.7), [0.7, 1].
    let edges = [0.0, 0.15, 0.4, 0.7, 1.01];
    let mut err2 = [0.0f64; 4];
    let mut val2 = [0.0f64; 4];
    let mut count = [0usize; 4];
    for (i, p) in r.points.iter().enumerate() {
        let Some(p) = p else { continue };
        let c = p.normal.dot(wi);
        let Some(b) = (0..4).find(|&b| c >= edges[b] && c < edges[b + 1]) else {
            continue;
        };
        let e = img[i][0] as f64 - r.rgba[i][0];
        assert!(e.is_finite());
        err2[b] += e * e;
        val2[b] += r.rgba[i][0] * r.rgba[i][0];
        count[b] += 1;
    }
    let rel: Vec<f64> = (0..4)
        .map(|b| (err2[b] / val2[b].max(1e-30)).sqrt())
        .collect();
    let rmse: Vec<f64> = (0..4)
        .map(|b| (err2[b] / count[b].max(1) as f64).sqrt())
        .collect();
    eprintln!("n.wI bins {edges:?}: pixels {count:?}\n  rmse {rmse:.4?}\n  relative {rel:.3?}");
    assert!(count.iter().all(|&c| c > 20), "{count:?}");
    // The stated outcome (docs/README.md): the relative error is largest in the grazing
    // bin, while E_L's cosine keeps its absolute error no larger than the frontal bins'.
    assert!(rel[0] > rel[2] && rel[0] > rel[3], "{rel:?}");
}

#[test]
fn opposite_light_and_view_give_black_not_nan() {
    // Orthographic view along -z: w_O = +z everywhere; the light shines from -z towards
    // +z, so w_I = -w_O exactly: no half vector. The coordinates take h = n (defined) and
    // E_L = 0 on every visible face, so both images are black.
    let text = SIDE_LIT.replace(
        "direction = [1.0, 0.3, 0.6]",
        "direction = [0.0, 0.0, -1.0]",
    );
    let s = parse(&text);
    let img = render_f32(&s);
    let r = reference::render(&s, &ReferenceOptions::default()).unwrap();
    assert!(img.iter().flatten().all(|c| c.is_finite()));
    let m = reference::compare(&r, &img).unwrap();
    assert!(m.pixels > 1000);
    // Black but for f32 rounding of n·w_I at the silhouette (measured max 4e-8).
    assert!(m.max_all < 1e-6, "{m:?}");
}

/// Two triangles of a quad facing +z with the given tangents per vertex.
fn quad_with_tangents(tangents: &str) -> String {
    format!(
        r#"
size = [32, 32]
[camera]
eye = [0.0, 0.0, 3.0]
target = [0.0, 0.0, 0.0]
[[lights]]
position = [1.0, 1.5, 2.0]
color = [1.0, 1.0, 1.0, 1.0]
[materials.m]
brdf = {{ model = "cook-torrance", params = "roughness=0.4", terms = 3, resolution = 12, impute = 1 }}
[[objects]]
mesh = "triangles"
material = "m"
positions = [[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [-1.0, 1.0, 0.0]]
normals = [[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0]]
tangents = {tangents}
triangles = [[0, 1, 2], [0, 2, 3]]
"#
    )
}

#[test]
fn zero_and_non_orthogonal_tangents_fall_back_stably() {
    let error = |tangents: &str| {
        let s = parse(&quad_with_tangents(tangents));
        let img = render_f32(&s);
        assert!(img.iter().flatten().all(|c| c.is_finite()));
        let r = reference::render(&s, &ReferenceOptions::default()).unwrap();
        assert!(r.points.iter().flatten().all(|p| {
            (p.tangent.length() - 1.0).abs() < 1e-9 && p.tangent.dot(p.normal).abs() < 1e-9
        }));
        reference::compare(&r, &img).unwrap().rmse_all
    };
    let good = error("[[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]");
    // All zero: every vertex falls back to the same frame (any unit vector orthogonal to
    // the common normal); Cook-Torrance is isotropic, so the error stays what it was.
    let zero = error("[[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]");
    // Tilted out of the surface and not unit: Gram-Schmidt recovers +x exactly.
    let tilted = error("[[3.0, 0.0, 2.0], [1.0, 0.0, -5.0], [0.5, 0.0, 0.5], [0.7, 0.0, -0.7]]");
    // Mixed: zero at two vertices, +x at the others. The frames differ between vertices,
    // and interpolating parabolic coordinates of different frames is not the coordinate of
    // anything: the error grows (measured 0.071 against 0.026) but stays bounded.
    let mixed = error("[[0.0, 0.0, 0.0], [3.0, 0.0, 2.0], [0.0, 0.0, 0.0], [0.7, 0.0, -0.7]]");
    eprintln!("rmse: good {good:.4}, zero {zero:.4}, tilted {tilted:.4}, mixed {mixed:.4}");
    assert!((zero - good).abs() < 0.005, "{zero} vs {good}");
    assert!((tilted - good).abs() < 1e-4, "{tilted} vs {good}");
    assert!(mixed > good && mixed < 0.15, "{mixed}");
}

#[test]
fn shift_3_saturates_at_one_like_the_reference() {
    // A bright, broad Ward lobe capped at 3 makes the reconstruction's bound exceed 4
    // (at most 8): the final scale is `shift 3`, and E_L f_R passes 1 around the highlight.
    let text = SIDE_LIT
        .replace(
            "model = \"cook-torrance\", params = \"roughness=0.35\"",
            "model = \"ward\", params = \"alpha_x=0.5,alpha_y=0.5,rho_s=3,rho_d=0.9\", cap = 3.0",
        )
        .replace("direction = [1.0, 0.3, 0.6]", "direction = [0.3, 0.3, 1.0]");
    let s = parse(&text);
    let program = s.materials[0].binding.program.to_string();
    assert!(program.contains("shift 3"), "{program}");
    let img = render_f32(&s);
    let r = reference::render(&s, &ReferenceOptions::default()).unwrap();
    assert!(img
        .iter()
        .flatten()
        .all(|c| c.is_finite() && (0.0..=1.0).contains(c)));
    let saturated: Vec<usize> = (0..img.len())
        .filter(|&i| img[i][0] == 1.0 && r.rgba[i][0] == 1.0)
        .collect();
    eprintln!("{} pixels saturated in both", saturated.len());
    assert!(saturated.len() > 10);
}
