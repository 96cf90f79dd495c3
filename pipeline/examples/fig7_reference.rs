//! The exact reference of `examples/scenes/fig7.toml` and the rendered image's error
//! against it (docs/glossy.md):
//!
//! ```sh
//! cargo run --release -p texshade-pipeline --example fig7_reference -- [SIZE] [OUT_DIR]
//! ```
//!
//! Per pixel centre (OpenGL's, row 0 at the bottom) a ray from the eye is intersected with
//! the true spheres of the scene in f64; at the hit, `n`, `w_O` and `w_I` (the directional
//! light 0) are exact and [`GlossyBlend::shade`] integrates each lobe exactly. The VM's f32
//! image of the same scene is compared on pixels both cover (the tessellated spheres are
//! inscribed polygons, so the silhouettes differ; those pixels are counted apart). Writes
//! `fig7-reference.png` and `fig7-error.png` (absolute error x 10, per channel) to OUT_DIR
//! (default `docs`) and prints RMSE, max and PSNR over all channels.

use std::path::{Path, PathBuf};

use glam::{DMat4, DVec3, DVec4};
use texshade_pipeline::envmap::reference::GlossyBlend;
use texshade_pipeline::envmap::Sky;
use texshade_pipeline::framebuffer::Framebuffer;
use texshade_pipeline::vertex::LightKind;
use texshade_pipeline::{render, EngineKind, RenderOptions, Scene};

/// The blend each material of fig7.toml computes (by material name).
fn blend_of(material: &str) -> Option<GlossyBlend> {
    Some(match material {
        "sharp" => GlossyBlend::single(1000.0),
        "blurred" => GlossyBlend::single(10.0),
        "blend2" => GlossyBlend::paper(1000.0, 10.0),
        "blend3" => GlossyBlend::three(1000.0, 100.0, 10.0),
        _ => return None,
    })
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let size: u32 = args.first().map_or(Ok(384), |s| s.parse())?;
    let out_dir = PathBuf::from(args.get(1).map_or("docs", String::as_str));
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let scene = Scene::load(&root.join("examples/scenes/fig7.toml"))?;
    let opts = RenderOptions {
        size: Some((size, size)),
        keep_f32: true,
        engine: EngineKind::Vm,
    };
    let shown = render(&scene, &opts)?.framebuffer;
    let got = shown.rgba32f.as_ref().ok_or("no f32 output")?;

    let sky = Sky::day();
    let camera = scene.camera.camera(1.0);
    let inverse = (camera.projection * camera.view).as_dmat4().inverse();
    let eye = scene.camera.eye.as_dvec3();
    let w_i = match scene.lights.first().map(|l| l.kind) {
        Some(LightKind::Directional(d)) => d.as_dvec3().normalize(),
        _ => return Err("light 0 must be directional".into()),
    };
    // (centre, radius, blend) of every sphere: the unit sphere mesh under the model matrix.
    let spheres: Vec<(DVec3, f64, GlossyBlend)> = scene
        .objects
        .iter()
        .map(|o| {
            let m: DMat4 = o.model.as_dmat4();
            let name = &scene.materials[o.material].name;
            let blend = blend_of(name).ok_or(format!("unknown material {name}"))?;
            Ok((m.w_axis.truncate(), m.x_axis.truncate().length(), blend))
        })
        .collect::<Result<_, String>>()?;

    let mut reference = Framebuffer::new(size, size, scene.background, false);
    let mut error = Framebuffer::new(size, size, [0.0, 0.0, 0.0, 1.0], false);
    let (mut sq, mut max, mut count, mut silhouette) = (0.0f64, 0.0f64, 0usize, 0usize);
    for y in 0..size {
        for x in 0..size {
            let ndc = |z: f64| {
                let p = inverse
                    * DVec4::new(
                        (x as f64 + 0.5) / size as f64 * 2.0 - 1.0,
                        (y as f64 + 0.5) / size as f64 * 2.0 - 1.0,
                        z,
                        1.0,
                    );
                p.truncate() / p.w
            };
            let dir = (ndc(1.0) - ndc(-1.0)).normalize();
            let hit = spheres
                .iter()
                .filter_map(|(c, r, b)| {
                    let oc = eye - *c;
                    let (bq, cq) = (oc.dot(dir), oc.dot(oc) - r * r);
                    let disc = bq * bq - cq;
                    (disc >= 0.0).then(|| (-bq - disc.sqrt(), *c, b))
                })
                .filter(|h| h.0 > 0.0)
                .min_by(|a, b| a.0.total_cmp(&b.0));
            let i = (y * size + x) as usize;
            let drawn = shown.rgba8[i] != crate_background(&scene);
            let Some((t, c, blend)) = hit else {
                silhouette += usize::from(drawn);
                continue;
            };
            let p = eye + dir * t;
            let want = blend.shade(&sky, p - c, w_i, -dir);
            reference.rgba8[i] =
                [want[0], want[1], want[2], 1.0].map(|v| (v * 255.0).round() as u8);
            if !drawn {
                silhouette += 1;
                continue;
            }
            let mut e = [0u8; 4];
            for k in 0..3 {
                let d = (got[i][k] as f64 - want[k]).abs();
                sq += d * d;
                max = max.max(d);
                count += 1;
                e[k] = (d * 10.0 * 255.0).round().min(255.0) as u8;
            }
            e[3] = 255;
            error.rgba8[i] = e;
        }
    }
    std::fs::create_dir_all(&out_dir)?;
    reference.write_png(&out_dir.join("fig7-reference.png"))?;
    error.write_png(&out_dir.join("fig7-error.png"))?;
    let rmse = (sq / count.max(1) as f64).sqrt();
    println!(
        "fig7 {size}x{size}: {} covered pixels, RMSE {rmse:.4}, max {max:.4}, PSNR {:.1} dB; {silhouette} silhouette pixels covered by one image only",
        count / 3,
        20.0 * (1.0 / rmse.max(1e-12)).log10()
    );
    Ok(())
}

/// The background colour as the framebuffer stores it.
fn crate_background(scene: &Scene) -> [u8; 4] {
    texshade_pipeline::framebuffer::quantise4(scene.background)
}
