//! Separable BRDF materials in scenes, against the exact reference.

use std::path::Path;

use texshade_pipeline::brdf::material::{override_text, Override, TextureFormat};
use texshade_pipeline::reference::{self, ReferenceOptions};
use texshade_pipeline::{render, EngineKind, RenderOptions, Scene};

const SPHERE: &str = r#"
size = [48, 48]
[camera]
eye = [0.0, 0.0, 4.0]
target = [0.0, 0.0, 0.0]
fov_y = 35.0
[[lights]]
position = [3.0, 3.0, 4.0]
color = [1.0, 1.0, 1.0, 1.0]
[materials.metal]
brdf = { model = "ward", params = "alpha_x=0.35,alpha_y=0.6,rho_s=0.5,rho_d=0.2", terms = 3, resolution = 8, impute = 1 }
[[objects]]
mesh = "sphere"
material = "metal"
segments = 24
"#;

fn scene(text: &str, o: &Override) -> Scene {
    let text = override_text(text, o).unwrap();
    Scene::parse(&text, Path::new("."), "test").unwrap()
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
        let s = scene(
            SPHERE,
            &Override {
                terms: Some(n),
                resolution: Some(r),
                format: Some(TextureFormat::Float),
            },
        );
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
